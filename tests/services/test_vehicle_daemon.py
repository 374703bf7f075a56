"""A full-vehicle drive through the daemon on a virtual bus: the total, the CG and the axle
loads on the wire (ICD v1.3), against the simulator's truth and the estimator's own run."""

from __future__ import annotations

import threading

import can
import numpy as np

from can_mass.core.node import EstimatorNode
from can_mass.estimation import VehicleEstimator
from can_mass.services.daemon import EstimatorDaemon
from can_mass.services.gateway import GatewayView
from can_mass.services.simulator import sample_frames
from can_mass.sim import Scenario, simulate
from can_mass.testing import ProgressDeadline
from can_mass.wire.codec import Encoder

#: A loaded hmmwv with its centre of gravity behind the middle and to the left.
DRIVE = Scenario(duration=90.0, total_mass=4600.0, cg_from_front=1.9, cg_lateral=0.06, seed=5)


def _frames(res):
    encoder = Encoder()
    for k in range(res.time.size):
        yield from sample_frames(
            encoder, k, res.zs_dd[k], res.zu_dd[k], res.sensor_status[k], res.present[k]
        )


def _through_the_daemon(frames: list[can.Message]) -> list[dict]:
    """Every VehicleMass, VehicleCg and AxleLoad the gateway decoded, in order."""
    channel = "test-vehicle-daemon"
    sensors = can.Bus(interface="virtual", channel=channel)
    daemon_bus = can.Bus(interface="virtual", channel=channel)
    gateway_bus = can.Bus(interface="virtual", channel=channel)
    daemon = EstimatorDaemon(daemon_bus, EstimatorNode(keep_published=False), None, 1.0,
                             send_speedup=None)  # fmt: skip
    stop = threading.Event()
    worker = threading.Thread(target=daemon.run, args=(stop,))
    worker.start()
    view, got = GatewayView(keep_history=False), []

    def take(msg: can.Message) -> None:
        rec = view.receive(msg)
        if rec is not None and rec[0] in ("VehicleMass", "VehicleCg", "AxleLoad"):
            got.append({"message": rec[0], **rec[1]})

    try:
        for i, frame in enumerate(frames):
            sensors.send(frame)
            if i % 64 == 0:  # keep the gateway's queue short
                while (msg := gateway_bus.recv(timeout=0)) is not None:
                    take(msg)
        # The daemon works off its queue; the last sample's frames are then on the bus. It
        # goes on re-publishing (stale) once the sensors are silent, so the wait ends at the
        # count, and gives up only when no frame has come for 60 s (a daemon doing nothing).
        expected = (len(frames) // 4) // 20
        stalled = ProgressDeadline(60.0)
        while sum(g["message"] == "AxleLoad" for g in got) < expected:
            assert not stalled.expired(len(got)), f"{len(got)} frames, then none for 60 s"
            if (msg := gateway_bus.recv(timeout=0.5)) is not None:
                take(msg)
                while (msg := gateway_bus.recv(timeout=0)) is not None:
                    take(msg)
    finally:
        stop.set()
        worker.join()
        for bus in (sensors, daemon_bus, gateway_bus):
            bus.shutdown()
    return got


def test_the_daemon_publishes_the_total_cg_and_axle_loads_of_a_full_vehicle():
    res = simulate(DRIVE)
    got = _through_the_daemon(list(_frames(res)))
    by = {name: [g for g in got if g["message"] == name] for name in ("VehicleMass", "VehicleCg",
                                                                      "AxleLoad")}  # fmt: skip
    n = res.time.size // 20
    assert all(len(v) >= n for v in by.values()), {k: len(v) for k, v in by.items()}
    # The same numbers as the estimator's own run over the same samples, to the wire's
    # resolution: the daemon adds nothing and loses nothing (frames every 20 samples).
    run = VehicleEstimator().run(res.zu_dd, res.zs_dd)
    k = np.arange(n) * 20
    total = np.array([g["TotalMass"] for g in by["VehicleMass"][:n]], dtype=float)
    cg = np.array([[g["CgFromFront"], g["CgLateral"]] for g in by["VehicleCg"][:n]], dtype=float)
    axles = np.array([[g["FrontAxleLoad"], g["RearAxleLoad"]] for g in by["AxleLoad"][:n]],
                     dtype=float)  # fmt: skip
    late = k >= 40 * 200  # past the start-up, every status has values
    np.testing.assert_allclose(total[late], run.total_mass[k[late]], atol=0.25 + 1e-9)
    np.testing.assert_allclose(cg[late, 0], run.cg_from_front[k[late]], atol=0.0005 + 1e-9)
    np.testing.assert_allclose(cg[late, 1], run.cg_lateral[k[late]], atol=0.0005 + 1e-9)
    np.testing.assert_allclose(axles[late], run.axle_load[k[late]], atol=0.5 + 1e-9)
    # Against the truth at the end of the drive.
    true_total, true_a = res.total_mass[-1], res.cg_from_front[-1]
    assert abs(total[-1] / true_total - 1) < TOTAL_TOLERANCE, (total[-1], true_total)
    assert abs(cg[-1, 0] - true_a) < CG_TOLERANCE_M, (cg[-1, 0], true_a)
    assert abs(cg[-1, 1] - res.cg_lateral[-1]) < CG_TOLERANCE_M
    np.testing.assert_allclose(axles[-1], res.axle_loads[-1], rtol=TOTAL_TOLERANCE)
    np.testing.assert_allclose(axles[-1].sum(), total[-1], atol=1.0)  # the axles sum to it


#: Issue 19's acceptance: the total within 2 % from 60 s on, the CG within 5 cm at 120 s (here
#: at 90 s; the estimator's own Monte Carlo holds it to that over the prior).
TOTAL_TOLERANCE = 0.02
CG_TOLERANCE_M = 0.05
