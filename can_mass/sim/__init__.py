"""The vehicle simulator: pure numerics, no bus, no clock, no files.

A vehicle on ARIMA(8,1,0) off-road terrain, with accelerometers as they reach the wire:
by default one sprung body on four suspensions (the full-vehicle model, docs/vehicle.md),
or, with ``model="quarter-car"``, four 2-DOF quarter cars (the paper's Table I, piecewise
damper). Typical use::

    from can_mass.sim import Scenario, simulate, CORNERS
    res = simulate(Scenario(seed=1))      # calibrated default off-road drive, 300 s
    res.zs_dd, res.zu_dd                  # (T, 4) measured accelerations [m/s^2]

See docs/simulator.md for the terrain fit and the calibration.
"""

from can_mass.sim.body import BodyLoad, FullVehicleBank
from can_mass.sim.model import G, QuarterCarBank, QuarterCarParams, damper_force, free_response
from can_mass.sim.scenario import (
    CORNERS,
    DEFAULT_CLASS,
    DEFAULT_SPEED,
    MODELS,
    TS,
    LoadChange,
    Payload,
    Scenario,
    SensorFault,
)
from can_mass.sim.sensors import RESOLUTION, WIRE_MAX, WIRE_MIN
from can_mass.sim.terrain import ISO_CLASSES, ArTerrainModel, load_default_ar_model
from can_mass.sim.vehicle import SimResult, SimSample, VehicleStream, simulate, simulate_many

__all__ = [
    "CORNERS",
    "DEFAULT_CLASS",
    "DEFAULT_SPEED",
    "ISO_CLASSES",
    "MODELS",
    "RESOLUTION",
    "TS",
    "WIRE_MAX",
    "WIRE_MIN",
    "ArTerrainModel",
    "BodyLoad",
    "FullVehicleBank",
    "G",
    "LoadChange",
    "Payload",
    "QuarterCarBank",
    "QuarterCarParams",
    "Scenario",
    "SensorFault",
    "SimResult",
    "SimSample",
    "VehicleStream",
    "damper_force",
    "free_response",
    "load_default_ar_model",
    "simulate",
    "simulate_many",
]
