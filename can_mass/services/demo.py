"""``can-mass demo``: the whole product on one machine, in about a minute.

1. A bus: vcan0 when this Linux host has it, otherwise the loopback remote bus
   (python-can-remote's server on 127.0.0.1, started here).
2. The estimator daemon and the vehicle simulator, as two separate processes.
3. The gateway view, here: the MassEst / VehicleMass / EstimatorDiag frames, decoded.
4. At the end, true against estimated mass per corner and the time each took to come
   within 10 %, and a PNG of the convergence. Everything started is stopped.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import IO

from can_mass.errors import BusError, CanMassError, ConfigError
from can_mass.wire.bus import (
    BUS_FAULTS,
    DEFAULT_REMOTE_PORT,
    RemoteBusServer,
    close_bus,
    open_bus,
)
from can_mass.wire.dbc import CORNERS

from ._signals import graceful_stop
from .gateway import CSV_HEADER, GatewayView

DEFAULT_MASSES = (803.0, 880.0, 1100.0, 1250.0)
EXAMPLES = """\
examples:
  can-mass demo
  can-mass demo --duration 300 --speedup 5 --out /tmp/demo
  can-mass demo --interface socketcan --channel vcan0
"""


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "demo",
        help="simulator + estimator + gateway on a bus, sped up: the whole product in a minute",
        description=__doc__,
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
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
    p.set_defaults(func=run)


def vcan0_available() -> bool:
    """True on a Linux host where vcan0 exists and SocketCAN can open it."""
    if not Path("/sys/class/net/vcan0").exists():
        return False
    try:
        bus = open_bus("socketcan", "vcan0")
    except BusError:
        return False
    close_bus(bus)
    return True


def time_within(
    times: Sequence[float], masses: Sequence[float | None], truth: float, tol: float = 0.10
) -> float | None:
    """First time after which every estimate stays within ``tol`` of ``truth``."""
    last_out = None
    for i, m in enumerate(masses):
        if m is None or abs(m / truth - 1.0) > tol:
            last_out = i
    if last_out is None:
        return times[0] if times else None
    if last_out + 1 >= len(times):
        return None
    return times[last_out + 1]


def _spawn(argv: list[str], log: Path) -> subprocess.Popen[bytes]:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    with open(log, "wb") as f:
        return subprocess.Popen(
            [sys.executable, "-m", "can_mass", *argv],
            stdout=f,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=env,
        )


def _stop(proc: subprocess.Popen[bytes] | None, timeout: float = 10.0) -> None:
    if proc is None or proc.poll() is not None:
        return
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def _wait_for_line(path: Path, text: str, proc: subprocess.Popen[bytes], timeout: float) -> None:
    """Wait until the process has written ``text`` to its log (it has opened the bus)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text(errors="replace"):
            return
        if proc.poll() is not None:
            raise CanMassError(f"process exited early (code {proc.returncode}); see {path}")
        time.sleep(0.05)
    raise CanMassError(f"process did not start within {timeout:g} s; see {path}")


FRESH = ("CONVERGING", "CONVERGED", "HOLD")


def final_table(view: GatewayView, truths: Sequence[float]) -> tuple[str, bool]:
    """The closing table, and whether every corner ended within 10 %.

    The estimate shown is the last one published with a fresh status: once the
    simulator has stopped, the daemon re-publishes its estimates as stale (DEGRADED).
    """
    header = (
        f"{'corner':<7}{'true kg':>9}{'estimate kg':>13}{'+/- kg':>8}{'error':>8}"
        f"{'within 10% from':>17}{'CONVERGED at':>14}"
    )
    rows = [header]
    all_ok = True
    tot_true = tot_est = 0.0
    for c, name in enumerate(CORNERS):
        tr = view.traces[c]
        truth = truths[c]
        tot_true += truth
        fresh = [i for i, st in enumerate(tr.status) if st in FRESH and tr.mass[i] is not None]
        if not fresh:
            all_ok = False
            rows.append(f"{name:<7}{truth:>9.1f}{'n/a':>13}")
            continue
        last = float(tr.mass[fresh[-1]])  # type: ignore[arg-type]
        std = tr.std[fresh[-1]] or 0.0
        tot_est += last
        err = last / truth - 1.0
        t10 = time_within([tr.times[i] for i in fresh], [tr.mass[i] for i in fresh], truth)
        conv = next((tr.times[i] for i, st in enumerate(tr.status) if st == "CONVERGED"), None)
        all_ok &= abs(err) <= 0.10
        rows.append(
            f"{name:<7}{truth:>9.1f}{last:>13.1f}{std:>8.1f}{100 * err:>+7.1f}%"
            f"{'never' if t10 is None else f'{t10:.1f} s':>17}"
            f"{'never' if conv is None else f'{conv:.1f} s':>14}"
        )
    if tot_est:
        rows.append(
            f"{'total':<7}{tot_true:>9.1f}{tot_est:>13.1f}{'':>8}"
            f"{100 * (tot_est / tot_true - 1):>+7.1f}%"
        )
    return "\n".join(rows), all_ok


def write_traces(path: Path, view: GatewayView) -> None:
    with open(path, "w", encoding="utf-8", newline="") as f:
        w = csv.writer(f)
        w.writerow(CSV_HEADER)
        for c, name in enumerate(CORNERS):
            tr = view.traces[c]
            for t, m, s, st in zip(tr.times, tr.mass, tr.std, tr.status, strict=True):
                w.writerow(
                    [
                        f"{t:.3f}",
                        name,
                        "" if m is None else f"{m:.1f}",
                        "",
                        "" if s is None else f"{s:.1f}",
                        st,
                    ]
                )


def plot_convergence(path: Path, view: GatewayView, truths: Sequence[float]) -> bool:
    """PNG of each corner's mass estimate against sample time; False without matplotlib."""
    try:
        import matplotlib  # noqa: PLC0415  (optional extra: can-mass[plot])

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt  # noqa: PLC0415
    except ImportError:
        return False
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), dpi=100, sharex=True)
    for c, (name, ax) in enumerate(zip(CORNERS, axes.ravel(), strict=True)):
        tr = view.traces[c]
        keep = [i for i, m in enumerate(tr.mass) if m is not None]
        t = [tr.times[i] for i in keep]
        m = [float(tr.mass[i]) for i in keep]  # type: ignore[arg-type]
        s = [float(tr.std[i] or 0.0) for i in keep]
        truth = truths[c]
        ax.axhspan(truth * 0.9, truth * 1.1, color="tab:green", alpha=0.12, label="true +/-10 %")
        ax.axhline(truth, color="black", ls="--", lw=1.2, label=f"true {truth:g} kg")
        ax.fill_between(
            t,
            [a - b for a, b in zip(m, s, strict=True)],
            [a + b for a, b in zip(m, s, strict=True)],
            color="tab:blue",
            alpha=0.25,
            label="estimate +/-1 sigma (MassStd)",
        )
        ax.plot(t, m, color="tab:blue", lw=1.4, label="estimate (MassEst)")
        ax.set_ylim(truth * 0.7, truth * 1.3)
        ax.set_title(f"{name}", loc="left")
        ax.set_ylabel("sprung mass [kg]")
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("sample time [s]")
    axes[0, 0].legend(loc="lower right", fontsize=8)
    fig.suptitle("can-mass demo: PCE sprung-mass estimates decoded from the CAN bus")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return True


def run(args: argparse.Namespace) -> int:
    if not (math.isfinite(args.duration) and args.duration >= 120):
        raise ConfigError(f"demo duration {args.duration} s must be at least 120 s")
    if not (math.isfinite(args.speedup) and 0 < args.speedup <= 20):
        raise ConfigError(f"speedup {args.speedup} must be in (0, 20]")
    out_dir = Path(args.out)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"cannot create {out_dir}: {err.strerror}") from err
    state = out_dir / "estimator-state.json"
    state.unlink(missing_ok=True)  # a demo starts from the prior
    say = print
    server: RemoteBusServer | None = None
    estimator = simulator = None
    bus = None
    try:
        if args.interface:
            interface, channel = args.interface, args.channel
        elif vcan0_available():
            interface, channel = "socketcan", "vcan0"
        else:
            try:
                server = RemoteBusServer(port=args.port).start()
            except BusError:
                server = RemoteBusServer(port=0).start()
            interface, channel = "remote", server.url
        say(
            f"bus: {interface} {channel}"
            + (" (loopback remote bus started here)" if server else "")
        )
        bus_args = ["--interface", interface]
        if channel is not None:  # else python-can's configuration supplies it
            bus_args += ["--channel", str(channel)]
        estimator = _spawn(
            ["estimate", *bus_args, "--state", str(state), "--save-every", "2"],
            out_dir / "estimator.log",
        )
        _wait_for_line(out_dir / "estimator.log", "can-mass estimate:", estimator, 30.0)
        bus = open_bus(interface, channel)
        masses = [f"{m:g}" for m in args.masses]
        simulator = _spawn(
            [
                "simulate",
                *bus_args,
                "--duration",
                f"{args.duration:g}",
                "--speedup",
                f"{args.speedup:g}",
                "--masses",
                *masses,
                "--seed",
                str(args.seed),
            ],
            out_dir / "simulator.log",
        )
        say(
            f"simulator: {args.duration:g} s of off-road driving at {args.speedup:g}x real time, "
            f"true masses {' '.join(masses)} kg; estimator: the paper's PCE, S = 7"
        )
        view = GatewayView()
        live = sys.stdout.isatty()
        _gateway_loop(bus, view, simulator, sys.stdout, live)
        _stop(estimator)
        _stop(simulator)
        table, ok = final_table(view, args.masses)
        say("")
        say(table)
        write_traces(out_dir / "estimates.csv", view)
        png = out_dir / "convergence.png"
        if plot_convergence(png, view, args.masses):
            say(f"\nplot: {png}")
        else:
            say("\nplot: skipped (pip install 'can-mass[plot]' for matplotlib)")
        say(f"estimates: {out_dir / 'estimates.csv'}; process logs: {out_dir}")
        if not any(tr.frames for tr in view.traces):
            raise CanMassError(f"no estimate frames were received; see {out_dir}/estimator.log")
        return 0 if ok else 1
    finally:
        _stop(simulator)
        _stop(estimator)
        if bus is not None:
            close_bus(bus)
        if server is not None:
            server.stop()


def _gateway_loop(
    bus: object, view: GatewayView, simulator: subprocess.Popen[bytes], out: IO[str], live: bool
) -> None:
    """Show the gateway view until the simulator has finished (plus a short grace)."""
    last_draw = 0.0
    done_at: float | None = None
    with graceful_stop() as stop:
        try:
            while not stop.is_set():
                msg = bus.recv(timeout=0.05)  # type: ignore[attr-defined]
                if msg is not None:
                    view.receive(msg)
                now = time.monotonic()
                if done_at is None and simulator.poll() is not None:
                    done_at = now
                if done_at is not None and now - done_at > 1.5:
                    break
                if now - last_draw >= (0.5 if live else 10.0):
                    last_draw = now
                    t = max((tr.frames for tr in view.traces), default=0) * 0.1
                    if live:
                        out.write(
                            "\x1b[H\x1b[2J" + f"sample time {t:6.1f} s\n" + view.render() + "\n"
                        )
                    else:
                        out.write(f"-- sample time {t:.1f} s\n{view.render()}\n")
                    out.flush()
        except BUS_FAULTS as err:
            raise BusError(f"bus fault in the gateway view: {err}") from err
