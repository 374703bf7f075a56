"""Base-excitation recursive-least-squares baseline (the paper's Fig. 10, its ref. [1]).

Pence, Fathy and Stein (ACC 2009) estimate the sprung mass from the force balance of the
sprung mass, the paper's Eq. (1) written with the measured sprung acceleration,

    m_s zs'' + b_s x' = -k_s x ,        x = zs - zu ,

which is *linear* in the unknowns ``theta = [m_s, b_s]`` once the suspension velocity ``x'``
and displacement ``x`` are known. They are not measured, so they are made from the
measured accelerations:

1. **Pseudo-integration.** The relative acceleration ``a = zs'' - zu''`` is integrated twice
   with the trapezoidal rule, ``v_k = v_{k-1} + Ts/2 (a_k + a_{k-1})`` and
   ``x_k = x_{k-1} + Ts/2 (v_k + v_{k-1})``. The trapezoidal rule is the bilinear map
   ``s -> (2/Ts)(z-1)/(z+1)``: its gain error at frequency ``f`` is
   ``tan(pi f Ts)/(pi f Ts) - 1``, 0.02 % at the 1.4 Hz body mode and 1.2 % at 12 Hz.
2. **Drift removal.** Any offset in ``a`` (sensor bias, noise, the unknown initial velocity)
   makes ``v`` a ramp and ``x`` a parabola. Every signal of the regression (``zs''``, ``v``
   and ``x``) goes through the *same* Butterworth high-pass filter, so the filtered signals
   still satisfy the force balance exactly (a linear time-invariant filter commutes with the
   linear relation). The filter's n-fold zero at s = 0 removes polynomial drift of degree
   < n: order 2 removes an unknown initial velocity (a ramp in ``x``) but leaves a constant
   ``bias / w_c^2`` in ``x_f`` for a constant accelerometer bias (a parabola in ``x``);
   order 3, the default, removes that too (measured: a 0.1 m/s^2 offset on ``zs''`` costs
   order 2 between 0.3 % and 4 % of mass error, depending on the cut-off and the time,
   order 3 under 0.05 %), at no measurable cost on unbiased data. The filter
   is designed with :func:`scipy.signal.butter` (bilinear transform, pre-warped) and run
   sample by sample as second-order sections in transposed direct form II.
3. **RLS with exponential forgetting** on ``phi = [zs''_f, x'_f]``, ``y = -k_s x_f``.
   The covariance update is the standard ``P <- (P - K phi^T P) / lambda``; it is written
   for the three distinct entries of the symmetric 2x2 ``P``, so ``P`` stays exactly
   symmetric. With forgetting and little excitation ``P`` grows like ``lambda^-k``
   ("wind-up"); it is bounded by scaling it back whenever a diagonal entry exceeds its
   initial value, which keeps it positive definite.

The paper notes the method's main weakness: its sensitivity to the high-pass parameters
(and, we add, its bias under sensor noise: noise in ``zs''`` is noise in the regressor,
which biases least squares towards a smaller mass). Both are config fields here.

Outputs. The estimate handed out is ``theta`` clipped to the configured physical ranges;
the internal ``theta`` is not clipped, so the least-squares recursion is not disturbed.
``mass_std`` is ``sqrt(sigma_e^2 * P_00 * s2/s1)``: ``sigma_e^2`` is the exponentially
weighted mean of the squared a-posteriori residual [N^2], and ``s2/s1`` (weights
``lambda^j`` vs ``lambda^2j``) corrects ``P`` for the forgetting. It is a *statistical*
1-sigma under a white-residual assumption; it does not contain the bias from noise in the
regressor or from the filters, and the residual here is coloured, so it is optimistic.
During the warm-up (the filters' start-up transient) the estimator does not update, and
reports its initial values.

The filter and what is learnt. The pseudo-integrators and the high-pass filters are "the
filter": ``adapt=False`` runs them on the sample (so they stay matched to the signal) but
holds ``theta``, ``P`` and the residual statistics. :meth:`RlsEstimator.restart_filter`
zeroes them and starts a new warm-up, keeping what was learnt. The saved state
(:meth:`RlsEstimator.state_dict`) is ``theta``, ``P`` and the residual statistics; a
loaded estimator restarts its filters and warms up again before it learns.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from can_mass.dsp import biquads_from_sos, sos_step
from can_mass.errors import ConfigError, StateFileError
from can_mass.estimation.base import (
    BatchEstimator,
    BoolArray,
    EstimateRun,
    FloatArray,
    PeerConfig,
    as_mask,
    check_positive,
    state_field,
)

__all__ = ["RlsConfig", "RlsEstimator"]


@dataclass(frozen=True)
class RlsConfig(PeerConfig):
    """Configuration of the base-excitation RLS baseline.

    Attributes
    ----------
    spring_stiffness, sample_time, mass_range, converged_rel_std
        The vehicle's corner (:class:`~.base.CornerModelConfig`); reported estimates are
        clipped to ``mass_range``.
    initial_mass, initial_damping, initial_mass_std, initial_damping_std, damping_range
        The start and bounds every peer shares (:class:`~.base.PeerConfig`); the 1-sigmas set
        the initial covariance ``P_0`` (defaults here 500 kg and 5000 N*s/m).
    forgetting : float
        Exponential forgetting factor lambda in (0, 1]. The memory is about
        ``Ts / (1 - lambda)`` seconds (0.9998 -> 25 s).
    highpass_hz : float
        Cut-off of the Butterworth high-pass filter applied alike to ``zs''``, ``x'`` and
        ``x`` [Hz]. Must lie below the Nyquist frequency.
    highpass_order : int
        Order of that filter, 2..8. Order n removes drift that is a polynomial of degree < n
        in time: 2 is the least that removes the unknown initial velocity, 3 also removes a
        constant accelerometer bias.
    warmup : float
        Time after (re)start during which the filters settle and RLS does not update [s].
    residual_std : float
        Prior guess of the residual 1-sigma of the force balance [N]. ``P_0`` is the prior
        covariance divided by its square (RLS works with the normalized covariance), and it
        seeds the running residual variance as one pseudo-sample.
    """

    forgetting: float = 0.9998
    highpass_hz: float = 0.3
    highpass_order: int = 3
    warmup: float = 10.0
    initial_mass_std: float = 500.0
    initial_damping_std: float = 5000.0
    residual_std: float = 100.0

    def __post_init__(self) -> None:
        self.check_peer_start()
        lam = self.forgetting
        if not (isinstance(lam, int | float) and np.isfinite(lam) and 0.0 < lam <= 1.0):
            raise ConfigError(f"forgetting {lam!r} must lie in (0, 1]")
        check_positive("highpass_hz", self.highpass_hz)
        nyquist = 0.5 / self.sample_time
        if self.highpass_hz >= nyquist:
            raise ConfigError(
                f"highpass_hz {self.highpass_hz!r} must be below the Nyquist frequency {nyquist} Hz"
            )
        order = self.highpass_order
        if isinstance(order, bool) or not isinstance(order, int) or not 2 <= order <= 8:
            raise ConfigError(f"highpass_order {order!r} must be an integer in [2, 8]")
        if not (
            isinstance(self.warmup, int | float) and np.isfinite(self.warmup) and self.warmup >= 0.0
        ):
            raise ConfigError(f"warmup {self.warmup!r} must be a finite number >= 0")
        check_positive("residual_std", self.residual_std)


class RlsEstimator(BatchEstimator):
    """``count`` independent base-excitation RLS estimators, vectorized.

    Parameters
    ----------
    config : RlsConfig
        Shared configuration.
    count : int
        Number of independent estimators (corners, vehicles, Monte Carlo runs).

    Attributes
    ----------
    mass, damping, mass_std : ndarray, shape (count,)
        Current estimates [kg], [N*s/m] (clipped to the configured ranges) and the
        1-sigma of ``mass`` [kg].
    """

    config: RlsConfig

    def __init__(self, config: RlsConfig | None = None, count: int = 1) -> None:
        cfg = config if config is not None else RlsConfig()
        super().__init__(cfg, count)
        n = self.count
        # Imported here: scipy.signal costs about a second of start-up that replay and the
        # daemon, with any other estimator, never use (tests/commands/test_startup.py).
        from scipy import signal  # noqa: PLC0415

        sos = signal.butter(
            cfg.highpass_order,
            cfg.highpass_hz,
            btype="highpass",
            fs=1.0 / cfg.sample_time,
            output="sos",
        )
        self._sections = biquads_from_sos(sos)
        self._warm = round(cfg.warmup / cfg.sample_time)
        self._half_h = 0.5 * cfg.sample_time
        self._lam = float(cfg.forgetting)
        self._lam2 = self._lam * self._lam
        s0 = cfg.residual_std**2
        self._p0 = (cfg.initial_mass_std**2 / s0, cfg.initial_damping_std**2 / s0)
        self._theta = np.empty((2, n))
        self._p = np.empty((3, n))  # P00, P01, P11 of the normalized covariance
        self._acc = np.empty((3, n))  # sums: weighted residual^2, s1, s2
        self._a_prev = np.empty(n)
        self._v = np.empty(n)
        self._x = np.empty(n)
        self._z = np.empty((len(self._sections), 2, 3, n))  # filter states per section
        self._seen = np.empty(n, dtype=np.int64)
        self._f = np.empty((3, n))
        self._snap = np.empty((3, n))
        self._decay = np.array([[self._lam], [self._lam], [self._lam2]])
        self._inv_lam = 1.0 / self._lam
        self._inv_lam_p0 = (self._inv_lam / self._p0[0], self._inv_lam / self._p0[1])
        self._fresh = True
        self._settled = False
        self.reset()

    def reset(self, mask: ArrayLike | None = None) -> None:
        """Re-initialize all estimators, or those where the boolean ``mask`` (count,) is set."""
        m = as_mask(mask, self.count, "reset mask")
        cfg = self.config
        self.restart_filter(m)
        self._theta[0, m] = cfg.initial_mass
        self._theta[1, m] = cfg.initial_damping
        self._p[0, m] = self._p0[0]
        self._p[1, m] = 0.0
        self._p[2, m] = self._p0[1]
        self._acc[0, m] = cfg.residual_std**2
        self._acc[1:, m] = 1.0

    def restart_filter(self, mask: ArrayLike | None = None) -> None:
        """Zero the pseudo-integrators and high-pass filters and warm up again.

        ``theta``, ``P`` and the residual statistics (what was learnt) are kept; the
        warm-up keeps the filters' start-up transient out of them.
        """
        m = as_mask(mask, self.count, "restart mask")
        self._a_prev[m] = 0.0
        self._v[m] = 0.0
        self._x[m] = 0.0
        self._z[..., m] = 0.0
        self._seen[m] = 0
        if m.any():
            self._fresh = True
            self._settled = False

    @property
    def mass(self) -> FloatArray:
        lo, hi = self.config.mass_range
        out: FloatArray = np.clip(self._theta[0], lo, hi)
        return out

    @property
    def damping(self) -> FloatArray:
        lo, hi = self.config.damping_range
        out: FloatArray = np.clip(self._theta[1], lo, hi)
        return out

    @property
    def mass_std(self) -> FloatArray:
        return np.sqrt(self._variance())

    def _variance(self) -> FloatArray:
        q, s1, s2 = self._acc
        out: FloatArray = q * s2 / (s1 * s1) * self._p[0]
        return out

    def _snapshot(self) -> FloatArray:
        snap = self._snap
        snap[:2] = self._theta
        snap[2] = self._variance()
        return snap

    def _estimates(self, history: FloatArray) -> EstimateRun:
        lo_m, hi_m = self.config.mass_range
        lo_b, hi_b = self.config.damping_range
        return EstimateRun(
            mass=np.clip(history[:, 0], lo_m, hi_m),
            damping=np.clip(history[:, 1], lo_b, hi_b),
            mass_std=np.sqrt(history[:, 2]),
        )

    def _step(self, zu: FloatArray, zs: FloatArray, gate: BoolArray | None) -> None:
        f = self._filtered(zu, zs)
        active: BoolArray | None = None
        if not self._settled:
            active = self._seen > self._warm
            if active.all():
                self._settled = True
                active = None
        if gate is not None:
            active = gate if active is None else active & gate
        if active is not None and not active.any():
            return
        self._learn(f, active)

    def _filtered(self, zu: FloatArray, zs: FloatArray) -> FloatArray:
        """Pseudo-integrate ``zs'' - zu''`` and high-pass ``[zs'', x', x]``, (3, count)."""
        a = zs - zu
        # Python-level flags skip the masked paths once no estimator is fresh or warming up.
        if self._fresh:
            a_prev = np.where(self._seen == 0, a, self._a_prev)
            self._fresh = False
        else:
            a_prev = self._a_prev
        v_prev = self._v
        v = v_prev + self._half_h * (a_prev + a)
        x = self._x + self._half_h * (v_prev + v)
        self._a_prev, self._v, self._x = a, v, x
        # The same high-pass on all three signals at once: rows zs'', x', x.
        f = self._f
        f[0] = zs
        f[1] = v
        f[2] = x
        self._seen += 1
        return sos_step(self._sections, self._z, f)

    def _learn(self, f: FloatArray, active: BoolArray | None) -> None:
        """One RLS update on ``phi = [zs''_f, x'_f]``, ``y = -k_s x_f`` where ``active``."""
        phi0, phi1 = f[0], f[1]
        target = -self.config.spring_stiffness * f[2]
        p00, p01, p11 = self._p
        g0 = p00 * phi0 + p01 * phi1  # P phi
        g1 = p01 * phi0 + p11 * phi1
        den = self._lam + phi0 * g0 + phi1 * g1
        err = target - (self._theta[0] * phi0 + self._theta[1] * phi1)
        gain = err / den
        theta = np.empty_like(self._theta)
        theta[0] = self._theta[0] + g0 * gain
        theta[1] = self._theta[1] + g1 * gain
        inv_den = 1.0 / den
        p = np.empty_like(self._p)
        p[0] = p00 - g0 * g0 * inv_den
        p[1] = p01 - g0 * g1 * inv_den
        p[2] = p11 - g1 * g1 * inv_den
        # Anti-windup: scale P back when a diagonal entry exceeds its initial value; the
        # 1 / lambda of the update is folded into the same factor.
        over = np.maximum(p[0] * self._inv_lam_p0[0], p[2] * self._inv_lam_p0[1])
        p *= self._inv_lam / np.maximum(over, 1.0)
        # A-posteriori residual y - phi^T theta_new = err * lambda / den.
        resid = err * self._lam * inv_den
        acc = self._acc * self._decay
        acc[0] += resid * resid
        acc[1:] += 1.0
        if active is None:
            self._theta, self._p, self._acc = theta, p, acc
        else:
            self._theta = np.where(active, theta, self._theta)
            self._p = np.where(active, p, self._p)
            self._acc = np.where(active, acc, self._acc)

    # ------------------------------------------------------------------ persistence
    _KIND: ClassVar[str] = "RlsEstimator"
    _VERSION: ClassVar[int] = 1
    _FIELDS: ClassVar[tuple[str, ...]] = (
        "theta_mass",
        "theta_damping",
        "p00",
        "p01",
        "p11",
        "residual_sq",
        "weight_sum",
        "weight_sq_sum",
    )

    def state_dict(self) -> dict[str, Any]:
        """What was learnt: ``theta`` (unclipped) [kg, N*s/m], the normalized covariance
        ``P`` and the residual statistics, with the configuration's fingerprint."""
        state = self._state_header()
        rows = [*self._theta.tolist(), *self._p.tolist(), *self._acc.tolist()]
        state.update(zip(self._FIELDS, rows, strict=True))
        return state

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Resume from :meth:`state_dict`; the filters restart and warm up again.

        Raises
        ------
        StateFileError
            A state of another kind, configuration or count, or a field outside its range.
        """
        self._check_state_header(state)
        rows = self._checked_rows(state)
        self.reset()
        self._theta[:] = rows[0:2]
        self._p[:] = rows[2:5]
        self._acc[:] = rows[5:8]

    def _checked_rows(self, state: Mapping[str, Any]) -> FloatArray:
        """The saved rows, each against the bound the recursion keeps it in, (8, count)."""
        c, slack = self.count, 1.0 + 1e-9
        lam = self._lam
        most = np.inf if lam == 1.0 else slack / (1.0 - lam)
        bounds = (
            (-np.inf, np.inf),
            (-np.inf, np.inf),  # theta is not clipped, only finite
            (0.0, slack * self._p0[0]),
            (-np.inf, np.inf),
            (0.0, slack * self._p0[1]),
            (0.0, np.inf),
            (1.0, most),
            (1.0, most),
        )
        fields = zip(self._FIELDS, bounds, strict=True)
        rows = np.array([state_field(state, name, (c,), float, b) for name, b in fields])
        p00, p01, p11 = rows[2:5]
        bad = np.flatnonzero((p00 <= 0) | (p11 <= 0) | (p01 * p01 >= p00 * p11))
        if bad.size:
            i = int(bad[0])
            raise StateFileError(
                f"state fields 'p00', 'p01', 'p11' of estimator {i} ({p00[i]!r}, {p01[i]!r}, "
                f"{p11[i]!r}) are not a positive definite covariance"
            )
        if np.any(rows[7] > rows[6] * slack):
            i = int(np.flatnonzero(rows[7] > rows[6] * slack)[0])
            raise StateFileError(
                f"state field 'weight_sq_sum' value {rows[7, i]!r} above 'weight_sum' "
                f"{rows[6, i]!r}"
            )
        return rows
