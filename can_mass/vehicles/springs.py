"""A suspension spring's law: force against deflection, with bump and rebound stops.

The deflection ``s`` [m] is the spring's compression from its free length (``s > 0``: the
spring is shorter than free, it pushes the body up with ``F(s) > 0``); the sprung load of a
corner at rest sits at the static deflection ``F(s_static) = m g``. A profile gives the law
as a table ``spring_force = [[s, F], ...]`` from full rebound to full bump (docs/vehicle.md),
or as one rate (``spring_stiffness``, ``F = k s``). Between the table's points the force is
linear (so the simulator's force is exactly the table's), beyond its ends it goes on with the
end segments' rates. The stops add a linear spring of their own stiffness beyond their
deflection: the bump stop where ``s > bump deflection``, the rebound stop (pulling the body
down) where ``s < rebound deflection``.

The local rate ``k(s) = dF/ds`` that an estimator linearizes with is the segments' rates
interpolated between the segments' midpoints: continuous in ``s`` (a table's own slope would
jump at every point, and so would an estimate that uses it), and equal to the rate on a
straight table.

This module is part of the ``vehicles`` leaf: numpy and the error hierarchy only.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Standard gravity [m/s^2]: the one definition (the simulator's ``can_mass.sim.model.G``
#: is this), so that a spring law's static deflection is the simulator's.
GRAVITY = 9.80665

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SpringLaw:
    """Force against deflection of one corner's spring, at the wheel.

    Attributes
    ----------
    points : tuple of (float, float)
        ``(deflection [m], force [N])`` from full rebound to full bump, deflection strictly
        increasing, force strictly increasing; at least 2 points.
    bump_stop, rebound_stop : (float, float) or None
        ``(deflection [m], stiffness [N/m])``: the stop touches at that deflection (on the same
        axis as ``points``) and adds ``stiffness`` beyond it.
    """

    points: tuple[tuple[float, float], ...]
    bump_stop: tuple[float, float] | None = None
    rebound_stop: tuple[float, float] | None = None

    @classmethod
    def linear(
        cls,
        stiffness: float,
        bump_stop: tuple[float, float] | None = None,
        rebound_stop: tuple[float, float] | None = None,
    ) -> SpringLaw:
        """``F = k s`` (the two points ``(0, 0)`` and ``(1 m, k)``), with optional stops."""
        return cls(((0.0, 0.0), (1.0, float(stiffness))), bump_stop, rebound_stop)

    def without_stops(self) -> SpringLaw:
        """The same table with no stops."""
        return SpringLaw(self.points)

    @cached_property
    def _s(self) -> FloatArray:
        return np.array([p[0] for p in self.points], dtype=np.float64)

    @cached_property
    def _f(self) -> FloatArray:
        return np.array([p[1] for p in self.points], dtype=np.float64)

    @property
    def is_linear(self) -> bool:
        """True for one rate through the origin and no stops (then ``F = k s`` exactly)."""
        s, f = self._s, self._f
        rates = np.diff(f) / np.diff(s)
        through_origin = bool(np.isclose(f[0] - rates[0] * s[0], 0.0, atol=1e-9 * abs(f[-1])))
        return (
            self.bump_stop is None
            and self.rebound_stop is None
            and bool(np.all(rates == rates[0]))
            and through_origin
        )

    #: How far beyond the table the knots of :meth:`force` reach [m] (clamped beyond).
    REACH = 10.0

    @cached_property
    def _knots(self) -> tuple[FloatArray, FloatArray]:
        """The whole law as one piecewise-linear table: the points, the stops' corners and two
        far knots on the end rates (one ``np.interp`` per call, the simulator's every step)."""
        s = [*self._s, self._s[0] - self.REACH, self._s[-1] + self.REACH]
        s += [stop[0] for stop in (self.bump_stop, self.rebound_stop) if stop is not None]
        knots = np.unique(np.array(s, dtype=np.float64))
        return knots, self._force_exact(knots)

    def force(self, deflection: ArrayLike) -> FloatArray:
        """``F(s)`` [N], any shape (elementwise)."""
        knots, values = self._knots
        return np.asarray(np.interp(np.asarray(deflection, dtype=np.float64), knots, values))

    def _force_exact(self, deflection: ArrayLike) -> FloatArray:
        """``F(s)`` from its definition (the table, its end rates, the stops)."""
        s = np.asarray(deflection, dtype=np.float64)
        pts, fs = self._s, self._f
        lo_rate = (fs[1] - fs[0]) / (pts[1] - pts[0])
        hi_rate = (fs[-1] - fs[-2]) / (pts[-1] - pts[-2])
        out = np.interp(s, pts, fs)
        out = out + np.where(s < pts[0], (s - pts[0]) * lo_rate, 0.0)
        out = out + np.where(s > pts[-1], (s - pts[-1]) * hi_rate, 0.0)
        if self.bump_stop is not None:
            at, k = self.bump_stop
            out = out + k * np.maximum(s - at, 0.0)
        if self.rebound_stop is not None:
            at, k = self.rebound_stop
            out = out - k * np.maximum(at - s, 0.0)
        return np.asarray(out)

    def stiffness(self, deflection: ArrayLike) -> FloatArray:
        """The local rate ``k(s)`` [N/m] (continuous: the segments' rates interpolated between
        their midpoints), plus the stops' where they touch."""
        s = np.asarray(deflection, dtype=np.float64)
        pts, fs = self._s, self._f
        rates = np.diff(fs) / np.diff(pts)
        mids = 0.5 * (pts[1:] + pts[:-1])
        out = np.interp(s, mids, rates)
        if self.bump_stop is not None:
            at, k = self.bump_stop
            out = out + np.where(s > at, k, 0.0)
        if self.rebound_stop is not None:
            at, k = self.rebound_stop
            out = out + np.where(s < at, k, 0.0)
        return np.asarray(out)

    def stiffness_slope(self, deflection: ArrayLike) -> FloatArray:
        """``dk/ds`` [N/m^2] of :meth:`stiffness` (the stops' steps left out)."""
        s = np.asarray(deflection, dtype=np.float64)
        pts, fs = self._s, self._f
        rates = np.diff(fs) / np.diff(pts)
        mids = 0.5 * (pts[1:] + pts[:-1])
        if mids.size < 2:
            return np.zeros_like(s)
        slopes = np.diff(rates) / np.diff(mids)
        seg = np.clip(np.searchsorted(mids, s) - 1, 0, slopes.size - 1)
        inside = (s > mids[0]) & (s < mids[-1])
        return np.asarray(np.where(inside, slopes[seg], 0.0))

    def static_deflection(self, force: ArrayLike) -> FloatArray:
        """The deflection ``s`` with ``F(s) = force`` [m] (F is strictly increasing), any shape."""
        target = np.asarray(force, dtype=np.float64)
        pts = self._s
        span = float(pts[-1] - pts[0])
        lo = np.full(target.shape, pts[0] - span)
        hi = np.full(target.shape, pts[-1] + span)
        while np.any(self.force(lo) > target):
            lo = np.where(self.force(lo) > target, lo - 4.0 * span, lo)
        while np.any(self.force(hi) < target):
            hi = np.where(self.force(hi) < target, hi + 4.0 * span, hi)
        for _ in range(64):  # bisection to below 1e-15 of the bracket: F is only piecewise smooth
            mid = 0.5 * (lo + hi)
            below = self.force(mid) < target
            lo = np.where(below, mid, lo)
            hi = np.where(below, hi, mid)
        return np.asarray(0.5 * (lo + hi))

    def sag_rate(self, load_kg: ArrayLike) -> FloatArray:
        """``ds/dm`` [m/kg] of the static deflection: ``g / F'(s)``, ``F'`` the slope of the
        segment the static deflection lies on (the table's own, not the smoothed rate)."""
        s = self.static_deflection(np.asarray(load_kg, dtype=np.float64) * GRAVITY)
        knots, values = self._knots
        seg = np.clip(np.searchsorted(knots, s) - 1, 0, knots.size - 2)
        slope = (values[seg + 1] - values[seg]) / (knots[seg + 1] - knots[seg])
        return np.asarray(GRAVITY / slope)

    def stiffness_at_load(self, load_kg: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The local rate at the static deflection of a sprung load, and its derivative by the
        load: ``k(s)`` with ``F(s) = m g``, and ``dk/dm = k'(s) ds/dm`` [N/m, N/m/kg]."""
        mass = np.asarray(load_kg, dtype=np.float64)
        s = self.static_deflection(mass * GRAVITY)
        return self.stiffness(s), self.stiffness_slope(s) * self.sag_rate(mass)


__all__ = ["GRAVITY", "SpringLaw"]
