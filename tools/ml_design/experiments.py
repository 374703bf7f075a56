"""The measurements of the collocation model alone, of the noise compensation over noise
realizations and of damper pooling, one function each, returning tables (the whole-estimator
variants are :mod:`.accuracy`).

Errors are relative mass errors ``m_hat / m - 1`` in per cent; "worst" is the largest
magnitude (signed where a bias is measured), "median" the median magnitude.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from can_mass.estimation import PceMlConfig, PceMlEstimator
from can_mass.estimation import confidence as conf
from tools.paper.table import Table

from .config import NOISE, InterpolationConfig, NoiseConfig, PoolingConfig
from .drives import (
    Drives,
    at_marks,
    mixed_dampers,
    on_sinusoid_road,
    relative_errors,
    scaled_dampers,
    simulated,
)
from .nodes import measure, node_bank

FloatArray = np.ndarray


# ---------------------------------------------------------------------- cells
def _worst_median_columns(marks: Sequence[float]) -> list[str]:
    return [c for t in marks for c in (f"worst {t:g} s [%]", f"median {t:g} s [%]")]


def _worst_median(errors: FloatArray) -> list[tuple[float, str]]:
    """Per mark: largest and median |error| [%] of (marks, C) errors."""
    mag = 100.0 * np.abs(errors)
    return [c for row in mag for c in ((row.max(), ".2f"), (float(np.median(row)), ".2f"))]


def _signed_worst(values: FloatArray) -> float:
    return float(values[np.argmax(np.abs(values))])


def _bias_columns(marks: Sequence[float]) -> list[str]:
    return [c for t in marks for c in (f"mean {t:g} s [%]", f"worst {t:g} s [%]")]


def _bias(errors: FloatArray) -> list[tuple[float, str]]:
    """Per mark: mean and signed worst error [%] of (marks, C) errors."""
    pct = 100.0 * errors
    return [c for row in pct for c in ((row.mean(), "+.3f"), (_signed_worst(row), "+.3f"))]


# ---------------------------------------------------------------------- interpolation
def interpolation(cfg: InterpolationConfig) -> list[Table]:
    """Damping nodes linear in b against log b, for several node grids: the interpolation error
    of the model output and the noise-free ML mass bias (Table-I damper)."""
    ml = PceMlConfig()
    tab = Table(
        "interpolation",
        [
            "speed [m/s]",
            "damping nodes",
            "grid (1/m, b_ext, b_cmp)",
            "nodes",
            "output rms error, mean [%]",
            "worst [%]",
            "mass bias, interpolation alone: mean [%]",
            "worst [%]",
            "mass bias against the simulator: mean [%]",
            "worst [%]",
        ],
    )
    for speed in cfg.speeds:
        d = simulated(speed, cfg.seeds, cfg.duration, noise_std=0.0)
        for spacing, grids in (("log b", cfg.log_grids), ("linear b", cfg.linear_grids)):
            for grid in grids:
                bank = node_bank(grid, spacing.split()[0], ml)
                got = measure(bank, d.zu, d.zs, d.masses, ml)
                own, sim = (
                    np.asarray(m / d.masses - 1.0)[None] for m in (got.mass_own, got.mass_sim)
                )
                tab.add(
                    (speed, ".1f"),
                    spacing,
                    "x".join(map(str, grid)),
                    (bank.size, "d"),
                    (100.0 * got.interp_rms.mean(), ".3f"),
                    (100.0 * got.interp_rms.max(), ".3f"),
                    *_bias(own),
                    *_bias(sim),
                )
    return [tab]


# ---------------------------------------------------------------------- input noise
def input_noise(cfg: NoiseConfig) -> list[Table]:
    """The errors-in-variables bias: realizations of sensor noise on one noise-free drive, with
    and without the noise twins' compensation; mean and spread over the realizations."""
    drives = [
        (
            f"ISO 8608 class {cfg.road_class} sinusoid road, {cfg.road_speed:g} m/s",
            on_sinusoid_road(cfg.road_class, cfg.road_speed, cfg.duration, cfg.seed),
        ),
        (
            f"simulator terrain (class F), {cfg.sim_speed:g} m/s",
            simulated(cfg.sim_speed, 1, cfg.duration, first_seed=cfg.seed, noise_std=0.0),
        ),
    ]
    last = cfg.marks[-1]
    columns = [c for t in cfg.marks for c in (f"mean {t:g} s [%]", f"sd {t:g} s [%]")]
    tab = Table(
        "input_noise_realizations",
        [
            "drive",
            "zu'' rms [m/s^2]",
            "noise on",
            "compensation",
            *columns,
            f"se of the mean {last:g} s [%]",
            f"worst corner's mean {last:g} s [%]",
        ],
    )
    for label, base in drives:
        rms = float(np.sqrt(np.mean(base.zu_true**2)))
        for noise_on, compensation, config, zu, zs in _noise_variants(base, cfg):
            errors = relative_errors(
                at_marks(config, zu, zs, cfg.marks), np.resize(base.masses, zu.shape[1])
            )
            tab.add(label, (rms, ".2f"), noise_on, compensation, *_spread_cells(errors))
    return [tab]


def _noise_variants(
    base: Drives, cfg: NoiseConfig
) -> list[tuple[str, str, PceMlConfig, FloatArray, FloatArray]]:
    """(noise on, compensation, config, zu, zs): ``cfg.realizations`` noise draws side by side."""
    rng = np.random.default_rng(cfg.seed)
    reps = cfg.realizations
    zu, zs = np.tile(base.zu_true, reps), np.tile(base.zs_true, reps)
    noise_u, noise_s = (NOISE * rng.standard_normal(zu.shape) for _ in range(2))
    off = PceMlConfig(input_noise_std=0.0)
    return [
        ("none", "- (input_noise_std = 0)", off, base.zu_true, base.zs_true),
        (
            "zu'' only",
            f"twins, sigma_u = {NOISE} given",
            PceMlConfig(input_noise_std=NOISE),
            zu + noise_u,
            zs,
        ),
        ("zu'' only", "none (input_noise_std = 0)", off, zu + noise_u, zs),
        (
            "both channels",
            "twins, sigma_u online (default)",
            PceMlConfig(),
            zu + noise_u,
            zs + noise_s,
        ),
        ("both channels", "none (input_noise_std = 0)", off, zu + noise_u, zs + noise_s),
    ]


def _spread_cells(errors: FloatArray) -> list[tuple[float, str]]:
    """Per mark the mean error and the spread (1 sd) over realizations, averaged over corners;
    at the last mark the standard error of the mean and the worst corner's mean [%]."""
    marks, count = errors.shape
    per_run = 100.0 * errors.reshape(marks, count // 4, 4)  # (marks, realizations, corner)
    reps = per_run.shape[1]
    sd = per_run.std(axis=1, ddof=1).mean(axis=1) if reps > 1 else np.zeros(marks)
    cells = [c for m in range(marks) for c in ((per_run[m].mean(), "+.3f"), (sd[m], ".3f"))]
    corner_means = per_run[-1].mean(axis=0)
    cells.append((sd[-1] / np.sqrt(reps * 4), ".3f"))
    cells.append((_signed_worst(corner_means), "+.3f"))
    return cells


# ---------------------------------------------------------------------- pooling
def pooling(cfg: PoolingConfig) -> list[Table]:
    """Damper pooling (damper_group 4) against none (1), on Table-I vehicles and on vehicles
    whose rear dampers differ from the front ones; noise 0.54 m/s^2."""
    scale = cfg.rear_damper_scale
    vehicles = [
        ("Table I dampers", simulated(cfg.speed, cfg.seeds, cfg.duration, inside=False)),
        (
            f"rear dampers x{scale:g} of the front",
            mixed_dampers(cfg.speed, cfg.seeds, cfg.duration, scaled_dampers(scale)),
        ),
    ]
    tab = Table(
        "pooling",
        [
            "vehicle",
            "pooling",
            *_worst_median_columns(cfg.marks),
            f"pooled in fours at {cfg.marks[-1]:g} s [%]",
            "per axle [%]",
        ],
    )
    for label, d in vehicles:
        seen = at_marks(PceMlConfig(), d.zu, d.zs, cfg.marks, observe=_pooling_state)
        fours, axles = seen[-1][2], seen[-1][3]
        share = [(100.0 * fours, ".0f"), (100.0 * axles, ".0f")]
        tab.add(
            label,
            "damper_group = 4 (default)",
            *_worst_median(relative_errors([s[0] for s in seen], d.masses)),
            *share,
        )
        forced = relative_errors([s[1] for s in seen], d.masses)
        tab.add(label, "all four pooled, no consistency test", *_worst_median(forced), "-", "-")
        alone = at_marks(PceMlConfig(damper_group=1), d.zu, d.zs, cfg.marks)
        tab.add(
            label, "damper_group = 1", *_worst_median(relative_errors(alone, d.masses)), "-", "-"
        )
    return [tab]


def _pooling_state(est: PceMlEstimator) -> tuple[FloatArray, FloatArray, float, float]:
    """The estimator's masses; what pooling all four corners regardless of the consistency test
    would report; the share of corners pooled in fours and per axle.

    Reads the estimator's private fit (``_long_fit``, ``_long_judged``) and the private steps of
    :func:`can_mass.estimation.confidence.pool_dampers`: a measurement, not an interface.
    """
    xi, judged, pmap = est._long_fit.xi, est._long_judged, est._bank.pmap
    prec_d, usable = conf._damping_precision(judged)
    forced, _ = conf._condition_on_group(xi, judged.cov, prec_d, usable, 4, pmap)
    forced = np.clip(np.where(usable, forced, judged.mass), *est.config.mass_range)
    fours = conf._groups_agree(xi[:, 1:], prec_d, usable, 4)
    axles = conf._groups_agree(xi[:, 1:], prec_d, usable, 2) & ~fours
    return est.mass.copy(), forced, float(fours.mean()), float(axles.mean())
