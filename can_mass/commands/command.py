"""``can-mass command``: send one EstimatorCmd frame (RESET, HOLD or RESUME corners).

For a gateway or test rig that wants to re-learn a corner after loading cargo (RESET),
freeze estimates while the vehicle is on a surface the model does not fit (HOLD), or
let them adapt again (RESUME). The frame carries the E2E CRC and a counter like every
ICD v1 frame, and (ICD v1.2) a freshness value and a truncated AES-128-CMAC made with
the key of ``--cmd-key-file`` or $CAN_MASS_CMD_KEY; the freshness counter is kept in
``--freshness-file``. The daemon obeys only a command whose MAC is right and whose
freshness is above the last it accepted, and counts any other in
EstimatorDiag.RejectedCmds. ``--new-key FILE`` writes a fresh random key (mode 0600).
"""

from __future__ import annotations

import argparse

import can

from can_mass.commands._options import add_bus_options, add_command_parser, open_bus_from_args
from can_mass.commands._output import say
from can_mass.errors import ConfigError
from can_mass.services.command_sender import (
    DEFAULT_FRESHNESS_FILE,
    FreshnessFile,
    command_frame,
    counter_for,
    send_command,
)
from can_mass.wire.bus import NO_FRAMES, close_bus
from can_mass.wire.dbc import CORNERS, Command, corner_mask
from can_mass.wire.secoc import KEY_ENV, load_key, write_new_key

EXAMPLES = """\
examples:
  can-mass command --new-key cmd.key                     # once; give the daemon the same file
  can-mass command reset --corners RL RR --cmd-key-file cmd.key -i remote -c ws://127.0.0.1:54701/
  can-mass command hold --cmd-key-file cmd.key -i socketcan -c vcan0   # all four corners
  can-mass command resume --insecure -i socketcan -c vcan0   # ICD v1, bench daemons only
"""


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    """The ``command`` subparser (over 50 lines: one argparse call per option)."""
    p = add_command_parser(
        subparsers,
        "command",
        __doc__,
        EXAMPLES,
    )
    p.add_argument(
        "action",
        nargs="?",
        choices=[c.name.lower() for c in Command],
        help="reset: back to the prior; hold: freeze; resume: adapt again",
    )
    p.add_argument(
        "--corners",
        nargs="+",
        default=list(CORNERS),
        metavar="CORNER",
        choices=list(CORNERS),
        help="corners to address (default: all four)",
    )
    p.add_argument(
        "--counter",
        type=int,
        default=None,
        metavar="N",
        help="E2E counter of the frame, 0..14 (default: from the freshness value; 0 with "
        "--insecure)",
    )
    p.add_argument(
        "--cmd-key-file",
        metavar="FILE",
        help=f"the command key (32 hex digits, mode 0600; default: ${KEY_ENV})",
    )
    p.add_argument(
        "--freshness-file",
        default=str(DEFAULT_FRESHNESS_FILE),
        metavar="FILE",
        help="where the freshness counter is kept (default: %(default)s)",
    )
    p.add_argument(
        "--insecure",
        action="store_true",
        help="send an unauthenticated ICD v1 command (obeyed only by a daemon started with "
        "--insecure-commands)",
    )
    p.add_argument(
        "--new-key",
        metavar="FILE",
        help="write a fresh random command key to FILE (mode 0600) and exit",
    )
    add_bus_options(p)
    p.set_defaults(func=_do_command)


def _do_command(args: argparse.Namespace) -> int:
    if args.new_key:
        say("command", f"wrote a new command key to {write_new_key(args.new_key)} (mode 0600)")
        return 0
    if args.action is None:
        raise ConfigError("say which command to send: reset, hold or resume")
    command = Command[args.action.upper()]
    bus = open_bus_from_args(args, consumes=NO_FRAMES)  # it only sends
    try:
        # After the bus is open: a bus that cannot be opened spends no freshness value.
        send_command(bus, _frame(args, command))
    finally:
        close_bus(bus)
    say("command", f"sent {command.name} for {' '.join(args.corners)}")
    return 0


def _frame(args: argparse.Namespace, command: Command) -> can.Message:
    """The frame to send: authenticated with the next freshness value, or ICD v1 plain."""
    mask = corner_mask(args.corners)
    if args.insecure:
        return command_frame(command, mask, 0 if args.counter is None else args.counter)
    key = load_key(args.cmd_key_file)
    if key is None:
        raise ConfigError(
            f"no command key: give --cmd-key-file FILE or set ${KEY_ENV} "
            "(or --insecure for a bench daemon started with --insecure-commands)"
        )
    freshness = FreshnessFile(args.freshness_file).advance()
    counter = counter_for(freshness) if args.counter is None else args.counter
    return command_frame(command, mask, counter, key=key, freshness=freshness)
