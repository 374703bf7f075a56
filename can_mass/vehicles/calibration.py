"""The ``[calibration]`` table of a vehicle profile: what one weighed drive taught (issue 20).

Accelerations fix only ``k_s / m``: a spring rate that is 10 % off puts the mass 10 % off, and
no estimator can tell from the drive alone. A fleet weighs a vehicle once (a weighbridge, axle
scales); ``can-mass calibrate`` runs the vehicle estimator on a drive at that known load and
writes the factor that makes its estimate agree, per axle: the vehicle's effective spring rate
is ``spring_factor x`` the profile's nominal one (:class:`~.profile.VehicleProfile` applies it
when it reads the table), and the factor's own 1-sigma replaces the profile's build tolerance.

The table::

    [calibration]
    spring_factor = [1.043, 0.968]        # front, rear: effective / nominal spring rate
    spring_factor_std = [0.004, 0.003]    # their 1-sigma, as fractions of the factor
    drive = "weighed.log"                 # the drive it came from
    drive_sha256 = "9f86d0..."            # that file's SHA-256 (64 hex digits)
    date = "2026-12-20"                   # when (ISO 8601, as written by calibrate)
    total_mass = 7900.0                   # the known load it came from [kg] (and/or:)
    axle_loads = [3100.0, 4800.0]         # the known front and rear axle loads [kg]
    sensor_gain_ratio = [1.0, 1.0, 1.0, 1.0]  # optional: sprung/unsprung gain per corner

A leaf module: it imports only the error hierarchy and the table checks.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from can_mass.errors import ConfigError
from can_mass.vehicles._tables import _check_keys

#: A factor outside this range is no calibration but a wrong profile (a spring rate half or
#: twice the real one): refused, the profile needs fixing.
SPRING_FACTOR_RANGE = (0.5, 2.0)
#: The factor's 1-sigma must be below this fraction (a larger one taught nothing).
MAX_FACTOR_STD = 0.5
#: A sprung/unsprung gain ratio outside this range is a broken or mis-scaled sensor.
GAIN_RATIO_RANGE = (0.8, 1.25)
_SHA256 = re.compile(r"^[0-9a-f]{64}$")


def _bounded(where: str, key: str, value: Any, low: float, high: float, *, open_low: bool) -> float:
    """A finite number inside ``(low, high)`` (``open_low``) or ``[low, high)``."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{where}{key} {value!r} must be a number")
    number = float(value)
    inside = (number > low if open_low else number >= low) and number < high
    if not (math.isfinite(number) and inside):
        left = "(" if open_low else "["
        raise ConfigError(f"{where}{key} {value!r} must lie in {left}{low:g}, {high:g})")
    return number


def _numbers(
    where: str, key: str, value: Any, count: int, check: Callable[[str, Any], float]
) -> tuple[float, ...]:
    if not isinstance(value, list | tuple) or len(value) != count:
        raise ConfigError(f"{where}{key} {value!r} must be a list of {count} numbers")
    return tuple(check(f"{key}[{i}]", v) for i, v in enumerate(value))


def _text(where: str, key: str, value: Any) -> str:
    if not isinstance(value, str) or not value.strip():
        raise ConfigError(f"{where}{key} {value!r} must be a non-empty string")
    return value


@dataclass(frozen=True)
class Calibration:
    """What one weighed drive taught: the spring factors and where they came from.

    Attributes
    ----------
    spring_factor : (float, float)
        Front and rear: the effective spring rate over the profile's nominal one.
    spring_factor_std : (float, float)
        Their 1-sigma, as fractions of the factor: the profile's spring tolerance after it.
    drive, drive_sha256 : str
        The drive's file name and its SHA-256 (hex).
    date : str
        When it was calibrated (ISO 8601).
    total_mass : float or None
        The known total sprung mass of the drive [kg].
    axle_loads : (float, float) or None
        The known front and rear sprung axle loads [kg]; at least one of the two is given.
    sensor_gain_ratio : (float, float, float, float) or None
        Sprung over unsprung sensor gain per corner FL FR RL RR, where the data separated it.
    """

    spring_factor: tuple[float, float]
    spring_factor_std: tuple[float, float]
    drive: str
    drive_sha256: str
    date: str
    total_mass: float | None = None
    axle_loads: tuple[float, float] | None = None
    sensor_gain_ratio: tuple[float, float, float, float] | None = None

    REQUIRED = frozenset({"spring_factor", "spring_factor_std", "drive", "drive_sha256", "date"})
    OPTIONAL = frozenset({"total_mass", "axle_loads", "sensor_gain_ratio"})

    @classmethod
    def from_dict(cls, table: Any, where: str) -> Calibration:
        """Check the table; ``where`` prefixes every error (``'truck-042.toml: '``)."""
        where = f"{where}[calibration] "
        if not isinstance(table, Mapping):
            raise ConfigError(f"{where}must be a table, not {type(table).__name__}")
        _check_keys(where, table, set(cls.REQUIRED), set(cls.OPTIONAL))
        lo, hi = SPRING_FACTOR_RANGE
        factor = _numbers(
            where, "spring_factor", table["spring_factor"], 2,
            lambda k, v: _bounded(where, k, v, lo, hi, open_low=True),
        )  # fmt: skip
        std = _numbers(
            where, "spring_factor_std", table["spring_factor_std"], 2,
            lambda k, v: _bounded(where, k, v, 0.0, MAX_FACTOR_STD, open_low=False),
        )  # fmt: skip
        drive = _text(where, "drive", table["drive"])
        sha = _text(where, "drive_sha256", table["drive_sha256"])
        if not _SHA256.match(sha):
            raise ConfigError(f"{where}drive_sha256 {sha!r} must be 64 lower-case hex digits")
        date = table["date"]
        if not isinstance(date, str):  # a TOML date or datetime, written unquoted
            date = date.isoformat() if hasattr(date, "isoformat") else date
        date = _text(where, "date", date)
        if "total_mass" not in table and "axle_loads" not in table:
            raise ConfigError(
                f"{where}needs the known load it came from: total_mass and/or axle_loads"
            )
        total = None
        if "total_mass" in table:
            total = _bounded(where, "total_mass", table["total_mass"], 0.0, math.inf, open_low=True)
        axles = None
        if "axle_loads" in table:
            values = _numbers(
                where, "axle_loads", table["axle_loads"], 2,
                lambda k, v: _bounded(where, k, v, 0.0, math.inf, open_low=True),
            )  # fmt: skip
            axles = (values[0], values[1])
            if total is not None and abs(sum(axles) - total) > 0.01 * total:
                raise ConfigError(
                    f"{where}axle_loads {list(axles)!r} sum to {sum(axles):g} kg, more than 1 % "
                    f"from total_mass {total:g} kg"
                )
        gains = None
        if "sensor_gain_ratio" in table:
            g_lo, g_hi = GAIN_RATIO_RANGE
            g = _numbers(
                where, "sensor_gain_ratio", table["sensor_gain_ratio"], 4,
                lambda k, v: _bounded(where, k, v, g_lo, g_hi, open_low=True),
            )  # fmt: skip
            gains = (g[0], g[1], g[2], g[3])
        return cls((factor[0], factor[1]), (std[0], std[1]), drive, sha, date, total, axles, gains)

    def to_dict(self) -> dict[str, Any]:
        """The table as TOML holds it (optional keys only where set)."""
        out: dict[str, Any] = {
            "spring_factor": list(self.spring_factor),
            "spring_factor_std": list(self.spring_factor_std),
            "drive": self.drive,
            "drive_sha256": self.drive_sha256,
            "date": self.date,
        }
        if self.total_mass is not None:
            out["total_mass"] = self.total_mass
        if self.axle_loads is not None:
            out["axle_loads"] = list(self.axle_loads)
        if self.sensor_gain_ratio is not None:
            out["sensor_gain_ratio"] = list(self.sensor_gain_ratio)
        return out


__all__ = ["GAIN_RATIO_RANGE", "MAX_FACTOR_STD", "SPRING_FACTOR_RANGE", "Calibration"]
