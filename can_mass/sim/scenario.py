"""The frozen description of one simulated drive: vehicle, load, road, speed, sensors, events.

Every field has a default, and ``Scenario()`` is the calibrated default off-road
scenario (see ``docs/simulator.md``): the hmmwv profile as one rigid body (the full-vehicle
model, docs/vehicle.md) on ISO 8608 class F terrain at a constant ``DEFAULT_SPEED``, the
Table I piecewise damper, 0.54 m/s^2 accelerometer noise. ``model="quarter-car"`` is the
paper's world: four independent quarter cars, bit for bit the simulator before the full one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from can_mass.errors import ConfigError
from can_mass.sim.body import BodyLoad
from can_mass.sim.model import DAMPERS, QuarterCarParams
from can_mass.sim.sensors import WIRE_MAX
from can_mass.sim.terrain import ISO_CLASSES
from can_mass.vehicles import VehicleProfile
from can_mass.wire.dbc import CORNERS, SAMPLE_PERIOD_S

FloatArray = NDArray[np.float64]

#: Output sample period [s]: Table I's Ts (200 Hz) is the wire's SampleIndex period.
TS = SAMPLE_PERIOD_S

#: Calibrated default speed [m/s] (docs/simulator.md).
DEFAULT_SPEED = 3.2

#: Calibrated default terrain class.
DEFAULT_CLASS = "F"

FAULT_KINDS = ("dropout", "stuck", "saturation")
#: The simulated worlds: one body on four suspensions, or four independent quarter cars.
MODELS = ("full", "quarter-car")

#: The default vehicle (the paper's, Table I), read once.
HMMWV = VehicleProfile.named("hmmwv")
FAULT_CHANNELS = ("both", "sprung", "unsprung")


@dataclass(frozen=True)
class LoadChange:
    """Cargo loaded or unloaded while the vehicle is stopped.

    Attributes
    ----------
    time_s : float
        When [s]; applied at the first output sample at or after it. The speed
        must be 0 then.
    corner : int or None
        Corner index 0..3 (FL, FR, RL, RR), or None for all four.
    mass : float
        New sprung mass of the corner(s) [kg].
    """

    time_s: float
    corner: int | None
    mass: float


@dataclass(frozen=True)
class Payload:
    """Cargo put on (or, with a negative mass, taken off) the body while it is stopped.

    The full model's load change: mass, centre of gravity and inertias change as the
    parallel-axis theorem says (:meth:`~can_mass.sim.body.BodyLoad.with_payload`).

    Attributes
    ----------
    time_s : float
        When [s]; applied at the first output sample at or after it. The speed must be 0.
    mass : float
        Mass added [kg] (negative: removed).
    x : float
        Where, behind the front axle [m] (as the CG's ``a``).
    y : float
        Where, to the left of the centre line [m] (as the CG's ``e``).
    """

    time_s: float
    mass: float
    x: float
    y: float = 0.0


@dataclass(frozen=True)
class SensorFault:
    """A sensor fault on one corner over ``[start_s, end_s)``.

    Attributes
    ----------
    kind : {"dropout", "stuck", "saturation"}
        ``dropout``: the sensor sends no frame (``present`` False, values NaN).
        ``stuck``: the reading freezes at the last value before ``start_s``.
        ``saturation``: the reading is pinned at the range limit with the sign of
        the true acceleration.
    corner : int
        Corner index 0..3.
    start_s, end_s : float
        Interval [s].
    channel : {"both", "sprung", "unsprung"}
        Which accelerometer(s) of the corner fail (dropout always removes the
        corner's frame, i.e. both).
    reported : bool
        Whether the sensor flags the fault in its status (stuck -> FAULT,
        saturation -> SATURATED). False models a silent fault (status OK).
    """

    kind: str
    corner: int
    start_s: float
    end_s: float
    channel: str = "both"
    reported: bool = True


def _positive(name: str, value: float, allow_zero: bool = False) -> None:
    ok = np.isfinite(value) and (value >= 0 if allow_zero else value > 0)
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise ConfigError(f"Scenario.{name} {value!r} must be {bound}")


def _check_cg_inside(vehicle: VehicleProfile, load: BodyLoad, ev: Payload) -> None:
    """A payload must leave the CG between the axles and inside the wheel lines."""
    a, e = load.cg_from_front, load.cg_lateral
    half = 0.5 * min(vehicle.axle_track(0), vehicle.axle_track(1))
    if not (0.0 < a < vehicle.wheelbase and abs(e) < half):
        raise ConfigError(
            f"payload {ev.mass!r} kg at ({ev.x!r}, {ev.y!r}) m moves the CG to ({a:.4g}, "
            f"{e:.4g}) m, outside the wheels (0 < a < {vehicle.wheelbase:g}, |e| < {half:g})"
        )


@dataclass(frozen=True)
class Scenario:
    """One simulated drive. Defaults: the calibrated off-road scenario.

    Attributes
    ----------
    duration : float
        Length [s]; ``round(duration / 0.005)`` output samples at ``k * 0.005`` s.
    speed : float
        Constant forward speed [m/s], used when ``speed_profile`` is None.
    speed_profile : tuple of (time_s, speed) or None
        Piecewise-linear speed [m/s] through the breakpoints (times strictly
        increasing), held constant before the first and after the last; 0 = stopped.
    terrain_class : str
        ISO 8608 class "A".."H" (scales the profile by sqrt of Gd(n0)).
    vehicle : VehicleProfile
        The vehicle (default: the shipped hmmwv, the paper's Table I).
    model : {"full", "quarter-car"}
        ``"full"`` (default): one sprung body on four suspensions (docs/vehicle.md).
        ``"quarter-car"``: four independent quarter cars of the profile's front axle (the
        paper's world; both axles must then be alike), bit for bit the earlier simulator.
    masses : tuple of 4 floats
        Quarter-car model: the initial sprung mass of FL, FR, RL, RR [kg]. Full model: a
        convenience for the load when ``total_mass`` is None: ``M`` is their sum and the CG
        their centroid over the wheel positions (``a = L (m_RL + m_RR) / M``,
        ``e = sum(m_c y_c) / M``). The body's static corner loads
        (:meth:`~can_mass.vehicles.VehicleProfile.static_corner_loads`) then equal
        ``masses`` only when both axles split left/right alike; ``SimResult.mass`` holds
        the static corner loads.
    total_mass : float or None
        Full model: sprung mass M of the body [kg]; None = from ``masses``.
    cg_from_front, cg_lateral : float or None
        Full model: the CG ``a`` behind the front axle and ``e`` to the left [m]; None =
        from ``masses`` (with ``total_mass`` set: ``a = L / 2``, ``e = 0``).
    pitch_index, roll_index : float
        Full model: ``Iyy / (M a b)`` and ``Ixx / (M d_L d_R)`` (docs/vehicle.md); 1 makes
        the corners decouple.
    pitch_inertia, roll_inertia : float or None
        Full model: Iyy, Ixx about the CG [kg*m^2]; when set they replace the indices.
    track_coherence : float
        Coherence of the left and right tracks, in [0, 1]: ``right = c left + sqrt(1 - c^2)
        independent``, so the coherence function ``|S_LR| / sqrt(S_LL S_RR)`` is ``c`` at
        every wavelength (0: independent tracks, 1: identical).
    frame_torsion : float or None
        Full model: torsional stiffness [N*m/rad] of a frame joining the front and rear body
        halves; None = a rigid body.
    payloads : tuple of Payload
        Full model: cargo put on or taken off while stopped (the quarter-car model has
        ``load_changes``).
    damper : {"piecewise", "linear"}
        Table I's piecewise damper or a linear one of ``linear_damping``.
    linear_damping : float
        [N*s/m], the paper's Figs. 5-6 use 7000.
    noise_std : float
        Accelerometer white-noise std [m/s^2] on every channel; 0 disables noise.
    bias : float or (float, float)
        Constant accelerometer bias [m/s^2], one value for both channels or
        (sprung, unsprung).
    antialias_hz : float or None
        Cut-off [Hz] of a 2nd-order Butterworth anti-alias low-pass applied at the
        internal rate, identical on both channels; None = off.
    accel_range : float or None
        Accelerometer full scale [m/s^2]; None = the wire limits
        [-163.84, 163.835]. A lower range saturates symmetrically at +-range.
    seed : int
        Seeds terrain and noise (same seed, same numbers).
    wheelbase : float or None
        Front-to-rear axle distance [m]; rear wheels follow the front track. None = the
        vehicle's; the quarter-car model may set another one.
    substeps : int
        Internal integration steps per output sample.
    load_changes : tuple of LoadChange
        Sprung-mass changes of corners, legal only while stopped. Full model: the body becomes
        the load of the new corner masses (see ``masses``; :meth:`load_schedule`).
    sensor_faults : tuple of SensorFault
    params : QuarterCarParams or None
        Quarter-car model: suspension and tire parameters; None = the vehicle's front axle
        (:attr:`quarter_car_params`). The full model takes them from ``vehicle``.
    """

    duration: float = 300.0
    speed: float = DEFAULT_SPEED
    speed_profile: tuple[tuple[float, float], ...] | None = None
    terrain_class: str = DEFAULT_CLASS
    vehicle: VehicleProfile = HMMWV
    model: str = "full"
    masses: tuple[float, float, float, float] = (803.0, 803.0, 803.0, 803.0)
    total_mass: float | None = None
    cg_from_front: float | None = None
    cg_lateral: float | None = None
    pitch_index: float = 1.0
    roll_index: float = 1.0
    pitch_inertia: float | None = None
    roll_inertia: float | None = None
    track_coherence: float = 0.0
    frame_torsion: float | None = None
    payloads: tuple[Payload, ...] = ()
    damper: str = "piecewise"
    linear_damping: float = 7000.0
    noise_std: float = 0.54
    bias: float | tuple[float, float] = 0.0
    antialias_hz: float | None = None
    accel_range: float | None = None
    seed: int = 0
    wheelbase: float | None = None
    substeps: int = 4
    load_changes: tuple[LoadChange, ...] = ()
    sensor_faults: tuple[SensorFault, ...] = ()
    params: QuarterCarParams | None = None

    def __post_init__(self) -> None:
        _positive("duration", self.duration)
        if round(self.duration / TS) < 1:
            raise ConfigError(f"Scenario.duration {self.duration!r} s is shorter than one sample")
        if self.speed_profile is None:
            _positive("speed", self.speed, allow_zero=True)
        else:
            self._check_profile()
        if self.terrain_class not in ISO_CLASSES:
            raise ConfigError(
                f"Scenario.terrain_class {self.terrain_class!r} is not an ISO 8608 class (A..H)"
            )
        self._check_vehicle()
        self._check_sensors()
        self._check_run()
        for ev in self.load_changes:
            self._check_load(ev)
        for fault in self.sensor_faults:
            self._check_fault(fault)
        self._check_model()

    def _check_model(self) -> None:
        if not isinstance(self.vehicle, VehicleProfile):
            raise ConfigError(f"Scenario.vehicle {self.vehicle!r} is not a VehicleProfile")
        if self.model not in MODELS:
            raise ConfigError(f"Scenario.model {self.model!r} must be one of {MODELS}")
        c = self.track_coherence
        if not (np.isfinite(c) and 0.0 <= c <= 1.0):
            raise ConfigError(f"Scenario.track_coherence {c!r} must be in [0, 1]")
        if self.model == "quarter-car":
            self._check_quarter_car()
            return
        self._check_full()

    # -- validation helpers -------------------------------------------------
    def _check_vehicle(self) -> None:
        if len(self.masses) != len(CORNERS):
            raise ConfigError(f"Scenario.masses has {len(self.masses)} values, expected 4")
        for m in self.masses:
            _positive("masses", m)
        if self.damper not in DAMPERS:
            raise ConfigError(f"Scenario.damper {self.damper!r} must be one of {DAMPERS}")
        _positive("linear_damping", self.linear_damping, allow_zero=True)

    def _check_sensors(self) -> None:
        _positive("noise_std", self.noise_std, allow_zero=True)
        for b in self.bias_pair:
            if not np.isfinite(b):
                raise ConfigError(f"Scenario.bias {self.bias!r} must be finite")
        if self.antialias_hz is not None:
            nyq = 0.5 * self.substeps / TS
            if not (np.isfinite(self.antialias_hz) and 0 < self.antialias_hz < nyq):
                raise ConfigError(
                    f"Scenario.antialias_hz {self.antialias_hz!r} must be in (0, {nyq:g}) Hz"
                )
        if self.accel_range is not None and not (
            np.isfinite(self.accel_range) and 0 < self.accel_range <= WIRE_MAX
        ):
            raise ConfigError(
                f"Scenario.accel_range {self.accel_range!r} must be in (0, {WIRE_MAX}] m/s^2"
            )

    def _check_run(self) -> None:
        if (
            isinstance(self.seed, bool)
            or not isinstance(self.seed, int | np.integer)
            or (self.seed < 0)
        ):
            raise ConfigError(f"Scenario.seed {self.seed!r} must be an integer >= 0")
        if self.wheelbase is not None:
            _positive("wheelbase", self.wheelbase)
        if (
            isinstance(self.substeps, bool)
            or not isinstance(self.substeps, int)
            or not (1 <= self.substeps <= 64)
        ):
            raise ConfigError(f"Scenario.substeps {self.substeps!r} must be an integer in [1, 64]")

    def _check_profile(self) -> None:
        prof = self.speed_profile
        assert prof is not None
        if len(prof) < 1:
            raise ConfigError("Scenario.speed_profile is empty, needs >= 1 (time_s, speed)")
        last = -np.inf
        for point in prof:
            if len(point) != 2:
                raise ConfigError(f"Scenario.speed_profile point {point!r} is not (time_s, speed)")
            t, v = point
            if not (np.isfinite(t) and t >= 0):
                raise ConfigError(f"Scenario.speed_profile time {t!r} s must be >= 0")
            if not t > last:
                raise ConfigError(
                    f"Scenario.speed_profile time {t!r} s must be > the previous {last!r} s"
                )
            if not (np.isfinite(v) and v >= 0):
                raise ConfigError(f"Scenario.speed_profile speed {v!r} m/s must be >= 0")
            last = t

    def _check_full(self) -> None:
        """No quarter-car field on the full model; the load and its payloads valid."""
        if self.params is not None:
            raise ConfigError(
                "Scenario.params is the quarter-car model's; the full model takes the "
                "suspension from Scenario.vehicle"
            )
        if self.wheelbase is not None and self.wheelbase != self.vehicle.wheelbase:
            raise ConfigError(
                f"Scenario.wheelbase {self.wheelbase!r} m differs from vehicle "
                f"{self.vehicle.name!r}'s {self.vehicle.wheelbase:g} m; the full model takes "
                "the vehicle's"
            )
        if self.frame_torsion is not None:
            _positive("frame_torsion", self.frame_torsion)
        for name in ("pitch_inertia", "roll_inertia"):
            if getattr(self, name) is not None:
                _positive(name, getattr(self, name))
        for ev in self.payloads:
            self._check_stopped_event(ev, Payload, "payloads", "payload")
        self.load_schedule()  # every load valid (mass > 0, CG inside the wheels)

    def _check_quarter_car(self) -> None:
        """No full-model field on the quarter cars, and one axle's suspension for all four."""
        full_only = {
            "total_mass": self.total_mass is not None,
            "cg_from_front": self.cg_from_front is not None,
            "cg_lateral": self.cg_lateral is not None,
            "pitch_inertia": self.pitch_inertia is not None,
            "roll_inertia": self.roll_inertia is not None,
            "frame_torsion": self.frame_torsion is not None,
            "payloads": bool(self.payloads),
            "pitch_index": self.pitch_index != 1.0,
            "roll_index": self.roll_index != 1.0,
        }
        for name, given in full_only.items():
            if given:
                raise ConfigError(
                    f"Scenario.{name} {getattr(self, name)!r} belongs to the full model; "
                    "the quarter-car model has four corner masses (masses, load_changes)"
                )
        if self.params is None and self.vehicle.front != self.vehicle.rear:
            raise ConfigError(
                f"the quarter-car model runs one axle's suspension on all four corners, and "
                f"vehicle {self.vehicle.name!r} has two different axles: use model='full' "
                "or give params"
            )
        if self.params is None and not self.vehicle.front.linear_spring:
            raise ConfigError(
                f"the quarter-car model has a linear spring, and vehicle {self.vehicle.name!r} "
                "has a spring law (spring_force or stops): use model='full' or give params"
            )

    def _check_load(self, ev: LoadChange) -> None:
        self._check_stopped_event(ev, LoadChange, "load_changes", "load change")
        if ev.corner is not None and ev.corner not in range(4):
            raise ConfigError(f"load change corner {ev.corner!r} must be 0..3 or None")
        if not (np.isfinite(ev.mass) and ev.mass > 0):
            raise ConfigError(f"load change mass {ev.mass!r} kg must be > 0")

    def _check_stopped_event(
        self, ev: LoadChange | Payload, kind: type, field_name: str, what: str
    ) -> None:
        """An event of type ``kind`` inside the drive, at a sample where the vehicle stands."""
        if not isinstance(ev, kind):
            raise ConfigError(f"Scenario.{field_name} item {ev!r} is not a {kind.__name__}")
        if not (np.isfinite(ev.time_s) and 0 <= ev.time_s < self.duration):
            raise ConfigError(f"{what} time {ev.time_s!r} s must be in [0, {self.duration}) s")
        t_applied = self.event_index(ev.time_s) * TS
        v = float(self.speed_at(np.array([t_applied]))[0])
        if v != 0.0:
            raise ConfigError(
                f"{what} at {ev.time_s!r} s while moving at {v:.6g} m/s; "
                "the speed must be 0 (stopped)"
            )

    def _check_fault(self, fault: SensorFault) -> None:
        if not isinstance(fault, SensorFault):
            raise ConfigError(f"Scenario.sensor_faults item {fault!r} is not a SensorFault")
        if fault.kind not in FAULT_KINDS:
            raise ConfigError(f"sensor fault kind {fault.kind!r} must be one of {FAULT_KINDS}")
        if fault.corner not in range(4):
            raise ConfigError(f"sensor fault corner {fault.corner!r} must be 0..3")
        if fault.channel not in FAULT_CHANNELS:
            raise ConfigError(
                f"sensor fault channel {fault.channel!r} must be one of {FAULT_CHANNELS}"
            )
        if not (np.isfinite(fault.start_s) and fault.start_s >= 0):
            raise ConfigError(f"sensor fault start_s {fault.start_s!r} s must be >= 0")
        if not (np.isfinite(fault.end_s) and fault.end_s > fault.start_s):
            raise ConfigError(
                f"sensor fault end_s {fault.end_s!r} s must be > start_s {fault.start_s!r} s"
            )

    # -- derived quantities -------------------------------------------------
    @property
    def axle_distance(self) -> float:
        """Front to rear axle [m]: ``wheelbase``, or the vehicle's when that is None."""
        return self.vehicle.wheelbase if self.wheelbase is None else float(self.wheelbase)

    @property
    def quarter_car_params(self) -> QuarterCarParams:
        """The quarter-car model's suspension: ``params``, or the vehicle's front axle."""
        if self.params is not None:
            return self.params
        return QuarterCarParams.from_axle(self.vehicle.front)

    def _load_of_corners(self, masses: Sequence[float]) -> BodyLoad:
        """The body whose CG is the centroid of corner masses, inertias at the indices."""
        veh = self.vehicle
        m = [float(x) for x in masses]
        total = sum(m)
        a = veh.wheelbase * (m[2] + m[3]) / total
        # the lateral moment per axle, so that equal sides give e = 0 exactly
        e = 0.5 * veh.axle_track(0) * (m[0] - m[1]) + 0.5 * veh.axle_track(1) * (m[2] - m[3])
        e /= total
        return BodyLoad.from_indices(veh, total, a, e, self.pitch_index, self.roll_index)

    @property
    def body_load(self) -> BodyLoad:
        """The full model's initial load (mass, CG, inertias); see the attributes."""
        veh = self.vehicle
        if self.total_mass is None:
            corners = self._load_of_corners(self.masses)
            total, a, e = corners.total_mass, corners.cg_from_front, corners.cg_lateral
        else:
            _positive("total_mass", self.total_mass)
            total, a, e = float(self.total_mass), 0.5 * veh.wheelbase, 0.0
        if self.cg_from_front is not None:
            a = float(self.cg_from_front)
        if self.cg_lateral is not None:
            e = float(self.cg_lateral)
        load = BodyLoad.from_indices(veh, total, a, e, self.pitch_index, self.roll_index)
        if self.pitch_inertia is not None:
            load = replace(load, pitch_inertia=float(self.pitch_inertia))
        if self.roll_inertia is not None:
            load = replace(load, roll_inertia=float(self.roll_inertia))
        return load

    def load_schedule(self) -> list[tuple[int, BodyLoad]]:
        """The full model's loads: ``(first sample index, load)``, from index 0, in order.

        Events at the same sample apply in the order given, load changes before payloads. A
        :class:`LoadChange` sets corner masses of the static corner loads the body has then,
        and the body becomes the load of those corner masses (as ``masses`` does, inertias at
        the indices); a :class:`Payload` adds a point mass (parallel axes).
        """
        schedule = [(0, self.body_load)]
        events: list[LoadChange | Payload] = [*self.load_changes, *self.payloads]
        for ev in sorted(events, key=lambda p: self.event_index(p.time_s)):
            idx = self.event_index(ev.time_s)
            now = schedule[-1][1]
            if isinstance(ev, LoadChange):
                corners = list(
                    self.vehicle.static_corner_loads(
                        now.total_mass, now.cg_from_front, now.cg_lateral
                    )
                )
                for c in range(4) if ev.corner is None else (ev.corner,):
                    corners[c] = ev.mass
                load = self._load_of_corners(corners)
            else:
                load = now.with_payload(ev.mass, ev.x, ev.y)
                _check_cg_inside(self.vehicle, load, ev)
            if schedule[-1][0] == idx:
                schedule[-1] = (idx, load)
            else:
                schedule.append((idx, load))
        return schedule

    @property
    def n_samples(self) -> int:
        """Number of output samples T."""
        return round(self.duration / TS)

    @property
    def bias_pair(self) -> tuple[float, float]:
        """(sprung, unsprung) bias [m/s^2]."""
        if isinstance(self.bias, tuple | list):
            if len(self.bias) != 2:
                raise ConfigError(f"Scenario.bias {self.bias!r} must be a float or 2 floats")
            return float(self.bias[0]), float(self.bias[1])
        return float(self.bias), float(self.bias)

    @staticmethod
    def event_index(time_s: float) -> int:
        """First output sample index at or after ``time_s``."""
        return int(np.ceil(time_s / TS - 1e-9))

    def _breakpoints(self) -> tuple[FloatArray, FloatArray]:
        if self.speed_profile is None:
            return np.array([0.0]), np.array([float(self.speed)])
        t = np.array([p[0] for p in self.speed_profile], dtype=np.float64)
        v = np.array([p[1] for p in self.speed_profile], dtype=np.float64)
        return t, v

    def speed_at(self, t: ArrayLike) -> FloatArray:
        """Speed [m/s] at times ``t`` [s] (piecewise linear, held at the ends)."""
        bt, bv = self._breakpoints()
        return np.asarray(np.interp(np.asarray(t, dtype=np.float64), bt, bv))

    def distance_at(self, t: ArrayLike) -> FloatArray:
        """Distance travelled [m] at times ``t`` [s], ``s(0) = 0``.

        The exact integral of the piecewise-linear speed (piecewise quadratic).
        """
        t = np.asarray(t, dtype=np.float64)
        bt, bv = self._breakpoints()
        # Knots: t = 0, every breakpoint > 0; speed is linear between knots and
        # constant beyond the last one.
        knots = np.concatenate(([0.0], bt[bt > 0.0]))
        vk = np.interp(knots, bt, bv)
        sk = np.concatenate(([0.0], np.cumsum(0.5 * (vk[1:] + vk[:-1]) * np.diff(knots))))
        seg = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, len(knots) - 1)
        dt = t - knots[seg]
        slope = np.zeros(len(knots))
        slope[:-1] = np.diff(vk) / np.diff(knots)
        return np.asarray(sk[seg] + vk[seg] * dt + 0.5 * slope[seg] * dt**2)
