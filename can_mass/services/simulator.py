"""The vehicle simulator as a sender: SuspAccel frames at 200 Hz, on a bus or to a log.

The four corners of the simulated vehicle (:mod:`can_mass.sim`: the full-vehicle model or
the quarter cars, as the scenario says) are sampled every 5 ms and encoded as
SuspAccel_FL/FR/RL/RR (ICD v1). :func:`send_paced` paces them against absolute deadlines
so the stream does not drift, ``speedup`` times faster than real time;
:func:`write_scenario_log` writes them to a log as fast as the machine allows.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import can
import numpy as np

from can_mass.errors import BusError
from can_mass.sim import TS, Scenario, VehicleStream, simulate
from can_mass.wire.bus import BUS_FAULTS
from can_mass.wire.codec import Encoder
from can_mass.wire.dbc import CORNERS, SAMPLE_INDEX_MODULUS, SUSP_ACCEL_NAMES
from can_mass.wire.logs import open_log_writer


@dataclass
class SendReport:
    samples: int = 0
    frames: int = 0
    overruns: int = 0
    wall_s: float = 0.0


def sample_frames(
    encoder: Encoder,
    index: int,
    zs: np.ndarray,
    zu: np.ndarray,
    status: np.ndarray,
    present: np.ndarray,
    timestamp: float = 0.0,
) -> list[can.Message]:
    """The SuspAccel frames of one sample (a corner in dropout sends none)."""
    frames = []
    wire_index = index % SAMPLE_INDEX_MODULUS
    for c in range(len(CORNERS)):
        if not present[c] or not (math.isfinite(zs[c]) and math.isfinite(zu[c])):
            continue
        frames.append(
            encoder.encode(
                SUSP_ACCEL_NAMES[c],
                {
                    "SensorStatus": int(status[c]),
                    "SampleIndex": wire_index,
                    "SprungAccel": float(zs[c]),
                    "UnsprungAccel": float(zu[c]),
                },
                timestamp=timestamp,
            )
        )
    return frames


def log_frames(scenario: Scenario, start_index: int = 0) -> Iterator[can.Message]:
    """Every frame of the scenario, timestamped in sample time (for ``--log``)."""
    res = simulate(scenario)
    encoder = Encoder()
    for k in range(res.time.size):
        yield from sample_frames(
            encoder,
            start_index + k,
            res.zs_dd[k],
            res.zu_dd[k],
            res.sensor_status[k],
            res.present[k],
            timestamp=k * TS,
        )


def send_paced(
    bus: can.BusABC,
    scenario: Scenario,
    speedup: float = 1.0,
    start_index: int = 0,
    stop: threading.Event | None = None,
) -> SendReport:
    """Stream the scenario onto ``bus`` at ``speedup`` x real time, on absolute deadlines.

    A sample whose deadline has passed by more than one period when it is due is an
    overrun: it is still sent (the estimator needs every sample), late.

    Raises
    ------
    BusError
        When the bus fails.
    """
    stream = VehicleStream(scenario)
    encoder = Encoder()
    period_ns = round(TS * 1e9 / speedup)
    report = SendReport()
    t0 = time.monotonic_ns()
    for k in range(stream.n_samples):
        if stop is not None and stop.is_set():
            break
        due = t0 + k * period_ns
        now = time.monotonic_ns()
        if now < due:
            time.sleep((due - now) / 1e9)
        elif now - due > period_ns:
            report.overruns += 1
        s = stream.step()
        for frame in sample_frames(
            encoder, start_index + k, s.zs_dd, s.zu_dd, s.status, s.present, timestamp=time.time()
        ):
            try:
                bus.send(frame)
            except BUS_FAULTS as err:
                raise BusError(f"bus fault while sending: {err}") from err
            report.frames += 1
        report.samples += 1
    report.wall_s = (time.monotonic_ns() - t0) / 1e9
    return report


def write_scenario_log(path: str | Path, scenario: Scenario, start_index: int = 0) -> int:
    """Write every frame of the scenario to a log file; returns how many.

    Raises
    ------
    LogFileError
        As :func:`~can_mass.wire.logs.open_log_writer`.
    """
    writer = open_log_writer(path)
    count = 0
    try:
        for frame in log_frames(scenario, start_index):
            writer.on_message_received(frame)
            count += 1
    finally:
        writer.stop()
    return count
