"""Timestamped samples at a sensor's own rate onto the estimator's grid of 5 ms (pure numerics).

A vehicle's own accelerometer messages carry no SampleIndex: they come at their own rate
(100, 250, 500 Hz...), with the jitter of their timestamps. Each signal is resampled onto the
grid ``t0 + k * period`` by **linear interpolation** between the two samples around each grid
point, and ``k`` becomes the sample index of the pipeline. Why linear (docs/inputs.md has the
measurements):

* *Causal, with a latency of at most one input period*: a grid point is emitted as soon as the
  first sample after it arrives (10 ms at 100 Hz). A cubic or band-limited interpolator needs
  one to several more samples ahead, for an error that the estimator does not see (below).
* *The same filter on both signals of a corner*: the estimator fits the body's response to the
  axle's motion; interpolating both with the same linear (time-varying only through the
  sampling phase) kernel keeps that relation, so the interpolation's attenuation of the
  signals near the sensor's Nyquist rate largely cancels in the mass.
* *Bounded*: an interpolated value lies between two measured ones, so no overshoot reaches
  the plausibility checks.

Across a gap longer than ``max_gap_s`` nothing is interpolated: the grid points inside it are
left out, and the pipeline bridges or reports the gap as it does for missing SuspAccel frames.
A sample whose timestamp is not after the previous one is dropped and counted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from can_mass.errors import ConfigError

#: Slack [s] for a timestamp on a grid point (float rounding of ``t0 + k * period``).
_ON_GRID_S = 1e-9


@dataclass
class ResampleCounters:
    """What the resampling dropped: samples out of time order, and gaps not interpolated."""

    late: int = 0
    gaps: int = 0


@dataclass
class LinearResampler:
    """One signal's samples ``(t, value)`` onto the grid ``k * period`` (``t`` from ``t0``).

    Parameters
    ----------
    period : float
        Grid period [s] (the estimator's sample time, 0.005).
    max_gap_s : float
        Longest time [s] between two samples that is interpolated across.
    """

    period: float
    max_gap_s: float
    counters: ResampleCounters = field(default_factory=ResampleCounters)
    _t: float | None = None
    _v: float = 0.0

    def __post_init__(self) -> None:
        for name in ("period", "max_gap_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"{name} {value!r} must be a finite number > 0 [s]")

    def push(self, t: float, value: float) -> list[tuple[int, float]]:
        """Take one sample at ``t`` [s from t0]; returns the grid points ``(k, value)`` it
        completes, in order (none, one or several)."""
        prev_t, prev_v = self._t, self._v
        if prev_t is not None and not t > prev_t:
            self.counters.late += 1
            return []
        self._t, self._v = t, value
        k_hi = math.floor((t + _ON_GRID_S) / self.period)
        if prev_t is None:
            # The first sample completes only a grid point it lies on.
            on_grid = abs(t - k_hi * self.period) <= _ON_GRID_S
            return [(k_hi, value)] if on_grid else []
        k_lo = math.floor((prev_t + _ON_GRID_S) / self.period) + 1
        if k_lo > k_hi:
            return []
        span = t - prev_t
        if span > self.max_gap_s:
            self.counters.gaps += 1
            on_grid = abs(t - k_hi * self.period) <= _ON_GRID_S
            return [(k_hi, value)] if on_grid else []
        slope = (value - prev_v) / span
        return [(k, prev_v + slope * (k * self.period - prev_t)) for k in range(k_lo, k_hi + 1)]


class CornerJoin:
    """Pairs the body and the axle value of each grid point of one corner.

    Both come from their own resampler (the same message, or two); a grid point is complete
    when both have it. One whose partner has not come within ``horizon`` grid points is
    dropped (the partner's stream has a gap there).
    """

    def __init__(self, horizon: int = 64) -> None:
        self.horizon = horizon
        self._pending: dict[int, list[float | None]] = {}
        self._newest = -(1 << 62)

    def add(self, kind: int, k: int, value: float) -> tuple[int, float, float] | None:
        """``kind`` 0 body, 1 axle; returns ``(k, body, axle)`` once both are there."""
        slot = self._pending.setdefault(k, [None, None])
        slot[kind] = value
        if k > self._newest:
            self._newest = k
            stale = [j for j in self._pending if j < k - self.horizon]
            for j in stale:
                del self._pending[j]
        body, axle = slot
        if body is None or axle is None:
            return None
        del self._pending[k]
        return k, body, axle


def resample_series(
    times: list[float], values: list[float], period: float, max_gap_s: float
) -> tuple[list[int], list[float]]:
    """A whole series at once through :class:`LinearResampler` (tools and tests)."""
    resampler = LinearResampler(period, max_gap_s)
    ks: list[int] = []
    out: list[float] = []
    for t, v in zip(times, values, strict=True):
        for k, value in resampler.push(t, v):
            ks.append(k)
            out.append(value)
    return ks, out


__all__ = ["CornerJoin", "LinearResampler", "ResampleCounters", "resample_series"]
