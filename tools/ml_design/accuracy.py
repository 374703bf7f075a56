"""Experiment 1: every design choice as a variant of the whole estimator, on the same drives.

Each variant is one estimator batch over all drives of a noise case (the simulator's terrain at
every speed, plus an ISO 8608 sinusoid road), observed at the same marks, so that the rows of a
table differ only in the choice they name. One table per choice:

* ``galerkin_vs_collocation`` -- the paper's intrusive Galerkin projection (S = 7, one linear
  damping) with the exact quadratic likelihood and its global minimum (:mod:`.galerkin`),
  against stochastic collocation with the two damper branches (PCE-ML);
* ``nodes`` -- the collocation grid of ``(1/m, log b_ext, log b_cmp)``;
* ``damping_axis`` -- damping nodes in ``log b`` against linear in ``b`` (:mod:`.variants`);
* ``input_noise_compensation`` -- the errors-in-variables noise twins on or off;
* ``whitening`` -- the prewhitening filter of the residual on or off (``estimation.whitening``);
* ``crossing_correction`` -- the in-step damper-switch correction (noise-free: the model floor).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from can_mass.estimation import PceMlConfig
from can_mass.sim import TS
from tools.paper.table import Table

from .config import NOISE, AccuracyConfig
from .drives import Drives, at_marks, on_sinusoid_road, relative_errors, simulated
from .galerkin import GalerkinMl
from .variants import LinearDampingConfig, grid_name

FloatArray = np.ndarray
#: The grid of the unwhitened estimator before the whitening filter (it paid for the filter).
_UNWHITENED_NODES = (7, 4, 4)
DEFAULT = (
    f"PCE-ML default: collocation {grid_name(PceMlConfig().nodes)}, log b, noise twins on, "
    f"whitened (r = {PceMlConfig().whitening_ratio:g})"
)


@dataclass(frozen=True)
class DriveSet:
    """Columns ``cols`` of a stacked record: one terrain at one speed."""

    terrain: str
    speed: float
    cols: slice


@dataclass(frozen=True)
class Variant:
    """One row kind: ``run(drives, noise)`` returns masses (C,) at each mark, or None when the
    variant is not measured at that noise."""

    label: str
    run: Callable[[Drives, float], list[FloatArray] | None]


def _pce_ml(config: PceMlConfig, marks: Sequence[float], noisy_only: bool = False) -> Callable:
    def run(d: Drives, noise: float) -> list[FloatArray] | None:
        if noisy_only and not noise:
            return None
        return at_marks(config, d.zu, d.zs, marks)

    return run


def _galerkin(cfg: AccuracyConfig, compensate: bool) -> Callable:
    gal = GalerkinMl(cfg.galerkin_order)

    def run(d: Drives, noise: float) -> list[FloatArray] | None:
        if compensate and not noise:
            return None
        sums = gal.accumulate(d.zu, d.zs, [round(t / TS) for t in cfg.marks])
        return [gal.fit(s, noise**2 if compensate else 0.0, cfg.galerkin_grid) for s in sums]

    return run


def choices(cfg: AccuracyConfig) -> dict[str, list[Variant]]:
    """Table name -> its variants, the default first where it is one of them."""
    base = PceMlConfig()
    marks = cfg.marks
    default = Variant(DEFAULT, _pce_ml(base, marks))
    s = cfg.galerkin_order
    grids = [g for g in cfg.node_grids if g != base.nodes]
    return {
        "galerkin_vs_collocation": [
            default,
            Variant(f"Galerkin ML, S = {s}, one linear damping", _galerkin(cfg, False)),
            Variant(
                f"Galerkin ML, S = {s}, one linear damping, input noise compensated",
                _galerkin(cfg, True),
            ),
        ],
        "nodes": [default]
        + [
            Variant(f"collocation {grid_name(g)}", _pce_ml(replace(base, nodes=g), marks))
            for g in grids
        ],
        "damping_axis": [
            default,
            Variant(
                f"damping nodes linear in b, {grid_name(base.nodes)}",
                _pce_ml(LinearDampingConfig(), marks),
            ),
        ],
        "input_noise_compensation": [
            default,
            Variant(
                "noise twins off (input_noise_std = 0)",
                _pce_ml(PceMlConfig(input_noise_std=0.0), marks, noisy_only=True),
            ),
        ],
        "whitening": [
            default,
            Variant(
                "whitening off (whitening_ratio = 0)",
                _pce_ml(PceMlConfig(whitening_ratio=0.0), marks),
            ),
            Variant(
                f"whitening off, collocation {grid_name(_UNWHITENED_NODES)}",
                _pce_ml(PceMlConfig(whitening_ratio=0.0, nodes=_UNWHITENED_NODES), marks),
            ),
        ],
        "crossing_correction": [
            default,
            Variant(
                "crossing correction on",
                _pce_ml(PceMlConfig(crossing_correction=True), marks),
            ),
        ],
    }


def drives(cfg: AccuracyConfig, noise: float) -> tuple[Drives, list[DriveSet]]:
    """All drives of one noise case, stacked, and where each terrain and speed sits."""
    parts: list[Drives] = []
    sets: list[DriveSet] = []
    start = 0

    def add(terrain: str, speed: float, d: Drives) -> None:
        nonlocal start
        parts.append(d)
        sets.append(DriveSet(terrain, speed, slice(start, start + d.count)))
        start += d.count

    for i, speed in enumerate(cfg.speeds):
        runs = simulated(
            speed,
            cfg.seeds,
            cfg.duration,
            inside=not noise,
            first_seed=i * cfg.seeds,
            noise_std=noise,
        )
        add("simulator", speed, runs)
    road = on_sinusoid_road(cfg.road_class, cfg.road_speed, cfg.duration, seed=1)
    if noise:
        rng = np.random.default_rng(2)
        noisy_u, noisy_s = (x + noise * rng.standard_normal(x.shape) for x in (road.zu, road.zs))
        road = replace(road, zu=noisy_u, zs=noisy_s)
    add(f"ISO 8608 class {cfg.road_class} sinusoids", cfg.road_speed, road)
    return Drives.stack(parts), sets


def accuracy(cfg: AccuracyConfig) -> list[Table]:
    """Run every distinct variant once per noise case; one table per choice."""
    tables = choices(cfg)
    results: dict[tuple[str, float], FloatArray] = {}
    sets_of: dict[float, list[DriveSet]] = {}
    for noise in (NOISE, 0.0):
        d, sets_of[noise] = drives(cfg, noise)
        for variant in {v.label: v for vs in tables.values() for v in vs}.values():
            t0 = time.perf_counter()
            masses = variant.run(d, noise)
            if masses is not None:
                results[(variant.label, noise)] = relative_errors(masses, d.masses)
            took = time.perf_counter() - t0
            print(
                f"  [{noise:.2f} m/s^2, {d.count} corners] {variant.label}: {took:.0f} s",
                file=sys.stderr,
                flush=True,
            )
    return [_table(name, vs, results, sets_of, cfg.marks) for name, vs in tables.items()]


def columns(marks: Sequence[float]) -> list[str]:
    per_mark = [c for t in marks for c in (f"worst {t:g} s [%]", f"mean {t:g} s [%]")]
    return [
        "noise [m/s^2]",
        "terrain",
        "speed [m/s]",
        "corners",
        "variant",
        *per_mark,
        f"mean signed {marks[-1]:g} s [%]",
    ]


def _table(
    name: str,
    variants: list[Variant],
    results: dict[tuple[str, float], FloatArray],
    sets_of: dict[float, list[DriveSet]],
    marks: Sequence[float],
) -> Table:
    """Per noise case, per drive set and over all of them: every variant's errors."""
    tab = Table(name, columns(marks))
    for noise, sets in sets_of.items():
        everything = DriveSet("all", float("nan"), slice(None))
        for ds in [*sets, everything]:
            for v in variants:
                errors = results.get((v.label, noise))
                if errors is None:
                    continue
                e = 100.0 * errors[:, ds.cols]
                speed = "all" if ds.terrain == "all" else (ds.speed, ".1f")
                tab.add((noise, ".2f"), ds.terrain, speed, (e.shape[1], "d"), v.label, *_cells(e))
    return tab


def _cells(e: FloatArray) -> list[tuple[float, str]]:
    """Per mark worst and mean |error| [%], then the mean signed error at the last mark."""
    mag = np.abs(e)
    cells = [c for row in mag for c in ((row.max(), ".2f"), (row.mean(), ".2f"))]
    return [*cells, (float(e[-1].mean()), "+.3f")]
