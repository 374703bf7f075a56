"""``can-mass command``: send one EstimatorCmd frame (RESET, HOLD or RESUME corners).

For a gateway or test rig that wants to re-learn a corner after loading cargo (RESET),
freeze estimates while the vehicle is on a surface the model does not fit (HOLD), or
let them adapt again (RESUME). The frame carries the E2E CRC and a counter like every
ICD v1 frame; the daemon counts any command it rejects in EstimatorDiag.RejectedCmds.
"""

from __future__ import annotations

import argparse

from can_mass.commands._options import add_bus_options, add_command_parser, open_bus_from_args
from can_mass.commands._output import say
from can_mass.services.command_sender import command_frame, send_command
from can_mass.wire.bus import NO_FRAMES, close_bus
from can_mass.wire.dbc import CORNERS, Command, corner_mask

EXAMPLES = """\
examples:
  can-mass command reset --corners RL RR -i remote -c ws://127.0.0.1:54701/
  can-mass command hold -i socketcan -c vcan0            # all four corners
  can-mass command resume -i socketcan -c vcan0
"""


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    p = add_command_parser(
        subparsers,
        "command",
        __doc__,
        EXAMPLES,
    )
    p.add_argument(
        "action",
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
        default=0,
        metavar="N",
        help="E2E counter of the frame, 0..14 (vary it between commands)",
    )
    add_bus_options(p)
    p.set_defaults(func=_do_command)


def _do_command(args: argparse.Namespace) -> int:
    command = Command[args.action.upper()]
    frame = command_frame(command, corner_mask(args.corners), args.counter)
    bus = open_bus_from_args(args, consumes=NO_FRAMES)  # it only sends
    try:
        send_command(bus, frame)
    finally:
        close_bus(bus)
    say("command", f"sent {command.name} for {' '.join(args.corners)}")
    return 0
