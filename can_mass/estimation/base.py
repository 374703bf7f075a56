"""What every batched estimator shares: the protocol, one ``step``/``run`` loop, checks.

Every estimator in this package runs ``count`` independent estimators side by side as
arrays of shape ``(count,)``: corners, vehicles or Monte Carlo runs are the same code.

The protocol
------------
:class:`Estimator` is what callers (the pipeline, the benchmark, the paper reproduction)
may rely on:

* ``step(zu_dd, zs_dd, adapt=None)`` takes one sample for each estimator; ``run(zu_dd,
  zs_dd)`` takes a record ``(T,)`` or ``(T, count)`` and returns an :class:`EstimateRun`.
  Both give identical numbers: ``run`` is the same per-sample step in a loop.
* ``adapt`` (bool per estimator): where false the estimator *propagates* its filter with
  the sample but does not *learn* from it (HOLD, or a bridged gap whose ``zs_dd`` was not
  measured). What "the filter" is depends on the method; each module documents it.
* ``reset(mask)`` returns estimators to their prior; ``restart_filter(mask)`` restarts the
  filter (for a stream that resumes after a gap too long to bridge) and keeps what was
  learned.
* ``mass``, ``damping``, ``mass_std``, ``converged``: the current estimates, ``(count,)``.
* ``state_dict()`` / ``load_state_dict(state)``: what was learned (JSON-friendly), not
  the filter's transient state; a loaded estimator restarts its filter.

Bad input never changes an estimator: a sample of the wrong shape, NaN or inf raises
:class:`~can_mass.errors.InputError` before any state is touched.

Writing an estimator
--------------------
Subclass :class:`BatchEstimator` and write the per-sample ``_step`` and the record of one
sample, ``_snapshot`` / ``_estimates``; ``step`` and ``run`` are inherited. See the
docstrings of those three methods for the contract.
"""

from __future__ import annotations

import hashlib
import json
import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import asdict, dataclass, replace
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from can_mass.errors import ConfigError, InputError, StateFileError
from can_mass.vehicles import VehicleProfile

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class EstimateRun:
    """Estimates after each sample of an offline run.

    Attributes
    ----------
    mass : ndarray, shape (T, count)
        Sprung-mass estimate [kg] after each sample.
    damping : ndarray, shape (T, count)
        Suspension damping estimate [N*s/m] after each sample (for a model with two damper
        branches: the equivalent linear damping).
    mass_std : ndarray, shape (T, count)
        1-sigma uncertainty of ``mass`` [kg] after each sample.
    damping_ext, damping_cmp : ndarray, shape (T, count), or None
        Extension and compression damping [N*s/m] of an estimator with two damper
        branches; None for a single linear damper (PCE, RLS, EKF).
    """

    mass: FloatArray
    damping: FloatArray
    mass_std: FloatArray
    damping_ext: FloatArray | None = None
    damping_cmp: FloatArray | None = None


@runtime_checkable
class Estimator(Protocol):
    """``count`` independent sprung-mass estimators run as one batch (see the module doc)."""

    @property
    def count(self) -> int:
        """Number of independent estimators in the batch."""
        ...

    @property
    def mass(self) -> FloatArray:
        """Current sprung-mass estimate [kg], shape (count,)."""
        ...

    @property
    def damping(self) -> FloatArray:
        """Current (equivalent linear) damping estimate [N*s/m], shape (count,)."""
        ...

    @property
    def mass_std(self) -> FloatArray:
        """1-sigma uncertainty of ``mass`` [kg], shape (count,)."""
        ...

    @property
    def converged(self) -> BoolArray:
        """True where the estimate is trusted (``mass_std / mass`` small), shape (count,)."""
        ...

    def step(self, zu_dd: ArrayLike, zs_dd: ArrayLike, adapt: ArrayLike | None = None) -> None:
        """One sample [m/s^2] for each estimator, shape (count,) (scalar if count == 1)."""
        ...

    def run(self, zu_dd: ArrayLike, zs_dd: ArrayLike) -> EstimateRun:
        """A whole record [m/s^2], shape (T,) or (T, count); identical to ``step`` per row."""
        ...

    def reset(self, mask: ArrayLike | None = None) -> None:
        """Back to the prior, all estimators or those where ``mask`` (bool, (count,)) is set."""
        ...

    def restart_filter(self, mask: ArrayLike | None = None) -> None:
        """Restart the filter but keep what was learned (after a long gap)."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """What was learned, JSON-friendly."""
        ...

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Resume from :meth:`state_dict` with a fresh filter; StateFileError if it does not fit."""
        ...


class BatchEstimator(ABC):
    """The shared half of every estimator: input checks and the one ``step``/``run`` loop.

    Parameters
    ----------
    config : EstimatorConfig
        The estimator's (validated) configuration; its ``converged_rel_std`` is the
        ``mass_std / mass`` at or below which :attr:`converged` is true.
    count : int
        Number of independent estimators, >= 1.

    Notes
    -----
    A subclass writes:

    * ``_step(zu, zs, gate)``: one sample. ``zu`` and ``zs`` are float arrays ``(count,)``
      of the right shape (from ``step``: the arrays ``_zu_in``, ``_zs_in``; from ``run``:
      rows of the record); ``gate`` is None (learn everywhere) or a bool array ``(count,)``
      (learn only where true, propagate everywhere). The samples are finite. If an update
      would not be (absurd inputs, gains or ranges), ``_step`` calls :meth:`_refuse`
      before it has changed any state.
    * ``_snapshot()``: the quantities to record after each sample of ``run``, one float
      array ``(k, count)`` (a view is fine: it is copied at once).
    * ``_estimates(history)``: turn the recorded ``(T, k, count)`` into an
      :class:`EstimateRun`.
    * the properties, ``reset``, ``restart_filter``, ``state_dict``, ``load_state_dict``;
      a saved state starts with :meth:`_state_header` (``_KIND``, ``_VERSION``) and is
      checked with :meth:`_check_state_header` and :func:`state_field`.
    """

    #: ``kind`` and format ``version`` written into, and required of, a saved state.
    _KIND: ClassVar[str]
    _VERSION: ClassVar[int]

    def __init__(self, config: EstimatorConfig, count: int) -> None:
        self.config = config
        self._count = check_count(count)
        self._converged_rel_std = float(config.converged_rel_std)
        # Where step() copies the incoming samples, (count,) each. A subclass may point
        # them into its own arrays (the PCE does, to save two copies per sample).
        self._zu_in: FloatArray = np.empty(self._count)
        self._zs_in: FloatArray = np.empty(self._count)

    @property
    def count(self) -> int:
        """Number of independent estimators in the batch."""
        return self._count

    @property
    @abstractmethod
    def mass(self) -> FloatArray:
        """Current sprung-mass estimate [kg], shape (count,)."""

    @property
    @abstractmethod
    def damping(self) -> FloatArray:
        """Current damping estimate [N*s/m], shape (count,)."""

    @property
    @abstractmethod
    def mass_std(self) -> FloatArray:
        """1-sigma uncertainty of ``mass`` [kg], shape (count,)."""

    @property
    def converged(self) -> BoolArray:
        """True where ``mass_std / mass <= converged_rel_std``, shape (count,)."""
        out: BoolArray = self.mass_std <= self._converged_rel_std * self.mass
        return out

    # ------------------------------------------------------------------ the shared loop
    def step(self, zu_dd: ArrayLike, zs_dd: ArrayLike, adapt: ArrayLike | None = None) -> None:
        """Process one sample for each estimator.

        Parameters
        ----------
        zu_dd, zs_dd : array_like, shape (count,) (a scalar when count == 1)
            Measured unsprung and sprung vertical acceleration [m/s^2] at this sample.
        adapt : array_like of bool, shape (count,), optional
            Where false, the filter is propagated with the sample but nothing is learnt
            from it (HOLD, or a bridged gap whose ``zs_dd`` is not measured: pass 0.0).

        Raises
        ------
        InputError
            A sample of the wrong shape, NaN or inf, or an ``adapt`` that is not a bool
            array ``(count,)``; the estimators are then unchanged.
        """
        zu, zs = self._zu_in, self._zs_in
        checked = self._put_sample(zu, zu_dd, "zu_dd") & self._put_sample(zs, zs_dd, "zs_dd")
        # Arrays are checked by one sum in Python floats instead of two isfinite: NaN and
        # inf reach it, without numpy's warnings (a sum that merely overflows costs only
        # the full check).
        if not checked and not math.isfinite(sum(zu.tolist()) + sum(zs.tolist())):
            require_finite(zu, "zu_dd")
            require_finite(zs, "zs_dd")
        gate = None if adapt is None else as_mask(adapt, self._count, "adapt mask")
        self._step(zu, zs, gate)

    def run(self, zu_dd: ArrayLike, zs_dd: ArrayLike) -> EstimateRun:
        """Process a whole record, continuing from the current state.

        Parameters
        ----------
        zu_dd, zs_dd : array_like, shape (T,) or (T, count)
            Measured accelerations [m/s^2]; a 1-D record drives every estimator.

        Returns
        -------
        EstimateRun
            The estimates after each sample, each (T, count); identical to calling
            :meth:`step` on each row.
        """
        zu, zs = as_series_pair(zu_dd, zs_dd, self._count)
        current = self._snapshot()
        history = np.empty((zu.shape[0], *current.shape))
        version = self._estimates_version()
        for k in range(zu.shape[0]):
            self._step(zu[k], zs[k], None)
            now = self._estimates_version()
            if now is None or now != version:
                current, version = self._snapshot(), now
            history[k] = current
        return self._estimates(history)

    def _estimates_version(self) -> int | None:
        """A number that changes whenever the recorded estimates may have changed, so that
        ``run`` takes a snapshot only then (PCE-ML refreshes every 0.1 s: its snapshot per
        sample was 15 % of a replay, ``python -m cProfile -m can_mass replay``); None: they may
        change at every sample."""
        return None

    def _put_sample(self, out: FloatArray, values: ArrayLike, name: str) -> bool:
        """Copy ``values`` into ``out`` (count,), checked for shape; True if also for NaN/inf.

        Floats, lists of ``count`` floats and float arrays ``(count,)`` take a fast path (a
        whole PCE step costs about 15 us, a general conversion and check 3 us more); an
        array's finiteness is left to the caller (False), anything else goes through
        :func:`as_sample`.
        """
        kind = type(values)
        if kind is float and self._count == 1:
            if not math.isfinite(values):  # type: ignore[arg-type]
                raise InputError(f"{name} sample {values!r} is not finite")
            out[0] = values
            return True
        if kind is list and len(values) == self._count:  # type: ignore[arg-type]
            try:
                finite = all(map(math.isfinite, values))  # type: ignore[arg-type]
            except TypeError:  # not all numbers: the general path says what is wrong
                finite = True
                values = as_sample(values, self._count, name)
            if not finite:
                require_finite(np.asarray(values, dtype=np.float64), name)
            out[:] = values
            return True
        if kind is np.ndarray and values.shape == out.shape:  # type: ignore[union-attr]
            try:
                out[:] = values
            except (TypeError, ValueError) as err:
                raise InputError(f"{name} {values!r} is not a sample of numbers") from err
            return False
        out[:] = as_sample(values, self._count, name)
        return True

    def _refuse(self) -> None:
        """Raise the InputError for an update that would not be finite.

        Only absurd inputs, gains or ranges get there; the caller has changed nothing.
        """
        raise InputError("estimator update is not finite: an input is beyond any physical range")

    def _state_header(self) -> dict[str, Any]:
        """The identity of a saved state: kind, version, configuration, count."""
        return {
            "kind": self._KIND,
            "version": self._VERSION,
            "fingerprint": self.config.fingerprint(),
            "config": self.config.to_dict(),
            "count": self._count,
        }

    def _check_state_header(self, state: Mapping[str, Any]) -> None:
        """StateFileError unless ``state`` is one of this kind, version, config and count."""
        check_state_header(state, self._KIND, self._VERSION, self.config.fingerprint(), self._count)

    @abstractmethod
    def _step(self, zu: FloatArray, zs: FloatArray, gate: BoolArray | None) -> None:
        """Advance every estimator by one sample (see the class notes)."""

    @abstractmethod
    def _snapshot(self) -> FloatArray:
        """What ``run`` records after each sample, shape (k, count)."""

    @abstractmethod
    def _estimates(self, history: FloatArray) -> EstimateRun:
        """The :class:`EstimateRun` of the recorded snapshots, ``history`` (T, k, count)."""

    @abstractmethod
    def reset(self, mask: ArrayLike | None = None) -> None:
        """Back to the prior, all estimators or those where ``mask`` is set."""

    @abstractmethod
    def restart_filter(self, mask: ArrayLike | None = None) -> None:
        """Restart the filter but keep what was learned."""

    @abstractmethod
    def state_dict(self) -> dict[str, Any]:
        """What was learned, JSON-friendly."""

    @abstractmethod
    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Resume from :meth:`state_dict` with a fresh filter."""


# ---------------------------------------------------------------------- input checks
def check_count(count: int) -> int:
    """Validate the number of estimators in a batch."""
    if isinstance(count, bool) or not isinstance(count, int | np.integer) or count < 1:
        raise ConfigError(f"count {count!r} must be an integer >= 1")
    return int(count)


def require_finite(values: FloatArray, name: str) -> None:
    """InputError naming the first NaN or inf of one sample ``(count,)``.

    A filter fed one NaN would carry it in its state forever.
    """
    if not np.isfinite(values).all():
        bad = float(values[~np.isfinite(values)][0])
        raise InputError(f"{name} sample {bad!r} is not finite")


def as_sample(values: ArrayLike, count: int, name: str) -> FloatArray:
    """One sample for each of ``count`` estimators, as a float array ``(count,)``.

    A scalar is accepted when ``count == 1``. NaN and inf are refused.
    """
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise InputError(f"{name} {values!r} is not a sample of numbers") from err
    if arr.ndim == 0 and count == 1:
        arr = arr.reshape(1)
    if arr.shape != (count,):
        raise InputError(f"{name} has shape {arr.shape}, expected ({count},)")
    require_finite(arr, name)
    return arr


def as_series(values: ArrayLike, count: int, name: str) -> FloatArray:
    """A series ``(T,)`` or ``(T, count)`` as a float array ``(T, count)``.

    A 1-D series is used for every estimator when ``count > 1``.
    """
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim == 1:
        arr = np.repeat(arr[:, None], count, axis=1)
    if arr.ndim != 2 or arr.shape[1] != count:
        raise InputError(f"{name} has shape {arr.shape}, expected (T,) or (T, {count})")
    if not np.all(np.isfinite(arr)):
        where = np.argwhere(~np.isfinite(arr))[0]
        raise InputError(
            f"{name}[{where[0]}, {where[1]}] = {float(arr[tuple(where)])!r} is not finite"
        )
    return arr


def as_series_pair(zu_dd: ArrayLike, zs_dd: ArrayLike, count: int) -> tuple[FloatArray, FloatArray]:
    """The two acceleration records of an offline run, each ``(T, count)``, of equal length."""
    zu = as_series(zu_dd, count, "zu_dd")
    zs = as_series(zs_dd, count, "zs_dd")
    if zu.shape != zs.shape:
        raise InputError(f"zu_dd has shape {zu.shape} but zs_dd has shape {zs.shape}")
    return zu, zs


def as_mask(mask: ArrayLike | None, count: int, name: str = "mask") -> BoolArray:
    """A boolean selection of estimators, shape ``(count,)``; None selects all."""
    if mask is None:
        return np.ones(count, dtype=bool)
    arr = np.asarray(mask)
    if arr.dtype != np.bool_ or arr.shape != (count,):
        raise InputError(
            f"{name} has dtype {arr.dtype} and shape {arr.shape}, expected bool ({count},)"
        )
    return arr


# ---------------------------------------------------------------------- configuration
def check_range(name: str, bounds: tuple[float, float], *, positive: bool = True) -> None:
    """A physical range ``(lower, upper)`` with ``lower < upper`` (and > 0 if asked)."""
    try:
        lower, upper = (float(b) for b in bounds)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{name} {bounds!r} must be a pair (lower, upper)") from err
    if not (np.isfinite(lower) and np.isfinite(upper)):
        raise ConfigError(f"{name} {bounds!r} must be finite")
    if lower >= upper:
        raise ConfigError(f"{name} lower bound {lower} must be below upper bound {upper}")
    if positive and lower <= 0.0:
        raise ConfigError(f"{name} lower bound {lower} must be > 0")


def check_positive(name: str, value: float) -> None:
    """A finite number > 0."""
    if isinstance(value, bool) or not (
        isinstance(value, int | float | np.floating) and np.isfinite(value) and value > 0
    ):
        raise ConfigError(f"{name} {value!r} must be a finite number > 0")


def check_nonnegative(name: str, value: float) -> None:
    """A finite number >= 0."""
    if isinstance(value, bool) or not (
        isinstance(value, int | float | np.floating) and np.isfinite(value) and value >= 0
    ):
        raise ConfigError(f"{name} {value!r} must be a finite number >= 0")


#: The vehicle every per-corner estimator describes unless told otherwise: the paper's (Table I).
DEFAULT_VEHICLE = VehicleProfile.named("hmmwv")
#: The wire's sample period [s] (Table I's Ts, 200 Hz).
SAMPLE_TIME = 0.005


class EstimatorConfig:
    """Mixin for an estimator's frozen config dataclass: JSON form and fingerprint."""

    converged_rel_std: float

    def to_dict(self) -> dict[str, Any]:
        """The configuration as plain JSON values."""
        return config_dict(self)

    def fingerprint(self) -> str:
        """A short hash of :meth:`to_dict` (for saved states): it changes whenever the
        configuration does, except in what a config's ``to_dict`` leaves out."""
        return dict_fingerprint(self.to_dict())


def config_dict(config: Any) -> dict[str, Any]:
    """A frozen config dataclass as plain JSON values (tuples as lists, private fields out)."""
    d = {k: v for k, v in asdict(config).items() if not k.startswith("_")}
    return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


def dict_fingerprint(values: Mapping[str, Any]) -> str:
    """A short hash of JSON ``values`` (16 hex digits of the SHA-256 of their sorted JSON)."""
    text = json.dumps(values, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def config_fingerprint(config: Any) -> str:
    """A short hash that changes whenever the configuration does (for saved states)."""
    return dict_fingerprint(config_dict(config))


@dataclass(frozen=True)
class CornerModelConfig(EstimatorConfig):
    """What every per-corner estimator knows of the quarter car it fits (base of their configs).

    The defaults are the front axle and the corner prior of :data:`DEFAULT_VEHICLE` (the hmmwv
    profile, Table I); :meth:`for_vehicle` takes them from another profile.

    Parameters
    ----------
    spring_stiffness : float
        Known suspension spring rate at the wheel ``k_s`` [N/m].
    sample_time : float
        ``Ts`` [s].
    mass_range : (float, float)
        Prior range of one corner's sprung mass [kg]: the profile's ``prior.corner_mass``.
    converged_rel_std : float
        ``mass_std / mass`` at or below which an estimate counts as converged.
    """

    spring_stiffness: float = DEFAULT_VEHICLE.front.spring_stiffness
    sample_time: float = SAMPLE_TIME
    mass_range: tuple[float, float] = DEFAULT_VEHICLE.prior.corner_mass
    converged_rel_std: float = 0.05

    #: Whether :meth:`for_vehicle` also takes the damping prior from the profile (the paper's
    #: estimator keeps its own, Section III.C).
    PROFILE_DAMPING: ClassVar[bool] = True

    def check_corner_model(self) -> None:
        """The checks of the fields above (each subclass's ``__post_init__`` calls it)."""
        check_positive("spring_stiffness", self.spring_stiffness)
        check_positive("sample_time", self.sample_time)
        check_range("mass_range", self.mass_range)
        check_positive("converged_rel_std", self.converged_rel_std)

    def for_vehicle(self, profile: VehicleProfile, axle: int = 0) -> Any:
        """This configuration on one axle (0 front, 1 rear) of another vehicle.

        Takes the axle's spring rate (the calibrated one where the profile has a
        ``[calibration]``), the profile's corner-mass prior and, where the estimator has one and
        ``PROFILE_DAMPING``, its damping prior and the mass tolerance of the axle's model
        (``mass_scale_tolerance``); everything else stays.
        """
        changes: dict[str, Any] = {
            "spring_stiffness": profile.axle(axle).spring_stiffness,
            "mass_range": profile.prior.corner_mass,
        }
        if self.PROFILE_DAMPING and hasattr(self, "damping_range"):
            changes["damping_range"] = profile.prior.damping
        if hasattr(self, "mass_scale_tolerance"):
            changes["mass_scale_tolerance"] = profile.mass_scale_tolerance(axle)
        return replace(self, **changes)


@dataclass(frozen=True)
class PeerConfig(CornerModelConfig):
    """What the paper's peers (the RLS baseline and the joint EKF) share: a start and bounds.

    Parameters
    ----------
    initial_mass, initial_damping : float
        Initial estimate [kg], [N*s/m]. Default: the PCE prior means (1 / mu0 = 1008 kg,
        b0 = 7000 N*s/m, paper Section III.C).
    initial_mass_std, initial_damping_std : float
        Their initial 1-sigma [kg], [N*s/m].
    damping_range : (float, float)
        Physical range [N*s/m] onto which the damping is projected or clipped: the paper's PCE
        prior support, 2500-11500.
    """

    PROFILE_DAMPING: ClassVar[bool] = False

    initial_mass: float = 1008.0
    initial_damping: float = 7000.0
    initial_mass_std: float = 300.0
    initial_damping_std: float = 3000.0
    damping_range: tuple[float, float] = (2500.0, 11500.0)

    def check_peer_start(self) -> None:
        """The checks of the corner model and of the fields above."""
        self.check_corner_model()
        check_range("damping_range", self.damping_range)
        for name in ("initial_mass", "initial_damping", "initial_mass_std", "initial_damping_std"):
            check_positive(name, getattr(self, name))


# ---------------------------------------------------------------------- saved states
def check_state_header(
    state: Mapping[str, Any], kind: str, version: int, fingerprint: str, count: int
) -> None:
    """The identity of a saved state: its kind, format version, configuration and count."""
    if not isinstance(state, Mapping):
        raise StateFileError(f"state is a {type(state).__name__}, not a {kind} state")
    if state.get("kind") != kind:
        raise StateFileError(f"state kind {state.get('kind')!r} is not {kind!r}")
    if state.get("version") != version:
        raise StateFileError(f"state version {state.get('version')!r} is not {version}")
    if state.get("fingerprint") != fingerprint:
        raise StateFileError(
            f"state was saved with configuration {state.get('fingerprint')}, "
            f"this estimator has {fingerprint}"
        )
    if type(state.get("count")) is not int or state["count"] != count:
        raise StateFileError(f"state has {state.get('count')!r} estimators, expected {count}")


_INT_LIMIT = float(2**62)  # every int field fits an int64; floats are bounded by their field
_KINDS: dict[type, tuple[type, ...]] = {float: (float, int), int: (int,), bool: (bool,)}


def state_field(
    state: Mapping[str, Any],
    name: str,
    shape: tuple[int, ...],
    kind: type = float,
    bounds: tuple[float, float] = (-_INT_LIMIT, _INT_LIMIT),
) -> NDArray[Any]:
    """One field of a saved state, checked for type, shape and range.

    Parameters
    ----------
    state : mapping
        The saved state.
    name : str
        Field name.
    shape : tuple of int
        Expected shape of the (nested-list) value.
    kind : {float, int, bool}
        Element type. JSON numbers: a float field accepts ints, an int field only ints;
        booleans are never numbers and numbers (or strings) never booleans.
    bounds : (float, float)
        Closed range every element must lie in; every element must also be finite.

    Returns
    -------
    ndarray of ``kind``, shape ``shape``

    Raises
    ------
    StateFileError
        Naming the field, the offending value and the bound.
    """
    if name not in state:
        raise StateFileError(f"state field {name!r} is missing")
    try:
        raw = np.array(state[name], dtype=object)
    except ValueError as err:  # ragged nesting
        raise StateFileError(f"state field {name!r} is not a regular array: {err}") from err
    if raw.shape != shape:
        raise StateFileError(f"state field {name!r} has shape {raw.shape}, expected {shape}")
    for value in raw.flat:
        if type(value) not in _KINDS[kind]:
            raise StateFileError(
                f"state field {name!r} holds {value!r} ({type(value).__name__}), "
                f"expected {kind.__name__}"
            )
    if kind is bool:
        return raw.astype(bool)
    _check_bounds(name, raw, bounds)
    return raw.astype(np.float64 if kind is float else np.int64)


def _check_bounds(name: str, raw: NDArray[Any], bounds: tuple[float, float]) -> None:
    """Every number of ``raw`` (Python ints or floats) finite and inside ``bounds``."""
    lo, hi = bounds
    for value in raw.flat:
        try:
            number = float(value)
        except OverflowError:  # an int beyond any float
            number = np.inf if value > 0 else -np.inf
        if not (lo <= number <= hi and np.isfinite(number)):
            raise StateFileError(
                f"state field {name!r} value {value!r} outside [{lo:.6g}, {hi:.6g}]"
            )
