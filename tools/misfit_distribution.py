"""The residual-misfit statistic on correct-model and wrong-gain drives (issue 20):
``python -m tools.misfit_distribution``.

Per drive (200 s of the full-vehicle simulator, a load drawn over the prior; ``--vehicles``,
``--speeds``, ``--seeds``) the vehicle estimator runs four times: on the correct sensors, with
FL's body sensor reading 5 % high, with RR's 5 % low, and with all four body sensors 5 % high.
Printed per run: the statistic (``VehicleRun.misfit_gain``, the largest corner's regression of
residual on model output) on the correct model, its largest value and median from 20 s on, the
share of samples flagged (the false-flag rate), and on the wrong gains its median and the first
flag; "not judged" where the test never had 10 s of samples to judge (the clip hold). This set
the threshold ``VehicleConfig.misfit_gain`` (docs/ml_design.md, "The residual-misfit test").
``--clip-hold``, ``--window``, ``--after`` and ``--threshold`` run it with other values of the
judge-only fields ``misfit_clip_hold_s``, ``misfit_window_s``, ``misfit_after_s`` and
``misfit_gain``. Run it nice'd: ``nice -n 10 python -m tools.misfit_distribution``.

``--law-missing``: issue 20's other wrong profile. The drive is the example hmmwv with a
progressive spring and bump stops (``vehicles/examples/hmmwv_progressive.toml``), a load drawn
over the prior; the estimator runs once on the plain hmmwv profile (one rate: the law missing)
and once on the progressive one (the law given). Printed: the first flag and the share of
samples flagged from 20 s on, each way.
"""

from __future__ import annotations

from can_mass._blas import limit_blas_threads

limit_blas_threads()

import argparse  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

from can_mass import VehicleProfile  # noqa: E402
from can_mass.estimation import VehicleConfig, VehicleEstimator  # noqa: E402
from can_mass.sim import Scenario, simulate  # noqa: E402

TS = 0.005
GAINS = {
    "ok": (1.0, 1.0, 1.0, 1.0),
    "FL +5 %": (1.05, 1.0, 1.0, 1.0),
    "RR -5 %": (1.0, 1.0, 1.0, 0.95),
    "all four +5 %": (1.05, 1.05, 1.05, 1.05),
}


def one(run: tuple[str, float, int, float, dict[str, Any]]) -> dict[str, Any]:
    """One drive, the estimator on its four sets of sensor gains."""
    vehicle, speed, seed, duration, judge = run
    prof = VehicleProfile.named(vehicle)
    rng = np.random.default_rng(seed)
    d = simulate(Scenario(
        duration=duration, speed=speed, vehicle=prof,
        total_mass=float(rng.uniform(*prof.prior.total_mass)),
        cg_from_front=float(rng.uniform(*prof.prior.cg_from_front)),
        cg_lateral=float(rng.uniform(-0.1, 0.1)), pitch_index=float(rng.uniform(0.8, 1.2)),
        roll_index=float(rng.uniform(0.8, 1.2)), track_coherence=float(rng.uniform(0, 1)),
        seed=seed,
    ))  # fmt: skip
    t = np.arange(1, d.zu_dd.shape[0] + 1) * TS
    out: dict[str, Any] = {"vehicle": vehicle, "speed": speed, "seed": seed}
    for label, gain in GAINS.items():
        cfg = VehicleConfig(profile=prof, **judge)
        r = VehicleEstimator(cfg).run(d.zu_dd, d.zs_dd * np.array(gain))
        flagged = np.flatnonzero(r.model_misfit)
        out[label] = {
            "max": float(r.misfit_gain.max()),
            "median": float(np.median(r.misfit_gain[t > 20.0])),
            "first_s": float(t[flagged[0]]) if flagged.size else None,
            "share": float(np.mean(r.model_misfit[t > 20.0])),
        }
    return out


PROGRESSIVE = "hmmwv_progressive.toml"


def law_missing(run: tuple[float, int, float, dict[str, Any]]) -> dict[str, Any]:
    """One progressive-spring drive, the estimator without and with the spring's law."""
    from pathlib import Path  # noqa: PLC0415

    import can_mass.vehicles  # noqa: PLC0415

    speed, seed, duration, judge = run
    truth = VehicleProfile.from_toml(
        Path(can_mass.vehicles.__file__).parent / "examples" / PROGRESSIVE
    )
    rng = np.random.default_rng(seed)
    mass = float(rng.uniform(*truth.prior.total_mass))
    d = simulate(Scenario(
        duration=duration, speed=speed, vehicle=truth, total_mass=mass,
        cg_from_front=float(rng.uniform(*truth.prior.cg_from_front)), seed=seed,
    ))  # fmt: skip
    t = np.arange(1, d.zu_dd.shape[0] + 1) * TS
    out: dict[str, Any] = {"speed": speed, "seed": seed, "mass": mass}
    for label, prof in (("missing", VehicleProfile.named("hmmwv")), ("given", truth)):
        r = VehicleEstimator(VehicleConfig(profile=prof, **judge)).run(d.zu_dd, d.zs_dd)
        flagged = np.flatnonzero(r.model_misfit)
        out[label] = {
            "first_s": float(t[flagged[0]]) if flagged.size else None,
            "share": float(np.mean(r.model_misfit[t > 20.0])),
            "error": float(r.total_mass[-1] / mass - 1.0),
        }
    return out


def _first_flag(v: dict[str, Any]) -> str:
    return "never" if v["first_s"] is None else f"{v['first_s']:.0f}"


def law_table(results: list[dict[str, Any]]) -> str:
    """The markdown table of ``--law-missing``."""
    lines = [
        (
            "| speed [m/s] | seed | total mass [kg] | law missing: first flag [s], flagged, error "
            "at the end | law given: first flag, flagged, error |"
        ),
        "|---|---|---|---|---|",
    ]
    for r in results:
        cells = [
            f"{_first_flag(v)}, {100 * v['share']:.0f} %, {100 * v['error']:+.1f} %"
            for v in (r["missing"], r["given"])
        ]
        lines.append(
            f"| {r['speed']:g} | {r['seed']} | {r['mass']:.0f} | {cells[0]} | {cells[1]} |"
        )
    return "\n".join(lines)


def table(results: list[dict[str, Any]]) -> str:
    """The markdown table."""
    lines = [
        (
            "| vehicle | speed [m/s] | seed | correct: max / median, flagged | FL +5 %: median, "
            "first flag [s] | RR -5 %: median, first flag | all four +5 %: median, first flag |"
        ),
        "|---|---|---|---|---|---|---|",
    ]
    for r in results:
        ok = r["ok"]

        def wrong(label: str, r: dict[str, Any] = r) -> str:
            v = r[label]
            return f"{v['median']:.3f}, {_first_flag(v)}"

        if max(r[label]["max"] for label in GAINS) == 0.0:
            # Never 10 s of samples to judge (the clip hold, VehicleConfig.misfit_clip_hold_s).
            lines.append(f"| {r['vehicle']} | {r['speed']:g} | {r['seed']} | not judged |"
                         " not judged | not judged | not judged |")  # fmt: skip
            continue
        lines.append(
            f"| {r['vehicle']} | {r['speed']:g} | {r['seed']} | {ok['max']:.3f} / "
            f"{ok['median']:.3f}, {100 * ok['share']:.0f} % of samples | {wrong('FL +5 %')} | "
            f"{wrong('RR -5 %')} | {wrong('all four +5 %')} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.misfit_distribution",
                                     description=__doc__)  # fmt: skip
    parser.add_argument("--duration", type=float, default=200.0)
    parser.add_argument("--speeds", type=float, nargs="+", default=[3.0, 8.0, 12.0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[11, 12])
    parser.add_argument("--vehicles", nargs="+", default=["hmmwv", "truck"])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument(
        "--law-missing",
        action="store_true",
        help="a progressive-spring drive, estimated without and with its law",
    )
    parser.add_argument(
        "--clip-hold",
        type=float,
        default=None,
        help="VehicleConfig.misfit_clip_hold_s [s] (default: the config's)",
    )
    parser.add_argument(
        "--window",
        type=float,
        default=None,
        help="VehicleConfig.misfit_window_s [s] (default: the config's)",
    )
    parser.add_argument(
        "--threshold",
        type=float,
        default=None,
        help="VehicleConfig.misfit_gain (default: the config's)",
    )
    parser.add_argument(
        "--after",
        type=float,
        default=None,
        help="VehicleConfig.misfit_after_s [s] (default: the config's)",
    )
    args = parser.parse_args(argv)
    given = {"misfit_clip_hold_s": args.clip_hold, "misfit_window_s": args.window,
             "misfit_gain": args.threshold, "misfit_after_s": args.after}  # fmt: skip
    judge = {name: value for name, value in given.items() if value is not None}
    if args.law_missing:
        with ProcessPoolExecutor(args.jobs) as pool:
            laws = list(pool.map(law_missing, [(s, seed, args.duration, judge) for s in args.speeds
                                               for seed in args.seeds]))  # fmt: skip
        print(law_table(laws))
        return 0
    runs = [(v, s, seed, args.duration, judge) for v in args.vehicles for s in args.speeds
            for seed in args.seeds]  # fmt: skip
    with ProcessPoolExecutor(args.jobs) as pool:
        results = list(pool.map(one, runs))
    print(table(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
