"""How big each measurement is: one frozen configuration per experiment, ``FULL`` and ``QUICK``.

Sizes are plain numbers so that the page can print them beside the tables. ``FULL`` writes
docs/ml_design.md; ``QUICK`` is the test's run (seconds, not minutes).
"""

from __future__ import annotations

from dataclasses import dataclass

NOISE = 0.54  # the paper's Section IV accelerometer noise [m/s^2], the simulator's default
Grid = tuple[int, int, int]


@dataclass(frozen=True)
class GalerkinConfig:
    """Experiment 1: Galerkin ML (S = 7, one linear damping) against PCE-ML (collocation)."""

    speeds: tuple[float, ...] = (1.5, 3.2, 8.0)
    seeds: int = 5
    duration: float = 300.0
    marks: tuple[float, ...] = (30.0, 60.0, 120.0, 300.0)
    # (damper, noise std [m/s^2]) of the simulated drives
    cases: tuple[tuple[str, float], ...] = (
        ("linear", 0.0),
        ("piecewise", 0.0),
        ("linear", NOISE),
        ("piecewise", NOISE),
    )
    order: int = 7
    grid: int = 41  # points per axis of the Galerkin's coarse grid over xi


@dataclass(frozen=True)
class InterpolationConfig:
    """Experiment 2: damping nodes linear in b against log b, and the node counts."""

    speeds: tuple[float, ...] = (3.2, 8.0, 12.0)
    seeds: int = 2
    duration: float = 60.0
    log_grids: tuple[Grid, ...] = ((6, 4, 4), (7, 4, 4), (7, 5, 5), (9, 5, 5), (7, 8, 8))
    linear_grids: tuple[Grid, ...] = (
        (6, 4, 4),
        (7, 4, 4),
        (7, 5, 5),
        (9, 5, 5),
        (7, 6, 6),
        (7, 8, 8),
    )


@dataclass(frozen=True)
class NoiseConfig:
    """Experiment 3: the errors-in-variables bias of noise on zu'', with and without the twins."""

    realizations: int = 8
    duration: float = 300.0
    marks: tuple[float, ...] = (120.0, 300.0)
    road_class: str = "D"  # the sinusoid road's ISO 8608 class
    road_speed: float = 8.0  # [m/s]
    sim_speed: float = 3.2  # the simulator's own terrain (class F) for contrast [m/s]
    seed: int = 7


@dataclass(frozen=True)
class PoolingConfig:
    """Experiment 4: damper pooling across a vehicle's corners (damper_group 4 against 1)."""

    speed: float = 1.5
    seeds: int = 20
    duration: float = 120.0
    marks: tuple[float, ...] = (30.0, 60.0, 120.0)
    rear_damper_scale: float = 0.7  # rear dampers of the mixed vehicle: Table I's times this


@dataclass(frozen=True)
class FloorConfig:
    """Experiment 5: the noise-free bias behind model_floor, with and without the crossing
    correction."""

    speeds: tuple[float, ...] = (3.2, 8.0, 12.0)
    seeds: int = 5
    duration: float = 300.0
    marks: tuple[float, ...] = (60.0, 300.0)


@dataclass(frozen=True)
class CostConfig:
    """The per-sample costs, all measured in one run (compare them as ratios)."""

    seconds: float = 20.0  # of a simulated four-corner drive
    repeats: int = 3


@dataclass(frozen=True)
class Plan:
    galerkin: GalerkinConfig = GalerkinConfig()
    interpolation: InterpolationConfig = InterpolationConfig()
    noise: NoiseConfig = NoiseConfig()
    pooling: PoolingConfig = PoolingConfig()
    floor: FloorConfig = FloorConfig()
    cost: CostConfig = CostConfig()


FULL = Plan()
_QUICK_S = 12.0
_QUICK_MARKS = (8.0, 12.0)
QUICK = Plan(
    galerkin=GalerkinConfig(
        speeds=(3.2,),
        seeds=1,
        duration=_QUICK_S,
        marks=_QUICK_MARKS,
        cases=(("linear", 0.0), ("piecewise", NOISE)),
        grid=11,
    ),
    interpolation=InterpolationConfig(
        speeds=(8.0,), seeds=1, duration=_QUICK_S, log_grids=((5, 3, 3),), linear_grids=((5, 3, 3),)
    ),
    noise=NoiseConfig(realizations=2, duration=_QUICK_S, marks=_QUICK_MARKS),
    pooling=PoolingConfig(seeds=1, duration=_QUICK_S, marks=_QUICK_MARKS),
    floor=FloorConfig(speeds=(8.0,), seeds=1, duration=_QUICK_S, marks=_QUICK_MARKS),
    cost=CostConfig(seconds=1.0, repeats=1),
)
