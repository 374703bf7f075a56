"""The vehicle simulator as a sender: SuspAccel frames at 200 Hz, on a bus or to a log.

Four corners of the quarter-car simulator (:mod:`can_mass.sim`) are sampled every 5 ms
and encoded as SuspAccel_FL/FR/RL/RR (ICD v1). :func:`send_paced` paces them against
absolute deadlines so the stream does not drift, ``speedup`` times faster than real
time; :func:`write_scenario_log` writes them to a log as fast as the machine allows.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import can
import numpy as np

from can_mass.errors import BusError
from can_mass.sim import TS, Scenario, SimSample, VehicleStream, simulate
from can_mass.wire.bus import BUS_FAULTS, close_bus, one_line, open_bus_waiting
from can_mass.wire.codec import Encoder
from can_mass.wire.dbc import CORNERS, SAMPLE_INDEX_MODULUS, SUSP_ACCEL_NAMES
from can_mass.wire.logs import open_log_writer

log = logging.getLogger(__name__)


@dataclass
class SendReport:
    samples: int = 0
    frames: int = 0
    overruns: int = 0
    wall_s: float = 0.0
    reconnects: int = 0  # times the bus was lost and opened again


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
    reopen: Callable[[], can.BusABC] | None = None,
    framer: Callable[[SimSample, float], list[can.Message]] | None = None,
) -> SendReport:
    """Stream the scenario onto ``bus`` at ``speedup`` x real time, on absolute deadlines.

    ``framer`` makes each sample's frames from it and the wall time (default: the ICD's
    SuspAccel frames; a vehicle's own messages: :mod:`can_mass.services.vehicle_frames`).

    A sample whose deadline has passed by more than one period when it is due is an
    overrun: it is still sent (the estimator needs every sample), late.

    When the bus fails and ``reopen`` is given, it is opened again with back-off (a bus
    server restarted or dropped this client), logged, and the frame that failed is sent
    again; the simulated vehicle waits meanwhile (its deadlines move by the time the
    bus was away), so no sample is lost and none is sent in a burst. Buses opened here
    are closed here; ``bus`` stays the caller's.

    Raises
    ------
    BusError
        When the bus fails and there is no ``reopen``, or it cannot be opened again.
    """
    stream = VehicleStream(scenario)
    encoder = Encoder()
    period_ns = round(TS * 1e9 / speedup)
    report = SendReport()
    sender = _ReconnectingSender(bus, reopen, stop)
    t0 = start_ns = time.monotonic_ns()
    try:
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
            frames = (
                framer(s, time.time())
                if framer is not None
                else sample_frames(
                    encoder, start_index + k, s.zs_dd, s.zu_dd, s.status, s.present, time.time()
                )
            )
            for frame in frames:
                away_ns = sender.send(frame)
                if away_ns is None:  # stopped while the bus was away
                    break
                t0 += away_ns
                report.frames += 1
            else:
                report.samples += 1
                continue
            break
    finally:
        sender.close()
    report.reconnects = sender.reconnects
    report.wall_s = (time.monotonic_ns() - start_ns) / 1e9
    return report


class _ReconnectingSender:
    """Sends on a bus, and opens it again with back-off when it fails (``reopen``)."""

    def __init__(
        self,
        bus: can.BusABC,
        reopen: Callable[[], can.BusABC] | None,
        stop: threading.Event | None,
    ) -> None:
        self.bus = bus
        self.reopen = reopen
        self.stop = stop
        self.reconnects = 0
        self._own = False  # self.bus was opened here (and is closed here)

    def send(self, frame: can.Message) -> int | None:
        """Send ``frame``; the nanoseconds spent getting the bus back (0: none), None
        when stopped while it was away."""
        away_ns = 0
        while True:
            try:
                self.bus.send(frame)
                return away_ns
            except BUS_FAULTS as err:
                if self.reopen is None:
                    raise BusError(f"bus fault while sending: {err}") from err
                t0 = time.monotonic_ns()
                if not self._reconnect(err, self.reopen):
                    return None
                away_ns += time.monotonic_ns() - t0

    def _reconnect(self, err: BaseException, reopen: Callable[[], can.BusABC]) -> bool:
        log.warning("warning: bus fault while sending (%s); reconnecting", one_line(err))
        self.close()
        t0 = time.monotonic()
        try:
            self.bus = open_bus_waiting(reopen, None, stop=self.stop)
        except BusError:
            if self.stop is not None and self.stop.is_set():
                return False
            raise
        self._own = True
        self.reconnects += 1
        log.warning(
            "warning: reconnected to %s after %.1f s", self.bus.channel_info, time.monotonic() - t0
        )
        return True

    def close(self) -> None:
        if self._own:
            close_bus(self.bus)
            self._own = False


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
