"""Real separate processes over the loopback remote bus (python-can-remote on 127.0.0.1)."""

import csv
import signal

import numpy as np
import pytest

from can_mass.services.gateway import GatewayView
from can_mass.testing import ProgressDeadline
from can_mass.wire.bus import close_bus, open_bus
from tests.support import MASSES, BusProcess, can_mass, free_port, stop, wait_while_working

SPEEDUP = "5"
STALE = ("DEGRADED", "FAULT")


def _remote(url):
    return ["--interface", "remote", "--channel", url]


def _wait_for(proc, text):
    """Read the process's stderr until a line holds ``text``; returns that line.

    No deadline: readline waits for as long as the process lives (slowly, on a loaded
    machine) and returns "" once it has exited.
    """
    while line := proc.stderr.readline():
        if text in line:
            return line
    raise AssertionError(f"{text!r} not seen from {proc.args}: {proc.wait()}")


def _read_while(bus, view, condition, stall_s=60.0):
    """Feed ``view`` from ``bus`` while ``condition(view)``, for as long as frames come."""
    stalled = ProgressDeadline(stall_s)
    while condition(view) and not stalled.expired(view.checker.total.accepted):
        if (m := bus.recv(timeout=0.5)) is not None:
            view.receive(m)


def _stale_for(trace, frames):
    """The corner's last ``frames`` estimates were all stale (its sensor silent)."""
    return len(trace.status) >= frames and all(st in STALE for st in trace.status[-frames:])


def test_simulate_estimate_gateway_as_three_processes(tmp_path):
    out_csv = tmp_path / "gateway.csv"
    with BusProcess() as bus:
        # Held to each corner's mass: the per-corner PCE-ML (the vehicle estimator, the
        # default, is tested in tests/services/test_vehicle_daemon.py and by the demo below).
        est = can_mass(
            "estimate", *_remote(bus.url), "--no-state", "--speedup", SPEEDUP, "--model", "corner"
        )
        gw = can_mass("gateway", *_remote(bus.url), "--format", "csv", "--out", str(out_csv))
        # The test's own look at the bus: when the drive's last estimates have gone out.
        watch_bus, watch = open_bus("remote", bus.url), GatewayView()
        sim = None
        try:
            _wait_for(est, "can-mass estimate:")
            _wait_for(gw, "can-mass gateway: reading estimates")  # its bus is open
            sim = can_mass(
                "simulate",
                *_remote(bus.url),
                "--duration",
                "125",
                "--speedup",
                SPEEDUP,
                "--model",
                "quarter-car",  # the per-corner estimator's world
                "--masses",
                *map(str, MASSES),
                "--seed",
                "7",
            )
            # The drive's end, then 2 s of the daemon re-publishing the stale estimates:
            # the gateway, reading the same frames, has the last fresh ones by then.
            _read_while(watch_bus, watch, lambda v: not all(_stale_for(t, 20) for t in v.traces))
            wait_while_working(sim, est, gw)
            sim_code, _, sim_err = sim.returncode, *sim.communicate()
        finally:
            close_bus(watch_bus)
            est_code, _, est_err = stop(est)
            gw_code, _, gw_err = stop(gw)
            if sim is not None:
                stop(sim)
    assert sim_code == 0, sim_err
    assert est_code == 0 and gw_code == 0, (est_err, gw_err)
    assert "sent 100000 frames" in sim_err
    with open(out_csv, newline="") as f:
        rows = list(csv.DictReader(f))
    for c, name in enumerate(("FL", "FR", "RL", "RR")):
        mine = [r for r in rows if r["corner"] == name]
        # The ICD's 10 Hz over 125 s is 1250 frames; a daemon that falls behind on a loaded
        # machine holds some back (it sends the newest of each message once per cycle), so
        # the count is bounded by the drive's sample time, not by this machine's speed:
        # the rows span the drive, at least one per second of it.
        times = [float(r["time_s"]) for r in mine]
        assert len(mine) >= 125 and min(times) < 10.0 and max(times) >= 120.0, name
        late = [
            float(r["mass_kg"])
            for r in mine
            if float(r["time_s"]) >= 120.0 and r["status"] in ("CONVERGING", "CONVERGED")
        ]
        assert late and all(abs(m / MASSES[c] - 1) < 0.10 for m in late), name


def test_kill_9_and_restart_resumes_from_the_saved_state(tmp_path):
    state = tmp_path / "state.json"
    with BusProcess() as bus:
        gw_bus = open_bus("remote", bus.url)
        view = GatewayView()
        est = can_mass(
            "estimate",
            *_remote(bus.url),
            "--model",
            "corner",  # the quarter-car world's estimator (and its prior centre, 1008 kg)
            "--state",
            str(state),
            "--save-every",
            "0.5",
            "--speedup",
            SPEEDUP,
        )
        est2 = sim = None
        try:
            _wait_for(est, "starting fresh")
            sim = can_mass(
                "simulate",
                *_remote(bus.url),
                "--duration",
                "150",
                "--speedup",
                SPEEDUP,
                "--model",
                "quarter-car",  # the per-corner estimator's world
                "--masses",
                *map(str, MASSES),
                "--seed",
                "3",
            )
            _read_while(gw_bus, view, lambda v: v.traces[0].frames < 700)  # 70 s
            assert view.traces[0].frames >= 700
            before = [tr.mass[-1] for tr in view.traces]
            est.send_signal(signal.SIGKILL)
            est.wait(10)
            n_before = [len(tr.mass) for tr in view.traces]
            est2 = can_mass(
                "estimate",
                *_remote(bus.url),
                "--model",
                "corner",
                "--state",
                str(state),
                "--speedup",
                SPEEDUP,
            )
            line = _wait_for(est2, "can-mass estimate:")
            assert "resumed from" in line, line
            while sim.poll() is None:
                if (m := gw_bus.recv(timeout=0.5)) is not None:
                    view.receive(m)
            # Until the drive's end shows (the sensors fall silent: DEGRADED, then FAULT).
            _read_while(gw_bus, view, lambda v: v.traces[0].status[-1] not in STALE)
        finally:
            close_bus(gw_bus)
            for p in (est, est2, sim):
                if p is not None:
                    stop(p)
    for c, truth in enumerate(MASSES):
        after = view.traces[c].mass[n_before[c]]
        # The first estimate of the restarted daemon is the converged one, not the prior.
        assert after is not None and abs(after - before[c]) < 0.02 * truth
        assert abs(after - 1008.0) > 50 or abs(truth - 1008) < 60
        last = [m for m in view.traces[c].mass if m is not None][-1]
        assert abs(last / truth - 1) < 0.10


@pytest.mark.parametrize("command", ["estimate", "gateway", "simulate", "bus"])
def test_sigterm_stops_every_service_with_exit_0(command, tmp_path):
    with BusProcess() as bus:
        args = {
            "estimate": ["--no-state"],
            "gateway": ["--format", "json"],
            "simulate": ["--duration", "60"],
            "bus": ["--port", "0"],
        }[command]
        bus_args = [] if command == "bus" else _remote(bus.url)
        proc = can_mass(command, *args, *bus_args)
        # Up and running: imports and start-up take seconds on a loaded machine. From the
        # first line of can_mass.cli.main a SIGTERM ends the command with exit 0 (as a
        # KeyboardInterrupt until the service's own stop flag takes over), so no wait on
        # the wall clock is needed past the line that says it runs.
        started = {
            "estimate": "estimator:",
            "gateway": "reading estimates from",
            "simulate": "real time",
        }
        if command == "bus":
            assert "serving" in proc.stdout.readline()
        else:
            _wait_for(proc, started[command])
        assert proc.poll() is None
        proc.send_signal(signal.SIGTERM)
        code, _, err = stop(proc)
    assert code == 0, err


def test_an_unreachable_bus_is_a_one_line_error():
    port = free_port()
    # --connect-timeout 0: one try (the wait of the default 10 s says so on a line of its
    # own first: tests/commands/test_bus_reconnect.py).
    proc = can_mass(
        "estimate", "--no-state", "--connect-timeout", "0", *_remote(f"ws://127.0.0.1:{port}/")
    )
    try:
        wait_while_working(proc)
        _, err = proc.communicate()
    finally:
        stop(proc)
    assert proc.returncode == 1
    assert err.startswith("error: ") and err.strip().count("\n") == 0, err
    assert str(port) in err


def test_demo_runs_end_to_end(tmp_path):
    port = str(free_port())
    proc = can_mass(
        "demo", "--duration", "125", "--speedup", SPEEDUP, "--out", str(tmp_path), "--port", port,
        "--web", "127.0.0.1:0",
    )  # fmt: skip
    try:
        wait_while_working(proc)  # it prints little: its pipes do not fill
        out, err = proc.communicate()
    finally:
        stop(proc)
    assert proc.returncode == 0, out + err
    assert "within 10% from" in out and "total" in out
    assert "live web view: http://127.0.0.1:" in out
    # The banner names the estimator the daemon said it runs (it was hard-coded "PCE, S = 7").
    assert "estimator: the vehicle estimator (--model vehicle): one rigid body" in out
    # The vehicle estimator's total, axle loads and centre of gravity in the closing table.
    assert "front" in out and "rear" in out and "centre of gravity:" in out
    # Frames the gateway missed are explained: held back by the daemon's send pacing.
    # (The view's own "gateway: N estimate frames accepted, ..." lines are the live table's.)
    [lost] = [ln for ln in out.splitlines() if ln.startswith("gateway: ") and "accepted" not in ln]
    assert lost == "gateway: no estimate frame lost" or "the daemon held back" in lost, lost
    assert "lost on the bus" not in lost, lost
    assert (tmp_path / "convergence.png").stat().st_size > 10_000
    report = (tmp_path / "report.html").read_text()  # beside it, the drive report
    assert report.count('<svg class="fig"') == 6 and "<script" not in report
    rows = (tmp_path / "estimates.csv").read_text().splitlines()
    assert rows[0] == "time_s,corner,mass_kg,damping_Nspm,mass_std_kg,status"
    # Every estimate has a mass and a damping; once the drive ends the sensors fall silent and
    # the corners go to FAULT (no values) until the demo stops the daemon.
    last = [r.split(",") for r in rows[1:] if not r.endswith(",FAULT")][-1]
    assert np.isfinite(float(last[2])) and float(last[3]) > 0, last
