"""The live path on a vehicle's own frames (issue 22): the daemon over python-can's virtual
bus takes the truck's messages, resampled by their timestamps; the simulator sends them."""

import threading
import time
from pathlib import Path

import can

from can_mass import VehicleProfile
from can_mass.core.node import EstimatorNode
from can_mass.services.daemon import EstimatorDaemon
from can_mass.services.simulator import send_paced
from can_mass.services.vehicle_frames import vehicle_framer, vehicle_log_frames
from can_mass.sim import Scenario
from can_mass.wire.dbc import MASS_EST_IDS
from can_mass.wire.vehicle_signals import VehicleSignalChecker

EXAMPLE = Path(__file__).parents[2] / "examples" / "truck.toml"
SECONDS = 12.0


def _inputs():
    inputs = VehicleProfile.from_toml(EXAMPLE).inputs
    assert inputs is not None
    return inputs


def test_the_daemon_estimates_from_the_trucks_frames_on_a_bus():
    inputs = _inputs()
    frames = list(vehicle_log_frames(Scenario(duration=SECONDS, seed=2), inputs))
    channel = "test-vehicle-inputs"
    # The sensors' own timestamps reach the daemon (a vehicle interface's hardware stamps).
    sensors = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
    daemon_bus = can.Bus(interface="virtual", channel=channel)
    listener = can.Bus(interface="virtual", channel=channel)
    node = EstimatorNode(keep_published=False, inputs=inputs)
    daemon = EstimatorDaemon(daemon_bus, node, None, 1.0, send_speedup=None)
    stop = threading.Event()
    worker = threading.Thread(target=daemon.run, args=(stop,))
    worker.start()
    samples = round(SECONDS / 0.005)
    try:
        for frame in frames:
            sensors.send(frame)
        # Only a guard against a hang: the daemon works off its queue at its own pace.
        deadline = time.monotonic() + 120.0
        while node.pipeline.counters.samples < samples and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        stop.set()
        worker.join()
    estimates = 0
    while (msg := listener.recv(timeout=0)) is not None:
        estimates += msg.arbitration_id in MASS_EST_IDS
    for bus in (sensors, daemon_bus, listener):
        bus.shutdown()
    assert node.inputs is not None and node.inputs.stats.accepted == len(frames)
    # Every 5 ms grid point (the first corner's samples lie on it, the others' are
    # interpolated: they are sent 1.25, 2.5 and 3.75 ms after it).
    assert node.pipeline.counters.samples == samples
    assert node.pipeline.counters.long_gaps == 0
    assert estimates >= 4 * (samples // 20 - 1)  # MassEst_* every 100 ms of sample time


def test_simulate_sends_the_trucks_own_messages_on_a_bus():
    inputs = _inputs()
    channel = "test-vehicle-sender"
    sender = can.Bus(interface="virtual", channel=channel)
    receiver = can.Bus(interface="virtual", channel=channel)
    try:
        report = send_paced(
            sender, Scenario(duration=0.5), speedup=10.0, framer=vehicle_framer(inputs)
        )
        received = []
        while (msg := receiver.recv(timeout=0)) is not None:
            received.append(msg)
    finally:
        sender.shutdown()
        receiver.shutdown()
    assert report.samples == 100 and report.frames == 400 == len(received)
    checker = VehicleSignalChecker(inputs)
    classes = [checker.check(m).frame_class.label for m in received]
    assert set(classes) == {"ok"}
