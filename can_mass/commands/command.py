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
from can_mass.errors import CommandRefused, ConfigError
from can_mass.services.command_sender import (
    DEFAULT_FRESHNESS_FILE,
    Ack,
    FreshnessFile,
    ack_filters,
    await_ack,
    command_frame,
    counter_for,
    send_command,
)
from can_mass.wire.bus import NO_FRAMES, close_bus
from can_mass.wire.dbc import CORNERS, Command, corner_mask
from can_mass.wire.secoc import FRESHNESS_WINDOW, KEY_ENV, CmdResult, load_key, write_new_key

EXAMPLES = """\
examples:
  can-mass command --new-key cmd.key                     # once; give the daemon the same file
  can-mass command reset --corners RL RR --cmd-key-file cmd.key -i remote -c ws://127.0.0.1:54701/
  can-mass command hold --cmd-key-file cmd.key -i socketcan -c vcan0   # all four corners
  can-mass command resume --insecure -i socketcan -c vcan0   # ICD v1, bench daemons only
  can-mass command --show-freshness                      # the value for --reset-freshness

exit status: 0 the command was obeyed (or sent, with --no-wait or --insecure);
1 refused (the reason the acknowledgement gives is printed) or no acknowledgement in time.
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
        help="E2E counter of an --insecure frame, 0..14 (default 0; an authenticated "
        "frame's counter is its freshness value modulo 15, ICD v1.3)",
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
        "--no-wait",
        action="store_true",
        help="send and exit 0 without waiting for the daemon's acknowledgement",
    )
    p.add_argument(
        "--timeout",
        type=float,
        default=2.0,
        metavar="S",
        help="seconds to wait for the acknowledgement (default %(default)g)",
    )
    p.add_argument(
        "--resync",
        action="store_true",
        help="when the daemon says its last accepted freshness is more than 3840 below "
        "this sender's, take its value and send once more",
    )
    p.add_argument(
        "--show-freshness",
        action="store_true",
        help="print the last freshness value used (from --freshness-file) and exit",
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
    if args.show_freshness:
        print(FreshnessFile(args.freshness_file).current())
        return 0
    if args.action is None:
        raise ConfigError("say which command to send: reset, hold or resume")
    if not args.timeout > 0:
        raise ConfigError(f"timeout {args.timeout} s must be > 0")
    command = Command[args.action.upper()]
    # An ICD v1 bench daemon (--insecure-commands) sends no acknowledgement.
    wait = not (args.no_wait or args.insecure)
    if not args.insecure and args.counter is not None:
        raise ConfigError(
            "--counter is for --insecure frames: an authenticated command's counter is "
            "its freshness value modulo 15 (ICD v1.3)"
        )
    sent = f"sent {command.name} for {' '.join(args.corners)}"
    bus = open_bus_from_args(args, consumes=ack_filters() if wait else NO_FRAMES)
    try:
        # After the bus is open: a bus that cannot be opened spends no freshness value.
        key = None if args.insecure else _key(args)
        frame, freshness = _frame(args, command, key)
        send_command(bus, frame)
        if not wait:
            say("command", sent)
            return 0
        ack = await_ack(bus, frame, args.timeout)
        if ack is not None and ack.result is not CmdResult.ACCEPTED:
            moved_to = _where_to_go_on(args, ack.daemon_freshness(freshness), freshness, ack)
            if moved_to is not None:
                FreshnessFile(args.freshness_file).move_to(moved_to)
                frame, freshness = _frame(args, command, key)
                send_command(bus, frame)
                ack = await_ack(bus, frame, args.timeout)
    finally:
        close_bus(bus)
    return _heard(sent, freshness, ack, args.timeout)


def _heard(sent: str, freshness: int, ack: Ack | None, timeout_s: float) -> int:
    """Exit 0 for an obeyed command; CommandRefused (exit 1) for any other outcome."""
    if ack is None:
        raise CommandRefused(
            f"{sent} (freshness {freshness}), but no acknowledgement came within "
            f"{timeout_s:g} s: the daemon is down, on another bus, older than ICD v1.3, "
            "or flooded (see RejectedCmds)"
        )
    if ack.result is not CmdResult.ACCEPTED:
        daemon = ack.daemon_freshness(freshness)
        raise CommandRefused(
            f"{sent} (freshness {freshness}): refused, {ack.result.name} "
            f"({_REASONS[ack.result]}); the daemon's last accepted freshness is {daemon}"
        )
    say("command", f"{sent}: accepted (freshness {freshness})")
    return 0


_REASONS = {
    CmdResult.BAD_MAC: "another key, or this sender is more than 3840 commands ahead: "
    "--resync takes the daemon's value",
    CmdResult.STALE: "the freshness is at or below the last the daemon accepted",
    CmdResult.RATE_LIMITED: "too many refused commands lately, a flood on the bus; try later",
    CmdResult.NO_KEY: "the daemon has no command key and obeys no command",
    CmdResult.NOT_SAVED: "the daemon could not save the freshness; see its log",
}


def _where_to_go_on(args: argparse.Namespace, daemon: int, sent: int, ack: Ack) -> int | None:
    """The freshness to move the file to before one more try, or None for no retry.

    Behind the daemon (another sender with the key went on): always, it only moves on.
    Far ahead (the daemon cannot rebuild the value): only when told (``--resync``).
    """
    result = ack.result
    if result is CmdResult.STALE and daemon >= sent:
        say("command", f"freshness {sent} is behind the daemon's {daemon}: moved on, sending again")
        return daemon
    if result is CmdResult.BAD_MAC and sent - daemon > FRESHNESS_WINDOW and args.resync:
        say("command", f"freshness {sent} is far ahead of the daemon's {daemon}: --resync")
        return daemon
    return None


def _key(args: argparse.Namespace) -> bytes:
    key = load_key(args.cmd_key_file)
    if key is None:
        raise ConfigError(
            f"no command key: give --cmd-key-file FILE or set ${KEY_ENV} "
            "(or --insecure for a bench daemon started with --insecure-commands)"
        )
    return key


def _frame(
    args: argparse.Namespace, command: Command, key: bytes | None
) -> tuple[can.Message, int]:
    """The frame to send, authenticated with the next freshness value or ICD v1 plain,
    and that value (0 for a plain frame)."""
    mask = corner_mask(args.corners)
    if key is None:
        return command_frame(command, mask, 0 if args.counter is None else args.counter), 0
    freshness = FreshnessFile(args.freshness_file).advance()
    return command_frame(
        command, mask, counter_for(freshness), key=key, freshness=freshness
    ), freshness
