"""What every batched estimator shares: input checking and the result record.

Every estimator in this package (PCE, RLS, EKF) runs ``count`` independent
estimators side by side as arrays of shape ``(count,)``. A streaming ``step``
takes one sample for each, an offline ``run`` takes arrays ``(T,)`` or
``(T, count)`` and returns an :class:`EstimateRun`; the two give identical numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from can_mass.errors import ConfigError, InputError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class EstimateRun:
    """Estimates after each sample of an offline run.

    Attributes
    ----------
    mass : ndarray, shape (T, count)
        Sprung-mass estimate [kg] after each sample.
    damping : ndarray, shape (T, count)
        Suspension damping estimate [N*s/m] after each sample.
    mass_std : ndarray, shape (T, count)
        1-sigma uncertainty of ``mass`` [kg] after each sample.
    """

    mass: FloatArray
    damping: FloatArray
    mass_std: FloatArray


def check_count(count: int) -> int:
    """Validate the number of estimators in a batch."""
    if isinstance(count, bool) or not isinstance(count, int | np.integer) or count < 1:
        raise ConfigError(f"count {count!r} must be an integer >= 1")
    return int(count)


def as_sample(values: ArrayLike, count: int, name: str) -> FloatArray:
    """One sample for each of ``count`` estimators, as a float array ``(count,)``.

    A scalar is accepted when ``count == 1``. NaN and inf are refused: a filter fed
    one NaN would carry it in its state forever.
    """
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim == 0 and count == 1:
        arr = arr.reshape(1)
    if arr.shape != (count,):
        raise InputError(f"{name} has shape {arr.shape}, expected ({count},)")
    if not np.all(np.isfinite(arr)):
        bad = float(arr[~np.isfinite(arr)][0])
        raise InputError(f"{name} sample {bad!r} is not finite")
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


def as_series_pair(
    zu_dd: ArrayLike, zs_dd: ArrayLike, count: int
) -> tuple[FloatArray, FloatArray]:
    """The two acceleration records of an offline run, each ``(T, count)``, of equal length."""
    zu = as_series(zu_dd, count, "zu_dd")
    zs = as_series(zs_dd, count, "zs_dd")
    if zu.shape != zs.shape:
        raise InputError(f"zu_dd has shape {zu.shape} but zs_dd has shape {zs.shape}")
    return zu, zs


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
    if not (isinstance(value, int | float | np.floating) and np.isfinite(value) and value > 0):
        raise ConfigError(f"{name} {value!r} must be a finite number > 0")


def as_mask(mask: ArrayLike | None, count: int, name: str = "mask") -> np.ndarray:
    """A boolean selection of estimators, shape ``(count,)``; None selects all."""
    if mask is None:
        return np.ones(count, dtype=bool)
    arr = np.asarray(mask)
    if arr.dtype != np.bool_ or arr.shape != (count,):
        raise InputError(
            f"{name} has dtype {arr.dtype} and shape {arr.shape}, expected bool ({count},)"
        )
    return arr
