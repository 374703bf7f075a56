"""``can-mass demo``: the whole product on one machine, in about a minute.

1. A bus: vcan0 when this Linux host has it, otherwise the loopback remote bus
   (python-can-remote's server on 127.0.0.1, started here).
2. The estimator daemon and the vehicle simulator, as two separate processes.
3. The gateway view, here: the MassEst / VehicleMass / EstimatorDiag frames, decoded.
4. At the end, true against estimated mass per corner and the time each took to come
   within 10 %, a PNG of the convergence and a drive report (report.html, figures inline
   SVG). Everything started is stopped.

With --web the gateway's live web view is served too while the demo runs (open
http://127.0.0.1:8765/ in a browser).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
from pathlib import Path

from can_mass.commands._options import add_command_parser
from can_mass.errors import CanMassError, ConfigError
from can_mass.services.demo import (
    DEFAULT_MASSES,
    DemoRig,
    DemoSettings,
    demo_report,
    final_table,
    lost_frames_line,
    plot_convergence,
    write_traces,
)
from can_mass.services.gateway import GatewayView
from can_mass.services.report import render_report
from can_mass.services.signals import graceful_stop
from can_mass.services.web import DEFAULT_WEB_ADDRESS, LiveFeed, LiveServer, parse_address
from can_mass.wire.bus import DEFAULT_REMOTE_PORT

EXAMPLES = """\
examples:
  can-mass demo
  can-mass demo --duration 300 --speedup 5 --out /tmp/demo
  can-mass demo --interface socketcan --channel vcan0
  can-mass demo --web              # and watch it at http://127.0.0.1:8765/
"""


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    """The demo's options (over 50 lines only because it declares eight of them)."""
    p = add_command_parser(
        subparsers,
        "demo",
        __doc__,
        EXAMPLES,
    )
    p.add_argument(
        "--duration",
        type=float,
        default=180.0,
        metavar="S",
        help="simulated driving [s], at least 120 (default 180)",
    )
    p.add_argument(
        "--speedup",
        type=float,
        default=3.0,
        metavar="K",
        help="times real time (default 3: 180 s of driving in a minute)",
    )
    p.add_argument(
        "--masses",
        type=float,
        nargs=4,
        default=list(DEFAULT_MASSES),
        metavar=("FL", "FR", "RL", "RR"),
        help="true sprung mass per corner [kg]",
    )
    p.add_argument("--seed", type=int, default=7, help="terrain and noise seed (default 7)")
    p.add_argument(
        "--out",
        metavar="DIR",
        default="can-mass-demo",
        help="where the plot, CSV and process logs go (default ./can-mass-demo)",
    )
    p.add_argument(
        "-i",
        "--interface",
        default=None,
        help="use this python-can interface instead (e.g. socketcan)",
    )
    p.add_argument("-c", "--channel", default=None, help="channel for --interface (e.g. vcan0)")
    p.add_argument(
        "--port",
        type=int,
        default=DEFAULT_REMOTE_PORT,
        help=f"port of the loopback remote bus (default {DEFAULT_REMOTE_PORT}; "
        "a free one if taken)",
    )
    p.add_argument(
        "--web",
        nargs="?",
        const="{}:{}".format(*DEFAULT_WEB_ADDRESS),
        default=None,
        metavar="HOST:PORT",
        help="also serve the live web view, as `gateway --web` does (default {}:{})".format(
            *DEFAULT_WEB_ADDRESS
        ),
    )
    p.set_defaults(func=_do_demo)


def _settings(args: argparse.Namespace) -> DemoSettings:
    if not (math.isfinite(args.duration) and args.duration >= 120):
        raise ConfigError(f"demo duration {args.duration} s must be at least 120 s")
    if not (math.isfinite(args.speedup) and 0 < args.speedup <= 20):
        raise ConfigError(f"speedup {args.speedup} must be in (0, 20]")
    out_dir = Path(args.out)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"cannot create {out_dir}: {err.strerror}") from err
    return DemoSettings(
        duration_s=args.duration,
        speedup=args.speedup,
        masses=tuple(args.masses),
        seed=args.seed,
        out_dir=out_dir,
        interface=args.interface,
        channel=args.channel,
        port=args.port,
    )


def _do_demo(args: argparse.Namespace) -> int:
    settings = _settings(args)
    live = sys.stdout.isatty()
    view = GatewayView()
    web = parse_address(args.web) if args.web is not None else None
    feed = LiveFeed() if web is not None else None
    server = LiveServer(feed, *web) if feed is not None and web is not None else None
    with DemoRig(settings) as rig, server or contextlib.nullcontext():
        if server is not None:
            print(f"live web view: {server.url}")
        print(rig.start_bus())
        rig.start_estimator()
        rig.start_simulator()
        masses = " ".join(f"{m:g}" for m in settings.masses)
        print(
            f"simulator: {settings.duration_s:g} s of off-road driving at "
            f"{settings.speedup:g}x real time, true masses {masses} kg; "
            f"estimator: {rig.estimator_description}"
        )
        with graceful_stop() as stop:
            rig.watch(view, stop, lambda v: _draw(v, live), 0.5 if live else 10.0, feed)
        rig.stop_processes()
        held_back = rig.held_back()
    print(lost_frames_line(view, held_back, settings.speedup))
    return _report(view, settings)


def _draw(view: GatewayView, live: bool) -> None:
    t = view.sample_time_s
    if live:
        sys.stdout.write("\x1b[H\x1b[2J" + f"sample time {t:6.1f} s\n" + view.render() + "\n")
    else:
        sys.stdout.write(f"-- sample time {t:.1f} s\n{view.render()}\n")
    sys.stdout.flush()


def _report(view: GatewayView, settings: DemoSettings) -> int:
    """The closing table, the CSV and the plot; exit 0 when every corner is within 10 %."""
    out_dir = settings.out_dir
    table, ok = final_table(view, settings.masses)
    print()
    print(table)
    write_traces(out_dir / "estimates.csv", view)
    png = out_dir / "convergence.png"
    if plot_convergence(png, view, settings.masses):
        print(f"\nplot: {png}")
    else:
        print("\nplot: skipped (pip install 'can-mass[plot]' for matplotlib)")
    report = out_dir / "report.html"
    report.write_text(render_report(demo_report(view, settings)), encoding="utf-8")
    print(f"report: {report}")
    print(f"estimates: {out_dir / 'estimates.csv'}; process logs: {out_dir}")
    if not any(tr.frames for tr in view.traces):
        raise CanMassError(f"no estimate frames were received; see {out_dir}/estimator.log")
    return 0 if ok else 1
