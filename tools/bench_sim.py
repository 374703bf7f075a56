"""Benchmark of the vehicle simulator (prints figures; not a test).

Usage::

    python tools/bench_sim.py [--duration 300] [--runs 10] [--stream-samples 2000] [--repeat 3]

Prints the wall time of one default scenario in both worlds, side by side in this one run
(the full vehicle and the quarter cars, alternating ``--repeat`` times, the best of each)
and their ratio (issue 18: at most 2); then, for the quarter cars, of ``--runs`` seeds as one
vectorized integration (simulate_many), of the streaming path per sample, and the
noise-free standard deviations of the default scenario (the calibration targets 3.6 and
9.3 m/s^2); and the full vehicle's streaming path.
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
    parser.add_argument("--repeat", type=int, default=3, help="side-by-side repetitions")
    args = parser.parse_args(argv)

    best = {"full": np.inf, "quarter-car": np.inf}
    results = {}
    for _ in range(args.repeat):
        for model in ("quarter-car", "full"):
            t0 = time.perf_counter()
            results[model] = simulate(Scenario(duration=args.duration, model=model))
            best[model] = min(best[model], time.perf_counter() - t0)
    for model, wall in best.items():
        print(
            f"simulate --model {model}: {args.duration:g} s in {wall:.2f} s wall "
            f"({args.duration / wall:.0f}x real time), best of {args.repeat}"
        )
    print(f"  full / quarter-car: {best['full'] / best['quarter-car']:.2f}x")
    for model, res in results.items():
        s_s = res.zs_dd_true.std(axis=0)
        s_u = res.zu_dd_true.std(axis=0)
        print(f"  {model}: seed 0 noise-free std zs_dd per corner {np.round(s_s, 3)} (target 3.6)")
        print(f"  {model}: seed 0 noise-free std zu_dd per corner {np.round(s_u, 3)} (target 9.3)")

    scen = [Scenario(duration=args.duration, seed=s, model="quarter-car") for s in range(args.runs)]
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

    for model in ("quarter-car", "full"):
        t0 = time.perf_counter()
        stream = VehicleStream(Scenario(duration=args.duration, model=model))
        setup = time.perf_counter() - t0
        n = min(args.stream_samples, stream.n_samples)
        t0 = time.perf_counter()
        for _ in range(n):
            stream.step()
        per = (time.perf_counter() - t0) / n
        print(
            f"VehicleStream --model {model}: setup {setup:.2f} s, {per * 1e6:.0f} us per 5 ms "
            f"sample ({0.005 / per:.0f}x real time)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
