"""The 2-DOF quarter car of the paper's Table I, discretized exactly per damper branch.

Equations of motion (coordinates from the static equilibrium of the *reference*
sprung mass ``m0``, up positive, so gravity only appears through ``ms - m0``)::

    ms zs'' = -ks (zs - zu) - F(v) - (ms - m0) g
    mu zu'' =  ks (zs - zu) + F(v) - ku (zu - zg) - bu (zu' - zg')

with the piecewise-linear damper ``F(v) = c_ext v`` for ``v = zs' - zu' > 0``
(extension) and ``c_cmp v`` otherwise (compression), Table I.

Integration. Between switches the system is linear, so each internal step of
length ``h`` is taken with the *exact* discretization of the branch that holds at
the step start, the road ``zg`` being linear within the step (first-order hold).
A step in which ``v`` changes sign is corrected: the crossing time is placed by
linear interpolation of ``v`` and the impulse the other branch would have applied
after it is added. The damper switches once per crossing, never back and forth
within a step, so it cannot chatter; the energy balance test in
``tests/sim/test_model.py`` checks that no energy is created or lost beyond the
damper's dissipation. The arithmetic is identical whatever the batch size, which
makes streaming and batch runs agree exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import expm

from can_mass.errors import ConfigError
from can_mass.vehicles import AxleProfile, VehicleProfile
from can_mass.vehicles.springs import GRAVITY

FloatArray = NDArray[np.float64]

#: Standard gravity [m/s^2]: the one the spring laws' static deflections use.
G = GRAVITY

#: The paper's sprung mass of one corner [kg] (Table I; the damping ratios 0.24 and 0.74 are
#: quoted at it): the default load of a simulated corner, not a property of the vehicle.
PAPER_CORNER_MASS = 803.0

#: The paper's suspension, from the one place it is written down (the hmmwv profile).
_TABLE_I = VehicleProfile.named("hmmwv").front

#: Damper kinds.
DAMPERS = ("piecewise", "linear")


@dataclass(frozen=True)
class QuarterCarParams:
    """Quarter-car parameters; defaults: the hmmwv profile's axle (the paper's Table I).

    :meth:`from_axle` takes them from any vehicle profile's axle.

    Attributes
    ----------
    ms : float
        Sprung mass [kg] (the nominal value; a scenario sets each corner's own).
    ks : float
        Suspension spring stiffness [N/m].
    mu : float
        Unsprung mass [kg].
    ku : float
        Tire stiffness [N/m].
    bu : float
        Tire damping [N*s/m].
    c_ext : float
        Damping in extension, ``zs' - zu' > 0`` [N*s/m].
    c_cmp : float
        Damping in compression [N*s/m].
    """

    ms: float = PAPER_CORNER_MASS
    ks: float = _TABLE_I.spring_stiffness
    mu: float = _TABLE_I.unsprung_mass
    ku: float = _TABLE_I.tyre_stiffness
    bu: float = _TABLE_I.tyre_damping
    c_ext: float = _TABLE_I.damper_extension
    c_cmp: float = _TABLE_I.damper_compression

    @classmethod
    def from_axle(cls, axle: AxleProfile, ms: float = PAPER_CORNER_MASS) -> QuarterCarParams:
        """One corner of a profile's axle, at sprung mass ``ms`` [kg]."""
        return cls(
            ms=ms,
            ks=axle.spring_stiffness,
            mu=axle.unsprung_mass,
            ku=axle.tyre_stiffness,
            bu=axle.tyre_damping,
            c_ext=axle.damper_extension,
            c_cmp=axle.damper_compression,
        )

    def __post_init__(self) -> None:
        for name in ("ms", "ks", "mu", "ku"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"QuarterCarParams.{name} {value!r} must be > 0")
        for name in ("bu", "c_ext", "c_cmp"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ConfigError(f"QuarterCarParams.{name} {value!r} must be >= 0")

    def damping_ratio(self, c: float, ms: float | None = None) -> float:
        """``c / (2 sqrt(ks ms))``: Table I's 0.24 (extension) and 0.74 (compression)."""
        m = self.ms if ms is None else ms
        return float(c / (2.0 * np.sqrt(self.ks * m)))

    def body_frequency(self, ms: float | None = None) -> float:
        """Undamped body natural frequency ``sqrt(ks / ms) / (2 pi)`` [Hz], wheel held."""
        m = self.ms if ms is None else ms
        return float(np.sqrt(self.ks / m) / (2.0 * np.pi))


def damper_force(v: FloatArray, c_ext: FloatArray | float, c_cmp: FloatArray | float) -> FloatArray:
    """Damper force [N], positive resisting extension: ``c_ext v`` if ``v > 0`` else ``c_cmp v``.

    Parameters
    ----------
    v : ndarray
        Relative velocity ``zs' - zu'`` [m/s].
    """
    return np.asarray(np.where(v > 0.0, c_ext, c_cmp) * v)


def check_integration(damper: str, h: float, linear_damping: float) -> None:
    """The settings every bank checks: a known damper, a step > 0, a damping >= 0."""
    if damper not in DAMPERS:
        raise ConfigError(f"damper {damper!r} must be one of {DAMPERS}")
    if not (np.isfinite(h) and h > 0):
        raise ConfigError(f"internal step h {h!r} s must be > 0")
    if not (np.isfinite(linear_damping) and linear_damping >= 0):
        raise ConfigError(f"linear_damping {linear_damping!r} N*s/m must be >= 0")


def _branch_matrix(p: QuarterCarParams, ms: float, m0: float, c: float, h: float) -> FloatArray:
    """Exact step matrix (4, 7) acting on ``[zs, zu, vs, vu, zg0, zg1, 1]``.

    Continuous system ``y' = A y + B u + Bd u'`` with ``u = [zg, 1]`` linear in the
    step; the augmented exponential ``expm([[A, B, Bd], [0, 0, I], [0, 0, 0]] h)``
    gives ``y1 = Phi y0 + Gu u0 + Gd (u1 - u0) / h``.
    """
    a = np.array(
        [
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [-p.ks / ms, p.ks / ms, -c / ms, c / ms],
            [p.ks / p.mu, -(p.ks + p.ku) / p.mu, c / p.mu, -(c + p.bu) / p.mu],
        ]
    )
    b = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, -(ms - m0) * G / ms], [p.ku / p.mu, 0.0]])
    bd = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [p.bu / p.mu, 0.0]])
    big = np.zeros((8, 8))
    big[:4, :4] = a
    big[:4, 4:6] = b
    big[:4, 6:8] = bd
    big[4:6, 6:8] = np.eye(2)
    e = expm(big * h)
    phi, gu, gd = e[:4, :4], e[:4, 4:6], e[:4, 6:8] / h
    m = np.zeros((4, 7))
    m[:, :4] = phi
    m[:, 4] = gu[:, 0] - gd[:, 0]
    m[:, 5] = gd[:, 0]
    m[:, 6] = gu[:, 1]
    return m


class QuarterCarBank:
    """``N`` independent quarter cars advanced together by exact switched steps.

    Parameters
    ----------
    params : QuarterCarParams
        Shared suspension and tire parameters.
    masses : array_like, shape (N,)
        Initial sprung mass of each car [kg]; also its reference ``m0`` (the
        coordinates are relative to this mass's static equilibrium).
    h : float
        Internal step [s].
    damper : {"piecewise", "linear"}
        Damper law; ``"linear"`` uses ``linear_damping`` in both directions.
    linear_damping : float
        Coefficient [N*s/m] of the linear damper.

    Attributes
    ----------
    w : ndarray, shape (N, 7)
        Work vector ``[zs, zu, vs, vu, zg0, zg1, 1]``; the first four columns are
        the state [m, m, m/s, m/s].
    """

    def __init__(
        self,
        params: QuarterCarParams,
        masses: FloatArray,
        h: float,
        damper: str = "piecewise",
        linear_damping: float = 7000.0,
    ) -> None:
        check_integration(damper, h, linear_damping)
        self.params = params
        self.h = float(h)
        if damper == "linear":
            self.c_ext, self.c_cmp = float(linear_damping), float(linear_damping)
        else:
            self.c_ext, self.c_cmp = params.c_ext, params.c_cmp
        m = np.asarray(masses, dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(m) & (m > 0)):
            bad = float(m[~(np.isfinite(m) & (m > 0))][0])
            raise ConfigError(f"sprung mass {bad!r} kg must be > 0")
        self.n = len(m)
        self.m0 = m.copy()
        self.mass = m.copy()
        self.w = np.zeros((self.n, 7))
        self.w[:, 6] = 1.0
        self._cache: dict[tuple[float, float], FloatArray] = {}
        self._mats = np.zeros((self.n, 8, 7))
        self._inv_ms = 1.0 / m
        for i in range(self.n):
            self._mats[i] = self._pair(m[i], self.m0[i])

    def _pair(self, ms: float, m0: float) -> FloatArray:
        key = (float(ms), float(m0))
        if key not in self._cache:
            self._cache[key] = np.vstack(
                [
                    _branch_matrix(self.params, ms, m0, self.c_ext, self.h),
                    _branch_matrix(self.params, ms, m0, self.c_cmp, self.h),
                ]
            )
        return self._cache[key]

    def set_initial(self, zg: FloatArray) -> None:
        """Rest at static equilibrium on a road at height ``zg`` (N,) [m]."""
        self.w[:, 0] = zg
        self.w[:, 1] = zg
        self.w[:, 2:4] = 0.0

    def set_mass(self, index: int, ms: float) -> None:
        """Change car ``index``'s sprung mass [kg], conserving its momentum.

        Cargo put on or taken off a body moving at ``vs`` leaves ``ms vs``
        unchanged (the cargo was at rest relative to the ground frame only when
        ``vs = 0``; at a stop ``vs`` is the small residual oscillation).
        """
        if not (np.isfinite(ms) and ms > 0):
            raise ConfigError(f"sprung mass {ms!r} kg must be > 0")
        self.w[index, 2] *= self.mass[index] / ms
        self.mass[index] = ms
        self._inv_ms[index] = 1.0 / ms
        self._mats[index] = self._pair(ms, self.m0[index])

    def step(self, zg0: FloatArray, zg1: FloatArray) -> None:
        """Advance every car by ``h`` with the road going linearly from zg0 to zg1 (N,) [m]."""
        w = self.w
        w[:, 4] = zg0
        w[:, 5] = zg1
        ext = w[:, 2] > w[:, 3]
        both = np.matmul(self._mats, w[:, :, None])[:, :, 0]
        y1 = np.where(ext[:, None], both[:, :4], both[:, 4:])
        v1 = y1[:, 2] - y1[:, 3]
        crossed = (v1 > 0.0) != ext
        if self.c_ext != self.c_cmp and crossed.any():
            idx = np.nonzero(crossed)[0]
            v0 = w[idx, 2] - w[idx, 3]
            v1c = v1[idx]
            # Linear v(t): crossing at theta*h; after it the other branch acts on
            # v(t), which grows linearly from 0 to v1: its extra impulse follows.
            theta = v0 / (v0 - v1c)
            rest = (1.0 - theta) * self.h
            dc = np.where(ext[idx], self.c_cmp - self.c_ext, self.c_ext - self.c_cmp)
            impulse = dc * v1c * rest * 0.5
            dvs = -impulse * self._inv_ms[idx]
            dvu = impulse / self.params.mu
            y1[idx, 2] += dvs
            y1[idx, 3] += dvu
            # The velocity change builds up quadratically over `rest`.
            y1[idx, 0] += dvs * rest / 3.0
            y1[idx, 1] += dvu * rest / 3.0
        w[:, :4] = y1

    def accelerations(
        self, y: FloatArray, zg: FloatArray, zg_dot: FloatArray, mass: FloatArray, m0: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """True accelerations and damper force of states ``y`` (..., 4).

        Elementwise only (no BLAS), so the numbers do not depend on the batch shape.

        Returns
        -------
        zs_dd, zu_dd : ndarray
            Sprung and unsprung accelerations [m/s^2], gravity removed.
        force : ndarray
            Damper force F(v) [N].
        """
        p = self.params
        v = y[..., 2] - y[..., 3]
        force = damper_force(v, self.c_ext, self.c_cmp)
        spring = p.ks * (y[..., 0] - y[..., 1])
        zs_dd = (-spring - force - (mass - m0) * G) / mass
        tire = p.ku * (y[..., 1] - zg) + p.bu * (y[..., 3] - zg_dot)
        zu_dd = (spring + force - tire) / p.mu
        return zs_dd, zu_dd, force

    def energy(self, y: FloatArray, zg: FloatArray) -> FloatArray:
        """Mechanical energy [J] relative to the reference equilibrium (``mass == m0``)."""
        p = self.params
        return np.asarray(
            0.5 * self.mass * y[..., 2] ** 2
            + 0.5 * p.mu * y[..., 3] ** 2
            + 0.5 * p.ks * (y[..., 0] - y[..., 1]) ** 2
            + 0.5 * p.ku * (y[..., 1] - zg) ** 2
        )


def free_response(
    params: QuarterCarParams,
    y0: ArrayLike,
    duration: float,
    h: float,
    *,
    damper: str = "piecewise",
    linear_damping: float = 7000.0,
) -> tuple[FloatArray, FloatArray]:
    """Free response on a flat road (zg = 0) from initial states ``y0`` (N, 4).

    Returns
    -------
    t : ndarray, shape (K + 1,)
        Times [s] at every internal step.
    y : ndarray, shape (K + 1, N, 4)
        States ``[zs, zu, vs, vu]``.
    """
    y0 = np.atleast_2d(np.asarray(y0, dtype=np.float64))
    bank = QuarterCarBank(params, np.full(len(y0), params.ms), h, damper, linear_damping)
    bank.w[:, :4] = y0
    k = round(duration / h)
    out = np.empty((k + 1, len(y0), 4))
    out[0] = y0
    zero = np.zeros(len(y0))
    for i in range(k):
        bank.step(zero, zero)
        out[i + 1] = bank.w[:, :4]
    return np.asarray(np.arange(k + 1) * h, dtype=np.float64), out
