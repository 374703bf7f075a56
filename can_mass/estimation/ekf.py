"""Joint extended Kalman filter on the base-excitation model: the estimator most engineers
would reach for instead of polynomial chaos.

The state is the paper's Eq. (2) augmented with its two unknown parameters as random walks,
``[x1, x2, mu, b_s]`` with ``x1 = zs - zu``, ``x2 = x1'``, ``mu = 1 / m_s``:

    x1' = x2
    x2' = -k_s mu x1 - b_s mu x2 - zu''          (input: measured unsprung acceleration)
    mu' = w_mu ,  b_s' = w_b                     (random walks)
    zs''_meas = -k_s mu x1 - b_s mu x2 + v       (output: measured sprung acceleration)

The model is bilinear in state and parameters, hence the *extended* filter.

Discretization. Prediction from sample k-1 to k integrates the state equation with one
classical Runge-Kutta 4 step of length Ts, the input ``zu''`` interpolated linearly between
the two samples (a first-order hold, like the PCE's default): for this linear-in-x system
RK4 is the 4th-order Taylor polynomial of the exact transition, with a relative error of
about ``(Ts |lambda|)^5 / 120 < 1e-8`` at the body mode. The Jacobians are analytic: with
the tangent of the RK4 map itself (each stage's Jacobian applied to the previous stage's
tangent), which is the exact Jacobian of the discrete prediction that is used; its
state block is the RK4 polynomial ``I + M + M^2/2 + M^3/6 + M^4/24`` of ``M = Ts A``.

Scaling. Internally the parameters are ``p = mu * m0`` and ``q = b_s / b0`` with
``m0, b0`` the initial mass and damping, so all four states are of order 0.01-1 and the
4x4 covariance is well conditioned (``mu`` itself is ~1e-3 while ``b_s`` is ~1e4).

Noise. The measured ``zu''`` carries white noise of 1-sigma ``input_noise_std``; through
the first-order hold a noise sample on each end of the interval enters the state, which
gives, to leading order in Ts, ``Q_x = sigma_u^2 [[5 Ts^4/36, Ts^3/4], [Ts^3/4, Ts^2/2]]``
(the correlation this creates between consecutive steps is neglected). The parameters walk
with ``mass_walk_std`` [kg/sqrt(s)] and ``damping_walk_std`` [N*s/m/sqrt(s)]; the mass walk is
mapped to ``mu`` through d mu = -d m / m^2 at the current estimate. The covariance update is
in Joseph form and symmetrized, so it stays symmetric positive definite.

Projection. After each update ``mu`` and ``b_s`` are projected onto the configured physical
ranges (the PCE's prior support by default): an EKF whose ``mu`` or ``b_s`` went negative
would predict with an unstable model and diverge. The reported ``mass = 1 / mu`` is therefore
inside ``mass_range`` and never NaN. ``mass_std = std(mu) / mu^2`` (delta method).

The filter and what is learnt. ``adapt=False`` predicts (state and covariance, process
noise included) and skips the measurement update: the parameters are held, their
variance grows by the random walk, and ``x1, x2`` follow ``zu''`` alone.
:meth:`EkfEstimator.restart_filter` sets ``x1 = x2 = 0`` with their initial covariance and
no correlation with the parameters, keeping ``mu``, ``b_s`` and their covariance. The saved
state is those parameters and their 2x2 covariance; a loaded estimator restarts its filter.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from can_mass.errors import StateFileError
from can_mass.estimation.base import (
    BatchEstimator,
    BoolArray,
    EstimateRun,
    FloatArray,
    PeerConfig,
    as_mask,
    check_nonnegative,
    check_positive,
    state_field,
)

__all__ = ["EkfConfig", "EkfEstimator"]


@dataclass(frozen=True)
class EkfConfig(PeerConfig):
    """Configuration of the joint EKF.

    Attributes
    ----------
    spring_stiffness, sample_time, mass_range, converged_rel_std
        The vehicle's corner (:class:`~.base.CornerModelConfig`); the parameters are projected
        onto ``mass_range``.
    initial_mass, initial_damping, initial_mass_std, initial_damping_std, damping_range
        The start and bounds every peer shares (:class:`~.base.PeerConfig`; the mass 1-sigma is
        mapped to ``mu`` by the delta method).
    initial_displacement_std, initial_velocity_std : float
        Initial 1-sigma of the suspension displacement x1 [m] and velocity x2 [m/s]
        (the initial state itself is 0).
    input_noise_std : float
        1-sigma of the white noise on the measured unsprung acceleration zu'' [m/s^2]
        (paper Section IV: 0.54); it is the state process noise. >= 0.
    measurement_noise_std : float
        1-sigma of the white noise on the measured sprung acceleration zs'' [m/s^2]
        (paper Section IV: 0.54). > 0.
    mass_walk_std : float
        Random-walk intensity of the sprung mass [kg/sqrt(s)]: the filter's memory. >= 0.
    damping_walk_std : float
        Random-walk intensity of the damping [N*s/m/sqrt(s)]. >= 0.
    """

    initial_displacement_std: float = 0.05
    initial_velocity_std: float = 0.5
    input_noise_std: float = 0.54
    measurement_noise_std: float = 0.54
    mass_walk_std: float = 0.5
    damping_walk_std: float = 5.0

    def __post_init__(self) -> None:
        self.check_peer_start()
        check_positive("initial_displacement_std", self.initial_displacement_std)
        check_positive("initial_velocity_std", self.initial_velocity_std)
        check_positive("measurement_noise_std", self.measurement_noise_std)
        check_nonnegative("input_noise_std", self.input_noise_std)
        check_nonnegative("mass_walk_std", self.mass_walk_std)
        check_nonnegative("damping_walk_std", self.damping_walk_std)


class EkfEstimator(BatchEstimator):
    """``count`` independent joint EKFs, vectorized with batched 4x4 covariances.

    Parameters
    ----------
    config : EkfConfig
        Shared configuration.
    count : int
        Number of independent estimators (corners, vehicles, Monte Carlo runs).

    Attributes
    ----------
    mass, damping, mass_std : ndarray, shape (count,)
        Current estimates [kg], [N*s/m] and the 1-sigma of ``mass`` [kg].
    """

    config: EkfConfig

    def __init__(self, config: EkfConfig | None = None, count: int = 1) -> None:
        cfg = config if config is not None else EkfConfig()
        super().__init__(cfg, count)
        n = self.count
        h = cfg.sample_time
        m0, b0 = cfg.initial_mass, cfg.initial_damping
        self._m0, self._b0, self._h = m0, b0, h
        self._c1 = cfg.spring_stiffness / m0  # k mu = c1 p
        self._c2 = b0 / m0  # b mu = c2 p q
        self._p_bounds = (m0 / cfg.mass_range[1], m0 / cfg.mass_range[0])
        self._q_bounds = (cfg.damping_range[0] / b0, cfg.damping_range[1] / b0)
        su2 = cfg.input_noise_std**2
        q = np.zeros((4, 4))
        q[0, 0] = su2 * 5.0 * h**4 / 36.0
        q[0, 1] = q[1, 0] = su2 * h**3 / 4.0
        q[1, 1] = su2 * h**2 / 2.0
        q[3, 3] = (cfg.damping_walk_std / b0) ** 2 * h
        self._q = q
        # p = m0 / m, so dp = -m0 dm / m^2 = -dm p^2 / m0.
        self._qp_scale = (cfg.mass_walk_std / m0) ** 2 * h
        self._r = cfg.measurement_noise_std**2
        self._p0 = np.diag(
            [
                cfg.initial_displacement_std**2,
                cfg.initial_velocity_std**2,
                (cfg.initial_mass_std / m0) ** 2,
                (cfg.initial_damping_std / b0) ** 2,
            ]
        )
        self._eye = np.eye(4)
        # Work arrays reused by every step: the stage Jacobian (only row 1 changes) and H.
        self._jac = np.zeros((n, 4, 4))
        self._jac[:, 0, 1] = 1.0
        self._stage0 = np.zeros((n, 4, 5))
        self._stage0[:, :, :4] = self._eye
        self._hx = np.empty((n, 4))
        self._x = np.empty((n, 4))
        self._cov = np.empty((n, 4, 4))
        self._u_prev = np.empty(n)
        self._seen = np.empty(n, dtype=np.int64)
        self._snap = np.empty((3, n))
        self._fresh = True
        self.reset()

    def reset(self, mask: ArrayLike | None = None) -> None:
        """Re-initialize all estimators, or those where the boolean ``mask`` (count,) is set."""
        m = as_mask(mask, self.count, "reset mask")
        self._x[m] = (0.0, 0.0, 1.0, 1.0)
        self._cov[m] = self._p0
        self._u_prev[m] = 0.0
        self._seen[m] = 0
        self._fresh = self._fresh or bool(m.any())

    def restart_filter(self, mask: ArrayLike | None = None) -> None:
        """Restart ``x1, x2`` at 0 with their initial covariance; keep the parameters."""
        m = as_mask(mask, self.count, "restart mask")
        self._x[m, :2] = 0.0
        self._cov[m, :2, :] = 0.0
        self._cov[m, :, :2] = 0.0
        self._cov[m, :2, :2] = self._p0[:2, :2]
        self._u_prev[m] = 0.0
        self._seen[m] = 0
        self._fresh = self._fresh or bool(m.any())

    @property
    def mass(self) -> FloatArray:
        return self._m0 / self._x[:, 2]

    @property
    def damping(self) -> FloatArray:
        return self._b0 * self._x[:, 3]

    @property
    def mass_std(self) -> FloatArray:
        p = self._x[:, 2]
        return np.sqrt(self._cov[:, 2, 2]) * self._m0 / (p * p)

    def _snapshot(self) -> FloatArray:
        snap = self._snap
        snap[:2] = self._x[:, 2:].T
        snap[2] = self._cov[:, 2, 2]
        return snap

    def _estimates(self, history: FloatArray) -> EstimateRun:
        p = history[:, 0]
        return EstimateRun(
            mass=self._m0 / p,
            damping=self._b0 * history[:, 1],
            mass_std=np.sqrt(history[:, 2]) * self._m0 / (p * p),
        )

    def _predict(
        self, x: FloatArray, u0: FloatArray, u1: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """One RK4 step of length Ts from state ``x`` (count, 4), input ramping u0 -> u1.

        Returns the predicted displacement and velocity (count,) and the Jacobian
        F = d z_k / d z_{k-1} (count, 4, 4) of the whole augmented state.
        """
        h, c1 = self._h, self._c1
        p, q = x[:, 2], x[:, 3]
        c2p = self._c2 * p
        c2q = self._c2 * q
        # RK4 on the augmented state z = [x1, x2, p, q] together with its tangent
        # (dk_i = J(y_i) dy_i, dy_1 = I), which is the exact Jacobian of this RK4 map.
        # Both ride in one (count, 4, 5) array per stage: columns 0-3 the tangent, column 4
        # the stage state [y1, y2, 0, 0]. Since J(y) = [A | dA y] with A acting on the
        # (x1, x2) block, J(y) @ [y1, y2, 0, 0] = A y, so one batched matmul gives both
        # the tangent and the stage derivative, less the input term. Only row 1 of J
        # varies: [-c1 p, -c2 p q, -c1 y1 - c2 q y2, -c2 p y2] (J[0, 1] = 1).
        jac = self._jac
        jac[:, 1, 0] = -c1 * p
        jac[:, 1, 1] = -c2p * q
        base = self._stage0
        base[:, 0, 4] = x[:, 0]
        base[:, 1, 4] = x[:, 1]
        hh = 0.5 * h
        um = 0.5 * (u0 + u1)
        jac[:, 1, 2] = -c1 * x[:, 0] - c2q * x[:, 1]
        jac[:, 1, 3] = -c2p * x[:, 1]
        k = jac @ base
        k[:, 1, 4] -= u0
        total = k.copy()
        for frac, u, weight in ((hh, um, 2.0), (hh, um, 2.0), (h, u1, 1.0)):
            stage = base + frac * k
            y1, y2 = stage[:, 0, 4], stage[:, 1, 4]
            jac[:, 1, 2] = -c1 * y1 - c2q * y2
            jac[:, 1, 3] = -c2p * y2
            k = jac @ stage
            k[:, 1, 4] -= u
            total += weight * k
        out = base + (h / 6.0) * total
        return out[:, 0, 4], out[:, 1, 4], out[:, :, :4]

    def _step(self, zu: FloatArray, zs: FloatArray, gate: BoolArray | None) -> None:
        """Predict to the sample, then update with it (where ``gate``; see the module doc)."""
        # The first sample has no predecessor: hold it over the (notional) step before it.
        if self._fresh:
            u0 = np.where(self._seen == 0, zu, self._u_prev)
            self._fresh = False
        else:
            u0 = self._u_prev
        x = self._x
        x1n, x2n, big_f = self._predict(x, u0, zu)
        p = x[:, 2]
        # swapaxes, not .mT: numpy 1.26 (the lowest supported, tested in CI) has no .mT.
        cov = big_f @ self._cov @ big_f.swapaxes(-1, -2) + self._q
        cov[:, 2, 2] += self._qp_scale * (p * p) ** 2
        state, cov_new = self._update(x, x1n, x2n, cov, zs)
        if gate is not None:
            state[~gate, 0] = x1n[~gate]
            state[~gate, 1] = x2n[~gate]
            state[~gate, 2:] = x[~gate, 2:]
            cov_new[~gate] = cov[~gate]
        self._x = state
        self._cov = cov_new
        self._u_prev = zu.copy()
        self._seen += 1

    def _update(
        self, x: FloatArray, x1n: FloatArray, x2n: FloatArray, cov: FloatArray, zs: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Measurement update of the prediction ``(x1n, x2n, mu, b_s)``, ``cov``, then the
        projection of the parameters onto their ranges. Returns the state and covariance."""
        c1 = self._c1
        p, q = x[:, 2], x[:, 3]
        a21 = -c1 * p
        c2p = self._c2 * p
        c2q = self._c2 * q
        a22 = -c2p * q
        # Update with zs''_meas = -k mu x1 - b mu x2; H = [a21, a22, d/dp, d/dq] at x_k|k-1.
        hx = self._hx
        hx[:, 0] = a21
        hx[:, 1] = a22
        hx[:, 2] = -c1 * x1n - c2q * x2n
        hx[:, 3] = -c2p * x2n
        innov = zs - (a21 * x1n + a22 * x2n)
        ph = (cov @ hx[:, :, None])[:, :, 0]
        s = (hx[:, None, :] @ ph[:, :, None])[:, 0, 0] + self._r
        gain = ph / s[:, None]
        state = np.empty_like(x)
        state[:, 0] = x1n
        state[:, 1] = x2n
        state[:, 2:] = x[:, 2:]
        state += gain * innov[:, None]
        # Joseph form: (I - K H) P (I - K H)^T + K R K^T, then symmetrized.
        ikh = self._eye - gain[:, :, None] * hx[:, None, :]
        cov = ikh @ cov @ ikh.swapaxes(-1, -2) + self._r * (gain[:, :, None] * gain[:, None, :])
        cov = 0.5 * (cov + cov.swapaxes(-1, -2))
        state[:, 2] = np.minimum(np.maximum(state[:, 2], self._p_bounds[0]), self._p_bounds[1])
        state[:, 3] = np.minimum(np.maximum(state[:, 3], self._q_bounds[0]), self._q_bounds[1])
        return state, cov

    # ------------------------------------------------------------------ persistence
    _KIND: ClassVar[str] = "EkfEstimator"
    _VERSION: ClassVar[int] = 1

    def state_dict(self) -> dict[str, Any]:
        """What was learnt: the scaled parameters ``p = m0 / m_s``, ``q = b_s / b0`` and
        their 2x2 covariance, with the configuration's fingerprint."""
        state = self._state_header()
        state["mu_scaled"] = self._x[:, 2].tolist()
        state["damping_scaled"] = self._x[:, 3].tolist()
        state["param_cov"] = self._cov[:, 2:, 2:].tolist()
        return state

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Resume from :meth:`state_dict` with the filter restarted (``x1 = x2 = 0``).

        Raises
        ------
        StateFileError
            A state of another kind, configuration or count, or a field outside its range:
            parameters outside their projection ranges, a covariance that is not symmetric
            positive definite or whose standard deviations exceed twice the initial ones.
        """
        self._check_state_header(state)
        c = self.count
        p = state_field(state, "mu_scaled", (c,), float, self._p_bounds)
        q = state_field(state, "damping_scaled", (c,), float, self._q_bounds)
        cov = state_field(state, "param_cov", (c, 2, 2), float)
        limit = 4.0 * np.diag(self._p0)[2:]  # (2 x initial std)^2; a random walk needs years
        diag = cov[:, [0, 1], [0, 1]]
        det = diag[:, 0] * diag[:, 1] - cov[:, 0, 1] * cov[:, 1, 0]
        bad = (cov[:, 0, 1] != cov[:, 1, 0]) | (diag <= 0).any(axis=1) | (det <= 0)
        bad |= (diag > limit).any(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise StateFileError(
                f"state field 'param_cov' of estimator {i} ({cov[i].tolist()}) is not a "
                f"symmetric positive definite covariance with variances <= {limit.tolist()}"
            )
        self.reset()
        self._x[:, 2] = p
        self._x[:, 3] = q
        self._cov[:, 2:, 2:] = cov
