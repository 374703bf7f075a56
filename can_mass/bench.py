"""Benchmark of the estimators: ``python -m can_mass.bench``.

First the daemon's step: the four corners of one sample, as the pipeline hands them over
(lists of floats), for the default estimator (PCE maximum likelihood) and the paper's (the
MIT rule, ``--method paper``), on a simulated default drive, with the share of a core it takes
at 200 Hz. Then, for the PCE at S = 2, 3, 4, 5, 7 and for the RLS and EKF peers (default configs),
the cost of one estimator step single-stream (microseconds and CPU seconds per simulated
second at Ts = 5 ms, beside the paper's Matlab/Simulink figures for the PCE) and the cost
per estimator-step of a batch of 256; then the paper's PCE step by the kind of input it is
given (Python floats, lists, numpy arrays) for 1, 4 (the daemon) and 8 estimators. Figures
are CPU time of this process (``time.process_time``), the best of several repeats, so a
busy machine inflates them less than wall-clock time would.
"""

from __future__ import annotations

from can_mass._blas import limit_blas_threads

limit_blas_threads()

import argparse  # noqa: E402
import os  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from functools import partial  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

from can_mass import VehicleProfile  # noqa: E402
from can_mass.estimation import (  # noqa: E402
    EkfConfig,
    EkfEstimator,
    Estimator,
    PceConfig,
    PceEstimator,
    PceMlConfig,
    PceMlEstimator,
    RlsConfig,
    RlsEstimator,
    VehicleConfig,
    VehicleEstimator,
)

# Paper, Section IV: CPU seconds per simulated second in Matlab/Simulink.
PAPER_CPU_PER_SIM_S = {2: 0.044, 3: 0.055, 4: 0.068, 5: 0.084, 7: 0.123}


def cpu_per_step(
    est: Estimator, zu: np.ndarray, zs: np.ndarray, repeats: int, kind: str | None = None
) -> float:
    """Best-of-``repeats`` CPU seconds per ``step()`` of ``est`` over ``zu``, ``zs`` (T, count).

    ``kind`` is how each sample is handed over: ``"float"`` (count 1 only), ``"list"`` or
    ``"ndarray"``. By default a single estimator (count 1) is stepped with Python floats,
    as a real-time loop would, and a batch with arrays.
    """
    kind = kind or ("float" if est.count == 1 else "ndarray")
    rows_u: list[Any]
    rows_s: list[Any]
    if kind == "float":
        rows_u, rows_s = zu[:, 0].tolist(), zs[:, 0].tolist()
    elif kind == "list":
        rows_u, rows_s = zu.tolist(), zs.tolist()
    else:
        rows_u, rows_s = list(zu), list(zs)
    best = float("inf")
    for _ in range(repeats):
        est.reset()
        t0 = time.process_time()
        for u, z in zip(rows_u, rows_s, strict=True):
            est.step(u, z)
        best = min(best, time.process_time() - t0)
    return best / len(rows_u)


def machine_description() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    py = platform.python_version()
    return f"{cpu}, {os.cpu_count()} cores, Python {py}, numpy {np.__version__}"


def time_estimator(
    make: Callable[[int], Estimator],
    rng: np.random.Generator,
    steps: int = 4000,
    batch: int = 256,
    repeats: int = 3,
) -> tuple[float, float]:
    """CPU cost of an estimator: (seconds per single-stream step, seconds per estimator-step
    in a batch of ``batch``).

    ``make(count)`` builds the estimator. The input is synthetic (white ``zu''`` of 9.3 m/s^2,
    ``zs'' = 0.4 zu''`` plus noise): the estimators' cost does not depend on the values.
    """
    zu = rng.normal(0.0, 9.3, (steps, 1))
    zs = 0.4 * zu + rng.normal(0.0, 0.5, zu.shape)
    # An untimed pass first: the first calls of a process pay for imports and caches.
    cpu_per_step(make(1), zu[:200], zs[:200], 1)
    single = cpu_per_step(make(1), zu, zs, repeats)
    n_batch = max(1, steps // 10)
    zu_b = rng.normal(0.0, 9.3, (n_batch, batch))
    zs_b = 0.4 * zu_b + rng.normal(0.0, 0.5, zu_b.shape)
    per_batch_step = cpu_per_step(make(batch), zu_b, zs_b, repeats)
    return single, per_batch_step / batch


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m can_mass.bench", description=__doc__)
    parser.add_argument("--steps", type=int, default=4000, help="samples per single-stream timing")
    parser.add_argument("--batch", type=int, default=256, help="estimators in the batched timing")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(0)
    print(f"machine: {machine_description()}")
    print(f"BLAS threads: OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}")
    print()
    print_daemon_step(args.steps, args.repeats)
    header = (
        f"{'estimator':>9} {'states':>6} {'us/step':>8} {'CPU s/sim s':>11} {'paper':>6} "
        f"{'x faster':>8} {'batch us/est-step':>17}"
    )
    print(header)
    rows: list[tuple[str, int, Callable[[int], Estimator], float | None]] = []
    for order in (2, 3, 4, 5, 7):
        cfg = PceConfig(order=order)
        states = PceEstimator(cfg).filter_state.shape[1]
        rows.append(
            (f"PCE S={order}", states, partial(PceEstimator, cfg), PAPER_CPU_PER_SIM_S[order])
        )
    rows.append(("RLS", 2, partial(RlsEstimator, RlsConfig()), None))
    rows.append(("EKF", 4, partial(EkfEstimator, EkfConfig()), None))
    ts = PceConfig().sample_time
    for name, states, make, paper in rows:
        single, batch = time_estimator(make, rng, args.steps, args.batch, args.repeats)
        cpu_per_sim_s = single / ts
        paper_s = f"{paper:>6.3f}" if paper is not None else f"{'-':>6}"
        faster = f"{paper / cpu_per_sim_s:>8.0f}" if paper is not None else f"{'-':>8}"
        print(
            f"{name:>9} {states:>6} {single * 1e6:>8.1f} {cpu_per_sim_s:>11.4f} {paper_s} "
            f"{faster} {batch * 1e6:>17.3f}"
        )
    print()
    print("us/step: one estimator, step() with Python floats; CPU s/sim s = us/step x 200 Hz.")
    print("paper: Matlab/Simulink CPU s per simulated s (Section IV), the authors' 2009 machine.")
    print(f"batch: {args.batch} estimators stepped together, CPU us per estimator-step.")
    print("states: PCE filter states 2(sigma+1); RLS parameters; EKF states x1, x2, mu, b_s.")
    print()
    print_input_kinds(rng, args.steps, args.repeats)
    return 0


def print_daemon_step(steps: int, repeats: int) -> None:
    """The four-corner step of the daemon, PCE-ML beside the paper's PCE and the vehicle
    estimator (issue 19: at most 1.5x PCE-ML's step), in one run."""
    from can_mass.sim import Scenario, simulate  # noqa: PLC0415  (only this section needs it)

    drive = simulate(Scenario(duration=(steps + 2000) * 0.005, seed=1))
    truck = VehicleProfile.named("truck")
    zu, zs = drive.zu_dd, drive.zs_dd
    print("daemon step, four corners of one sample (lists of floats, a default drive):")
    cost = {}
    rows_u, rows_s = zu[2000:].tolist(), zs[2000:].tolist()
    for name, make in (
        ("PCE-ML (default)", partial(PceMlEstimator, PceMlConfig())),
        ("PCE (--method paper)", partial(PceEstimator, PceConfig())),
        ("vehicle (issue 19)", partial(VehicleEstimator, VehicleConfig())),
        # a profile whose frame twists: three fits side by side in its first 60 s of learning
        ("vehicle, truck search", partial(VehicleEstimator, VehicleConfig(profile=truck))),
    ):
        best = float("inf")
        for _ in range(repeats):
            est = make(4)
            est.run(zu[:2000], zs[:2000])  # past the start-up, as a running daemon is
            t0 = time.process_time()
            for u, z in zip(rows_u, rows_s, strict=True):
                est.step(u, z)
            best = min(best, time.process_time() - t0)
        cost[name] = best / len(rows_u)
        share = cost[name] / 0.005 * 100.0
        print(f"  {name:<22} {cost[name] * 1e6:>7.1f} us per sample  {share:>5.2f} % of a core")
    ratio = cost["PCE-ML (default)"] / cost["PCE (--method paper)"]
    print(f"  ratio PCE-ML / paper: {ratio:.2f} (both measured in this run)")
    ratio = cost["vehicle (issue 19)"] / cost["PCE-ML (default)"]
    print(f"  ratio vehicle / PCE-ML: {ratio:.2f} (both measured in this run; issue 19: <= 1.5)")
    ratio = cost["vehicle, truck search"] / cost["vehicle (issue 19)"]
    print(f"  ratio truck's frame search / vehicle: {ratio:.2f} (the search's 60 s, then 1)")
    print()


def print_input_kinds(rng: np.random.Generator, steps: int, repeats: int) -> None:
    """The paper's PCE step by the type of its input: one code path for all of them."""
    print(f"PCE S=7, us per step() by input: {'float':>7} {'list':>7} {'ndarray':>7}")
    for count in (1, 4, 8):
        zu = rng.normal(0.0, 9.3, (steps, count))
        zs = 0.4 * zu + rng.normal(0.0, 0.5, zu.shape)
        est = PceEstimator(PceConfig(), count=count)
        cpu_per_step(est, zu[:200], zs[:200], 1)
        kinds = ("float", "list", "ndarray") if count == 1 else ("list", "ndarray")
        cost = {k: cpu_per_step(est, zu, zs, repeats, k) * 1e6 for k in kinds}
        cells = " ".join(
            f"{cost[k]:>7.1f}" if k in cost else f"{'-':>7}" for k in ("float", "list", "ndarray")
        )
        print(f"{'':>9}{count:>2} estimator{'s' if count > 1 else ' '}{'':>12} {cells}")


if __name__ == "__main__":
    raise SystemExit(main())
