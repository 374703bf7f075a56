"""The paper's estimator: base-excitation model, Galerkin PCE and the MIT rule (Section II).

One deterministic linear system, Eq. (5), is driven by the measured unsprung acceleration
``zu''``. Its state ``X(t)`` holds the polynomial-chaos weights of the suspension stroke
and stroke rate, so the model output for *every* parameter value is the polynomial

    zs''_hat(xi) = C(xi) P(xi) X(t),      C(xi) = [-k_s mu(xi1), -b_s(xi2) mu(xi1)],

and its gradient in ``xi`` is exact. The MIT rule (Section II.D) walks ``xi_hat`` down the
gradient of ``J = e^2 / 2``, ``e = zs''_meas - zs''_hat``; the mass is ``1 / mu(xi1)``.

Sample ``k`` (both accelerations measured at ``t_k = k Ts``) is processed as

1. ``X_k = Phi X_{k-1} + Gamma0 u_{k-1} + Gamma1 u_k``  (exact discretization, ``u = zu''``),
2. ``e_k = zs''_k - C(xi_k) P(xi_k) X_k``,
3. ``xi_{k+1} = clip(xi_k + Ts gamma e_k d(zs''_hat)/d(xi), -1, 1)``  (forward Euler of the
   paper's ``xi' = gamma e dC P X / d xi``; the clip keeps ``xi`` where the expansion is valid).

The estimator is batched: ``count`` independent estimators share the matrices.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from can_mass.errors import ConfigError, InputError, StateFileError

from .base import (
    EstimateRun,
    FloatArray,
    as_mask,
    as_sample,
    as_series_pair,
    check_count,
    check_positive,
    check_range,
)
from .chaos import (
    check_order,
    deterministic_system,
    legendre,
    legendre_power_matrix,
    multi_indices,
)
from .discretize import HOLDS, discretize


@dataclass(frozen=True)
class PceConfig:
    """Configuration of the PCE estimator. ``PceConfig()`` is the paper's Section III.C.

    Parameters
    ----------
    order : int
        Highest Legendre degree ``S`` (total degree of the 2-D basis), >= 1. Paper: 7.
    spring_stiffness : float
        Known suspension spring rate ``k_s`` [N/m]. Paper: 63 528.
    mass_range : (float, float)
        Prior range of the sprung mass [kg]; ``mu = 1/m_s`` is uniform on
        ``[1/m_u, 1/m_l]``. Paper: 700-1800 kg, i.e. ``mu0 = 1/1008``, ``mu1 = 11/25200``.
    damping_range : (float, float)
        Prior range of ``b_s`` [N*s/m]. Paper: ``b0 = 7000``, ``b1 = 4500``.
    gains : (float, float)
        MIT-rule gains ``(gamma1, gamma2)`` >= 0 [1/((m/s^2)^2 s)]. Paper: 0.1, 0.1.
    sample_time : float
        ``Ts`` [s]. Paper: 0.005.
    hold : {"foh", "zoh"}
        Inter-sample hold of ``zu''`` in the discretization (see :mod:`.discretize`).
    confidence_window : float
        Time constant [s] of the running statistics behind ``mass_std``.
    model_floor : float
        Relative 1-sigma floor of ``mass_std`` for what the linear model cannot see
        (damper nonlinearity, sensor scale errors), as a fraction of the mass. The
        default 2 % was set on the default off-road scenario with the Table-I damper
        (seeds 10-14, 20 corners, 20-300 s): the error then lies within 1 sigma 74 % of
        the time and within 2 sigma 99 % (tests/estimation/test_pce_on_vehicle.py).
    converged_rel_std : float
        ``mass_std / mass`` at or below which an estimate counts as converged.
    """

    order: int = 7
    spring_stiffness: float = 63528.0
    mass_range: tuple[float, float] = (700.0, 1800.0)
    damping_range: tuple[float, float] = (2500.0, 11500.0)
    gains: tuple[float, float] = (0.1, 0.1)
    sample_time: float = 0.005
    hold: str = "foh"
    confidence_window: float = 10.0
    model_floor: float = 0.02
    converged_rel_std: float = 0.05
    # Derived and cached; not part of the identity of a configuration.
    _derived: dict[str, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        check_order(self.order)
        check_positive("spring stiffness", self.spring_stiffness)
        check_range("mass range", self.mass_range)
        check_range("damping range", self.damping_range, positive=False)
        if self.damping_range[0] < 0:
            raise ConfigError(f"damping range lower bound {self.damping_range[0]} must be >= 0")
        check_positive("sample time", self.sample_time)
        if len(self.gains) != 2:
            raise ConfigError(f"gains {self.gains!r} must be a pair (gamma1, gamma2)")
        for name, g in zip(("gamma1", "gamma2"), self.gains, strict=True):
            if not (np.isfinite(g) and g >= 0):
                raise ConfigError(f"gain {name} = {g!r} must be finite and >= 0")
        if self.hold not in HOLDS:
            raise ConfigError(f"hold {self.hold!r} must be one of {HOLDS}")
        check_positive("confidence window", self.confidence_window)
        if not (np.isfinite(self.model_floor) and self.model_floor >= 0):
            raise ConfigError(f"model floor {self.model_floor!r} must be finite and >= 0")
        check_positive("converged relative std", self.converged_rel_std)

    @property
    def mu0(self) -> float:
        """Mean of ``mu = 1/m_s`` [1/kg]."""
        lo, hi = self.mass_range
        return 0.5 * (1.0 / lo + 1.0 / hi)

    @property
    def mu1(self) -> float:
        """Half-width of ``mu`` [1/kg]."""
        lo, hi = self.mass_range
        return 0.5 * (1.0 / lo - 1.0 / hi)

    @property
    def b0(self) -> float:
        """Mean of ``b_s`` [N*s/m]."""
        return 0.5 * (self.damping_range[0] + self.damping_range[1])

    @property
    def b1(self) -> float:
        """Half-width of ``b_s`` [N*s/m]."""
        return 0.5 * (self.damping_range[1] - self.damping_range[0])

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("_derived", None)
        d["mass_range"] = list(self.mass_range)
        d["damping_range"] = list(self.damping_range)
        d["gains"] = list(self.gains)
        return d

    def fingerprint(self) -> str:
        """A short hash that changes whenever the configuration does (for saved states)."""
        text = json.dumps(self.to_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


#: Up to this many estimators, the per-estimator algebra runs in Python floats.
SMALL_BATCH = 8


def _small_sample(values: ArrayLike, count: int, name: str) -> list[float]:
    """One finite sample for each of a few estimators, as Python floats (fast path)."""
    if count == 1 and type(values) is float:
        out = [values]
    elif type(values) is list and len(values) == count and all(type(v) is float for v in values):
        out = values
    else:
        out = as_sample(values, count, name).tolist()
    if not all(map(math.isfinite, out)):
        bad = next(v for v in out if not math.isfinite(v))
        raise InputError(f"{name} sample {bad!r} is not finite")
    return out


_NOT_FINITE = "estimator update is not finite: an input is beyond any physical range"


class _Kernel:
    """Matrices shared by every estimator of one configuration (no per-estimator state)."""

    def __init__(self, cfg: PceConfig) -> None:
        s = cfg.order
        a_det, b_det = deterministic_system(
            s, cfg.spring_stiffness, (cfg.mu0, cfg.mu1), (cfg.b0, cfg.b1)
        )
        phi, gamma0, gamma1 = discretize(a_det, b_det, cfg.sample_time, cfg.hold)
        self.n = a_det.shape[0]
        self.m = self.n // 2
        # Row-vector form for a batch ``W (N, n+2) = [X, u_prev, u]``: X_new = W @ step.
        self.step_matrix = np.vstack([phi.T, gamma0, gamma1])
        self.step_matrix_t = np.ascontiguousarray(self.step_matrix.T)
        self.order = s
        self.ks = float(cfg.spring_stiffness)
        self.a_det, self.b_det = a_det, b_det
        self.powers = np.arange(s + 1, dtype=np.float64)
        self.leg = legendre_power_matrix(s)
        i_deg, j_deg = multi_indices(s)
        # Gather [phi_i(xi1) phi_j(xi2), phi_i'(xi1) phi_j(xi2), phi_i(xi1) phi_j'(xi2)].
        self.take1 = np.concatenate([i_deg, i_deg + s + 1, i_deg])
        self.take2 = np.concatenate([j_deg, j_deg, j_deg + s + 1])


class PceEstimator:
    """``count`` independent PCE sprung-mass estimators (paper Section II), run as a batch.

    Parameters
    ----------
    config : PceConfig
    count : int
        Number of independent estimators (corners, vehicles, Monte Carlo runs).

    Attributes
    ----------
    mass, damping, mass_std : ndarray, shape (count,)
        Current estimates [kg], [N*s/m] and the 1-sigma uncertainty of the mass [kg].
    residual : ndarray, shape (count,)
        Output error ``e_k`` of the last sample [m/s^2].
    xi : ndarray, shape (count, 2)
        Current ``(xi1, xi2)`` in ``[-1, 1]``.
    """

    def __init__(self, config: PceConfig | None = None, count: int = 1) -> None:
        self.config = config if config is not None else PceConfig()
        self.count = check_count(count)
        k = self.config._derived.get("kernel")
        if k is None:
            k = _Kernel(self.config)
            self.config._derived["kernel"] = k
        self._k: _Kernel = k
        cfg = self.config
        self._mu = np.array([cfg.mu0, cfg.mu1])
        self._b = np.array([cfg.b0, cfg.b1])
        self._rate = cfg.sample_time * np.asarray(cfg.gains, dtype=np.float64)
        # Statistics are updated once per block: 20 samples = 100 ms at 200 Hz, the rate
        # at which estimates are broadcast; per-sample cost stays that of the filter alone.
        self._block = max(1, round(0.1 / cfg.sample_time))
        self._alpha = min(1.0, self._block * cfg.sample_time / cfg.confidence_window)
        lo, hi = cfg.mass_range
        self._prior_std = (hi - lo) / np.sqrt(12.0)
        n, c = self._k.n, self.count
        self._w = np.zeros((c, n + 2))
        self._xi = np.zeros((2, c))  # (xi1, xi2) rows: contiguous per variable
        self._fresh = np.ones(c, dtype=bool)
        self._sens = np.zeros(c)
        self._block_pos = 0
        self._stats = np.zeros((5, c))  # contraction, mean, var, rate, sensitivity
        self._last_block_mass = np.zeros(c)
        self._powers = np.ones((self.config.order + 1, 2, c))
        self._mu_f = (float(cfg.mu0), float(cfg.mu1))
        self._b_f = (float(cfg.b0), float(cfg.b1))
        self._rate_f = (float(self._rate[0]), float(self._rate[1]))
        self.samples = np.zeros(c, dtype=np.int64)
        self.mass_std = np.zeros(c)
        # Output error e_k = zs''_k - C P X_k of the last sample [m/s^2] (Section II.D).
        self.residual = np.zeros(c)
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self, mask: ArrayLike | None = None) -> None:
        """Return all estimators, or those where ``mask`` is true, to the prior."""
        sel = self._mask(mask)
        self._w[sel] = 0.0
        self._xi[:, sel] = 0.0
        self._fresh[sel] = True
        self._any_fresh = True
        self._sens[sel] = 0.0
        mass = 1.0 / self._mu[0]
        self._stats[:, sel] = 0.0
        self._stats[1, sel] = mass
        self._last_block_mass[sel] = mass
        self.samples[sel] = 0
        self.mass_std[sel] = self._prior_std

    def restart_filter(self, mask: ArrayLike | None = None) -> None:
        """Restart the filter state ``X`` (to 0, from the next sample) but keep the estimate.

        For a stream that resumes after a gap too long to bridge: ``X`` no longer matches
        the suspension, while ``xi`` (the mass and damping learnt so far) is still right.
        Hold adaptation for a few body periods afterwards (``adapt=False``) so the start-up
        transient of ``X`` does not pull ``xi``.
        """
        sel = self._mask(mask)
        self._w[sel] = 0.0
        self._fresh[sel] = True
        self._any_fresh = bool(self._fresh.any())

    def _mask(self, mask: ArrayLike | None) -> np.ndarray:
        return as_mask(mask, self.count)

    @property
    def xi(self) -> FloatArray:
        return self._xi.T.copy()

    @property
    def mass(self) -> FloatArray:
        out: FloatArray = 1.0 / (self._mu[0] + self._mu[1] * self._xi[0])
        return out

    @property
    def damping(self) -> FloatArray:
        out: FloatArray = self._b[0] + self._b[1] * self._xi[1]
        return out

    @property
    def converged(self) -> np.ndarray:
        """True where ``mass_std / mass <= converged_rel_std``."""
        return self.mass_std <= self.config.converged_rel_std * self.mass

    @property
    def filter_state(self) -> FloatArray:
        """``X_k`` of Eq. (5) for each estimator, shape (count, 2 (sigma+1))."""
        return self._w[:, : self._k.n].copy()

    def predicted_output(self, xi: ArrayLike | None = None) -> FloatArray:
        """Model output ``C(xi) P(xi) X_k`` [m/s^2] for each estimator (Section II.C).

        The PCE model's sprung acceleration at parameter values ``xi`` (shape (count, 2),
        default the current estimate) from the current filter state, evaluated with the
        Legendre recurrence rather than the update's fast path, so tests can check one
        against the other.
        """
        x_arr = self._xi.T if xi is None else np.asarray(xi, dtype=np.float64)
        if x_arr.shape != (self.count, 2):
            raise InputError(f"xi has shape {x_arr.shape}, expected ({self.count}, 2)")
        if not np.all(np.isfinite(x_arr)) or np.abs(x_arr).max() > 1.0:
            raise InputError("xi must be finite and inside [-1, 1]")
        k = self._k
        phi, _ = legendre(k.order, x_arr)  # (count, 2, S+1)
        i_deg, j_deg = multi_indices(k.order)
        p = phi[:, 0, i_deg] * phi[:, 1, j_deg]  # (count, sigma+1)
        x = self._w[:, : k.n].reshape(self.count, 2, k.m)
        mu = self._mu[0] + self._mu[1] * x_arr[:, 0]
        b = self._b[0] + self._b[1] * x_arr[:, 1]
        stroke, rate = np.sum(p * x[:, 0], axis=1), np.sum(p * x[:, 1], axis=1)
        out: FloatArray = -mu * (k.ks * stroke + b * rate)
        return out

    # ------------------------------------------------------------------ update
    def step(self, zu_dd: ArrayLike, zs_dd: ArrayLike, adapt: ArrayLike | None = None) -> None:
        """Process one sample for each estimator.

        Parameters
        ----------
        zu_dd, zs_dd : array_like, shape (count,) (or scalar when count == 1)
            Measured unsprung and sprung vertical acceleration [m/s^2] at this sample.
        adapt : array_like of bool, shape (count,), optional
            Where false, the filter state is propagated with ``zu_dd`` but ``xi`` is held
            (HOLD, or a bridged gap whose ``zs_dd`` is not measured; pass 0.0 there).
        """
        if self.count <= SMALL_BATCH:
            u_list = _small_sample(zu_dd, self.count, "zu_dd")
            z_list = _small_sample(zs_dd, self.count, "zs_dd")
            gate_list = None if adapt is None else self._mask(adapt).astype(np.float64).tolist()
            self._advance_small(u_list, z_list, gate_list)
        else:
            gate = None if adapt is None else self._mask(adapt).astype(np.float64)
            u = as_sample(zu_dd, self.count, "zu_dd")
            z = as_sample(zs_dd, self.count, "zs_dd")
            self._advance_batch(u, z, gate)

    def run(self, zu_dd: ArrayLike, zs_dd: ArrayLike) -> EstimateRun:
        """Process a whole record; identical to calling :meth:`step` on each row.

        Parameters
        ----------
        zu_dd, zs_dd : array_like, shape (T,) or (T, count)
            Measured accelerations [m/s^2]; a 1-D record drives every estimator.

        Returns
        -------
        EstimateRun
            ``mass``, ``damping``, ``mass_std`` after each sample, each (T, count).
        """
        u, z = as_series_pair(zu_dd, zs_dd, self.count)
        t = u.shape[0]
        xi_hist = np.empty((t, self.count, 2))
        std_hist = np.empty((t, self.count))
        if self.count <= SMALL_BATCH:
            for k, (uk, zk) in enumerate(zip(u.tolist(), z.tolist(), strict=True)):
                self._advance_small(uk, zk, None)
                xi_hist[k] = self._xi.T
                std_hist[k] = self.mass_std
        else:
            for k in range(t):
                self._advance_batch(u[k], z[k], None)
                xi_hist[k] = self._xi.T
                std_hist[k] = self.mass_std
        mass = 1.0 / (self._mu[0] + self._mu[1] * xi_hist[:, :, 0])
        damping = self._b[0] + self._b[1] * xi_hist[:, :, 1]
        return EstimateRun(mass=mass, damping=damping, mass_std=std_hist)

    def _advance_batch(self, u: FloatArray, z: FloatArray, gate: FloatArray | None) -> None:
        """One sample for all estimators; see the module docstring for the three steps."""
        k = self._k
        w = self._w
        n, c = k.n, self.count
        if self._fresh.any():
            # A fresh estimator starts from X = 0 with the input held at its first sample.
            w[self._fresh, n] = u[self._fresh]
            self._fresh[:] = False
        w[:, n + 1] = u
        x = w @ k.step_matrix  # 1. X_k, (N, n)
        # Legendre values and slopes at xi_k, (N, 2, 2(S+1)); then P(xi) and its two
        # partial derivatives, (N, 3, sigma+1).
        # Powers by repeated products (xi ** array costs a pow() call per element), laid
        # out (S+1, 2, N) so each product is one contiguous pass.
        pw = self._powers
        xi_t = self._xi
        pw[1] = xi_t
        for r in range(2, k.order + 1):
            np.multiply(pw[r - 1], xi_t, out=pw[r])
        leg = (pw.reshape(k.order + 1, 2 * c).T @ k.leg).reshape(2, c, 2 * (k.order + 1))
        basis = (leg[0][:, k.take1] * leg[1][:, k.take2]).reshape(c, 3, k.m)
        # [p.X1, dp1.X1, dp2.X1; p.X2, dp1.X2, dp2.X2], (N, 2, 3)
        r2 = np.matmul(x.reshape(c, 2, k.m), basis.transpose(0, 2, 1))
        mu = self._mu[0] + self._mu[1] * self._xi[0]
        b = self._b[0] + self._b[1] * self._xi[1]
        q = k.ks * r2[:, 0, :] + b[:, None] * r2[:, 1, :]
        e = z + mu * q[:, 0]  # 2. e = zs'' - C P X, with C P X = -mu q0
        grad = np.empty((2, c))
        grad[0] = -self._mu[1] * q[:, 0] - mu * q[:, 1]
        grad[1] = -mu * (self._b[1] * r2[:, 1, 0] + q[:, 2])
        # The gate multiplies the error first: a held estimator's step is exactly 0, even
        # where gamma * e * grad would overflow.
        eg = e if gate is None else e * gate
        step = (self._rate[:, None] * eg) * grad
        # NaN and inf propagate into the sum; one scalar test instead of a full isfinite.
        if not math.isfinite(float(step.sum())):
            raise InputError(_NOT_FINITE)
        w[:, :n] = x
        w[:, n] = u
        self.residual = e
        xi = self._xi
        xi += step  # 3. with the clip (np.clip's wrapper costs more than these two)
        np.minimum(xi, 1.0, out=xi)
        np.maximum(xi, -1.0, out=xi)
        sens = grad[0] * grad[0]
        self._sens += sens if gate is None else gate * sens
        self._tick()

    def _advance_small(self, u: list[float], z: list[float], gate: list[float] | None) -> None:
        """:meth:`_advance_batch` for a few estimators, with Python floats for the scalars.

        The same arithmetic. For up to :data:`SMALL_BATCH` estimators the cost of a numpy
        call (~1 us, whatever the array size) dominates, so only the matrix products stay
        in numpy and the per-estimator algebra is done in Python (~50 ns an operation).
        """
        k = self._k
        w = self._w
        n, c = k.n, self.count
        if self._any_fresh:
            for i in range(c):
                if self._fresh[i]:
                    w[i, n] = u[i]
                    self._fresh[i] = False
            self._any_fresh = False
        w[:, n + 1] = u
        x = w @ k.step_matrix
        xi = self._xi
        leg = (xi.T[:, :, None] ** k.powers) @ k.leg  # (N, 2, 2(S+1))
        basis = (leg[:, 0].take(k.take1, axis=1) * leg[:, 1].take(k.take2, axis=1)).reshape(
            c, 3, k.m
        )
        r2 = np.matmul(x.reshape(c, 2, k.m), basis.transpose(0, 2, 1)).tolist()
        xi1s, xi2s = xi.tolist()
        mu0, mu1 = self._mu_f
        b0, b1 = self._b_f
        rate1, rate2 = self._rate_f
        ks = k.ks
        new1, new2, res, sens = [], [], [], []
        for i in range(c):
            (a0, a1, a2), (c0, c1, c2) = r2[i]
            xi1, xi2 = xi1s[i], xi2s[i]
            g = 1.0 if gate is None else gate[i]
            mu = mu0 + mu1 * xi1
            b = b0 + b1 * xi2
            q0 = ks * a0 + b * c0
            e = z[i] + mu * q0
            g1 = -mu1 * q0 - mu * (ks * a1 + b * c1)
            g2 = -mu * (b1 * c0 + ks * a2 + b * c2)
            eg = e * g  # gate first: a held estimator's step is exactly 0
            s1 = eg * rate1 * g1
            s2 = eg * rate2 * g2
            if not (math.isfinite(s1) and math.isfinite(s2)):
                raise InputError(_NOT_FINITE)
            new1.append(min(1.0, max(-1.0, xi1 + s1)))
            new2.append(min(1.0, max(-1.0, xi2 + s2)))
            res.append(e)
            sens.append(g * g1 * g1)
        w[:, :n] = x
        w[:, n] = u
        self.residual = np.array(res)
        xi[0] = new1
        xi[1] = new2
        self._sens += sens
        self._tick()

    def _tick(self) -> None:
        self.samples += 1
        self._block_pos += 1
        if self._block_pos == self._block:
            self._update_confidence()

    def _update_confidence(self) -> None:
        """Refresh ``mass_std`` from running statistics, once per block.

        Four independent parts, added in quadrature, in kg:

        * the prior's remaining share, ``prior_std * exp(-L)`` with
          ``L = sum gamma1 Ts (dzs''/dxi1)^2``: the contraction the gradient flow applies to
          an initial error of ``xi1`` in the linearized regime;
        * the jitter of the estimate about its running mean;
        * the distance still to go while it moves, ``|dm/dt| / (gamma1 <(dzs''/dxi1)^2>)``;
        * a floor for model error, ``model_floor * m``.
        """
        cfg = self.config
        st = self._stats
        dt = self._block * cfg.sample_time
        a = self._alpha
        mass = self.mass
        st[0] += self._rate[0] * self._sens
        mean_sens = self._sens / self._block
        st[1] += a * (mass - st[1])
        st[2] += a * ((mass - st[1]) ** 2 - st[2])
        st[3] += a * ((mass - self._last_block_mass) / dt - st[3])
        st[4] += a * (mean_sens - st[4])
        self._last_block_mass = mass
        self._sens[:] = 0.0
        self._block_pos = 0
        contraction = cfg.gains[0] * st[4]
        with np.errstate(divide="ignore"):
            to_go = np.where(contraction > 0, np.abs(st[3]) / np.maximum(contraction, 1e-300), 0.0)
        prior = self._prior_std * np.exp(-np.minimum(st[0], 700.0))
        var = prior**2 + st[2] + to_go**2 + (cfg.model_floor * mass) ** 2
        self.mass_std = np.minimum(np.sqrt(var), self._prior_std)

    # ------------------------------------------------------------------ persistence
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume exactly where this estimator is (JSON-friendly)."""
        return {
            "kind": "PceEstimator",
            "config": self.config.to_dict(),
            "fingerprint": self.config.fingerprint(),
            "count": self.count,
            "w": self._w.tolist(),
            "xi": self._xi.T.tolist(),
            "fresh": self._fresh.tolist(),
            "sens": self._sens.tolist(),
            "block_pos": self._block_pos,
            "stats": self._stats.tolist(),
            "last_block_mass": self._last_block_mass.tolist(),
            "samples": self.samples.tolist(),
            "mass_std": self.mass_std.tolist(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Resume from :meth:`state_dict`; refuses a state of another configuration."""
        if not isinstance(state, dict):
            raise StateFileError(f"state is a {type(state).__name__}, not a PceEstimator state")
        try:
            if state.get("kind") != "PceEstimator":
                raise StateFileError(f"state kind {state.get('kind')!r} is not 'PceEstimator'")
            if state["fingerprint"] != self.config.fingerprint():
                raise StateFileError(
                    f"state was saved with configuration {state['fingerprint']}, "
                    f"this estimator has {self.config.fingerprint()}"
                )
            if state["count"] != self.count:
                raise StateFileError(
                    f"state has {state['count']} estimators, expected {self.count}"
                )
            n, c = self._k.n, self.count
            arrays = {
                "w": ((c, n + 2), np.float64),
                "xi": ((c, 2), np.float64),
                "fresh": ((c,), bool),
                "sens": ((c,), np.float64),
                "stats": ((5, c), np.float64),
                "last_block_mass": ((c,), np.float64),
                "samples": ((c,), np.int64),
                "mass_std": ((c,), np.float64),
            }
            loaded = {}
            for key, (shape, dtype) in arrays.items():
                arr = np.asarray(state[key], dtype=dtype)
                if arr.shape != shape:
                    raise StateFileError(
                        f"state field {key!r} has shape {arr.shape}, expected {shape}"
                    )
                if dtype is np.float64 and not np.isfinite(arr).all():
                    raise StateFileError(f"state field {key!r} holds a non-finite value")
                loaded[key] = arr
            if np.abs(loaded["xi"]).max() > 1.0:
                raise StateFileError("state field 'xi' lies outside [-1, 1]")
            block_pos = int(state["block_pos"])
            if not 0 <= block_pos < self._block:
                raise StateFileError(
                    f"state field 'block_pos' {block_pos} outside [0, {self._block})"
                )
        except (KeyError, TypeError, ValueError, AttributeError) as err:
            raise StateFileError(f"state is malformed: {err}") from err
        self._w = loaded["w"]
        self._xi = np.ascontiguousarray(loaded["xi"].T)
        self._fresh = loaded["fresh"]
        self._any_fresh = bool(self._fresh.any())
        self._sens = loaded["sens"]
        self._stats = loaded["stats"]
        self._last_block_mass = loaded["last_block_mass"]
        self.samples = loaded["samples"]
        self.mass_std = loaded["mass_std"]
        self._block_pos = block_pos
