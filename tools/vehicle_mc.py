"""The full-vehicle Monte Carlo (issues 18 and 19): ``python -m tools.vehicle_mc``.

Every run is one drive of the full-vehicle simulator (``can_mass.sim``, ``model="full"``) with
its load drawn over the vehicle's prior: the vehicle (the hmmwv without anti-roll bars, or the
truck with them, alternately by seed), the total mass, the centre of gravity, the pitch and
roll indices (0.7-1.3), the track coherence (0-1), and on every other truck run a twisting
frame (torsional stiffness log-uniform 3e5-3e6 N*m/rad). On the SAME runs, three estimators:

* ``vehicle``: :class:`~can_mass.estimation.VehicleEstimator` (issue 19), on all eight sensors;
* ``PCE-ML``: the per-corner default, ``PceMlEstimator`` with ``PceMlConfig().for_vehicle(profile,
  axle)`` per axle, scored against the static corner loads (issue 18's honest baseline);
* ``paper``: the paper's PCE (``--method paper``) per axle alike.

Per run: the total-mass error at 30/60/120/300 s, the CG error (vehicle only), the worst static
corner-load error at 300 s, the front/rear split error in percentage points, and from 60 s on
the share of samples whose error lies within 1 and 2 of the estimator's own 1-sigma (total and
corners). Then a payload set: a 20 s stop at 150 s with 700 kg put on at a random place; the
total and CG 45 s of driving after the stop, and the drift while parked.

It prints markdown tables and, with ``--write``, puts them into docs/results.md under "Full
vehicle" with the command that made them. Run it nice'd: ``nice -n 10 python -m tools.vehicle_mc
--jobs 2 --write``. ``--seeds``, ``--speeds``, ``--duration`` make a smaller set (say what was run).
"""

from __future__ import annotations

from can_mass._blas import limit_blas_threads

limit_blas_threads()

import argparse  # noqa: E402
import itertools  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from dataclasses import dataclass, replace  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

from can_mass import VehicleProfile  # noqa: E402
from can_mass.estimation import (  # noqa: E402
    PceConfig,
    PceEstimator,
    PceMlConfig,
    PceMlEstimator,
    VehicleConfig,
    VehicleEstimator,
)
from can_mass.sim import Scenario, simulate  # noqa: E402
from can_mass.sim.scenario import Payload  # noqa: E402
from tools.results_md import printed_tables, write_section  # noqa: E402

TS = 0.005
CHECKS = (30.0, 60.0, 120.0, 300.0)
CALIB_FROM = 60.0
METHODS = ("vehicle", "PCE-ML", "paper")
RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results.md"
BEGIN, END = "<!-- full-vehicle:begin -->", "<!-- full-vehicle:end -->"


@dataclass(frozen=True)
class Run:
    """One drawn drive."""

    seed: int
    speed: float
    vehicle: str
    total_mass: float
    cg_from_front: float
    cg_lateral: float
    pitch_index: float
    roll_index: float
    coherence: float
    frame_torsion: float | None
    duration: float
    payload: tuple[float, float, float] | None = None  # (kg, x, y) at the stop
    antialias_hz: float | None = None  # the sensors' anti-alias low-pass (None: off, the default)

    def scenario(self) -> Scenario:
        prof = VehicleProfile.named(self.vehicle)
        kw: dict[str, Any] = {}
        if self.payload is not None:
            v, stop, length = self.speed, 150.0, 20.0
            kw["speed_profile"] = ((0.0, v), (stop - 2.0, v), (stop, 0.0), (stop + length, 0.0),
                                   (stop + length + 2.0, v))  # fmt: skip
            kw["payloads"] = (Payload(stop + 10.0, *self.payload),)
        return Scenario(
            duration=self.duration, speed=self.speed, vehicle=prof, total_mass=self.total_mass,
            cg_from_front=self.cg_from_front, cg_lateral=self.cg_lateral,
            pitch_index=self.pitch_index, roll_index=self.roll_index,
            track_coherence=self.coherence, frame_torsion=self.frame_torsion, seed=self.seed,
            antialias_hz=self.antialias_hz, **kw,
        )  # fmt: skip


def draw(seed: int, speed: float, duration: float, payload: bool = False) -> Run:
    """A run's load over the prior (the same seed and speed, the same run)."""
    rng = np.random.default_rng([seed, round(speed * 10), 19])
    vehicle = "truck" if seed % 2 else "hmmwv"
    prior = VehicleProfile.named(vehicle).prior
    twist = None
    if vehicle == "truck" and seed % 4 == 3:
        twist = float(10 ** rng.uniform(math.log10(3e5), math.log10(3e6)))
    m = float(rng.uniform(*prior.total_mass))
    a = float(rng.uniform(*prior.cg_from_front))
    e = float(rng.uniform(*prior.cg_lateral))
    load = None
    if payload:
        prof = VehicleProfile.named(vehicle)
        # 700 kg where the CG stays inside the prior: near the load's own centre.
        x = float(np.clip(a + rng.uniform(-0.6, 0.6), 0.3, prof.wheelbase - 0.3))
        y = float(rng.uniform(-0.4, 0.4))
        m = min(m, prior.total_mass[1] - 800.0)
        load = (700.0, x, y)
    return Run(seed, speed, vehicle, m, a, e, float(rng.uniform(0.7, 1.3)),
               float(rng.uniform(0.7, 1.3)), float(rng.uniform(0.0, 1.0)), twist, duration,
               load)  # fmt: skip


def _per_axle(make: Any, zu: np.ndarray, zs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two per-corner estimators, front corners on axle 0, rear on axle 1: (T, 4) mass, std."""
    mass, std = np.empty(zu.shape), np.empty(zu.shape)
    for axle, cols in ((0, [0, 1]), (1, [2, 3])):
        out = make(axle).run(zu[:, cols], zs[:, cols])
        mass[:, cols], std[:, cols] = out.mass, out.mass_std
    return mass, std


def measure(run: Run, cached: dict[str, Any] | None = None) -> dict[str, Any]:
    """Simulate one run and score the three estimators on it; given a ``cached`` result of the
    same run, only the vehicle estimator (the others' figures are taken from it)."""
    t0 = time.process_time()
    # The simulated vehicle's springs and gains are exactly the profile's: the estimators are
    # told so (tolerances 0, issue 20), and their 1-sigma is the fit's own, as this Monte
    # Carlo's coverage bands (55-85 % at 1 sigma) mean. tools/calibration_mc.py draws springs
    # off the profile and scores the std with the tolerances.
    prof = replace(VehicleProfile.named(run.vehicle), spring_tolerance=0.0,
                   sensor_gain_tolerance=0.0)  # fmt: skip
    drive = simulate(run.scenario())
    zu, zs = drive.zu_dd, drive.zs_dd
    truth_total = drive.total_mass
    truth_corner = drive.mass
    truth_split = drive.axle_loads[:, 0] / drive.total_mass
    out: dict[str, Any] = {"run": run.__dict__, "methods": {}}
    r = VehicleEstimator(VehicleConfig(profile=prof)).run(zu, zs)
    series = {"vehicle": (r.corner_load, r.corner_load_std, r.total_mass, r.total_mass_std)}
    if cached is None:
        ml = _per_axle(lambda ax: PceMlEstimator(PceMlConfig().for_vehicle(prof, ax), 2), zu, zs)
        pa = _per_axle(lambda ax: PceEstimator(PceConfig().for_vehicle(prof, ax), 2), zu, zs)
        series["PCE-ML"] = (ml[0], ml[1], ml[0].sum(axis=1), np.sqrt((ml[1] ** 2).sum(axis=1)))
        series["paper"] = (pa[0], pa[1], pa[0].sum(axis=1), np.sqrt((pa[1] ** 2).sum(axis=1)))
    else:
        out["methods"].update({m: v for m, v in cached["methods"].items() if m != "vehicle"})
    n = zu.shape[0]
    t = np.arange(1, n + 1) * TS
    for name, (corner, corner_std, total, total_std) in series.items():
        tot_err = total / truth_total - 1.0
        cor_err = corner / truth_corner - 1.0
        split = corner[:, :2].sum(axis=1) / corner.sum(axis=1)
        sel = t >= CALIB_FROM
        res: dict[str, Any] = {
            "total": {c: float(tot_err[min(n, round(c / TS)) - 1]) for c in CHECKS if c <= t[-1]},
            "corner_300": float(np.max(np.abs(cor_err[-1]))),
            "split_pp": float(100.0 * (split[-1] - truth_split[-1])),
            "total_in1": float(np.mean(np.abs(total - truth_total)[sel] <= total_std[sel])),
            "total_in2": float(np.mean(np.abs(total - truth_total)[sel] <= 2 * total_std[sel])),
            "corner_in1": float(np.mean(np.abs(corner - truth_corner)[sel] <= corner_std[sel])),
            "corner_in2": float(np.mean(np.abs(corner - truth_corner)[sel] <= 2 * corner_std[sel])),
        }
        out["methods"][name] = res
    veh = out["methods"]["vehicle"]
    veh["cg"] = {c: float(r.cg_from_front[min(n, round(c / TS)) - 1] - drive.cg_from_front[-1])
                 for c in (120.0, 300.0) if c <= t[-1]}  # fmt: skip
    veh["cg_lateral_300"] = float(r.cg_lateral[-1] - drive.cg_lateral[-1])
    if run.payload is not None:
        moving = drive.speed > 0.0
        back = int(np.flatnonzero(moving & (t > 160.0))[0])  # driving on after the stop
        k = min(n - 1, back + round(45.0 / TS))
        parked = (~moving) & (t > 150.0)
        veh["payload_total"] = float(r.total_mass[k] / truth_total[k] - 1.0)
        veh["payload_cg"] = float(r.cg_from_front[k] - drive.cg_from_front[k])
        veh["parked_drift_kg"] = float(np.ptp(r.total_mass[parked][400:]))
    out["cpu_s"] = time.process_time() - t0
    return out


def _remeasure(job: tuple[Run, dict[str, Any] | None]) -> dict[str, Any]:
    """:func:`measure` of ``(run, cached)`` (one argument, for ``pool.map``)."""
    return measure(*job)


def _pct(x: float) -> str:
    return f"{100.0 * x:+.2f}"


def _worst(values: list[float]) -> float:
    return max(abs(v) for v in values) if values else float("nan")


def _header(*names: str) -> list[str]:
    """A markdown table's header and rule."""
    return ["| " + " | ".join(names) + " |", "|" + "---|" * len(names)]


def tables(results: list[dict[str, Any]]) -> str:
    """The markdown: per method the worst and mean, then per speed, index and coherence."""
    lines: list[str] = []
    plain = [r for r in results if r["run"]["payload"] is None]
    lines += _header("method", "runs", "worst total 30 s [%]", "60 s", "120 s", "300 s",
                     "mean total 300 s [%]", "worst corner 300 s [%]", "worst split 300 s [pp]",
                     "total in 1 / 2 sigma", "corners in 1 / 2 sigma")  # fmt: skip
    for name in METHODS:
        rows = [r["methods"][name] for r in plain]
        worst = [_worst([x["total"].get(c, float("nan")) for x in rows]) for c in CHECKS]
        mean300 = float(np.mean([abs(x["total"][300.0]) for x in rows if 300.0 in x["total"]]))
        lines.append(
            f"| {name} | {len(rows)} | " + " | ".join(f"{100 * w:.2f}" for w in worst)
            + f" | {100 * mean300:.2f} | {100 * _worst([x['corner_300'] for x in rows]):.2f} | "
            f"{_worst([x['split_pp'] for x in rows]):.2f} | "
            f"{100 * np.mean([x['total_in1'] for x in rows]):.0f} / "
            f"{100 * np.mean([x['total_in2'] for x in rows]):.0f} % | "
            f"{100 * np.mean([x['corner_in1'] for x in rows]):.0f} / "
            f"{100 * np.mean([x['corner_in2'] for x in rows]):.0f} % |"
        )  # fmt: skip
    veh = [r["methods"]["vehicle"] for r in plain]
    cg120 = 100 * _worst([v["cg"].get(120.0, float("nan")) for v in veh])
    cg300 = 100 * _worst([v["cg"].get(300.0, float("nan")) for v in veh])
    lat300 = 100 * _worst([v["cg_lateral_300"] for v in veh])
    cg_line = (
        f"Vehicle estimator, centre of gravity: worst |a error| at 120 s {cg120:.1f} cm, at "
        f"300 s {cg300:.1f} cm; worst |e error| at 300 s {lat300:.1f} cm."
    )
    lines += ["", cg_line]
    for label, key, bins in (
        ("speed [m/s]", "speed", None),
        ("pitch index", "pitch_index", (0.7, 0.9, 1.1, 1.3)),
        ("roll index", "roll_index", (0.7, 0.9, 1.1, 1.3)),
        ("coherence", "coherence", (0.0, 0.34, 0.67, 1.0)),
        ("vehicle", "vehicle", None),
    ):
        lines += ["", *_header(label, "method", "runs", "worst total 300 s [%]",
                                "mean signed total 300 s [%]", "worst corner 300 s [%]",
                                "worst split [pp]")]  # fmt: skip
        if bins is None:
            groups = sorted({r["run"][key] for r in plain})
            members = [(str(g), [r for r in plain if r["run"][key] == g]) for g in groups]
        else:
            members = [(f"{lo:.2f}-{hi:.2f}", [r for r in plain if lo <= r["run"][key] < hi
                                                 or (hi == bins[-1] and r["run"][key] == hi)])
                       for lo, hi in itertools.pairwise(bins)]  # fmt: skip
        for group, rs in members:
            if not rs:
                continue
            for name in METHODS:
                rows = [r["methods"][name] for r in rs]
                t300 = [x["total"][300.0] for x in rows if 300.0 in x["total"]]
                lines.append(
                    f"| {group} | {name} | {len(rows)} | {100 * _worst(t300):.2f} | "
                    f"{100 * float(np.mean(t300)):+.2f} | "
                    f"{100 * _worst([x['corner_300'] for x in rows]):.2f} | "
                    f"{_worst([x['split_pp'] for x in rows]):.2f} |"
                )
    lines += ["", *_by_frame(plain)]
    loaded = [r for r in results if r["run"]["payload"] is not None]
    if loaded:
        title = "After 700 kg put on at a 20 s stop (vehicle estimator), 45 s of driving after it:"
        lines += ["", title, ""]
        lines += _header("seed", "vehicle", "speed", "total error [%]", "a error [cm]",
                         "drift while parked [kg]")  # fmt: skip
        for r in loaded:
            v = r["methods"]["vehicle"]
            lines.append(
                f"| {r['run']['seed']} | {r['run']['vehicle']} | {r['run']['speed']} | "
                f"{_pct(v['payload_total'])} | {100 * v['payload_cg']:+.1f} | "
                f"{v['parked_drift_kg']:.1f} |"
            )
    return "\n".join(lines)


def _by_frame(plain: list[dict[str, Any]]) -> list[str]:
    """The vehicle estimator against issue 19's acceptance lines, by vehicle and frame, the
    truck's speeds apart (its wheel sensors clip at 8-12 m/s, docs/ml_design.md)."""

    def kind(r: dict[str, Any]) -> str:
        run = r["run"]
        if run["vehicle"] != "truck":
            return str(run["vehicle"])
        frame = "rigid" if run["frame_torsion"] is None else "twisting frame"
        speed = "1.5-4 m/s" if run["speed"] < 6.0 else f"{run['speed']:g} m/s"
        return f"truck, {frame}, {speed}"

    title = ("Vehicle estimator by vehicle and frame (issue 19's acceptance: 3 / 2 / 1 / 0.5 %, "
             "CG 5 / 2 cm at 120 / 300 s, corners 2 %, split 0.5 pp, 1 sigma 55-85 %, "
             "2 sigma >= 90 %):")  # fmt: skip
    lines = [title, ""]
    lines += _header("runs of", "runs", "worst total 30 / 60 / 120 / 300 s [%]",
                     "worst a 120 / 300 s [cm]", "worst corner 300 s [%]",
                     "worst split 300 s [pp]", "total in 1 / 2 sigma",
                     "corners in 1 / 2 sigma")  # fmt: skip
    order = {kind(r): (r["run"]["vehicle"], r["run"]["frame_torsion"] is not None,
                       min(r["run"]["speed"], 4.0)) for r in plain}  # fmt: skip
    for group in sorted(order, key=order.__getitem__):
        rows = [r["methods"]["vehicle"] for r in plain if kind(r) == group]
        worst = [_worst([x["total"].get(c, float("nan")) for x in rows]) for c in CHECKS]
        cg = [100 * _worst([x["cg"].get(c, float("nan")) for x in rows]) for c in (120.0, 300.0)]
        lines.append(
            f"| {group} | {len(rows)} | " + " / ".join(f"{100 * w:.2f}" for w in worst)
            + f" | {cg[0]:.1f} / {cg[1]:.1f} | {100 * _worst([x['corner_300'] for x in rows]):.2f}"
            f" | {_worst([x['split_pp'] for x in rows]):.2f} | "
            f"{100 * np.mean([x['total_in1'] for x in rows]):.0f} / "
            f"{100 * np.mean([x['total_in2'] for x in rows]):.0f} % | "
            f"{100 * np.mean([x['corner_in1'] for x in rows]):.0f} / "
            f"{100 * np.mean([x['corner_in2'] for x in rows]):.0f} % |"
        )  # fmt: skip
    return lines


def write_results(text: str, command: str) -> None:
    """Put the section into docs/results.md (replacing an earlier one)."""
    intro = (
        "The full-vehicle Monte Carlo (`tools/vehicle_mc.py`): issue 18's baseline of the "
        "per-corner estimators on a full vehicle and issue 19's vehicle estimator, on the same "
        "runs. Made by"
    )
    write_section((BEGIN, END), "Full vehicle", intro, command, text, RESULTS)


def _cache_path(folder: Path, run: dict[str, Any]) -> Path:
    tag = "p" if run["payload"] is not None else "r"
    aa = run.get("antialias_hz")
    tail = "" if aa is None else f"_aa{aa:g}"  # another simulated drive: its own file
    return folder / f"{tag}{run['seed']}_{run['speed']:g}_{run['duration']:g}{tail}.json"


def _cached(folder: Path | None, run: Run) -> dict[str, Any] | None:
    if folder is None:
        return None
    path = _cache_path(folder, run.__dict__)
    if not path.exists():
        return None
    res: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    res["run"]["payload"] = tuple(res["run"]["payload"]) if res["run"]["payload"] else None
    res["methods"] = {
        m: {**v, "total": {float(k): x for k, x in v["total"].items()},
            **({"cg": {float(k): x for k, x in v["cg"].items()}} if "cg" in v else {})}
        for m, v in res["methods"].items()
    }  # fmt: skip
    return res


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.vehicle_mc", description=__doc__)
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--speeds", type=float, nargs="+", default=[1.5, 4.0, 8.0, 12.0])
    parser.add_argument("--duration", type=float, default=300.0)
    parser.add_argument("--payload-seeds", type=int, default=4, help="payload runs per speed")
    parser.add_argument("--payload-speeds", type=float, nargs="+", default=[4.0, 8.0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--write", action="store_true", help="write docs/results.md")
    parser.add_argument("--cache", type=Path, help="keep each run's result here (JSON); runs "
                        "already there are not run again")  # fmt: skip
    parser.add_argument("--cached-only", action="store_true", help="only the runs in --cache "
                        "(the tables of a Monte Carlo cut short)")  # fmt: skip
    parser.add_argument("--recompute", choices=["vehicle"], help="for runs already in --cache, "
                        "run again only the vehicle estimator (the per-corner baselines do not "
                        "change with it) and update the cache")  # fmt: skip
    parser.add_argument("--vehicle", choices=["hmmwv", "truck"], help="only this vehicle's runs "
                        "(of the same draws)")  # fmt: skip
    parser.add_argument("--antialias", type=float, metavar="HZ", help="the simulated sensors' "
                        "anti-alias low-pass on both channels (default off, as the world's "
                        "default sensor; docs/ml_design.md 11)")  # fmt: skip
    args = parser.parse_args(argv)
    # Seed by seed, every speed of a seed in turn: a run cut short still covers every speed.
    runs = [draw(s, v, args.duration) for s in range(args.seeds) for v in args.speeds]
    runs += [draw(100 + s, v, max(args.duration, 215.0), payload=True)
             for s in range(args.payload_seeds) for v in args.payload_speeds]  # fmt: skip
    runs = [
        replace(r, antialias_hz=args.antialias) for r in runs if args.vehicle in (None, r.vehicle)
    ]
    t0 = time.time()
    results: list[dict[str, Any]] = []
    todo: list[tuple[Run, dict[str, Any] | None]] = []
    for run in runs:
        cached = _cached(args.cache, run)
        if cached is None:
            if not args.cached_only:
                todo.append((run, None))
        elif args.recompute:
            todo.append((run, cached))
        else:
            results.append(cached)
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for i, res in enumerate(pool.map(_remeasure, todo), 1):
            results.append(res)
            if args.cache is not None:
                args.cache.mkdir(parents=True, exist_ok=True)
                _cache_path(args.cache, res["run"]).write_text(json.dumps(res), encoding="utf-8")
            r, v = res["run"], res["methods"]["vehicle"]["total"]
            print(f"[{i}/{len(todo)}] seed {r['seed']} {r['vehicle']} {r['speed']} m/s: vehicle "
                  f"total {', '.join(_pct(x) for x in v.values())} % ({res['cpu_s']:.0f} s CPU)",
                  file=sys.stderr, flush=True)  # fmt: skip
    text, command = printed_tables("tools.vehicle_mc", argv, tables(results), len(results), t0)
    if args.write:
        write_results(text, command)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
