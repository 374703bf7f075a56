"""can-mass: real-time sprung-mass estimation on a CAN bus.

Layout (imports point down the list; the README's "What is where" has the files)::

    commands/    the CLI: one thin module per subcommand, the shared bus and estimator options
    services/    the runtime: the receive loop, daemon, simulator sender, gateway, replay, demo
    core/        the pure service core: pipeline, node (frames in, frames out), saved state
    estimation/  the estimator core: Galerkin PCE + MIT rule, RLS and EKF peers (pure numerics)
    sim/         vehicle simulator: quarter cars, ARIMA terrain, accelerometers (pure numerics)
    wire/        the contract: DBC (ICD v1), E2E, encoder and frame checker, logs, bus opening
    vehicles/    vehicle profiles: the one description of a vehicle (TOML), read by all the above
    dsp.py       the biquad step the simulator and the RLS peer share (pure numerics)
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
from can_mass.vehicles import VehicleProfile

__version__ = "0.1.0"

__all__ = [
    "BusError",
    "CanMassError",
    "ConfigError",
    "InputError",
    "LogFileError",
    "StateFileError",
    "VehicleProfile",
    "WireError",
    "__version__",
]
