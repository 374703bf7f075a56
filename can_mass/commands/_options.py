"""Options shared by the subcommands: the CAN bus (python-can's own) and the estimator.

The bus options are python-can's :func:`can.cli.add_bus_arguments`, the same as
``can.logger``, ``can.player`` and ``can.viewer`` take (``-i/-c/-b``, ``--fd``,
``--data-bitrate``, ``--timing``, ``--filter``, ``--bus-kwargs``), plus ``--bus-config``.
Unset options stay unset, so that python-can's layering applies: the command line,
then ``CAN_*`` from the environment, then a python-can config file (the one given with
``--bus-config``, or ``~/.canrc``, ``~/can.conf``, ``/etc/can.conf``); with the
interface ``remote`` and no channel, the loopback bus ``ws://127.0.0.1:54701/``.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
import textwrap
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import can
import can.cli

from can_mass.commands import SUBCOMMANDS
from can_mass.commands._output import say
from can_mass.errors import BusError, ConfigError
from can_mass.wire.bus import DEFAULT_REMOTE_URL, CanFilter, open_bus, open_bus_waiting
from can_mass.wire.dbc import signal_range
from can_mass.wire.j1939 import DEFAULT_SOURCE_ADDRESS

if TYPE_CHECKING:
    # Imported where used: the estimator brings numpy and scipy (seconds under load),
    # which `can-mass command` and `can-mass bus` do not need (tests/commands/test_startup.py).
    from can_mass.core.j1939 import J1939Publisher
    from can_mass.core.pipeline import PipelineConfig
    from can_mass.estimation import PceConfig, PceMlConfig

#: The options :func:`can.cli.add_bus_arguments` adds, by ``dest``, as
#: :func:`can.cli.create_bus_from_namespace` reads them.
#: Default of ``--connect-timeout`` [s] (issue 22).
DEFAULT_CONNECT_TIMEOUT_S = 10.0

BUS_OPTIONS = (
    "channel",
    "interface",
    "bitrate",
    "fd",
    "data_bitrate",
    "can_filters",
    "timing",
    "bus_kwargs",
)


def add_command_parser(
    subparsers: argparse._SubParsersAction, name: str, doc: str, examples: str
) -> argparse.ArgumentParser:
    """The parser of subcommand ``name``: its summary (:data:`~can_mass.commands.SUBCOMMANDS`)
    in ``can-mass --help``, the module's ``doc`` and its ``examples`` in
    ``can-mass <name> --help``, laid out as written."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        name,
        help=SUBCOMMANDS[name][1],
        description=doc,
        epilog=examples,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    return parser


_LAYERING = (
    "Unset options come from CAN_INTERFACE / CAN_CHANNEL / CAN_BITRATE / CAN_CONFIG, then "
    "from a python-can config file (--bus-config, or ~/.canrc, ~/can.conf, /etc/can.conf). "
    f"Across processes without kernel CAN: --interface remote --channel {DEFAULT_REMOTE_URL} "
    "(start `can-mass bus` first; that channel is the default for remote); on Linux with "
    "vcan: --interface socketcan --channel vcan0."
)


def add_bus_options(parser: argparse.ArgumentParser) -> None:
    """python-can's bus options (with ``--filter``) and ``--bus-config``."""
    before = set(parser._actions)
    can.cli.add_bus_arguments(parser, filter_arg=True, group_title="CAN bus (python-can)")
    for action in parser._actions:
        if action not in before:
            _adapt(action)
    # Wrapped here: the subcommands' help keeps the layout of their descriptions as written.
    group = parser.add_argument_group("CAN bus configuration", textwrap.fill(_LAYERING, 76))
    group.add_argument(
        "--bus-config",
        metavar="FILE",
        default=None,
        help="python-can config file to read instead of the default locations",
    )
    group.add_argument(
        "--connect-timeout",
        type=float,
        default=DEFAULT_CONNECT_TIMEOUT_S,
        metavar="S",
        help="wait up to S seconds for the bus at start, with back-off, while it refuses "
        f"(a `can-mass bus` still starting; default {DEFAULT_CONNECT_TIMEOUT_S:g}; 0: one try)",
    )


def _adapt(action: argparse.Action) -> None:
    """Three small fixes to python-can's options as can-mass shows and parses them."""
    if isinstance(action.help, str) and action.help.startswith("R|"):
        action.help = action.help[2:]  # the marker of can.logger's own help formatter
    if action.dest == "interface" and action.choices is not None:
        # Without python-can-remote installed, `remote` is not a python-can interface;
        # take it anyway, so that opening the bus says to install the extra.
        action.choices = sorted({*action.choices, "remote"})
    if action.dest in ("can_filters", "timing"):
        _to_stderr(action)


def _to_stderr(action: argparse.Action) -> None:
    """python-can's --filter and --timing print what they parsed on stdout, where
    ``gateway --format json`` writes its records: say it on stderr instead."""
    parse = type(action).__call__

    class OnStderr(type(action)):  # type: ignore[misc]
        def __call__(self, *args: Any, **kwargs: Any) -> None:
            with contextlib.redirect_stdout(sys.stderr):
                parse(self, *args, **kwargs)

    action.__class__ = OnStderr


def bus_config_from_args(args: argparse.Namespace) -> dict[str, Any]:
    """The bus options given on the command line, as python-can keyword arguments."""
    given = {key: getattr(args, key) for key in BUS_OPTIONS if key in args}
    given.update(given.pop("bus_kwargs", {}))
    return given


def bus_opener_from_args(
    args: argparse.Namespace, consumes: list[CanFilter] | None = None, **kwargs: Any
) -> Callable[[], can.BusABC]:
    """A function that opens the bus of :func:`add_bus_options` once, layered with the
    environment and files (the daemon and the simulator open it again after a loss).

    Not :func:`can.cli.create_bus_from_namespace`: that one cannot read ``--bus-config``
    (it calls :class:`can.Bus`, which reads only the default config files) and turns
    every error into an ``ArgumentError`` that dumps the whole namespace;
    :func:`~can_mass.wire.bus.open_bus` says in one line what is wrong, with a hint.
    ``consumes``: the frames the process takes, as python-can filters, narrowed by a
    ``--filter`` (:func:`~can_mass.wire.bus.narrowed_filters`); they go to the kernel
    on SocketCAN and to the loopback bus server on ``remote``
    (:func:`~can_mass.wire.bus.open_bus` says why not elsewhere).
    ``kwargs`` are the program's own options for the bus (they win).
    """
    config = {**bus_config_from_args(args), **kwargs}

    def opener() -> can.BusABC:
        return open_bus(config_file=args.bus_config, consumes=consumes, **config)

    return opener


def open_bus_from_args(
    args: argparse.Namespace, consumes: list[CanFilter] | None = None, **kwargs: Any
) -> can.BusABC:
    """The bus of :func:`bus_opener_from_args`, waited for up to ``--connect-timeout``
    with back-off (:func:`~can_mass.wire.bus.open_bus_waiting`), saying once that it
    waits: no "connection refused" when ``can-mass bus &`` is slow to start."""
    timeout = getattr(args, "connect_timeout", DEFAULT_CONNECT_TIMEOUT_S)
    if not 0 <= timeout < math.inf:  # also refuses NaN
        raise ConfigError(f"connect timeout {timeout} s must be >= 0 and finite")

    def waiting(err: BusError, timeout_s: float | None) -> None:
        say(getattr(args, "command", "bus"), f"waiting up to {timeout_s:g} s for the bus: {err}")

    opener = bus_opener_from_args(args, consumes, **kwargs)
    return open_bus_waiting(opener, timeout, on_wait=waiting)


# ---------------------------------------------------------------------- estimator
def add_estimator_options(parser: argparse.ArgumentParser) -> None:
    """Estimator options, shared by ``estimate`` and ``replay`` (same numbers from both).

    Unset options take the chosen method's defaults: PCE maximum likelihood (``ml``), or the
    paper's Section III.C (``paper``).
    """
    from can_mass.estimation import (  # noqa: PLC0415  (lazy: see the imports above)
        DEFAULT_METHOD,
        METHODS,
        PceConfig,
        PceMlConfig,
    )

    ml, paper = PceMlConfig(), PceConfig()
    g = parser.add_argument_group("estimator")
    g.add_argument(
        "--method",
        choices=tuple(METHODS),
        default=DEFAULT_METHOD,
        help="ml: PCE maximum likelihood with the damper's two branches (default); "
        "paper: the paper's MIT rule, exactly as published",
    )
    g.add_argument(
        "--mass-range",
        type=float,
        nargs=2,
        default=None,
        metavar=("LO", "HI"),
        help=f"prior sprung-mass range per corner [kg] (default {ml.mass_range[0]:g} "
        f"{ml.mass_range[1]:g})",
    )
    g.add_argument(
        "--damping-range",
        type=float,
        nargs=2,
        default=None,
        metavar=("LO", "HI"),
        help=f"prior damping range [N*s/m] (default: ml {ml.damping_range[0]:g} "
        f"{ml.damping_range[1]:g} for each branch, paper {paper.damping_range[0]:g} "
        f"{paper.damping_range[1]:g})",
    )
    g.add_argument(
        "--spring-stiffness",
        type=float,
        default=None,
        metavar="N_PER_M",
        help=f"suspension spring rate (default {ml.spring_stiffness:g})",
    )
    g.add_argument(
        "--noise-std",
        type=float,
        default=None,
        metavar="M_S2",
        help="ml: accelerometer noise 1-sigma [m/s^2] (default: estimated online)",
    )
    _add_paper_options(parser, paper)


def _add_paper_options(parser: argparse.ArgumentParser, cfg: PceConfig) -> None:
    g = parser.add_argument_group("estimator, --method paper only")
    g.add_argument(
        "--order",
        type=int,
        default=None,
        metavar="S",
        help=f"polynomial chaos order S (default {cfg.order})",
    )
    g.add_argument(
        "--gains",
        type=float,
        nargs=2,
        default=None,
        metavar=("GAMMA1", "GAMMA2"),
        help="MIT-rule gains (default 0.1 0.1)",
    )
    g.add_argument(
        "--hold",
        choices=("foh", "zoh"),
        default=None,
        help="inter-sample hold of the discretization (default foh)",
    )


#: Estimator options and the configuration field each sets, per method.
_FIELDS = {
    "ml": {
        "mass_range": "mass_range",
        "damping_range": "damping_range",
        "spring_stiffness": "spring_stiffness",
        "noise_std": "input_noise_std",
    },
    "paper": {
        "mass_range": "mass_range",
        "damping_range": "damping_range",
        "spring_stiffness": "spring_stiffness",
        "order": "order",
        "gains": "gains",
        "hold": "hold",
    },
}


def estimator_config_from_args(args: argparse.Namespace) -> PceMlConfig | PceConfig:
    """The estimator configuration of :func:`add_estimator_options`; ConfigError if bad,
    naming an option the chosen method does not take."""
    from can_mass.estimation import DEFAULT_METHOD, METHODS  # noqa: PLC0415  (lazy: above)

    method = getattr(args, "method", DEFAULT_METHOD)
    fields = _FIELDS[method]
    given = {
        opt: getattr(args, opt) for opt in _all_fields() if getattr(args, opt, None) is not None
    }
    foreign = [opt for opt in given if opt not in fields]
    if foreign:
        flags = ", ".join("--" + opt.replace("_", "-") for opt in foreign)
        raise ConfigError(f"{flags} do(es) not apply to --method {method}")
    values = {fields[opt]: tuple(v) if isinstance(v, list) else v for opt, v in given.items()}
    config_class = METHODS[method][0]
    config: PceMlConfig | PceConfig = config_class(**values)
    return config


def _all_fields() -> list[str]:
    return sorted({opt for fields in _FIELDS.values() for opt in fields})


def pipeline_config_from_args(args: argparse.Namespace) -> PipelineConfig:
    """The :class:`PipelineConfig` of :func:`add_estimator_options`; ConfigError if bad."""
    from can_mass.core.pipeline import PipelineConfig  # noqa: PLC0415  (lazy: above)

    estimator = estimator_config_from_args(args)
    # Every estimate must fit the wire: refuse a prior that could not be sent.
    for signal_name, bound, what in (
        ("SprungMass", estimator.mass_range[1], "mass range upper bound"),
        ("Damping", estimator.damping_range[1], "damping range upper bound"),
    ):
        hi = signal_range("MassEst_FL", signal_name)[1]
        if bound > hi:
            raise ConfigError(f"{what} {bound:g} exceeds the wire's {signal_name} maximum {hi:g}")
    return PipelineConfig(estimator=estimator)


# ---------------------------------------------------------------------- J1939
def address(text: str) -> int:
    """A J1939 address as given: decimal (252) or hexadecimal (0xFC)."""
    return int(text, 0)


def add_j1939_options(parser: argparse.ArgumentParser, sending: bool = True) -> None:
    """``--j1939`` and its settings (``estimate``, ``replay``); a receiver (``gateway``)
    takes only the address it decodes from."""
    g = parser.add_argument_group(
        "J1939 weight messages (PGN 65258 VW per axle, PGN 65136 CVW; dbc/j1939_weight.dbc)"
    )
    if sending:
        g.add_argument(
            "--j1939",
            action="store_true",
            help="also send VW (front and rear axle) and CVW, 29-bit, priority 6, and answer "
            "a PGN 59904 Request for them",
        )
    g.add_argument(
        "--j1939-source-address",
        type=address,
        default=DEFAULT_SOURCE_ADDRESS,
        metavar="SA",
        help=f"{'the sender address' if sending else 'decode the J1939 weights sent from'} "
        f"(default 0x{DEFAULT_SOURCE_ADDRESS:02X} = {DEFAULT_SOURCE_ADDRESS}, J1939's "
        "'Reserved for Experimental Use': no production ECU's address; on a vehicle "
        "network choose one free there)",
    )
    if not sending:
        return
    from can_mass.core.j1939 import J1939Config  # noqa: PLC0415  (lazy: above)

    cfg = J1939Config()
    g.add_argument(
        "--j1939-unsprung-mass",
        type=float,
        default=cfg.unsprung_mass_kg,
        metavar="KG",
        help="unsprung mass per wheel [kg] added to the sprung sums (default 0: the weights "
        "are the estimated sprung masses only, less than a scale under the tires reads)",
    )
    g.add_argument(
        "--j1939-trailer-mass",
        type=float,
        default=cfg.trailer_mass_kg,
        metavar="KG",
        help="mass of towed vehicles on their own axles [kg], added for the gross "
        "combination weight (default 0: a solo vehicle)",
    )
    g.add_argument(
        "--j1939-period",
        type=float,
        default=cfg.period_s,
        metavar="S",
        help="sample time [s] between broadcasts (default 1; 0: only when requested, "
        "J1939-71's rate for both)",
    )


def j1939_from_args(args: argparse.Namespace) -> J1939Publisher | None:
    """The publisher of :func:`add_j1939_options`, None without ``--j1939``."""
    if not args.j1939:
        return None
    from can_mass.core.j1939 import J1939Config, J1939Publisher  # noqa: PLC0415  (lazy: above)

    return J1939Publisher(
        J1939Config(
            source_address=args.j1939_source_address,
            unsprung_mass_kg=args.j1939_unsprung_mass,
            trailer_mass_kg=args.j1939_trailer_mass,
            period_s=args.j1939_period,
        )
    )


#: What ``--vehicle``'s ``[inputs]`` does for the commands that estimate.
INPUTS_HELP = (
    "with an [inputs] table, the accelerations are read from the vehicle's own messages "
    "(its DBC, checked by its own counter and checksum) and resampled by timestamp to "
    "200 Hz instead of SuspAccel (docs/inputs.md)"
)


def add_vehicle_option(parser: argparse.ArgumentParser, inputs_help: str) -> None:
    """``--vehicle NAME|FILE``: a vehicle profile (issue 18); here what its ``[inputs]``
    table does for this command (issue 22: the vehicle's own CAN signals, docs/inputs.md).

    Minimal on purpose: the lead merges it with the other uses of the profile."""
    parser.add_argument(
        "--vehicle",
        metavar="NAME|FILE",
        default=None,
        help="vehicle profile, a shipped name or a .toml file; " + inputs_help,
    )


def vehicle_from_args(args: argparse.Namespace) -> Any:
    """The :class:`~can_mass.vehicles.VehicleProfile` of ``--vehicle``, or None."""
    from can_mass.vehicles import VehicleProfile  # noqa: PLC0415

    name = getattr(args, "vehicle", None)
    return None if name is None else VehicleProfile.load(name)
