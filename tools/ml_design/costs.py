"""What each model costs per four-corner sample, all measured back to back in one process.

CPU time of this process (``time.process_time``), the best of ``repeats``, on one simulated
four-corner drive: the machine is shared, so compare the rows as ratios of one run.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from can_mass.bench import cpu_per_step
from can_mass.estimation import PceMlConfig, PceMlEstimator
from can_mass.estimation.collocation import NodeBank
from can_mass.estimation.likelihood import Sums
from tools.paper.table import Table

from .config import CostConfig, Grid
from .drives import simulated
from .galerkin import GalerkinMl
from .nodes import Points, node_bank, outputs
from .variants import LinearDampingConfig, grid_name


def costs(cfg: CostConfig, grids: tuple[Grid, ...]) -> list[Table]:
    """The Galerkin ML's and the collocation model's propagate-and-sum loops (this tool's code,
    the same shape for both), and the whole PCE-ML four-corner step (the package's) for each
    node grid in ``grids`` and each other variant of :mod:`.accuracy`."""
    d = simulated(3.2, 1, cfg.seconds)
    zu, zs = d.zu, d.zs
    samples = zu.shape[0]
    ml = PceMlConfig()
    gal = GalerkinMl()
    bank = node_bank(ml.nodes, "log", ml)
    rows: list[tuple[str, str, float]] = [
        (
            "Galerkin ML, S = 7: propagate X, fold sum z X and sum X X^T (tool loop)",
            f"{gal.states} coupled states",
            _best(lambda: gal.accumulate(zu, zs, []), cfg.repeats) / samples,
        ),
        (
            f"collocation {grid_name(ml.nodes)}: propagate nodes, fold the same sums (tool loop)",
            f"{bank.size} nodes x 2 states",
            _best(lambda: _collocation_loop(bank, zu, zs), cfg.repeats) / samples,
        ),
    ]
    configs = [(f"PCE-ML step, default {grid_name(ml.nodes)}", ml)]
    configs += [
        (f"PCE-ML step, collocation {grid_name(g)}", replace(ml, nodes=g))
        for g in grids
        if g != ml.nodes
    ]
    configs += [
        ("PCE-ML step, damping nodes linear in b", LinearDampingConfig()),
        ("PCE-ML step, noise twins off (input_noise_std = 0)", replace(ml, input_noise_std=0.0)),
        ("PCE-ML step, crossing correction on", replace(ml, crossing_correction=True)),
        ("PCE-ML step, whitening off (whitening_ratio = 0)", replace(ml, whitening_ratio=0.0)),
    ]
    for label, config in configs:
        est = PceMlEstimator(config, count=4)
        size = f"{est._bank.size} nodes + {est._bank.size} noise twins"
        rows.append((label, size, cpu_per_step(est, zu, zs, cfg.repeats, kind="list")))
    reference = rows[2][2]  # the default PCE-ML step
    tab = Table("costs", ["what", "model size", "us per four-corner sample", "x the default step"])
    for label, size, seconds in rows:
        tab.add(label, size, (seconds * 1e6, ".1f"), (seconds / reference, ".2f"))
    return [tab]


def _collocation_loop(bank: NodeBank, zu: np.ndarray, zs: np.ndarray) -> None:
    sums = Sums.zeros(zu.shape[1], bank.size)
    twin = np.zeros((zu.shape[1], bank.size))
    blocks = outputs(Points.of_bank(bank), bank.ks, zu)
    for start, y in zip(range(0, zu.shape[0], 20), blocks, strict=True):
        z = zs[start : start + y.shape[1]].T
        sums.accumulate(y, z, np.ones(z.shape), twin)


def _best(work: Callable[[], object], repeats: int) -> float:
    """Best-of-``repeats`` CPU seconds of ``work()``."""
    best = float("inf")
    for _ in range(max(1, repeats)):
        t0 = time.process_time()
        work()
        best = min(best, time.process_time() - t0)
    return best
