"""A vehicle's own accelerometer frames in, the estimator's samples out.

    can.Message -> VehicleSignalChecker (the vehicle DBC's length, checksum, counter, ranges)
                -> LinearResampler per signal (timestamps -> the 5 ms grid, core/resample.py)
                -> CornerJoin (body and axle of a grid point) -> (corner, index, zu, zs)

The node (:class:`~can_mass.core.node.EstimatorNode`) hands every frame here first when the
vehicle profile has ``[inputs]``; what comes out enters the same plausibility checks and
pipeline as the SuspAccel samples, with the grid index as SampleIndex. The grid starts at
the first input frame's timestamp. Sample time is then the frames' own timestamps (the
log's, or the receiving interface's), never the clock of the process.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import can

from can_mass.core.resample import CornerJoin, LinearResampler, ResampleCounters
from can_mass.errors import ConfigError
from can_mass.vehicles.inputs import VehicleInputs
from can_mass.wire.bus import CanFilter, exact_filters
from can_mass.wire.codec import FrameStats
from can_mass.wire.dbc import SAMPLE_INDEX_MODULUS, SAMPLE_PERIOD_S
from can_mass.wire.vehicle_signals import VehicleSignalChecker

#: Gap [input periods] still interpolated across: one lost frame is, two are not.
MAX_GAP_PERIODS = 2.5
#: Input period [s] assumed where the DBC gives no GenMsgCycleTime.
DEFAULT_PERIOD_S = 0.01


@dataclass(frozen=True)
class InputSamples:
    """What one input frame gave: whether it was accepted, and the grid samples it completed,
    ``(corner, sample index modulo 2**16, zu, zs)`` [m/s^2]."""

    accepted: bool
    samples: tuple[tuple[int, int, float, float], ...] = ()


class VehicleInputAdapter:
    """See the module docstring.

    Parameters
    ----------
    inputs : VehicleInputs
        The profile's ``[inputs]`` (its DBCs are loaded here).
    sample_time : float
        The estimator's sample time [s].
    speedup : float
        Sample time runs this many times faster than the timestamps (a sped-up simulator).
    max_gap_s : float, optional
        Longest gap interpolated across [s of sample time]; default 2.5 periods of the
        slowest input message.
    """

    def __init__(
        self,
        inputs: VehicleInputs,
        sample_time: float = SAMPLE_PERIOD_S,
        speedup: float = 1.0,
        max_gap_s: float | None = None,
    ) -> None:
        if not (math.isfinite(speedup) and speedup > 0):
            raise ConfigError(f"input speedup {speedup!r} must be a finite number > 0")
        self.speedup = float(speedup)
        self.checker = VehicleSignalChecker(inputs)
        if max_gap_s is None:
            periods = [p or DEFAULT_PERIOD_S for p in self.checker.cycle_times_s()]
            max_gap_s = max(MAX_GAP_PERIODS * max(periods), 2.0 * sample_time)
        self.counters = ResampleCounters()
        self._streams = [
            [LinearResampler(sample_time, max_gap_s, self.counters) for _ in range(2)]
            for _ in range(4)
        ]
        self._joins = [CornerJoin() for _ in range(4)]
        self.t0: float | None = None

    @property
    def stats(self) -> FrameStats:
        """The input frames' counts by class (and lost), as the ICD checker's."""
        return self.checker.total

    def counts(self) -> dict[str, int]:
        """The resampler's own counts: ``input_late`` and ``input_gaps``."""
        return {f"input_{k}": v for k, v in asdict(self.counters).items()}

    def can_filters(self) -> list[CanFilter]:
        """Filters for exactly the input messages (11-bit and 29-bit IDs)."""
        ids = self.checker.frame_ids
        return exact_filters([f for f, ext in ids if not ext]) + exact_filters(
            [f for f, ext in ids if ext], extended=True
        )

    def receive(self, msg: can.Message) -> InputSamples | None:
        """One frame: None if it is no input frame; else what it gave (never raises)."""
        reading = self.checker.check(msg)
        if reading is None:
            return None
        if reading.values is None:
            return InputSamples(False)
        if self.t0 is None:
            self.t0 = reading.timestamp
        t = (reading.timestamp - self.t0) * self.speedup
        out = []
        for corner, kind, value in reading.values:
            join = self._joins[corner]
            for k, v in self._streams[corner][kind].push(t, value):
                done = join.add(kind, k, v)
                if done is not None:
                    _, zs, zu = done
                    out.append((corner, k % SAMPLE_INDEX_MODULUS, zu, zs, k))
        out.sort(key=lambda s: s[4])
        return InputSamples(True, tuple(s[:4] for s in out))


def combined_stats(*stats: FrameStats) -> FrameStats:
    """The sum of several checkers' counts (the ICD's and the vehicle's)."""
    out = FrameStats()
    for s in stats:
        out.counts = [a + b for a, b in zip(out.counts, s.counts, strict=True)]
        out.lost += s.lost
    return out


__all__ = ["InputSamples", "VehicleInputAdapter", "combined_stats"]
