"""Model departures on quarter-car drives (issue 20's robust row): ``python -m tools.departures``.

Issue 20's table has a "robust" row: a simulated vehicle departing from the profile its
estimator is given in ways the per-corner PCE-ML should shrug off, measured by the issue's filer
as "within 0.3 points of the nominal drive's estimate, 2-sigma covers the error 80-100 %". Its
acceptance line: "the robust row stays within 0.5 points". This tool re-measures it with the
estimator as it is now (its published std holds the profile's spring and gain tolerances).

Per seed, the nominal quarter-car drive (``can_mass.sim``, ``model="quarter-car"``, the hmmwv
profile, 8 m/s, 300 s, corner masses 803, 1100, 1400, 1650 kg) and the same drive (same road,
same noise draw) departing from the estimator's profile, one departure at a time and all
together (:data:`DEPARTURES`):

* ``tyre -20 %``, ``unsprung +15 %``: the simulated vehicle's axle differs from the profile;
* ``bias``: a constant accelerometer offset (``Scenario.bias``), +0.2 m/s^2 on the sprung and
  -0.2 m/s^2 on the unsprung sensor (about 20 mg, a MEMS sensor's zero-g offset);
* ``37 Hz vibration``: a sine added to every measured channel (see :func:`vibration`), by
  default 1.0 m/s^2 amplitude (0.1 g; 0.71 m/s^2 RMS: above the 0.54 m/s^2 noise, a fifth to a
  ninth of the body's 3.3-6.5 m/s^2 RMS on this road), each channel with its own phase;
* ``noise x3``: ``Scenario.noise_std`` three times the default 0.54 m/s^2.

Issue 20's row also has Coulomb friction 200 N and a digressive damper. Neither simulator can
make them (nothing in ``can_mass.sim`` has friction or a knee), and the quarter car
(:class:`can_mass.sim.model.QuarterCarBank`) cannot take them as a small option: it steps each
damper branch exactly as a linear system and switches branch once per step, at ``v = 0``.
Sliding friction would fit those branches as a constant force, but a friction that holds the
corner (``v = 0`` while the spring force is below 200 N) needs a stick state, without which the
step chatters between the branches; a digressive damper needs a second slope in each direction
and switches at their knee velocities; both need the energy-balance test redone. They are left
out, and ``all`` is the other five together.

On each drive the per-corner PCE-ML (``can-mass ... --model corner``) twice: ``shipped``, the
configuration the hmmwv profile gives (``PceMlConfig().for_vehicle``, ``mass_scale_tolerance``
about 5 %), and ``tol 0``, the same with the tolerance 0 (the fit's own std). Per departure and
corner: the mass shift at the end against the nominal drive's estimate, in points of the true
mass, and the share of samples from 60 s on whose error against the true mass lies within
2 sigma. ``--write`` puts the tables into docs/results.md under "Model departures (issue 20)"
with the command that made them. Run it nice'd: ``nice -n 10 python -m tools.departures --jobs
2 --seeds 2 --write``.
"""

from __future__ import annotations

from can_mass._blas import limit_blas_threads

limit_blas_threads()

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from dataclasses import replace  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from can_mass import VehicleProfile  # noqa: E402
from can_mass.estimation import PceMlConfig, PceMlEstimator  # noqa: E402
from can_mass.sim import Scenario, SimResult, simulate  # noqa: E402
from can_mass.vehicles import AxleProfile  # noqa: E402
from tools.results_md import RESULTS as RESULTS_MD  # noqa: E402
from tools.results_md import printed_tables, write_section  # noqa: E402

TS = 0.005
HMMWV = VehicleProfile.named("hmmwv")
MASSES = (803.0, 1100.0, 1400.0, 1650.0)
SPEED = 8.0
BIAS = (0.2, -0.2)
VIBRATION_HZ = 37.0
VIBRATION_AMPLITUDE = 1.0
NOISE_FACTOR = 3.0
TYRE_FACTOR = 0.8
UNSPRUNG_FACTOR = 1.15
#: name -> the one-at-a-time departures it makes ("all": every one).
DEPARTURES: dict[str, tuple[str, ...]] = {
    "nominal": (),
    "tyre -20 %": ("tyre",),
    "unsprung +15 %": ("unsprung",),
    "bias": ("bias",),
    "37 Hz vibration": ("vibration",),
    "noise x3": ("noise",),
    "all": ("tyre", "unsprung", "bias", "vibration", "noise"),
}
ESTIMATORS = ("shipped", "tol 0")
ACCEPT_POINTS = 0.5
RESULTS = RESULTS_MD
ISSUE_POINTS = 0.3
BEGIN, END = "<!-- departures:begin -->", "<!-- departures:end -->"
INTRO = (
    "Issue 20's robust row re-measured (`tools/departures.py`): quarter-car drives of the hmmwv "
    "at 8 m/s, corner masses 803, 1100, 1400 and 1650 kg, each departing from the estimator's "
    "profile in one way (tyre stiffness -20 %, unsprung mass +15 %, accelerometer bias +0.2 / "
    "-0.2 m/s^2 on the sprung / unsprung sensor, a 37 Hz sine of 1.0 m/s^2 amplitude added to "
    "every measured channel, noise 1.62 m/s^2, three times the default), then all together; "
    "the per-corner PCE-ML as shipped (its std with the profile's tolerances, about 5 %) and "
    "with the tolerance 0 (the fit's own std). Shift: the estimate at the end minus the same "
    "seed's nominal estimate, in points of the true corner mass. 2-sigma: the share of samples "
    "whose error against the true mass lies within 2 sigma. Coulomb friction and the "
    "digressive damper of the issue's row are not in it: the quarter-car simulator cannot "
    "make them (the tool's docstring says why). Made by"
)


def vehicle(parts: tuple[str, ...]) -> VehicleProfile:
    """The simulated vehicle: the hmmwv with its axles' tyre and unsprung mass departed."""
    if not {"tyre", "unsprung"} & set(parts):
        return HMMWV

    def depart(axle: AxleProfile) -> AxleProfile:
        tyre = TYRE_FACTOR if "tyre" in parts else 1.0
        unsprung = UNSPRUNG_FACTOR if "unsprung" in parts else 1.0
        return replace(axle, tyre_stiffness=axle.tyre_stiffness * tyre,
                       unsprung_mass=axle.unsprung_mass * unsprung)  # fmt: skip

    return replace(HMMWV, front=depart(HMMWV.front), rear=depart(HMMWV.rear))


def scenario(parts: tuple[str, ...], seed: int, duration: float) -> Scenario:
    """The drive with the departures the simulator makes (all but the vibration)."""
    base = Scenario()
    return Scenario(
        model="quarter-car", vehicle=vehicle(parts), masses=MASSES, speed=SPEED, seed=seed,
        duration=duration, bias=BIAS if "bias" in parts else 0.0,
        noise_std=base.noise_std * (NOISE_FACTOR if "noise" in parts else 1.0),
    )  # fmt: skip


def vibration(n: int, channels: int, amplitude: float, seed: int) -> NDArray[np.float64]:
    """``amplitude sin(2 pi 37 Hz t + phase)`` [m/s^2], shape (n, channels), at ``t = k Ts``;
    each channel's phase drawn from ``seed`` (the same seed, the same phases)."""
    phase = np.random.default_rng([seed, 37]).uniform(0.0, 2.0 * np.pi, channels)
    t = np.arange(n)[:, None] * TS
    return np.asarray(amplitude * np.sin(2.0 * np.pi * VIBRATION_HZ * t + phase))


def measured(drive: SimResult, parts: tuple[str, ...], amplitude: float,
             seed: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:  # fmt: skip
    """The drive's (unsprung, sprung) accelerations as the estimator reads them."""
    zu, zs = drive.zu_dd, drive.zs_dd
    if "vibration" in parts:
        shake = vibration(zu.shape[0], 2 * zu.shape[1], amplitude, seed)
        zu, zs = zu + shake[:, : zu.shape[1]], zs + shake[:, zu.shape[1] :]
    return zu, zs


def configs() -> dict[str, PceMlConfig]:
    """The two estimators: as the hmmwv profile gives it, and with its tolerance 0."""
    shipped: PceMlConfig = PceMlConfig().for_vehicle(HMMWV, 0)
    return {"shipped": shipped, "tol 0": replace(shipped, mass_scale_tolerance=0.0)}


def measure(job: tuple[str, int, float, float, float]) -> dict[str, Any]:
    """One departure's drive and the two estimators on it: per corner the final estimate,
    its 1-sigma and the 2-sigma coverage from ``cover_from`` [s] on."""
    name, seed, duration, amplitude, cover_from = job
    t0 = time.process_time()
    parts = DEPARTURES[name]
    drive = simulate(scenario(parts, seed, duration))
    zu, zs = measured(drive, parts, amplitude, seed)
    truth = drive.mass
    sel = np.arange(1, truth.shape[0] + 1) * TS >= cover_from
    out: dict[str, Any] = {"name": name, "seed": seed, "truth": truth[-1].tolist(), "est": {}}
    for label, cfg in configs().items():
        r = PceMlEstimator(cfg, truth.shape[1]).run(zu, zs)
        inside = np.abs(r.mass[sel] - truth[sel]) <= 2.0 * r.mass_std[sel]
        out["est"][label] = {
            "mass": r.mass[-1].tolist(),
            "std": r.mass_std[-1].tolist(),
            "in2": inside.mean(axis=0).tolist() if sel.any() else [float("nan")] * truth.shape[1],
        }
    out["cpu_s"] = time.process_time() - t0
    return out


def shifts(results: list[dict[str, Any]]) -> dict[tuple[str, int], dict[str, Any]]:
    """Per (departure, seed): per estimator the shift against the same seed's nominal
    estimate at the end [points of the true mass], shape (corners,), and the coverage."""
    nominal = {r["seed"]: r for r in results if r["name"] == "nominal"}
    out: dict[tuple[str, int], dict[str, Any]] = {}
    for r in results:
        base = nominal[r["seed"]]
        truth = np.asarray(r["truth"])
        out[(r["name"], r["seed"])] = {
            label: {
                "shift": 100.0
                * (np.asarray(e["mass"]) - np.asarray(base["est"][label]["mass"]))
                / truth,
                "in2": np.asarray(e["in2"]),
                "rel_std": np.asarray(e["std"]) / np.asarray(e["mass"]),
                "error": 100.0 * (np.asarray(e["mass"]) / truth - 1.0),
            }
            for label, e in r["est"].items()
        }
    return out


def _span(values: NDArray[np.float64], fmt: str, scale: float = 1.0) -> str:
    """``lo to hi`` of ``values * scale``, or one number where they print alike."""
    lo, hi = (f"{float(f(values)) * scale:{fmt}}" for f in (np.min, np.max))
    return lo if lo == hi else f"{lo} to {hi}"


def tables(results: list[dict[str, Any]], duration: float, cover_from: float) -> str:
    """Per departure and seed the shifts per corner, then per departure over the seeds,
    then the comparison with the issue's row and the acceptance line."""
    by = shifts(results)
    seeds = sorted({r["seed"] for r in results})
    names = [n for n in DEPARTURES if any(k[0] == n for k in by)]
    corners = " / ".join(f"{m:.0f}" for m in MASSES)
    head = (
        f"| departure | seed | shift at {duration:g} s, corners {corners} kg [points] | "
        f"error against the true mass [%] | 2-sigma from {cover_from:g} s, shipped | "
        "2-sigma, tol 0 | 1-sigma shipped / tol 0 [%] |"
    )
    lines = [head, "|---|---|---|---|---|---|---|"]
    for name in names:
        for seed in seeds:
            s = by[(name, seed)]
            sh, t0 = s["shipped"], s["tol 0"]
            lines.append(
                f"| {name} | {seed} | " + " / ".join(f"{x:+.2f}" for x in sh["shift"])
                + " | " + " / ".join(f"{x:+.2f}" for x in sh["error"])
                + f" | {_span(sh['in2'], '.0f', 100)} % | {_span(t0['in2'], '.0f', 100)} % | "
                f"{_span(sh['rel_std'], '.1f', 100)} / {_span(t0['rel_std'], '.2f', 100)} |"
            )  # fmt: skip
    summary = (
        "| departure | worst shift [points] | 2-sigma shipped | 2-sigma tol 0 "
        "| tol 0 estimate = shipped |"
    )
    lines += ["", summary, "|---|---|---|---|---|"]
    worst: dict[str, float] = {}
    for name in names:
        runs = [by[(name, seed)] for seed in seeds]
        sh = np.concatenate([r["shipped"]["shift"] for r in runs])
        same = all(np.array_equal(r["shipped"]["shift"], r["tol 0"]["shift"]) for r in runs)
        worst[name] = float(np.max(np.abs(sh)))
        in2 = {k: np.concatenate([r[k]["in2"] for r in runs]) for k in ESTIMATORS}
        lines.append(
            f"| {name} | {_span(sh, '+.2f')} (max {worst[name]:.2f}) | "
            f"{_span(in2['shipped'], '.0f', 100)} % | {_span(in2['tol 0'], '.0f', 100)} % | "
            f"{'yes' if same else 'NO'} |"
        )
    departed = [n for n in names if n != "nominal"]
    if departed:
        w = max(worst[n] for n in departed)
        verdict = "PASS" if w <= ACCEPT_POINTS else "FAIL"
        lines += [
            "",
            (
                f"The issue's row: within {ISSUE_POINTS:g} points, 2-sigma 80-100 %. Now: worst "
                f"shift {w:.2f} points over {len(seeds)} seed(s), {len(departed)} departures "
                f"and {len(MASSES)} corners. Acceptance (the robust row stays within "
                f"{ACCEPT_POINTS:g} points): **{verdict}**."
            ),
        ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m tools.departures",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--seeds", type=int, default=2, help="seeds 0..N-1 (default 2)")
    parser.add_argument("--duration", type=float, default=300.0, help="[s] (default 300)")
    parser.add_argument("--vibration", type=float, default=VIBRATION_AMPLITUDE,
                        help="the 37 Hz amplitude [m/s^2] (default 1.0)")  # fmt: skip
    parser.add_argument("--cover-from", type=float, default=60.0,
                        help="coverage from this time on [s] (default 60)")  # fmt: skip
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--write", action="store_true", help="write docs/results.md")
    args = parser.parse_args(argv)
    jobs = [(name, seed, args.duration, args.vibration, args.cover_from)
            for seed in range(args.seeds) for name in DEPARTURES]  # fmt: skip
    started = time.time()
    results = []
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for i, res in enumerate(pool.map(measure, jobs), 1):
            results.append(res)
            print(f"[{i}/{len(jobs)}] {res['name']} seed {res['seed']} "
                  f"({res['cpu_s']:.0f} s CPU)", file=sys.stderr, flush=True)  # fmt: skip
    text, command = printed_tables(
        "tools.departures",
        argv,
        tables(results, args.duration, args.cover_from),
        len(jobs),
        started,
    )
    if args.write:
        write_section((BEGIN, END), "Model departures (issue 20)", INTRO, command, text,
                      RESULTS)  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
