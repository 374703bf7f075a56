"""Fleet replay figures (issue 13): every figure is a whole ``can-mass`` process, start-up included.

    python -m tools.bench_replay                      # all of it: 300 s log, 100 drives, 10 h
    python -m tools.bench_replay --drives 20 --hours 1 --only one,fleet

* **one**: ``can-mass replay LOG`` of one four-corner log of ``--seconds`` (written by the
  simulator), x real time = seconds of driving / wall-clock seconds of the process, for the
  default estimator (the vehicle estimator, issue 19), the per-corner PCE-ML (``--method ml``)
  and ``--method paper``, side by side on the same log, the fast offline path beside the
  streaming node (``--streaming``); and the start-up alone (``--help``).
* **fleet**: ``can-mass replay DIR --per-file`` of ``--drives`` logs of ``--seconds``
  (four distinct simulated drives, hard-linked to make up the count) with ``--jobs 1`` and
  ``--jobs 2``, and the ratio; **dask**: the same with ``--dask local --jobs 2``.
* **memory**: the peak resident memory (the process's ``ru_maxrss``) of replaying a log of
  ``--hours``, made by tiling the simulated log (SampleIndex, Counter and CRC carried on, so
  that it is one unbroken drive to the checker), beside that of the one log.

The machine is shared: compare figures of one run with each other (ratios), not across runs.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SECTIONS = ("one", "fleet", "dask", "memory")


def run_can_mass(*args: str) -> tuple[float, float, float]:
    """Run ``can-mass ARGS`` to the end: wall-clock [s], CPU (user + system, its own and its
    workers' [s]) and peak resident memory (the largest of its processes) [MB]."""
    env = dict(os.environ, PYTHONPATH=str(REPO))
    with tempfile.TemporaryFile() as out:
        t0 = time.perf_counter()
        proc = subprocess.Popen(
            [sys.executable, "-m", "can_mass", *args], stdout=out, stderr=out, env=env
        )
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            out.seek(0)
            raise RuntimeError(f"can-mass {' '.join(args)}: {out.read().decode()[-2000:]}")
    cpu = usage.ru_utime + usage.ru_stime
    return wall, cpu, usage.ru_maxrss / 1024  # Linux: kB


def simulated_log(path: Path, seconds: float, seed: int) -> Path:
    """A four-corner drive of ``seconds`` as ``can-mass simulate --log`` writes it (cached)."""
    if not path.exists():
        from can_mass.services.simulator import write_scenario_log  # noqa: PLC0415
        from can_mass.sim import Scenario  # noqa: PLC0415

        write_scenario_log(path, Scenario(duration=seconds, seed=seed))
    return path


def bench_one(log: Path, seconds: float) -> dict[str, float]:
    """x real time of one log per estimator and path, and the start-up alone."""
    for args in (("--help",), ("replay", "--help")):
        wall, cpu, _ = min(run_can_mass(*args) for _ in range(3))
        command = " ".join(args)
        print(f"start-up: `can-mass {command}` {wall:.2f} s wall, {cpu:.2f} s CPU (best of 3)")
    print(f"one {seconds:.0f} s four-corner log, {log.stat().st_size / 1e6:.0f} MB candump:")
    figures: dict[str, float] = {}  # x real time per CPU second
    estimators = {
        "--model vehicle": ("--model", "vehicle"),
        "--method ml": ("--method", "ml"),
        "--method paper": ("--method", "paper"),
    }
    for name, chosen in estimators.items():
        for path in ("fast", "streaming"):
            extra = ("--streaming",) if path == "streaming" else ()
            wall, cpu, rss = run_can_mass("replay", str(log), *chosen, *extra)
            figures[f"{name} {path}"] = seconds / cpu
            print(
                f"  {name:<15} {path:<9} {wall:6.1f} s wall {seconds / wall:5.0f}x, "
                f"{cpu:6.1f} s CPU {seconds / cpu:5.0f}x real time "
                f"({cpu * 1e6 / (seconds * 800):.0f} us CPU/frame, peak {rss:.0f} MB)"
            )
    ratio = figures["--model vehicle fast"] / figures["--method ml fast"]
    print(f"  fast path, vehicle estimator / per-corner PCE-ML speed: {ratio:.2f}")
    return figures


def make_fleet(folder: Path, drives: int, seconds: float) -> Path:
    """``drives`` logs of ``seconds``: four simulated drives, hard-linked up to the count."""
    fleet = folder / f"fleet-{drives}x{seconds:.0f}"
    fleet.mkdir(exist_ok=True)
    sources = [simulated_log(folder / f"seed{s}-{seconds:.0f}.log", seconds, s) for s in range(4)]
    for i in range(drives):
        link = fleet / f"drive{i:04d}.log"
        if not link.exists():
            os.link(sources[i % len(sources)], link)
    return fleet


def bench_fleet(
    fleet: Path, drives: int, seconds: float, method: str, sections: set[str]
) -> None:
    hours = drives * seconds / 3600
    print(f"{drives} drives of {seconds:.0f} s ({hours:.1f} vehicle-hours), --method {method}:")
    base = ("replay", str(fleet), "--per-file", "--method", method)
    walls = {}
    runs: list[tuple[str, tuple[str, ...]]] = []
    if "fleet" in sections:
        runs += [("--jobs 1", ("--jobs", "1")), ("--jobs 2", ("--jobs", "2"))]
    if "dask" in sections:
        runs.append(("--dask local --jobs 2", ("--dask", "local", "--jobs", "2")))
    for name, extra in runs:
        walls[name], cpu, _ = run_can_mass(*base, *extra)
        speed = drives * seconds / walls[name]
        # The pool's workers are the forkserver's children, not ours: their CPU is not seen.
        used = "workers' CPU not seen" if name == "--jobs 2" else f"{cpu:.0f} s CPU"
        print(f"  {name:<22} {walls[name]:7.1f} s wall {speed:6.0f}x real time, {used}")
    if "--jobs 1" in walls:
        for name in walls.keys() - {"--jobs 1"}:
            print(f"  {name} / --jobs 1 speed: {walls['--jobs 1'] / walls[name]:.2f}x")


def tiled_log(source: Path, target: Path, hours: float) -> Path:
    """``source`` repeated to ``hours`` as one candump log: each copy carries on the time,
    SampleIndex and Counter of the one before (CRC recomputed), so no sample is missing."""
    if target.exists():
        return target
    from can_mass.wire.arrays import crc_column  # noqa: PLC0415
    from can_mass.wire.e2e import id_register  # noqa: PLC0415
    from can_mass.wire.logs import ReadReport, read_chunks  # noqa: PLC0415

    chunks = list(read_chunks(source, ReadReport(source)))
    ts = np.concatenate([c.timestamp for c in chunks]) - chunks[0].timestamp[0]
    fid = np.concatenate([c.frame_id for c in chunks])
    data = np.concatenate([c.data for c in chunks])
    period = float(ts[-1]) + 0.005
    samples = round(period / 0.005)
    index = data[:, 2].astype(np.int64) | (data[:, 3].astype(np.int64) << 8)
    counter = (data[:, 1] & 0x0F).astype(np.int64)
    with open(target, "wb") as out:
        for copy in range(int(np.ceil(hours * 3600 / period))):
            part = data.copy()
            k = (index + copy * samples) % 65536
            part[:, 2], part[:, 3] = k & 0xFF, k >> 8
            part[:, 1] = (part[:, 1] & 0xF0) | ((counter + copy * samples) % 15)
            for frame_id in np.unique(fid):
                rows = fid == frame_id
                part[rows, 0] = crc_column(id_register(int(frame_id)), part[rows])
            out.write(_candump_lines(1.7e9 + ts + copy * period, fid, part))
    return target


def _candump_lines(ts: np.ndarray, fid: np.ndarray, data: np.ndarray) -> bytes:
    """candump -L lines ``(ssssssssss.uuuuuu) can0 III#DDDDDDDDDDDDDDDD``, all at once."""
    hexdigits = np.frombuffer(b"0123456789ABCDEF", dtype=np.uint8)
    micros = np.round(ts * 1e6).astype(np.int64)
    n = ts.size
    line = np.full((n, 46), ord(" "), dtype=np.uint8)
    line[:, 0], line[:, 11], line[:, 18], line[:, 45] = ord("("), ord("."), ord(")"), ord("\n")
    line[:, 20:24] = np.frombuffer(b"can0", dtype=np.uint8)
    line[:, 28] = ord("#")
    whole, frac = micros // 1_000_000, micros % 1_000_000
    for digit in range(10):  # seconds in columns 1..10, microseconds in 12..17
        line[:, 10 - digit] = ord("0") + (whole // 10**digit) % 10
    for digit in range(6):
        line[:, 17 - digit] = ord("0") + (frac // 10**digit) % 10
    for j, shift in enumerate((8, 4, 0)):
        line[:, 25 + j] = hexdigits[(fid >> shift) & 0xF]
    line[:, 29:45:2] = hexdigits[data >> 4]
    line[:, 30:46:2] = hexdigits[data & 0xF]
    return line.tobytes()


def bench_memory(log: Path, hours: float, seconds: float, method: str) -> None:
    long_log = tiled_log(log, log.with_name(f"tiled-{hours:g}h.log"), hours)
    size = long_log.stat().st_size / 1e9
    for name, path, span in (
        (f"{seconds:.0f} s", log, seconds),
        (f"{hours:g} h", long_log, hours * 3600),
    ):
        wall, cpu, rss = run_can_mass("replay", str(path), "--method", method)
        print(
            f"  {name:>6} log: peak {rss:.0f} MB resident, {wall:.0f} s wall, {cpu:.0f} s CPU "
            f"({span / cpu:.0f}x real time per CPU second)"
            + ("" if path == log else f", {size:.1f} GB candump")
        )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=300.0, help="length of one drive [s]")
    parser.add_argument("--drives", type=int, default=100, help="drives of the fleet figures")
    parser.add_argument("--hours", type=float, default=10.0, help="length of the long log [h]")
    parser.add_argument("--work", type=Path, default=Path(tempfile.gettempdir()) / "bench_replay")
    parser.add_argument("--only", default=",".join(SECTIONS), help="of " + ",".join(SECTIONS))
    parser.add_argument(
        "--method", default="ml", choices=("ml", "paper"), help="of the fleet and memory figures"
    )
    args = parser.parse_args(argv)
    only = set(args.only.split(","))
    args.work.mkdir(parents=True, exist_ok=True)
    log = simulated_log(args.work / f"seed0-{args.seconds:.0f}.log", args.seconds, 0)
    if "one" in only:
        bench_one(log, args.seconds)
    if only & {"fleet", "dask"}:
        fleet = make_fleet(args.work, args.drives, args.seconds)
        bench_fleet(fleet, args.drives, args.seconds, args.method, only)
    if "memory" in only:
        print(f"peak memory, --method {args.method}, the log tiled to {args.hours:g} h:")
        bench_memory(log, args.hours, args.seconds, args.method)


if __name__ == "__main__":
    main()
