"""What the pipeline publishes: per-corner estimates and the vehicle's total."""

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
class EstimateBatch:
    """What the daemon publishes at one instant of sample time."""

    time_s: float
    sample: int
    corners: tuple[CornerEstimate, ...]
    vehicle: VehicleEstimate


def vehicle_estimate(corners: Sequence[CornerEstimate]) -> VehicleEstimate:
    """The sum of the corners that have a value, with its std (corners independent).

    The status is the worst of the corners': DEGRADED when a corner is missing, degraded
    or faulted (FAULT when none has a value), else INIT (also when corners still INIT
    have no value yet), HOLD, CONVERGING in that order; CONVERGED only when every corner is.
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
    # Corners without a value other than INIT ones (which have none yet by design).
    missing = any(ce.mass is None and ce.status is not EstStatus.INIT for ce in corners)
    if missing or statuses & {EstStatus.DEGRADED, EstStatus.FAULT}:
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
