"""Simulated drives, kept as the columns the estimators and the metrics need."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from can_mass.sim import TS, Scenario, simulate_many

from .config import Drives

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Runs:
    """Measured inputs and truth of R drives x 4 corners, as N = 4 R columns.

    Attributes
    ----------
    zs, zu : ndarray, shape (T, N)
        Measured sprung / unsprung accelerations [m/s^2].
    mass : ndarray, shape (T, N)
        True sprung mass [kg].
    c_eq : ndarray, shape (N,)
        Least-squares equivalent linear damping of the true damper [N*s/m].
    sigma_zs, sigma_zu : ndarray, shape (N,)
        Std of the noise-free accelerations [m/s^2].
    """

    zs: FloatArray
    zu: FloatArray
    mass: FloatArray
    c_eq: FloatArray
    sigma_zs: FloatArray
    sigma_zu: FloatArray

    @property
    def n(self) -> int:
        return int(self.zs.shape[1])

    @property
    def t(self) -> FloatArray:
        """Sample times [s], shape (T,)."""
        return np.arange(self.zs.shape[0], dtype=np.float64) * TS


def scenarios(drives: Drives, **kw: Any) -> list[Scenario]:
    """One scenario per seed of ``drives``; ``kw`` are further Scenario fields.

    The paper's world: four quarter cars (``model="quarter-car"``) unless ``kw`` says otherwise.
    """
    kw = {"model": "quarter-car", **kw}
    return [Scenario(seed=s, duration=drives.duration, **kw) for s in drives.seeds]


def simulate(drives: Drives, **kw: Any) -> Runs:
    """Simulate every seed of ``drives`` with the Scenario fields ``kw``."""
    return simulate_scenarios(scenarios(drives, **kw), drives.chunk)


def simulate_scenarios(scens: Sequence[Scenario], chunk: int) -> Runs:
    """Simulate ``scens``, ``chunk`` at a time, and keep what the estimators need."""
    parts = [_fields(p) for p in simulate_chunks(scens, chunk)]
    return Runs(*(np.concatenate(f, axis=-1) for f in zip(*parts, strict=True)))


def simulate_chunks(scens: Sequence[Scenario], chunk: int) -> Iterator[Runs]:
    """The drives ``scens`` as successive :class:`Runs` of at most ``chunk`` drives each."""
    for i in range(0, len(scens), chunk):
        results = simulate_many(list(scens[i : i + chunk]))
        yield Runs(
            zs=np.concatenate([r.zs_dd for r in results], axis=-1),
            zu=np.concatenate([r.zu_dd for r in results], axis=-1),
            mass=np.concatenate([r.mass for r in results], axis=-1),
            c_eq=np.concatenate(
                [_equivalent_damping(r.damping_force, r.rel_velocity) for r in results]
            ),
            sigma_zs=np.concatenate([np.std(r.zs_dd_true, axis=0) for r in results]),
            sigma_zu=np.concatenate([np.std(r.zu_dd_true, axis=0) for r in results]),
        )


def _equivalent_damping(force: FloatArray, velocity: FloatArray) -> FloatArray:
    """Per column, the c minimizing sum (F - c v)^2 over the drive [N*s/m]: the linear damper
    closest to the true one in the least-squares sense, the natural target of a linear model."""
    c: FloatArray = np.sum(force * velocity, axis=0) / np.sum(velocity * velocity, axis=0)
    return c


def _fields(runs: Runs) -> tuple[FloatArray, ...]:
    return (runs.zs, runs.zu, runs.mass, runs.c_eq, runs.sigma_zs, runs.sigma_zu)
