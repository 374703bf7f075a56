"""The calibration Monte Carlo (issue 20): ``python -m tools.calibration_mc``.

Every run draws a real vehicle whose springs differ from its profile's: each axle's rate
``U(0.9, 1.1)`` times the nominal (the simulator's vehicle is a profile with those rates; the
estimators get the shipped profile, nominal rates, ``spring_tolerance`` 0.05). On it, two
300 s drives of the full-vehicle simulator (``can_mass.sim``):

* **A**, the weighed drive: a load drawn over the prior (total mass, CG, indices, coherence);
* **B**, another road (seed), another speed, and a payload of 10-40 % of A's mass put at
  another place (the CG moves).

Per run:

1. *uncalibrated*: the vehicle estimator on drive A with the nominal profile: the share of
   samples from 60 s on whose total (and corner loads) lie within 2 of its own 1-sigma, and
   the total's error at 300 s;
2. *calibrate* on drive A, exactly as ``can-mass calibrate`` does
   (:func:`can_mass.estimation.calibration.calibrate`, two runs), from the axle loads (even
   seeds) or the total alone (odd seeds); the factors against the true ones;
3. *calibrated*: the vehicle estimator on drive B with the calibrated profile: the total's
   error at 300 s and the 2-sigma coverage.

It prints a markdown table and, with ``--write``, puts it into docs/results.md under
"Calibration" with the command that made it. Run it nice'd: ``nice -n 10 python -m
tools.calibration_mc --runs 10 --jobs 2 --write``.
"""

from __future__ import annotations

from can_mass._blas import limit_blas_threads

limit_blas_threads()

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from dataclasses import dataclass, replace  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

from can_mass import VehicleProfile  # noqa: E402
from can_mass.errors import InputError  # noqa: E402
from can_mass.estimation import VehicleConfig, VehicleEstimator  # noqa: E402
from can_mass.estimation.calibration import WeighedEstimate, calibrate  # noqa: E402
from can_mass.sim import Scenario, SimResult, simulate  # noqa: E402
from tools.results_md import printed_tables, write_section  # noqa: E402

TS = 0.005
COVER_FROM = 60.0
BEGIN, END = "<!-- calibration:begin -->", "<!-- calibration:end -->"
SPEEDS_A = (4.0, 8.0)
SPEEDS_B = (3.0, 6.0, 10.0)


@dataclass(frozen=True)
class Run:
    """One drawn vehicle and its two drives."""

    seed: int
    vehicle: str
    spring_factor: tuple[float, float]
    duration: float
    speed_a: float
    mass_a: float
    cg_a: tuple[float, float]
    speed_b: float
    mass_b: float
    cg_b: tuple[float, float]
    pitch_index: float
    roll_index: float
    coherence: float
    axle_scales: bool  # calibrated from the axle loads (else the total alone)

    def true_vehicle(self) -> VehicleProfile:
        """The simulated vehicle: the profile with its springs scaled."""
        prof = VehicleProfile.named(self.vehicle)
        front, rear = (
            replace(axle, spring_stiffness=axle.spring_stiffness * f)
            for axle, f in zip((prof.front, prof.rear), self.spring_factor, strict=True)
        )
        return replace(prof, front=front, rear=rear)

    def scenario(self, which: str) -> Scenario:
        a = which == "A"
        mass, cg, speed = (self.mass_a, self.cg_a, self.speed_a) if a else (
            self.mass_b, self.cg_b, self.speed_b)  # fmt: skip
        return Scenario(
            duration=self.duration, speed=speed, vehicle=self.true_vehicle(), total_mass=mass,
            cg_from_front=cg[0], cg_lateral=cg[1], pitch_index=self.pitch_index,
            roll_index=self.roll_index, track_coherence=self.coherence,
            seed=self.seed * 2 + (0 if a else 1),
        )  # fmt: skip


def draw(seed: int, duration: float, vehicle: str) -> Run:
    """A run's vehicle and loads (the same seed, the same run)."""
    rng = np.random.default_rng([seed, 20])
    prior = VehicleProfile.named(vehicle).prior
    factor = (float(rng.uniform(0.9, 1.1)), float(rng.uniform(0.9, 1.1)))
    lo, hi = prior.total_mass
    mass_a = float(rng.uniform(lo, lo + 0.55 * (hi - lo)))
    mass_b = min(mass_a * (1.0 + float(rng.uniform(0.1, 0.4))), hi * 0.97)
    cg = prior.cg_from_front
    cg_a = (float(rng.uniform(*cg)), float(rng.uniform(*prior.cg_lateral)))
    x_b = float(np.clip(cg_a[0] + rng.uniform(-0.4, 0.4), cg[0] + 0.05, cg[1] - 0.05))
    cg_b = (x_b, float(rng.uniform(*prior.cg_lateral)))
    return Run(seed, vehicle, factor, duration, SPEEDS_A[seed % 2], mass_a, cg_a,
               SPEEDS_B[seed % 3], mass_b, cg_b, float(rng.uniform(0.8, 1.2)),
               float(rng.uniform(0.8, 1.2)), float(rng.uniform(0.0, 1.0)),
               axle_scales=seed % 2 == 0)  # fmt: skip


def _weigher(drive: SimResult) -> Any:
    """``calibrate``'s weigh: the vehicle estimator on the drive's arrays, its last values (the
    replay takes the last CONVERGED; here the end, converged if ready, inside the prior, not
    verifying)."""

    def weigh(profile: VehicleProfile) -> WeighedEstimate:
        r = VehicleEstimator(VehicleConfig(profile=profile)).run(drive.zu_dd, drive.zs_dd)
        ok = bool(r.ready[-1] and not r.out_of_prior[-1] and not r.verifying[-1])
        return WeighedEstimate(
            drive.zu_dd.shape[0] * TS, ok, float(r.total_mass[-1]), float(r.total_mass_std[-1]),
            (float(r.axle_load[-1, 0]), float(r.axle_load[-1, 1])),
            (float(r.axle_load_std[-1, 0]), float(r.axle_load_std[-1, 1])),
        )  # fmt: skip

    return weigh


def _score(profile: VehicleProfile, drive: SimResult) -> dict[str, float]:
    """The vehicle estimator on ``drive`` with ``profile``: the total's error at the end and
    the 2-sigma coverage of the total and the corner loads from 60 s on."""
    r = VehicleEstimator(VehicleConfig(profile=profile)).run(drive.zu_dd, drive.zs_dd)
    t = np.arange(1, drive.zu_dd.shape[0] + 1) * TS
    sel = t >= COVER_FROM
    total_err = np.abs(r.total_mass - drive.total_mass)[sel]
    corner_err = np.abs(r.corner_load - drive.mass)[sel]
    return {
        "total_300": float(r.total_mass[-1] / drive.total_mass[-1] - 1.0),
        "rel_std_300": float(r.total_mass_std[-1] / r.total_mass[-1]),
        "cg_300": float(r.cg_from_front[-1] - drive.cg_from_front[-1]),
        "total_in2": float(np.mean(total_err <= 2.0 * r.total_mass_std[sel])),
        "corner_in2": float(np.mean(corner_err <= 2.0 * r.corner_load_std[sel])),
    }


def measure(run: Run) -> dict[str, Any]:
    """Simulate one run's two drives, calibrate on A, score on A (uncalibrated) and B."""
    t0 = time.process_time()
    nominal = VehicleProfile.named(run.vehicle)
    drive_a = simulate(run.scenario("A"))
    out: dict[str, Any] = {"run": run.__dict__, "uncalibrated": _score(nominal, drive_a)}
    loads: dict[str, Any] = {"total_mass": float(drive_a.total_mass[-1])}
    if run.axle_scales:
        loads = {"axle_loads": (float(drive_a.axle_loads[-1, 0]), float(drive_a.axle_loads[-1, 1]))}
    try:
        calibrated = calibrate(nominal, _weigher(drive_a), **loads)
    except InputError as err:
        out["refused"] = str(err)
        out["cpu_s"] = time.process_time() - t0
        return out
    cal = calibrated.calibration
    assert cal is not None  # calibrate() returns a calibrated profile
    out["factor"] = list(cal.spring_factor)
    out["factor_std"] = list(cal.spring_factor_std)
    out["factor_err"] = [f / t - 1.0 for f, t in zip(cal.spring_factor, run.spring_factor,
                                                      strict=True)]  # fmt: skip
    del drive_a
    drive_b = simulate(run.scenario("B"))
    out["calibrated"] = _score(calibrated, drive_b)
    out["nominal_on_b"] = _score(nominal, drive_b)["total_300"]
    out["cpu_s"] = time.process_time() - t0
    return out


def _header(*names: str) -> list[str]:
    return ["| " + " | ".join(names) + " |", "|" + "---|" * len(names)]


def tables(results: list[dict[str, Any]]) -> str:
    """Per run, then the acceptance lines."""
    lines = _header(
        "seed", "true factors F / R", "calibrated from", "uncal. total 300 s [%]",
        "uncal. 2-sigma total / corners", "factor error F / R [%] (1-sigma)",
        "B: speed, payload", "calibrated total 300 s [%]", "nominal on B [%]",
        "cal. 2-sigma total / corners",
    )  # fmt: skip
    for res in results:
        r, u = res["run"], res["uncalibrated"]
        payload = 100.0 * (r["mass_b"] / r["mass_a"] - 1.0)
        head = (
            f"| {r['seed']} | {r['spring_factor'][0]:.3f} / {r['spring_factor'][1]:.3f} | "
            f"{'axle loads' if r['axle_scales'] else 'total'} | {100 * u['total_300']:+.2f} | "
            f"{100 * u['total_in2']:.0f} / {100 * u['corner_in2']:.0f} % | "
        )
        if "refused" in res:
            lines.append(head + f"refused: {res['refused']} | | | | |")
            continue
        c, e, s = res["calibrated"], res["factor_err"], res["factor_std"]
        lines.append(
            head + f"{100 * e[0]:+.2f} / {100 * e[1]:+.2f} ({100 * s[0]:.2f} / {100 * s[1]:.2f})"
            f" | {r['speed_b']:g} m/s, +{payload:.0f} % | {100 * c['total_300']:+.2f} | "
            f"{100 * res['nominal_on_b']:+.2f} | "
            f"{100 * c['total_in2']:.0f} / {100 * c['corner_in2']:.0f} % |"
        )
    done = [r for r in results if "calibrated" in r]
    uncal = np.mean([r["uncalibrated"]["total_in2"] for r in results])
    uncal_c = np.mean([r["uncalibrated"]["corner_in2"] for r in results])
    lines += [
        "",
        (
            f"Uncalibrated (drive A): 2-sigma covers the total {100 * uncal:.0f} % and the "
            f"corner loads {100 * uncal_c:.0f} % of the samples from 60 s on, over "
            f"{len(results)} runs (acceptance: >= 90 %)."
        ),
    ]
    if done:
        cal = np.mean([r["calibrated"]["total_in2"] for r in done])
        cal_c = np.mean([r["calibrated"]["corner_in2"] for r in done])
        worst = max(abs(r["calibrated"]["total_300"]) for r in done)
        within = sum(abs(r["calibrated"]["total_300"]) <= 0.01 for r in done)
        lines += [
            (
                f"Calibrated (drive B): 2-sigma covers the total {100 * cal:.0f} % and the "
                f"corner loads {100 * cal_c:.0f} % (acceptance: >= 90 %); the total at 300 s is "
                f"within 1 % on {within} of {len(done)} runs, worst {100 * worst:.2f} % "
                "(acceptance: within 1 %)."
            ),
        ]
    refused = len(results) - len(done)
    if refused:
        lines.append(f"{refused} of {len(results)} weighed drives were refused (see the table).")
    return "\n".join(lines)


def write_results(text: str, command: str) -> None:
    """Put the section into docs/results.md (replacing an earlier one)."""
    intro = (
        "The calibration Monte Carlo (`tools/calibration_mc.py`, issue 20): spring rates off "
        "by up to +-10 % per axle in the simulated vehicle against its profile; the vehicle "
        "estimator uncalibrated, then `calibrate` on one 300 s weighed drive (A), then on "
        "another road, speed and load (B). Made by"
    )
    write_section((BEGIN, END), "Calibration", intro, command, text)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.calibration_mc", description=__doc__)
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--duration", type=float, default=300.0)
    parser.add_argument("--vehicle", default="hmmwv", help="the shipped profile (default hmmwv)")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--write", action="store_true", help="write docs/results.md")
    args = parser.parse_args(argv)
    runs = [draw(s, args.duration, args.vehicle) for s in range(args.runs)]
    t0 = time.time()
    results = []
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for i, res in enumerate(pool.map(measure, runs), 1):
            results.append(res)
            cal = res.get("calibrated", {}).get("total_300", float("nan"))
            print(f"[{i}/{len(runs)}] seed {res['run']['seed']}: uncalibrated "
                  f"{100 * res['uncalibrated']['total_300']:+.2f} %, calibrated {100 * cal:+.2f} %"
                  f" ({res['cpu_s']:.0f} s CPU)", file=sys.stderr, flush=True)  # fmt: skip
    text, command = printed_tables("tools.calibration_mc", argv, tables(results), len(results), t0)
    if args.write:
        write_results(text, command)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
