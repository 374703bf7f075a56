"""A load change: the vehicle stops, cargo goes on some corners only, and it drives on.

Every registered estimator runs through the change unaware of it (no reset), as a daemon
that is not told would. Reported: the error just before the stop, 45 s after the change
on the changed and on the unchanged corners, and at the end.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from can_mass.sim import CORNERS, TS, LoadChange, Scenario

from ..config import LoadChangeConfig
from ..estimators import Spec
from ..metrics import FloatArray, band, plot_indices, series
from ..runs import simulate_scenarios
from ..table import Table

FIGURE = "fig13_load_change.png"


@dataclass(frozen=True)
class CornerGroup:
    """One estimator on one group of corners (the changed or the unchanged ones)."""

    mass: FloatArray  # (P, n) plotted estimates [kg]
    truth: FloatArray  # (P,) true mass of the group's first column [kg]
    abs_err: dict[str, FloatArray]  # moment -> (n,) |relative error| [1]


@dataclass(frozen=True)
class LoadChangeResult:
    config: LoadChangeConfig
    t: FloatArray  # (P,) plotted times [s]
    moments: dict[str, float]  # moment name -> time [s]
    groups: dict[str, dict[str, CornerGroup]]  # estimator -> "changed"/"unchanged" -> group


def scenario(cfg: LoadChangeConfig, seed: int) -> Scenario:
    """The drive: ``speed``, a stop of ``stop_s`` around ``change_at`` with the load change in
    its middle, then ``speed`` again."""
    half = 0.5 * cfg.stop_s
    stop, go = cfg.change_at - half, cfg.change_at + half
    profile = (
        (0.0, cfg.speed),
        (stop - cfg.ramp_s, cfg.speed),
        (stop, 0.0),
        (go, 0.0),
        (go + cfg.ramp_s, cfg.speed),
    )
    return Scenario(
        model="quarter-car",  # the paper's world
        seed=seed,
        duration=cfg.duration,
        speed_profile=profile,
        masses=(cfg.base_mass,) * 4,
        load_changes=tuple(
            LoadChange(cfg.change_at, c, cfg.base_mass + cfg.added_mass)
            for c in cfg.changed_corners
        ),
    )


def moments(cfg: LoadChangeConfig) -> dict[str, float]:
    """Where the error is reported [s]."""
    return {
        "before the stop": cfg.change_at - 0.5 * cfg.stop_s - cfg.ramp_s,
        f"{cfg.after_s:g} s after": cfg.change_at + cfg.after_s,
        "end": cfg.duration,
    }


def run(cfg: LoadChangeConfig, specs: Sequence[Spec]) -> LoadChangeResult:
    runs = simulate_scenarios([scenario(cfg, s) for s in cfg.seeds], cfg.chunk)
    corner = np.arange(runs.n) % 4
    changed = np.isin(corner, cfg.changed_corners)
    idx = plot_indices(runs.zs.shape[0], cfg.plot_step)
    at = {name: min(round(t / TS), runs.zs.shape[0] - 1) for name, t in moments(cfg).items()}
    groups: dict[str, dict[str, CornerGroup]] = {}
    for s in specs:
        est = s.make(runs.n).run(runs.zu, runs.zs).mass
        err = np.abs(est - runs.mass) / runs.mass
        groups[s.name] = {
            tag: CornerGroup(
                est[idx][:, cols],
                runs.mass[idx, np.flatnonzero(cols)[0]],
                {m: err[k, cols] for m, k in at.items()},
            )
            for tag, cols in (("changed", changed), ("unchanged", ~changed))
        }
    return LoadChangeResult(cfg, runs.t[idx], moments(cfg), groups)


def record(res: LoadChangeResult) -> dict[str, Any]:
    cfg = res.config
    cols = ["estimator"]
    for m in res.moments:
        cols += [f"{tag} {m} median [%]" for tag in ("changed", "unchanged")]
        cols += [f"{tag} {m} worst [%]" for tag in ("changed", "unchanged")]
    tab = Table("load_change", cols)
    for name, g in res.groups.items():
        cells: list[Any] = [name]
        for m in res.moments:
            cells += [
                (100 * float(np.median(g[tag].abs_err[m])), ".2f")
                for tag in ("changed", "unchanged")
            ]
            cells += [
                (100 * float(np.max(g[tag].abs_err[m])), ".2f") for tag in ("changed", "unchanged")
            ]
        tab.add(*cells)
    return {
        "tables": {"load_change": tab.as_json()},
        "figures": [FIGURE],
        "series": {
            "t": series(res.t),
            "groups": {
                name: {
                    tag: {"mass": band(grp.mass), "truth": series(grp.truth)}
                    for tag, grp in g.items()
                }
                for name, g in res.groups.items()
            },
        },
        "facts": {
            "seeds": list(cfg.seeds),
            "speed": cfg.speed,
            "duration_s": cfg.duration,
            "change_at": cfg.change_at,
            "stop_s": cfg.stop_s,
            "ramp_s": cfg.ramp_s,
            "base_mass": cfg.base_mass,
            "added_mass": cfg.added_mass,
            "changed_names": [CORNERS[c] for c in cfg.changed_corners],
            "unchanged_names": [c for i, c in enumerate(CORNERS) if i not in cfg.changed_corners],
            "after_s": cfg.after_s,
            "target": cfg.target,
            "moments": res.moments,
        },
    }
