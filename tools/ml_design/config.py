"""How big each measurement is: one frozen configuration per experiment, ``FULL`` and ``QUICK``.

Sizes are plain numbers so that the page can print them beside the tables. ``FULL`` writes
docs/ml_design.md (11 minutes with ``--jobs 2`` on a 2-core machine at load 8-9); ``QUICK``
is the test's run (about 10 s of CPU).
"""

from __future__ import annotations

from dataclasses import dataclass

NOISE = 0.54  # the paper's Section IV accelerometer noise [m/s^2], the simulator's default
Grid = tuple[int, int, int]


@dataclass(frozen=True)
class AccuracyConfig:
    """Experiment 1: every variant of the estimator on the same drives (one batch per variant).

    At the ``i``-th speed, ``seeds`` drives of seeds ``i * seeds ...`` (seed 0 has the fixed
    mass set, the prior's edges included; the others uniform draws over the prior, inside it
    when noise-free, where the bias is measured). Plus one drive per noise case on an ISO 8608
    sinusoid road, a terrain not of the simulator.
    """

    speeds: tuple[float, ...] = (1.5, 3.2, 8.0, 12.0)
    seeds: int = 1
    duration: float = 300.0
    marks: tuple[float, ...] = (60.0, 120.0, 300.0)
    road_class: str = "D"  # the sinusoid road's ISO 8608 class
    road_speed: float = 8.0  # [m/s]
    node_grids: tuple[Grid, ...] = ((6, 4, 4), (7, 3, 3), (7, 4, 4), (7, 5, 5))
    galerkin_order: int = 7  # S = 7: 72 states, the paper's
    galerkin_grid: int = 41  # points per axis of the Galerkin's coarse grid over xi


@dataclass(frozen=True)
class InterpolationConfig:
    """Experiment 2: damping nodes linear in b against log b, and the node counts, on the
    collocation model alone (interpolation error, bare-likelihood bias)."""

    speeds: tuple[float, ...] = (3.2, 12.0)
    seeds: int = 1
    duration: float = 60.0
    log_grids: tuple[Grid, ...] = ((6, 4, 4), (7, 3, 3), (7, 4, 4), (7, 5, 5))
    linear_grids: tuple[Grid, ...] = ((7, 4, 4), (7, 6, 6), (7, 8, 8))


@dataclass(frozen=True)
class NoiseConfig:
    """Experiment 3: the errors-in-variables bias of noise on zu'', with and without the twins,
    over realizations of the noise on the same noise-free drive."""

    realizations: int = 2
    duration: float = 300.0
    marks: tuple[float, ...] = (120.0, 300.0)
    road_class: str = "D"
    road_speed: float = 8.0  # [m/s]
    sim_speed: float = 3.2  # the simulator's own terrain for contrast [m/s]
    seed: int = 7


@dataclass(frozen=True)
class PoolingConfig:
    """Experiment 4: damper pooling across a vehicle's corners (damper_group 4 against 1)."""

    speed: float = 1.5
    seeds: int = 3
    duration: float = 120.0
    marks: tuple[float, ...] = (30.0, 60.0, 120.0)
    rear_damper_scale: float = 0.7  # rear dampers of the mixed vehicle: Table I's times this


@dataclass(frozen=True)
class CostConfig:
    """The per-sample costs, all measured in one run (compare them as ratios)."""

    seconds: float = 30.0  # of a simulated four-corner drive
    repeats: int = 7  # 3 left rows that differ by 10 % within 2 % of each other


@dataclass(frozen=True)
class Plan:
    accuracy: AccuracyConfig = AccuracyConfig()
    interpolation: InterpolationConfig = InterpolationConfig()
    noise: NoiseConfig = NoiseConfig()
    pooling: PoolingConfig = PoolingConfig()
    cost: CostConfig = CostConfig()


FULL = Plan()
_QUICK_S = 6.0
_QUICK_MARKS = (5.0, 6.0)
QUICK = Plan(
    accuracy=AccuracyConfig(
        speeds=(8.0,),
        duration=_QUICK_S,
        marks=_QUICK_MARKS,
        node_grids=((5, 3, 3), (7, 4, 4)),
        galerkin_order=3,
        galerkin_grid=9,
    ),
    interpolation=InterpolationConfig(
        speeds=(8.0,), duration=_QUICK_S, log_grids=((5, 3, 3),), linear_grids=((5, 3, 3),)
    ),
    noise=NoiseConfig(realizations=2, duration=_QUICK_S, marks=_QUICK_MARKS),
    pooling=PoolingConfig(seeds=1, duration=_QUICK_S, marks=_QUICK_MARKS),
    cost=CostConfig(seconds=0.5, repeats=1),
)
