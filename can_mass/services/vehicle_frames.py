"""The simulator's drive in a vehicle's own format (a profile's ``[inputs]``).

``can-mass simulate --vehicle FILE`` writes (or sends) the body and axle accelerations of
the four corners as the vehicle's own messages (:class:`~can_mass.wire.vehicle_signals.
VehicleFrameEncoder`: its DBC, its cycle time, its counter and checksum) instead of the
ICD's SuspAccel frames, timestamped in sample time: what a log of the real vehicle would
hold, for the tests of replay and of the resampling (docs/inputs.md).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import can
import numpy as np

from can_mass.sim import TS, Scenario, SimSample, simulate
from can_mass.vehicles.inputs import VehicleInputs
from can_mass.wire.logs import open_log_writer
from can_mass.wire.vehicle_signals import VehicleFrameEncoder

#: What send_paced hands each sample to: (sample, wall timestamp) -> the frames to send.
Framer = Callable[[SimSample, float], list[can.Message]]


def vehicle_log_frames(
    scenario: Scenario,
    inputs: VehicleInputs,
    jitter_s: float = 0.0,
    seed: int = 0,
    stagger: bool = True,
) -> Iterator[can.Message]:
    """Every input frame of the scenario, timestamped in sample time.

    A sample taken at ``k * 0.005`` s reaches the bus later: with ``stagger`` the messages
    of one cycle go out one after the other, message ``i`` of ``m`` at ``i / m`` of the
    cycle after the sample (four unsynchronized sensor ECUs sharing the bus; the receiver
    then interpolates every corner but the first), and with ``jitter_s`` each frame's
    timestamp also gets a seeded normal jitter of that standard deviation [s].
    """
    res = simulate(scenario)
    encoder = VehicleFrameEncoder(inputs, TS)
    rng = np.random.default_rng(seed)
    for k in range(res.time.size):
        frames = encoder.frames(k, res.zs_dd[k], res.zu_dd[k], k * TS, res.present[k])
        for frame, delay in zip(frames, encoder.delays_s(frames, stagger), strict=True):
            frame.timestamp += delay
            if jitter_s > 0:
                frame.timestamp += jitter_s * float(rng.standard_normal())
            yield frame


def write_vehicle_log(
    path: str | Path, scenario: Scenario, inputs: VehicleInputs, jitter_s: float = 0.0
) -> int:
    """Write the scenario's input frames to a log (any format replay reads); how many."""
    writer = open_log_writer(path)
    count = 0
    try:
        for frame in vehicle_log_frames(scenario, inputs, jitter_s):
            writer.on_message_received(frame)
            count += 1
    finally:
        writer.stop()
    return count


def vehicle_framer(inputs: VehicleInputs) -> Framer:
    """The frames of each sample for :func:`~can_mass.services.simulator.send_paced`."""
    encoder = VehicleFrameEncoder(inputs, TS)

    def frames(sample: SimSample, timestamp: float) -> list[can.Message]:
        return encoder.frames(
            sample.sample_index, sample.zs_dd, sample.zu_dd, timestamp, sample.present
        )

    return frames


__all__ = ["Framer", "vehicle_framer", "vehicle_log_frames", "write_vehicle_log"]
