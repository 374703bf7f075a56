"""Soak: the bus server, the daemon, the simulator and a gateway as real processes for an hour.

    python tools/soak.py                    # 60 min at 4 corners x 200 Hz, real time
    python tools/soak.py --minutes 5        # a shorter look
    python tools/soak.py --minutes 2.5 --warmup 1 --every 10 --storm   # issue 21's storm

``--storm [RATE]``: after the warm-up, a separate process floods the bus with RATE
(default 20 000) frames/s of IDs none of can-mass takes, for ``--storm-seconds`` (60).
Then the soak also fails when the simulator or the daemon lost its bus (it says
"reconnecting") or a corner's CONVERGED estimate strayed more than 1 % from the true
mass during the storm; it prints the rate the storm reached (a loaded machine may
not reach RATE: the bus server's TCP back-pressure slows the sender).

Every minute one line per process (RSS [MB], CPU [% of one core] over the minute) and the
daemon's own stats line (`can-mass estimate --stats-every 60`: frames, the latency from
the sensor frame that completed a sample to its estimate frames, median / p99 / max over
the minute, and the EstimatorDiag counters). At the end: each process's RSS growth from
the end of the warm-up to the end, per hour. Exit 1 when a process died or the daemon's
or the bus server's RSS grew by 5 MB/h or more (issue 11's bound).
"""

from __future__ import annotations

import argparse
import csv
import math
import multiprocessing
import os
import random
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from can_mass.wire.dbc import CORNERS, MESSAGE_IDS  # noqa: E402
from tests.support import can_mass as _can_mass  # noqa: E402  (this checkout, as a process)

PAGE_TICKS = os.sysconf("SC_CLK_TCK")
#: RSS growth [MB/h] above which the soak fails (issue 11).
MAX_GROWTH_MB_PER_H = 5.0
#: Minutes after the warm-up below which the RSS growth is shown but not judged.
MIN_JUDGED_MIN = 10.0


def rss_mb(pid: int) -> float:
    """Resident set size [MB] of a process, from /proc."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process, from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / PAGE_TICKS


class Lines(threading.Thread):
    """Keeps every line a process writes on a stream (its stats lines, its last words)."""

    def __init__(self, stream) -> None:  # type: ignore[no-untyped-def]
        super().__init__(daemon=True)
        self.stream = stream
        self.lines: list[str] = []
        self.start()

    def run(self) -> None:
        for line in self.stream:
            self.lines.append(line.rstrip("\n"))

    def last(self, text: str) -> str | None:
        return next((line for line in reversed(self.lines) if text in line), None)


def _stop(proc: subprocess.Popen[str]) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(30)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


def _growth_per_hour(samples: list[tuple[float, float]]) -> float:
    """Least-squares slope of RSS [MB] against time [s], in MB per hour."""
    n = len(samples)
    if n < 2:
        return float("nan")
    mt = sum(t for t, _ in samples) / n
    mr = sum(r for _, r in samples) / n
    var = sum((t - mt) ** 2 for t, _ in samples)
    cov = sum((t - mt) * (r - mr) for t, r in samples)
    return 3600.0 * cov / var if var else float("nan")


#: IDs can-mass takes or sends: the storm is every other 11-bit ID.
_OURS = frozenset(MESSAGE_IDS.values())
#: Frames per websocket write of the storm sender.
_STORM_BATCH = 100
#: Largest error [%] of a CONVERGED estimate during the storm (issue 21).
MAX_STORM_ERROR_PCT = 1.0


def storm_frames(seed: int, count: int) -> bytes:
    """``count`` websocket frames, as a client sends them, of CAN frames of IDs that are
    not ours with random data: python-can-remote's binary message (type 1, timestamp,
    ID, DLC, flags, data), masked with a zero key (which leaves the bytes as they are)."""
    rng = random.Random(seed)
    foreign = [fid for fid in range(0x800) if fid not in _OURS]
    out = bytearray()
    for _ in range(count):
        data = rng.randbytes(8)
        payload = b"\x01" + struct.pack(">dIBB", 0.0, rng.choice(foreign), 8, 0) + data
        out += bytes([0x82, 0x80 | len(payload)]) + b"\0\0\0\0" + payload
    return bytes(out)


def _storm(url: str, rate: float, seconds: float, sent: Any, elapsed: Any) -> None:
    """The storm sender (a process of its own): batches of :func:`storm_frames` written
    straight to the client's socket against absolute deadlines; ``sent.value``: frames
    written so far, ``elapsed.value``: in that many seconds."""
    from can_mass.wire.bus import NO_FRAMES, close_bus, open_bus  # noqa: PLC0415

    bus = open_bus("remote", url, consumes=NO_FRAMES)
    ws = bus.remote_protocol._ws
    batches = [storm_frames(seed, _STORM_BATCH) for seed in range(16)]
    period = _STORM_BATCH / rate
    t0 = time.monotonic()
    k = 0
    try:
        while (now := time.monotonic()) - t0 < seconds:
            due = t0 + k * period
            if now < due:
                time.sleep(due - now)
            with ws._send_lock:
                ws.socket.sendall(batches[k % len(batches)])
            k += 1
            sent.value = k * _STORM_BATCH
            elapsed.value = time.monotonic() - t0
    finally:
        close_bus(bus)


def _storm_errors(csv_path: Path, masses: list[float], t0: float, t1: float) -> list[float]:
    """Per corner, the largest |error| [%] of its CONVERGED estimates with sample time in
    [t0, t1] (nan: none)."""
    worst = [float("nan")] * 4
    with open(csv_path, newline="") as f:
        for row in csv.DictReader(f):
            t = float(row["time_s"])
            if not t0 <= t <= t1 or row["status"] != "CONVERGED" or not row["mass_kg"]:
                continue
            c = CORNERS.index(row["corner"])
            err = 100.0 * abs(float(row["mass_kg"]) - masses[c]) / masses[c]
            worst[c] = err if math.isnan(worst[c]) else max(worst[c], err)
    return worst


def soak(  # noqa: C901, PLR0912, PLR0915
    minutes: float,
    warmup_min: float,
    every_s: float,
    storm_rate: float | None = None,
    storm_s: float = 60.0,
) -> int:
    """Run it all (over 50 lines: a script that starts four processes and reports)."""
    with tempfile.TemporaryDirectory(prefix="can-mass-soak-") as tmp:
        bus = _can_mass("bus", "--port", "0")
        first = bus.stdout.readline()  # type: ignore[union-attr]
        url = first.split(" at ", 1)[1].split()[0]
        remote = ["--interface", "remote", "--channel", url]
        est = _can_mass(
            "estimate", *remote, "--state", f"{tmp}/state.json", "--stats-every", f"{every_s:g}"
        )
        est_err = Lines(est.stderr)
        gw = _can_mass("gateway", *remote, "--format", "csv", "--out", f"{tmp}/gateway.csv")
        Lines(gw.stderr)
        time.sleep(3.0)
        duration = minutes * 60.0
        sim = _can_mass("simulate", *remote, "--duration", f"{duration + 60:g}", "--seed", "11")
        sim_err = Lines(sim.stderr)
        procs = {"bus": bus, "estimate": est, "simulate": sim, "gateway": gw}
        bus_err = Lines(bus.stderr)
        storm: multiprocessing.Process | None = None
        storm_sent = multiprocessing.Value("q", 0)
        storm_elapsed = multiprocessing.Value("d", 0.0)
        storm_over = False
        storm_window = (warmup_min * 60.0, warmup_min * 60.0 + storm_s)
        rss: dict[str, list[tuple[float, float]]] = {name: [] for name in procs}
        last_cpu = {name: cpu_s(p.pid) for name, p in procs.items()}
        t0 = last = time.monotonic()
        print(f"soak: {minutes:g} min at 4 corners x 200 Hz over {url}; warm-up {warmup_min:g} min")
        died = []
        while time.monotonic() - t0 < duration:
            time.sleep(every_s - ((time.monotonic() - t0) % every_s))
            now = time.monotonic()
            if storm_rate is not None and storm is None and now - t0 >= storm_window[0]:
                storm = multiprocessing.Process(
                    target=_storm,
                    args=(url, storm_rate, storm_s, storm_sent, storm_elapsed),
                    daemon=True,
                )
                storm.start()
                print(f"soak: storm of {storm_rate:g} frames/s of other IDs for {storm_s:g} s")
            if storm is not None and storm.exitcode is not None and not storm_over:
                print(f"soak: storm over: {storm_sent.value} frames")
                storm_over = True
            parts = []
            for name, proc in procs.items():
                if proc.poll() is not None:
                    died.append(f"{name} exited with {proc.returncode}")
                    continue
                r, c = rss_mb(proc.pid), cpu_s(proc.pid)
                share = 100.0 * (c - last_cpu[name]) / (now - last)
                last_cpu[name] = c
                if now - t0 >= warmup_min * 60.0:
                    rss[name].append((now - t0, r))
                parts.append(f"{name} {r:.1f} MB {share:.1f} %")
            last = now
            print(f"[{(now - t0) / 60:5.1f} min] " + "; ".join(parts), flush=True)
            stats = est_err.last("stats:")
            if stats:
                print(f"           {stats.split('stats: ', 1)[1]}", flush=True)
            if died:
                break
        if storm is not None:
            storm.join(storm_window[1] - storm_window[0] + 30)
        codes = {
            name: _stop(p)
            for name, p in (("simulate", sim), ("estimate", est), ("gateway", gw), ("bus", bus))
        }
        print("soak: exit codes " + ", ".join(f"{k} {v}" for k, v in codes.items()))
        for line in est_err.lines[-4:]:
            print(f"soak: estimate said: {line}")
        if storm_rate is not None:
            died += _storm_report(
                storm_sent.value,
                storm_elapsed.value,
                storm_window,
                Path(tmp) / "gateway.csv",
                sim_err,
                est_err,
                bus_err,
            )
    failed = bool(died)
    for name, samples in rss.items():
        growth = _growth_per_hour(samples)
        span = (samples[-1][1] - samples[0][1]) if samples else float("nan")
        # A fit over less than 10 min after the warm-up (a --storm run) is no growth rate.
        long_enough = minutes - warmup_min >= MIN_JUDGED_MIN
        bounded = name in ("bus", "estimate") and long_enough
        over = bounded and not growth < MAX_GROWTH_MB_PER_H
        failed |= over
        print(
            f"soak: {name} RSS growth after warm-up: {growth:+.2f} MB/h (fit), "
            f"{span:+.2f} MB first to last" + (" OVER THE BOUND" if over else "")
        )
    for reason in died:
        print(f"soak: {reason}")
    return 1 if failed else 0


def _storm_report(
    sent: int,
    seconds: float,
    window: tuple[float, float],
    csv_path: Path,
    sim_err: Lines,
    est_err: Lines,
    bus_err: Lines,
) -> list[str]:
    """Print what the storm did; the reasons it failed."""
    failed = []
    if sent and seconds > 0:
        print(
            f"soak: storm reached {sent / seconds:.0f} frames/s ({sent} frames in {seconds:.1f} s)"
        )
    else:
        failed.append("the storm did not run")
    for name, lines in (("simulate", sim_err), ("estimate", est_err)):
        lost = [line for line in lines.lines if "reconnecting" in line]
        print(f"soak: {name} lost its bus {len(lost)} times")
        if lost:
            failed.append(f"{name} lost its bus: {lost[0]}")
    slow = [line for line in bus_err.lines if "reads too slowly" in line]
    print(f"soak: bus server: {len(slow)} warnings of clients reading too slowly")
    for line in slow[-3:]:
        print(f"soak: bus said: {line}")
    said = sim_err.last("masses")
    masses = [float(m) for m in said.split("masses ", 1)[1].split()[:4]] if said else [803.0] * 4
    worst = _storm_errors(csv_path, masses, *window)
    print(
        "soak: largest error of a CONVERGED estimate during the storm: "
        + ", ".join(f"{c} {e:.2f} %" for c, e in zip(CORNERS, worst, strict=True))
    )
    if not all(e <= MAX_STORM_ERROR_PCT for e in worst):  # nan (none) fails too
        failed.append(f"an estimate strayed more than {MAX_STORM_ERROR_PCT:g} % (or none)")
    return failed


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=60.0)
    parser.add_argument("--warmup", type=float, default=5.0, metavar="MIN")
    parser.add_argument("--every", type=float, default=60.0, metavar="S")
    parser.add_argument(
        "--storm", type=float, nargs="?", const=20_000.0, default=None, metavar="RATE"
    )
    parser.add_argument("--storm-seconds", type=float, default=60.0, metavar="S")
    args = parser.parse_args()
    warmup = min(args.warmup, args.minutes / 2)
    if args.storm is not None and args.minutes * 60 < warmup * 60 + args.storm_seconds + 10:
        parser.error("--minutes must cover the warm-up, the storm and 10 s after it")
    return soak(args.minutes, warmup, args.every, args.storm, args.storm_seconds)


if __name__ == "__main__":
    sys.exit(main())
