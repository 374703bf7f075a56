"""The options of the estimator node that every command running one shares.

``estimate`` and ``replay``: how EstimatorCmd frames are authenticated (ICD v1.2) and
what a sensor sample may be (:mod:`can_mass.core.plausibility`).
"""

from __future__ import annotations

import argparse

from can_mass.commands._options import vehicle_from_args
from can_mass.commands._output import say
from can_mass.core.j1939 import J1939Publisher
from can_mass.core.node import EstimatorNode, NodeOptions
from can_mass.core.pipeline import PipelineConfig
from can_mass.core.plausibility import PlausibilityLimits
from can_mass.errors import ConfigError
from can_mass.wire.secoc import KEY_ENV, load_key


def add_node_options(parser: argparse.ArgumentParser) -> None:
    """``--cmd-key-file``, ``--insecure-commands``, ``--max-accel``, ``--max-step``."""
    g = parser.add_argument_group("commands and plausibility")
    g.add_argument(
        "--cmd-key-file",
        metavar="FILE",
        help="EstimatorCmd key, 32 hex digits in a file of mode 0600 (default: "
        f"${KEY_ENV}); without a key every command is refused and counted",
    )
    g.add_argument(
        "--insecure-commands",
        action="store_true",
        help="obey unauthenticated ICD v1 commands when there is no key (bench use only)",
    )
    limits = PlausibilityLimits()
    g.add_argument(
        "--max-accel",
        type=float,
        default=limits.max_accel,
        metavar="M/S2",
        help="a sample beyond +-this acceleration is implausible and dropped "
        "(default %(default)g m/s^2)",
    )
    g.add_argument(
        "--max-step",
        type=float,
        default=limits.max_step,
        metavar="M/S2",
        help="a change larger than this from one 5 ms sample to the next is implausible "
        "(default %(default)g m/s^2)",
    )


def node_options_from_args(args: argparse.Namespace, command: str) -> NodeOptions:
    """The options of :func:`add_node_options`; warns of ``--insecure-commands``."""
    key = load_key(args.cmd_key_file)
    if key is not None and args.insecure_commands:
        raise ConfigError("--insecure-commands and a command key exclude each other")
    if args.insecure_commands:
        say(
            command,
            "warning: --insecure-commands: anyone on the bus can RESET or HOLD the "
            "estimates (bench use only)",
        )
    limits = PlausibilityLimits(args.max_accel, args.max_step)
    vehicle = vehicle_from_args(args)
    inputs = None if vehicle is None else vehicle.inputs
    channel = getattr(args, "log_channel", None)
    speedup = getattr(args, "speedup", 1.0)  # estimate's: the sensors' timestamps run slow
    return NodeOptions(
        key,
        args.insecure_commands,
        limits,
        inputs=inputs,
        channel=channel,
        input_speedup=speedup,
    )


def node_from_args(
    args: argparse.Namespace,
    config: PipelineConfig,
    command: str,
    keep_published: bool = True,
    j1939: J1939Publisher | None = None,
) -> EstimatorNode:
    """The node of :func:`add_node_options`' options (see :func:`node_options_from_args`)."""
    return node_options_from_args(args, command).node(config, keep_published, j1939)
