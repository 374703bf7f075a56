"""``can-mass bus``: the loopback remote CAN bus server, in the foreground.

Runs python-can-remote's server on 127.0.0.1 carrying a virtual bus, so that
separate processes on a machine without kernel CAN share one bus, as clients
with --interface remote --channel ws://127.0.0.1:54701/.
"""

from __future__ import annotations

import argparse
import sys

from can_mass.commands._options import add_command_parser
from can_mass.services.bus_server import (
    DEFAULT_CLIENT_QUEUE,
    DEFAULT_SERVER_CHANNEL,
    RemoteBusServer,
)
from can_mass.services.signals import graceful_stop
from can_mass.wire.bus import DEFAULT_REMOTE_PORT

EPILOG = f"""\
examples:
  can-mass bus                     serve a virtual bus at ws://127.0.0.1:{DEFAULT_REMOTE_PORT}/
  can-mass bus --port 0            pick a free port (printed on the first line)
  can-mass simulate --interface remote --channel ws://127.0.0.1:{DEFAULT_REMOTE_PORT}/

Each client gets only the frames its filters ask for (a sender asks for none). A
client that reads too slowly loses the oldest of its --client-queue frames, counted
and logged, never its connection, so it cannot make the server's memory grow.
The server listens on 127.0.0.1 only. It ignores CAN_INTERFACE / CAN_CHANNEL and
python-can config files (those configure its clients). SIGINT or SIGTERM stops it
(exit 0).
"""


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    parser = add_command_parser(
        subparsers,
        "bus",
        __doc__,
        EPILOG,
    )
    parser.add_argument(
        "--port",
        type=int,
        default=DEFAULT_REMOTE_PORT,
        help=f"TCP port on 127.0.0.1 (default {DEFAULT_REMOTE_PORT}; 0 = any free port)",
    )
    # The bus the server carries, not a bus this process is a client of: python-can's
    # client options (and its environment and config files) do not apply here.
    parser.add_argument(
        "-i",
        "--interface",
        default="virtual",
        help="python-can interface of the bus carried (default virtual; e.g. socketcan "
        "to bridge vcan0 to websocket clients)",
    )
    parser.add_argument(
        "-c",
        "--channel",
        default=DEFAULT_SERVER_CHANNEL,
        help=f"channel of the bus carried (default {DEFAULT_SERVER_CHANNEL!r})",
    )
    parser.add_argument(
        "-b", "--bitrate", type=int, default=None, help="bitrate of the bus carried [bit/s]"
    )
    parser.add_argument(
        "--client-queue",
        type=int,
        default=DEFAULT_CLIENT_QUEUE,
        metavar="N",
        help=f"frames queued for a client before its oldest are dropped "
        f"(default {DEFAULT_CLIENT_QUEUE})",
    )
    parser.set_defaults(func=_do_bus)


def _do_bus(args: argparse.Namespace) -> int:
    kwargs = {} if args.bitrate is None else {"bitrate": args.bitrate}
    server = RemoteBusServer(
        args.port,
        interface=args.interface,
        channel=args.channel,
        client_queue=args.client_queue,
        **kwargs,
    )
    with graceful_stop() as stop, server:
        print(
            f"can-mass bus: serving {args.interface} channel {args.channel!r} at {server.url}"
            f" (clients: --interface remote --channel {server.url}); Ctrl-C stops",
            flush=True,
        )
        while not stop.wait(0.5):
            pass
        print(
            f"can-mass bus: stopping ({server.dropped_frames} frames dropped for clients "
            "that read too slowly)",
            file=sys.stderr,
            flush=True,
        )
    return 0
