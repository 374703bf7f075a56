"""Soak: the bus server, the daemon, the simulator and a gateway as real processes for an hour.

    python tools/soak.py                    # 60 min at 4 corners x 200 Hz, real time
    python tools/soak.py --minutes 5        # a shorter look

Every minute one line per process (RSS [MB], CPU [% of one core] over the minute) and the
daemon's own stats line (`can-mass estimate --stats-every 60`: frames, the latency from
the sensor frame that completed a sample to its estimate frames, median / p99 / max over
the minute, and the EstimatorDiag counters). At the end: each process's RSS growth from
the end of the warm-up to the end, per hour. Exit 1 when a process died or the daemon's
or the bus server's RSS grew by 5 MB/h or more (issue 11's bound).
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.support import can_mass as _can_mass  # noqa: E402  (this checkout, as a process)

PAGE_TICKS = os.sysconf("SC_CLK_TCK")
#: RSS growth [MB/h] above which the soak fails (issue 11).
MAX_GROWTH_MB_PER_H = 5.0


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


def soak(minutes: float, warmup_min: float, every_s: float) -> int:  # noqa: PLR0915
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
        Lines(sim.stderr)
        procs = {"bus": bus, "estimate": est, "simulate": sim, "gateway": gw}
        Lines(bus.stderr)
        rss: dict[str, list[tuple[float, float]]] = {name: [] for name in procs}
        last_cpu = {name: cpu_s(p.pid) for name, p in procs.items()}
        t0 = last = time.monotonic()
        print(f"soak: {minutes:g} min at 4 corners x 200 Hz over {url}; warm-up {warmup_min:g} min")
        died = []
        while time.monotonic() - t0 < duration:
            time.sleep(every_s - ((time.monotonic() - t0) % every_s))
            now = time.monotonic()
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
        codes = {
            name: _stop(p)
            for name, p in (("simulate", sim), ("estimate", est), ("gateway", gw), ("bus", bus))
        }
        print("soak: exit codes " + ", ".join(f"{k} {v}" for k, v in codes.items()))
        for line in est_err.lines[-4:]:
            print(f"soak: estimate said: {line}")
    failed = bool(died)
    for name, samples in rss.items():
        growth = _growth_per_hour(samples)
        span = (samples[-1][1] - samples[0][1]) if samples else float("nan")
        bounded = name in ("bus", "estimate")
        over = bounded and not growth < MAX_GROWTH_MB_PER_H
        failed |= over
        print(
            f"soak: {name} RSS growth after warm-up: {growth:+.2f} MB/h (fit), "
            f"{span:+.2f} MB first to last" + (" OVER THE BOUND" if over else "")
        )
    for reason in died:
        print(f"soak: {reason}")
    return 1 if failed else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=60.0)
    parser.add_argument("--warmup", type=float, default=5.0, metavar="MIN")
    parser.add_argument("--every", type=float, default=60.0, metavar="S")
    args = parser.parse_args()
    return soak(args.minutes, min(args.warmup, args.minutes / 2), args.every)


if __name__ == "__main__":
    sys.exit(main())
