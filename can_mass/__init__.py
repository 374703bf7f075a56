"""can-mass: real-time sprung-mass estimation on a CAN bus.

Layout (one direction of data flow, left to right)::

    sim/         vehicle simulator: quarter cars, ARIMA terrain, accelerometers (pure numerics)
    wire/        the wire format: DBC (ICD v1), E2E codec, frame checking, bus opening, log files
    estimation/  the estimator core: Galerkin PCE + MIT rule, RLS and EKF peers (pure numerics)
    services/    the processes: simulate, estimate (daemon), gateway, replay, demo
    cli.py       the ``can-mass`` command

The method is Pence, Fathy & Stein, "A Base-Excitation Approach to Polynomial
Chaos-Based Estimation of Sprung Mass for Off-Road Vehicles", DSCC2009-2641.
"""

from can_mass.errors import (
    BusError,
    CanMassError,
    ConfigError,
    InputError,
    LogFileError,
    StateFileError,
    WireError,
)

__version__ = "0.1.0"

__all__ = [
    "BusError",
    "CanMassError",
    "ConfigError",
    "InputError",
    "LogFileError",
    "StateFileError",
    "WireError",
    "__version__",
]
