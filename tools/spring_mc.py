"""Spring laws' Monte Carlo (issue 20): ``python -m tools.spring_mc``.

Every run is one drive of the full-vehicle simulator (``can_mass.sim``, ``model="full"``) of a
profile with a spring law, by default the shipped example
``can_mass/vehicles/examples/hmmwv_progressive.toml`` (a progressive spring, bump and rebound
stops), at loads from the prior's low to its high end, at each speed and seed. On the SAME
drive, two vehicle estimators (:class:`~can_mass.estimation.VehicleEstimator`):

* ``before``: the profile with its law replaced by one rate, the law's local rate at the
  prior's middle load (``AxleProfile.spring_stiffness``): what an estimator that assumes a
  linear spring does;
* ``law``: the profile as it is: the rates follow the estimated corner loads and the model's
  own deflections (:func:`can_mass.estimation.rigid_body.spring_rates`), the stops averaged
  into the rate (``--stops model``, the default; ``gate``, the travel on a stop not learnt from,
  and ``ignore`` are the variants the choice was measured against, docs/ml_design.md "Spring
  laws").

Per run the total-mass error at 60/120/300 s, the published 1-sigma at 300 s and the share of
samples from 60 s on whose error lies within 2 sigma. The acceptance line of issue 20 is
printed last: the total within 1.5 % at 300 s across the loads. ``--write`` puts the tables
into docs/results.md under "Spring laws" with the command that made them. Run it nice'd:
``nice -n 10 python -m tools.spring_mc --jobs 2 --write``.
"""

from __future__ import annotations

from can_mass._blas import limit_blas_threads

limit_blas_threads()

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

from can_mass import VehicleProfile  # noqa: E402
from can_mass.estimation import VehicleConfig, VehicleEstimator  # noqa: E402
from can_mass.estimation.rigid_body import SensitivityModel  # noqa: E402
from can_mass.sim import Scenario, simulate  # noqa: E402
from tools.results_md import write_section  # noqa: E402

TS = 0.005
CHECKS = (60.0, 120.0, 300.0)
ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "can_mass" / "vehicles" / "examples" / "hmmwv_progressive.toml"
RESULTS = ROOT / "docs" / "results.md"
BEGIN, END = "<!-- spring-laws:begin -->", "<!-- spring-laws:end -->"
#: (total mass [kg], CG behind the front axle [m]) from the prior's low to its high end.
LOADS = ((3000.0, 1.65), (4000.0, 1.2), (5000.0, 1.65), (6000.0, 2.1), (7000.0, 1.65))
ACCEPT = 0.015
INTRO = (
    "Issue 20's spring laws (`tools/spring_mc.py`): the full-vehicle simulator on the example "
    "profile's progressive spring and stops, the vehicle estimator that assumes one rate "
    "(`before`) and the one that uses the law (`law`), on the same drives. Made by"
)


def linear_profile(profile: VehicleProfile) -> VehicleProfile:
    """The profile with each axle's law replaced by its one rate (``spring_stiffness``)."""

    def strip(axle: Any) -> Any:
        return dataclasses.replace(axle, spring_force=None, bump_stop=None, rebound_stop=None)

    return dataclasses.replace(profile, front=strip(profile.front), rear=strip(profile.rear))


def without_stops(profile: VehicleProfile) -> VehicleProfile:
    """The profile with its laws' tables kept and their stops taken off."""

    def strip(axle: Any) -> Any:
        return dataclasses.replace(axle, bump_stop=None, rebound_stop=None)

    return dataclasses.replace(profile, front=strip(profile.front), rear=strip(profile.rear))


def measure(job: tuple[str, float, float, float, int, float, str, bool]) -> dict[str, Any]:
    """One drive and the two estimators on it."""
    path, mass, a, speed, seed, duration, stops, no_stops = job
    t0 = time.process_time()
    SensitivityModel.STOPS = stops  # this process's variant (a measurement knob, see above)
    profile = VehicleProfile.load(path)
    if no_stops:
        profile = without_stops(profile)
    drive = simulate(Scenario(vehicle=profile, total_mass=mass, cg_from_front=a, cg_lateral=0.0,
                              speed=speed, seed=seed, duration=duration))  # fmt: skip
    truth = drive.total_mass
    n = truth.shape[0]
    t = np.arange(1, n + 1) * TS
    out: dict[str, Any] = {"mass": mass, "a": a, "speed": speed, "seed": seed, "methods": {}}
    for name, prof in (("before", linear_profile(profile)), ("law", profile)):
        r = VehicleEstimator(VehicleConfig(profile=prof)).run(drive.zu_dd, drive.zs_dd)
        err = r.total_mass / truth - 1.0
        sel = t >= 60.0
        out["methods"][name] = {
            "total": {c: float(err[min(n, round(c / TS)) - 1]) for c in CHECKS if c <= t[-1]},
            "std": float(r.total_mass_std[-1] / truth[-1]),
            "in2": float(np.mean(np.abs(err[sel]) <= 2.0 * r.total_mass_std[sel] / truth[sel])),
        }
    out["cpu_s"] = time.process_time() - t0
    return out


def tables(results: list[dict[str, Any]], duration: float) -> str:
    """The per-run table, then the worst per method and the acceptance line."""
    last = max(c for c in CHECKS if c <= duration)
    cols = [f"{c:g} s" for c in CHECKS if c <= duration]
    lines = [
        "| total mass [kg] | CG a [m] | speed [m/s] | seed | before " + cols[-1] + " [%] | law "
        + " | law ".join(cols) + " [%] | law 1-sigma [%] | law in 2 sigma |",
        "|" + "---|" * (6 + len(cols) + 1),
    ]  # fmt: skip
    for r in sorted(results, key=lambda r: (r["mass"], r["speed"], r["seed"])):
        b, la = r["methods"]["before"], r["methods"]["law"]
        lines.append(
            f"| {r['mass']:.0f} | {r['a']:.2f} | {r['speed']:g} | {r['seed']} | "
            f"{100 * b['total'][last]:+.2f} | "
            + " | ".join(f"{100 * la['total'][c]:+.2f}" for c in CHECKS if c <= duration)
            + f" | {100 * la['std']:.2f} | {100 * la['in2']:.0f} % |"
        )
    lines += ["", "| estimator | runs | worst total " + cols[-1] + " [%] | mean |total| [%] |",
              "|---|---|---|---|"]  # fmt: skip
    worst = {}
    for name in ("before", "law"):
        errs = [abs(r["methods"][name]["total"][last]) for r in results]
        worst[name] = max(errs)
        lines.append(f"| {name} | {len(errs)} | {100 * max(errs):.2f} | "
                     f"{100 * float(np.mean(errs)):.2f} |")  # fmt: skip
    verdict = "PASS" if worst["law"] <= ACCEPT else "FAIL"
    accept = (f"Acceptance (the total within {100 * ACCEPT:.1f} % at {last:g} s across the "
              f"loads): **{verdict}**, worst {100 * worst['law']:.2f} %.")  # fmt: skip
    lines += ["", accept]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.spring_mc", description=__doc__)
    parser.add_argument("--vehicle", default=str(EXAMPLE), help="a profile with a spring law")
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--speeds", type=float, nargs="+", default=[4.0, 8.0])
    parser.add_argument("--duration", type=float, default=300.0)
    parser.add_argument("--stops", choices=("model", "gate", "ignore"), default="model")
    parser.add_argument("--no-stops", action="store_true", help="the profile's laws without "
                        "their stops (the progressive spring alone)")  # fmt: skip
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--write", action="store_true", help="write docs/results.md")
    args = parser.parse_args(argv)
    jobs = [(args.vehicle, m, a, v, s, args.duration, args.stops, args.no_stops)
            for s in range(args.seeds) for v in args.speeds for m, a in LOADS]  # fmt: skip
    t0 = time.time()
    results = []
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for i, res in enumerate(pool.map(measure, jobs), 1):
            results.append(res)
            law = res["methods"]["law"]["total"]
            print(f"[{i}/{len(jobs)}] {res['mass']:.0f} kg {res['speed']:g} m/s seed "
                  f"{res['seed']}: law {', '.join(f'{100 * x:+.2f}' for x in law.values())} % "
                  f"({res['cpu_s']:.0f} s CPU)", file=sys.stderr, flush=True)  # fmt: skip
    text = tables(results, args.duration)
    text += f"\n\n{len(results)} runs in {time.time() - t0:.0f} s wall clock."
    command = "python -m tools.spring_mc " + " ".join(argv if argv is not None else sys.argv[1:])
    print(text)
    if args.write:
        write_section((BEGIN, END), "Spring laws", INTRO, command.strip(), text, RESULTS)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
