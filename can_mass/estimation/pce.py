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

How step 2 and the gradient are computed
----------------------------------------
With ``Phi_kappa = phi_i(xi1) phi_j(xi2)`` and ``X = [X1; X2]`` (stroke, stroke rate),

    -zs''_hat = sum_i mu(xi1) phi_i(xi1) Y0_i,
    Y0_i = sum_{kappa: i_kappa = i} [k_s phi_j(xi2) X1_kappa + b_s(xi2) phi_j(xi2) X2_kappa],

so ``-d zs''_hat / d xi1 = sum_i (mu phi_i)'(xi1) Y0_i`` and ``-d zs''_hat / d xi2 =
sum_i mu phi_i(xi1) Y1_i`` with ``Y1_i = d Y0_i / d xi2``. The polynomials ``k_s phi_j``,
``b_s phi_j``, ``mu phi_i`` and their derivatives are evaluated as one matrix product of
fixed monomial coefficients (:class:`_Kernel`) with the powers of ``xi``; the sums over
``kappa`` and ``i`` are a product with a fixed 0/1 matrix and one small batched product.
That is the same arithmetic as the paper's ``C(xi) P(xi) X`` and ``dC P X / d xi``,
regrouped (rounding differs in the last bit, 1e-16 relative), and it costs the same dozen
numpy calls whatever ``count`` is: one code path from 1 to thousands of estimators,
as fast on Python floats as on arrays.

Saved state
-----------
:meth:`PceEstimator.state_dict` holds what was learnt: ``xi``, the confidence statistics
behind ``mass_std`` and the sample count, with the configuration's fingerprint. Not the
filter state ``X``: it is a function of the last few seconds of input, which a resumed
daemon does not have, so :meth:`~PceEstimator.load_state_dict` restarts the filter (``X =
0``) and the caller holds adaptation while it re-settles, as after any long gap. A resumed
estimator reports the saved mass and ``mass_std`` at once.

The estimator is batched: ``count`` independent estimators share the matrices.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from can_mass.errors import ConfigError

from .base import (
    BatchEstimator,
    BoolArray,
    CornerModelConfig,
    EstimateRun,
    FloatArray,
    as_mask,
    check_positive,
    check_range,
    state_field,
)
from .chaos import check_order, deterministic_system, legendre_power_matrix, multi_indices
from .discretize import HOLDS, discretize


@dataclass(frozen=True)
class PceConfig(CornerModelConfig):
    """Configuration of the PCE estimator. ``PceConfig()`` is the paper's Section III.C.

    Parameters
    ----------
    order : int
        Highest Legendre degree ``S`` (total degree of the 2-D basis), >= 1. Paper: 7.
    spring_stiffness, sample_time, mass_range, converged_rel_std
        From :class:`~.base.CornerModelConfig` (the vehicle profile): ``mu = 1/m_s`` is
        uniform on ``[1/m_u, 1/m_l]`` of ``mass_range``; the paper's 700-1800 kg gives
        ``mu0 = 1/1008``, ``mu1 = 11/25200``.
    damping_range : (float, float)
        Prior range of ``b_s`` [N*s/m]. Paper: ``b0 = 7000``, ``b1 = 4500``.
    gains : (float, float)
        MIT-rule gains ``(gamma1, gamma2)`` >= 0 [1/((m/s^2)^2 s)]. Paper: 0.1, 0.1.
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
    """

    #: The paper's own damping prior (Section III.C), not the profile's.
    PROFILE_DAMPING: ClassVar[bool] = False

    order: int = 7
    damping_range: tuple[float, float] = (2500.0, 11500.0)
    gains: tuple[float, float] = (0.1, 0.1)
    hold: str = "foh"
    confidence_window: float = 10.0
    model_floor: float = 0.02
    # Derived and cached; not part of the identity of a configuration.
    _derived: dict[str, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        check_order(self.order)
        self.check_corner_model()
        check_range("damping range", self.damping_range, positive=False)
        if self.damping_range[0] < 0:
            raise ConfigError(f"damping range lower bound {self.damping_range[0]} must be >= 0")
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


class _Kernel:
    """Matrices shared by every estimator of one configuration (no per-estimator state).

    Attributes
    ----------
    n, m : int
        ``2 (sigma + 1)`` filter states and ``sigma + 1`` chaos terms.
    step_t : ndarray, shape (n + 1, n + 2)
        ``[Phi | Gamma0 | Gamma1]`` over a last row ``[0 .. 0 | 0 | 1]``:
        ``[X_k; u_k] = step_t @ [X_{k-1}; u_{k-1}; u_k]`` (Eq. 5, and the input carried on).
    poly_rows : ndarray, shape (6 (S + 1) + 2, S + 2)
        Monomial coefficients, one polynomial per row, in blocks of S + 1: ``k_s phi_j``,
        ``k_s phi_j'``, ``b_s phi_j``, ``(b_s phi_j)'``, then ``mu phi_i``, ``1``,
        ``(mu phi_i)'``, ``0``; ``b_s = b0 + b1 xi2`` and ``mu = mu0 + mu1 xi1`` (the
        constants 1 and 0 carry ``zs''`` into the error).
    take : ndarray of int, shape (n, 2)
        For each state ``[X1; X2]``, the rows of the first four blocks that weigh it in
        ``Y0`` and in ``Y1``.
    group : ndarray, shape (S + 1, n)
        0/1: sums the weighted states of equal degree ``i`` in ``xi1``.
    """

    def __init__(self, cfg: PceConfig) -> None:
        s = cfg.order
        a_det, b_det = deterministic_system(
            s, cfg.spring_stiffness, (cfg.mu0, cfg.mu1), (cfg.b0, cfg.b1)
        )
        phi, gamma0, gamma1 = discretize(a_det, b_det, cfg.sample_time, cfg.hold)
        self.n = n = a_det.shape[0]
        self.m = m = n // 2
        self.order = s
        self.step_t = np.zeros((n + 1, n + 2))
        self.step_t[:n] = np.hstack([phi, gamma0[:, None], gamma1[:, None]])
        self.step_t[n, n + 1] = 1.0
        self.poly_rows = _poly_rows(cfg)
        i_deg, j_deg = multi_indices(s)
        s1 = s + 1
        self.take = np.empty((n, 2), dtype=np.intp)
        self.take[:m, 0], self.take[m:, 0] = j_deg, 2 * s1 + j_deg
        self.take[:m, 1], self.take[m:, 1] = s1 + j_deg, 3 * s1 + j_deg
        self.group = np.zeros((s1, n))
        self.group[i_deg, np.arange(m)] = 1.0
        self.group[i_deg, m + np.arange(m)] = 1.0


def _poly_rows(cfg: PceConfig) -> FloatArray:
    """:attr:`_Kernel.poly_rows`: the polynomials the output and its gradient need."""
    s1 = cfg.order + 1
    d = s1 + 1  # b_s phi_j and mu phi_i have degree S + 1
    values = np.zeros((s1, d))
    values[:, :s1] = legendre_power_matrix(cfg.order)[:, :s1].T  # row i: phi_i
    times_xi = np.eye(d, k=1)  # p @ times_xi multiplies the polynomial p by xi
    deriv = np.diag(np.arange(1.0, d), k=-1)  # p @ deriv is p'
    spring = cfg.spring_stiffness * values
    damping = cfg.b0 * values + cfg.b1 * values @ times_xi
    inverse_mass = cfg.mu0 * values + cfg.mu1 * values @ times_xi
    one, zero = np.eye(1, d), np.zeros((1, d))
    blocks = [
        spring,
        spring @ deriv,
        damping,
        damping @ deriv,
        inverse_mass,
        one,
        inverse_mass @ deriv,
        zero,
    ]
    return np.ascontiguousarray(np.vstack(blocks))


class _FilterBuffer:
    """``[X; u_{k-1}; u_k]`` for every estimator, (n + 2, count), and its views.

    The estimator keeps two: a step reads one and writes ``[X_k; u_k]`` into the other,
    then they swap (no copy, and a refused step leaves the current one as it was).
    """

    def __init__(self, n: int, count: int) -> None:
        self.w = np.zeros((n + 2, count))
        self.x_and_u = self.w[: n + 1]  # written by the step's product
        self.x_column = self.w[:n].reshape(n, 1, count)
        self.u_in = self.w[n + 1]  # where step() puts the next zu''


#: Names of the running statistics behind ``mass_std``, rows of ``_Confidence.stats``.
_STATS = ("contraction", "mean_mass", "mass_var", "mass_rate", "mean_sensitivity")


class _Confidence:
    """The running statistics behind ``mass_std``, refreshed once per block of samples.

    Statistics are updated once per block: 20 samples = 100 ms at 200 Hz, the rate at which
    estimates are broadcast; per-sample cost stays that of the filter alone. Each sample
    writes its ``[e, -d zs''_hat/d xi1; -d zs''_hat/d xi2, -]`` into ``views[pos]``;
    :meth:`advance` counts it and, at the end of a block, refreshes ``std_out`` (kg, shape
    (count,)) in place.
    """

    def __init__(self, cfg: PceConfig, count: int, std_out: FloatArray) -> None:
        self.cfg = cfg
        self.block = max(1, round(0.1 / cfg.sample_time))
        self.alpha = min(1.0, self.block * cfg.sample_time / cfg.confidence_window)
        self.rate1 = cfg.sample_time * float(cfg.gains[0])
        lo, hi = cfg.mass_range
        self.prior_std = (hi - lo) / np.sqrt(12.0)
        self.std_out = std_out
        self.stats = np.zeros((len(_STATS), count))
        self.last_block_mass = np.zeros(count)
        self.pos = 0
        self.terms = np.zeros((self.block, count, 2, 2))
        self.gate = np.ones((self.block, count), dtype=bool)
        self.gated = False
        # For each slot: the (count, 2, 2) block, the error e (count,) and the negative
        # gradient (2, count) in it, made once (a view costs as much as a small product).
        self.views = [
            (t, t.reshape(count, 4)[:, 0], t.reshape(count, 4)[:, 1:3].T) for t in self.terms
        ]

    def reset(self, sel: BoolArray, mass: float) -> None:
        """The prior's statistics for the estimators in ``sel``."""
        self.std_out[sel] = self.prior_std
        self.stats[:, sel] = 0.0
        self.stats[1, sel] = mass
        self.last_block_mass[sel] = mass
        self.terms[:, sel] = 0.0

    def advance(self, gate: BoolArray | None) -> bool:
        """Count a committed sample; True when the block is full (call :meth:`update`)."""
        if gate is not None:
            self.gate[self.pos] = gate
            self.gated = True
        self.pos += 1
        return self.pos == self.block

    def _sensitivity(self) -> FloatArray:
        """Sum over the block of ``(d zs''_hat / d xi1)^2`` where adapting, (count,)."""
        slope = self.terms[:, :, 0, 1]
        square = slope * slope
        if self.gated:
            square *= self.gate
            self.gate[:] = True
            self.gated = False
        out: FloatArray = np.add.reduce(square, axis=0)
        return out

    def update(self, mass: FloatArray) -> None:
        """Refresh ``mass_std`` at the end of a block, ``mass`` (count,) the estimate [kg].

        Four independent parts, added in quadrature, in kg:

        * the prior's remaining share, ``prior_std * exp(-L)`` with
          ``L = sum gamma1 Ts (dzs''/dxi1)^2``: the contraction the gradient flow applies to
          an initial error of ``xi1`` in the linearized regime;
        * the jitter of the estimate about its running mean;
        * the distance still to go while it moves, ``|dm/dt| / (gamma1 <(dzs''/dxi1)^2>)``;
        * a floor for model error, ``model_floor * m``.
        """
        cfg, st, a = self.cfg, self.stats, self.alpha
        dt = self.block * cfg.sample_time
        sens = self._sensitivity()
        st[0] += self.rate1 * sens
        st[1] += a * (mass - st[1])
        st[2] += a * ((mass - st[1]) ** 2 - st[2])
        st[3] += a * ((mass - self.last_block_mass) / dt - st[3])
        st[4] += a * (sens / self.block - st[4])
        self.last_block_mass = mass
        self.pos = 0
        contraction = cfg.gains[0] * st[4]
        with np.errstate(divide="ignore"):
            to_go = np.where(contraction > 0, np.abs(st[3]) / np.maximum(contraction, 1e-300), 0.0)
        prior = self.prior_std * np.exp(-np.minimum(st[0], 700.0))
        var = prior**2 + st[2] + to_go**2 + (cfg.model_floor * mass) ** 2
        np.minimum(np.sqrt(var), self.prior_std, out=self.std_out)

    def checked_fields(self, state: Mapping[str, Any]) -> dict[str, np.ndarray]:
        """The saved statistics and ``mass_std``, each within the bound it can reach."""
        c = self.stats.shape[1]
        lo, hi = self.cfg.mass_range
        # Rounding lets an average of masses in [lo, hi] stray by an ulp or so.
        slack = 1.0 + 1e-9
        width = hi - lo
        rate = slack * width / (self.block * self.cfg.sample_time)
        bounds = {
            "contraction": (0.0, np.inf),
            "mean_mass": (lo / slack, hi * slack),
            "mass_var": (0.0, slack * width**2),
            "mass_rate": (-rate, rate),
            "mean_sensitivity": (0.0, np.inf),
            "mass_std": (0.0, self.prior_std),
        }
        return {name: state_field(state, name, (c,), float, b) for name, b in bounds.items()}

    def load(self, fields: Mapping[str, np.ndarray], mass: FloatArray) -> None:
        """Take the statistics of :meth:`checked_fields`; a new block starts."""
        for row, name in enumerate(_STATS):
            self.stats[row] = fields[name]
        self.std_out[:] = fields["mass_std"]
        self.last_block_mass = mass
        self.terms[:] = 0.0
        self.pos = 0


class PceEstimator(BatchEstimator):
    """``count`` independent PCE sprung-mass estimators (paper Section II), run as a batch.

    Parameters
    ----------
    config : PceConfig, optional
        Default ``PceConfig()``, the paper's Section III.C estimator.
    count : int
        Number of independent estimators (corners, vehicles, Monte Carlo runs).

    Notes
    -----
    ``adapt=False`` propagates ``X`` with ``zu''`` and holds ``xi``.
    :meth:`restart_filter` sets ``X = 0`` (the input held at the next sample) and keeps
    ``xi`` and the confidence statistics.
    """

    config: PceConfig

    def __init__(self, config: PceConfig | None = None, count: int = 1) -> None:
        cfg = config if config is not None else PceConfig()
        super().__init__(cfg, count)
        kernel = cfg._derived.get("kernel")
        if kernel is None:
            kernel = cfg._derived["kernel"] = _Kernel(cfg)
        self._k: _Kernel = kernel
        self._mu = np.array([cfg.mu0, cfg.mu1])
        self._b = np.array([cfg.b0, cfg.b1])
        self._rate = cfg.sample_time * np.asarray(cfg.gains, dtype=np.float64)[:, None]  # (2, 1)
        self._allocate()
        self.reset()

    def _allocate(self) -> None:
        """The per-estimator arrays, and the views into them that every step reuses."""
        k, c, s1 = self._k, self.count, self.config.order + 1
        self._buffers = tuple(_FilterBuffer(k.n, c) for _ in range(2))
        self._current = 0
        self._w = self._buffers[0].w
        self._zu_in = self._buffers[0].u_in
        self._learned = np.zeros((3, c))  # xi1, xi2, mass_std: what run() records
        self._xi = self._learned[:2]
        self._confidence = _Confidence(self.config, c, self._learned[2])
        self._fresh = np.ones(c, dtype=bool)
        self._any_fresh = True
        self._total = 0  # samples since construction; samples = total - reset_at
        self._reset_at = np.zeros(c, dtype=np.int64)
        self._powers = np.ones((s1 + 1, 2 * c))  # xi1^a for the first c columns, xi2^a after
        self._xi_tiled = np.broadcast_to(self._xi.reshape(2 * c), (s1, 2 * c))
        self._legendre = np.empty((6 * s1 + 2, 2 * c))
        self._xi2_rows = self._legendre[: 4 * s1, c:]
        xi1_rows = self._legendre[4 * s1 :, :c].reshape(2, s1 + 1, c)
        self._xi1_rows = xi1_rows.transpose(2, 1, 0)  # (count, S + 2, 2)
        # [Y0; Y1] by degree in xi1, and a last row [zs''; 0] (zs'' lands there directly).
        self._y = np.zeros((s1 + 1, 2, c))
        self._y_sums = self._y[:s1].reshape(s1, 2 * c)
        self._y_t = self._y.transpose(2, 1, 0)  # (count, 2, S + 2)
        self._zs_in = self._y[s1, 0]

    # ------------------------------------------------------------------ state
    def reset(self, mask: ArrayLike | None = None) -> None:
        """Return all estimators, or those where ``mask`` is true, to the prior."""
        sel = as_mask(mask, self.count, "reset mask")
        self.restart_filter(sel)
        self._xi[:, sel] = 0.0
        self._confidence.reset(sel, 1.0 / self._mu[0])
        self._reset_at[sel] = self._total

    def restart_filter(self, mask: ArrayLike | None = None) -> None:
        """Restart the filter state ``X`` (to 0, from the next sample) but keep the estimate.

        For a stream that resumes after a gap too long to bridge: ``X`` no longer matches
        the suspension, while ``xi`` (the mass and damping learnt so far) is still right.
        Hold adaptation for a few body periods afterwards (``adapt=False``) so the start-up
        transient of ``X`` does not pull ``xi``.
        """
        sel = as_mask(mask, self.count, "restart mask")
        self._w[: self._k.n + 1, sel] = 0.0
        self._fresh |= sel
        self._any_fresh = bool(self._fresh.any())

    @property
    def mass(self) -> FloatArray:
        """Sprung-mass estimate ``1 / mu(xi1)`` [kg], shape (count,)."""
        out: FloatArray = 1.0 / (self._mu[0] + self._mu[1] * self._xi[0])
        return out

    @property
    def damping(self) -> FloatArray:
        """Damping estimate ``b_s(xi2)`` [N*s/m], shape (count,)."""
        out: FloatArray = self._b[0] + self._b[1] * self._xi[1]
        return out

    @property
    def mass_std(self) -> FloatArray:
        """1-sigma of ``mass`` [kg], refreshed every 0.1 s, shape (count,)."""
        out: FloatArray = self._learned[2].copy()
        return out

    @property
    def samples(self) -> np.ndarray:
        """Samples processed since each estimator's last reset, shape (count,)."""
        return self._total - self._reset_at

    @property
    def filter_state(self) -> FloatArray:
        """``X_k`` of Eq. (5) for each estimator, shape (count, 2 (sigma+1))."""
        return self._w[: self._k.n].T.copy()

    # ------------------------------------------------------------------ update
    def _step(self, zu: FloatArray, zs: FloatArray, gate: BoolArray | None) -> None:
        """One sample; the three steps of the module docstring. Nothing changes on error."""
        k, w = self._k, self._w
        if zu is not self._zu_in:  # from run(): rows of the record
            self._zu_in[:] = zu
            self._zs_in[:] = zs
        if self._any_fresh:
            # A fresh estimator starts from X = 0 with the input held at its first sample.
            w[k.n, self._fresh] = self._zu_in[self._fresh]
        following = self._buffers[1 - self._current]
        np.matmul(k.step_t, w, out=following.x_and_u)  # 1. X_k (and u_k carried on)
        terms, error, slope = self._confidence.views[self._confidence.pos]
        self._output_terms(following.x_column, terms)
        # 2. e_k is in ``error``. The gate multiplies it first: a held estimator's step is
        # exactly 0, even where gamma * e * grad would overflow.
        held = error if gate is None else error * gate
        update = (self._rate * held) * slope  # -(3.) before the clip, (2, count)
        # An overflow (NaN or inf) reaches the sum; one scalar test instead of a full
        # isfinite, which only runs when the sum itself overflowed.
        if not math.isfinite(np.add.reduce(update, axis=None)) and not np.isfinite(update).all():
            self._refuse()
        self._current = 1 - self._current
        self._w = following.w
        self._zu_in = following.u_in
        if self._any_fresh:
            self._fresh[:] = False
            self._any_fresh = False
        xi = self._xi
        xi -= update  # 3. with the clip (np.clip's wrapper costs more than these two)
        np.minimum(xi, 1.0, out=xi)
        np.maximum(xi, -1.0, out=xi)
        self._total += 1
        if self._confidence.advance(gate):
            self._confidence.update(self.mass)

    def _output_terms(self, x_column: FloatArray, out: FloatArray) -> None:
        """``[[e_k, -d zs''_hat/d xi1], [-d zs''_hat/d xi2, -]]`` at ``xi_k`` into ``out``.

        ``x_column`` is ``X_k`` shaped (n, 1, count); ``out`` has shape (count, 2, 2). See
        "How step 2 and the gradient are computed" in the module docstring.
        """
        k, c = self._k, self.count
        np.multiply.accumulate(self._xi_tiled, axis=0, out=self._powers[1:])  # xi .. xi^(S+1)
        np.matmul(k.poly_rows, self._powers, out=self._legendre)
        weighted = self._xi2_rows.take(k.take, axis=0) * x_column  # (n, 2, count)
        np.matmul(k.group, weighted.reshape(k.n, 2 * c), out=self._y_sums)  # Y0, Y1
        np.matmul(self._y_t, self._xi1_rows, out=out)

    # ------------------------------------------------------------------ run()
    def _snapshot(self) -> FloatArray:
        return self._learned

    def _estimates(self, history: FloatArray) -> EstimateRun:
        return EstimateRun(
            mass=1.0 / (self._mu[0] + self._mu[1] * history[:, 0]),
            damping=self._b[0] + self._b[1] * history[:, 1],
            mass_std=history[:, 2].copy(),
        )

    # ------------------------------------------------------------------ persistence
    _KIND: ClassVar[str] = "PceEstimator"
    _VERSION: ClassVar[int] = 2

    def state_dict(self) -> dict[str, Any]:
        """What was learnt (JSON-friendly): ``xi``, the confidence statistics, the sample
        count, with the configuration and its fingerprint. Not the filter state."""
        state = self._state_header()
        state["xi"] = self._xi.T.tolist()
        state["mass_std"] = self._learned[2].tolist()
        state["samples"] = self.samples.tolist()
        state.update(zip(_STATS, self._confidence.stats.tolist(), strict=True))
        return state

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Resume from :meth:`state_dict` with a fresh filter (``X = 0``).

        Every field is checked for type, shape and range before anything changes.

        Raises
        ------
        StateFileError
            A state of another kind, version, configuration or count, or a field outside
            its range (the message names the field, the value and the bound).
        """
        self._check_state_header(state)
        c = self.count
        xi = state_field(state, "xi", (c, 2), float, (-1.0, 1.0))
        samples = state_field(state, "samples", (c,), int, (0, 2**62))
        fields = self._confidence.checked_fields(state)
        self.reset()
        self._xi[:] = xi.T
        self._reset_at[:] = self._total - samples
        self._confidence.load(fields, self.mass)
