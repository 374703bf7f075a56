"""``can-mass gateway``: decode the estimate and diagnostic frames, as a gateway would.

Every frame is checked like any receiver checks it (E2E CRC and counter, length,
range); only accepted frames are shown, and the J1939 weights (VW, CVW) of one source
address. Output: a live table on a terminal, or one JSON object per frame (``--format
json``: statuses by name, values to their DBC resolution), or CSV rows of the corner
estimates with the same columns as ``can-mass replay --out`` (``--format csv``).
The bus delivers only those frames (kernel filters on SocketCAN; ``--filter`` narrows).

A CONVERGED estimate whose 1-sigma is above the converged bound of the ICD (6 %: the fit's
2 % and an uncalibrated profile's 5 % model tolerance, ICD v1.4; ``--converged-max-std`` for a
profile with wider tolerances, or 0.02 where every vehicle is calibrated) is refused and
counted.
With ``--verify-key-file`` (the daemon's ``--sign-key-file``) an estimate is shown only
when its cycle's EstimateAuth MAC is right (ICD v1.3); a wrong one is counted as forged,
a replayed one as stale. Without it the table says the estimates are unauthenticated.
The clocks of daemon and gateway must agree within 5 s (the freshness is the time).
"""

from __future__ import annotations

import argparse
import sys
import threading
from typing import IO

import can

from can_mass.commands._options import (
    add_bus_options,
    add_command_parser,
    add_j1939_options,
    open_bus_from_args,
)
from can_mass.commands._output import open_output, say
from can_mass.errors import ConfigError
from can_mass.services.gateway import CONVERGED_MAX_STD, GatewayView, RecordWriter
from can_mass.services.receive import ReceiveLoop
from can_mass.services.signals import graceful_stop
from can_mass.services.web import (
    DEFAULT_WEB_ADDRESS,
    DEFAULT_WINDOW_S,
    PUSH_S,
    LiveFeed,
    LiveServer,
    parse_address,
)
from can_mass.wire.bus import close_bus
from can_mass.wire.secoc import EstimateVerifier, read_key_file

WEB_DEFAULT = "{}:{}".format(*DEFAULT_WEB_ADDRESS)

EXAMPLES = """\
examples:
  can-mass gateway --interface remote --channel ws://127.0.0.1:54701/
  can-mass gateway -i socketcan -c vcan0 --format json > estimates.jsonl
  can-mass gateway -i remote -c ws://127.0.0.1:54701/ --format csv --duration 60 --out est.csv
  can-mass gateway -i remote -c ws://127.0.0.1:54701/ --web    # open http://127.0.0.1:8765/
  can-mass gateway -i socketcan -c vcan0 --verify-key-file /etc/can-mass/sign.key
"""


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    p = add_command_parser(
        subparsers,
        "gateway",
        __doc__,
        EXAMPLES,
    )
    p.add_argument(
        "--format",
        choices=("table", "json", "csv"),
        default="table",
        help="live table (default), JSON lines, or CSV of the corner estimates",
    )
    p.add_argument("--out", metavar="FILE", default=None, help="write to FILE, not stdout")
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="stop after S seconds (default: run until signalled)",
    )
    p.add_argument(
        "--refresh",
        type=float,
        default=0.5,
        metavar="S",
        help="table refresh period [s] (default 0.5)",
    )
    p.add_argument(
        "--web",
        nargs="?",
        const=WEB_DEFAULT,
        default=None,
        metavar="HOST:PORT",
        help=f"also serve the live web view at HOST:PORT (default {WEB_DEFAULT}: this "
        "machine only; 0.0.0.0:PORT lets the network see it, read-only)",
    )
    p.add_argument(
        "--web-window",
        type=float,
        default=DEFAULT_WINDOW_S,
        metavar="S",
        help=f"sample time [s] of history the web view draws (default {DEFAULT_WINDOW_S:g})",
    )
    p.add_argument(
        "--verify-key-file",
        metavar="FILE",
        default=None,
        help="the estimate signing key (the daemon's --sign-key-file): show only "
        "estimates whose EstimateAuth is right",
    )
    p.add_argument(
        "--converged-max-std",
        type=float,
        default=CONVERGED_MAX_STD,
        metavar="RATIO",
        help="refuse a CONVERGED frame whose MassStd / SprungMass is above this "
        "(default %(default)g, the ICD v1.4 bound: the fit's 2 %% and an uncalibrated "
        "profile's model tolerance; 0.02 where every vehicle is calibrated)",
    )
    add_j1939_options(p, sending=False)
    add_bus_options(p)
    p.set_defaults(func=_do_gateway)


def _do_gateway(args: argparse.Namespace) -> int:
    if not args.refresh > 0:
        raise ConfigError(f"refresh period {args.refresh} s must be > 0")
    if not 0 < args.converged_max_std <= 1:
        raise ConfigError(f"converged std bound {args.converged_max_std} must be in (0, 1]")
    key = (
        None if args.verify_key_file is None else read_key_file(args.verify_key_file, "signing key")
    )
    web = parse_address(args.web) if args.web is not None else None

    def new_view() -> GatewayView:
        # It runs for good: no history (the issue 11 soak saw it grow 19 MB/h).
        return GatewayView(
            args.j1939_source_address,
            keep_history=False,
            verifier=None if key is None else EstimateVerifier(key),
            converged_max_std=args.converged_max_std,
        )

    out: IO[str] = open_output(args.out) if args.out else sys.stdout
    server: LiveServer | None = None
    try:
        view = new_view()
        # The web view decodes with a view of its own: the same checks, its own state.
        feed = LiveFeed(new_view(), args.web_window) if web else None
        bus = open_bus_from_args(args, consumes=view.can_filters())
        # On stderr (stdout is the data): from now on no estimate frame is missed.
        say("gateway", f"reading estimates from {bus.channel_info}")
        try:
            if feed is not None and web is not None:
                server = LiveServer(feed, *web)
                say("gateway", f"live web view at {server.url}")
            with graceful_stop() as stop:
                _serve(bus, view, out, args, stop, feed)
        finally:
            if server is not None:
                server.close()
            close_bus(bus)
    finally:
        if out is not sys.stdout:
            out.close()
    return 0


def _serve(
    bus: can.BusABC,
    view: GatewayView,
    out: IO[str],
    args: argparse.Namespace,
    stop: threading.Event,
    feed: LiveFeed | None = None,
) -> None:
    """Receive until stopped, writing in ``args.format`` (and feeding the web view);
    the table at the end too."""
    live = args.format == "table" and out is sys.stdout and sys.stdout.isatty()
    listeners: list[can.Listener] = [feed] if feed is not None else []
    if args.format == "table":
        loop = ReceiveLoop(bus, [view, *listeners])
        loop.every(args.refresh, lambda now: _draw(out, view, live))
    else:
        loop = ReceiveLoop(bus, [RecordWriter(view, out, args.format), *listeners])
    if feed is not None:
        loop.every(PUSH_S, feed.publish)
    loop.run(stop, args.duration)
    if args.format == "table" and not live:
        out.write(view.render() + "\n")
    out.flush()


def _draw(out: IO[str], view: GatewayView, live: bool) -> None:
    table = view.render()
    out.write("\x1b[H\x1b[2J" + table + "\n" if live else table + "\n\n")
    out.flush()
