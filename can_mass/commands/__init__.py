"""The command line, the cantools way: one thin module per subcommand.

Each module has ``add_subparser(subparsers)``, which registers its parser and sets
``func=_do_<name>``; options shared by several subcommands (the CAN bus, the estimator)
are in :mod:`~can_mass.commands._options`. No command imports another command: what
two commands share lives in :mod:`can_mass.services` or :mod:`can_mass.core`. Printing
to people happens here and nowhere else in the package.
"""

#: The subcommands, in the order ``can-mass --help`` lists them: name -> (module, summary).
#: The summaries live here so that ``can-mass --help`` lists every subcommand without
#: importing one (the estimator and the simulator take seconds to import; issue 13).
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "demo": (
        "can_mass.commands.demo",
        "simulator + estimator + gateway on a bus, sped up: the whole product in a minute",
    ),
    "simulate": (
        "can_mass.commands.simulate",
        "run the vehicle simulator and send SuspAccel frames at 200 Hz",
    ),
    "estimate": (
        "can_mass.commands.estimate",
        "run the estimator daemon (SuspAccel in, MassEst/VehicleMass/EstimatorDiag out)",
    ),
    "gateway": (
        "can_mass.commands.gateway",
        "decode MassEst, VehicleMass and EstimatorDiag frames (table, JSON or CSV)",
    ),
    "replay": (
        "can_mass.commands.replay",
        "run the estimator over recorded logs (any python-can format) at full speed",
    ),
    "calibrate": (
        "can_mass.commands.calibrate",
        "the spring factors from one weighed drive: write a calibrated vehicle profile",
    ),
    "command": (
        "can_mass.commands.command",
        "send an EstimatorCmd (reset, hold or resume corners) to the daemon",
    ),
    "bus": (
        "can_mass.commands.bus",
        "serve the loopback remote CAN bus (python-can-remote on 127.0.0.1)",
    ),
    "dbc": (
        "can_mass.commands.dbc",
        "print the paths of the installed DBC files (the wire contract), for cantools",
    ),
    "vehicles": (
        "can_mass.commands.vehicles",
        "list the shipped vehicle profiles (--vehicle NAME): geometry and prior",
    ),
}
#: Modules that contribute a subcommand, in the order ``can-mass --help`` lists them.
SUBCOMMAND_MODULES: tuple[str, ...] = tuple(module for module, _ in SUBCOMMANDS.values())
