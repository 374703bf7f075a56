"""Issue 9's acceptance Monte Carlo: every registered estimator on seeds x 4 corners at each
speed, masses spread over the prior, plus drives with every corner at a prior edge."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from can_mass.sim import TS, Scenario

from ..config import MonteCarloConfig
from ..estimators import Spec
from ..metrics import EstimateLike, FloatArray, plot_indices, series
from ..runs import Runs, simulate_chunks
from ..table import Cell, Table

FIGURE = "fig12_montecarlo.png"


@dataclass(frozen=True)
class ColumnStats:
    """One estimator over N corner-runs, per column.

    Attributes
    ----------
    abs_err : dict of float to ndarray (N,)
        Check time [s] -> |relative mass error| there [1].
    in_1, in_2 : ndarray, shape (N,)
        Samples at t >= calib_from with |mass error| <= 1 (2) of the estimator's mass_std.
    counted : int
        Samples per column at t >= calib_from.
    curve : ndarray, shape (P, N)
        |relative mass error| at the plotted times [1].
    """

    abs_err: dict[float, FloatArray]
    in_1: FloatArray
    in_2: FloatArray
    counted: int
    curve: FloatArray

    @classmethod
    def measure(cls, out: EstimateLike, runs: Runs, cfg: MonteCarloConfig) -> ColumnStats:
        err = np.abs(out.mass - runs.mass) / runs.mass
        sel = runs.t >= cfg.calib_from
        abs_kg = np.abs(out.mass - runs.mass)[sel]
        std = out.mass_std[sel]
        last = err.shape[0] - 1
        return cls(
            abs_err={ct: err[min(round(ct / TS), last)] for ct in cfg.check_times},
            in_1=np.sum(abs_kg <= std, axis=0),
            in_2=np.sum(abs_kg <= 2.0 * std, axis=0),
            counted=int(np.count_nonzero(sel)),
            curve=err[plot_indices(err.shape[0], cfg.plot_step)],
        )

    @classmethod
    def concat(cls, parts: Sequence[ColumnStats]) -> ColumnStats:
        return cls(
            abs_err={ct: np.concatenate([p.abs_err[ct] for p in parts]) for ct in parts[0].abs_err},
            in_1=np.concatenate([p.in_1 for p in parts]),
            in_2=np.concatenate([p.in_2 for p in parts]),
            counted=parts[0].counted,
            curve=np.concatenate([p.curve for p in parts], axis=1),
        )

    def select(self, columns: NDArray[np.bool_]) -> ColumnStats:
        """The same measures on the selected columns only."""
        return ColumnStats(
            abs_err={ct: e[columns] for ct, e in self.abs_err.items()},
            in_1=self.in_1[columns],
            in_2=self.in_2[columns],
            counted=self.counted,
            curve=self.curve[:, columns],
        )

    def within(self) -> tuple[float, float]:
        """Fraction of the counted samples, all columns, within 1 and 2 sigma."""
        total = self.counted * self.in_1.size
        return float(self.in_1.sum() / total), float(self.in_2.sum() / total)


@dataclass(frozen=True)
class SpeedStats:
    random: ColumnStats  # the drives with masses drawn over the prior
    edges: dict[float, ColumnStats]  # edge mass [kg] -> drives with every corner at it


@dataclass(frozen=True)
class MonteCarloResult:
    config: MonteCarloConfig
    t: FloatArray  # (P,) plotted times [s]
    masses: FloatArray  # (seeds, 4) the drawn masses [kg], the same at every speed
    stats: dict[str, dict[float, SpeedStats]]  # estimator -> speed -> stats


def drawn_masses(cfg: MonteCarloConfig) -> FloatArray:
    """Per seed, the four corners' masses [kg]: uniform over the prior, seeded per seed, so a
    seed's masses do not depend on how many seeds run."""
    lo, hi = cfg.mass_range
    return np.array(
        [np.random.default_rng([cfg.mass_seed, s]).uniform(lo, hi, 4) for s in cfg.seeds]
    )


@dataclass(frozen=True)
class Drive:
    scenario: Scenario
    speed: float  # [m/s]
    edge: float | None  # every corner at this mass [kg], or None: masses drawn over the prior


def plan_drives(cfg: MonteCarloConfig) -> list[Drive]:
    """Every drive of the Monte Carlo: the random-mass seeds and the edge seeds at each speed."""
    masses = drawn_masses(cfg)
    out = []
    for speed in cfg.speeds:
        base = Scenario(model="quarter-car", speed=speed, duration=cfg.duration)
        for seed, m in zip(cfg.seeds, masses, strict=True):
            out.append(Drive(replace(base, seed=seed, masses=tuple(m)), speed, None))
        for edge in cfg.edge_masses:
            for seed in cfg.edge_seeds:
                out.append(Drive(replace(base, seed=seed, masses=(edge,) * 4), speed, edge))
    return out


def run(cfg: MonteCarloConfig, specs: Sequence[Spec]) -> MonteCarloResult:
    """Every estimator on every drive. Drives of all speeds share one batch (``cfg.chunk``
    drives at a time): a wide batch costs far less per estimator-step than many narrow ones."""
    drives = plan_drives(cfg)
    parts: dict[str, list[ColumnStats]] = {s.name: [] for s in specs}
    for runs in simulate_chunks([d.scenario for d in drives], cfg.chunk):
        for s in specs:
            out = s.make(runs.n).run(runs.zu, runs.zs)
            parts[s.name].append(ColumnStats.measure(out, runs, cfg))
    speed = np.repeat([d.speed for d in drives], 4)
    edge = np.repeat([np.nan if d.edge is None else d.edge for d in drives], 4)
    stats: dict[str, dict[float, SpeedStats]] = {}
    for name, p in parts.items():
        every = ColumnStats.concat(p)
        stats[name] = {
            v: SpeedStats(
                every.select((speed == v) & np.isnan(edge)),
                {m: every.select((speed == v) & (edge == m)) for m in cfg.edge_masses},
            )
            for v in cfg.speeds
        }
    t = np.asarray(plot_indices(round(cfg.duration / TS), cfg.plot_step) * TS, dtype=np.float64)
    return MonteCarloResult(cfg, t, drawn_masses(cfg), stats)


def _verdict(worst: dict[float, float], within: tuple[float, float], cfg: MonteCarloConfig) -> str:
    """Issue 9's acceptance on one row: "met", or what is missed."""
    missed = [f"{ct:g} s" for ct, limit in cfg.targets if worst[ct] > limit]
    for k, (value, (lo, hi)) in enumerate(zip(within, cfg.calib_targets, strict=True)):
        if not lo <= value <= hi:
            missed.append(f"{k + 1} sigma")
    return "met" if not missed else "missed: " + ", ".join(missed)


def _main_table(res: MonteCarloResult) -> Table:
    cfg = res.config
    cols = ["estimator", "speed [m/s]"]
    for ct in cfg.check_times:
        cols += [f"abs err {ct:g} s median [%]", f"abs err {ct:g} s worst [%]"]
    cols += ["within 1 std [%]", "within 2 std [%]", "issue 9 targets"]
    tab = Table("montecarlo", cols)
    for name, by_speed in res.stats.items():
        for speed, st in by_speed.items():
            worst = {ct: 100 * float(st.random.abs_err[ct].max()) for ct in cfg.check_times}
            within = tuple(100 * w for w in st.random.within())
            cells: list[Cell] = [name, (speed, "g")]
            for ct in cfg.check_times:
                cells += [
                    (100 * float(np.median(st.random.abs_err[ct])), ".2f"),
                    (worst[ct], ".2f"),
                ]
            cells += [
                (within[0], ".1f"),
                (within[1], ".1f"),
                _verdict(worst, (within[0], within[1]), cfg),
            ]
            tab.add(*cells)
    return tab


def _edge_table(res: MonteCarloResult) -> Table:
    cfg = res.config
    cols = ["estimator", "mass [kg]"] + [f"abs err {ct:g} s worst [%]" for ct in cfg.check_times]
    tab = Table(
        "montecarlo_edges", [*cols, f"within {cfg.edge_target:g} % at {cfg.check_times[-1]:g} s"]
    )
    for name, by_speed in res.stats.items():
        for m in cfg.edge_masses:
            worst = [
                100 * max(float(st.edges[m].abs_err[ct].max()) for st in by_speed.values())
                for ct in cfg.check_times
            ]
            tab.add(
                name,
                (m, "g"),
                *((w, ".2f") for w in worst),
                "yes" if worst[-1] <= cfg.edge_target else "no",
            )
    return tab


def record(res: MonteCarloResult) -> dict[str, Any]:
    cfg = res.config
    curves = {
        f"{speed:g}": {
            name: {
                "median": series(100 * np.median(by_speed[speed].random.curve, axis=1)),
                "worst": series(100 * np.max(by_speed[speed].random.curve, axis=1)),
            }
            for name, by_speed in res.stats.items()
        }
        for speed in cfg.speeds
    }
    return {
        "tables": {
            "montecarlo": _main_table(res).as_json(),
            "montecarlo_edges": _edge_table(res).as_json(),
        },
        "figures": [FIGURE],
        "series": {"t": series(res.t), "curves": curves},
        "facts": {
            "seeds": list(cfg.seeds),
            "edge_seeds": list(cfg.edge_seeds),
            "speeds": list(cfg.speeds),
            "duration_s": cfg.duration,
            "calib_from": cfg.calib_from,
            "mass_range": list(cfg.mass_range),
            "mass_seed": cfg.mass_seed,
            "drawn_min": float(res.masses.min()),
            "drawn_max": float(res.masses.max()),
            "targets": [list(t) for t in cfg.targets],
            "edge_target": cfg.edge_target,
            "calib_targets": [list(t) for t in cfg.calib_targets],
        },
    }
