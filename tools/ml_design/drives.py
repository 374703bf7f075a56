"""The drives the measurements run on, and PCE-ML run to chosen times.

Every drive is four corners (FL, FR, RL, RR); ``R`` drives side by side are ``4 R`` columns,
so that one estimator object runs them all (``count = 4 R``: the per-sample overhead is paid
once).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from can_mass.estimation import PceMlConfig, PceMlEstimator
from can_mass.sim import TS, QuarterCarBank, QuarterCarParams, Scenario, simulate_many
from can_mass.sim.terrain import N0, class_gd0

FloatArray = NDArray[np.float64]

#: Masses of the first drive [kg]: the prior's edges and two inside ...
PRIOR_SET = (700.0, 950.0, 1300.0, 1800.0)
#: ... and, where a bias is measured, inside the prior, so that the clip to the prior's edge
#: (PCE-ML reports a mass beyond it at the edge) cannot hide a bias outwards.
INSIDE_SET = (750.0, 950.0, 1300.0, 1750.0)


def corner_masses(seed: int, inside: bool) -> tuple[float, float, float, float]:
    """The four corners' masses [kg] of drive ``seed``: a fixed set for seed 0, else uniform
    draws over the prior (or its inside)."""
    fixed = INSIDE_SET if inside else PRIOR_SET
    if seed == 0:
        return fixed
    lo, hi = fixed[0], fixed[-1]
    drawn = np.random.default_rng(10_000 + seed).uniform(lo, hi, 4)
    return (float(drawn[0]), float(drawn[1]), float(drawn[2]), float(drawn[3]))


@dataclass(frozen=True)
class Drives:
    """``R`` four-corner drives as ``C = 4 R`` columns.

    Attributes
    ----------
    zu, zs : ndarray, shape (T, C)
        Measured unsprung and sprung accelerations [m/s^2].
    zu_true, zs_true : ndarray, shape (T, C)
        The same without sensor noise [m/s^2].
    masses : ndarray, shape (C,)
        True sprung masses [kg].
    """

    zu: FloatArray
    zs: FloatArray
    zu_true: FloatArray
    zs_true: FloatArray
    masses: FloatArray

    @property
    def count(self) -> int:
        return int(self.zu.shape[1])

    @classmethod
    def stack(cls, parts: Sequence[Drives]) -> Drives:
        """Columns of several sets side by side."""
        series = {f: np.concatenate([getattr(p, f) for p in parts], axis=1) for f in _SERIES}
        return cls(**series, masses=np.concatenate([p.masses for p in parts]))

    def columns(self, cols: Sequence[int] | slice) -> Drives:
        series = {f: getattr(self, f)[:, cols] for f in _SERIES}
        return Drives(**series, masses=self.masses[cols])


_SERIES = ("zu", "zs", "zu_true", "zs_true")


def simulated(
    speed: float,
    seeds: int,
    duration: float,
    *,
    inside: bool = True,
    first_seed: int = 0,
    **scenario: Any,
) -> Drives:
    """``seeds`` simulated drives (seeds ``first_seed ..``) at ``speed`` [m/s]; ``scenario`` are
    further :class:`~can_mass.sim.Scenario` fields (damper, noise_std, params, ...)."""
    runs = simulate_many(
        [
            Scenario(
                **{
                    "model": "quarter-car",  # the design choices were measured in this world
                    "duration": duration,
                    "speed": speed,
                    "seed": s,
                    "masses": corner_masses(s, inside),
                    **scenario,
                }
            )
            for s in range(first_seed, first_seed + seeds)
        ]
    )
    return Drives(
        zu=np.concatenate([r.zu_dd for r in runs], axis=1),
        zs=np.concatenate([r.zs_dd for r in runs], axis=1),
        zu_true=np.concatenate([r.zu_dd_true for r in runs], axis=1),
        zs_true=np.concatenate([r.zs_dd_true for r in runs], axis=1),
        masses=np.concatenate([r.mass[0] for r in runs]),
    )


def mixed_dampers(
    speed: float, seeds: int, duration: float, rear: QuarterCarParams, **scenario: Any
) -> Drives:
    """Vehicles whose rear dampers are ``rear``'s and front ones Table I's: the front corners of
    one simulation and the rear corners of another on the same roads (the four quarter cars
    of the simulator are independent, so the columns combine into one physical vehicle)."""
    front = simulated(speed, seeds, duration, inside=False, **scenario)
    back = simulated(speed, seeds, duration, inside=False, params=rear, **scenario)
    cols = np.arange(front.count)
    is_front = cols % 4 < 2
    pick = {
        name: np.where(is_front, getattr(front, name), getattr(back, name))
        for name in (*_SERIES, "masses")
    }
    return Drives(**pick)


def scaled_dampers(scale: float) -> QuarterCarParams:
    """Table I's suspension with both damper branches scaled by ``scale``."""
    base = QuarterCarParams()
    return replace(base, c_ext=base.c_ext * scale, c_cmp=base.c_cmp * scale)


# ---------------------------------------------------------------------- a road not of the sim
def sinusoid_road(
    terrain_class: str,
    distance: FloatArray,
    rng: np.random.Generator,
    waves: int = 300,
    band: tuple[float, float] = (0.011, 2.83),
) -> FloatArray:
    """An ISO 8608 road profile [m] at ``distance`` [m]: a superposition of sinusoids.

    ``Gd(n) = Gd(n0) (n / n0)^-2`` over ISO 8608's band of spatial frequencies [cycles/m],
    cut into ``waves`` log-spaced bands, each a sinusoid of amplitude ``sqrt(2 Gd(n) dn)`` and a
    random phase: a terrain model independent of the simulator's ARIMA one.
    """
    edges = np.geomspace(band[0], band[1], waves + 1)
    n = np.sqrt(edges[:-1] * edges[1:])
    amplitude = np.sqrt(2.0 * class_gd0(terrain_class) * (n / N0) ** -2 * np.diff(edges))
    phase = rng.uniform(0.0, 2.0 * np.pi, waves)
    out = np.zeros_like(distance)
    for a, k, p in zip(amplitude, 2.0 * np.pi * n, phase, strict=True):
        out += a * np.sin(k * distance + p)
    return out


def on_sinusoid_road(
    terrain_class: str, speed: float, duration: float, seed: int, substeps: int = 4
) -> Drives:
    """One noise-free four-corner drive of Table I's vehicle on :func:`sinusoid_road`.

    Left and right tracks are independent; a rear wheel follows its front one a wheelbase
    (3.3 m) later. The quarter cars are the simulator's (:class:`~can_mass.sim.QuarterCarBank`,
    exact per damper branch), integrated at ``substeps`` steps per 5 ms sample.
    """
    rng = np.random.default_rng(seed)
    masses = np.array(INSIDE_SET)
    samples = round(duration / TS)
    h = TS / substeps
    s = np.asarray(speed * h * np.arange(samples * substeps + 1), dtype=np.float64)
    wheelbase = Scenario().axle_distance
    left, right = (sinusoid_road(terrain_class, s, rng) for _ in range(2))
    rear_s = s - wheelbase
    road = np.stack([left, right, _delayed(left, s, rear_s), _delayed(right, s, rear_s)], axis=1)
    zs, zu = _integrate(QuarterCarBank(QuarterCarParams(), masses, h), road, samples, substeps)
    return Drives(zu=zu, zs=zs, zu_true=zu, zs_true=zs, masses=masses)


def _delayed(track: FloatArray, s: FloatArray, at: FloatArray) -> FloatArray:
    """The profile ``track`` (sampled at ``s``) at the distances ``at`` (held before 0)."""
    return np.asarray(np.interp(at, s, track))


def _integrate(
    bank: QuarterCarBank, road: FloatArray, samples: int, substeps: int
) -> tuple[FloatArray, FloatArray]:
    """True sprung and unsprung accelerations (T, 4) of ``bank`` driven by ``road`` (K + 1, 4)."""
    bank.set_initial(road[0])
    states = np.empty((samples, bank.n, 4))
    for i in range(samples):
        states[i] = bank.w[:, :4]
        for j in range(substeps):
            k = i * substeps + j
            bank.step(road[k], road[k + 1])
    ground = road[::substeps][:samples]
    zs, zu, _ = bank.accelerations(states, ground, np.zeros_like(ground), bank.mass, bank.m0)
    return np.asarray(zs), np.asarray(zu)


# ---------------------------------------------------------------------- PCE-ML at marks
def at_marks(
    config: PceMlConfig,
    zu: FloatArray,
    zs: FloatArray,
    marks: Sequence[float],
    observe: Callable[[PceMlEstimator], Any] | None = None,
) -> list[Any]:
    """Run one PCE-ML batch over the record (T, C) and ``observe`` it at each mark [s] (default:
    its masses). The record is run in pieces between the marks: ``run`` continues from the
    state, so the numbers are those of one run."""
    est = PceMlEstimator(config, count=zu.shape[1])
    look = observe if observe is not None else (lambda e: e.mass.copy())
    out, start = [], 0
    for t in marks:
        end = round(t / TS)
        est.run(zu[start:end], zs[start:end])
        out.append(look(est))
        start = end
    return out


def relative_errors(masses: Sequence[FloatArray], truth: FloatArray) -> FloatArray:
    """Relative mass errors [1], (marks, C)."""
    return np.asarray(np.stack(list(masses)) / truth - 1.0)
