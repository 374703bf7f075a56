"""A vehicle on two ARIMA terrain tracks, with accelerometers: batch and streaming.

One engine advances ``R`` runs x 4 corners as ``N = 4 R`` columns of one world
(:mod:`can_mass.sim.worlds`): a full vehicle per run (:class:`~can_mass.sim.body.FullVehicleBank`,
the default) or four quarter cars (:class:`~can_mass.sim.model.QuarterCarBank`).
:func:`simulate` and :func:`simulate_many` run it for the whole scenario at once;
:class:`VehicleStream` runs the *same* engine one 5 ms sample at a time, so both give
identical numbers (the per-step arithmetic is the same, and every output is computed
elementwise).

Corner layout: column ``4 r + c`` is run ``r``, corner ``c`` of
:data:`~can_mass.sim.scenario.CORNERS` (FL, FR, RL, RR). Left corners run on the
left track, right on the right (``right = c left + sqrt(1 - c^2) independent``, ``c`` the
track coherence); a rear wheel sees the front profile of its side at distance
``s(t) - wheelbase``, i.e. delayed by ``wheelbase / speed`` at constant speed.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from can_mass.dsp import Biquad, biquad_from_ba, biquad_step
from can_mass.errors import ConfigError, InputError
from can_mass.sim.scenario import CORNERS, TS, Scenario
from can_mass.sim.sensors import WIRE_MAX, WIRE_MIN, butter2_lowpass, saturate_quantize
from can_mass.sim.terrain import ArTerrainModel, class_gd0, load_default_ar_model
from can_mass.sim.worlds import TRUTH_SCALARS, FullVehicleWorld, QuarterCarWorld, group_key
from can_mass.wire.dbc import SensorStatus

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SimResult:
    """A whole simulated drive. Arrays (T, 4) are per corner (FL, FR, RL, RR).

    Attributes
    ----------
    time : ndarray, shape (T,)
        Sample times ``k * 0.005`` [s].
    zs_dd, zu_dd : ndarray, shape (T, 4)
        Measured sprung / unsprung accelerations [m/s^2] (noise, bias, filter,
        saturation, quantization, faults); NaN where ``present`` is False.
    zs_dd_true, zu_dd_true : ndarray, shape (T, 4)
        Noise-free true accelerations [m/s^2], gravity removed.
    mass : ndarray, shape (T, 4)
        True sprung mass of each corner [kg]: the quarter cars' masses, or the full body's
        static corner loads (``VehicleProfile.static_corner_loads``).
    total_mass, cg_from_front, cg_lateral : ndarray, shape (T,)
        True load: M [kg], ``a`` behind the front axle and ``e`` to the left [m] (quarter-car
        model: the sum and the centroid of the corner masses).
    pitch_inertia, roll_inertia, product_inertia : ndarray, shape (T,)
        Iyy, Ixx and ``integral dx dy dm`` about the CG [kg*m^2]; NaN for the quarter cars.
    axle_loads : ndarray, shape (T, 2)
        Static front and rear axle loads [kg].
    damping_force : ndarray, shape (T, 4)
        True damper force F(zs' - zu') [N].
    rel_velocity : ndarray, shape (T, 4)
        Suspension velocity zs' - zu' [m/s] (> 0 extension).
    road : ndarray, shape (T, 4)
        Road height under each tire [m].
    sensor_status : ndarray of uint8, shape (T, 4)
        ICD v1 SensorStatus: 0 OK, 1 SATURATED, 2 FAULT.
    present : ndarray of bool, shape (T, 4)
        False where a dropout means the corner sends no frame.
    speed, distance : ndarray, shape (T,)
        Forward speed [m/s] and distance travelled [m].
    scenario : Scenario
    """

    time: FloatArray
    zs_dd: FloatArray
    zu_dd: FloatArray
    zs_dd_true: FloatArray
    zu_dd_true: FloatArray
    mass: FloatArray
    damping_force: FloatArray
    rel_velocity: FloatArray
    road: FloatArray
    sensor_status: NDArray[np.uint8]
    present: NDArray[np.bool_]
    speed: FloatArray
    distance: FloatArray
    scenario: Scenario
    total_mass: FloatArray
    cg_from_front: FloatArray
    cg_lateral: FloatArray
    pitch_inertia: FloatArray
    roll_inertia: FloatArray
    product_inertia: FloatArray
    axle_loads: FloatArray


@dataclass(frozen=True)
class SimSample:
    """One 5 ms sample of a :class:`VehicleStream`; arrays have shape (4,).

    Same meaning as the rows of :class:`SimResult` at ``sample_index``; the load's
    scalars are floats and ``axle_loads`` has shape (2,).
    """

    sample_index: int
    time: float
    zs_dd: FloatArray
    zu_dd: FloatArray
    zs_dd_true: FloatArray
    zu_dd_true: FloatArray
    mass: FloatArray
    damping_force: FloatArray
    rel_velocity: FloatArray
    road: FloatArray
    status: NDArray[np.uint8]
    present: NDArray[np.bool_]
    total_mass: float
    cg_from_front: float
    cg_lateral: float
    pitch_inertia: float
    roll_inertia: float
    product_inertia: float
    axle_loads: FloatArray


_CH = {"both": (0, 1), "sprung": (0,), "unsprung": (1,)}


class _Engine:
    """Advance ``R`` scenarios that share the integration settings (``worlds.group_key``)."""

    def __init__(  # noqa: PLR0915  (see the docstring)
        self, scenarios: Sequence[Scenario], terrain: ArTerrainModel | None = None
    ) -> None:
        """Over 50 lines on purpose: every per-column array of the batch is laid out here."""
        if not scenarios:
            raise ConfigError("no scenarios to simulate (need >= 1)")
        keys = {group_key(sc) for sc in scenarios}
        if len(keys) != 1:
            raise ConfigError(
                "scenarios simulated together must share duration, substeps, model, damper, "
                "linear_damping, antialias_hz and the vehicle (quarter-car: params; full: "
                f"vehicle, frame_torsion); got {len(keys)} different settings"
            )
        first = scenarios[0]
        self.scenarios = tuple(scenarios)
        self.r = len(scenarios)
        self.n = 4 * self.r
        self.t_samples = first.n_samples
        self.sub = first.substeps
        self.h = TS / self.sub
        model = load_default_ar_model() if terrain is None else terrain
        k_total = self.t_samples * self.sub
        t_int = np.arange(k_total + 1) * self.h

        self.zg = np.empty((k_total + 1, self.n))
        self.noise = np.zeros((self.t_samples, self.n, 2))
        self.noise_std = np.zeros(self.n)
        self.bias = np.zeros((self.n, 2))
        self.range_lo = np.full(self.n, WIRE_MIN)
        self.range_hi = np.full(self.n, WIRE_MAX)
        self.speed = np.empty((self.t_samples, self.r))
        self.distance = np.empty((self.t_samples, self.r))
        # (kind, column, channels, start index, end index, reported)
        self.faults: list[tuple[str, int, tuple[int, ...], int, int, bool]] = []
        for r, sc in enumerate(scenarios):
            cols = slice(4 * r, 4 * r + 4)
            terrain_ss, noise_ss = np.random.SeedSequence(int(sc.seed)).spawn(2)
            s = sc.distance_at(t_int)
            self.distance[:, r] = s[:: self.sub][: self.t_samples]
            self.speed[:, r] = sc.speed_at(np.arange(self.t_samples) * TS)
            ds = model.ds
            wheelbase = sc.axle_distance
            s_min = -wheelbase - 2.0 * ds
            n_prof = int(np.ceil((float(s[-1]) - s_min) / ds)) + 3
            grid = s_min + ds * np.arange(n_prof)
            rng = np.random.default_rng(terrain_ss)
            gd0 = class_gd0(sc.terrain_class)
            left = model.generate(rng, n_prof, gd0)
            right = model.generate(rng, n_prof, gd0)
            c = sc.track_coherence
            if c > 0.0:
                right = c * left + np.sqrt(1.0 - c * c) * right
            s_rear = s - wheelbase
            self.zg[:, 4 * r + 0] = np.interp(s, grid, left)
            self.zg[:, 4 * r + 1] = np.interp(s, grid, right)
            self.zg[:, 4 * r + 2] = np.interp(s_rear, grid, left)
            self.zg[:, 4 * r + 3] = np.interp(s_rear, grid, right)
            if sc.noise_std > 0:
                self.noise[:, cols, :] = np.random.default_rng(noise_ss).standard_normal(
                    (self.t_samples, 4, 2)
                )
            self.noise_std[cols] = sc.noise_std
            self.bias[cols, :] = sc.bias_pair
            if sc.accel_range is not None:
                self.range_lo[cols] = -sc.accel_range
                self.range_hi[cols] = sc.accel_range
            for f in sc.sensor_faults:
                self.faults.append(
                    (
                        f.kind,
                        4 * r + f.corner,
                        _CH[f.channel] if f.kind != "dropout" else (0, 1),
                        sc.event_index(f.start_s),
                        sc.event_index(f.end_s),
                        f.reported,
                    )
                )
        self.held: dict[int, FloatArray] = {}
        world = QuarterCarWorld if first.model == "quarter-car" else FullVehicleWorld
        self.world: QuarterCarWorld | FullVehicleWorld = world(scenarios, self.h)
        self.world.set_initial(self.zg[0])
        self.aa: Biquad | None = None
        if first.antialias_hz is not None:
            self.aa = biquad_from_ba(*butter2_lowpass(first.antialias_hz, 1.0 / self.h))
            # Transposed direct form II state, (2, N, channel); zero = at rest.
            self.aa_z = np.zeros((2, self.n, 2))
        self.index = 0

    # -- the integration loop ---------------------------------------------
    def _zg_dot(self, k: NDArray[np.int_] | int) -> FloatArray:
        if not self.world.tyre_damped:
            return np.zeros_like(self.zg[k])
        kk = np.minimum(np.asarray(k), self.zg.shape[0] - 2)
        return np.asarray((self.zg[kk + 1] - self.zg[kk]) / self.h)

    def _filter(self, acc: FloatArray) -> FloatArray:
        """One step of the anti-alias filter on ``acc`` (N, 2); returns its output."""
        assert self.aa is not None
        return biquad_step(self.aa, self.aa_z, acc)

    def _raw_acc(self, k: int) -> FloatArray:
        return self.world.raw_acc(self.zg[k], self._zg_dot(k))

    def advance(self, count: int) -> dict[str, NDArray[Any]]:
        """Produce the next ``count`` output samples; arrays (count, N[, ...])."""
        if count < 1 or self.index + count > self.t_samples:
            raise InputError(
                f"cannot advance {count} samples from sample {self.index}: the scenario has "
                f"{self.t_samples} samples"
            )
        world, sub, zg = self.world, self.sub, self.zg
        i0 = self.index
        world.begin(count)
        filtered = np.empty((count, self.n, 2)) if self.aa is not None else None
        for i in range(count):
            idx = i0 + i
            world.record(i, idx)
            k = idx * sub
            if filtered is not None:
                filtered[i] = self._filter(self._raw_acc(k))
            if idx + 1 == self.t_samples:
                break  # the state after the last sample is never output
            for j in range(sub):
                world.step(zg[k + j], zg[k + j + 1])
                if filtered is not None and j < sub - 1:
                    self._filter(self._raw_acc(k + j + 1))
        self.index = i0 + count
        ks = np.arange(i0, i0 + count) * sub
        road = zg[ks]
        out = world.finish(road, self._zg_dot(ks))
        out["road"] = road
        zs_t, zu_t = out["zs_dd_true"], out["zu_dd_true"]
        true = np.stack([zs_t, zu_t], axis=-1) if filtered is None else filtered
        out.update(self._sensors(i0, count, true))
        return out

    # -- accelerometers ----------------------------------------------------
    def _sensors(  # noqa: C901  (see the docstring)
        self, i0: int, count: int, true: FloatArray
    ) -> dict[str, NDArray[Any]]:
        """The accelerometer chain in its order (bias, noise, range, faults, status, wire).

        Over 50 lines on purpose: each stage reads the one before it.
        """
        reading = (
            true
            + self.bias[None, :, :]
            + self.noise_std[None, :, None] * self.noise[i0 : i0 + count]
        )
        lo = self.range_lo[None, :, None]
        hi = self.range_hi[None, :, None]
        pinned = np.zeros(reading.shape, dtype=bool)
        stuck_flag = np.zeros(reading.shape, dtype=bool)
        dropped = np.zeros((count, self.n), dtype=bool)
        sat_reported = np.ones(reading.shape, dtype=bool)
        for kind, col, chans, start, end, reported in self.faults:
            a, b = max(start, i0) - i0, min(end, i0 + count) - i0
            if kind == "saturation" and a < b:
                for ch in chans:
                    seg = reading[a:b, col, ch]
                    reading[a:b, col, ch] = np.where(seg >= 0.0, hi[0, col, 0], lo[0, col, 0])
                    pinned[a:b, col, ch] = True
                    sat_reported[a:b, col, ch] = reported
        lo_b = np.broadcast_to(lo, reading.shape)
        hi_b = np.broadcast_to(hi, reading.shape)
        saturated = (reading < lo_b) | (reading > hi_b) | pinned
        clipped = np.clip(reading, lo_b, hi_b)
        q, _ = saturate_quantize(clipped, None)
        for fid, (kind, col, chans, start, end, reported) in enumerate(self.faults):
            if kind != "stuck":
                continue
            hold = start - 1
            # Chunks come in order, so the held value is captured before it is used.
            if fid not in self.held:
                if hold < 0:
                    self.held[fid] = np.zeros(2)
                elif i0 <= hold < i0 + count:
                    self.held[fid] = q[hold - i0, col, :].copy()
            a, b = max(start, i0) - i0, min(end, i0 + count) - i0
            if a < b and fid in self.held:
                for ch in chans:
                    q[a:b, col, ch] = self.held[fid][ch]
                    stuck_flag[a:b, col, ch] = reported
                    saturated[a:b, col, ch] = False
        for kind, col, _chans, start, end, _rep in self.faults:
            a, b = max(start, i0) - i0, min(end, i0 + count) - i0
            if kind == "dropout" and a < b:
                dropped[a:b, col] = True
        status = np.full((count, self.n), SensorStatus.OK, dtype=np.uint8)
        status[np.any(saturated & sat_reported, axis=-1)] = SensorStatus.SATURATED
        status[np.any(stuck_flag, axis=-1) | dropped] = SensorStatus.FAULT
        q[dropped] = np.nan
        return {
            "zs_dd": q[..., 0],
            "zu_dd": q[..., 1],
            "sensor_status": status,
            "present": ~dropped,
        }


def _result(engine: _Engine, out: dict[str, NDArray[Any]], r: int) -> SimResult:
    cols = slice(4 * r, 4 * r + 4)
    t = engine.t_samples
    return SimResult(
        time=np.asarray(np.arange(t) * TS, dtype=np.float64),
        zs_dd=out["zs_dd"][:, cols].copy(),
        zu_dd=out["zu_dd"][:, cols].copy(),
        zs_dd_true=out["zs_dd_true"][:, cols].copy(),
        zu_dd_true=out["zu_dd_true"][:, cols].copy(),
        mass=out["mass"][:, cols].copy(),
        damping_force=out["damping_force"][:, cols].copy(),
        rel_velocity=out["rel_velocity"][:, cols].copy(),
        road=out["road"][:, cols].copy(),
        sensor_status=np.asarray(out["sensor_status"][:, cols], dtype=np.uint8).copy(),
        present=np.asarray(out["present"][:, cols], dtype=bool).copy(),
        speed=engine.speed[:, r].copy(),
        distance=engine.distance[:, r].copy(),
        scenario=engine.scenarios[r],
        axle_loads=out["axle_loads"][:, r].copy(),
        **{name: out[name][:, r].copy() for name in TRUTH_SCALARS},
    )


def simulate(scenario: Scenario | None = None) -> SimResult:
    """Run one scenario (default: ``Scenario()``, the calibrated off-road drive)."""
    return simulate_many([Scenario() if scenario is None else scenario])[0]


def simulate_many(scenarios: Sequence[Scenario]) -> list[SimResult]:
    """Run several scenarios as one vectorized integration (e.g. Monte Carlo seeds).

    Scenarios that share duration, substeps, params, damper and anti-alias
    settings are integrated together as columns of one bank; others form their
    own groups. Each result equals ``simulate`` of that scenario alone.
    """
    scenarios = list(scenarios)
    if not scenarios:
        raise ConfigError("simulate_many got no scenarios (need >= 1)")
    groups: dict[tuple[object, ...], list[int]] = {}
    for i, sc in enumerate(scenarios):
        if not isinstance(sc, Scenario):
            raise ConfigError(f"scenario {i} is a {type(sc).__name__}, not a Scenario")
        groups.setdefault(group_key(sc), []).append(i)
    results: list[SimResult | None] = [None] * len(scenarios)
    for members in groups.values():
        engine = _Engine([scenarios[i] for i in members])
        out = engine.advance(engine.t_samples)
        for r, i in enumerate(members):
            results[i] = _result(engine, out, r)
    return [res for res in results if res is not None]


class VehicleStream:
    """The same simulation, one 5 ms sample per :meth:`step` (for the real-time process).

    The terrain and noise of the whole scenario are drawn at construction; the
    numbers equal :func:`simulate`'s exactly.
    """

    def __init__(self, scenario: Scenario | None = None) -> None:
        self.scenario = Scenario() if scenario is None else scenario
        self._engine = _Engine([self.scenario])

    @property
    def sample_index(self) -> int:
        """Index of the next sample :meth:`step` returns."""
        return self._engine.index

    @property
    def n_samples(self) -> int:
        """Total number of samples of the scenario."""
        return self._engine.t_samples

    @property
    def done(self) -> bool:
        """True once every sample has been produced."""
        return self._engine.index >= self._engine.t_samples

    def step(self) -> SimSample:
        """The next sample.

        Raises
        ------
        InputError
            When the scenario has no samples left.
        """
        idx = self._engine.index
        out = self._engine.advance(1)
        return SimSample(
            sample_index=idx,
            time=idx * TS,
            zs_dd=out["zs_dd"][0],
            zu_dd=out["zu_dd"][0],
            zs_dd_true=out["zs_dd_true"][0],
            zu_dd_true=out["zu_dd_true"][0],
            mass=out["mass"][0],
            damping_force=out["damping_force"][0],
            rel_velocity=out["rel_velocity"][0],
            road=out["road"][0],
            status=np.asarray(out["sensor_status"][0], dtype=np.uint8),
            present=np.asarray(out["present"][0], dtype=bool),
            axle_loads=out["axle_loads"][0, 0].copy(),
            **{name: float(out[name][0, 0]) for name in TRUTH_SCALARS},
        )

    def __iter__(self) -> Iterator[SimSample]:
        while not self.done:
            yield self.step()


__all__ = ["CORNERS", "SimResult", "SimSample", "VehicleStream", "simulate", "simulate_many"]
