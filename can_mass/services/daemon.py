"""The estimator daemon: an :class:`~can_mass.core.node.EstimatorNode` on a live bus.

The node is clock-free; the daemon brings the bus, the clock and persistence: it hands
each received frame to the node with the time it arrived, sends what the node returns,
ticks the node while the sensors are silent, and saves the node's state every few
seconds and at the end (see :mod:`can_mass.core.state` for what is saved).

Under a storm it keeps its own pace: no message goes out more often than its ICD cycle
(:class:`~can_mass.services.pacing.SendPacer`), and falling behind is counted in
EstimatorDiag.Overruns (:meth:`EstimatorDaemon.on_message_received` says when).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import can

from can_mass.core.node import EstimatorNode
from can_mass.core.state import StateStore
from can_mass.errors import BusError, StateFileError
from can_mass.services.pacing import SendPacer
from can_mass.services.receive import ReceiveLoop
from can_mass.wire.bus import BUS_FAULTS, close_bus, open_bus_waiting
from can_mass.wire.codec import decode_reference, rounded_values
from can_mass.wire.dbc import (
    CORNERS,
    MASS_EST_IDS,
    MESSAGE_IDS,
    SAMPLE_PERIOD_S,
    VEHICLE_MASS_ID,
    EstStatus,
)

log = logging.getLogger(__name__)

_NAME_OF_ID = {fid: name for name, fid in MESSAGE_IDS.items()}
#: Seconds between two INFO lines of :meth:`EstimatorDaemon.log_status`.
STATUS_EVERY_S = 60.0
#: An estimate sent later than this [s] after the frame that completed it is an overrun
#: (the MassEst cycle: by then the next estimate is due).
BACKLOG_S = 0.1
#: Latencies kept between two calls of :meth:`EstimatorDaemon.stats` (a bound, not a need).
_RECENT_MAX = 100_000
#: A frame timestamp within this [s] of the wall clock is a time of this machine's clock.
_WALL_CLOCK_WINDOW_S = 60.0


@dataclass
class DaemonReport:
    frames: int = 0  # received, from the receive loop's count at the end of a run
    sent: int = 0  # frames sent (a frame the pacer replaced never was)
    # The most recent latencies only: a daemon runs for months.
    latencies_s: deque[float] = field(default_factory=lambda: deque(maxlen=100_000))
    latency_count: int = 0  # every latency ever appended (a reader takes the new ones)
    resumed: bool = False
    send_errors: int = 0
    held_back: int = 0  # frames replaced by a newer one while waiting for their cycle


@dataclass(frozen=True)
class Published:
    """An estimate as the daemon last sent it, decoded from its frame (None: not available)."""

    status: str
    mass: float | None
    std: float | None


@dataclass(frozen=True)
class DaemonStatus:
    """What a running daemon has done, at one instant (for the log line and metrics).

    Counts are cumulative; :func:`rates` turns two snapshots into frames per second.
    """

    at_s: float  # time.monotonic()
    frames_in: int
    frames_out: int
    rx_by_message: dict[str, int]
    counters: dict[str, int]  # the EstimatorDiag counters
    corners: tuple[Published | None, ...]  # FL, FR, RL, RR; None before the first frame
    vehicle: Published | None
    last_frame_age_s: float | None  # None before the first frame


def rates(before: DaemonStatus, after: DaemonStatus) -> tuple[float, float]:
    """Frames per second received and sent between two snapshots."""
    dt = after.at_s - before.at_s
    if dt <= 0:
        return 0.0, 0.0
    return (
        (after.frames_in - before.frames_in) / dt,
        (after.frames_out - before.frames_out) / dt,
    )


def status_line(before: DaemonStatus, after: DaemonStatus) -> str:
    """One line for people: rates, the fault counters that are not 0, the estimates."""
    rx, tx = rates(before, after)
    faults = {k: v for k, v in after.counters.items() if k not in ("RxFrames", "Overruns") and v}
    faults["Overruns"] = after.counters.get("Overruns", 0)
    parts = [f"{rx:.0f} frames/s in, {tx:.0f}/s out"]
    parts.append("faults " + (", ".join(f"{k} {v}" for k, v in faults.items())))
    estimates = []
    for name, pub in zip(CORNERS, after.corners, strict=True):
        estimates.append(f"{name} {_shown(pub)}")
    estimates.append(f"total {_shown(after.vehicle)}")
    parts.append("; ".join(estimates))
    return " | ".join(parts)


def _shown(pub: Published | None) -> str:
    if pub is None:
        return "-"
    mass = "n/a" if pub.mass is None else f"{pub.mass:.1f}"
    std = "" if pub.std is None else f" +/- {pub.std:.1f}"
    return f"{mass}{std} kg {pub.status}"


def _published(frame: can.Message | None, mass: str, std: str) -> Published | None:
    if frame is None:
        return None
    values = rounded_values(
        frame.arbitration_id, decode_reference(frame.arbitration_id, frame.data)
    )
    status = values.get("EstStatus")
    return Published(
        status=EstStatus(status).name if isinstance(status, int) else str(status),
        mass=_number(values.get(mass)),
        std=_number(values.get(std)),
    )


def _number(value: object) -> float | None:
    return float(value) if isinstance(value, int | float) else None


class EstimatorDaemon(can.Listener):
    """The live loop around an :class:`EstimatorNode`: bus, clock, persistence.

    A :class:`can.Listener` of the :class:`~can_mass.services.receive.ReceiveLoop` that
    :meth:`run` drives; :attr:`loop` is there for more listeners and periodic callbacks
    (a metrics exporter, a watchdog) before :meth:`run`.

    ``send_speedup``: the sensors run this many times faster than real time, so each
    message may go out that many times per ICD cycle (:class:`SendPacer`); None: unpaced.
    """

    #: Consecutive failed sends after which the bus counts as gone.
    MAX_SEND_ERRORS = 50

    def __init__(
        self,
        bus: can.BusABC,
        node: EstimatorNode,
        store: StateStore | None = None,
        save_every_s: float = 5.0,
        poll_s: float = 0.02,
        send_speedup: float | None = 1.0,
        reopen: Callable[[], can.BusABC] | None = None,
    ) -> None:
        self.bus = bus
        self._given_bus = bus
        #: Opens the bus again after it failed (a bus server restarted or dropped this
        #: client); None: a failed bus ends :meth:`run` with BusError.
        self.reopen = reopen
        #: Times the bus was lost and opened again.
        self.reconnects = 0
        self.node = node
        self.store = store
        self.save_every_s = save_every_s
        self.save_failed = False
        self.save_error: str | None = None
        self.report = DaemonReport()
        self._send_errors_in_row = 0
        self._last_read_at = 0.0
        #: The last frame sent of each ID (the estimates as they went out).
        self.last_sent: dict[int, can.Message] = {}
        self._receive = node.receive
        # None: unpaced, for tests and benchmarks that feed frames faster than any bus.
        self.pacer = None if send_speedup is None else SendPacer(send_speedup)
        self._recent: list[float] = []  # latencies since the last stats()
        self._slices_cut = 0
        self.loop = ReceiveLoop(bus, [self], gather_s=poll_s)
        self.loop.every(0.0, self._tick)
        self.loop.every(save_every_s, lambda now: self.save())
        self._status_before: DaemonStatus | None = None
        self._also: Callable[[str], object] | None = None

    def resume(self) -> str:
        """Restore the saved state if there is a usable one; returns what happened, in one
        line (a line that starts with ``warning:`` when a state was set aside or kept)."""
        if self.store is None:
            return "no state file"
        store = self.store
        removed = store.remove_stale_temporaries()
        tidied = (
            f" (removed {len(removed)} temporary files of unfinished saves)" if removed else ""
        )
        try:
            state = store.load()
            if state is None:
                return f"no saved state at {store.path}; starting fresh{tidied}"
            self.node.load_state_dict(state)
        except StateFileError as err:
            try:
                moved = store.set_aside()
            except StateFileError as aside:
                # Keep the evidence and do not overwrite it: estimate on without saving.
                self.store = None
                return f"warning: {err}; {aside}; starting fresh without saving state{tidied}"
            if moved is None:
                return (
                    f"warning: {err}; nothing was moved aside ({store.path} is not a "
                    f"regular file); starting fresh{tidied}"
                )
            return f"warning: {err}; moved it to {moved}; starting fresh{tidied}"
        self.report.resumed = True
        k = self.node.pipeline.counters.samples
        return f"resumed from {store.path} ({k} samples processed before){tidied}"

    def save(self) -> None:
        """Save the state; a failure is logged once and estimation goes on.

        :attr:`save_error` holds the reason of the last failed save (None after a good
        one), so that the end of a run can say whether the state was saved.
        """
        if self.store is None:
            return
        try:
            self.store.save(self.node.state_dict())
        except StateFileError as err:
            if not self.save_failed:
                log.warning("warning: %s; estimating on without saving", err)
            self.save_failed = True
            self.save_error = str(err)
        else:
            self.save_failed = False
            self.save_error = None

    @property
    def last_frame_at(self) -> float | None:
        """:func:`time.monotonic` of the last frame received; None before the first."""
        return self._last_read_at or None

    @property
    def last_sensor_frame_at(self) -> float | None:
        """:func:`time.monotonic` of the last sensor frame the node took (SuspAccel with a
        good E2E check); None before the first. Other IDs, and bad frames, do not count."""
        return self.node.last_sensor_at

    def status(self, now: float | None = None) -> DaemonStatus:
        """A snapshot of the counts and the estimates as last sent (see DaemonStatus).

        Call it from the thread that runs :meth:`run` (a periodic callback of
        :attr:`loop`): the node is not locked.
        """
        now = time.monotonic() if now is None else now
        checker = self.node.checker
        last = self.last_frame_at
        return DaemonStatus(
            at_s=now,
            frames_in=self.loop.stats.frames,
            frames_out=self.report.sent,
            rx_by_message={
                _NAME_OF_ID[fid]: checker.stats(fid).received for fid in checker.frame_ids
            },
            counters=self.node.diag_counters(),
            corners=tuple(
                _published(self.last_sent.get(fid), "SprungMass", "MassStd") for fid in MASS_EST_IDS
            ),
            vehicle=_published(self.last_sent.get(VEHICLE_MASS_ID), "TotalMass", "TotalMassStd"),
            last_frame_age_s=None if last is None else now - last,
        )

    def log_status(self, now: float | None = None) -> str:
        """Log one INFO line (rates since the last one, faults, estimates); returns it."""
        after = self.status(now)
        before = self._status_before or after
        self._status_before = after
        line = status_line(before, after)
        log.info("%s", line)
        if self._also is not None:
            self._also(line)
        return line

    def watch(
        self, every_s: float = STATUS_EVERY_S, also: Callable[[str], object] | None = None
    ) -> None:
        """:meth:`log_status` every ``every_s`` of the run, each line also to ``also``
        (systemd's STATUS, say); the first line's rates count from now."""
        self._status_before = self.status()
        self._also = also
        self.loop.every(every_s, self.log_status)

    def run(self, stop: threading.Event, duration_s: float | None = None) -> DaemonReport:
        """Serve until ``stop`` is set (or ``duration_s`` passes); saves state at the end.

        Frames gather for ``poll_s`` between wake-ups (see
        :mod:`~can_mass.services.receive`): one wake-up per frame costs more CPU than the
        estimator itself. The price is at most ``poll_s`` of added latency, well inside
        the 100 ms between estimate frames.
        """
        self._receive = self.node.receive
        given = self._given_bus
        end = None if duration_s is None else time.monotonic() + duration_s
        try:
            while True:
                left = None if end is None else max(0.0, end - time.monotonic())
                try:
                    self.loop.run(stop, left)
                    break
                except BusError as err:
                    if self.reopen is None:
                        raise
                    if not self._reconnect(err, stop, end):
                        break  # stopped, or the run's time is up, while it was away
        finally:
            if self.bus is not given:  # opened by _reconnect: closed here
                close_bus(self.bus)
            self.report.frames = self.loop.stats.frames
            self.report.held_back = 0 if self.pacer is None else self.pacer.skipped
            self.save()
        return self.report

    def _reconnect(self, lost: BusError, stop: threading.Event, end: float | None) -> bool:
        """Open the bus again with back-off (:func:`~can_mass.wire.bus.open_bus_waiting`)
        until it answers, ``stop`` is set or ``end`` passes; logs the loss and the return.
        False: stopped or out of time first. Raises BusError when opening fails for a
        reason that does not pass (:func:`~can_mass.wire.bus.retryable`)."""
        log.warning("warning: %s; reconnecting", lost)
        t0 = time.monotonic()
        if self.bus is not self._given_bus:
            close_bus(self.bus)  # one _reconnect opened; the caller closes its own
        timeout = None if end is None else max(0.0, end - t0)
        try:
            bus = open_bus_waiting(self.reopen, timeout, stop=stop)  # type: ignore[arg-type]
        except BusError as err:
            if stop.is_set() or (end is not None and time.monotonic() >= end):
                log.warning("warning: the bus is not back (%s); stopping", err)
                return False
            raise
        self.bus = self.loop.bus = bus
        self._send_errors_in_row = 0
        self.reconnects += 1
        log.warning(
            "warning: reconnected to %s after %.1f s (reconnect %d)",
            bus.channel_info,
            time.monotonic() - t0,
            self.reconnects,
        )
        return True

    def on_message_received(self, msg: can.Message) -> None:
        """Hand one frame to the node and send what it returns (paced).

        An overrun (EstimatorDiag.Overruns) is a frame that took longer than its 5 ms
        sample period to handle, an estimate sent more than :data:`BACKLOG_S` after the
        frame that completed it (the frames waited in a backlog), or a receive slice
        that ended with frames still queued (see :meth:`_tick`).
        """
        now = self._last_read_at = time.monotonic()
        out = self._receive(msg, now)
        if out:
            report = self.report
            for frame in out:
                self._emit(frame, now)
            done = time.monotonic()
            latency = _latency(msg, now, done)
            report.latencies_s.append(latency)
            report.latency_count += 1
            if len(self._recent) < _RECENT_MAX:
                self._recent.append(latency)
            if latency > BACKLOG_S:
                self.node.overruns += 1
        else:
            done = time.monotonic()
        if done - now > SAMPLE_PERIOD_S:
            self.node.overruns += 1

    def stats(self) -> dict[str, float | int]:
        """Figures since the last call, for a periodic stats line: frames, estimate
        latency (median, p99, max [ms]), and the EstimatorDiag counters so far."""
        recent, self._recent = sorted(self._recent), []
        out: dict[str, float | int] = {
            "frames": self.loop.stats.frames,
            "sent": self.report.sent,
            "held_back": 0 if self.pacer is None else self.pacer.skipped,
            "estimates": len(recent),
        }
        if recent:
            out["latency_median_ms"] = 1e3 * recent[len(recent) // 2]
            out["latency_p99_ms"] = 1e3 * recent[min(len(recent) - 1, int(0.99 * len(recent)))]
            out["latency_max_ms"] = 1e3 * recent[-1]
        out.update(self.node.diag_counters())
        out.update(self.node.foreign)
        # What became of the commands (issue 21): a flood shows as cmd_rate_limited.
        out.update({f"cmd_{k}": v for k, v in self.node.cmd_results.items()})
        return out

    def _tick(self, now: float) -> None:
        # With frames still queued, the bus has not been silent since the last frame read:
        # the node judges silence on the time that frame was read, not on the backlog.
        cut = self.loop.stats.slices_cut
        if cut != self._slices_cut:
            self.node.overruns += cut - self._slices_cut
            self._slices_cut = cut
        if self.pacer is not None:  # first: what waits is older than what the tick makes
            for frame in self.pacer.due(now):
                self._send(frame)
        out = self.node.tick(self._last_read_at if self.loop.backlog else now)
        for frame in out:
            self._emit(frame, now)

    def _emit(self, frame: can.Message, now: float) -> None:
        """Send ``frame`` now, or hold it until its message's cycle allows (the pacer)."""
        if self.pacer is None or self.pacer.offer(frame, now):
            self._send(frame)

    def _send(self, frame: can.Message) -> None:
        """Send one frame; a transient failure (a full TX queue) is counted, not fatal."""
        try:
            self.bus.send(frame)
            self.last_sent[frame.arbitration_id] = frame
        except BUS_FAULTS:
            self.report.send_errors += 1
            self._send_errors_in_row += 1
            if self._send_errors_in_row >= self.MAX_SEND_ERRORS:
                raise
            return
        self._send_errors_in_row = 0
        self.report.sent += 1


def _latency(msg: can.Message, received: float, sent: float) -> float:
    """Seconds from the frame that completed a sample to its estimate frames on the bus.

    From the frame's own timestamp when it is a time of this machine's wall clock (the
    simulator stamps frames when it sends them, the virtual and remote buses when they
    carry them), so the transport and any backlog are included; else from when the
    daemon took the frame in.
    """
    age = time.time() - msg.timestamp
    if 0.0 <= age < _WALL_CLOCK_WINDOW_S:
        return age
    return sent - received
