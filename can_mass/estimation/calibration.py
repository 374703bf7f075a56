"""Spring factors from one weighed drive (issue 20): pure arithmetic on the vehicle estimator's
result, no I/O.

Accelerations fix only ``k_s / m``: the vehicle estimator run with springs ``f`` times too soft
finds every load ``f`` times too light, so the factor that makes the model's springs the
vehicle's is ``known load / estimated load``, per axle when the axle loads are known (the
front springs carry the front load), one for both axles from a total alone. The estimator's
rigid body couples the axles (pitch), so the factor is taken again on a second run with the
first factors in force and the two multiplied (``can-mass calibrate`` does it: measured, the
second run moves it by well under its 1-sigma).

The factor's 1-sigma is the relative 1-sigma of the estimate it came from, the fit's own
spread (the run on a profile whose tolerances are 0) with the estimator's model floor: what
the drive could not pin down. A drive too short, too smooth, or whose estimate never
converged teaches nothing: :func:`spring_factors` refuses it with an error naming what is
missing and the bound.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from can_mass.errors import InputError
from can_mass.vehicles import Calibration, VehicleProfile
from can_mass.vehicles.profile import DEFAULT_SPRING_TOLERANCE

#: A drive shorter than this [s] is refused: the vehicle estimator needs about a minute of
#: driving to separate the mass from the centre of gravity and the inertias.
MIN_DRIVE_S = 60.0
#: The estimate calibrated from must be this precise (relative 1-sigma of each load used):
#: three times better than an uncalibrated profile's 5 %. Measured on the hmmwv at 8 m/s on
#: class F: 1.0 % after 75 s, 0.85 % after 90 s, about 0.45 % after 300 s. (The schema's
#: own bound on a written factor's 1-sigma is ``vehicles.calibration.MAX_FACTOR_STD``.)
MAX_ESTIMATE_STD = 0.015


class CalibrationRefused(InputError):
    """The drive cannot calibrate a profile: it names what is missing and the bound."""


@dataclass(frozen=True)
class WeighedEstimate:
    """What the vehicle estimator found on the weighed drive.

    Attributes
    ----------
    duration_s : float
        Sample time of the drive [s].
    converged : bool
        Whether its total mass was CONVERGED (published, excited, with a small std) at all.
    total_mass, total_mass_std : float
        Its last converged total sprung mass and 1-sigma [kg] (the fit's, no tolerances).
    axle_loads, axle_load_std : (float, float)
        Its last converged front and rear axle loads and 1-sigmas [kg].
    """

    duration_s: float
    converged: bool
    total_mass: float
    total_mass_std: float
    axle_loads: tuple[float, float]
    axle_load_std: tuple[float, float]


@dataclass(frozen=True)
class SpringFactors:
    """The factors one run gives: front, rear, and their 1-sigma (fractions)."""

    factor: tuple[float, float]
    factor_std: tuple[float, float]

    def times(self, other: SpringFactors) -> SpringFactors:
        """These factors applied after ``other`` (a second run on ``other``'s springs): the
        product, with the 1-sigma of the last run (the first run's error is in the second's
        estimate, which starts from it)."""
        return SpringFactors(
            (self.factor[0] * other.factor[0], self.factor[1] * other.factor[1]), self.factor_std
        )


def _check_loads(total_mass: float | None, axle_loads: tuple[float, float] | None) -> None:
    """A known load is given, and each one is a positive number."""
    if axle_loads is None and total_mass is None:
        raise CalibrationRefused(
            "calibrating needs the known load: --total-mass and/or --axle-loads"
        )
    given = [("total mass", total_mass)]
    if axle_loads is not None:
        given += [("front axle", axle_loads[0]), ("rear axle", axle_loads[1])]
    for name, value in given:
        if value is not None and not (math.isfinite(value) and value > 0):
            raise CalibrationRefused(f"the known {name} load {value!r} kg must be > 0")


def spring_factors(
    found: WeighedEstimate,
    *,
    total_mass: float | None = None,
    axle_loads: tuple[float, float] | None = None,
    min_drive_s: float = MIN_DRIVE_S,
    max_std: float = MAX_ESTIMATE_STD,
    spring_tolerance: float = DEFAULT_SPRING_TOLERANCE,
) -> SpringFactors:
    """The spring factors (known / estimated load) of one run, or CalibrationRefused.

    Parameters
    ----------
    found : WeighedEstimate
        The vehicle estimator's result on the drive.
    total_mass : float, optional
        The known total sprung mass [kg]: one factor for both axles when no axle loads.
    axle_loads : (float, float), optional
        The known front and rear sprung axle loads [kg]: one factor per axle.
    min_drive_s, max_std : float
        The drive's least length [s] and the largest relative 1-sigma of a load used.
    spring_tolerance : float
        The profile's spring tolerance (1-sigma): from a total alone, what each axle's factor
        keeps of it. A total fixes the axles' weighted mean factor, not their difference: two
        independent axles at this tolerance each differ from their mean by ``1/sqrt(2)`` of
        it, added in quadrature to the factor's 1-sigma (measured: one factor from a total
        left the corner loads' 2-sigma covering 0 % of a run whose axles were 7 points apart).
    """
    _check_loads(total_mass, axle_loads)
    if found.duration_s < min_drive_s:
        raise CalibrationRefused(
            f"the drive is {found.duration_s:.1f} s long; calibrating needs >= {min_drive_s:g} s "
            "of driving"
        )
    if not found.converged:
        raise CalibrationRefused(
            f"the vehicle estimator never converged on the {found.duration_s:.1f} s drive (too "
            "smooth: not enough excitation, or parked); calibrating needs a converged total "
            "mass: drive longer or on a rougher road"
        )
    if axle_loads is not None:
        loads = axle_loads
        estimates, stds = found.axle_loads, found.axle_load_std
    else:
        assert total_mass is not None  # checked above
        loads = (total_mass, total_mass)
        estimates = (found.total_mass, found.total_mass)
        stds = (found.total_mass_std, found.total_mass_std)
    rel = tuple(s / e for s, e in zip(stds, estimates, strict=True))
    names = ("front", "rear") if axle_loads is not None else ("total", "total")
    for name, r in zip(names, rel, strict=True):
        if not r <= max_std:
            raise CalibrationRefused(
                f"the estimate of the {name} load is {100 * r:.2f} % (1-sigma) uncertain; "
                f"calibrating needs <= {100 * max_std:g} %: drive longer or on a rougher road"
            )
    factor = tuple(k / e for k, e in zip(loads, estimates, strict=True))
    if axle_loads is None:
        rel = tuple(math.hypot(r, spring_tolerance / math.sqrt(2.0)) for r in rel)
    return SpringFactors((factor[0], factor[1]), (rel[0], rel[1]))


def calibrate(
    profile: VehicleProfile,
    weigh: Callable[[VehicleProfile], WeighedEstimate],
    *,
    total_mass: float | None = None,
    axle_loads: tuple[float, float] | None = None,
    drive: str = "drive",
    drive_sha256: str = "0" * 64,
    date: str = "-",
) -> VehicleProfile:
    """``profile`` calibrated on one weighed drive: :func:`spring_factors` of two runs.

    Parameters
    ----------
    profile : VehicleProfile
        The vehicle (a calibration it has is replaced: the runs start from its nominal springs).
    weigh : callable
        Runs the vehicle estimator over the drive on the profile it is given and returns what
        it found (``can-mass calibrate``: replay of the log; tools/calibration_mc.py: arrays).
        It is given profiles whose tolerances are 0, so that the stds are the fit's own.
    total_mass, axle_loads
        The known load (:func:`spring_factors`).
    drive, drive_sha256, date : str
        What the ``[calibration]`` table records of the drive.
    """
    nominal = profile.uncalibrated()
    exact = replace(nominal, spring_tolerance=0.0, sensor_gain_tolerance=0.0)
    loads: dict[str, Any] = {"total_mass": total_mass, "axle_loads": axle_loads}
    loads["spring_tolerance"] = nominal.spring_tolerance
    first = spring_factors(weigh(exact), **loads)
    # The second run's std must be its fit's own too: the trial's factors carry no 1-sigma.
    trial = Calibration(first.factor, (0.0, 0.0), drive, drive_sha256, date, total_mass,
                        axle_loads)  # fmt: skip
    second = spring_factors(weigh(exact.calibrated(trial)), **loads).times(first)
    return nominal.calibrated(
        replace(trial, spring_factor=second.factor, spring_factor_std=second.factor_std)
    )


__all__ = [
    "MAX_ESTIMATE_STD",
    "MIN_DRIVE_S",
    "CalibrationRefused",
    "SpringFactors",
    "WeighedEstimate",
    "calibrate",
    "spring_factors",
]
