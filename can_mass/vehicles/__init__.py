"""Vehicle profiles: one description of a vehicle, read by the simulator and every estimator.

``VehicleProfile.named("hmmwv")`` is the paper's vehicle (Table I); ``VehicleProfile.from_toml``
reads any other (schema: docs/vehicle.md). The shipped profiles are the ``*.toml`` files beside
this module, inside the wheel. A leaf package: it imports only ``can_mass.errors``.
"""

from can_mass.vehicles.calibration import Calibration
from can_mass.vehicles.profile import (
    AXLES,
    CORNER_AXLE,
    CORNER_NAMES,
    CORNER_SIDE,
    AxleProfile,
    PriorRanges,
    VehicleProfile,
    shipped_profiles,
)

__all__ = [
    "AXLES",
    "CORNER_AXLE",
    "CORNER_NAMES",
    "CORNER_SIDE",
    "AxleProfile",
    "Calibration",
    "PriorRanges",
    "VehicleProfile",
    "shipped_profiles",
]
