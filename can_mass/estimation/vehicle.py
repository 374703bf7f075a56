"""The vehicle estimator: one rigid body on four suspensions, fitted to all eight accelerometers.

The per-corner estimators treat a vehicle as four independent quarter cars; it is one body (issue
18: +12 to +42 % in total mass on a full vehicle). This estimator fits the body of
:mod:`.rigid_body` to the drive: the four unsprung accelerations are the base excitation, the four
body accelerations the outputs; the springs, tyres, anti-roll bars and geometry are known from the
:class:`~can_mass.vehicles.VehicleProfile`. Unknown are the total sprung mass ``M``, the centre of
gravity ``(a, e)``, the inertias ``Iyy``, ``Ixx`` (and a product ``Ixy``, which a load off the axes
has), and the two damper branches of each axle, ten parameters ``theta``.

The design (measured in docs/ml_design.md, "The vehicle estimator"):

1. **Output error, not equation error.** The body's corner accelerations are ``zs'' = J W J^T F``
   with ``W`` the inverse mass matrix about the front axle's centre and ``F = -K x - C v`` the
   suspension forces (:mod:`.rigid_body`): linear in ``W`` and the dampers *if* the deflections
   ``x`` and rates ``v`` were known. Taken from the measurements (``zs'' - zu''`` integrated
   twice) they carry the integrated sensor noise, which swamps them at low speed (measured: +24
   to +50 % in total mass at 0.54 m/s^2). So the deflections are *simulated*, as PCE-ML
   simulates its quarter cars: the model (:class:`~.rigid_body.SensitivityModel`) driven by the
   measured ``zu''``, whose springs hold every body mode; the body sensors' noise is then output
   noise only, and the fit is maximum likelihood.
2. **Gauss-Newton over generations, from sufficient statistics.** The model runs at one
   ``theta_g`` (a generation) with the exact sensitivities of its outputs; per block of 20
   samples the residual ``r`` and sensitivities ``S`` (4, 10) are summed as ``S^T S``, ``S^T r``,
   ``r^T r``: the cost near ``theta_g`` is a quadratic from those sums, however long the drive.
   Every 0.1 s the estimate is the minimum of the quadratics of the generations near it (one
   10 x 10 solve); every 2 s, if it moved, the model is retargeted to it (a new generation) and
   generations whose ``theta_g`` lies far from it are dropped (their quadratic no longer
   describes the cost there). Started at the prior's centre it converges within seconds from
   anywhere in the prior (measured); no gain to tune. A collocation grid over ten parameters
   (6^3 x 4^7 nodes) could not be afforded, and is not needed: the model is smooth in ``theta``.
3. **Drift.** The model's warp deflection (the road's twist, held by no spring) leaks at
   ``warp_hz``; residuals and sensitivities pass one high-pass (``highpass_hz``), which removes
   sensor bias and the slow part alike on both sides.
4. **Confidence.** The sandwich ``H^-1 V H^-1`` with ``V`` the Newey-West variance of the
   per-block scores (coloured residuals), the delta method to every output, a relative model
   floor, and what clipped sensors cost (``clip_rel_std``: the model cannot undo a clipped
   ``zu''``, so its share of the drive widens the 1-sigma).
5. **Load changes, standstill, prior**: as PCE-ML (:mod:`.pce_ml`). Blocks whose unsprung power
   is within ``min_excitation`` times the noise are not learnt (HOLD, no drift while parked);
   driving on after a stop opens a new generation marked post-stop, whose own fit is compared
   with the whole one at every check; a confirmed change keeps only the post-stop data, with the
   dampers (which a payload does not change) carried over as a prior. Estimates are reported
   inside the prior, flagged ``out_of_prior`` beyond it.
6. **A frame that twists** (``[prior] frame_torsion``, a ladder-frame truck): the body's
   front and rear halves roll apart against the frame's torsional stiffness ``k_t``, an
   eleventh unknown (``ln k_t``) with two more model states (:func:`.rigid_body.frame_twist`).
   Its cost is far from quadratic in ``k_t``, so the fit runs from several stiffnesses and as
   a rigid body side by side for the first ``SEARCH_S`` of learning, and the one that fits
   best goes on (:meth:`VehicleEstimator._search`).
7. **Sensor check.** The warp combination ``w^T zs''`` of a rigid body is zero, and the model
   never predicts any; the residual's warp power is compared with the sensor noise's, and each
   corner's residual without its warp part with the other corners', to name a corner whose
   sensor disagrees (``sensor_inconsistent``). A twisting frame puts the warp on all four
   corners in the pattern ``w`` (nothing left once it is removed); a bad sensor on one.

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

from can_mass.errors import ConfigError, StateFileError
from can_mass.vehicles import CORNER_AXLE, VehicleProfile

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
    dict_fingerprint,
    state_field,
)
from .rigid_body import (
    RIGID_THETA,
    SensitivityModel,
    corner_load_jacobian,
    twists,
    warp_vector,
)

#: Samples per estimate refresh: 0.1 s at 200 Hz, the MassEst period.
REFRESH_S = 0.1
#: Seconds between the global solutions and the load-change checks (as PCE-ML's CHECK_S).
CHECK_S = 2.0
#: A sample beyond this [m/s^2] (about 1000 g) is no suspension's: refused.
ABSURD_ACCELERATION = 1.0e4
#: Learnt time [s] before the sensor check's means start, and their length before it judges.
SENSOR_AFTER_S = 10.0
#: Where in the log range of ``[prior] frame_torsion`` the fits of a twisting frame start,
#: and the learnt time [s] after which only the best goes on (VehicleEstimator._search).
START_TORSIONS = (1.0 / 6.0, 0.5)
SEARCH_S = 60.0
#: A rival whose residual is this many times a ready fit's stops before SEARCH_S (measured:
#: the winner's 1.2-1.3 against 6-90 once it is ready, docs/ml_design.md).
SEARCH_DROP = 5.0
#: Memory [s of learning] of the residual power the search compares.
SEARCH_MEMORY_S = 3.0
#: Consecutive checks (2 s each) a corner must stand out for before it is named.
SENSOR_CONFIRM = 3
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
        Corner of the third-order high-pass over residuals and sensitivities [Hz].
    warp_hz : float
        Leak of the model's warp deflection [Hz] (the road's twist, held by no spring).
    settle_s : float
        After a retarget that moved the model by more than ``settle_rel``, its residuals are not
        summed for this long [s] (the simulated state forgets the old parameters).
    settle_rel : float
    step_limit : float
        A Gauss-Newton step changes no parameter by more than this fraction of it.
    keep_radius : float
        A generation is kept while its ``theta_g`` lies within this many ``keep`` scales (3 %
        of the mass, 5 cm of CG, 15 % of the inertias and dampers) of the estimate.
    retarget : float
        The model follows the estimate (a new generation) when it moved by more than this many
        ``keep`` scales: far enough for the quadratic to need a new anchor, not at every
        noise-driven step (each generation that is dropped later loses its data).
    pitch_index_range, roll_index_range : (float, float)
        Prior of the dynamic indices ``Iyy / (M a b)`` and ``Ixx / (M (t/2 - e)(t/2 + e))``: the
        inertias are searched from a fifth of the low end to five times the high end.
    noise_std_prior : float
        Sensor noise 1-sigma assumed before the online estimate has data [m/s^2].
    saturation : float
        A reading at or beyond this [m/s^2] is taken as clipped (the wire's range is +-163.84):
        it and the ``clip_hold_s`` after it are not learnt from. Measured: a truck at 12 m/s on
        the default terrain clips ``zu''`` on about 8 % of samples, and fitted through the
        clipping the total mass wandered by -28 to +55 %.
    clip_hold_s : float
        Time after a clipped sample that is not learnt from [s]. Longer does not help
        (measured on the truck at 8 and 12 m/s: 0.3-2 s leave 0-66 s of 300 s to learn from,
        and the total is no better): the model's deflections carry the clipped ``zu''`` peak's
        lost area (up to 1 m/s of deflection rate per peak) for seconds.
    clip_rel_std, clip_cg_std : float
        What clipping costs, in the 1-sigma: ``clip_rel_std`` times the clipped share of the
        excited samples (any of the eight channels at full scale) is added in quadrature to
        the relative 1-sigma of the total, the corner and the axle loads, ``clip_cg_std`` [m]
        times it to the CG's. Measured (docs/ml_design.md): the truck at 8 and 12 m/s clips
        8 and 18-27 % of its samples and is then +0.6 to +2.1 and +4 to +6 % off in total
        mass at 300 s (0.08-0.28 times the share), 1-4 cm in ``a``; with the real,
        unclipped accelerations the same drives are within 0.35 %.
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
    verify_s : float
        Post-stop data [s] after which, with no change found, the estimate is verified (the
        load is the one before the stop) and the comparison ends.
    change_rel, change_z, change_confirm
        A load change: total masses that differ by more than ``change_rel`` with a z-score above
        ``change_z`` at ``change_confirm`` consecutive checks.
    score_lags_s : float
        Newey-West lag window [s].
    model_floor : float
        Relative 1-sigma added in quadrature to the total and the corner loads.
    frame_floor : float
        Relative 1-sigma added on top where the fit holds a twisting frame: the frame model's
        own error (its halves, its axis, its leak). Measured on the Monte Carlo's 15 twisting
        trucks at 1.5-8 m/s (docs/ml_design.md, "A frame that twists"): 0.1-1.1 % at 300 s,
        half of them beyond 0.5 %, where the fit's own 1-sigma was 0.1-0.3 %.
    cg_floor : float
        1-sigma [m] added in quadrature to the centre of gravity.
    converged_rel_std : float
        ``mass_std / mass`` of a corner at or below which it counts as converged.
    sensor_gain, sensor_warp : float
        A corner is named inconsistent when, while the warp residual's power exceeds
        ``sensor_warp`` times the sensor noise's, its residual regressed on the model's output
        there gives a gain error beyond this (and three times any other corner's): see
        :meth:`VehicleEstimator._judge_sensors` and docs/ml_design.md for what was measured.
    misfit_gain : float
        The model is flagged as not fitting the data (``model_misfit``, EstimatorDiag
        ModelMisfit, the status DEGRADED) when some corner's residual, regressed on the model's
        output there (the sensor check's gain ``gamma``: a gain error, a spring law or rate
        the model lacks), exceeds this in magnitude for ``SENSOR_CONFIRM`` consecutive checks
        (6 s). Set from data: see :meth:`VehicleEstimator._judge_misfit`.
    misfit_window_s, misfit_after_s : float
        The misfit test's own exponential window of the residual-output products [s], and the
        judged time it needs before it judges [s]; 10 s each, as the sensor check's. Measured
        (docs/ml_design.md, "The residual-misfit test"): 30 s each cut the false flags of the
        correct model at 1.5 m/s (the hmmwv's from up to 37 % to up to 19 % of the samples),
        but they average a misfit that comes and goes (the bump stops' impacts) away: a
        missing spring law was then flagged within 120 s on 11 of 16 drives, against 14.
    misfit_clip_hold_s : float
        Time after a clipped reading [s] whose samples the sensor check and the misfit test
        do not judge from (the fit's own hold, ``clip_hold_s``, is 0.1 s): the model driven
        by a clipped ``zu''`` carries the peak's lost area for seconds, and its residual then
        is neither a sensor's error nor the model's. Measured (docs/ml_design.md, "The
        residual-misfit test"): the truck at 8-12 m/s, correct model, was flagged on 0-71 %
        of its samples with 0.1-0.5 s, on none with 1 s (where it clips this often, little
        or nothing is left to judge: the test stands aside, and the clipping's cost is in
        the 1-sigma, ``clip_rel_std``).
    """

    profile: VehicleProfile = DEFAULT_VEHICLE
    sample_time: float = SAMPLE_TIME
    highpass_hz: float = 0.2
    warp_hz: float = 0.1
    settle_s: float = 1.0
    settle_rel: float = 0.005
    step_limit: float = 0.5
    keep_radius: float = 2.0
    retarget: float = 0.33
    pitch_index_range: tuple[float, float] = (0.7, 1.3)
    roll_index_range: tuple[float, float] = (0.7, 1.3)
    noise_std_prior: float = 0.54
    saturation: float = 163.0
    clip_hold_s: float = 0.1
    clip_rel_std: float = 0.25
    clip_cg_std: float = 0.2
    min_excitation: float = 2.0
    stop_s: float = 2.0
    warmup_s: float = 2.0
    min_samples_s: float = 5.0
    change_min_s: float = 6.0
    verify_s: float = 20.0
    change_rel: float = 0.02
    change_z: float = 5.0
    change_confirm: int = 3
    score_lags_s: float = 3.0
    model_floor: float = 0.002
    frame_floor: float = 0.006
    cg_floor: float = 0.005
    converged_rel_std: float = 0.02
    sensor_gain: float = 0.15
    sensor_warp: float = 1.5
    misfit_gain: float = 0.02
    misfit_clip_hold_s: float = 1.0
    misfit_window_s: float = 10.0
    misfit_after_s: float = 10.0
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
        for name in ("warp_hz", "settle_s", "settle_rel", "step_limit", "keep_radius",
                     "retarget"):  # fmt: skip
            check_positive(name, getattr(self, name))
        for name in ("noise_std_prior", "stop_s", "warmup_s", "min_samples_s", "change_min_s",
                     "verify_s",
                     "change_z", "score_lags_s", "converged_rel_std", "sensor_gain",
                     "sensor_warp", "misfit_gain", "misfit_window_s",
                     "misfit_after_s"):  # fmt: skip
            check_positive(name, getattr(self, name))
        check_positive("saturation", self.saturation)
        for name in ("min_excitation", "change_rel", "model_floor", "frame_floor", "cg_floor",
                     "clip_hold_s",
                     "clip_rel_std", "clip_cg_std", "misfit_clip_hold_s"):  # fmt: skip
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
        """JSON values; the profile as its TOML tables (not where it was read from). Without
        the ``misfit_*`` fields (``misfit_gain``, ``misfit_clip_hold_s``, ...) and
        ``frame_floor``: they judge the fit and change nothing learnt, so a state saved under
        other values (or before they existed) keeps its fingerprint."""
        out: dict[str, Any] = {}
        for name in self.__dataclass_fields__:
            if name.startswith(("_", "misfit_")) or name == "frame_floor":
                continue
            value = getattr(self, name)
            if name == "profile":
                value = value.to_dict()
            out[name] = list(value) if isinstance(value, tuple) else value
        return out

    def fingerprint(self) -> str:
        """A short hash of :meth:`to_dict` (for saved states), under a ``"values"`` key as
        states saved since issue 19 have it."""
        return dict_fingerprint({"values": self.to_dict()})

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
        # A frame's torsion is searched as ln k_t, down to a fifth of the prior's low end; not
        # beyond its high end: a stiffer twist mode would approach the sample rate, where the
        # model's trapezoidal steps are poor (the rigid body is a fit of its own, _search).
        frame = [] if p.frame_torsion is None else [math.log(v) for v in p.frame_torsion]
        frame_lo = [] if p.frame_torsion is None else [frame[0] - math.log(5.0)]
        lower = np.array([m_lo, a_lo, e_lo, pitch_lo, roll_lo, -ixy] + [c_lo] * 4 + frame[:1])
        upper = np.array([m_hi, a_hi, e_hi, pitch_hi, roll_hi, ixy] + [c_hi] * 4 + frame[1:])
        box_lo = np.array(
            [m_lo / 2.0, 0.02 * length, -0.9 * half_t, pitch_lo / 5.0, roll_lo / 5.0, -3 * ixy]
            + [c_lo / 5.0] * 4
            + frame_lo
        )
        box_hi = np.array(
            [m_hi * 2.0, 0.98 * length, 0.9 * half_t, pitch_hi * 5.0, roll_hi * 5.0, 3 * ixy]
            + [c_hi * 3.0] * 4
            + frame[1:]
        )
        return lower, upper, box_lo, box_hi

    def highpass(self) -> tuple[FloatArray, FloatArray]:
        """(b, a) of the high-pass ``s^3 / (s + w)^3`` at ``highpass_hz``, bilinear."""
        # scipy.signal only where a vehicle estimator is built: replay of another method
        # starts without it (tests/commands/test_startup.py).
        from scipy.signal import bilinear  # noqa: PLC0415

        w = 2.0 * math.pi * self.highpass_hz
        b, a = bilinear([1.0, 0.0, 0.0, 0.0], np.poly([-w, -w, -w]), 1.0 / self.sample_time)
        return np.asarray(b), np.asarray(a)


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
    ready: BoolArray = field(default_factory=lambda: np.empty(0, dtype=bool))
    out_of_prior: BoolArray = field(default_factory=lambda: np.empty(0, dtype=bool))
    excited: BoolArray = field(default_factory=lambda: np.empty(0, dtype=bool))
    verifying: BoolArray = field(default_factory=lambda: np.empty(0, dtype=bool))
    sensor_inconsistent: BoolArray = field(default_factory=lambda: np.empty((0, 4), dtype=bool))
    #: The model does not fit the data (:attr:`VehicleEstimator.model_misfit`), shape (T,).
    model_misfit: BoolArray = field(default_factory=lambda: np.empty(0, dtype=bool))
    #: Its statistic: the largest corner's ``|gamma|`` at the last check, shape (T,).
    misfit_gain: FloatArray = field(default_factory=lambda: np.empty(0))
    #: The frame's torsional stiffness and its 1-sigma [N*m/rad], shape (T,); NaN for a
    #: rigid profile (no ``[prior] frame_torsion``), inf where the search found the frame
    #: rigid (VehicleEstimator._search).
    frame_torsion: FloatArray = field(default_factory=lambda: np.empty(0))
    frame_torsion_std: FloatArray = field(default_factory=lambda: np.empty(0))


class _Quadratic:
    """The cost of some data near ``theta`` from their sums: ``J(t) = rr - 2 str^T (t - theta) +
    (t - theta)^T sts (t - theta)`` (Gauss-Newton), the learnt sample count, the score variance.

    Quadratics add exactly once anchored at one point (:meth:`moved`), so generations merge."""

    def __init__(self, theta: FloatArray, post_stop: bool = False) -> None:
        self.theta = np.asarray(theta, dtype=np.float64).copy()
        size = self.theta.shape[0]
        self.sts = np.zeros((size, size))
        self.str = np.zeros(size)
        self.rr = 0.0
        self.n = 0.0
        self.score_var = np.zeros((size, size))
        self.post_stop = post_stop

    def moved(self, theta: FloatArray) -> _Quadratic:
        """The same quadratic anchored at ``theta``."""
        out = _Quadratic(theta, self.post_stop)
        d = out.theta - self.theta
        out.sts = self.sts.copy()
        out.str = self.str - self.sts @ d
        out.rr = self.rr - 2.0 * float(self.str @ d) + float(d @ self.sts @ d)
        out.n, out.score_var = self.n, self.score_var.copy()
        return out

    def add(self, other: _Quadratic) -> None:
        """Add ``other`` (moved to this anchor first)."""
        o = other.moved(self.theta)
        self.sts += o.sts
        self.str += o.str
        self.rr += o.rr
        self.n += o.n
        self.score_var += o.score_var


@dataclass
class _Fit:
    """A solution: ``theta``, the Gauss-Newton Hessian of the cost, the covariance."""

    theta: FloatArray
    hess: FloatArray
    cov: FloatArray
    ready: bool
    n: float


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

    def __init__(
        self,
        config: VehicleConfig | None = None,
        count: int = 4,
        *,
        start_torsion: float | None = None,
    ) -> None:
        cfg = config if config is not None else VehicleConfig()
        if count != 4:
            raise ConfigError(
                f"count {count!r}: the vehicle estimator takes one vehicle, 4 corners"
            )
        super().__init__(cfg, count)
        self.config: VehicleConfig = cfg
        prof = cfg.profile
        self._block = cfg.block
        self._warp = warp_vector(prof)
        self._body_proj = np.eye(4) - np.outer(self._warp, self._warp)
        self._hp_b, self._hp_a = cfg.highpass()
        from scipy.signal import lfilter, lfilter_zi  # noqa: PLC0415  (lazy: see highpass())

        self._lfilter, self._lfilter_zi = lfilter, lfilter_zi
        self._warmup = round(cfg.warmup_s / cfg.sample_time)
        self._settle = round(cfg.settle_s / cfg.sample_time)
        self._check_every = round(CHECK_S / REFRESH_S)
        self._stop_blocks = round(cfg.stop_s / REFRESH_S)
        self._lags = max(1, round(cfg.score_lags_s / REFRESH_S))
        m_lo, m_hi = prof.prior.total_mass
        self._prior_std_total = (m_hi - m_lo) / math.sqrt(12.0)
        # A twisting frame (``[prior] frame_torsion``): the fit starts from each of
        # START_TORSIONS and from a rigid body (``start_torsion`` inf: ten parameters), and
        # the best goes on (_search); ``start_torsion`` given, from there alone.
        twisting = twists(prof)
        self._rival_starts: list[float] = []
        self._rivals: list[VehicleEstimator] = []
        if twisting and start_torsion is None:
            lo, hi = (math.log(v) for v in prof.prior.frame_torsion)  # type: ignore[union-attr]
            starts = [math.exp(lo + f * (hi - lo)) for f in START_TORSIONS] + [math.inf]
            start_torsion, self._rival_starts = starts[0], starts[1:]
        if start_torsion is not None and not (
            isinstance(start_torsion, int | float) and start_torsion > 0
        ):
            raise ConfigError(f"start_torsion {start_torsion!r} N*m/rad must be > 0 (inf: rigid)")
        self._set_parameters(twisting and start_torsion != math.inf)
        self._rigid_fit_of_a_frame = twisting and self._n == RIGID_THETA
        self._start = self._centre.copy()
        if self._n > RIGID_THETA:
            assert start_torsion is not None
            log_torsion = math.log(start_torsion)
            self._start[RIGID_THETA] = float(np.clip(log_torsion, self._lower[-1], self._upper[-1]))
        self._allocate()
        self.reset()

    # ------------------------------------------------------------------ set-up
    def _set_parameters(self, frame: bool) -> None:
        """The parameter vector's prior and search box: ten parameters, or eleven with the
        frame's ``ln k_t`` (the profile's frame twists and this fit is not the rigid one)."""
        prof = self.config.profile
        n = RIGID_THETA + int(frame)
        lower, upper, box_lo, box_hi = (v[:n] for v in self.config.prior_box())
        self._n = n
        self._lower, self._upper, self._box_lo, self._box_hi = lower, upper, box_lo, box_hi
        self._centre = 0.5 * (lower + upper)  # a frame's: the geometric mean
        self._centre[6:RIGID_THETA] = math.sqrt(prof.prior.damping[0] * prof.prior.damping[1])
        self._centre[5] = 0.0
        self._prior_scale = 0.5 * (upper - lower)

    def _allocate(self) -> None:
        b = self._block
        self._buf = np.zeros((2, b, 4))  # zu'', zs''
        self._gate_buf = np.ones(b)
        self._gated = False
        self._pos = 0
        self._blocks = 0
        self._k = 0
        self._k_reset = 0
        self._model = SensitivityModel(self.config.profile, self._centre, self.config.sample_time,
                                       self.config.warp_hz)  # fmt: skip
        self._hp_state = np.zeros((3, 8 + 4 * self._n))
        self._hp_fresh = True
        self._warm = 0
        self._clip_hold = 0  # samples still not learnt after a clipped one
        self._excited_n = 0  # excited samples since the reset, and those clipped among them
        self._clipped_n = 0
        self._gens: list[_Quadratic] = []
        self._prior = _Quadratic(self._centre)  # the carried dampers after a load change
        self._scores = np.zeros((self._lags, self._n))  # the last blocks' scores, newest last
        self._nw = 1.0 - np.arange(1, self._lags + 1) / (self._lags + 1)  # Bartlett weights
        self._theta = self._centre.copy()
        self._fit = _Fit(self._centre.copy(), np.eye(self._n), np.zeros((self._n,) * 2), False,
                         0.0)  # fmt: skip
        self._z_tail = np.zeros((4, 4))
        self._tail_n = 0
        self._d4_sum = 0.0
        self._d4_n = 0.0
        self._excitation = 0.0
        self._still = 0
        self._confirm = 0
        self._resid_model = np.zeros(4)
        self._model_power = np.zeros(4)
        self._warp_power = 0.0
        self._learnt = 0.0  # samples learnt from since the reset
        # residual power per learnt sample of the last blocks learnt from (newest last)
        self._block_power = np.full(round(SEARCH_MEMORY_S / REFRESH_S), np.nan)
        self._sensor_blocks = 0  # blocks in the sensor check's means
        self._sensor_run = np.zeros(4, dtype=np.int64)  # consecutive checks a corner stood out
        self._misfit_run = 0  # consecutive checks the model did not fit
        # The judges' own: samples since the last clipped reading, this block's samples
        # within their hold of it, and the misfit test's means of r y and y y per corner.
        self._since_clip, self._unjudged, self._misfit_means = (
            10**9,
            np.zeros(self._block, dtype=bool),
            np.zeros((2, 4)),
        )
        self.misfit_gain = 0.0
        self.model_misfit = False
        self.model_misfit_count = 0  # times the model was newly found not to fit
        self._published = 0
        self.changes = 0
        self.sensor_inconsistent = np.zeros(4, dtype=bool)
        self.sensor_inconsistent_count = np.zeros(4, dtype=np.int64)
        self.ready = False
        self.excited = False
        self.out_of_prior = False
        self.verifying = False
        self._out = np.zeros((_ROWS, 4))
        self._fit_rel_std = np.full(4, np.inf)  # the corner loads' 1-sigma from the fit alone

    # ------------------------------------------------------------------ estimates
    @property
    def mass(self) -> FloatArray:
        """Static corner loads [kg], shape (4,)."""
        return np.asarray(self._out[_R_LOAD])

    @property
    def mass_std(self) -> FloatArray:
        """1-sigma of the corner loads [kg], shape (4,)."""
        return np.asarray(self._out[_R_LOAD_STD])

    @property
    def damping(self) -> FloatArray:
        """Each corner's axle's equivalent linear damping (mean of the branches) [N*s/m]."""
        return np.asarray(0.5 * (self._out[_R_EXT] + self._out[_R_CMP]))

    @property
    def damping_ext(self) -> FloatArray:
        return np.asarray(self._out[_R_EXT])

    @property
    def damping_cmp(self) -> FloatArray:
        return np.asarray(self._out[_R_CMP])

    @property
    def converged(self) -> BoolArray:
        """Per corner: ready, inside the prior, not verifying, ``std / load`` small, sensor ok."""
        # The fit's own spread, without the profile's tolerances (a 5 % spring tolerance
        # would otherwise keep an uncalibrated vehicle from ever converging).
        rel = self._fit_rel_std <= self.config.converged_rel_std
        ok = self.ready and not self.out_of_prior and not self.verifying
        return np.asarray(rel & ok & ~self.sensor_inconsistent)

    @property
    def corner_load(self) -> FloatArray:
        return np.asarray(self._out[_R_LOAD])

    @property
    def corner_load_std(self) -> FloatArray:
        return np.asarray(self._out[_R_LOAD_STD])

    @property
    def axle_load(self) -> FloatArray:
        return np.asarray(self._out[_R_AXLE, :2])

    @property
    def axle_load_std(self) -> FloatArray:
        return np.asarray(self._out[_R_AXLE, 2:])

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
        """The parameter vector (10,): M, a, e, Iyy, Ixx, Ixy, the four damper branches; (11,)
        with a twisting frame's ``ln k_t``."""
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
        self._theta = self._start.copy()
        self._retarget(self._theta)
        self._rivals = [VehicleEstimator(self.config, start_torsion=t) for t in self._rival_starts]
        self.restart_filter()
        self._gens = [_Quadratic(self._theta)]
        self._prior = _Quadratic(self._centre)
        self._scores[:] = 0.0
        self._fit = self._solve(self._gens)
        self._k_reset = self._k
        self._tail_n = 0
        self._d4_sum = self._d4_n = 0.0
        self._excitation = 0.0
        self._still = self._confirm = 0
        self._resid_model[:] = 0.0
        self._model_power[:] = 0.0
        self._warp_power = 0.0
        self._learnt = 0.0
        self._block_power[:] = np.nan
        self._excited_n = self._clipped_n = 0
        self._sensor_blocks = 0
        self._sensor_run[:] = 0
        self.changes = 0
        self.sensor_inconsistent[:] = False
        self.sensor_inconsistent_count[:] = 0
        self.excited = self.verifying = False
        self._publish()

    def restart_filter(self, mask: ArrayLike | None = None) -> None:
        """Restart the model and the high-pass at the next sample; keep what was learnt."""
        sel = as_mask(mask, self.count)
        if not sel.any():
            return
        self._model.restart()
        self._hp_fresh = True
        self._warm = self._warmup

    def _retarget(self, theta: FloatArray) -> None:
        """The model at ``theta`` from the next block (state carried on): a new generation."""
        self._model = self._model.retarget(theta)

    def run(self, zu_dd: ArrayLike, zs_dd: ArrayLike) -> VehicleRun:
        """A whole record (T, 4) [m/s^2]; the vehicle estimates after each sample."""
        out = super().run(zu_dd, zs_dd)
        assert isinstance(out, VehicleRun)
        return out

    # ------------------------------------------------------------------ samples
    def _step(self, zu: FloatArray, zs: FloatArray, gate: BoolArray | None) -> None:
        pos = self._pos
        self._buf[0, pos] = zu
        self._buf[1, pos] = zs
        if not float(np.vdot(self._buf[:, pos], self._buf[:, pos])) < ABSURD_ACCELERATION**2:
            self._refuse()
        if gate is not None and not gate.all():
            # The corners are one body: a sample is learnt from only if every corner's is. The
            # model is driven by zu'' alone; a corner whose zu'' was not measured (0 for a
            # bridged gap) is put where the rigid body's warp leaves it (w^T zs'' = 0 holds
            # for the road's input only approximately, so such samples are not learnt from).
            self._gate_buf[pos] = 0.0
            self._gated = True
        self._pos = pos + 1
        self._k += 1
        if self._pos == self._block:
            self._end_block()
        if self._rivals:
            for rival in self._rivals:
                rival._step(zu, zs, gate)
            if self._pos == 0 and self._blocks % self._check_every == 0:
                self._search()

    def _flush(self) -> None:
        if self._pos:
            self._end_block()
        for rival in self._rivals:
            rival._flush()

    def _search(self) -> None:
        """A twisting frame's stiffness is found by a search, not a walk: the fit runs from
        each of ``START_TORSIONS`` of the prior's (log) range and as a rigid body (ten
        parameters) side by side, and at every check (2 s) the estimator carries on with the
        one whose model leaves the least residual (:meth:`_cost_per_sample`); after
        ``SEARCH_S`` of learning the others stop. Measured (docs/ml_design.md, "A frame that
        twists"): from one start a soft frame's fit walked to a stiff one, +-20 % in total
        mass; a rigid truck fitted as a stiff frame was 0.5 points further off than as a
        rigid body (the trapezoidal steps of a twist mode near the sample rate); a soft
        frame's fit took 50 s of a harsh drive to settle. A rival ``SEARCH_DROP`` times
        worse than a ready fit stops earlier."""
        cfg = self.config
        if self._learnt < cfg.min_samples_s / cfg.sample_time:
            return
        field = [self, *self._rivals]
        costs = [est._cost_per_sample() for est in field]
        best = int(np.argmin(costs))
        if best:
            self._trade_places(self._rivals[best - 1])
            costs[0], costs[best] = costs[best], costs[0]
        if self._learnt >= SEARCH_S / cfg.sample_time:
            self._rivals = []
        elif self._fit.ready:  # a rival far behind a ready fit stops early (CPU)
            self._rivals = [
                rival
                for rival, cost in zip(self._rivals, costs[1:], strict=True)
                if cost <= SEARCH_DROP * costs[0]
            ]

    def _cost_per_sample(self) -> float:
        """The model's residual power per learnt sample, the median over the blocks of the
        last ``SEARCH_MEMORY_S`` of learning (inf before any). Not the generations' sums: a
        fit that just moved dropped them, and with them what its cost was; not a mean: the
        blocks after a retarget carry the model's transient, hundreds of times the noise."""
        if np.all(np.isnan(self._block_power)):
            return math.inf
        return float(np.nanmedian(self._block_power))

    def _trade_places(self, rival: VehicleEstimator) -> None:
        """Carry on with ``rival``'s fit and let it carry this one's: the two exchange all
        they learnt (both are this class on the same configuration and data); the list of
        rivals stays with this estimator."""
        mine, theirs = dict(vars(self)), dict(vars(rival))
        for state in (mine, theirs):
            del state["_rivals"]
        vars(self).update(theirs)
        vars(rival).update(mine)

    def _end_block(self) -> None:
        """Advance the model over a block, fold its residuals into the current generation,
        refresh the estimate (every 0.1 s)."""
        n = self._pos
        zu, zs = self._buf[0, :n], self._buf[1, :n]
        model = self._model
        states, sens = model.advance(zu)
        y, dy = model.outputs(states, sens)
        both = np.concatenate((zs - y, dy.reshape(n, 4 * self._n), y), axis=1)
        if self._hp_fresh:
            self._hp_state = self._lfilter_zi(self._hp_b, self._hp_a)[:, None] * both[0][None, :]
            self._hp_fresh = False
        high, self._hp_state = self._lfilter(
            self._hp_b, self._hp_a, both, axis=0, zi=self._hp_state
        )
        resid, sens_high = high[:, :4], high[:, 4:-4].reshape(n, 4, self._n)
        noise_var = self._update_noise(zs)
        self.excited = self._update_excitation(zu, noise_var)
        weight = self._gate_buf[:n] * ~model.on_stops(states)  # a spring law's stops (gate)
        if self._warm > 0:
            weight[: min(n, self._warm)] = 0.0
            self._warm = max(0, self._warm - n)
        if not self.excited:
            weight[:] = 0.0
        clipped = self._clipped(n)
        if clipped.any() or self._clip_hold:
            # A clipped reading is no suspension's motion, and the model driven by a clipped
            # zu'' is off for a moment after it: that sample and the next 0.1 s are not learnt.
            hold = round(self.config.clip_hold_s / self.config.sample_time)
            last = np.where(clipped, np.arange(n), -(10**9))
            last = np.maximum.accumulate(last)
            since = np.arange(n) - last
            carried = np.arange(n) < self._clip_hold
            weight[(since <= hold) | carried] = 0.0
            tail = n - 1 - int(last[-1]) if last[-1] >= 0 else 10**9
            self._clip_hold = max(0, hold - tail) if tail < 10**9 else max(0, self._clip_hold - n)
        learnt = bool(weight.sum() > 0.0)
        self._after_stop()
        if learnt:
            sw = sens_high * weight[:, None, None]
            gen = self._gens[-1]
            sts = np.einsum("nai,naj->ij", sw, sens_high)
            str_ = np.einsum("nai,na->i", sw, resid)
            gen.sts += sts
            gen.str += str_
            gen.rr += float(np.sum(weight[:, None] * resid * resid))
            gen.n += float(weight.sum())
            gen.score_var += self._score_variance(-2.0 * (str_ - sts @ (self._theta - gen.theta)))
            self._check_sensors(resid, high[:, -4:], np.where(self._unjudged, 0.0, weight))
            self._note_learnt(resid, weight)
        self._pos = 0
        self._blocks += 1
        if self._gated:
            self._gate_buf[:] = 1.0
            self._gated = False
        self._refresh(learnt)

    def _note_learnt(self, resid: FloatArray, weight: FloatArray) -> None:
        """Count the block's learnt samples, and keep its residual power per learnt sample,
        what the search over a frame's starts compares (:meth:`_cost_per_sample`)."""
        self._learnt += float(weight.sum())
        self._block_power[:-1] = self._block_power[1:]
        self._block_power[-1] = float(np.sum(weight[:, None] * resid * resid) / weight.sum())

    def _clipped(self, n: int) -> BoolArray:
        """The block's samples (n,) with a reading at full scale; counted while excited (the
        clipped share enters the 1-sigma, see :attr:`VehicleConfig.clip_rel_std`)."""
        clipped = np.max(np.abs(self._buf[:, :n]), axis=(0, 2)) >= self.config.saturation
        self._unjudged = self._after_clip(clipped)  # the judges' own hold (misfit_clip_hold_s)
        if self.excited:
            self._excited_n += n
            self._clipped_n += int(np.count_nonzero(clipped))
        return np.asarray(clipped)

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
        """Driving on after a stop opens a post-stop generation (cargo is loaded at stops)."""
        resumed = self.excited and self._still >= self._stop_blocks
        self._still = 0 if self.excited else self._still + 1
        if resumed:
            self._gens.append(_Quadratic(self._model.theta, post_stop=True))
            self._confirm = 0
            self.verifying = self.ready

    def _score_variance(self, score: FloatArray) -> FloatArray:
        """This block's score and its Newey-West share of ``V``."""
        past = self._scores  # newest last: lag 1 is the last row
        cross = self._nw @ past[::-1]  # the Bartlett-weighted sum of the lagged scores
        out = np.outer(score, score) + np.outer(score, cross) + np.outer(cross, score)
        past[:-1] = past[1:]
        past[-1] = score
        return np.asarray(out)

    # ------------------------------------------------------------------ the fit
    def _keep_scale(self, theta: FloatArray) -> FloatArray:
        """How far a generation's anchor may lie from ``theta`` (one unit of ``keep_radius``)."""
        scale = np.abs(theta) * 0.15
        scale[0] = 0.03 * abs(theta[0])
        scale[1:3] = 0.05
        scale[5] = 0.1 * math.sqrt(abs(theta[3] * theta[4]))
        scale[RIGID_THETA:] = 0.15  # ln k_t: 15 % of the frame's stiffness
        return scale * self.config.keep_radius

    def _solve(self, gens: list[_Quadratic], prior: _Quadratic | None = None) -> _Fit:
        """The minimum of the generations' quadratics (and the carried prior), with a weak pull
        to the prior's centre worth 0.05 s of noise (defined before the data are), inside the
        search box; the Hessian and the sandwich covariance there."""
        prior = self._prior if prior is None else prior
        anchor = self._theta
        total = _Quadratic(anchor)
        for gen in gens:
            total.add(gen)
        total.add(prior)
        scale = self._prior_scale
        weak = self._noise_var() * 0.2 / self.config.sample_time / scale**2
        hess = total.sts + np.diag(weak)
        rhs = total.str - weak * (anchor - self._centre)
        hs = hess * np.outer(scale, scale)
        try:
            step = scale * np.linalg.solve(hs, rhs * scale)
            h_inv = scale[:, None] * np.linalg.inv(hs) * scale[None, :]
            theta = self._inside_box(anchor, step, hs, rhs * scale)
        except np.linalg.LinAlgError:
            return self._fit
        score_var = _psd(0.25 * (total.score_var + prior.score_var), scale)
        cov = h_inv @ score_var @ h_inv
        n = total.n
        ready = n >= self.config.min_samples_s / self.config.sample_time
        ready = ready and bool(np.all(np.diag(cov) > 0.0))
        return _Fit(theta, hess, cov, ready, n)

    def _inside_box(
        self, anchor: FloatArray, step: FloatArray, hs: FloatArray, rhs: FloatArray
    ) -> FloatArray:
        """The minimum inside the search box: parameters the unconstrained step puts beyond
        it are held at its edge and the others solved again with them held (an active set).
        Clipping alone would leave the others where they compensate for the held one's
        excess: a frame found rigid sits at its ``ln k_t``'s edge, and clipped alone it
        dragged the mass and the CG with it (measured: -13 % on a rigid truck at 1.5 m/s).
        ``hs``, ``rhs``: the Hessian and the gradient in units of the prior's scale."""
        lo, hi, scale = self._box_lo, self._box_hi, self._prior_scale
        theta = anchor + step
        held = np.zeros(theta.shape[0], dtype=bool)
        for _ in range(theta.shape[0]):
            beyond = ~held & ((theta < lo) | (theta > hi))
            if not beyond.any():
                break
            held |= beyond
            theta = np.clip(theta, lo, hi)
            fixed = (theta - anchor) / scale
            free = ~held
            if not free.any():
                break
            sub = rhs[free] - hs[np.ix_(free, held)] @ fixed[held]
            theta[free] = anchor[free] + scale[free] * np.linalg.solve(hs[np.ix_(free, free)], sub)
        return np.asarray(np.clip(theta, lo, hi))

    def _refresh(self, learnt: bool) -> None:
        """The estimate every block; every 2 s the model follows it (a new generation), stale
        generations go, the post-stop fit is compared and the sensors judged."""
        check = self._blocks % self._check_every == 0
        if learnt:
            fit = self._solve(self._gens)
            # The quadratics describe the cost near the model's parameters: no step goes further.
            base = self._model.theta
            limit = self.config.step_limit * np.maximum(np.abs(base), self._min_step)
            limit[RIGID_THETA:] = self.config.step_limit  # ln k_t: a factor 1.6 at most
            fit.theta = base + np.clip(fit.theta - base, -limit, limit)
            self._fit = fit
            self._theta = fit.theta
        if check:
            if learnt:
                self._detect_change()
                self._follow()
            self._judge_sensors()
        if learnt or check:
            self._publish()

    @property
    def _min_step(self) -> FloatArray:
        """Parameters that may be 0 step by at least this (the CG's lateral offset, ``Ixy``)."""
        out = np.zeros(self._n)
        out[1:3] = 0.2
        out[5] = 0.05 * math.sqrt(abs(self._theta[3] * self._theta[4]))
        return out

    def _follow(self) -> None:
        """Retarget the model to the estimate if it moved, and drop the generations whose anchor
        is now too far for their quadratic to describe the cost."""
        theta, model_theta = self._theta, self._model.theta
        scale = self._keep_scale(theta)
        moved = np.abs(theta - model_theta) / scale
        if np.max(moved) > self.config.retarget / self.config.keep_radius:
            rel = np.abs(theta - model_theta) / np.maximum(np.abs(model_theta), 1e-9)
            settle = self.config.settle_rel
            big = rel[0] > settle or float(np.max(rel[6:RIGID_THETA])) > 5 * settle
            big = big or bool(np.any(np.abs(theta - model_theta)[RIGID_THETA:] > 5 * settle))
            self._retarget(theta)
            self._gens.append(_Quadratic(theta, self._gens[-1].post_stop))
            if big:
                self._warm = max(self._warm, self._settle)
        last = self._gens[-1]
        self._gens = [g for g in self._gens[:-1] if np.max(np.abs(g.theta - theta) / scale) <= 1.0]
        self._gens.append(last)

    def _detect_change(self) -> None:
        """The post-stop generations' fit against the whole one; a confirmed change keeps only
        the post-stop data (and the dampers, as a prior)."""
        cfg = self.config
        post = [g for g in self._gens if g.post_stop]
        post_n = sum(g.n for g in post)
        if not post or post_n < cfg.change_min_s / cfg.sample_time:
            return
        carried = self._carry_dampers(self._fit)
        fit = self._solve(post, carried)
        m_long, m_short = self._theta[0], fit.theta[0]
        # Both fits' spread as for white residuals at the sensor noise: their sandwiches hold
        # the scores at the old load's model, inflated by the very change that is looked for
        # (measured: 341 and 92 kg against a change of 464 kg, 8 s after a stop).
        scale = self._prior_scale
        try:
            h_inv = [np.linalg.inv(f.hess * np.outer(scale, scale))[0, 0] * scale[0] ** 2
                     for f in (fit, self._fit)]  # fmt: skip
        except np.linalg.LinAlgError:
            return
        var = self._noise_var() * max(float(sum(h_inv)), 0.0)
        var += (cfg.model_floor * m_long) ** 2
        diff = abs(m_short - m_long)
        z = diff / math.sqrt(var) if var > 0 else 0.0
        candidate = fit.ready and diff > cfg.change_rel * m_long and z > cfg.change_z
        self._confirm = self._confirm + 1 if candidate else 0
        if self._confirm >= cfg.change_confirm:
            self._prior = carried
            self._gens = [g for g in self._gens if g.post_stop]
            for g in self._gens:
                g.post_stop = False
            self._theta = fit.theta
            self._fit = self._solve(self._gens)
            self._theta = self._fit.theta
            self.changes += 1
            self._confirm = 0
            self.verifying = False
        elif not candidate and fit.ready and post_n >= cfg.verify_s / cfg.sample_time:
            # Long enough after the stop without a change: the load is the one before it.
            self.verifying = False
            for g in post:
                g.post_stop = False

    def _carry_dampers(self, old: _Fit) -> _Quadratic:
        """The dampers a payload does not change, as a prior quadratic for the new load: the old
        fit's marginal curvature of the four branches at its estimate."""
        h = old.hess
        body, damp = slice(0, 6), slice(6, self._n)  # the dampers (and a frame's torsion)
        out = _Quadratic(old.theta)
        try:
            marg = h[damp, damp] - h[damp, body] @ np.linalg.solve(h[body, body], h[body, damp])
        except np.linalg.LinAlgError:
            return out
        out.sts[damp, damp] = marg
        # Its score variance: what makes the prior's covariance the old one's (V = 4 H C H).
        out.score_var[damp, damp] = 4.0 * marg @ old.cov[damp, damp] @ marg
        out.n = 0.0
        return out

    # ------------------------------------------------------------------ sensor check
    def _check_sensors(self, resid: FloatArray, model: FloatArray, weight: FloatArray) -> None:
        """The warp power, and each corner's residual against the model's own output there:
        running means from ``SENSOR_AFTER_S`` of learning on (the fit's first seconds say
        nothing of a sensor), then a 10 s exponential window."""
        cfg = self.config
        if self._learnt < SENSOR_AFTER_S / cfg.sample_time or not weight.any():
            return
        self._sensor_blocks += 1
        alpha = max(1.0 / self._sensor_blocks, REFRESH_S / 10.0)
        w = weight / max(float(weight.sum()), 1.0)
        warp = resid @ self._warp
        self._warp_power += alpha * (float(w @ (warp * warp)) - self._warp_power)
        self._resid_model += alpha * (w @ (resid * model) - self._resid_model)
        self._model_power += alpha * (w @ (model * model) - self._model_power)
        # The misfit test's own means of the same products, over its longer window.
        alpha = max(1.0 / self._sensor_blocks, REFRESH_S / cfg.misfit_window_s)
        self._misfit_means += alpha * (np.stack((w @ (resid * model), w @ (model * model)))
                                       - self._misfit_means)  # fmt: skip

    def _after_clip(self, clipped: BoolArray) -> BoolArray:
        """The block's samples (n,) within ``misfit_clip_hold_s`` after a clipped reading
        (``clipped`` (n,)), every block; the sensor check and the misfit test do not judge
        from them. The fit's 0.1 s hold keeps a clipped ``zu''`` from what is learnt, but the
        model driven by it carries the lost area for seconds, and its residual then is no
        sensor's and no model's error (the truck at 8-12 m/s). Nothing learnt changes."""
        n = clipped.shape[0]
        hold = round(self.config.misfit_clip_hold_s / self.config.sample_time)
        last = np.maximum.accumulate(np.where(clipped, np.arange(n), -(10**9)))
        since = np.where(last >= 0, np.arange(n) - last, self._since_clip + 1 + np.arange(n))
        self._since_clip = int(since[-1])
        return np.asarray(since <= hold)

    def _judge_sensors(self) -> None:
        """Name a corner whose sensor disagrees (every 2 s): the warp residual exceeds the noise,
        and the corner's residual is its own reading scaled (the regression of the residual on
        the model's output at that corner, ``gamma``, a gain error: -2 for a sign flipped)
        beyond ``sensor_gain``, and three times as far as any other corner's. A twisting frame's
        residual is the twist, not a corner's own motion scaled: it passes."""
        cfg = self.config
        noise = self._noise_var()
        flags = np.zeros(4, dtype=bool)
        # Not only once ready: a wrong sensor may keep the fit from ever being ready.
        enough = self._sensor_blocks * REFRESH_S >= SENSOR_AFTER_S
        if enough and self._warp_power > cfg.sensor_warp * noise:
            gain = np.abs(self._resid_model / np.maximum(self._model_power, 1e-12))
            for c in range(4):
                others = float(np.max(np.delete(gain, c)))
                flags[c] = gain[c] > cfg.sensor_gain and gain[c] > 3.0 * others
        # Named only when it persists for three checks (6 s): a bad sensor stays bad, a frame's
        # twist moves from corner to corner with the road.
        self._sensor_run = np.where(flags, self._sensor_run + 1, 0)
        flags = self._sensor_run >= SENSOR_CONFIRM
        self.sensor_inconsistent = flags
        self.sensor_inconsistent_count += flags
        self._judge_misfit(enough)

    def _judge_misfit(self, enough: bool) -> None:
        """The residual-misfit test (issue 20): a model that fits leaves a residual that is
        the sensors' noise, uncorrelated with its own output; one whose springs, gains or
        geometry are wrong leaves a part of its output in it at some corner. The statistic is
        the largest corner's regression ``|gamma|`` of residual on output (``misfit_window_s``,
        from ``misfit_after_s`` of judged data on; the samples after a clipped reading are not
        judged, ``misfit_clip_hold_s``).

        Measured (docs/ml_design.md, "The residual-misfit test"): on correct-model drives
        (hmmwv 3-12 m/s, truck 1.5-3 m/s) ``|gamma|`` stays below the threshold
        ``misfit_gain`` but for a few checks; one body sensor reading 5 % high gives ``gamma``
        0.03-0.05 at its corner. A spring law missing from the profile shows only where the
        body reaches the bump stops; tried and measured not to separate on the light loads:
        the residual's power against the noise, and its regression on a spring curvature
        ``k x^2`` run through the model's dynamics."""
        resid_model, model_power = self._misfit_means
        gain = np.abs(resid_model / np.maximum(model_power, 1e-12))
        # Its own minimum of judged time: the means of the first tens of seconds are
        # noisy at low speed (measured: the correct truck at 1.5 m/s over 0.02 at 32-46 s).
        enough = enough and self._sensor_blocks * REFRESH_S >= self.config.misfit_after_s
        self.misfit_gain = float(np.max(gain)) if enough else 0.0
        # A corner the sensor check named is reported already (SensorInconsistent, that corner
        # DEGRADED), and its error spreads through the fit to the others: no misfit on top.
        named = bool(self.sensor_inconsistent.any())
        over = self.misfit_gain > self.config.misfit_gain and not named
        self._misfit_run = self._misfit_run + 1 if over else 0
        misfit = self._misfit_run >= SENSOR_CONFIRM
        self.model_misfit_count += int(misfit and not self.model_misfit)
        self.model_misfit = misfit

    # ------------------------------------------------------------------ publishing
    def _publish(self) -> None:
        cfg, prof, fit = self.config, self.config.profile, self._fit
        theta = fit.theta
        lo, hi = self._lower, self._upper
        cov = fit.cov
        std = np.sqrt(np.maximum(np.diag(cov), 0.0))
        m = float(theta[0])
        ready = fit.ready
        beyond = False
        if ready:
            for j in range(3):
                if theta[j] < lo[j] - 2.0 * std[j] or theta[j] > hi[j] + 2.0 * std[j]:
                    beyond = True
        mc, ac, ec = (float(np.clip(theta[j], lo[j], hi[j])) for j in range(3))
        loads, jac = corner_load_jacobian(prof, mc, ac, ec)
        load_var = np.einsum("ij,jk,ik->i", jac, cov[:3, :3], jac)
        # The model's own floor and what clipping costs (see VehicleConfig.clip_rel_std).
        clip_share = self._clipped_n / max(self._excited_n, 1)
        rel_var = self._relative_floor(clip_share)
        cg_floor = math.hypot(cfg.cg_floor, cfg.clip_cg_std * clip_share)
        load_std = np.sqrt(np.maximum(load_var, 0.0) + rel_var * loads**2)
        axle = np.array(prof.static_axle_loads(mc, ac))
        ajac = np.array(
            [[(prof.wheelbase - ac) / prof.wheelbase, -mc / prof.wheelbase],
             [ac / prof.wheelbase, mc / prof.wheelbase]]
        )  # fmt: skip
        axle_std = np.sqrt(
            np.maximum(np.einsum("ij,jk,ik->i", ajac, cov[:2, :2], ajac), 0.0) + rel_var * axle**2
        )
        total_std = math.sqrt(std[0] ** 2 + rel_var * m**2)
        # The fit's own spread (and what clipping costs) decides convergence.
        self._fit_rel_std = load_std / np.maximum(loads, 1e-9)
        load_std, axle_std, total_std = self._with_tolerances(
            loads, load_std, axle, axle_std, total_std
        )
        a_std = math.hypot(std[1], cg_floor)
        e_std = math.hypot(std[2], cg_floor)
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
        dampers = theta[6:RIGID_THETA]
        out[_R_FRAME] = self._frame_row(theta, std)
        out[_R_EXT] = dampers[[0, 0, 2, 2]]
        out[_R_CMP] = dampers[[1, 1, 3, 3]]
        out[_R_FLAGS] = (ready, beyond and ready, self.excited, self.verifying)
        out[_R_SENSOR] = self.sensor_inconsistent
        out[_R_MISFIT] = (self.model_misfit, self.misfit_gain, 0.0, 0.0)
        self.ready = ready
        self.out_of_prior = beyond and ready
        self._published += 1

    def _relative_floor(self, clip_share: float) -> float:
        """The relative variance added to the total, corner and axle loads: the model's floor,
        what clipping costs (:attr:`VehicleConfig.clip_rel_std`) and a twisting frame's own
        model error (:attr:`VehicleConfig.frame_floor`)."""
        cfg = self.config
        rel_var = cfg.model_floor**2 + (cfg.clip_rel_std * clip_share) ** 2
        if self._n > RIGID_THETA:
            rel_var += cfg.frame_floor**2
        return rel_var

    def _frame_row(self, theta: FloatArray, std: FloatArray) -> FloatArray:
        """The published row of the frame: ``(k_t, its 1-sigma, NaN, NaN)`` [N*m/rad]; inf
        where the search found the frame rigid, all NaN for a rigid profile."""
        row = np.full(4, np.nan)
        if self._rigid_fit_of_a_frame:
            row[:2] = (math.inf, 0.0)
        elif self._n > RIGID_THETA:
            torsion = math.exp(float(theta[RIGID_THETA]))
            row[:2] = (torsion, torsion * std[RIGID_THETA])
        return row

    def _with_tolerances(
        self,
        loads: FloatArray,
        load_std: FloatArray,
        axle: FloatArray,
        axle_std: FloatArray,
        total_std: float,
    ) -> tuple[FloatArray, FloatArray, float]:
        """The published std [kg]: the fit's, with what the data cannot see (issue 20).

        Accelerations fix only ``k_s / m``, so the springs' and the gain ratios' tolerances
        scale the mass. Taken as common to an axle and, conservatively, to both axles in
        the total (one profile's rates are one guess). Corner (4,), axle (2,), total."""
        prof = self.config.profile
        tol = np.array([prof.mass_scale_tolerance(0), prof.mass_scale_tolerance(1)])
        return (
            np.hypot(load_std, tol[list(CORNER_AXLE)] * loads),
            np.hypot(axle_std, tol * axle),
            math.hypot(total_std, float(tol @ axle)),
        )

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
            model_misfit=h[:, _R_MISFIT, 0] > 0.5,
            misfit_gain=h[:, _R_MISFIT, 1].copy(),
            frame_torsion=h[:, _R_FRAME, 0].copy(),
            frame_torsion_std=h[:, _R_FRAME, 1].copy(),
        )

    # ------------------------------------------------------------------ persistence
    def state_dict(self) -> dict[str, Any]:
        """What was learnt: the generations merged into one quadratic at the estimate, the carried
        prior, the noise statistics and the counters (JSON-friendly).

        Not the model's state, the post-stop split or the block buffer: a loaded estimator
        restarts its model and verifies against fresh data as after a stop.
        """
        merged = _Quadratic(self._theta)
        for gen in self._gens:
            merged.add(gen)
        return {
            **self._state_header(),
            "theta": self._theta.tolist(),
            "sts": merged.sts.tolist(),
            "str": merged.str.tolist(),
            "rr": merged.rr,
            "samples": merged.n,
            "score_var": _psd(merged.score_var, self._prior_scale).tolist(),
            "prior_theta": self._prior.theta.tolist(),
            "prior_sts": self._prior.sts.tolist(),
            "prior_score_var": self._prior.score_var.tolist(),
            "noise_sum": self._d4_sum,
            "noise_count": self._d4_n,
            "changes": self.changes,
            "sensor_inconsistent_count": self.sensor_inconsistent_count.tolist(),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Resume from :meth:`state_dict`; StateFileError if it does not fit (nothing changes)."""
        self._check_state_header(state)
        big = (-1e30, 1e30)
        shape = (self._n, self._n)
        theta = state_field(state, "theta", (self._n,), float, big)
        prior_theta = state_field(state, "prior_theta", (self._n,), float, big)
        for name, value in (("theta", theta), ("prior_theta", prior_theta)):
            if np.any(value < self._box_lo) or np.any(value > self._box_hi):
                raise StateFileError(f"state field {name!r} lies outside the search box")
        merged = _Quadratic(theta)
        merged.sts = state_field(state, "sts", shape, float, big)
        merged.str = state_field(state, "str", (self._n,), float, big)
        merged.rr = float(state_field(state, "rr", (), float, (0.0, 1e30)))
        merged.n = float(state_field(state, "samples", (), float, (0.0, 1e13)))
        merged.score_var = state_field(state, "score_var", shape, float, big)
        prior = _Quadratic(prior_theta)
        prior.sts = state_field(state, "prior_sts", shape, float, big)
        prior.score_var = state_field(state, "prior_score_var", shape, float, big)
        matrices = {"sts": merged.sts, "score_var": merged.score_var, "prior_sts": prior.sts,
                    "prior_score_var": prior.score_var}  # fmt: skip
        for name, matrix in matrices.items():
            if not np.allclose(matrix, matrix.T, rtol=1e-9, atol=0.0):
                raise StateFileError(f"state field {name!r} is not symmetric")
            # A Newey-West sum is positive semi-definite only over a whole record: a diagonal is.
            if np.diag(matrix).min() < 0.0:
                raise StateFileError(f"state field {name!r} has a negative variance")
        noise_sum = float(state_field(state, "noise_sum", (), float, (0.0, 1e18)))
        noise_count = float(state_field(state, "noise_count", (), float, (0.0, 1e15)))
        changes = int(state_field(state, "changes", (), int, (0, 10**9)))
        counts = state_field(state, "sensor_inconsistent_count", (4,), int, (0, 10**12))
        self.reset()
        self._rivals = []  # the state knows its frame: no search
        self._theta = theta
        self._retarget(theta)
        self._gens = [merged, _Quadratic(theta)]
        self._prior = prior
        self._d4_sum, self._d4_n = noise_sum, noise_count
        self._fit = self._solve(self._gens)
        self._theta = self._fit.theta
        self.changes = changes
        self.sensor_inconsistent_count[:] = counts
        self._still = self._stop_blocks  # as after a stop: the next drive verifies
        self._publish()
        self.verifying = self.ready


def _psd(matrix: FloatArray, scale: FloatArray) -> FloatArray:
    """The nearest positive semi-definite matrix (eigenvalues clipped at 0, in units of
    ``scale``): a Newey-West sum is one over a whole record, not over the generations kept."""
    m = matrix * np.outer(scale, scale)
    m = 0.5 * (m + m.T)
    values, vectors = np.linalg.eigh(m)
    m = (vectors * np.maximum(values, 0.0)) @ vectors.T
    return np.asarray(m / np.outer(scale, scale))


# Rows of the published array (_ROWS, 4): what run() records after each sample.
(_R_LOAD, _R_LOAD_STD, _R_AXLE, _R_BODY, _R_BODY_STD, _R_INERTIA, _R_EXT, _R_CMP, _R_FLAGS,
 _R_SENSOR, _R_MISFIT, _R_FRAME) = range(12)  # fmt: skip
_ROWS = 12


__all__ = ["VehicleConfig", "VehicleEstimator", "VehicleRun"]
