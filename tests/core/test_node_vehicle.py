"""The node with the vehicle estimator: a sensor at odds with the body is DEGRADED, left out
of CornerMask and counted in EstimatorDiag page 6 (ICD v1.3)."""

from __future__ import annotations

from can_mass.core.node import EstimatorNode
from can_mass.services.simulator import sample_frames
from can_mass.sim import Scenario, simulate
from can_mass.wire.codec import Encoder, FrameChecker
from can_mass.wire.dbc import ESTIMATOR_DIAG_ID, VEHICLE_MASS_ID, EstStatus

DRIVE = Scenario(duration=60.0, total_mass=4600.0, cg_from_front=1.9, cg_lateral=0.06, seed=5)


def _through_a_node(res, zs, diag_every=None):
    """The drive ``res`` with body accelerations ``zs`` through a fresh node, frame by frame
    (and its EstimatorDiag pages every ``diag_every`` samples); (node, frames it sent)."""
    node, encoder = EstimatorNode(), Encoder()
    sent = []
    for k in range(res.time.size):
        for frame in sample_frames(encoder, k, zs[k], res.zu_dd[k], res.sensor_status[k],
                                   res.present[k]):  # fmt: skip
            sent += node.receive(frame, k * 0.005)
        if diag_every is not None and k % diag_every == diag_every - 1:
            sent += node.diag_frames(k * 0.005)
    return node, sent


def test_a_sensor_mounted_upside_down_is_degraded_and_counted():
    res = simulate(DRIVE)
    zs = res.zs_dd.copy()
    zs[:, 0] *= -1.0  # FL's body accelerometer mounted upside down
    node, sent = _through_a_node(res, zs)
    last = node.take_published()[-1].batch
    assert last.corners[0].status is EstStatus.DEGRADED
    assert all(ce.status is not EstStatus.DEGRADED for ce in last.corners[1:])
    assert node.pipeline.counters.sensor_inconsistent >= 1
    # On the wire: VehicleMass without FL in its CornerMask, and the count on page 6.
    checker = FrameChecker()
    diag: dict[str, int] = {}
    masks = []
    for frame in sent:
        values = checker.check(frame).values
        if values is None:
            continue
        if frame.arbitration_id == ESTIMATOR_DIAG_ID:
            diag.update({k: v for k, v in values.items() if k != "DiagPage"})
        elif frame.arbitration_id == VEHICLE_MASS_ID:
            masks.append(values["CornerMask"])
    assert diag["SensorInconsistent"] == node.pipeline.counters.sensor_inconsistent
    assert masks[-1] == 0b1110


def test_a_body_sensor_5_percent_off_makes_every_corner_degraded_and_is_counted():
    """Issue 20: the residual-misfit test through the node: a gain 5 % off (below the sensor
    check's 15 %) is no corner's fault but the model's; every corner DEGRADED, page 7."""
    res = simulate(DRIVE)
    zs = res.zs_dd.copy()
    zs[:, 0] *= 1.05
    node, sent = _through_a_node(res, zs, diag_every=200)
    last = node.take_published()[-1].batch
    assert all(ce.status is EstStatus.DEGRADED for ce in last.corners)
    assert node.pipeline.counters.model_misfit == 1
    assert node.pipeline.counters.sensor_inconsistent == 0
    checker = FrameChecker()
    misfit = [v["ModelMisfit"] for f in sent if f.arbitration_id == ESTIMATOR_DIAG_ID
              and (v := checker.check(f).values) is not None and v["DiagPage"] == 7]  # fmt: skip
    assert misfit and misfit[-1] == 1 and misfit[0] == 0
