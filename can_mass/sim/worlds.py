"""The two simulated worlds behind one engine: four quarter cars, or one full vehicle.

:class:`~can_mass.sim.vehicle._Engine` lays out the roads, sensors and faults of ``R`` runs as
``N = 4 R`` columns (column ``4 r + c`` is run ``r``, corner ``c``) and asks a world to move:
:class:`QuarterCarWorld` (``Scenario.model == "quarter-car"``, the paper's) or
:class:`FullVehicleWorld` (``"full"``, docs/vehicle.md). Both record the state at every output
sample and turn the recorded states into the true accelerations and the truth of the load
afterwards, elementwise, so a chunk of one sample gives the numbers of a chunk of thousands.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from can_mass.sim.body import BodyLoad, FullVehicleBank
from can_mass.sim.model import QuarterCarBank
from can_mass.sim.scenario import Scenario

FloatArray = NDArray[np.float64]

#: The truth of the load per sample: scalars per run (count, R).
TRUTH_SCALARS = (
    "total_mass",
    "cg_from_front",
    "cg_lateral",
    "pitch_inertia",
    "roll_inertia",
    "product_inertia",
)


def group_key(sc: Scenario) -> tuple[object, ...]:
    """Scenarios with equal keys are integrated together, as columns of one bank."""
    common = (sc.n_samples, sc.substeps, sc.model, sc.damper, sc.linear_damping, sc.antialias_hz)
    if sc.model == "quarter-car":
        return (*common, sc.quarter_car_params)
    return (*common, sc.vehicle, sc.frame_torsion)


class QuarterCarWorld:
    """Four independent quarter cars per run, as the simulator has always had them."""

    def __init__(self, scenarios: Sequence[Scenario], h: float) -> None:
        first = scenarios[0]
        params = first.quarter_car_params
        self.n = 4 * len(scenarios)
        masses = np.concatenate([np.asarray(sc.masses, dtype=np.float64) for sc in scenarios])
        self.events: dict[int, list[tuple[int, float]]] = {}
        for r, sc in enumerate(scenarios):
            for ev in sc.load_changes:
                corners = range(4) if ev.corner is None else (ev.corner,)
                idx = sc.event_index(ev.time_s)
                self.events.setdefault(idx, []).extend((4 * r + c, ev.mass) for c in corners)
        self.bank = QuarterCarBank(params, masses, h, first.damper, first.linear_damping)
        self.tyre_damped = params.bu != 0.0
        # per run: wheelbase, and each corner's lateral position (for the truth of the load)
        self.wheelbase = np.array([sc.axle_distance for sc in scenarios])
        self.lateral = np.array([[p[1] for p in sc.vehicle.corner_positions()] for sc in scenarios])

    def set_initial(self, zg: FloatArray) -> None:
        """At rest, in static equilibrium, on roads ``zg`` (N,)."""
        self.bank.set_initial(zg)

    def begin(self, count: int) -> None:
        """Room for the next ``count`` samples' states."""
        self.states = np.empty((count, self.n, 4))
        self.mass = np.empty((count, self.n))

    def record(self, i: int, idx: int) -> None:
        """Apply the load changes due at sample ``idx``, then store it as the chunk's ``i``-th."""
        for col, m in self.events.get(idx, ()):
            self.bank.set_mass(col, m)
        self.states[i] = self.bank.w[:, :4]
        self.mass[i] = self.bank.mass

    def step(self, zg0: FloatArray, zg1: FloatArray) -> None:
        """One internal step, the roads (N,) going linearly from zg0 to zg1."""
        self.bank.step(zg0, zg1)

    def raw_acc(self, zg: FloatArray, zg_dot: FloatArray) -> FloatArray:
        """The true (sprung, unsprung) accelerations now (N, 2), for the anti-alias filter."""
        bank = self.bank
        zs, zu, _ = bank.accelerations(bank.w[:, :4], zg, zg_dot, bank.mass, bank.m0)
        return np.stack([zs, zu], axis=-1)

    def finish(self, road: FloatArray, road_dot: FloatArray) -> dict[str, NDArray[Any]]:
        """The recorded chunk's true signals and load truth, arrays (count, N) or (count, R)."""
        bank, states, mass = self.bank, self.states, self.mass
        zs_t, zu_t, force = bank.accelerations(states, road, road_dot, mass, bank.m0[None, :])
        corner = mass.reshape(len(mass), -1, 4)
        total = corner.sum(axis=-1)
        rear = corner[..., 2] + corner[..., 3]
        lateral = (corner * self.lateral[None]).sum(axis=-1)
        nan = np.full(total.shape, np.nan)
        return {
            "zs_dd_true": zs_t,
            "zu_dd_true": zu_t,
            "damping_force": force,
            "rel_velocity": states[..., 2] - states[..., 3],
            "mass": mass,
            "total_mass": total,
            "cg_from_front": self.wheelbase[None, :] * rear / total,
            "cg_lateral": lateral / total,
            "pitch_inertia": nan,
            "roll_inertia": nan,
            "product_inertia": nan.copy(),
            "axle_loads": np.stack([corner[..., 0] + corner[..., 1], rear], axis=-1),
        }


class FullVehicleWorld:
    """One sprung body on four suspensions per run (:class:`FullVehicleBank`)."""

    def __init__(self, scenarios: Sequence[Scenario], h: float) -> None:
        first = scenarios[0]
        self.vehicle = first.vehicle
        self.r = len(scenarios)
        self.n = 4 * self.r
        schedules = [sc.load_schedule() for sc in scenarios]
        self.events: dict[int, list[tuple[int, BodyLoad]]] = {}
        for r, schedule in enumerate(schedules):
            for idx, load in schedule[1:]:
                self.events.setdefault(idx, []).append((r, load))
        self.bank = FullVehicleBank(
            first.vehicle,
            [schedule[0][1] for schedule in schedules],
            h,
            first.damper,
            first.linear_damping,
            first.frame_torsion,
        )
        self.tyre_damped = self.bank.tyre_damped
        self._truth = self._truth_arrays(first.n_samples, schedules)

    def _truth_arrays(
        self, t_samples: int, schedules: Sequence[list[tuple[int, BodyLoad]]]
    ) -> dict[str, FloatArray]:
        """Per sample the load of every run, its static corner loads and axle loads."""
        truth = {name: np.empty((t_samples, self.r)) for name in TRUTH_SCALARS}
        truth["mass"] = np.empty((t_samples, self.n))
        truth["axle_loads"] = np.empty((t_samples, self.r, 2))
        for r, schedule in enumerate(schedules):
            ends = [idx for idx, _ in schedule[1:]] + [t_samples]
            for (start, load), end in zip(schedule, ends, strict=True):
                for name in TRUTH_SCALARS:
                    truth[name][start:end, r] = getattr(load, name)
                truth["mass"][start:end, 4 * r : 4 * r + 4] = self.vehicle.static_corner_loads(
                    load.total_mass, load.cg_from_front, load.cg_lateral
                )
                truth["axle_loads"][start:end, r] = self.vehicle.static_axle_loads(
                    load.total_mass, load.cg_from_front
                )
        return truth

    def set_initial(self, zg: FloatArray) -> None:
        """At rest, in static equilibrium, on roads ``zg`` (N,)."""
        self.bank.set_initial(zg.reshape(self.r, 4))

    def begin(self, count: int) -> None:
        """Room for the next ``count`` samples' states and loads."""
        self.states = np.empty((count, self.r, 2 * self.bank.n))
        self.loads: list[tuple[BodyLoad, ...]] = []
        self.first_index = -1

    def record(self, i: int, idx: int) -> None:
        """Apply the payloads due at sample ``idx``, then store it as the chunk's ``i``-th."""
        for r, load in self.events.get(idx, ()):
            self.bank.set_load(r, load)
        if i == 0:
            self.first_index = idx
        self.states[i] = self.bank.w[:, : 2 * self.bank.n]
        self.loads.append(tuple(self.bank.loads))

    def step(self, zg0: FloatArray, zg1: FloatArray) -> None:
        """One internal step, the roads (N,) going linearly from zg0 to zg1."""
        self.bank.step(zg0.reshape(self.r, 4), zg1.reshape(self.r, 4))

    def raw_acc(self, zg: FloatArray, zg_dot: FloatArray) -> FloatArray:
        """The true (body, unsprung) accelerations now (N, 2), for the anti-alias filter."""
        out = self.bank.outputs(
            self.bank.w[:, : 2 * self.bank.n], zg.reshape(self.r, 4), zg_dot.reshape(self.r, 4)
        )
        return np.stack([out["body_acc"].reshape(-1), out["unsprung_acc"].reshape(-1)], axis=-1)

    def finish(self, road: FloatArray, road_dot: FloatArray) -> dict[str, NDArray[Any]]:
        """The recorded chunk's true signals and load truth, arrays (count, N) or (count, R)."""
        count = len(self.loads)
        parts: dict[str, FloatArray] = {
            k: np.empty((count, self.n))
            for k in ("zs_dd_true", "zu_dd_true", "damping_force", "rel_velocity")
        }
        start = 0
        while start < count:  # one stretch per load (a payload splits the chunk)
            end = start + 1
            while end < count and self.loads[end] == self.loads[start]:
                end += 1
            out = self.bank.outputs(
                self.states[start:end],
                road[start:end].reshape((end - start, self.r, 4)),
                road_dot[start:end].reshape((end - start, self.r, 4)),
                self.loads[start],
            )
            for key, name in (
                ("zs_dd_true", "body_acc"),
                ("zu_dd_true", "unsprung_acc"),
                ("damping_force", "damping_force"),
                ("rel_velocity", "rel_velocity"),
            ):
                parts[key][start:end] = out[name].reshape(end - start, self.n)
            start = end
        rows = slice(self.first_index, self.first_index + count)
        result: dict[str, NDArray[Any]] = dict(parts)
        for name, values in self._truth.items():
            result[name] = values[rows].copy()
        return result


__all__ = ["TRUTH_SCALARS", "FullVehicleWorld", "QuarterCarWorld", "group_key"]
