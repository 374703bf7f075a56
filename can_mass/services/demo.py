"""The demo's orchestration (``can-mass demo``, :mod:`can_mass.commands.demo`).

:class:`DemoRig` starts a bus (vcan0 when the host has it, else a loopback remote bus
here), the estimator daemon and the simulator as separate processes, feeds a gateway
view from the bus until the simulator is done, and stops everything it started. The
closing table, the CSV of the traces and the convergence plot are made from that view.
"""

from __future__ import annotations

import csv
import importlib.util
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Self

import can

from can_mass.core.state import AcceptedFreshnessFile
from can_mass.errors import BusError, CanMassError
from can_mass.services.bus_server import RemoteBusServer
from can_mass.services.gateway import CSV_HEADER, CornerTrace, GatewayView, csv_row
from can_mass.services.receive import ReceiveLoop
from can_mass.services.report import DRAWN_STATUSES, TOTAL, DriveReport, Trace
from can_mass.services.web import PUSH_S, LiveFeed
from can_mass.vehicles import VehicleProfile
from can_mass.wire.bus import close_bus, open_bus
from can_mass.wire.dbc import CORNERS
from can_mass.wire.secoc import write_new_key

DEFAULT_MASSES = (803.0, 880.0, 1100.0, 1250.0)
#: Seconds the gateway view goes on after the simulator has finished.
GRACE_S = 1.5
#: What ``can-mass estimate`` says first, once its bus is open: which estimator runs.
ESTIMATOR_LINE = "can-mass estimate: estimator: "


@dataclass(frozen=True)
class DemoSettings:
    """What the demo runs: simulated driving [s], speed-up, true masses [kg], seed."""

    duration_s: float
    speedup: float
    masses: tuple[float, ...]
    seed: int
    out_dir: Path
    interface: str | None = None
    channel: str | None = None
    port: int = 54701
    #: ``--vehicle`` of both processes, and the estimator's ``--model`` (None: its default).
    vehicle: str = "hmmwv"
    model: str | None = None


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


class DemoRig:
    """The bus, the daemon and the simulator of one demo run; stops them all on exit."""

    def __init__(self, settings: DemoSettings) -> None:
        self.settings = settings
        self.server: RemoteBusServer | None = None
        self.estimator: subprocess.Popen[bytes] | None = None
        self.simulator: subprocess.Popen[bytes] | None = None
        self.bus: can.BusABC | None = None
        self.interface: str | None = settings.interface
        self.channel: str | None = settings.channel
        self.estimator_description = ""

    def start_bus(self) -> str:
        """vcan0, the given interface, or a loopback remote bus; says which."""
        if self.interface is None:
            if vcan0_available():
                self.interface, self.channel = "socketcan", "vcan0"
            else:
                try:
                    self.server = RemoteBusServer(port=self.settings.port).start()
                except BusError:
                    self.server = RemoteBusServer(port=0).start()
                self.interface, self.channel = "remote", self.server.url
        started = " (loopback remote bus started here)" if self.server else ""
        return f"bus: {self.interface} {self.channel}{started}"

    @property
    def _bus_args(self) -> list[str]:
        args = ["--interface", str(self.interface)]
        if self.channel is not None:  # else python-can's configuration supplies it
            args += ["--channel", str(self.channel)]
        return args

    def start_estimator(self) -> None:
        """The daemon, from the prior (its state file is removed first)."""
        out = self.settings.out_dir
        state = out / "estimator-state.json"
        state.unlink(missing_ok=True)
        log = out / "estimator.log"
        argv = ["estimate", *self._bus_args, "--state", str(state), "--save-every", "2"]
        if importlib.util.find_spec("cryptography") is not None:
            # A key of its own, as in production: the daemon obeys only commands signed
            # with it (`can-mass command --cmd-key-file <out>/cmd.key`, ICD v1.2).
            key = out / "cmd.key"
            key.unlink(missing_ok=True)
            argv += ["--cmd-key-file", str(write_new_key(key))]
            # A key no sender has used yet: its accepted freshness starts at 0 (ICD v1.3).
            AcceptedFreshnessFile(out / "estimator-state.cmd-freshness.json").save(0)
        # The simulator runs sped up: so may the estimate frames.
        argv += ["--speedup", f"{self.settings.speedup:g}", "--vehicle", self.settings.vehicle]
        if self.settings.model is not None:
            argv += ["--model", self.settings.model]
        self.estimator = _spawn(argv, log)
        _wait_for_line(log, ESTIMATOR_LINE, self.estimator, 30.0)
        said = log.read_text(errors="replace").split(ESTIMATOR_LINE, 1)[1]
        #: Which estimator the daemon runs, as it said when it started (its first line).
        self.estimator_description = said.splitlines()[0].strip()

    def start_simulator(self) -> None:
        """The gateway's bus, then the simulator (so the view misses no frame)."""
        s = self.settings
        # What a gateway view decodes (kernel filters on vcan0).
        self.bus = open_bus(self.interface, self.channel, consumes=GatewayView().can_filters())
        argv = [
            "simulate",
            *self._bus_args,
            "--duration",
            f"{s.duration_s:g}",
            "--speedup",
            f"{s.speedup:g}",
            # The world the estimator's model is made for: one body on four suspensions for
            # the vehicle estimator (the default), four quarter cars for the per-corner
            # ones, which read a full vehicle 20-26 % heavy (the baseline of issue 18).
            "--model",
            "quarter-car" if s.model == "corner" else "full",
            "--masses",
            *(f"{m:g}" for m in s.masses),
            "--seed",
            str(s.seed),
            "--vehicle",
            s.vehicle,
        ]
        self.simulator = _spawn(argv, s.out_dir / "simulator.log")

    def watch(
        self,
        view: GatewayView,
        stop: threading.Event,
        on_draw: Callable[[GatewayView], None],
        draw_every_s: float,
        feed: LiveFeed | None = None,
    ) -> None:
        """Feed ``view`` (and the web view's ``feed``) until the simulator has finished
        (plus :data:`GRACE_S`)."""
        assert self.bus is not None and self.simulator is not None
        simulator = self.simulator
        done_at: list[float] = []

        def simulator_done(now: float) -> None:
            if not done_at and simulator.poll() is not None:
                done_at.append(now)
            if done_at and now - done_at[0] > GRACE_S:
                stop.set()

        loop = ReceiveLoop(self.bus, [view] if feed is None else [view, feed])
        if feed is not None:
            loop.every(PUSH_S, feed.publish)
        loop.every(0.0, simulator_done)
        loop.every(draw_every_s, lambda now: on_draw(view))
        loop.run(stop)

    def stop_processes(self) -> None:
        _stop(self.estimator)
        _stop(self.simulator)

    def held_back(self) -> int | None:
        """Frames the stopped daemon held back and replaced by newer ones (its exit line
        says how many), or None if it did not say."""
        log = self.settings.out_dir / "estimator.log"
        said = re.findall(r"sent, (\d+) held back", log.read_text(errors="replace"))
        return int(said[-1]) if said else None

    def close(self) -> None:
        """Stop everything started; safe to call twice."""
        _stop(self.simulator)
        _stop(self.estimator)
        if self.bus is not None:
            close_bus(self.bus)
            self.bus = None
        if self.server is not None:
            self.server.stop()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


FRESH = DRAWN_STATUSES  # the statuses whose values are estimates


def fresh_points(trace: CornerTrace) -> list[int]:
    """Indices of ``trace`` that are estimates: published with a value and a fresh status.

    Not INIT (nothing learnt yet: no value), DEGRADED (a stale or out-of-prior value,
    and the daemon's re-publishing once the drive is over) or FAULT: the closing table
    and the plot show only these as the estimate.
    """
    return [i for i, st in enumerate(trace.status) if st in FRESH and trace.mass[i] is not None]


def final_rows(view: GatewayView, truths: Sequence[float]) -> list[dict[str, Any]]:
    """Per corner: the true mass, the last estimate published with a fresh status (once the
    simulator has stopped, the daemon re-publishes its estimates as stale, DEGRADED) and
    its 1-sigma [kg], the error [%], when it came within 10 % for good and first CONVERGED
    [s of sample time]; None where there is none."""
    rows: list[dict[str, Any]] = []
    for c, name in enumerate(CORNERS):
        tr = view.traces[c]
        truth = truths[c]
        fresh = fresh_points(tr)
        last = float(tr.mass[fresh[-1]]) if fresh else None  # type: ignore[arg-type]
        conv = next((tr.times[i] for i, st in enumerate(tr.status) if st == "CONVERGED"), None)
        within = [tr.mass[i] for i in fresh]
        rows.append(
            {
                "corner": name,
                "true kg": truth,
                "estimate kg": last,
                "+/- kg": (tr.std[fresh[-1]] or 0.0) if fresh else None,
                "error %": None if last is None else 100 * (last / truth - 1.0),
                "within 10% from s": time_within([tr.times[i] for i in fresh], within, truth)
                if fresh
                else None,
                "CONVERGED at s": conv,
            }
        )
    return rows


def final_table(view: GatewayView, truths: Sequence[float]) -> tuple[str, bool]:
    """The closing table of :func:`final_rows`, and whether every corner ended within 10 %."""
    header = (
        f"{'corner':<7}{'true kg':>9}{'estimate kg':>13}{'+/- kg':>8}{'error':>8}"
        f"{'within 10% from':>17}{'CONVERGED at':>14}"
    )
    lines = [header]
    all_ok = True
    tot_true = tot_est = 0.0

    def when(t: float | None) -> str:
        return "never" if t is None else f"{t:.1f} s"

    for row in final_rows(view, truths):
        tot_true += row["true kg"]
        if row["estimate kg"] is None:
            all_ok = False
            lines.append(f"{row['corner']:<7}{row['true kg']:>9.1f}{'n/a':>13}")
            continue
        tot_est += row["estimate kg"]
        all_ok &= abs(row["error %"]) <= 10.0
        lines.append(
            f"{row['corner']:<7}{row['true kg']:>9.1f}{row['estimate kg']:>13.1f}"
            f"{row['+/- kg']:>8.1f}{row['error %']:>+7.1f}%"
            f"{when(row['within 10% from s']):>17}{when(row['CONVERGED at s']):>14}"
        )
    if view.body:
        lines += _body_rows(view, tot_true, truths)
    elif tot_est:
        lines.append(
            f"{'total':<7}{tot_true:>9.1f}{tot_est:>13.1f}{'':>8}"
            f"{100 * (tot_est / tot_true - 1):>+7.1f}%"
        )
    return "\n".join(lines), all_ok


def demo_report(view: GatewayView, settings: DemoSettings) -> DriveReport:
    """The demo's drive report: the traces the gateway view kept, the true masses, the
    daemon's last EstimatorDiag counters, the closing table's rows."""
    traces = [
        Trace.from_points(name, tr.times, tr.mass, tr.std, tr.status)
        for name, tr in zip(CORNERS, view.traces, strict=True)
    ]
    vt = view.vehicle_trace
    traces.append(Trace.from_points(TOTAL, vt.times, vt.mass, vt.std, vt.status))
    truths = dict(zip(CORNERS, settings.masses, strict=True))
    truths[TOTAL] = sum(settings.masses)
    masses = " ".join(f"{m:g}" for m in settings.masses)
    about = (
        f"{settings.duration_s:g} s of simulated off-road driving at {settings.speedup:g}x "
        f"real time, seed {settings.seed}, true masses {masses} kg; the estimates as the "
        "gateway decoded them from the bus"
    )
    summary = [
        {k: v for k, v in row.items() if k != "within 10% from s"}
        for row in final_rows(view, settings.masses)
    ]
    return DriveReport("can-mass demo", traces, dict(view.diag), summary, truths, [about])


def lost_frames_line(view: GatewayView, held_back: int | None, speedup: float) -> str:
    """Why the gateway counted frames as lost: the daemon's send pacing held them back.

    Each message goes out at most ``speedup`` times per ICD cycle. A daemon that falls
    behind the sped-up stream (a loaded machine: the Overruns counter) catches up with
    several estimates at once; the newest of each message goes out and the others are
    never sent, which receivers see as counter jumps (can_mass/services/pacing.py).
    """
    lost = view.checker.total.lost
    if lost == 0:
        return "gateway: no estimate frame lost"
    if held_back is None:
        return f"gateway: {lost} estimate frames lost (the daemon did not say what it held back)"
    overruns = view.diag.get("Overruns", 0)
    why = (
        f"gateway: {lost} estimate frames counted lost: the daemon held back {held_back} "
        f"(it fell behind the {speedup:g}x stream, Overruns {overruns}, and sent the newest "
        "estimate of each message at most once per ICD cycle, never the ones it replaced)"
    )
    return why if lost <= held_back else f"{why}; {lost - held_back} lost on the bus"


def corner_truths(settings: DemoSettings, body: bool) -> tuple[float, ...]:
    """What each corner truly carries in the demo's drive [kg], FL FR RL RR.

    The simulator's body has the total and the centroid of ``--masses``; with the vehicle
    estimator (``body``) a corner's truth is the static load that body puts on it
    (``VehicleProfile.static_corner_loads``), which splits each axle left and right by the
    CG and so differs from the masses given; per corner, the masses themselves.
    """
    if not body:
        return settings.masses
    profile = VehicleProfile.load(settings.vehicle)
    total = sum(settings.masses)
    positions = profile.corner_positions()
    a = -sum(m * x for m, (x, _) in zip(settings.masses, positions, strict=True)) / total
    e = sum(m * y for m, (_, y) in zip(settings.masses, positions, strict=True)) / total
    return profile.static_corner_loads(total, a, e)


def _body_rows(view: GatewayView, total: float, truths: Sequence[float]) -> list[str]:
    """The vehicle estimator's total and axle loads against the truth, and its CG."""
    rows = []
    # The last learned values: once the drive ends the sensors fall silent and the body goes
    # to FAULT (no values) until the demo stops the daemon.
    v = view.fresh.get("VehicleMass", view.vehicle or {})
    axles = view.fresh.get("AxleLoad", view.body.get("AxleLoad", {}))
    for name, truth, est, std in (
        ("total", total, v.get("TotalMass"), v.get("TotalMassStd")),
        ("front", truths[0] + truths[1], axles.get("FrontAxleLoad"), axles.get("FrontAxleLoadStd")),
        ("rear", truths[2] + truths[3], axles.get("RearAxleLoad"), axles.get("RearAxleLoadStd")),
    ):
        if est is None:
            rows.append(f"{name:<7}{truth:>9.1f}{'n/a':>13}")
            continue
        rows.append(
            f"{name:<7}{truth:>9.1f}{float(est):>13.1f}{float(std or 0.0):>8.1f}"
            f"{100 * (float(est) / truth - 1):>+7.1f}%"
        )
    cg = view.fresh.get("VehicleCg", view.body.get("VehicleCg", {}))
    if cg.get("CgFromFront") is not None:
        rows.append(
            f"centre of gravity: {cg['CgFromFront']:.3f} +/- {cg.get('CgFromFrontStd') or 0:.3f} "
            f"m behind the front axle, {cg['CgLateral']:+.3f} m left of centre"
        )
    return rows


def write_traces(path: Path, view: GatewayView) -> None:
    """Every corner's history as rows of :data:`CSV_HEADER`, as the gateway writes them."""
    with open(path, "w", encoding="utf-8", newline="") as f:
        w = csv.writer(f)
        w.writerow(CSV_HEADER)
        for c in range(len(CORNERS)):
            tr = view.traces[c]
            rows = zip(tr.times, tr.mass, tr.damping, tr.std, tr.status, strict=True)
            for t, m, d, s, st in rows:
                values = {"SprungMass": m, "Damping": d, "MassStd": s, "EstStatus": st}
                w.writerow(csv_row(t, c, values))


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
        keep = fresh_points(tr)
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
