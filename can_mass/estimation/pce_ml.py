"""PCE maximum likelihood: the global, gainless sprung-mass estimate over the whole prior.

The paper's estimator (Section II) walks ``xi`` down the gradient of ``e^2 / 2`` with a constant
gain (the MIT rule): it never settles, and what it reaches depends on how hard the road shakes the
car. This estimator keeps the paper's model and its polynomial chaos, and replaces the gradient walk
by the exact minimum of the summed squared output error over the prior, the maximum-likelihood
estimate under white output noise (Pence, Fathy & Stein's follow-up, recursive maximum likelihood
through polynomial chaos, ACC 2010 / Automatica 2011):

1. **Model**: the base-excitation quarter car, paper Eqs. (1)-(2), with the damper's two branches
   ``b_ext`` and ``b_cmp`` as unknowns beside ``mu = 1 / m_s``; its output is expanded on a 3-D
   chaos basis by collocation (:mod:`.collocation`), each node simulated exactly per branch.
2. **Likelihood**: per sample, every node is advanced with the measured ``zu''`` and the running
   sums of :class:`~.likelihood.Sums` are updated; ``J(xi)`` is then an exact quadratic form in
   the chaos basis (:mod:`.likelihood`), bias-compensated for the sensor noise on ``zu''``.
   Measurement and node outputs are first prewhitened by one fixed filter (:mod:`.whitening`):
   the residual's input noise is coloured by the suspension, and weighting it out is the
   maximum-likelihood (generalized least squares) fit.
3. **Estimate**: every 0.1 s (the MassEst rate), the global minimum of ``J`` over the box, by the
   node grid and projected Newton. No gain to tune.
4. **Confidence**: ``mass_std`` from the curvature of ``J``, corrected for coloured residuals by a
   Newey-West sandwich (an effective sample count), plus a small model floor.
5. **Load changes**: a short window (exponential forgetting) is compared with the long one; a mass
   that differs by more than ``change_rel`` with a z-score above ``change_z`` for
   ``change_confirm`` checks restarts the long window. After a stop (no excitation) the short
   window restarts, so cargo loaded at a stop is judged on post-stop data alone.
6. **Standstill**: blocks whose unsprung acceleration power is within ``min_excitation`` times the
   noise power carry no information; they are not accumulated (no drift) and flag ``excited``
   False (the daemon's HOLD).

Time is sample time: a block is 20 samples of the estimator's own count, so a streamed run, a
replayed run and :meth:`PceMlEstimator.run` give identical numbers.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from can_mass.dsp import BlockFilter
from can_mass.errors import ConfigError, StateFileError

from .base import (
    DEFAULT_VEHICLE,
    BatchEstimator,
    BoolArray,
    CornerModelConfig,
    EstimateRun,
    FloatArray,
    as_mask,
    check_positive,
    check_range,
    config_dict,
    state_field,
)
from .collocation import Axis, NodeBank, ParameterMap
from .confidence import Judged, judge, pool_dampers
from .likelihood import Fit, Sums, anchored_newton, evaluate, global_minimum
from .whitening import whitening_filter
from .windows import Windows

#: Samples per estimate refresh: 0.1 s at 200 Hz, the MassEst period.
REFRESH_S = 0.1
#: Length of the fixed pseudo-random unit-noise sequence driving the noise twins (2^18 samples:
#: 22 min at 200 Hz, so the twin's noise gain keeps averaging down over any drive).
TWIN_NOISE_LENGTH = 1 << 18


@dataclass(frozen=True)
class PceMlConfig(CornerModelConfig):
    """Configuration of the PCE maximum-likelihood estimator. Defaults: Table I's suspension.

    Parameters
    ----------
    spring_stiffness, sample_time, mass_range
        From :class:`~.base.CornerModelConfig` (the vehicle profile): ``mu = 1 / m_s`` is uniform
        on ``mass_range`` (the hmmwv profile: the paper's 700-1800 kg, Section III.C). Estimates
        are reported inside it; a mass beyond it is reported at the edge and flagged
        ``out_of_prior``.
    damping_range : (float, float)
        Prior range [N*s/m] of each damper branch (log-uniform): the profile's
        ``prior.damping`` (hmmwv: 2000-14000, covering Table I's 3 428 in extension and 10 571
        in compression and a linear 7 000).
    nodes : (int, int, int)
        Gauss-Legendre collocation nodes of ``1/m``, ``log b_ext`` and ``log b_cmp`` (chaos
        orders one less). (6, 4, 4): with the whitening filter, as accurate as (7, 4, 4) in the
        Monte Carlo of ``python -m tools.paper`` (worst at 30 s, 1.5 m/s: 2.2 % against 2.1 %;
        noise-free bias at 8 m/s -0.19 % against -0.22 % on average) for 0.89x its cost, which
        pays for the filter; (7, 3, 3) is worse under noise, (7, 5, 5) 1.5x the cost for no
        gain under noise (docs/ml_design.md).
    domain_margin : float
        The interpolation domain extends the mass prior by this fraction on both sides, so that
        estimates at the prior's edges are interpolated, not extrapolated, and a mass beyond the
        prior can be recognized.
    input_noise_std : float or None
        1-sigma white noise on the measured unsprung acceleration [m/s^2], for the
        errors-in-variables compensation and the standstill test. None: estimated online from the
        high-frequency floor of the sprung channel (the same sensors on both channels).
    noise_std_prior : float
        Noise 1-sigma assumed before the online estimate has data [m/s^2] (paper Section IV: 0.54).
    change_window_s : float
        Time constant [s] of the short window used to detect load changes.
    change_rel : float
        Relative mass difference between the windows that can be a load change.
    change_z : float
        ... and the z-score it must also exceed. 5 and 3 checks: with 4 and 2, one corner of 80
        300 s drives at 1.5 m/s took noise in its 10 s window for a change; a 350 kg load change
        is still detected within about 10 s of driving on.
    change_confirm : int
        Consecutive checks (every ``CHECK_S``, 2 s) the change must hold for.
    min_excitation : float
        A block is excited when the unsprung acceleration power exceeds this many times the noise
        power; otherwise it is not accumulated.
    stop_s : float
        Unexcited time [s] after which resuming restarts the short window (a stop).
    warmup_s : float
        After a (re)start of the node filters, samples are not accumulated for this long [s]: the
        nodes start from rest and must forget it.
    score_lags_s : float
        Newey-West lag window [s] of the coloured-residual correction.
    model_floor : float
        Relative 1-sigma added in quadrature to ``mass_std`` for the model's own error: the
        discretization and collocation bias measured on noise-free 300 s drives, about -0.2 % on
        average at 8 m/s with the whitening filter (which weights the band where the model is
        least exact more). 0.002 puts the 8 m/s Monte Carlo in the calibration bands (1 sigma
        59 %, 2 sigma 99.2 %; 0.0015 gave 42 % and 90 % with (7, 4, 4) nodes) and keeps 3.2 m/s
        in them (78 %, 99.3 %).
    converged_rel_std : float
        ``mass_std / mass`` at or below which an estimate counts as converged (the fit's own
        spread: without ``mass_scale_tolerance``).
    mass_scale_tolerance : float
        Relative 1-sigma the model's tolerances put on the mass, added in quadrature to the
        published ``mass_std`` (issue 20): accelerations fix only ``k_s / m``, so a spring rate
        or a gain ratio off by a fraction moves the mass by it. ``for_vehicle`` takes it from
        the profile (``VehicleProfile.mass_scale_tolerance``: about 5 % uncalibrated, the
        calibration's own 1-sigma after ``can-mass calibrate``); 0, the default, is a vehicle
        known exactly (Table I's simulated quarter car).
    min_samples_s : float
        Accumulated sample time [s] before an estimate counts as ready.
    damper_group : int
        Consecutive estimators of a batch that share a damper part (4: a vehicle's corners,
        FL FR RL RR; 2: per axle; 1: none). Their damping information is pooled unless their
        estimates disagree (see :func:`~.confidence.pool_dampers`).
    whitening_ratio : float
        Noise ratio ``r = sigma_u / sigma_s`` of the prewhitening filter (:mod:`.whitening`),
        designed at the prior's centre mass and damping; 0 turns it off. 1 is the textbook
        value for equal sensors; 1.5 measured best at 1.5 m/s (worst of 80 corner-runs at 30 s:
        2.1 % against 3.0 % for 1 and 3.6 % for none, (7, 4, 4) nodes), for a mean bias about
        0.1 point more negative at 8 m/s (docs/ml_design.md).
    crossing_correction : bool
        Correct the steps in which a node's damper changes branch, as the simulator does. It
        removes about a third of the model's bias at high speed (noise-free 300 s, 8 m/s: -0.075 %
        against -0.115 % on average) for about 10 us more per four-corner step, which the
        daemon's budget does not have; off by default.
    """

    damping_range: tuple[float, float] = DEFAULT_VEHICLE.prior.damping
    nodes: tuple[int, int, int] = (6, 4, 4)
    domain_margin: float = 0.08
    input_noise_std: float | None = None
    noise_std_prior: float = 0.54
    change_window_s: float = 10.0
    change_rel: float = 0.04
    change_z: float = 5.0
    change_confirm: int = 3
    min_excitation: float = 2.0
    stop_s: float = 2.0
    warmup_s: float = 3.0
    score_lags_s: float = 3.0
    model_floor: float = 0.002
    converged_rel_std: float = 0.02
    mass_scale_tolerance: float = 0.0
    min_samples_s: float = 5.0
    damper_group: int = 4
    whitening_ratio: float = 1.5
    crossing_correction: bool = False
    _derived: dict[str, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    def to_dict(self) -> dict[str, Any]:
        """The configuration as plain JSON values, without ``mass_scale_tolerance``: it widens
        the published std and changes nothing learnt, so a state saved under another
        tolerance (or before it existed, issue 20) keeps its fingerprint and still fits."""
        out = config_dict(self)
        del out["mass_scale_tolerance"]
        return out

    def __post_init__(self) -> None:
        self.check_corner_model()
        check_range("damping range", self.damping_range)
        if len(self.nodes) != 3 or not all(
            isinstance(n, int) and not isinstance(n, bool) and 2 <= n <= 12 for n in self.nodes
        ):
            raise ConfigError(f"nodes {self.nodes!r} must be three integers in [2, 12]")
        for name in (
            "domain_margin",
            "change_rel",
            "change_z",
            "min_excitation",
            "model_floor",
            "whitening_ratio",
            "mass_scale_tolerance",
        ):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ConfigError(f"{name} {value!r} must be a finite number >= 0")
        for name in (
            "noise_std_prior",
            "change_window_s",
            "stop_s",
            "warmup_s",
            "score_lags_s",
            "converged_rel_std",
            "min_samples_s",
        ):
            check_positive(name.replace("_", " "), getattr(self, name))
        if self.input_noise_std is not None and not (
            math.isfinite(self.input_noise_std) and self.input_noise_std >= 0
        ):
            raise ConfigError(f"input noise std {self.input_noise_std!r} must be >= 0 or None")
        if not (isinstance(self.change_confirm, int) and self.change_confirm >= 1):
            raise ConfigError(f"change confirm {self.change_confirm!r} must be an integer >= 1")
        if not (isinstance(self.damper_group, int) and self.damper_group >= 1):
            raise ConfigError(f"damper group {self.damper_group!r} must be an integer >= 1")
        if round(REFRESH_S / self.sample_time) < 1:
            raise ConfigError(f"sample time {self.sample_time} s exceeds the refresh period")

    @property
    def block(self) -> int:
        """Samples per refresh (20 at 200 Hz)."""
        return max(1, round(REFRESH_S / self.sample_time))

    @property
    def centre_mass(self) -> float:
        """The prior's centre [kg]: ``mu = 1 / m`` midway (the harmonic mean of the range)."""
        lo, hi = self.mass_range
        return 2.0 / (1.0 / lo + 1.0 / hi)

    @property
    def centre_damping(self) -> float:
        """The damping prior's centre [N*s/m]: the geometric mean (``log b`` midway)."""
        lo, hi = self.damping_range
        return math.sqrt(lo * hi)

    @property
    def mass_domain(self) -> tuple[float, float]:
        lo, hi = self.mass_range
        return lo / (1.0 + self.domain_margin), hi * (1.0 + self.domain_margin)

    def bank(self) -> NodeBank:
        """The shared node matrices (built once per configuration)."""
        bank = self._derived.get("bank")
        if bank is None:
            axes = tuple(Axis.gauss(n) for n in self.nodes)
            pmap = ParameterMap.of(self.mass_domain, self.damping_range)
            bank = NodeBank(axes, pmap, self.spring_stiffness, self.sample_time)
            self._derived["bank"] = bank
        return bank


def _twin_noise() -> FloatArray:
    """The fixed unit-variance sequence driving every noise twin (legacy RandomState: frozen)."""
    return np.random.RandomState(20100630).standard_normal(TWIN_NOISE_LENGTH)


#: A sample beyond this [m/s^2] (about 1000 g) is no suspension's: refused, never accumulated.
ABSURD_ACCELERATION = 1.0e4
#: Seconds between the global searches and the load-change checks. 2 s rather than 1 s halves
#: their share of the step cost (bench: ``print_daemon_step``); a load change still takes
#: ``change_confirm`` checks, a few seconds against the 45 s the issue allows.
CHECK_S = 2.0
#: The 4th difference of white noise has 70 times its variance (1 + 16 + 36 + 16 + 1).
_D4_GAIN = 70.0


class PceMlEstimator(BatchEstimator):
    """``count`` independent PCE maximum-likelihood estimators, run as a batch.

    Parameters
    ----------
    config : PceMlConfig
    count : int
        Number of independent estimators (corners, vehicles, Monte Carlo runs).

    Attributes
    ----------
    mass, mass_std : ndarray, shape (count,)
        Sprung-mass estimate and its 1-sigma [kg], refreshed every 0.1 s of sample time.
    damping_ext, damping_cmp : ndarray, shape (count,)
        Damper branches [N*s/m]; :attr:`damping` is their mean, the equivalent linear damping
        (Table I's branches average the paper's b0 = 7 000).
    ready, excited, out_of_prior, verifying : ndarray of bool, shape (count,)
        Validity of each estimate: enough data; the road excites the suspension (False: HOLD,
        nothing is learnt); the mass lies beyond the prior (reported at its edge); after a stop
        (or a restart, or a load change while moving) the estimate is being verified against
        fresh data.
    changes : ndarray of int, shape (count,)
        Load changes detected since the last reset.
    """

    _KIND = "PceMlEstimator"
    _VERSION = 1

    def __init__(self, config: PceMlConfig | None = None, count: int = 1) -> None:
        cfg = config if config is not None else PceMlConfig()
        super().__init__(cfg, count)
        self.config: PceMlConfig = cfg
        self._bank = bank = cfg.bank()
        self._axes = bank.axes
        self._q = bank.size
        self._block = cfg.block
        self._setup_node_layout(bank)
        self._whitener = self._make_whitener() if cfg.whitening_ratio > 0 else None
        self._noise_seq = _twin_noise()
        self._warmup = round(cfg.warmup_s / cfg.sample_time)
        self._check_every = round(CHECK_S / REFRESH_S)
        self._stop_blocks = round(cfg.stop_s / REFRESH_S)
        lo, hi = cfg.mass_range
        self._prior_std = (hi - lo) / math.sqrt(12.0)
        self._centre = np.array([float(bank.pmap.xi_of_mass(cfg.centre_mass)), 0.0, 0.0])
        self._allocate()
        self.reset()

    # ------------------------------------------------------------------ set-up
    def _setup_node_layout(self, bank: NodeBank) -> None:
        """Real nodes and their noise twins side by side, ``(count, 4, 2, Q)``: one pass advances
        both.

        Rows are ``[x, v, input slot A, input slot B]``; the new sample goes into the slot that
        held the older one, and the coefficients of the step that reads the slots the other way
        round are used (two sets), so no input is copied from slot to slot. Both branches' steps
        ``[x, v]_new = P_b [x, v, u_prev, u]`` come from one contraction, then the extension
        result is copied where the node's velocity is positive, a mask that broadcasts over node
        and twin: measured 34 us for four corners against 49 for a sign-weighted sum and 41 for
        a branch select of the eight coefficient arrays.
        """
        rows = bank.step.reshape(2, 2, 4, bank.size)  # branch, state row, [x, v, u_prev, u], node
        both = np.stack([rows, rows], axis=3)  # the twin (axis 3 = 1) steps like its node
        # The output zs''_hat = -mu (k_s x + b v) as two coefficients per node and branch.
        self._out_spring = -bank.mu * bank.ks
        self._out_ext, self._out_cmp = -bank.mu * bank.b_ext, -bank.mu * bank.b_cmp
        swapped = both[:, :, [0, 1, 3, 2]]
        # New input in slot B (row 3): read as is; in slot A (row 2): inputs swapped.
        self._coef = (np.ascontiguousarray(swapped), np.ascontiguousarray(both))

    def _make_whitener(self) -> BlockFilter:
        """The prewhitening filter at the prior's centre (:mod:`.whitening`)."""
        cfg = self.config
        num, den = whitening_filter(
            cfg.centre_mass,
            cfg.centre_damping,
            cfg.spring_stiffness,
            cfg.whitening_ratio,
            cfg.sample_time,
        )
        return BlockFilter.of(num, den, self._block)

    def _allocate(self) -> None:
        """Every work array of the estimators, once (over 50 lines: one line per array)."""
        c, q, b = self.count, self._q, self._block
        self._work = np.zeros((c, 4, 2, q))  # [x, v, slot A, slot B] x [node, twin] x node
        order = 0 if self._whitener is None else self._whitener.order
        self._white = np.zeros((c, order, 2 * q + 1))  # whitening state: nodes, twins, measurement
        self._out_buf = np.zeros((c, b, 2 * q + 1))  # a block's outputs, before whitening
        self._slot = 3  # where the next sample's input goes (the older of the two slots)
        self._ext = np.zeros((c, 1, 1, q), dtype=bool)
        self._both = np.empty((2, c, 2, 2, q))
        # step() puts the samples here (the base class's input arrays, as views): one check
        # and one buffer write cover both.
        self._inputs = np.zeros((2, c))
        self._zu_in, self._zs_in = self._inputs[0], self._inputs[1]
        self._fresh = np.ones(c, dtype=bool)
        self._any_fresh = True
        self._k = 0  # samples since construction: indexes the twins' noise sequence
        self._warm = np.zeros(c, dtype=np.int64)
        self._any_warm = False
        self._buf_state = np.zeros((c, b, 2, 2, q))
        self._buf_in = np.zeros((2, c, b))  # zu'', zs''
        self._buf = {name: np.ones((c, b)) for name in ("gate", "weight")}
        self._gated = False  # some gate or weight of the current block is not 1
        self._pos = 0
        self._blocks = 0
        self._allocate_noise_floor()
        cfg = self.config
        self._windows = Windows(
            c,
            q,
            lags=max(1, round(cfg.score_lags_s / REFRESH_S)),
            window_blocks=round(cfg.change_window_s / REFRESH_S),
            snap_every=self._check_every,
        )
        self._long_fit = self._centre_fit(self._windows.long)
        self._long_judged = self._judge(self._long_fit, self._windows.long)
        self._long_xi = self._long_fit.xi.copy()  # the estimate, refreshed every block
        self._short_sums = Sums.zeros(c, q)
        self._short_fit = self._centre_fit(self._short_sums)
        self._short_judged = self._judge(self._short_fit, self._short_sums)
        self._pooled_shift = np.zeros(c)
        self._pooled_std = np.full(c, -1.0)  # std ratio of the pooling; < 0: not pooled yet
        self._excitation = np.zeros(c)
        self._still = np.zeros(c, dtype=np.int64)
        self._confirm = np.zeros(c, dtype=np.int64)
        self._mass = np.zeros(c)
        self._mass_std = np.zeros(c)
        self._published = 0  # counts the refreshes of the reported values
        self.damping_ext = np.zeros(c)
        self.damping_cmp = np.zeros(c)
        self.changes = np.zeros(c, dtype=np.int64)
        self._k_reset = np.zeros(c, dtype=np.int64)
        self.ready = np.zeros(c, dtype=bool)
        self.excited = np.zeros(c, dtype=bool)
        self.out_of_prior = np.zeros(c, dtype=bool)
        self.verifying = np.zeros(c, dtype=bool)

    def _allocate_noise_floor(self) -> None:
        """The sensor-noise estimate's arrays (:meth:`_update_noise`): the last 4 samples of
        ``zs''`` and their gates (a difference spans blocks), the sums of squared differences."""
        c = self.count
        self._z_tail = np.zeros((c, 4))
        self._gate_tail = np.ones((c, 4))
        self._tail_gated = False  # some gate of the tail is 0
        self._tail_n = np.zeros(c, dtype=np.int64)
        self._d4_sum = np.zeros(c)
        self._d4_n = np.zeros(c)

    def _centre_fit(self, sums: Sums) -> Fit:
        centre = np.tile(self._centre, (self.count, 1))
        return evaluate(self._axes, sums, np.zeros(self.count), centre)

    def _judge(self, fit: Fit, sums: Sums) -> Judged:
        cfg = self.config
        return judge(
            fit,
            sums,
            self._bank.pmap,
            min_samples=cfg.min_samples_s / cfg.sample_time,
            model_floor=cfg.model_floor,
            prior_std=self._prior_std,
        )

    # ------------------------------------------------------------------ estimates
    @property
    def mass(self) -> FloatArray:
        """Sprung-mass estimate [kg], inside the prior, shape (count,)."""
        return self._mass

    @property
    def mass_std(self) -> FloatArray:
        """1-sigma of :attr:`mass` [kg], shape (count,): the fit's and the model's tolerance
        (``mass_scale_tolerance``), added as variances."""
        tolerance = self.config.mass_scale_tolerance
        if tolerance == 0.0:
            return self._mass_std
        return np.asarray(np.hypot(self._mass_std, tolerance * self._mass))

    @property
    def damping(self) -> FloatArray:
        """Equivalent linear damping [N*s/m]: the mean of the two branches."""
        return np.asarray(0.5 * (self.damping_ext + self.damping_cmp))

    @property
    def converged(self) -> BoolArray:
        """Ready, inside the prior, not being verified, ``mass_std / mass <= converged_rel_std``."""
        rel = self._mass_std <= self.config.converged_rel_std * self._mass
        return np.asarray(self.ready & ~self.out_of_prior & ~self.verifying & rel)

    @property
    def samples(self) -> np.ndarray:
        """Samples taken since each estimator's last reset, shape (count,)."""
        return np.asarray(self._k - self._k_reset)

    @property
    def noise_std(self) -> FloatArray:
        """The sensor noise 1-sigma in use [m/s^2] (configured, or estimated online)."""
        return np.sqrt(self._noise_var())

    # ------------------------------------------------------------------ state
    def reset(self, mask: ArrayLike | None = None) -> None:
        """Return all estimators, or those where ``mask`` is true, to the prior."""
        sel = as_mask(mask, self.count)
        self._flush()
        self.restart_filter(sel)
        self._windows.restart(sel)
        self._short_sums.clear(sel)
        for fit in (self._long_fit, self._short_fit):
            _put_fit(fit, self._centre_fit(self._short_sums), sel)
        self._long_xi[sel] = self._long_fit.xi[sel]
        self._long_judged = _merge_judged(
            self._long_judged, self._judge(self._long_fit, self._windows.long), sel
        )
        self._short_judged = _merge_judged(
            self._short_judged, self._judge(self._short_fit, self._short_sums), sel
        )
        self._pooled_std[sel] = -1.0
        for arr in (self._tail_n, self._still, self._confirm, self.changes):
            arr[sel] = 0
        self._k_reset[sel] = self._k
        for sums in (self._d4_sum, self._d4_n, self._excitation):
            sums[sel] = 0.0
        for flag in (self.excited, self.verifying):
            flag[sel] = False
        self._publish(sel)

    def restart_filter(self, mask: ArrayLike | None = None) -> None:
        """Restart the node filters (from rest, at the next sample) but keep what was learnt.

        For a stream that resumes after a gap too long to bridge; the next ``warmup_s`` of samples
        are not accumulated while the nodes forget their start from rest.
        """
        sel = as_mask(mask, self.count)
        self._work[sel, :2] = 0.0
        self._white[sel] = 0.0
        self._fresh[sel] = True
        self._any_fresh = bool(self._fresh.any())
        self._warm[sel] = self._warmup
        self._any_warm = bool(self._warm.any())

    # ------------------------------------------------------------------ samples
    def _step(self, zu: FloatArray, zs: FloatArray, gate: BoolArray | None) -> None:
        pos, work, slot = self._pos, self._work, self._slot
        if zu is self._zu_in:  # from step(): both inputs in one array
            power = float(np.vdot(self._inputs, self._inputs))
            self._buf_in[:, :, pos] = self._inputs
        else:
            power = float(zu @ zu + zs @ zs)
            self._buf_in[0, :, pos] = zu
            self._buf_in[1, :, pos] = zs
        if not power < ABSURD_ACCELERATION**2:
            self._refuse()
        work[:, slot, 0] = zu[:, None]
        work[:, slot, 1] = self._noise_seq[self._k % TWIN_NOISE_LENGTH]
        if self._any_fresh:
            # A (re)started node holds its first input over the step before it.
            fresh = self._fresh
            work[fresh, 5 - slot] = work[fresh, slot]
            fresh[:] = False
            self._any_fresh = False
        self._advance_nodes(self._coef[slot - 2])
        self._slot = 5 - slot
        self._buf_state[:, pos] = work[:, :2]
        buf = self._buf
        # Gates and weights are 1 unless told otherwise (the buffers are refilled with ones
        # after a block that used them): two writes less per sample in the common case.
        if gate is not None:
            buf["gate"][:, pos] = gate
            buf["weight"][:, pos] = gate
            self._gated = True
        if self._any_warm:
            buf["weight"][:, pos] *= self._warm <= 0
            np.subtract(self._warm, 1, out=self._warm, where=self._warm > 0)
            self._any_warm = bool(self._warm.any())
            self._gated = True
        self._pos = pos + 1
        self._k += 1
        if self._pos == self._block:
            self._end_block()

    def _advance_nodes(self, coef: FloatArray) -> None:
        """One exact per-branch step of every node and its twin (paper Eq. 2, per damper branch).

        The branch of a step is the sign of the node's suspension velocity at its start; the twin
        follows its node's branch, so it measures the noise gain along the node's own switching.
        A step in which a node's velocity changes sign is corrected as the simulator does
        (can_mass/sim/model.py), if configured: the crossing is placed by linear interpolation
        and the other branch's impulse after it is added.
        """
        work, ext, both = self._work, self._ext, self._both
        np.greater(work[:, 1, 0], 0.0, out=ext[:, 0, 0])
        if self.config.crossing_correction:
            v0 = work[:, 1, 0].copy()
        np.einsum("bjkhq,ckhq->bcjhq", coef, work, out=both)
        np.copyto(work[:, :2], both[1])
        np.copyto(work[:, :2], both[0], where=ext)
        if self.config.crossing_correction:
            self._correct_crossings(v0, ext[:, 0, 0])

    def _correct_crossings(self, v0: FloatArray, ext: BoolArray) -> None:
        work, bank = self._work, self._bank
        v1 = work[:, 1, 0]
        crossed = (v1 > 0.0) != ext
        if not crossed.any():
            return
        rows, cols = np.nonzero(crossed)
        before, after = v0[rows, cols], v1[rows, cols]
        rest = after / (after - before) * self.config.sample_time  # time after the crossing
        jump = bank.b_cmp[cols] - bank.b_ext[cols]
        jump = np.where(ext[rows, cols], jump, -jump)
        dv = -bank.mu[cols] * jump * after * rest * 0.5
        work[rows, 1, 0, cols] += dv
        work[rows, 0, 0, cols] += dv * rest / 3.0

    def _outputs(
        self, states: FloatArray, z: FloatArray, gate: FloatArray | None
    ) -> tuple[FloatArray, ...]:
        """Model outputs ``zs''_hat = -mu (k_s x + F(v))`` of the nodes and twins, (count, B, Q),
        from the buffered states (count, B, 2, 2, Q) (a twin takes its node's branch), and the
        measurement ``z`` (count, B); all three prewhitened if configured.

        A gated sample (``gate`` 0: not learnt from, e.g. a bridged gap whose ``zs''`` was not
        measured and came as 0) enters the filter as the model's own output at the current
        estimate, so that the filter's memory carries nothing of what was passed for it into
        the samples after it.
        """
        x, v = states[:, :, 0], states[:, :, 1]
        damping = np.where(v[:, :, :1] > 0.0, self._out_ext, self._out_cmp)
        if self._whitener is None:
            y = self._out_spring * x + damping * v
            return y[:, :, 0], y[:, :, 1], z
        c, n, _, q = x.shape
        # Nodes, twins and the measurement side by side, written in place: one filter pass.
        both = self._out_buf[:, :n]
        y = both[:, :, : 2 * q].reshape(c, n, 2, q)
        np.multiply(x, self._out_spring, out=y)
        y += damping * v
        if gate is not None and not gate.all():
            predicted = np.matmul(y[:, :, 0], self._long_fit.basis[:, :, None])[:, :, 0]
            z = np.where(gate > 0.0, z, predicted)
        both[:, :, 2 * q] = z
        white = self._whitener.apply(both, self._white)
        return white[:, :, :q], white[:, :, q : 2 * q], white[:, :, 2 * q]

    def _estimates_version(self) -> int:
        return self._published

    def _snapshot(self) -> FloatArray:
        return np.stack(
            (self._mass, self.damping, self.mass_std, self.damping_ext, self.damping_cmp)
        )

    def _estimates(self, history: FloatArray) -> EstimateRun:
        mass, damping, std, ext, cmp_ = (history[:, i] for i in range(5))
        return EstimateRun(
            mass=mass, damping=damping, mass_std=std, damping_ext=ext, damping_cmp=cmp_
        )

    # ------------------------------------------------------------------ blocks
    def _flush(self) -> None:
        """Process a partial block now (before a reset changes what the buffer means)."""
        if self._pos:
            self._end_block()

    def _end_block(self) -> None:
        """Fold a block into the windows, refresh the estimates (every 0.1 s of sample time)."""
        n, buf = self._pos, self._buf
        z_raw, gate = self._buf_in[1, :, :n], buf["gate"][:, :n]
        y, y_twin, z = self._outputs(self._buf_state[:, :n], z_raw, gate if self._gated else None)
        self._update_noise(z_raw, gate)
        noise_var = self._noise_var()
        excited = self._update_excitation(self._buf_in[0, :, :n], noise_var)
        weight = buf["weight"][:, :n] * excited[:, None]
        twin = np.matmul(weight[:, None, :], y_twin * y_twin)[:, 0]
        self._after_stop(excited)
        scores = _scores(y, z, weight, twin, (self._long_fit, self._short_fit), noise_var)
        self._windows.add_block(y, z, weight, twin, scores, self._blocks + 1)
        learnt = weight.sum(axis=1) > 0
        self._pos = 0
        self._blocks += 1
        if self._gated:
            buf["gate"][:] = 1.0
            buf["weight"][:] = 1.0
            self._gated = False
        self._refresh(noise_var, learnt)

    def _update_noise(self, z: FloatArray, gate: FloatArray) -> None:
        """Accumulate the fourth difference of ``zs''``: its variance is 70 sigma^2 for white noise.

        Above ~60 Hz the body passes under 2 % of the road's power (measured on the simulator at
        1.5-8 m/s), so the sprung channel's high-frequency floor is its sensor noise.
        """
        full = np.concatenate((self._z_tail, z), axis=1)
        d4 = np.diff(full, n=4, axis=1)
        if gate.all() and not self._tail_gated and self._tail_n.min() >= 4:
            self._d4_sum += np.einsum("cb,cb->c", d4, d4)
            self._d4_n += z.shape[1]
        else:
            # A gated sample (not measured) is in no difference, also from the next block.
            gates = np.concatenate((self._gate_tail, gate), axis=1)
            window = np.lib.stride_tricks.sliding_window_view(gates, 5, axis=1)
            valid = window.prod(axis=2)
            valid *= np.arange(z.shape[1])[None, :] + self._tail_n[:, None] >= 4
            self._d4_sum += np.einsum("cb,cb->c", valid, d4 * d4)
            self._d4_n += valid.sum(axis=1)
            self._gate_tail = gates[:, -4:].copy()
            self._tail_gated = not self._gate_tail.all()
        self._z_tail = full[:, -4:]
        self._tail_n += z.shape[1]

    def _noise_var(self) -> FloatArray:
        cfg = self.config
        if cfg.input_noise_std is not None:
            return np.full(self.count, cfg.input_noise_std**2)
        prior_n = 1.0 / cfg.sample_time  # one second's worth of the prior
        est = self._d4_sum / _D4_GAIN
        return np.asarray((prior_n * cfg.noise_std_prior**2 + est) / (prior_n + self._d4_n))

    def _update_excitation(self, u: FloatArray, noise_var: FloatArray) -> BoolArray:
        """Smoothed power of ``zu''`` (0.5 s) against the noise power: is the road exciting?

        Every sample counts, learnt from or not: a held or re-settling corner still moves.
        """
        power = np.einsum("cb,cb->c", u, u) / u.shape[1]
        self._excitation += min(1.0, REFRESH_S / 0.5) * (power - self._excitation)
        self.excited = self._excitation > self.config.min_excitation * noise_var
        return self.excited

    def _after_stop(self, excited: BoolArray) -> None:
        """Driving on after a stop: the short window starts afresh (cargo is loaded at stops),
        and the estimate is verified against it."""
        resumed = excited & (self._still >= self._stop_blocks)
        self._still = np.where(excited, 0, self._still + 1)
        if resumed.any():
            self._windows.resume(resumed)
            _put_fit(self._short_fit, self._long_fit, resumed)
            self.verifying |= resumed & self.ready
            self._confirm[resumed] = 0

    # ------------------------------------------------------------------ refresh
    def _refresh(self, noise_var: FloatArray, learnt: BoolArray) -> None:
        """The estimate every block; the global search of both windows and the change test
        every ``CHECK_S`` (2 s). An estimator that learnt nothing in the block keeps its estimate.

        At every check the long window's fit (the anchor) is evaluated in full and judged; in
        between, the estimate is the anchored Newton step of :func:`~.likelihood.anchored_newton`.
        """
        axes, nodes, long = self._axes, self._bank.xi, self._windows.long
        if self._blocks % self._check_every == 0:
            # The anchored steps keep the estimate at the minimum: no warm iteration needed.
            fit = global_minimum(axes, long, noise_var, nodes, self._long_xi, iterations=0)
            self._long_fit = _merged_fit(self._long_fit, fit, learnt)
            self._long_judged = self._judge(self._long_fit, long)
            # The short window changes even without new data (its start moves on), so its fit is
            # always refreshed.
            self._short_sums = self._windows.short()
            self._short_fit = global_minimum(
                axes, self._short_sums, noise_var, nodes, self._short_fit.xi
            )
            self._short_judged = self._judge(self._short_fit, self._short_sums)
            self._detect_change()
            xi = self._long_fit.xi
            pool = True
        else:
            xi = anchored_newton(long, noise_var, self._long_fit, self._long_judged.hess_inv)
            pool = False
        self._long_xi = np.where(learnt[:, None], xi, self._long_xi)
        # What an estimator that learnt nothing reports stays as it was (HOLD, bridged gaps),
        # even where its neighbours' damping information moved on.
        self._publish(learnt, pool=pool)

    def _detect_change(self) -> None:
        """Compare the short window with the long one; on a load change, the long window takes the
        short one's data (a change at a stop: the short window began at the resume) or restarts
        (a change while moving)."""
        cfg, long, short = self.config, self._long_judged, self._short_judged
        diff = np.abs(short.mass - long.mass)
        z = diff / np.sqrt(long.std**2 + short.std**2)
        # No decision while parked: a window that is not being filled brings no new evidence.
        evidence = short.ready & self.excited
        candidate = evidence & (diff > cfg.change_rel * long.mass) & (z > cfg.change_z)
        self._confirm = np.where(candidate, self._confirm + 1, 0)
        fire = self._confirm >= cfg.change_confirm
        if fire.any():
            at_stop = self._windows.since_resume(fire)
            self._windows.take_short(at_stop)
            _put_fit(self._long_fit, self._short_fit, at_stop)
            self._windows.restart(fire & ~at_stop)
            self.changes[fire] += 1
            self._confirm[fire] = 0
            self._long_judged = self._judge(self._long_fit, self._windows.long)
        # Verification (after a stop, a restart or a change) ends when both windows are ready and
        # agree.
        settled = short.ready & ~candidate & self._long_judged.ready
        self.verifying = (self.verifying | fire) & ~(settled & ~fire)

    def _publish(self, sel: BoolArray, pool: bool = True) -> None:
        """The reported values. Damper pooling is recomputed at every check (``pool``); in between,
        its last shift and std ratio are applied to the refreshed estimate."""
        cfg, pmap = self.config, self._bank.pmap
        xi, judged = self._long_xi, self._long_judged
        if pool or (self._pooled_std < 0).any():
            pooled_mass, pooled_std = pool_dampers(
                xi,
                judged,
                cfg.damper_group,
                pmap,
                model_floor=cfg.model_floor,
                prior_std=self._prior_std,
            )
            self._pooled_shift = pooled_mass - judged.mass
            self._pooled_std = pooled_std / judged.std
        # The mass at the refreshed estimate; its 1-sigma is the last full judgement's.
        raw = pmap.mass(xi[:, 0]) + self._pooled_shift
        std = np.minimum(judged.std * self._pooled_std, self._prior_std)
        lo, hi = cfg.mass_range
        edge = np.abs(xi[:, 0]) >= 0.999
        beyond = (raw < lo - 2.0 * std) | (raw > hi + 2.0 * std) | edge
        self._published += 1
        # copyto with a mask, not boolean indexing: half the cost, every 0.1 s.
        np.copyto(self._mass, np.clip(raw, lo, hi), where=sel)
        np.copyto(self._mass_std, std, where=sel)
        np.copyto(self.ready, judged.ready, where=sel)
        np.copyto(self.out_of_prior, beyond & judged.ready, where=sel)
        dampers = pmap.damping(xi[:, 1:])
        np.copyto(self.damping_ext, dampers[:, 0], where=sel)
        np.copyto(self.damping_cmp, dampers[:, 1], where=sel)

    # ------------------------------------------------------------------ persistence
    def state_dict(self) -> dict[str, Any]:
        """What was learnt: the long window's estimate, its curvature and score variance, the
        accumulated sample count, the noise statistics and the change count (JSON-friendly).

        Not the node filters, the short window or the block buffer: a loaded estimator carries the
        learnt curvature as a quadratic prior (:class:`~.likelihood.Sums`), restarts its filters,
        and verifies the estimate against fresh data as after a stop (the load may have changed
        while it was down). Samples of a block not yet complete (under 0.1 s) are not in it: saving
        must not change what the estimator does next.
        """
        long = self._windows.long
        return {
            **self._state_header(),
            "xi": self._long_xi.tolist(),
            "hessian": self._long_fit.hess.tolist(),
            "score_var": long.score_var.tolist(),
            "samples": long.n.tolist(),
            "noise_sum": self._d4_sum.tolist(),
            "noise_count": self._d4_n.tolist(),
            "changes": self.changes.tolist(),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Resume from :meth:`state_dict`; StateFileError (naming field, value and bound) if it
        does not fit, and then nothing changes."""
        self._check_state_header(state)
        c = self.count
        xi = state_field(state, "xi", (c, 3), float, (-1.0, 1.0))
        hess = state_field(state, "hessian", (c, 3, 3), float, (-1e15, 1e15))
        score_var = state_field(state, "score_var", (c, 3, 3), float, (-1e15, 1e15))
        samples = state_field(state, "samples", (c,), float, (0.0, 1e13))
        noise_sum = state_field(state, "noise_sum", (c,), float, (0.0, 1e15))
        noise_count = state_field(state, "noise_count", (c,), float, (0.0, 1e13))
        changes = state_field(state, "changes", (c,), int, (0, 10**9))
        # A corner that has learnt nothing yet (no samples and a zero curvature: a fresh
        # daemon saved at once, a dead sensor) carries no prior; every other curvature must be
        # positive definite (issue 11: a fresh state was set aside at the next start).
        learnt = (samples > 0) | hess.any(axis=(1, 2))
        for name, matrix in (("hessian", hess[learnt]), ("score_var", score_var)):
            if not np.allclose(matrix, matrix.transpose(0, 2, 1)):
                raise StateFileError(f"state field {name!r} is not symmetric")
            if matrix.size and (
                np.linalg.eigvalsh(matrix).min() < (0.0 if name == "score_var" else 1e-300)
            ):
                raise StateFileError(f"state field {name!r} is not positive definite")
        self.reset()
        everyone = np.ones(c, dtype=bool)
        long = self._windows.long
        long.add_prior(xi, hess, learnt)
        long.score_var[:] = score_var
        long.n[:] = samples
        self._long_fit = evaluate(self._axes, long, self._noise_var(), xi)
        self._long_judged = self._judge(self._long_fit, long)
        self._long_xi = xi.copy()
        self._d4_sum[:], self._d4_n[:] = noise_sum, noise_count
        self.changes[:] = changes
        # As after a stop: the next excited data restart the short window and verify.
        self._still[:] = self._stop_blocks
        self._publish(everyone)
        self.verifying[:] = self.ready


def _merged_fit(old: Fit, new: Fit, take: BoolArray) -> Fit:
    """``new`` where ``take``, else ``old`` (an estimator without new data keeps its fit)."""
    if take.all():
        return new
    _put_fit(new, old, ~take)
    return new


def _put_fit(target: Fit, source: Fit, sel: BoolArray) -> None:
    for name in ("xi", "value", "grad", "hess", "basis", "basis_grad"):
        getattr(target, name)[sel] = getattr(source, name)[sel]


def _merge_judged(base: Judged, other: Judged, sel: BoolArray) -> Judged:
    """``other`` where ``sel``, else ``base``."""
    return Judged(
        mass=np.where(sel, other.mass, base.mass),
        std=np.where(sel, other.std, base.std),
        ready=np.where(sel, other.ready, base.ready),
        cov=np.where(sel[:, None, None], other.cov, base.cov),
        hess_inv=np.where(sel[:, None, None], other.hess_inv, base.hess_inv),
    )


def _scores(
    y: FloatArray,
    z: FloatArray,
    weight: FloatArray,
    twin: FloatArray,
    fits: tuple[Fit, Fit],
    noise_var: FloatArray,
) -> FloatArray:
    """``dJ_block / dxi`` at each window's current estimate, (2, count, 3): the block's scores."""
    basis = np.stack([np.concatenate((f.basis[:, None], f.basis_grad), axis=1) for f in fits])
    # Batched matrix products rather than einsum: 13 against 31 us per four-corner block.
    model = np.matmul(y, basis.transpose(0, 1, 3, 2))  # (2, count, B, 4): output, sensitivities
    resid = weight * (z - model[..., 0])
    data = -2.0 * np.matmul(resid[..., None, :], model[..., 1:])[..., 0, :]
    eiv = np.matmul(basis[:, :, 1:], twin[..., None])[..., 0]
    return np.asarray(data - noise_var[:, None] * eiv)
