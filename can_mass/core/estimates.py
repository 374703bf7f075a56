"""What the pipeline publishes: per-corner estimates, the vehicle's total and, from the
vehicle estimator (issue 19), the rigid body's centre of gravity, axle loads and inertias."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from can_mass.wire.dbc import CORNERS, EstStatus

#: CornerMask with every corner present.
ALL_CORNERS_MASK = (1 << len(CORNERS)) - 1
#: Statuses whose values are published as "not available": a FAULT corner has none it
#: can stand by, an INIT one none learnt yet (the prior's centre is no estimate).
NO_VALUES = frozenset({EstStatus.FAULT, EstStatus.INIT})


@dataclass(frozen=True)
class CornerEstimate:
    """One corner's published estimate. Values are None when not available.

    ``damping_ext``, ``damping_cmp`` [N*s/m] (the damper's two branches) and ``noise_std``
    [m/s^2] (the sensor noise the estimator uses) come from an estimator that has them (the
    default, PCE-ML); ``damping`` is then their mean, the equivalent linear damping.
    """

    corner: int
    status: EstStatus
    mass: float | None
    damping: float | None
    mass_std: float | None
    damping_ext: float | None = None
    damping_cmp: float | None = None
    noise_std: float | None = None


@dataclass(frozen=True)
class VehicleEstimate:
    """Total sprung mass over the corners in ``corner_mask`` (bit 0 = FL)."""

    status: EstStatus
    total_mass: float | None
    total_std: float | None
    corner_mask: int


@dataclass(frozen=True)
class BodyEstimate:
    """What only the vehicle estimator has: where the mass sits, and how it is spread.

    Values are None when not available (a body in FAULT). The status is that of the total
    (:class:`VehicleEstimate`); ICD v1.3 carries these in VehicleCg, AxleLoad and
    VehicleInertia.

    Attributes
    ----------
    status : EstStatus
    cg_from_front, cg_from_front_std : float or None
        Centre of gravity behind the front axle ``a`` [m] and its 1-sigma.
    cg_lateral, cg_lateral_std : float or None
        Centre of gravity left of the centre line ``e`` [m] and its 1-sigma.
    axle_load, axle_load_std : (float or None, float or None)
        Static sprung load of the front and the rear axle [kg] and their 1-sigmas.
    pitch_inertia, roll_inertia : float or None
        ``Iyy`` and ``Ixx`` of the sprung mass about its centre of gravity [kg*m^2].
    """

    status: EstStatus
    cg_from_front: float | None
    cg_from_front_std: float | None
    cg_lateral: float | None
    cg_lateral_std: float | None
    axle_load: tuple[float | None, float | None]
    axle_load_std: tuple[float | None, float | None]
    pitch_inertia: float | None
    roll_inertia: float | None


@dataclass(frozen=True)
class EstimateBatch:
    """What the daemon publishes at one instant of sample time (``body``: the vehicle
    estimator's, None from the per-corner estimators)."""

    time_s: float
    sample: int
    corners: tuple[CornerEstimate, ...]
    vehicle: VehicleEstimate
    body: BodyEstimate | None = None


def vehicle_estimate(
    corners: Sequence[CornerEstimate], expected: int = ALL_CORNERS_MASK
) -> VehicleEstimate:
    """The sum of the corners that have a value, with its std (corners independent).

    The status is the worst of the corners': DEGRADED when a corner of ``expected`` (the
    corners that should contribute) is missing, degraded or faulted (FAULT when none has a
    value), else INIT (also when corners still INIT have no value yet), HOLD, CONVERGING in
    that order; CONVERGED only when every corner is.
    """
    mask = 0
    total = 0.0
    var = 0.0
    for ce in corners:
        if ce.mass is not None and ce.mass_std is not None:
            mask |= 1 << ce.corner
            total += ce.mass
            var += ce.mass_std**2
    statuses = {ce.status for ce in corners}
    # Corners of ``expected`` without a value, other than INIT ones (none yet by design).
    missing = any(
        ce.mass is None and ce.status is not EstStatus.INIT and (expected >> ce.corner) & 1
        for ce in corners
    )
    if missing or mask & ~expected or statuses & {EstStatus.DEGRADED, EstStatus.FAULT}:
        status = EstStatus.FAULT if mask == 0 else EstStatus.DEGRADED
    elif EstStatus.INIT in statuses:
        status = EstStatus.INIT
    elif EstStatus.HOLD in statuses:
        status = EstStatus.HOLD
    elif statuses == {EstStatus.CONVERGED}:
        status = EstStatus.CONVERGED
    else:
        status = EstStatus.CONVERGING
    if mask == 0:
        return VehicleEstimate(status, None, None, 0)
    return VehicleEstimate(status, total, math.sqrt(var), mask)


def body_estimates(
    corners: Sequence[CornerEstimate], left_out: Sequence[bool], body: dict[str, float]
) -> tuple[VehicleEstimate, BodyEstimate]:
    """The vehicle estimator's total and body from its values and the corners' statuses.

    Parameters
    ----------
    corners : sequence of CornerEstimate
        The four corners as judged (a corner left out is DEGRADED).
    left_out : sequence of bool, (4,)
        Corners whose sensor the estimator left out as inconsistent: they do not count
        against the body, whose fit goes on without them.
    body : dict
        ``total_mass``, ``total_mass_std``, ``cg_from_front(_std)``, ``cg_lateral(_std)``,
        ``front_load``, ``rear_load``, ``front_load_std``, ``rear_load_std``,
        ``pitch_inertia``, ``roll_inertia`` [kg, m, kg*m^2].

    Returns
    -------
    (VehicleEstimate, BodyEstimate)
        The status is that of :func:`vehicle_estimate` over the corners used; the values are
        the estimator's (not sums), none available when the status is FAULT.
    """
    used = [ce for ce in corners if not left_out[ce.corner]]
    expected = sum(1 << ce.corner for ce in used)
    status = vehicle_estimate(used, expected).status if used else EstStatus.FAULT
    mask = sum(1 << ce.corner for ce in used if ce.status is not EstStatus.FAULT)

    def value(key: str) -> float | None:
        return None if status is EstStatus.FAULT else body[key]

    vehicle = VehicleEstimate(status, value("total_mass"), value("total_mass_std"), mask)
    return vehicle, BodyEstimate(
        status,
        value("cg_from_front"),
        value("cg_from_front_std"),
        value("cg_lateral"),
        value("cg_lateral_std"),
        (value("front_load"), value("rear_load")),
        (value("front_load_std"), value("rear_load_std")),
        value("pitch_inertia"),
        value("roll_inertia"),
    )
