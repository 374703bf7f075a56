"""One description of a vehicle, read by the simulator and every estimator.

A :class:`VehicleProfile` is what a user knows of a vehicle without weighing it: its geometry
(wheelbase, track), per axle its suspension (spring, tyre, damper, anti-roll bar, unsprung
mass, all per corner and at the wheel), and the prior ranges of what can-mass estimates (the
total sprung mass and where its centre of gravity sits). It is read from TOML with the standard
library's ``tomllib``; docs/vehicle.md has the schema, the axes and the corner order.

Axes (ISO 8855): x forward, y to the left, z up. The corners are FL, FR, RL, RR (the wire's
order). Positions are given from the front axle's centre: a corner's ``x`` is 0 (front) or
``-wheelbase`` (rear); the centre of gravity is ``a`` behind the front axle and ``e`` to the
left of the centre line. The accelerometers sit above the wheel centres.

What the profile does not hold is what a user does not know: the load (mass, CG, inertias,
the truth of a simulated drive) and the frame's torsional stiffness.

This module is a leaf: it imports only the error hierarchy, so that ``sim``, ``estimation`` and
the services can all read the same description.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

from can_mass.errors import ConfigError
from can_mass.vehicles._tables import _check_keys
from can_mass.vehicles.calibration import Calibration
from can_mass.vehicles.inputs import VehicleInputs

if TYPE_CHECKING:  # numpy only where a spring law is used: `can-mass command` loads no numpy
    from can_mass.vehicles.springs import SpringLaw

#: Corner order of every per-corner array (the wire's, ``can_mass.wire.dbc.CORNERS``).
CORNER_NAMES = ("FL", "FR", "RL", "RR")
#: Axle of each corner (0 front, 1 rear) and its side (+1 left, -1 right).
CORNER_AXLE = (0, 0, 1, 1)
CORNER_SIDE = (1.0, -1.0, 1.0, -1.0)
AXLES = ("front", "rear")
#: The build tolerance of an uncalibrated profile's spring rates, 1-sigma (issue 20): a
#: datasheet rate at the wheel, through a linkage's motion ratio, is rarely better than this.
DEFAULT_SPRING_TOLERANCE = 0.05
#: The gain tolerance of one accelerometer, 1-sigma. Industrial MEMS accelerometers specify
#: their sensitivity within +-2 to +-3 % over part and temperature (limits, about 2-3 sigma), so
#: 1 % a sensor; the sprung/unsprung ratio of a corner then has sqrt(2) times it.
DEFAULT_SENSOR_GAIN_TOLERANCE = 0.01
#: Relative mass error per relative error of a corner's sprung/unsprung gain ratio, measured
#: (issue 20: a ratio of 1.03 moved the mass by -2.1 points).
GAIN_RATIO_MASS_SENSITIVITY = 0.7


def _number(where: str, key: str, value: Any, *, lower: float, strict: bool) -> float:
    """A finite number ``> lower`` (``strict``) or ``>= lower``, else a ConfigError naming it."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{where}{key} {value!r} must be a number")
    number = float(value)
    ok = math.isfinite(number) and (number > lower if strict else number >= lower)
    if not ok:
        bound = f"> {lower:g}" if strict else f">= {lower:g}"
        raise ConfigError(f"{where}{key} {value!r} must be a finite number {bound}")
    return number


def _range(where: str, key: str, value: Any, *, positive: bool) -> tuple[float, float]:
    """A ``[low, high]`` pair with ``low < high`` (and ``low > 0`` where ``positive``)."""
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise ConfigError(f"{where}{key} {value!r} must be a [low, high] pair")
    lo = _number(where, f"{key}[0]", value[0], lower=0.0 if positive else -math.inf, strict=True)
    hi = _number(where, f"{key}[1]", value[1], lower=-math.inf, strict=True)
    if not lo < hi:
        raise ConfigError(
            f"{where}{key} {list(value)!r}: the low end {lo:g} must be below the high end {hi:g}"
        )
    return lo, hi


@dataclass(frozen=True)
class AxleProfile:
    """One axle's suspension, per corner (both corners of an axle are alike), at the wheel.

    The spring is one rate (``spring_stiffness``) or a force-deflection table (``spring_force``,
    exactly one of the two in a profile), with optional bump and rebound stops
    (:class:`~can_mass.vehicles.springs.SpringLaw`, docs/vehicle.md).

    Attributes
    ----------
    spring_stiffness : float
        Suspension spring rate at the wheel [N/m]. With ``spring_force``, the table's local rate
        at the static deflection of the prior's middle load (set by :class:`VehicleProfile`):
        the one rate an estimator that ignores the law would use.
    unsprung_mass : float
        Unsprung mass of one corner (wheel, tyre, hub, half the axle) [kg].
    tyre_stiffness : float
        Vertical tyre stiffness of one corner [N/m] (twin tyres: both together).
    damper_extension, damper_compression : float
        Nominal damping of the piecewise-linear damper in extension (``zs' - zu' > 0``) and in
        compression [N*s/m].
    anti_roll_stiffness : float
        Anti-roll bar rate at the wheel [N/m]: the bar pushes the left corner with
        ``-k (x_L - x_R)`` and the right with ``+k (x_L - x_R)``, ``x`` the suspension
        deflections. 0 = no bar.
    tyre_damping : float
        Tyre damping [N*s/m]; 0 by default (Table I).
    track : float or None
        This axle's track [m] where it differs from the vehicle's.
    spring_force : tuple of (float, float) or None
        ``(deflection [m], force [N])`` from full rebound to full bump, the deflection the
        spring's compression from its free length; None: the linear ``spring_stiffness``.
    bump_stop, rebound_stop : (float, float) or None
        ``(deflection [m], stiffness [N/m])`` of a stop (``bump_stop = {deflection, stiffness}``
        in TOML): it touches at that deflection from the spring's free length and adds its
        stiffness beyond it (bump: compressed further; rebound: extended further).
    """

    spring_stiffness: float
    unsprung_mass: float
    tyre_stiffness: float
    damper_extension: float
    damper_compression: float
    anti_roll_stiffness: float = 0.0
    tyre_damping: float = 0.0
    track: float | None = None
    spring_force: tuple[tuple[float, float], ...] | None = None
    bump_stop: tuple[float, float] | None = None
    rebound_stop: tuple[float, float] | None = None

    REQUIRED = frozenset(
        {"unsprung_mass", "tyre_stiffness", "damper_extension", "damper_compression"}
    )  # fmt: skip
    OPTIONAL = frozenset(
        {"anti_roll_stiffness", "tyre_damping", "track", "spring_stiffness", "spring_force",
         "bump_stop", "rebound_stop"}
    )  # fmt: skip
    #: Fewest points of a ``spring_force`` table (two make one rate).
    MIN_SPRING_POINTS = 2

    @classmethod
    def from_dict(cls, table: Any, where: str) -> AxleProfile:
        """Read an axle table; ``where`` prefixes every error (``'truck.toml [front] '``)."""
        if not isinstance(table, Mapping):
            raise ConfigError(f"{where}must be a table, not {type(table).__name__}")
        _check_keys(where, table, set(cls.REQUIRED), set(cls.OPTIONAL))
        values: dict[str, Any] = _spring_values(where, table)
        for key in ("unsprung_mass", "tyre_stiffness"):
            values[key] = _number(where, key, table[key], lower=0.0, strict=True)
        for key in ("damper_extension", "damper_compression"):
            values[key] = _number(where, key, table[key], lower=0.0, strict=True)
        for key in ("anti_roll_stiffness", "tyre_damping"):
            if key in table:
                values[key] = _number(where, key, table[key], lower=0.0, strict=False)
        if "track" in table:
            values["track"] = _number(where, "track", table["track"], lower=0.0, strict=True)
        return cls(**values)

    def to_dict(self) -> dict[str, Any]:
        """The table as TOML would hold it (optional keys only where set)."""
        out: dict[str, Any] = {f.name: getattr(self, f.name) for f in fields(self)}
        for key in ("track", "spring_force", "bump_stop", "rebound_stop"):
            if out[key] is None:
                del out[key]
        if self.spring_force is not None:
            del out["spring_stiffness"]  # derived from the table
            out["spring_force"] = [list(p) for p in self.spring_force]
        for key in ("bump_stop", "rebound_stop"):
            if key in out:
                out[key] = {"deflection": out[key][0], "stiffness": out[key][1]}
        return out

    @property
    def spring_law(self) -> SpringLaw:
        """The spring's force against deflection (the one rate through the origin if no table)."""
        from can_mass.vehicles.springs import SpringLaw  # noqa: PLC0415  (numpy, lazily)

        if self.spring_force is None:
            return SpringLaw.linear(self.spring_stiffness, self.bump_stop, self.rebound_stop)
        return SpringLaw(self.spring_force, self.bump_stop, self.rebound_stop)

    @property
    def linear_spring(self) -> bool:
        """True for one rate through the free length and no stops (a one-rate ``spring_force``
        table too): the models' linear spring, ``spring_stiffness``, exactly."""
        if self.spring_force is None:
            return self.bump_stop is None and self.rebound_stop is None
        return self.spring_law.is_linear


@dataclass(frozen=True)
class PriorRanges:
    """What can-mass may find: the ranges its estimators search (uniform priors).

    Attributes
    ----------
    total_mass : (float, float)
        Sprung mass of the whole vehicle [kg].
    cg_from_front : (float, float)
        Centre of gravity behind the front axle, ``a`` [m], inside the wheelbase.
    cg_lateral : (float, float)
        Centre of gravity to the left of the centre line, ``e`` [m].
    corner_mass : (float, float)
        Sprung mass of one corner [kg], the prior of the per-corner estimators. By default
        the range of the static corner loads the three ranges above allow.
    damping : (float, float)
        Each damper branch of one corner [N*s/m]. By default half the smallest nominal to
        1.5 times the largest.
    frame_torsion : (float, float) or None
        Torsional stiffness of the frame between the front and rear axles [N*m/rad], for a
        vehicle whose frame twists (a ladder-frame truck): the vehicle estimator then fits it
        as an eleventh unknown (:mod:`can_mass.estimation.rigid_body`), or finds it rigid.
        None (the default): the body is rigid.
    """

    total_mass: tuple[float, float]
    cg_from_front: tuple[float, float]
    cg_lateral: tuple[float, float]
    corner_mass: tuple[float, float]
    damping: tuple[float, float]
    frame_torsion: tuple[float, float] | None = None


@dataclass(frozen=True)
class VehicleProfile:
    """A vehicle: geometry, the suspension of each axle, and the estimators' prior.

    Build it with :meth:`from_toml`, :meth:`named` or :meth:`from_dict`; every value is checked
    there, and a bad one raises one :class:`~can_mass.errors.ConfigError` naming the file, the
    table, the key, the value and the bound.

    Attributes
    ----------
    name : str
        What the vehicle is called in listings and reports.
    wheelbase : float
        Front to rear axle [m].
    track : float
        Left to right wheel centres [m] (an axle's own ``track`` overrides it).
    front, rear : AxleProfile
    prior : PriorRanges
    inputs : VehicleInputs or None
        The vehicle's own CAN signals of the accelerations (``[inputs]``, docs/inputs.md);
        None: the ICD's SuspAccel frames.
    spring_tolerance : float
        1-sigma of the nominal spring rates, a fraction (default 0.05); after a calibration
        the calibration's own 1-sigma is in force instead (:meth:`spring_rate_tolerance`).
    sensor_gain_tolerance : float
        1-sigma of one accelerometer's gain, a fraction (default 0.01).
    calibration : Calibration or None
        What one weighed drive taught (``[calibration]``, :mod:`.calibration`). Where given,
        ``front`` and ``rear`` hold the *effective* spring rates, ``spring_factor x`` the
        nominal ones the file gives (:meth:`nominal_axle`).
    source : str
        Where it was read from (a path, or ``"shipped:<name>"``); not part of its identity.
    """

    name: str
    wheelbase: float
    track: float
    front: AxleProfile
    rear: AxleProfile
    prior: PriorRanges
    inputs: VehicleInputs | None = None
    source: str = field(default="", compare=False)
    spring_tolerance: float = DEFAULT_SPRING_TOLERANCE
    sensor_gain_tolerance: float = DEFAULT_SENSOR_GAIN_TOLERANCE
    calibration: Calibration | None = None
    #: The file's axles (front, rear) where a calibration scaled their springs.
    nominal_axles: tuple[AxleProfile, AxleProfile] | None = field(
        default=None, compare=False, repr=False
    )

    TOP_REQUIRED = frozenset({"name", "wheelbase", "track", "front", "rear", "prior"})
    TOP_OPTIONAL = frozenset({"inputs", "spring_tolerance", "sensor_gain_tolerance", "calibration"})
    #: A tolerance at or beyond this is no tolerance but an unknown spring or sensor.
    MAX_TOLERANCE = 0.5
    PRIOR_REQUIRED = frozenset({"total_mass", "cg_from_front", "cg_lateral"})
    PRIOR_OPTIONAL = frozenset({"corner_mass", "damping", "frame_torsion"})

    # -- reading --------------------------------------------------------------------------
    @classmethod
    def from_toml(cls, path: str | Path) -> VehicleProfile:
        """Read a profile file (schema: docs/vehicle.md)."""
        path = Path(path)
        try:
            with path.open("rb") as handle:
                data = tomllib.load(handle)
        except FileNotFoundError:
            raise ConfigError(f"vehicle profile {str(path)!r} does not exist") from None
        except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
            raise ConfigError(f"vehicle profile {str(path)!r} cannot be read: {err}") from err
        return cls.from_dict(data, source=str(path), base=path.absolute().parent)

    @classmethod
    def named(cls, name: str) -> VehicleProfile:
        """A profile shipped in the package (``hmmwv``, ``truck``: :func:`shipped_profiles`)."""
        if name not in shipped_profiles():
            raise ConfigError(
                f"no shipped vehicle profile {name!r} (shipped: {', '.join(shipped_profiles())})"
            )
        folder = resources.files(__package__)
        text = folder.joinpath(f"{name}.toml").read_text(encoding="utf-8")
        return cls.from_dict(tomllib.loads(text), source=f"shipped:{name}", base=Path(str(folder)))

    @classmethod
    def load(cls, name_or_path: str | Path) -> VehicleProfile:
        """``--vehicle NAME|FILE``: a shipped name, or else a TOML file."""
        text = str(name_or_path)
        if text in shipped_profiles():
            return cls.named(text)
        if not text.endswith(".toml") and not Path(text).exists():
            raise ConfigError(
                f"vehicle {text!r} is neither a shipped profile ({', '.join(shipped_profiles())}) "
                "nor a .toml file"
            )
        return cls.from_toml(text)

    @classmethod
    def from_dict(cls, data: Any, source: str = "", base: Path | None = None) -> VehicleProfile:
        """Check and build from the TOML tables (a dict as ``tomllib`` returns it); ``base``
        is the folder the ``[inputs]`` DBC paths are relative to (default: as written)."""
        where = f"vehicle profile {source!r}: " if source else "vehicle profile: "
        if not isinstance(data, Mapping):
            raise ConfigError(f"{where}must be a table, not {type(data).__name__}")
        _check_keys(where, data, set(cls.TOP_REQUIRED), set(cls.TOP_OPTIONAL))
        name = data["name"]
        if not isinstance(name, str) or not name.strip():
            raise ConfigError(f"{where}name {name!r} must be a non-empty string")
        wheelbase = _number(where, "wheelbase", data["wheelbase"], lower=0.0, strict=True)
        track = _number(where, "track", data["track"], lower=0.0, strict=True)
        front = AxleProfile.from_dict(data["front"], f"{where}[front] ")
        rear = AxleProfile.from_dict(data["rear"], f"{where}[rear] ")
        prior = cls._prior(data["prior"], f"{where}[prior] ", wheelbase, (front, rear), track)
        front, rear = _nominal_rates(wheelbase, (front, rear), prior)
        inputs = None
        if "inputs" in data:
            inputs = VehicleInputs.from_dict(data["inputs"], where, base)
        tolerance = {
            key: _tolerance(where, key, data.get(key, default), cls.MAX_TOLERANCE)
            for key, default in (("spring_tolerance", DEFAULT_SPRING_TOLERANCE),
                                 ("sensor_gain_tolerance", DEFAULT_SENSOR_GAIN_TOLERANCE))
        }  # fmt: skip
        profile = cls(
            name.strip(), wheelbase, track, front, rear, prior, inputs, source,
            spring_tolerance=tolerance["spring_tolerance"],
            sensor_gain_tolerance=tolerance["sensor_gain_tolerance"],
        )  # fmt: skip
        if "calibration" in data:
            return profile.calibrated(Calibration.from_dict(data["calibration"], where))
        return profile

    def calibrated(self, calibration: Calibration) -> VehicleProfile:
        """This vehicle with ``calibration`` in force: its axles' spring rates are the nominal
        ones times the calibration's factors, a force-deflection law scaled as a whole (the
        law's scale; a calibration already in force is replaced)."""
        front, rear = self.nominal_axle(0), self.nominal_axle(1)
        factor = calibration.spring_factor
        return replace(
            self,
            front=_scaled_spring(front, factor[0]),
            rear=_scaled_spring(rear, factor[1]),
            calibration=calibration,
            nominal_axles=(front, rear),
        )

    def uncalibrated(self) -> VehicleProfile:
        """This vehicle as its file gives it before any ``[calibration]``: the nominal
        spring rates, the profile's own tolerances."""
        if self.calibration is None:
            return self
        return replace(
            self, front=self.nominal_axle(0), rear=self.nominal_axle(1), calibration=None,
            nominal_axles=None,
        )  # fmt: skip

    def nominal_axle(self, index: int) -> AxleProfile:
        """Axle 0 (front) or 1 (rear) as the profile's file gives it: the nominal spring rate,
        before any calibration's factor."""
        if self.nominal_axles is None:
            return self.axle(index)
        return self.nominal_axles[index]

    def spring_rate_tolerance(self, index: int) -> float:
        """1-sigma of axle ``index``'s effective spring rate, a fraction: the calibration's
        own where calibrated, else the profile's ``spring_tolerance``."""
        if self.calibration is not None:
            return self.calibration.spring_factor_std[index]
        return self.spring_tolerance

    def mass_scale_tolerance(self, index: int) -> float:
        """Relative 1-sigma that the model's errors put on a corner mass of axle ``index``.

        Accelerations fix only ``k_s / m``, so a spring rate off by a fraction moves the mass
        by that fraction, and a sprung/unsprung gain ratio off by a fraction moves it by
        :data:`GAIN_RATIO_MASS_SENSITIVITY` times it; independent, their relative variances
        add. After a calibration the factor, learnt through these very sensors, holds both:
        its own 1-sigma alone is in force.
        """
        if self.calibration is not None:
            return self.calibration.spring_factor_std[index]
        gain = GAIN_RATIO_MASS_SENSITIVITY * math.sqrt(2.0) * self.sensor_gain_tolerance
        return math.hypot(self.spring_tolerance, gain)

    @staticmethod
    def _prior(
        table: Any, where: str, wheelbase: float, axles: tuple[AxleProfile, AxleProfile],
        track: float,
    ) -> PriorRanges:  # fmt: skip
        if not isinstance(table, Mapping):
            raise ConfigError(f"{where}must be a table, not {type(table).__name__}")
        _check_keys(
            where, table, set(VehicleProfile.PRIOR_REQUIRED), set(VehicleProfile.PRIOR_OPTIONAL)
        )
        total = _range(where, "total_mass", table["total_mass"], positive=True)
        cg_x = _range(where, "cg_from_front", table["cg_from_front"], positive=True)
        if cg_x[1] >= wheelbase:
            raise ConfigError(
                f"{where}cg_from_front {list(cg_x)!r}: the high end must be below the wheelbase "
                f"{wheelbase:g} m (the centre of gravity lies between the axles)"
            )
        cg_y = _range(where, "cg_lateral", table["cg_lateral"], positive=False)
        half = 0.5 * min(axle.track or track for axle in axles)
        if max(abs(cg_y[0]), abs(cg_y[1])) >= half:
            raise ConfigError(
                f"{where}cg_lateral {list(cg_y)!r} must lie inside +-{half:g} m (half the track)"
            )
        if "corner_mass" in table:
            corner = _range(where, "corner_mass", table["corner_mass"], positive=True)
        else:
            corner = _corner_load_range(total, cg_x, cg_y, wheelbase, axles, track)
        if "damping" in table:
            damping = _range(where, "damping", table["damping"], positive=True)
        else:
            nominal = [
                c for axle in axles for c in (axle.damper_extension, axle.damper_compression)
            ]
            damping = (0.5 * min(nominal), 1.5 * max(nominal))
        frame = None
        if "frame_torsion" in table:
            frame = _range(where, "frame_torsion", table["frame_torsion"], positive=True)
        return PriorRanges(total, cg_x, cg_y, corner, damping, frame)

    # -- writing --------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The TOML tables (``from_dict(p.to_dict())`` equals ``p`` but for ``source``)."""
        prior = self.prior
        inputs = {} if self.inputs is None else {"inputs": self.inputs.to_dict()}
        calibration = (
            {} if self.calibration is None else {"calibration": self.calibration.to_dict()}
        )
        # The tolerances only where they differ from the defaults: a profile that leaves them
        # keeps the tables (and the estimators' state fingerprints) it had before issue 20.
        tolerances = {
            key: value
            for key, value, default in (
                ("spring_tolerance", self.spring_tolerance, DEFAULT_SPRING_TOLERANCE),
                ("sensor_gain_tolerance", self.sensor_gain_tolerance,
                 DEFAULT_SENSOR_GAIN_TOLERANCE),
            )
            if value != default
        }  # fmt: skip
        return {
            "name": self.name,
            "wheelbase": self.wheelbase,
            "track": self.track,
            **tolerances,
            "front": self.nominal_axle(0).to_dict(),
            "rear": self.nominal_axle(1).to_dict(),
            "prior": {
                "total_mass": list(prior.total_mass),
                "cg_from_front": list(prior.cg_from_front),
                "cg_lateral": list(prior.cg_lateral),
                "corner_mass": list(prior.corner_mass),
                "damping": list(prior.damping),
                # only where given: a rigid profile keeps its tables (and fingerprints)
                **(
                    {}
                    if prior.frame_torsion is None
                    else {"frame_torsion": list(prior.frame_torsion)}
                ),
            },
            **inputs,
            **calibration,
        }

    def to_toml(self) -> str:
        """The profile as a TOML text that :meth:`from_toml` reads back to an equal profile."""
        data = self.to_dict()
        lines = [f"name = {_toml_value(data['name'])}"]
        top = ("wheelbase", "track", "spring_tolerance", "sensor_gain_tolerance")
        lines += [f"{k} = {_toml_value(data[k])}" for k in top if k in data]
        tables = ("front", "rear", "prior") + (("calibration",) if "calibration" in data else ())
        for table in tables:
            lines += ["", f"[{table}]"]
            lines += [f"{k} = {_toml_value(v)}" for k, v in data[table].items()]
        if self.inputs is not None:
            lines += self.inputs.toml_lines(_toml_value)
        return "\n".join(lines) + "\n"

    # -- what the profile implies ----------------------------------------------------------
    def axle(self, index: int) -> AxleProfile:
        """Axle 0 (front) or 1 (rear)."""
        return (self.front, self.rear)[index]

    @property
    def corner_axles(self) -> tuple[AxleProfile, AxleProfile, AxleProfile, AxleProfile]:
        """The axle profile of each corner, FL FR RL RR."""
        return self.front, self.front, self.rear, self.rear

    def axle_track(self, index: int) -> float:
        """Track of axle 0 (front) or 1 (rear) [m]."""
        own = self.axle(index).track
        return self.track if own is None else own

    def corner_positions(self) -> tuple[tuple[float, float], ...]:
        """(x, y) of each corner's wheel centre from the front axle's centre [m], ISO 8855.

        x is 0 at the front axle and ``-wheelbase`` at the rear; y is half the axle's track,
        positive to the left. Shape (4, 2) as a tuple, FL FR RL RR.
        """
        return tuple(
            (
                -self.wheelbase if CORNER_AXLE[c] else 0.0,
                0.5 * CORNER_SIDE[c] * self.axle_track(CORNER_AXLE[c]),
            )
            for c in range(4)
        )

    def corner_values(self, key: str) -> tuple[float, float, float, float]:
        """One axle field per corner, FL FR RL RR (e.g. ``"spring_stiffness"``)."""
        values = [float(getattr(axle, key)) for axle in self.corner_axles]
        return values[0], values[1], values[2], values[3]

    def static_corner_loads(
        self, total_mass: float, cg_from_front: float, cg_lateral: float
    ) -> tuple[float, float, float, float]:
        """Static sprung load of each corner [kg], FL FR RL RR (docs/vehicle.md).

        The front axle carries ``M b / L`` and the rear ``M a / L`` (``b = L - a``); each axle
        splits it left and right as ``(t/2 + e) / t`` and ``(t/2 - e) / t`` with its own track
        ``t``. The four loads sum to ``M`` and their moments put the centre at (a, e). The axle
        loads are the statics of any body on two axles; the left/right split is the ICD's
        definition: on four springs the statics are indeterminate, and a body with its CG off
        the centre line shares the moment ``M g e`` between the axles by their roll stiffness,
        which equals this split only when each axle's roll stiffness is in proportion to its
        load (docs/vehicle.md).
        """
        axle_loads = self.static_axle_loads(total_mass, cg_from_front)
        loads = []
        for c in range(4):
            t = self.axle_track(CORNER_AXLE[c])
            share = 0.5 + CORNER_SIDE[c] * cg_lateral / t
            loads.append(axle_loads[CORNER_AXLE[c]] * share)
        return loads[0], loads[1], loads[2], loads[3]

    def corner_load_range(self) -> tuple[float, float]:
        """Smallest and largest static corner load [kg] a load inside the prior puts on a
        corner (the total mass, CG from front and lateral at their ranges' ends)."""
        p = self.prior
        axles = (self.front, self.rear)
        return _corner_load_range(
            p.total_mass, p.cg_from_front, p.cg_lateral, self.wheelbase, axles, self.track
        )

    def static_axle_loads(self, total_mass: float, cg_from_front: float) -> tuple[float, float]:
        """Static sprung load of the front and the rear axle [kg]: ``M b / L`` and ``M a / L``."""
        front = total_mass * (self.wheelbase - cg_from_front) / self.wheelbase
        return front, total_mass - front


def _corner_load_range(
    total: tuple[float, float],
    cg_x: tuple[float, float],
    cg_y: tuple[float, float],
    wheelbase: float,
    axles: tuple[AxleProfile, AxleProfile],
    track: float,
) -> tuple[float, float]:
    """Smallest and largest static corner load the prior's ranges allow [kg]."""
    tracks = [axle.track or track for axle in axles]
    shares = []
    for axle in (0, 1):
        for a in cg_x:
            along = (wheelbase - a) / wheelbase if axle == 0 else a / wheelbase
            for e in cg_y:
                for side in (1.0, -1.0):
                    shares.append(along * (0.5 + side * e / tracks[axle]))
    return total[0] * min(shares), total[1] * max(shares)


def _scaled_spring(axle: AxleProfile, factor: float) -> AxleProfile:
    """``axle`` with its spring ``factor`` times as stiff: the rate, and a law's every force
    (the stops are rubber of their own, not scaled)."""
    table = axle.spring_force
    return replace(
        axle,
        spring_stiffness=axle.spring_stiffness * factor,
        spring_force=None if table is None else tuple((s, f * factor) for s, f in table),
    )


def _tolerance(where: str, key: str, value: Any, bound: float) -> float:
    """A 1-sigma fraction in ``[0, bound)``, else a ConfigError naming it."""
    number = _number(where, key, value, lower=0.0, strict=False)
    if number >= bound:
        raise ConfigError(f"{where}{key} {value!r} must be below {bound:g} (a 1-sigma fraction)")
    return number


def _spring_values(where: str, table: Mapping[str, Any]) -> dict[str, Any]:
    """An axle's spring keys: exactly one of the rate and the table, and the stops."""
    given = [key for key in ("spring_stiffness", "spring_force") if key in table]
    if len(given) != 1:
        raise ConfigError(
            f"{where}needs exactly one of 'spring_stiffness' (one rate) and 'spring_force' "
            f"(a force-deflection table), not {' and '.join(given) or 'neither'}"
        )
    values: dict[str, Any] = {}
    if "spring_force" in table:
        values["spring_force"] = _spring_table(where, table["spring_force"])
        from can_mass.vehicles.springs import SpringLaw  # noqa: PLC0415  (numpy, lazily)

        law = SpringLaw(values["spring_force"])
        values["spring_stiffness"] = float(law.stiffness(law.points[0][0]))  # until the prior
    else:
        values["spring_stiffness"] = _number(
            where, "spring_stiffness", table["spring_stiffness"], lower=0.0, strict=True
        )
    for key in ("bump_stop", "rebound_stop"):
        if key in table:
            values[key] = _stop(where, key, table[key])
    if "bump_stop" in values and "rebound_stop" in values:
        bump, rebound = values["bump_stop"][0], values["rebound_stop"][0]
        if not rebound < bump:
            raise ConfigError(
                f"{where}rebound_stop deflection {rebound!r} must be below bump_stop "
                f"deflection {bump!r} m"
            )
    return values


def _spring_table(where: str, value: Any) -> tuple[tuple[float, float], ...]:
    """A ``spring_force`` table: >= 2 ``[deflection m, force N]`` pairs, both increasing."""
    key = "spring_force"
    if not isinstance(value, list | tuple) or len(value) < AxleProfile.MIN_SPRING_POINTS:
        raise ConfigError(
            f"{where}{key} {value!r} must be a list of >= {AxleProfile.MIN_SPRING_POINTS} "
            "[deflection_m, force_N] pairs"
        )
    points: list[tuple[float, float]] = []
    for i, pair in enumerate(value):
        if not isinstance(pair, list | tuple) or len(pair) != 2:
            raise ConfigError(f"{where}{key}[{i}] {pair!r} must be a [deflection_m, force_N] pair")
        s = _number(where, f"{key}[{i}][0]", pair[0], lower=-math.inf, strict=True)
        f = _number(where, f"{key}[{i}][1]", pair[1], lower=-math.inf, strict=True)
        if points and not s > points[-1][0]:
            raise ConfigError(
                f"{where}{key}[{i}] deflection {s!r} m must be above the previous point's "
                f"{points[-1][0]!r} (the table goes from full rebound to full bump)"
            )
        if points and not f > points[-1][1]:
            raise ConfigError(
                f"{where}{key}[{i}] force {f!r} N must be above the previous point's "
                f"{points[-1][1]!r} (a spring's force increases with its deflection)"
            )
        points.append((s, f))
    return tuple(points)


def _stop(where: str, key: str, value: Any) -> tuple[float, float]:
    """A stop ``{deflection = m (>= 0), stiffness = N/m (> 0)}``."""
    if not isinstance(value, Mapping):
        raise ConfigError(
            f"{where}{key} {value!r} must be a table {{deflection = m, stiffness = N/m}}"
        )
    _check_keys(f"{where}{key}: ", value, {"deflection", "stiffness"}, set())
    at = _number(where, f"{key}.deflection", value["deflection"], lower=0.0, strict=False)
    k = _number(where, f"{key}.stiffness", value["stiffness"], lower=0.0, strict=True)
    return at, k


def _nominal_rates(
    wheelbase: float, axles: tuple[AxleProfile, AxleProfile], prior: PriorRanges
) -> tuple[AxleProfile, AxleProfile]:
    """Each table-spring axle with its ``spring_stiffness`` the law's local rate at the static
    deflection of the prior's middle load (middle total mass and CG, on the centre line)."""
    mass = 0.5 * sum(prior.total_mass)
    a = 0.5 * sum(prior.cg_from_front)
    loads = (mass * (wheelbase - a) / wheelbase / 2.0, mass * a / wheelbase / 2.0)
    out = []
    for axle, load in zip(axles, loads, strict=True):
        if axle.spring_force is None:
            out.append(axle)
        else:
            rate = float(axle.spring_law.stiffness_at_load(load)[0])
            out.append(replace(axle, spring_stiffness=rate))
    return out[0], out[1]


def _toml_value(value: Any) -> str:
    if isinstance(value, Mapping):
        return "{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + " }"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, int) and not isinstance(value, bool):
        return str(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(float(value))


def shipped_profiles() -> tuple[str, ...]:
    """Names of the profiles shipped in the package, sorted."""
    folder = resources.files(__package__)
    return tuple(
        sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))
    )


__all__ = [
    "AXLES",
    "CORNER_AXLE",
    "CORNER_NAMES",
    "CORNER_SIDE",
    "DEFAULT_SENSOR_GAIN_TOLERANCE",
    "DEFAULT_SPRING_TOLERANCE",
    "GAIN_RATIO_MASS_SENSITIVITY",
    "AxleProfile",
    "Calibration",
    "PriorRanges",
    "VehicleProfile",
    "shipped_profiles",
]
