"""The vehicle estimator: one rigid body on four suspensions, fitted to all eight accelerometers.

The per-corner estimators treat a vehicle as four independent quarter cars; it is one body (issue
18: +12 to +42 % in total mass on a full vehicle). This estimator fits the body of
:mod:`.rigid_body` to the drive: the four unsprung accelerations are the base excitation, the four
body accelerations the outputs; the springs, tyres, anti-roll bars and geometry are known from the
:class:`~can_mass.vehicles.VehicleProfile`. Unknown are the total sprung mass ``M``, the centre of
gravity ``(a, e)``, the inertias ``Iyy``, ``Ixx`` (and a product ``Ixy``, which a load off the axes
has), and the two damper branches of each axle, ten parameters ``theta``.

The design (measured in docs/ml_design.md, "The vehicle estimator"):

1. **A model linear in what is unknown.** With ``W = M0^-1`` the inverse mass matrix about the
   front axle's centre and ``F`` the suspension forces, ``zs'' = J W J^T F``; ``F = -K x - sum_k
   c_k D_k(v)`` is linear in the damper branches ``c_k``. So ``zs'' = J B phi`` with the 15
   regressors ``phi = (J^T K x, J^T D_k v)`` and ``B = W [I, c_1 I, ..., c_4 I]`` (3, 15): a
   least-squares problem whose **sufficient statistics** (``phi phi^T`` 15 x 15, ``phi zs''^T``
   15 x 4) are summed per block of 20 samples; every 0.1 s the fit is solved from them, whatever
   the drive's length. No collocation grid over ten parameters is needed: the global answer is
   the unconstrained least-squares ``B`` (one linear solve, no start point, no gain), refined to
   the rigid-body structure by Gauss-Newton on ``theta`` (10 parameters, closed-form gradients
   from the same sums).
2. **Deflections without drift.** ``x`` and ``v`` are the suspension's relative acceleration
   ``zs'' - zu''`` integrated; integration drifts (sensor bias, noise). Every signal, the outputs
   and the regressors, goes through one third-order high-pass ``s^3 / (s + w)^3`` (bilinear, so
   the integrations are exact trapezoids): a linear filter applied to both sides keeps the
   linear model exact, and only the damper's branch split sees the (sub-``w``) part of ``v``
   that is lost.
3. **Errors in variables.** The outputs are the noisiest signals and sit on the left; the
   regressors are integrals, in which the accelerometers' white noise is small (its share is
   measured in docs/ml_design.md).
4. **Confidence.** The sandwich ``H^-1 V H^-1`` with ``V`` the Newey-West variance of the
   per-block scores (coloured residuals), the delta method to every output, a relative model
   floor.
5. **Load changes, standstill, prior**: as PCE-ML (:mod:`.pce_ml`). Blocks whose unsprung power
   is within ``min_excitation`` times the noise are not learnt (HOLD, no drift while parked);
   driving on after a stop opens a second window (the long one minus a snapshot), fitted at
   every check (2 s) and compared with the long one; a confirmed change gives the long window the
   post-stop data, with the dampers (which a payload does not change) carried over as a prior.
   Estimates are reported inside the prior, flagged ``out_of_prior`` beyond it.
6. **Sensor check.** The warp combination ``w^T zs''`` of a rigid body is zero; its power is
   compared with the sensor noise's, and each corner's fit residual with the others', to name a
   corner whose sensor disagrees (``sensor_inconsistent``). A twisting frame puts the warp on all
   four corners alike (as its pattern ``w`` does); a bad sensor puts it on one.

``count`` is 4, one vehicle's corners FL FR RL RR: :attr:`mass` and :attr:`mass_std` are the
static corner loads, so the vehicle estimator plugs into the same per-corner pipeline.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.signal import bilinear, lfilter, lfilter_zi

from can_mass.errors import ConfigError, StateFileError
from can_mass.vehicles import VehicleProfile

from .base import (
    DEFAULT_VEHICLE,
    SAMPLE_TIME,
    BatchEstimator,
    BoolArray,
    EstimateRun,
    EstimatorConfig,
    FloatArray,
    as_mask,
    check_positive,
    check_range,
    config_fingerprint,
    state_field,
)
from .rigid_body import (
    body_of_mass_matrix,
    corner_jacobian,
    corner_load_jacobian,
    damper_masks,
    mass_matrix,
    mass_matrix_derivatives,
    stiffness_matrix,
    warp_vector,
)

#: Samples per estimate refresh: 0.1 s at 200 Hz, the MassEst period.
REFRESH_S = 0.1
#: Seconds between the global solutions and the load-change checks (as PCE-ML's CHECK_S).
CHECK_S = 2.0
#: Parameters: six of the body, four damper branches.
N_THETA = 10
#: Regressors: the known spring/bar forces and four damper branches, three generalized each.
N_PHI = 15
#: A sample beyond this [m/s^2] (about 1000 g) is no suspension's: refused.
ABSURD_ACCELERATION = 1.0e4
#: The 4th difference of white noise has 70 times its variance (1 + 16 + 36 + 16 + 1).
_D4_GAIN = 70.0


@dataclass(frozen=True)
class VehicleConfig(EstimatorConfig):
    """Configuration of the vehicle estimator.

    Parameters
    ----------
    profile : VehicleProfile
        The vehicle: geometry, suspension (springs, tyres, bars), the prior ranges of the total
        mass and the centre of gravity, and the damping prior (per corner branch).
    sample_time : float
        ``Ts`` [s].
    highpass_hz : float
        Corner of the third-order high-pass every signal passes [Hz] (docs/ml_design.md).
    velocity_hz, warp_velocity_hz : float
        Leak [Hz] of the integrators that give the suspension velocities for the damper's branch
        split: the body modes' part (held by the springs, little below 1 Hz) and the warp part
        (the road's twist rate, which no spring holds: integrated from the unsprung sensors
        alone, with a lower leak).
    pitch_index_range, roll_index_range : (float, float)
        Prior of the dynamic indices ``Iyy / (M a b)`` and ``Ixx / (M (t/2 - e)(t/2 + e))``: the
        inertias are searched from a fifth of the low end to five times the high end.
    noise_std_prior : float
        Sensor noise 1-sigma assumed before the online estimate has data [m/s^2].
    min_excitation : float
        A block is learnt from when the unsprung power exceeds this many times the noise power.
    stop_s : float
        Unexcited time [s] after which driving on opens the post-stop window.
    warmup_s : float
        After a (re)start of the filters, samples are not learnt from for this long [s].
    min_samples_s : float
        Learnt time [s] before an estimate is ready.
    change_min_s : float
        Post-stop data [s] before the post-stop window is compared with the long one.
    change_rel, change_z, change_confirm
        A load change: total masses that differ by more than ``change_rel`` with a z-score above
        ``change_z`` at ``change_confirm`` consecutive checks.
    score_lags_s : float
        Newey-West lag window [s].
    model_floor : float
        Relative 1-sigma added in quadrature to the total and the corner loads.
    cg_floor : float
        1-sigma [m] added in quadrature to the centre of gravity.
    converged_rel_std : float
        ``mass_std / mass`` of a corner at or below which it counts as converged.
    sensor_ratio : float
        A corner is named inconsistent when its fit residual power exceeds this many times the
        median of the other three, while the warp residual exceeds ``sensor_warp`` times its noise
        power.
    sensor_warp : float
    """

    profile: VehicleProfile = DEFAULT_VEHICLE
    sample_time: float = SAMPLE_TIME
    highpass_hz: float = 0.2
    velocity_hz: float = 0.05
    warp_velocity_hz: float = 0.01
    pitch_index_range: tuple[float, float] = (0.7, 1.3)
    roll_index_range: tuple[float, float] = (0.7, 1.3)
    noise_std_prior: float = 0.54
    min_excitation: float = 2.0
    stop_s: float = 2.0
    warmup_s: float = 2.0
    min_samples_s: float = 5.0
    change_min_s: float = 6.0
    change_rel: float = 0.04
    change_z: float = 5.0
    change_confirm: int = 3
    score_lags_s: float = 3.0
    model_floor: float = 0.002
    cg_floor: float = 0.005
    converged_rel_std: float = 0.02
    sensor_ratio: float = 6.0
    sensor_warp: float = 4.0
    _derived: dict[str, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.profile, VehicleProfile):
            raise ConfigError(f"profile {self.profile!r} must be a VehicleProfile")
        check_positive("sample_time", self.sample_time)
        check_positive("highpass_hz", self.highpass_hz)
        if self.highpass_hz >= 0.25 / self.sample_time:
            raise ConfigError(f"highpass_hz {self.highpass_hz} must be far below Nyquist")
        check_range("pitch_index_range", self.pitch_index_range)
        check_range("roll_index_range", self.roll_index_range)
        for name in ("velocity_hz", "warp_velocity_hz"):
            check_positive(name, getattr(self, name))
        for name in ("noise_std_prior", "stop_s", "warmup_s", "min_samples_s", "change_min_s",
                     "change_z", "score_lags_s", "converged_rel_std", "sensor_ratio",
                     "sensor_warp"):  # fmt: skip
            check_positive(name, getattr(self, name))
        for name in ("min_excitation", "change_rel", "model_floor", "cg_floor"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ConfigError(f"{name} {value!r} must be a finite number >= 0")
        if not (isinstance(self.change_confirm, int) and self.change_confirm >= 1):
            raise ConfigError(f"change_confirm {self.change_confirm!r} must be an integer >= 1")
        if round(REFRESH_S / self.sample_time) < 1:
            raise ConfigError(f"sample time {self.sample_time} s exceeds the refresh period")

    @property
    def block(self) -> int:
        """Samples per refresh (20 at 200 Hz)."""
        return max(1, round(REFRESH_S / self.sample_time))

    def to_dict(self) -> dict[str, Any]:
        """JSON values; the profile as its TOML tables (not where it was read from)."""
        out: dict[str, Any] = {}
        for name in self.__dataclass_fields__:
            if name.startswith("_"):
                continue
            value = getattr(self, name)
            if name == "profile":
                value = value.to_dict()
            out[name] = list(value) if isinstance(value, tuple) else value
        return out

    def fingerprint(self) -> str:
        """A short hash of :meth:`to_dict` (for saved states)."""
        return config_fingerprint(_Plain(self.to_dict()))

    def for_vehicle(self, profile: VehicleProfile) -> VehicleConfig:
        """This configuration on another vehicle."""
        return replace(self, profile=profile)

    # -- what the configuration implies --------------------------------------------------
    def prior_box(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """The prior (lower, upper) of ``theta`` and the wider search box (lower, upper)."""
        p = self.profile.prior
        length = self.profile.wheelbase
        half_t = 0.5 * min(self.profile.axle_track(0), self.profile.axle_track(1))
        m_lo, m_hi = p.total_mass
        a_lo, a_hi = p.cg_from_front
        e_lo, e_hi = p.cg_lateral
        pitch_lo = self.pitch_index_range[0] * m_lo * min(a * (length - a) for a in p.cg_from_front)
        pitch_hi = self.pitch_index_range[1] * m_hi * (0.5 * length) ** 2
        roll_lo = self.roll_index_range[0] * m_lo * (half_t**2 - max(e_lo**2, e_hi**2))
        roll_hi = self.roll_index_range[1] * m_hi * half_t**2
        ixy = 0.3 * math.sqrt(pitch_hi * roll_hi)
        c_lo, c_hi = p.damping
        lower = np.array([m_lo, a_lo, e_lo, pitch_lo, roll_lo, -ixy] + [c_lo] * 4)
        upper = np.array([m_hi, a_hi, e_hi, pitch_hi, roll_hi, ixy] + [c_hi] * 4)
        box_lo = np.array(
            [m_lo / 2.0, 0.02 * length, -0.9 * half_t, pitch_lo / 5.0, roll_lo / 5.0, -3 * ixy]
            + [c_lo / 5.0] * 4
        )
        box_hi = np.array(
            [m_hi * 2.0, 0.98 * length, 0.9 * half_t, pitch_hi * 5.0, roll_hi * 5.0, 3 * ixy]
            + [c_hi * 3.0] * 4
        )
        return lower, upper, box_lo, box_hi

    def leaky_integrators(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(b, a) of ``1 / (s + w)`` at ``velocity_hz`` and at ``warp_velocity_hz`` (bilinear)."""
        fs = 1.0 / self.sample_time
        out: list[FloatArray] = []
        for hz in (self.velocity_hz, self.warp_velocity_hz):
            b, a = bilinear([1.0], [1.0, 2.0 * math.pi * hz], fs)
            out += [np.asarray(b), np.asarray(a)]
        return out[0], out[1], out[2], out[3]

    def filters(self) -> tuple[FloatArray, ...]:
        """(b_acc, b_vel, b_disp, a): the high-pass ``s^3/(s+w)^3`` and its first and second
        integrals ``s^2/(s+w)^3``, ``s/(s+w)^3``, bilinear at ``sample_time``."""
        got = self._derived.get("filters")
        if got is None:
            w = 2.0 * math.pi * self.highpass_hz
            den = np.poly([-w, -w, -w])
            fs = 1.0 / self.sample_time
            out = []
            for num in ([1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0]):
                b, a = bilinear(num, den, fs)
                out.append(np.asarray(b))
            got = (*out, np.asarray(a))
            self._derived["filters"] = got
        return tuple(got)


@dataclass(frozen=True)
class _Plain:
    """A dict behind the ``asdict`` the fingerprint uses (the profile is already plain)."""

    values: dict[str, Any]


@dataclass(frozen=True)
class VehicleRun(EstimateRun):
    """The vehicle estimates after each sample of an offline run (``T`` samples).

    ``mass`` and ``mass_std`` (T, 4) are the static corner loads [kg] (as ``corner_load``), so
    that a vehicle run reads like four corners; ``damping`` (T, 4) is each corner's axle's
    equivalent linear damping [N*s/m].

    Attributes
    ----------
    total_mass, total_mass_std : ndarray, shape (T,)
        Total sprung mass and its 1-sigma [kg].
    cg_from_front, cg_from_front_std, cg_lateral, cg_lateral_std : ndarray, shape (T,)
        Centre of gravity behind the front axle and to the left, with 1-sigmas [m].
    corner_load, corner_load_std : ndarray, shape (T, 4)
        Static corner loads FL FR RL RR and 1-sigmas [kg] (``VehicleProfile.static_corner_loads``).
    axle_load, axle_load_std : ndarray, shape (T, 2)
        Front and rear axle loads and 1-sigmas [kg].
    pitch_inertia, roll_inertia : ndarray, shape (T,)
        ``Iyy`` and ``Ixx`` about the centre of gravity [kg*m^2].
    ready, out_of_prior, excited, verifying : ndarray of bool, shape (T,)
        The estimator's validity flags (see :class:`VehicleEstimator`).
    sensor_inconsistent : ndarray of bool, shape (T, 4)
        The corners whose sensor disagrees with the rigid body.
    """

    total_mass: FloatArray = field(default_factory=lambda: np.empty(0))
    total_mass_std: FloatArray = field(default_factory=lambda: np.empty(0))
    cg_from_front: FloatArray = field(default_factory=lambda: np.empty(0))
    cg_from_front_std: FloatArray = field(default_factory=lambda: np.empty(0))
    cg_lateral: FloatArray = field(default_factory=lambda: np.empty(0))
    cg_lateral_std: FloatArray = field(default_factory=lambda: np.empty(0))
    corner_load: FloatArray = field(default_factory=lambda: np.empty((0, 4)))
    corner_load_std: FloatArray = field(default_factory=lambda: np.empty((0, 4)))
    axle_load: FloatArray = field(default_factory=lambda: np.empty((0, 2)))
    axle_load_std: FloatArray = field(default_factory=lambda: np.empty((0, 2)))
    pitch_inertia: FloatArray = field(default_factory=lambda: np.empty(0))
    roll_inertia: FloatArray = field(default_factory=lambda: np.empty(0))
    ready: FloatArray = field(default_factory=lambda: np.empty(0, dtype=bool))
    out_of_prior: FloatArray = field(default_factory=lambda: np.empty(0, dtype=bool))
    excited: FloatArray = field(default_factory=lambda: np.empty(0, dtype=bool))
    verifying: FloatArray = field(default_factory=lambda: np.empty(0, dtype=bool))
    sensor_inconsistent: FloatArray = field(default_factory=lambda: np.empty((0, 4), dtype=bool))


class _Sums:
    """Sufficient statistics of one window: ``phi phi^T``, ``phi z^T``, ``z z^T``, the learnt
    sample count, the score variance, and a quadratic prior on ``theta`` (after a load change)."""

    def __init__(self) -> None:
        self.pp = np.zeros((N_PHI, N_PHI))
        self.pz = np.zeros((N_PHI, 4))
        self.zz = np.zeros((4, 4))
        self.n = 0.0
        self.score_var = np.zeros((N_THETA, N_THETA))
        self.prior_h = np.zeros((N_THETA, N_THETA))
        self.prior_v = np.zeros((N_THETA, N_THETA))
        self.prior_theta = np.zeros(N_THETA)

    def copy(self) -> _Sums:
        out = _Sums()
        for name, value in vars(self).items():
            setattr(out, name, value.copy() if isinstance(value, np.ndarray) else value)
        return out

    def minus(self, other: _Sums) -> _Sums:
        """The data of this window since ``other`` was a copy of it (the prior stays)."""
        out = self.copy()
        out.pp -= other.pp
        out.pz -= other.pz
        out.zz -= other.zz
        out.n -= other.n
        out.score_var -= other.score_var
        return out


@dataclass
class _Fit:
    """A solution of one window: ``theta``, its cost and Gauss-Newton Hessian, the covariance."""

    theta: FloatArray
    cost: float
    hess: FloatArray
    cov: FloatArray
    ready: bool


class VehicleEstimator(BatchEstimator):
    """One vehicle's rigid-body estimator (see the module doc).

    Parameters
    ----------
    config : VehicleConfig, optional
        Default: the hmmwv profile.
    count : int
        Must be 4: the corners FL FR RL RR of one vehicle.

    Attributes
    ----------
    total_mass, total_mass_std, cg_from_front, cg_from_front_std, cg_lateral, cg_lateral_std,
    pitch_inertia, roll_inertia : float
        The current estimates (refreshed every 0.1 s of sample time).
    corner_load, corner_load_std : ndarray, shape (4,)
        Static corner loads [kg] and 1-sigmas (also :attr:`mass`, :attr:`mass_std`).
    axle_load, axle_load_std : ndarray, shape (2,)
    damping_ext, damping_cmp : ndarray, shape (4,)
        Each corner's axle's damper branches [N*s/m].
    ready, excited, out_of_prior, verifying : bool
        Enough data; the road excites the suspension (False: HOLD, nothing is learnt); the
        estimate lies beyond the prior (reported at its edge); after a stop (or a restart) it is
        being verified against fresh data.
    sensor_inconsistent : ndarray of bool, shape (4,)
        Corners whose sensor disagrees with the rigid body now; ``sensor_inconsistent_count``
        (4,) counts the checks (every 2 s) at which each was named.
    changes : int
        Load changes detected since the last reset.
    """

    _KIND = "VehicleEstimator"
    _VERSION = 1

    def __init__(self, config: VehicleConfig | None = None, count: int = 4) -> None:
        cfg = config if config is not None else VehicleConfig()
        if count != 4:
            raise ConfigError(f"count {count!r}: the vehicle estimator takes one vehicle's 4 corners")
        super().__init__(cfg, count)
        self.config: VehicleConfig = cfg
        prof = cfg.profile
        self._block = cfg.block
        self._jac = corner_jacobian(prof)
        self._pmat = self._jac.T @ self._jac
        self._jac_pinv = np.linalg.pinv(self._jac)
        self._warp = warp_vector(prof)
        self._stiff = stiffness_matrix(prof)
        self._axle_mask = damper_masks(prof)
        self._b_acc, self._b_vel, self._b_disp, self._den = cfg.filters()
        self._b_body, self._a_body, self._b_warpv, self._a_warpv = cfg.leaky_integrators()
        self._warp_proj = np.outer(self._warp, self._warp)
        self._body_proj = np.eye(4) - self._warp_proj
        self._zi_unit = (
            lfilter_zi(self._b_acc, self._den),
            lfilter_zi(self._b_disp, self._den),
            lfilter_zi(self._b_body, self._a_body),
            lfilter_zi(self._b_warpv, self._a_warpv),
        )
        self._dens = (self._den, self._den, self._a_body, self._a_warpv)
        self._lower, self._upper, self._box_lo, self._box_hi = cfg.prior_box()
        self._centre = 0.5 * (self._lower + self._upper)
        self._centre[6:] = math.sqrt(cfg.profile.prior.damping[0] * cfg.profile.prior.damping[1])
        self._centre[5] = 0.0
        self._prior_scale = 0.5 * (self._upper - self._lower)
        self._warmup = round(cfg.warmup_s / cfg.sample_time)
        self._check_every = round(CHECK_S / REFRESH_S)
        self._stop_blocks = round(cfg.stop_s / REFRESH_S)
        self._lags = max(1, round(cfg.score_lags_s / REFRESH_S))
        m_lo, m_hi = prof.prior.total_mass
        self._prior_std_total = (m_hi - m_lo) / math.sqrt(12.0)
        self._allocate()
        self.reset()

    # ------------------------------------------------------------------ set-up
    def _allocate(self) -> None:
        b = self._block
        self._buf = np.zeros((2, b, 4))  # zu'', zs''
        self._gate_buf = np.ones(b)
        self._gated = False
        self._pos = 0
        self._blocks = 0
        self._k = 0
        self._k_reset = 0
        self._zi: list[FloatArray] = [np.zeros((3, 12)), np.zeros((3, 4)), np.zeros((1, 4)),
                                      np.zeros((1, 1))]  # fmt: skip
        self._fresh = True
        self._warm = 0
        self._long = _Sums()
        self._snap: _Sums | None = None  # the long window at the resume after a stop
        self._short_n = 0.0
        self._scores = np.zeros((self._lags, N_THETA))  # the last blocks' scores, newest last
        self._nw = 1.0 - np.arange(1, self._lags + 1) / (self._lags + 1)  # Bartlett weights
        self._theta = self._centre.copy()
        self._fit = _Fit(self._centre.copy(), 0.0, np.zeros((N_THETA,) * 2),
                         np.zeros((N_THETA,) * 2), False)  # fmt: skip
        self._z_tail = np.zeros((4, 4))
        self._tail_n = 0
        self._d4_sum = 0.0
        self._d4_n = 0.0
        self._excitation = 0.0
        self._still = 0
        self._confirm = 0
        self._resid_power = np.zeros(4)
        self._warp_power = 0.0
        self._published = 0
        self.changes = 0
        self.sensor_inconsistent = np.zeros(4, dtype=bool)
        self.sensor_inconsistent_count = np.zeros(4, dtype=np.int64)
        self.ready = False
        self.excited = False
        self.out_of_prior = False
        self.verifying = False
        self._out = np.zeros((_ROWS, 4))

    # ------------------------------------------------------------------ estimates
    @property
    def mass(self) -> FloatArray:
        """Static corner loads [kg], shape (4,)."""
        return self._out[_R_LOAD]

    @property
    def mass_std(self) -> FloatArray:
        """1-sigma of the corner loads [kg], shape (4,)."""
        return self._out[_R_LOAD_STD]

    @property
    def damping(self) -> FloatArray:
        """Each corner's axle's equivalent linear damping (mean of the branches) [N*s/m]."""
        return np.asarray(0.5 * (self._out[_R_EXT] + self._out[_R_CMP]))

    @property
    def damping_ext(self) -> FloatArray:
        return self._out[_R_EXT]

    @property
    def damping_cmp(self) -> FloatArray:
        return self._out[_R_CMP]

    @property
    def converged(self) -> BoolArray:
        """Per corner: ready, inside the prior, not verifying, ``std / load`` small, sensor ok."""
        rel = self.mass_std <= self.config.converged_rel_std * self.mass
        ok = self.ready and not self.out_of_prior and not self.verifying
        return np.asarray(rel & ok & ~self.sensor_inconsistent)

    @property
    def corner_load(self) -> FloatArray:
        return self._out[_R_LOAD]

    @property
    def corner_load_std(self) -> FloatArray:
        return self._out[_R_LOAD_STD]

    @property
    def axle_load(self) -> FloatArray:
        return self._out[_R_AXLE, :2]

    @property
    def axle_load_std(self) -> FloatArray:
        return self._out[_R_AXLE, 2:]

    @property
    def total_mass(self) -> float:
        return float(self._out[_R_BODY, 0])

    @property
    def total_mass_std(self) -> float:
        return float(self._out[_R_BODY_STD, 0])

    @property
    def cg_from_front(self) -> float:
        return float(self._out[_R_BODY, 1])

    @property
    def cg_from_front_std(self) -> float:
        return float(self._out[_R_BODY_STD, 1])

    @property
    def cg_lateral(self) -> float:
        return float(self._out[_R_BODY, 2])

    @property
    def cg_lateral_std(self) -> float:
        return float(self._out[_R_BODY_STD, 2])

    @property
    def pitch_inertia(self) -> float:
        return float(self._out[_R_INERTIA, 0])

    @property
    def roll_inertia(self) -> float:
        return float(self._out[_R_INERTIA, 1])

    @property
    def theta(self) -> FloatArray:
        """The parameter vector (10,): M, a, e, Iyy, Ixx, Ixy, the four damper branches."""
        return self._theta.copy()

    @property
    def noise_std(self) -> float:
        """The sensor noise 1-sigma in use [m/s^2], estimated online."""
        return math.sqrt(self._noise_var())

    @property
    def samples(self) -> int:
        """Samples taken since the last reset."""
        return self._k - self._k_reset

    # ------------------------------------------------------------------ state
    def reset(self, mask: ArrayLike | None = None) -> None:
        """Back to the prior. The corners are one body: any corner in ``mask`` resets all."""
        sel = as_mask(mask, self.count)
        if not sel.any():
            return
        self._pos = 0
        self._gated = False
        self._gate_buf[:] = 1.0
        self.restart_filter()
        self._long = _Sums()
        self._snap = None
        self._scores[:] = 0.0
        self._theta = self._centre.copy()
        self._fit = self._judge(self._long, self._centre.copy())
        self._k_reset = self._k
        self._tail_n = 0
        self._d4_sum = self._d4_n = 0.0
        self._excitation = 0.0
        self._still = self._confirm = 0
        self._resid_power[:] = 0.0
        self._warp_power = 0.0
        self.changes = 0
        self.sensor_inconsistent[:] = False
        self.sensor_inconsistent_count[:] = 0
        self.excited = self.verifying = False
        self._publish()

    def restart_filter(self, mask: ArrayLike | None = None) -> None:
        """Restart the integrating filters at the next sample; keep what was learnt."""
        sel = as_mask(mask, self.count)
        if not sel.any():
            return
        self._fresh = True
        self._warm = self._warmup

    # ------------------------------------------------------------------ samples
    def _step(self, zu: FloatArray, zs: FloatArray, gate: BoolArray | None) -> None:
        pos = self._pos
        self._buf[0, pos] = zu
        self._buf[1, pos] = zs
        if not float(np.vdot(self._buf[:, pos], self._buf[:, pos])) < ABSURD_ACCELERATION**2:
            self._refuse()
        if gate is not None and not gate.all():
            # The corners are one body: a sample is learnt from only if every corner's is. A
            # corner not measured (zs'' passed as 0 for a bridged gap) is put where the rigid
            # body's warp constraint puts it, so that the integrators carry nothing false.
            self._gate_buf[pos] = 0.0
            self._gated = True
            missing = ~gate
            if missing.sum() == 1:
                j = int(np.flatnonzero(missing)[0])
                w = self._warp
                others = np.delete(np.arange(4), j)
                self._buf[1, pos, j] = -float(w[others] @ self._buf[1, pos, others]) / w[j]
        self._pos = pos + 1
        self._k += 1
        if self._pos == self._block:
            self._end_block()

    def _flush(self) -> None:
        if self._pos:
            self._end_block()

    def _filter(self, which: int, b: FloatArray, x: FloatArray) -> FloatArray:
        if self._fresh:
            self._zi[which] = self._zi_unit[which][:, None] * x[0][None, :]
        y, self._zi[which] = lfilter(b, self._dens[which], x, axis=0, zi=self._zi[which])
        return np.asarray(y)

    def _end_block(self) -> None:
        """Filter a block, fold it into the windows, refresh the estimate (every 0.1 s)."""
        n = self._pos
        zu, zs = self._buf[0, :n], self._buf[1, :n]
        rel = zs - zu
        # The velocities for the branch split: the body modes' part of the integrated relative
        # acceleration, and the warp part from the unsprung sensors (w^T zs'' = 0).
        v_body = self._filter(2, self._b_body, rel) @ self._body_proj
        v_warp = self._filter(3, self._b_warpv, -(zu @ self._warp)[:, None])
        v = v_body + v_warp * self._warp[None, :]
        ext = np.maximum(v, 0.0)
        # One high-pass over the outputs and the damper branches (after the split), its second
        # integral over the relative acceleration: both sides of the model filtered alike.
        high = self._filter(0, self._b_acc, np.concatenate((zs, ext, v - ext), axis=1))
        x = self._filter(1, self._b_disp, rel)
        self._fresh = False
        z = high[:, :4]
        phi = self._regressors(x, high[:, 4:8], high[:, 8:])
        noise_var = self._update_noise(zs)
        self.excited = self._update_excitation(zu, noise_var)
        weight = self._gate_buf[:n].copy()
        if self._warm > 0:
            weight[: min(n, self._warm)] = 0.0
            self._warm = max(0, self._warm - n)
        if not self.excited:
            weight[:] = 0.0
        learnt = bool(weight.sum() > 0.0)
        self._after_stop()
        if learnt:
            pw = phi * weight[:, None]
            pp, pz = pw.T @ phi, pw.T @ z
            zz = (z * weight[:, None]).T @ z
            long = self._long
            long.pp += pp
            long.pz += pz
            long.zz += zz
            long.n += float(weight.sum())
            long.score_var += self._score_variance(pp, pz)
            if self._snap is not None:
                self._short_n += float(weight.sum())
            self._check_sensors(phi, z, weight, noise_var)
        self._pos = 0
        self._blocks += 1
        if self._gated:
            self._gate_buf[:] = 1.0
            self._gated = False
        self._refresh(learnt, noise_var)

    def _regressors(self, x: FloatArray, ext: FloatArray, cmp_: FloatArray) -> FloatArray:
        """``phi`` (n, 15): ``J^T (-K x)`` and ``J^T D_k`` of the four damper branches."""
        jac, masks = self._jac, self._axle_mask
        parts = [-(x @ self._stiff.T) @ jac]
        for axle in (0, 1):
            parts.append(-(ext * masks[axle]) @ jac)
            parts.append(-(cmp_ * masks[axle]) @ jac)
        return np.concatenate(parts, axis=1)

    def _update_noise(self, zs: FloatArray) -> float:
        """The body sensors' noise variance from the 4th difference of ``zs''`` (as PCE-ML)."""
        full = np.concatenate((self._z_tail, zs), axis=0)
        d4 = np.diff(full, n=4, axis=0)
        d4 = d4[max(0, 4 - self._tail_n) :]  # no difference reaches before the first sample
        self._d4_sum += float(np.sum(d4 * d4))
        self._d4_n += d4.size
        self._z_tail = full[-4:]
        self._tail_n = min(4, self._tail_n + zs.shape[0])
        return self._noise_var()

    def _noise_var(self) -> float:
        cfg = self.config
        prior_n = 4.0 / cfg.sample_time  # one second of the four corners
        est = self._d4_sum / _D4_GAIN
        return (prior_n * cfg.noise_std_prior**2 + est) / (prior_n + self._d4_n)

    def _update_excitation(self, zu: FloatArray, noise_var: float) -> bool:
        """Smoothed (0.5 s) unsprung power against the noise: is the road exciting?"""
        power = float(np.mean(zu * zu))
        self._excitation += min(1.0, REFRESH_S / 0.5) * (power - self._excitation)
        return self._excitation > self.config.min_excitation * noise_var

    def _after_stop(self) -> None:
        """Driving on after a stop opens the post-stop window (cargo is loaded at stops)."""
        resumed = self.excited and self._still >= self._stop_blocks
        self._still = 0 if self.excited else self._still + 1
        if resumed:
            self._snap = self._long.copy()
            self._short_n = 0.0
            self._confirm = 0
            self.verifying = self.ready

    # ------------------------------------------------------------------ the model
    def _design(self, theta: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``B(theta)`` (3, 15) and its derivatives ``dB/dtheta`` (10, 3, 15)."""
        w0 = np.linalg.inv(mass_matrix(theta))
        c = theta[6:]
        coef = np.concatenate(([1.0], c))
        b = np.kron(coef[None, :], w0)
        d = np.zeros((N_THETA, 3, N_PHI))
        dm = mass_matrix_derivatives(theta)
        dw = -np.einsum("ab,jbc,cd->jad", w0, dm, w0)
        d[:6] = np.einsum("k,jab->jakb", coef, dw).reshape(6, 3, N_PHI)
        for k in range(4):
            d[6 + k, :, 3 * (k + 1) : 3 * (k + 2)] = w0
        return b, d

    def _cost(self, sums: _Sums, theta: FloatArray, b: FloatArray) -> float:
        """``sum |z - J B phi|^2`` from the sums, plus the prior's quadratic."""
        jac = self._jac
        data = float(
            np.trace(sums.zz)
            - 2.0 * np.trace(jac @ b @ sums.pz)
            + np.sum((self._pmat @ b @ sums.pp) * b)
        )
        dt = theta - sums.prior_theta
        return data + float(dt @ sums.prior_h @ dt) + self._regular(theta)

    def _regular(self, theta: FloatArray) -> float:
        """A weak Gaussian around the prior's centre, worth one noise-variance sample: it keeps
        the solve defined before the data are (and decides nothing after a second of them)."""
        d = (theta - self._centre) / self._prior_scale
        return self._noise_var() * float(d @ d)

    def _gauss_newton(self, sums: _Sums, theta: FloatArray, iterations: int) -> _Fit:
        """Gauss-Newton steps from ``theta`` inside the search box (step halving on increase)."""
        cost = None
        for _ in range(iterations):
            b, d = self._design(theta)
            if cost is None:
                cost = self._cost(sums, theta, b)
            grad_b = 2.0 * (self._pmat @ b @ sums.pp - self._jac.T @ sums.pz.T)
            t = self._pmat @ d @ sums.pp  # (10, 3, 15) via broadcasting
            hess = 2.0 * np.einsum("iab,jab->ij", t, d) + 2.0 * sums.prior_h
            grad = np.einsum("iab,ab->i", d, grad_b)
            grad += 2.0 * sums.prior_h @ (theta - sums.prior_theta)
            reg = self._noise_var() / self._prior_scale**2
            hess += 2.0 * np.diag(reg)
            grad += 2.0 * reg * (theta - self._centre)
            scale = self._prior_scale  # solved in prior units: kg, m and N*s/m side by side
            try:
                step = -scale * np.linalg.solve(hess * np.outer(scale, scale), grad * scale)
            except np.linalg.LinAlgError:
                break
            for _ in range(8):
                trial = np.clip(theta + step, self._box_lo, self._box_hi)
                trial_cost = self._cost(sums, trial, self._design(trial)[0])
                if trial_cost <= cost:
                    theta, cost = trial, trial_cost
                    break
                step *= 0.5
            else:
                break
        return self._judge(sums, theta)

    def _linear_start(self, sums: _Sums) -> FloatArray | None:
        """The unconstrained least-squares ``B`` mapped to ``theta``: the global start."""
        try:
            bu = self._jac_pinv @ sums.pz.T @ np.linalg.inv(sums.pp + 1e-12 * np.eye(N_PHI) * np.trace(sums.pp))
        except np.linalg.LinAlgError:
            return None
        w0 = 0.5 * (bu[:, :3] + bu[:, :3].T)
        try:
            m0 = np.linalg.inv(w0)
        except np.linalg.LinAlgError:
            return None
        body = body_of_mass_matrix(m0)
        dampers = [float(np.trace(m0 @ bu[:, 3 * (k + 1) : 3 * (k + 2)])) / 3.0 for k in range(4)]
        theta = np.concatenate((body, dampers))
        if not np.all(np.isfinite(theta)):
            return None
        return np.clip(theta, self._box_lo, self._box_hi)

    def _solve(self, sums: _Sums, warm: FloatArray) -> _Fit:
        """The global solution: from the linear start and from ``warm``, the lower cost."""
        fits = [self._gauss_newton(sums, warm, 4)]
        start = self._linear_start(sums)
        if start is not None:
            fits.append(self._gauss_newton(sums, start, 8))
        return min(fits, key=lambda f: f.cost)

    def _judge(self, sums: _Sums, theta: FloatArray) -> _Fit:
        """The fit at ``theta``: cost, Gauss-Newton Hessian, sandwich covariance."""
        b, d = self._design(theta)
        cost = self._cost(sums, theta, b)
        t = self._pmat @ d @ sums.pp
        hess = 2.0 * np.einsum("iab,jab->ij", t, d) + 2.0 * sums.prior_h
        hess += 2.0 * np.diag(self._noise_var() / self._prior_scale**2)
        ready = sums.n >= self.config.min_samples_s / self.config.sample_time
        scale = self._prior_scale
        try:
            h_inv = scale[:, None] * np.linalg.inv(hess * np.outer(scale, scale)) * scale[None, :]
            cov = h_inv @ (sums.score_var + sums.prior_v) @ h_inv
            ready = ready and bool(np.all(np.diag(cov) > 0.0))
        except np.linalg.LinAlgError:
            cov = np.zeros((N_THETA, N_THETA))
            ready = False
        return _Fit(theta, cost, hess, cov, ready)

    def _score_variance(self, pp: FloatArray, pz: FloatArray) -> FloatArray:
        """This block's score at the current estimate, and its Newey-West share of ``V``."""
        b, d = self._design(self._theta)
        grad_b = 2.0 * (self._pmat @ b @ pp - self._jac.T @ pz.T)
        score = np.einsum("iab,ab->i", d, grad_b)
        past = self._scores  # newest last: lag 1 is the last row
        cross = self._nw @ past[::-1]  # the Bartlett-weighted sum of the lagged scores
        out = np.outer(score, score) + np.outer(score, cross) + np.outer(cross, score)
        past[:-1] = past[1:]
        past[-1] = score
        return np.asarray(out)

    # ------------------------------------------------------------------ refresh
    def _refresh(self, learnt: bool, noise_var: float) -> None:
        del noise_var
        check = self._blocks % self._check_every == 0
        if learnt:
            if check:
                self._fit = self._solve(self._long, self._theta)
                self._detect_change()
            else:
                self._fit = self._gauss_newton(self._long, self._theta, 1)
            self._theta = self._fit.theta
        if check:
            self._judge_sensors()
        if learnt or check:
            self._publish()

    def _detect_change(self) -> None:
        """The post-stop window against the long one; a confirmed change keeps the post-stop data."""
        cfg = self.config
        if self._snap is None:
            return
        if self._short_n < cfg.change_min_s / cfg.sample_time:
            return
        short = self._long.minus(self._snap)
        fit = self._solve(short, self._theta)
        m_long, m_short = self._theta[0], fit.theta[0]
        var = max(self._fit.cov[0, 0], 0.0) + max(fit.cov[0, 0], 0.0)
        var += (cfg.model_floor * m_long) ** 2
        diff = abs(m_short - m_long)
        z = diff / math.sqrt(var) if var > 0 else 0.0
        candidate = fit.ready and diff > cfg.change_rel * m_long and z > cfg.change_z
        self._confirm = self._confirm + 1 if candidate else 0
        if self._confirm >= cfg.change_confirm:
            short = self._carry_dampers(short, self._fit)
            self._long = short
            self._snap = None
            self._fit = self._solve(short, fit.theta)
            self.changes += 1
            self._confirm = 0
            self.verifying = False
        elif not candidate and fit.ready:
            self.verifying = False

    def _carry_dampers(self, sums: _Sums, old: _Fit) -> _Sums:
        """The dampers a payload does not change, carried into the new window as a prior: the
        old window's marginal curvature of the four branches (and its covariance for ``V``)."""
        h = old.hess
        body, damp = slice(0, 6), slice(6, N_THETA)
        try:
            marg = h[damp, damp] - h[damp, body] @ np.linalg.solve(h[body, body], h[body, damp])
        except np.linalg.LinAlgError:
            return sums
        out = sums.copy()
        out.prior_h = np.zeros((N_THETA, N_THETA))
        out.prior_h[damp, damp] = 0.5 * marg
        out.prior_v = np.zeros((N_THETA, N_THETA))
        out.prior_v[damp, damp] = marg @ old.cov[damp, damp] @ marg
        out.prior_theta = old.theta.copy()
        return out

    # ------------------------------------------------------------------ sensor check
    def _check_sensors(
        self, phi: FloatArray, z: FloatArray, weight: FloatArray, noise_var: float
    ) -> None:
        """Smoothed (10 s) per-corner fit residual power and warp power of a learnt block."""
        b, _ = self._design(self._theta)
        resid = z - phi @ b.T @ self._jac.T
        w = weight / max(weight.sum(), 1.0)
        alpha = min(1.0, REFRESH_S / 10.0)
        self._resid_power += alpha * (w @ (resid * resid) - self._resid_power)
        warp = z @ self._warp
        self._warp_power += alpha * (float(w @ (warp * warp)) - self._warp_power)
        del noise_var

    def _judge_sensors(self) -> None:
        """Name a corner whose residual stands out while the warp exceeds the noise (2 s)."""
        cfg = self.config
        noise = self._noise_var()
        flags = np.zeros(4, dtype=bool)
        if self.ready and self._warp_power > cfg.sensor_warp * noise:
            power = self._resid_power
            for c in range(4):
                others = np.median(np.delete(power, c))
                flags[c] = power[c] > cfg.sensor_ratio * max(others, noise)
        self.sensor_inconsistent = flags
        self.sensor_inconsistent_count += flags

    # ------------------------------------------------------------------ publishing
    def _publish(self) -> None:
        cfg, prof, fit = self.config, self.config.profile, self._fit
        theta = fit.theta
        lo, hi = self._lower, self._upper
        cov = fit.cov
        std = np.sqrt(np.maximum(np.diag(cov), 0.0))
        m, a, e = (float(v) for v in theta[:3])
        ready = fit.ready
        beyond = False
        if ready:
            for j in range(3):
                if theta[j] < lo[j] - 2.0 * std[j] or theta[j] > hi[j] + 2.0 * std[j]:
                    beyond = True
        mc, ac, ec = (float(np.clip(theta[j], lo[j], hi[j])) for j in range(3))
        loads, jac = corner_load_jacobian(prof, mc, ac, ec)
        load_var = np.einsum("ij,jk,ik->i", jac, cov[:3, :3], jac)
        load_std = np.sqrt(np.maximum(load_var, 0.0) + (cfg.model_floor * loads) ** 2)
        axle = np.array(prof.static_axle_loads(mc, ac))
        ajac = np.array(
            [[(prof.wheelbase - ac) / prof.wheelbase, -mc / prof.wheelbase],
             [ac / prof.wheelbase, mc / prof.wheelbase]]
        )  # fmt: skip
        axle_std = np.sqrt(
            np.maximum(np.einsum("ij,jk,ik->i", ajac, cov[:2, :2], ajac), 0.0)
            + (cfg.model_floor * axle) ** 2
        )
        total_std = math.sqrt(std[0] ** 2 + (cfg.model_floor * m) ** 2)
        a_std = math.hypot(std[1], cfg.cg_floor)
        e_std = math.hypot(std[2], cfg.cg_floor)
        if not ready:
            total_std = self._prior_std_total
            a_std = (hi[1] - lo[1]) / math.sqrt(12.0)
            e_std = (hi[2] - lo[2]) / math.sqrt(12.0)
            load_std = np.maximum(load_std, loads * total_std / mc)
            axle_std = np.maximum(axle_std, axle * total_std / mc)
        out = self._out
        out[_R_LOAD] = loads
        out[_R_LOAD_STD] = load_std
        out[_R_AXLE] = np.concatenate((axle, axle_std))
        out[_R_BODY] = (mc, ac, ec, 0.0)
        out[_R_BODY_STD] = (total_std, a_std, e_std, 0.0)
        out[_R_INERTIA] = (theta[3], theta[4], std[3], std[4])
        dampers = theta[6:]
        out[_R_EXT] = dampers[[0, 0, 2, 2]]
        out[_R_CMP] = dampers[[1, 1, 3, 3]]
        out[_R_FLAGS] = (ready, beyond and ready, self.excited, self.verifying)
        out[_R_SENSOR] = self.sensor_inconsistent
        self.ready = ready
        self.out_of_prior = beyond and ready
        self._published += 1

    def _estimates_version(self) -> int:
        return self._published

    def _snapshot(self) -> FloatArray:
        return self._out

    def _estimates(self, history: FloatArray) -> VehicleRun:
        h = history
        flags = h[:, _R_FLAGS] > 0.5
        return VehicleRun(
            mass=h[:, _R_LOAD].copy(),
            damping=0.5 * (h[:, _R_EXT] + h[:, _R_CMP]),
            mass_std=h[:, _R_LOAD_STD].copy(),
            damping_ext=h[:, _R_EXT].copy(),
            damping_cmp=h[:, _R_CMP].copy(),
            total_mass=h[:, _R_BODY, 0].copy(),
            total_mass_std=h[:, _R_BODY_STD, 0].copy(),
            cg_from_front=h[:, _R_BODY, 1].copy(),
            cg_from_front_std=h[:, _R_BODY_STD, 1].copy(),
            cg_lateral=h[:, _R_BODY, 2].copy(),
            cg_lateral_std=h[:, _R_BODY_STD, 2].copy(),
            corner_load=h[:, _R_LOAD].copy(),
            corner_load_std=h[:, _R_LOAD_STD].copy(),
            axle_load=h[:, _R_AXLE, :2].copy(),
            axle_load_std=h[:, _R_AXLE, 2:].copy(),
            pitch_inertia=h[:, _R_INERTIA, 0].copy(),
            roll_inertia=h[:, _R_INERTIA, 1].copy(),
            ready=flags[:, 0].copy(),
            out_of_prior=flags[:, 1].copy(),
            excited=flags[:, 2].copy(),
            verifying=flags[:, 3].copy(),
            sensor_inconsistent=h[:, _R_SENSOR] > 0.5,
        )

    # ------------------------------------------------------------------ persistence
    def state_dict(self) -> dict[str, Any]:
        """What was learnt: the long window's sums, its score variance and prior, the estimate,
        the noise statistics and the counters (JSON-friendly).

        Not the filters, the post-stop window or the block buffer: a loaded estimator restarts
        its filters and verifies against fresh data as after a stop.
        """
        long = self._long
        return {
            **self._state_header(),
            "theta": self._theta.tolist(),
            "pp": long.pp.tolist(),
            "pz": long.pz.tolist(),
            "zz": long.zz.tolist(),
            "samples": long.n,
            "score_var": long.score_var.tolist(),
            "prior_h": long.prior_h.tolist(),
            "prior_v": long.prior_v.tolist(),
            "prior_theta": long.prior_theta.tolist(),
            "noise_sum": self._d4_sum,
            "noise_count": self._d4_n,
            "changes": self.changes,
            "sensor_inconsistent_count": self.sensor_inconsistent_count.tolist(),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Resume from :meth:`state_dict`; StateFileError if it does not fit (nothing changes)."""
        self._check_state_header(state)
        big = (-1e18, 1e18)
        theta = state_field(state, "theta", (N_THETA,), float, big)
        if np.any(theta < self._box_lo) or np.any(theta > self._box_hi):
            raise StateFileError("state field 'theta' lies outside the search box")
        sums = _Sums()
        sums.pp = state_field(state, "pp", (N_PHI, N_PHI), float, big)
        sums.pz = state_field(state, "pz", (N_PHI, 4), float, big)
        sums.zz = state_field(state, "zz", (4, 4), float, big)
        sums.n = float(state_field(state, "samples", (), float, (0.0, 1e13)))
        sums.score_var = state_field(state, "score_var", (N_THETA, N_THETA), float, big)
        sums.prior_h = state_field(state, "prior_h", (N_THETA, N_THETA), float, big)
        sums.prior_v = state_field(state, "prior_v", (N_THETA, N_THETA), float, big)
        sums.prior_theta = state_field(state, "prior_theta", (N_THETA,), float, big)
        for name in ("pp", "zz", "score_var", "prior_h", "prior_v"):
            matrix = getattr(sums, name)
            if not np.allclose(matrix, matrix.T, rtol=1e-9, atol=0.0):
                raise StateFileError(f"state field {name!r} is not symmetric")
            if np.linalg.eigvalsh(matrix).min() < -1e-9 * max(1.0, float(np.abs(matrix).max())):
                raise StateFileError(f"state field {name!r} is not positive semi-definite")
        noise_sum = float(state_field(state, "noise_sum", (), float, (0.0, 1e18)))
        noise_count = float(state_field(state, "noise_count", (), float, (0.0, 1e15)))
        changes = int(state_field(state, "changes", (), int, (0, 10**9)))
        counts = state_field(state, "sensor_inconsistent_count", (4,), int, (0, 10**12))
        self.reset()
        self._long = sums
        self._d4_sum, self._d4_n = noise_sum, noise_count
        self._theta = theta
        self._fit = self._judge(sums, theta)
        self.changes = changes
        self.sensor_inconsistent_count[:] = counts
        self._still = self._stop_blocks  # as after a stop: the next drive verifies
        self._publish()
        self.verifying = self.ready


# Rows of the published array (_ROWS, 4): what run() records after each sample.
(_R_LOAD, _R_LOAD_STD, _R_AXLE, _R_BODY, _R_BODY_STD, _R_INERTIA, _R_EXT, _R_CMP, _R_FLAGS,
 _R_SENSOR) = range(10)  # fmt: skip
_ROWS = 10


__all__ = ["VehicleConfig", "VehicleEstimator", "VehicleRun"]
