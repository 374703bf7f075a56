"""Benchmark of the vehicle simulator (prints figures; not a test).

Usage::

    python tools/bench_sim.py [--duration 300] [--runs 10] [--stream-samples 2000]

Prints the wall time of one default four-corner scenario, of ``--runs`` seeds as
one vectorized integration (simulate_many), of the streaming path per sample, and
the noise-free standard deviations of the default scenario (the calibration
targets 3.6 and 9.3 m/s^2).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from can_mass.sim import Scenario, VehicleStream, simulate, simulate_many


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=300.0, help="scenario length [s]")
    parser.add_argument("--runs", type=int, default=10, help="seeds for simulate_many")
    parser.add_argument(
        "--stream-samples", type=int, default=2000, help="samples timed on the streaming path"
    )
    args = parser.parse_args(argv)

    t0 = time.perf_counter()
    res = simulate(Scenario(duration=args.duration))
    single = time.perf_counter() - t0
    print(
        f"simulate: {args.duration:g} s x 4 corners in {single:.2f} s wall "
        f"({args.duration / single:.0f}x real time)"
    )
    s_s = res.zs_dd_true.std(axis=0)
    s_u = res.zu_dd_true.std(axis=0)
    print(f"  seed 0 noise-free std zs_dd per corner {np.round(s_s, 3)} (target 3.6 m/s^2)")
    print(f"  seed 0 noise-free std zu_dd per corner {np.round(s_u, 3)} (target 9.3 m/s^2)")

    scen = [Scenario(duration=args.duration, seed=s) for s in range(args.runs)]
    t0 = time.perf_counter()
    many = simulate_many(scen)
    multi = time.perf_counter() - t0
    print(
        f"simulate_many: {args.runs} runs x 4 corners x {args.duration:g} s in {multi:.2f} s "
        f"wall ({multi / args.runs:.2f} s per run)"
    )
    zs = np.array([r.zs_dd_true.std(axis=0) for r in many])
    zu = np.array([r.zu_dd_true.std(axis=0) for r in many])
    print(
        f"  std zs_dd over runs x corners: mean {zs.mean():.3f}, range "
        f"[{zs.min():.3f}, {zs.max():.3f}] m/s^2"
    )
    print(
        f"  std zu_dd over runs x corners: mean {zu.mean():.3f}, range "
        f"[{zu.min():.3f}, {zu.max():.3f}] m/s^2"
    )

    t0 = time.perf_counter()
    stream = VehicleStream(Scenario(duration=args.duration))
    setup = time.perf_counter() - t0
    n = min(args.stream_samples, stream.n_samples)
    t0 = time.perf_counter()
    for _ in range(n):
        stream.step()
    per = (time.perf_counter() - t0) / n
    print(
        f"VehicleStream: setup {setup:.2f} s, {per * 1e6:.0f} us per 5 ms sample "
        f"({0.005 / per:.0f}x real time)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
