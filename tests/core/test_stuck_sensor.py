"""A stuck sensor is FAULT (StuckSensor), not parked; a vehicle is parked only when all four
axles are quiet (issue 21, defect 7: FL held constant read as HOLD "parked", mass frozen)."""

from __future__ import annotations

import pytest

from can_mass.core.node import EstimatorNode
from can_mass.core.pipeline import PipelineConfig
from can_mass.estimation import PceConfig
from can_mass.services.replay import replay_drive
from can_mass.services.simulator import sample_frames
from can_mass.sim import Scenario, simulate
from can_mass.wire.codec import Encoder
from can_mass.wire.dbc import EstStatus
from can_mass.wire.logs import write_log
from tests.support import MASSES

STUCK_FROM = 20.0  # [s]


def _frames(held: float | None, stop_at: float | None = None):
    """A 40 s drive whose FL reads ``held`` from STUCK_FROM on (None: as it is), its
    SensorStatus still OK; with ``stop_at`` [s], the vehicle stops then and stays."""
    profile = None if stop_at is None else ((0.0, 8.0), (stop_at, 8.0), (stop_at + 1, 0.0))
    res = simulate(Scenario(duration=40.0, masses=MASSES, seed=7, speed_profile=profile))
    zs, zu = res.zs_dd.copy(), res.zu_dd.copy()
    k0 = round(STUCK_FROM / 0.005)
    if held is not None:
        zs[k0:, 0] = held
        zu[k0:, 0] = held
    enc = Encoder()
    out = []
    for k in range(res.time.size):
        out += sample_frames(
            enc, k, zs[k], zu[k], res.sensor_status[k], res.present[k], timestamp=k * 0.005
        )
    return out


def _run(frames):
    node = EstimatorNode()
    for f in frames:
        node.receive(f, f.timestamp)
    return node, [p.batch for p in node.take_published()]


@pytest.mark.parametrize("held", [1.25, 0.0])
def test_a_stuck_sensor_is_fault_and_counted_while_the_others_drive(held):
    node, batches = _run(_frames(held))
    late = [b for b in batches if b.time_s > STUCK_FROM + 2.0]
    assert late and all(b.corners[0].status == EstStatus.FAULT for b in late)
    assert all(b.corners[0].mass is None for b in late)
    for b in late:
        assert all(c.status not in (EstStatus.FAULT, EstStatus.HOLD) for c in b.corners[1:])
    assert node.diag_counters()["StuckSensor"] == 1  # one stuck stretch
    before = [b for b in batches if 10.0 < b.time_s < STUCK_FROM]
    assert all(b.corners[0].status != EstStatus.FAULT for b in before)


def test_no_stuck_sensor_no_count():
    node, batches = _run(_frames(None))
    assert node.diag_counters()["StuckSensor"] == 0
    assert all(c.status != EstStatus.FAULT for b in batches for c in b.corners)


def test_replay_takes_a_stuck_sensor_alike_on_both_paths(tmp_path):
    path = tmp_path / "stuck.log"
    write_log(path, _frames(0.0))
    paper = PipelineConfig(estimator=PceConfig())
    (fast,) = replay_drive([path], paper)
    (slow,) = replay_drive([path], paper, streaming=True)
    assert fast.counters == slow.counters and fast.counters["stuck_sensors"] == 1
    assert fast.corners[0].status == slow.corners[0].status


def test_a_vehicle_that_stops_is_parked_not_stuck():
    node, batches = _run(_frames(None, stop_at=STUCK_FROM))
    parked = [b for b in batches if b.time_s > STUCK_FROM + 8.0]
    assert parked and all(c.status == EstStatus.HOLD for b in parked for c in b.corners)
    assert node.diag_counters()["StuckSensor"] == 0
