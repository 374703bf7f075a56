"""The full vehicle: one sprung body (heave, pitch, roll) on four suspensions, exactly stepped.

Axes ISO 8855 (x forward, y left, z up), corners FL FR RL RR, positions from the front axle's
centre (docs/vehicle.md). The body's generalized coordinates are taken at a fixed body point
``O`` above the *reference* load's centre of gravity (the load at the start of the run)::

    q_b = [z, theta, phi]            rigid body (7 DOF with the four wheels)
    q_b = [z, theta, phi_f, phi_r]   frame of finite torsional stiffness (8 DOF)

Small angles: the body point above corner ``c``, at ``(dx_c, dy_c)`` from ``O``, moves by
``z - dx_c theta + dy_c phi`` (pitch positive nose down, roll positive left side up, the
right-hand rule about +y and +x). With the frame, the front corners see ``phi_f`` and the rear
``phi_r``, and a torsional spring ``k_t (phi_f - phi_r)`` joins the halves.

Equations of motion, ``q = [q_b, zu]`` (the four unsprung heights), coordinates from the static
equilibrium of the reference load, so gravity enters only through the load's change::

    M q'' + C(v) q' + K q = B_g zg + B_d zg' + f_grav
    x = D q (suspension deflections),  v = D q' (> 0 extension)

with ``M`` the body's mass matrix about ``O`` (:func:`body_mass_matrix`) and the unsprung masses,
``K`` the springs ``D^T (diag k_s + K_arb) D``, the tyres and the frame's torsion, ``C(v)`` the
piecewise damper ``D^T diag(c(v_c)) D`` (each corner in extension or compression) plus the tyre
damping. The anti-roll bar of an axle adds ``-k_arb (x_L - x_R)`` on its left corner and
``+k_arb (x_L - x_R)`` on its right.

Integration is that of :class:`~can_mass.sim.model.QuarterCarBank`, on 16 branches: each internal
step is taken with the exact discretization of the damper branches (4 corners x 2) that hold at
its start, the road being linear in the step; a corner whose suspension velocity changes sign
within the step gets the crossing correction (the crossing placed by linear interpolation, the
impulse of the other branch after it added through ``M^-1 D^T``). The arithmetic per run is the
same whatever the batch size, so streaming and batch runs agree exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from itertools import product

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm

from can_mass.errors import ConfigError
from can_mass.sim.model import G, check_integration
from can_mass.vehicles import CORNER_AXLE, VehicleProfile

FloatArray = NDArray[np.float64]

#: Bit weights of the four corners' damper branches (1 = extension) in a branch index 0..15.
_BITS = np.array([1, 2, 4, 8], dtype=np.intp)


@dataclass(frozen=True)
class BodyLoad:
    """The sprung body's load: mass, centre of gravity and inertias about it.

    The inertias are the body's second moments as they enter the vertical dynamics
    (small angles, no longitudinal or lateral forces): ``pitch_inertia = Iyy``,
    ``roll_inertia = Ixx``, and ``product_inertia = integral of dx dy dm`` about the CG (0 for
    a body symmetric about either axis; a payload off both axes makes it non-zero).

    Attributes
    ----------
    total_mass : float
        Sprung mass M [kg].
    cg_from_front : float
        ``a``: CG behind the front axle [m].
    cg_lateral : float
        ``e``: CG to the left of the centre line [m].
    pitch_inertia, roll_inertia : float
        Iyy, Ixx about the CG [kg*m^2].
    product_inertia : float
        ``integral dx dy dm`` about the CG [kg*m^2].
    """

    total_mass: float
    cg_from_front: float
    cg_lateral: float
    pitch_inertia: float
    roll_inertia: float
    product_inertia: float = 0.0

    def __post_init__(self) -> None:
        for name in ("total_mass", "pitch_inertia", "roll_inertia"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"body load {name} {value!r} must be > 0")
        for name in ("cg_from_front", "cg_lateral", "product_inertia"):
            if not np.isfinite(getattr(self, name)):
                raise ConfigError(f"body load {name} {getattr(self, name)!r} must be finite")
        if self.product_inertia**2 >= self.pitch_inertia * self.roll_inertia:
            raise ConfigError(
                f"body load product_inertia {self.product_inertia!r} kg*m^2 must be below "
                f"sqrt(Iyy Ixx) = {np.sqrt(self.pitch_inertia * self.roll_inertia):g}"
            )

    @classmethod
    def from_indices(
        cls,
        vehicle: VehicleProfile,
        total_mass: float,
        cg_from_front: float,
        cg_lateral: float,
        pitch_index: float,
        roll_index: float,
    ) -> BodyLoad:
        """The load whose inertias are given as dynamic indices (docs/vehicle.md).

        ``Iyy = pitch_index M a b`` with ``b = L - a``; ``Ixx = roll_index M d_L d_R`` with
        ``d_L = t/2 - e`` and ``d_R = t/2 + e`` the CG's distances to the left and right wheel
        lines, ``t`` the axle-load weighted track :func:`effective_track`. Index 1 makes the
        corners decouple (the body is two masses on the axles, or on the wheel lines).
        """
        a, e, m = float(cg_from_front), float(cg_lateral), float(total_mass)
        wb = vehicle.wheelbase
        if not (np.isfinite(a) and 0.0 < a < wb):
            raise ConfigError(f"cg_from_front {a!r} m must be in (0, {wb:g}) (the wheelbase)")
        half = 0.5 * effective_track(vehicle, a)
        if not (np.isfinite(e) and abs(e) < half):
            raise ConfigError(
                f"cg_lateral {e!r} m must be in (-{half:g}, {half:g}) (half the track)"
            )
        for name, value in (("pitch_index", pitch_index), ("roll_index", roll_index)):
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"{name} {value!r} must be > 0")
        return cls(
            total_mass=m,
            cg_from_front=a,
            cg_lateral=e,
            pitch_inertia=float(pitch_index) * m * a * (wb - a),
            roll_inertia=float(roll_index) * m * (half - e) * (half + e),
        )

    def pitch_index(self, vehicle: VehicleProfile) -> float:
        """``Iyy / (M a b)``."""
        a = self.cg_from_front
        return self.pitch_inertia / (self.total_mass * a * (vehicle.wheelbase - a))

    def roll_index(self, vehicle: VehicleProfile) -> float:
        """``Ixx / (M d_L d_R)``."""
        half = 0.5 * effective_track(vehicle, self.cg_from_front)
        e = self.cg_lateral
        return self.roll_inertia / (self.total_mass * (half - e) * (half + e))

    def with_payload(self, mass: float, x: float, y: float) -> BodyLoad:
        """The load after a point mass ``mass`` [kg] is put at ``(x, y)`` (parallel axes).

        ``x`` behind the front axle and ``y`` to the left [m], as the CG's ``a`` and ``e``; a
        point mass at the CG's height (it adds no height term). A negative mass takes cargo
        off. The second moments about the new CG: the old ones moved by the parallel-axis
        theorem plus the point mass's own.
        """
        m0, m = self.total_mass, float(mass)
        if m == 0.0 and np.isfinite(x) and np.isfinite(y):
            return self  # exactly nothing (the arithmetic below would round a and e)
        if not (np.isfinite(m) and np.isfinite(x) and np.isfinite(y)):
            raise ConfigError(f"payload ({mass!r} kg at {x!r}, {y!r} m) must be finite")
        total = m0 + m
        if not total > 0:
            raise ConfigError(f"payload {m!r} kg leaves a sprung mass {total:g} kg, must be > 0")
        a = (m0 * self.cg_from_front + m * x) / total
        e = (m0 * self.cg_lateral + m * y) / total
        da0, de0 = self.cg_from_front - a, self.cg_lateral - e
        dap, dep = x - a, y - e
        return replace(
            self,
            total_mass=total,
            cg_from_front=a,
            cg_lateral=e,
            pitch_inertia=self.pitch_inertia + m0 * da0**2 + m * dap**2,
            roll_inertia=self.roll_inertia + m0 * de0**2 + m * dep**2,
            product_inertia=self.product_inertia + m0 * da0 * de0 + m * dap * dep,
        )


def effective_track(vehicle: VehicleProfile, cg_from_front: float) -> float:
    """The track at the CG [m]: the axles' tracks weighted by their loads.

    ``(t_f b + t_r a) / L``, ``b = L - a``.
    """
    wb = vehicle.wheelbase
    a = float(cg_from_front)
    return (vehicle.axle_track(0) * (wb - a) + vehicle.axle_track(1) * a) / wb


def axle_weights(vehicle: VehicleProfile, load: BodyLoad) -> tuple[float, float]:
    """The front and rear halves' shares of the load, ``b / L`` and ``a / L``."""
    front = (vehicle.wheelbase - load.cg_from_front) / vehicle.wheelbase
    return front, 1.0 - front


def _body_vector(dx: float, dy: float, roll_share: tuple[float, float] | None) -> FloatArray:
    """d(height)/d(q_b) of a body point at ``(dx, dy)`` from O (ISO x, y).

    ``roll_share`` None: the rigid body, ``[1, -dx, dy]``. With a frame, the roll term is
    shared between ``phi_f`` and ``phi_r``: ``(1, 0)`` for a front corner, ``(0, 1)`` for a
    rear one, the halves' load shares for the mass matrix and gravity.
    """
    if roll_share is None:
        return np.array([1.0, -dx, dy])
    return np.array([1.0, -dx, dy * roll_share[0], dy * roll_share[1]])


def body_mass_matrix(
    vehicle: VehicleProfile, load: BodyLoad, origin: tuple[float, float], frame: bool
) -> FloatArray:
    """The body's mass matrix about O = ``origin`` (ISO x, y from the front axle's centre).

    Rigid: ``M v v^T + [[0, 0, 0], [0, Iyy, -Ixy], [0, -Ixy, Ixx]]`` with ``v = [1, -dx, dy]``
    the CG's offsets from O. With the frame, the roll rows and columns are shared between the
    halves in proportion to their loads (``b / L`` and ``a / L``): ``phi_f = phi_r`` then
    gives the rigid body's kinetic energy exactly.
    """
    dx = -load.cg_from_front - origin[0]
    dy = load.cg_lateral - origin[1]
    v = np.array([1.0, -dx, dy])
    rigid = load.total_mass * np.outer(v, v)
    rigid[1, 1] += load.pitch_inertia
    rigid[2, 2] += load.roll_inertia
    rigid[1, 2] -= load.product_inertia
    rigid[2, 1] -= load.product_inertia
    if not frame:
        return np.asarray(rigid, dtype=np.float64)
    w = axle_weights(vehicle, load)
    out = np.zeros((4, 4))
    out[:2, :2] = rigid[:2, :2]
    for h in (0, 1):
        out[:2, 2 + h] = w[h] * rigid[:2, 2]
        out[2 + h, :2] = w[h] * rigid[2, :2]
        out[2 + h, 2 + h] = w[h] * rigid[2, 2]
    return out


def body_gravity(
    vehicle: VehicleProfile, load: BodyLoad, origin: tuple[float, float], frame: bool
) -> FloatArray:
    """Generalized weight ``-M g v`` of the load on ``q_b`` [N, N*m]."""
    dx = -load.cg_from_front - origin[0]
    dy = load.cg_lateral - origin[1]
    share = axle_weights(vehicle, load) if frame else None
    return -load.total_mass * G * _body_vector(dx, dy, share)


class FullVehicleBank:
    """``R`` full vehicles advanced together by exact switched steps.

    Parameters
    ----------
    vehicle : VehicleProfile
        Geometry, suspensions, tyres and anti-roll bars (per axle).
    loads : sequence of BodyLoad, length R
        Initial load of each run; also its reference (the coordinates are relative to this
        load's static equilibrium, and O sits above its CG).
    h : float
        Internal step [s].
    damper : {"piecewise", "linear"}
        The profile's piecewise dampers, or a linear one of ``linear_damping`` on every corner.
    linear_damping : float
        [N*s/m].
    frame_torsion : float or None
        Torsional stiffness [N*m/rad] between the front and rear halves; None = rigid body.

    Attributes
    ----------
    w : ndarray, shape (R, 2 n + 9)
        Work vector ``[q, q', zg0 (4), zg1 (4), 1]``, ``n = 7`` (rigid) or 8 (frame) DOF.
    """

    def __init__(
        self,
        vehicle: VehicleProfile,
        loads: Sequence[BodyLoad],
        h: float,
        damper: str = "piecewise",
        linear_damping: float = 7000.0,
        frame_torsion: float | None = None,
    ) -> None:
        check_integration(damper, h, linear_damping)
        if frame_torsion is not None and not (np.isfinite(frame_torsion) and frame_torsion > 0):
            raise ConfigError(f"frame_torsion {frame_torsion!r} N*m/rad must be > 0 (None = rigid)")
        if not loads:
            raise ConfigError("FullVehicleBank needs >= 1 load")
        self.vehicle = vehicle
        self.h = float(h)
        self.frame_torsion = frame_torsion
        self.frame = frame_torsion is not None
        self.nb = 4 if self.frame else 3
        self.n = self.nb + 4
        if damper == "linear":
            c = float(linear_damping)
            self.c_ext = np.full(4, c)
            self.c_cmp = np.full(4, c)
        else:
            self.c_ext = np.array(vehicle.corner_values("damper_extension"))
            self.c_cmp = np.array(vehicle.corner_values("damper_compression"))
        self.switching = bool(np.any(self.c_ext != self.c_cmp))
        self.ks = np.array(vehicle.corner_values("spring_stiffness"))
        # A spring law (a table or stops) on any axle: the linear system is taken at each run's
        # local rates about its reference equilibrium and the rest of the law's force is a
        # force held over each step (:meth:`_law_residual`); linear springs skip all of it.
        self.nonlinear = not all(axle.linear_spring for axle in vehicle.corner_axles)
        self.laws = [axle.spring_law for axle in vehicle.corner_axles]
        self.mu = np.array(vehicle.corner_values("unsprung_mass"))
        self.ku = np.array(vehicle.corner_values("tyre_stiffness"))
        self.bu = np.array(vehicle.corner_values("tyre_damping"))
        self.tyre_damped = bool(np.any(self.bu != 0.0))
        self.k_arb = np.array([vehicle.front.anti_roll_stiffness, vehicle.rear.anti_roll_stiffness])
        self.r = len(loads)
        self.loads = list(loads)
        self.ref = list(loads)
        self.origins = [(-ld.cg_from_front, ld.cg_lateral) for ld in loads]
        self.rates = [self.ks] * self.r  # each run's linear spring rates (4,) [N/m]
        if self.nonlinear:
            self._static_deflections()
        self.w = np.zeros((self.r, 2 * self.n + 9))
        self.w[:, -1] = 1.0
        self.v = np.zeros((self.r, 4))
        self._rows = np.arange(self.r)
        self._cache: dict[tuple[int, BodyLoad], dict[str, FloatArray]] = {}
        self._maps: dict[tuple[BodyLoad, ...], dict[str, FloatArray]] = {}
        n2 = 2 * self.n
        self._mats = np.zeros((self.r, 16, n2 + 4, n2 + 9))
        self._impulse = np.zeros((self.r, n2 + 4, 4))
        self._held = np.zeros((self.r, 16, n2 + 4, 4)) if self.nonlinear else self._impulse[:, :0]
        self._out = [self._run_matrices(r, ld) for r, ld in enumerate(loads)]
        self._d_stack = np.stack([out["d"] for out in self._out])  # D per run (R, 4, n)
        for r in range(self.r):
            self._install(r)

    # -- the linear system of one run ---------------------------------------------------
    def _geometry(self, r: int) -> FloatArray:
        """D (4, n): suspension deflection of each corner from q."""
        ox, oy = self.origins[r]
        d = np.zeros((4, self.n))
        for c, (x, y) in enumerate(self.vehicle.corner_positions()):
            share = None if not self.frame else ((1.0, 0.0), (0.0, 1.0))[CORNER_AXLE[c]]
            d[c, : self.nb] = _body_vector(x - ox, y - oy, share)
            d[c, self.nb + c] = -1.0
        return d

    def _run_matrices(self, r: int, load: BodyLoad) -> dict[str, FloatArray]:
        key = (r, load)
        if key in self._cache:
            return self._cache[key]
        n, nb = self.n, self.nb
        d = self._geometry(r)
        mass = np.zeros((n, n))
        mass[:nb, :nb] = body_mass_matrix(self.vehicle, load, self.origins[r], self.frame)
        mass[nb:, nb:] = np.diag(self.mu)
        minv = np.asarray(np.linalg.inv(mass), dtype=np.float64)
        spring = self._spring_matrix(self.rates[r])
        frame = np.zeros((n, n))  # the frame's torsion between the halves' rolls
        if self.frame:
            kt = float(self.frame_torsion)  # type: ignore[arg-type]
            frame[2:4, 2:4] = kt * np.array([[1.0, -1.0], [-1.0, 1.0]])
        stiff = d.T @ spring @ d + frame
        stiff[nb:, nb:] += np.diag(self.ku)
        grav = np.zeros(n)
        grav[:nb] = body_gravity(self.vehicle, load, self.origins[r], self.frame) - body_gravity(
            self.vehicle, self.ref[r], self.origins[r], self.frame
        )
        n2 = 2 * n
        mats = np.zeros((16, n2 + 4, n2 + 9))
        held = np.zeros((16, n2 + 4, 4))
        for branch, ext in enumerate(product((False, True), repeat=4)):
            ext_bits = np.array(ext[::-1])  # product() varies the last fastest: bit 0 = FL
            c = np.where(ext_bits, self.c_ext, self.c_cmp)
            damp = d.T @ np.diag(c) @ d
            damp[nb:, nb:] += np.diag(self.bu)
            step = self._step_matrix(minv, stiff, damp, grav)
            mats[branch, :n2] = step
            mats[branch, n2:] = d @ step[n:n2]  # the suspension velocities after the step
            if self.nonlinear:
                held[branch] = self._held_force_matrix(minv, stiff, damp, d)
        impulse = np.zeros((n2 + 4, 4))
        push = -minv @ d.T  # velocity change per unit damper impulse (force resisting extension)
        impulse[n:n2] = push
        impulse[:n] = push  # scaled by rest/3 for the positions, below
        impulse[n2:] = d @ push
        # the outputs as linear maps (the damper force aside): body accelerations above the
        # wheels, G M_b^-1 (f_grav - D_b^T (S D q + F) - K_frame q), and the wheels'
        gm = d[:, :nb] @ minv[:nb, :nb]
        tyre = np.zeros((4, n))
        tyre[:, nb:] = np.diag(self.ku)
        out = {
            "mats": mats,
            "impulse": impulse,
            "d": d,
            "stiff": stiff,
            "frame": frame,
            "grav": grav[:nb],
            "spring": spring,
            "mass": mass,
            "body_q": -gm @ (d[:, :nb].T @ spring @ d + frame[:nb]),
            "body_f": -gm @ d[:, :nb].T,
            "body_c": gm @ grav[:nb],
            "wheel_q": (spring @ d - tyre) / self.mu[:, None],
            "held": held,
        }
        self._cache[key] = out
        return out

    def _step_matrix(
        self, minv: FloatArray, stiff: FloatArray, damp: FloatArray, grav: FloatArray
    ) -> FloatArray:
        """Exact step (2n, 2n + 9) on ``[q, q', zg0, zg1, 1]``, the road linear in the step."""
        n, n2 = self.n, 2 * self.n
        nb = self.nb
        a = np.zeros((n2, n2))
        a[:n, n:] = np.eye(n)
        a[n:, :n] = -minv @ stiff
        a[n:, n:] = -minv @ damp
        b = np.zeros((n2, 5))  # inputs [zg (4), 1]
        b[n:, :4] = minv[:, nb:] * self.ku[None, :]
        b[n:, 4] = minv @ grav
        bd = np.zeros((n2, 5))
        bd[n:, :4] = minv[:, nb:] * self.bu[None, :]
        size = n2 + 10
        big = np.zeros((size, size))
        big[:n2, :n2] = a
        big[:n2, n2 : n2 + 5] = b
        big[:n2, n2 + 5 :] = bd
        big[n2 : n2 + 5, n2 + 5 :] = np.eye(5)
        e = expm(big * self.h)
        phi, gu, gd = e[:n2, :n2], e[:n2, n2 : n2 + 5], e[:n2, n2 + 5 :] / self.h
        m = np.zeros((n2, n2 + 9))
        m[:, :n2] = phi
        m[:, n2 : n2 + 4] = gu[:, :4] - gd[:, :4]
        m[:, n2 + 4 : n2 + 8] = gd[:, :4]
        m[:, n2 + 8] = gu[:, 4]
        return m

    def _held_force_matrix(
        self, minv: FloatArray, stiff: FloatArray, damp: FloatArray, d: FloatArray
    ) -> FloatArray:
        """(2n + 4, 4): the state and suspension velocities after a step per unit force held
        over it on each corner's suspension (pushing the body up and the wheel down)."""
        n, n2 = self.n, 2 * self.n
        big = np.zeros((n2 + 4, n2 + 4))
        big[:n, n:n2] = np.eye(n)
        big[n:n2, :n] = -minv @ stiff
        big[n:n2, n:n2] = -minv @ damp
        big[n:n2, n2:] = minv @ d.T
        e = expm(big * self.h)[:n2, n2:]
        return np.vstack([e, d @ e[n:n2]])

    def _static_deflections(self) -> None:
        """Each run's reference equilibrium on the spring laws (with gravity, from the springs'
        free lengths): its static deflections ``s0`` (R, 4) [m], the laws' forces there ``f0``
        and local rates, the rates of the run's linear system."""
        self.s0 = np.zeros((self.r, 4))
        self.f0 = np.zeros((self.r, 4))
        for r, load in enumerate(self.ref):
            d = self._geometry(r)
            weight = np.zeros(self.n)
            weight[: self.nb] = body_gravity(self.vehicle, load, self.origins[r], self.frame)
            weight[self.nb :] = -self.mu * G
            q = np.zeros(self.n)
            for _ in range(50):  # Newton on the absolute coordinates (the laws piecewise smooth)
                s = -(d @ q)
                rates = np.array([law.stiffness(s[c]) for c, law in enumerate(self.laws)])
                up = np.array([law.force(s[c]) for c, law in enumerate(self.laws)])
                stiff = self._absolute_stiffness(d, rates)
                arb = stiff - d.T @ np.diag(rates) @ d
                arb[self.nb :, self.nb :] -= np.diag(self.ku)  # the bars and frame alone
                residual = d.T @ up - arb @ q - np.r_[np.zeros(self.nb), self.ku * q[self.nb :]]
                step = np.linalg.solve(stiff, residual + weight)
                q = q + step
                if np.max(np.abs(d @ step)) < 1e-12:
                    break
            self.s0[r] = -(d @ q)
            self.f0[r] = [law.force(self.s0[r, c]) for c, law in enumerate(self.laws)]
            self.rates[r] = np.array(
                [law.stiffness(self.s0[r, c]) for c, law in enumerate(self.laws)]
            )
        self._rates_stack = np.stack(self.rates)
        distinct = list(dict.fromkeys(self.laws))
        self._law_columns = [
            (law, [c for c in range(4) if self.laws[c] == law]) for law in distinct
        ]

    def _spring_matrix(self, rates: FloatArray) -> FloatArray:
        """``diag rates + K_arb`` (4, 4): the springs and the anti-roll bars on the deflections."""
        spring = np.diag(rates)
        for axle in (0, 1):
            left, right = (0, 1) if axle == 0 else (2, 3)
            k = self.k_arb[axle]
            spring[left, left] += k
            spring[right, right] += k
            spring[left, right] -= k
            spring[right, left] -= k
        return np.asarray(spring)

    def _absolute_stiffness(self, d: FloatArray, rates: FloatArray) -> FloatArray:
        """``D^T (diag rates + K_arb) D`` plus the frame and tyres: the tangent stiffness."""
        spring = self._spring_matrix(rates)
        stiff = d.T @ spring @ d
        if self.frame:
            kt = float(self.frame_torsion)  # type: ignore[arg-type]
            stiff[2:4, 2:4] += kt * np.array([[1.0, -1.0], [-1.0, 1.0]])
        stiff[self.nb :, self.nb :] += np.diag(self.ku)
        return np.asarray(stiff)

    def _law_residual(self, x: FloatArray) -> FloatArray:
        """The laws' force beyond the linear system's, ``F(s0 - x) - F(s0) + k0 x`` (..., R, 4)
        [N] at suspension extensions ``x`` (..., R, 4) from the reference equilibrium."""
        out = self._rates_stack * x - self.f0
        for law, cols in self._law_columns:  # one evaluation per distinct law
            out[..., cols] += law.force(self.s0[:, cols] - x[..., cols])
        return np.asarray(out)

    def _install(self, r: int) -> None:
        mats = self._run_matrices(r, self.loads[r])
        self._out[r] = mats
        self._mats[r] = mats["mats"]
        self._impulse[r] = mats["impulse"]
        if self.nonlinear:
            self._held[r] = mats["held"]

    # -- state ---------------------------------------------------------------------------
    def set_initial(self, zg: FloatArray) -> None:
        """Rest at static equilibrium on roads at heights ``zg`` (R, 4) [m] (any warp)."""
        n = self.n
        zg = np.asarray(zg, dtype=np.float64).reshape(self.r, 4)
        for r in range(self.r):
            k = self._out[r]["stiff"]
            force = np.zeros(n)
            force[self.nb :] = self.ku * zg[r]
            force[: self.nb] += self._out[r]["grav"]
            self.w[r, :n] = np.linalg.solve(k, force)
        if self.nonlinear:  # the laws' residual at that rest, to a fixed point
            for _ in range(30):
                x = np.einsum("rcj,rj->rc", self._d_stack, self.w[:, :n])
                push = self._law_residual(x)
                for r in range(self.r):
                    k = self._out[r]["stiff"]
                    force = np.zeros(n)
                    force[self.nb :] = self.ku * zg[r]
                    force += self._out[r]["d"].T @ push[r]
                    force[: self.nb] += self._out[r]["grav"]
                    self.w[r, :n] = np.linalg.solve(k, force)
        self.w[:, n : 2 * n] = 0.0
        self.v[:] = 0.0

    def set_load(self, index: int, load: BodyLoad) -> None:
        """Change run ``index``'s load, conserving the body's generalized momentum ``M_b q_b'``."""
        n, nb = self.n, self.nb
        old = self._out[index]["mass"][:nb, :nb]
        self.loads[index] = load
        self._install(index)
        new = self._out[index]["mass"][:nb, :nb]
        vel = self.w[index, n : n + nb]
        self.w[index, n : n + nb] = np.linalg.solve(new, old @ vel)
        self.v[index] = self._out[index]["d"] @ self.w[index, n : 2 * n]

    # -- the step --------------------------------------------------------------------------
    def step(self, zg0: FloatArray, zg1: FloatArray) -> None:
        """Advance every run by ``h``, the roads going linearly from zg0 to zg1 (R, 4) [m]."""
        n2 = 2 * self.n
        w = self.w
        w[:, n2 : n2 + 4] = zg0
        w[:, n2 + 4 : n2 + 8] = zg1
        ext = self.v > 0.0
        branch = ext @ _BITS
        sel = self._mats[self._rows, branch]
        y1 = np.matmul(sel, w[:, :, None])[:, :, 0]
        if self.nonlinear:  # the laws' residual at the step's start, held over it
            x = np.einsum("rcj,rj->rc", self._d_stack, w[:, : self.n])
            push = self._law_residual(x)
            y1 += np.matmul(self._held[self._rows, branch], push[:, :, None])[:, :, 0]
        v1 = y1[:, n2:]
        crossed = (v1 > 0.0) != ext
        if self.switching and crossed.any():
            v0 = self.v
            theta = np.where(crossed, v0, 0.0) / np.where(crossed, v0 - v1, 1.0)
            rest = (1.0 - theta) * self.h
            dc = np.where(ext, self.c_cmp - self.c_ext, self.c_ext - self.c_cmp)
            impulse = np.where(crossed, dc * v1 * rest * 0.5, 0.0)
            # velocities (and the suspension velocities) change by the impulse, the positions
            # by it building up quadratically over `rest`
            n = self.n
            dvel = np.matmul(self._impulse[:, n:, :], impulse[:, :, None])[:, :, 0]
            dpos = np.matmul(self._impulse[:, :n, :], (impulse * rest / 3.0)[:, :, None])
            y1[:, n:] += dvel
            y1[:, :n] += dpos[:, :, 0]
        w[:, :n2] = y1[:, :n2]
        self.v = y1[:, n2:].copy()

    # -- outputs ---------------------------------------------------------------------------
    def outputs(
        self,
        y: FloatArray,
        zg: FloatArray,
        zg_dot: FloatArray,
        loads: Sequence[BodyLoad] | None = None,
    ) -> dict[str, FloatArray]:
        """True accelerations and forces of states ``y`` (..., R, 2n), elementwise only.

        No BLAS, so the numbers do not depend on the batch shape. ``zg``, ``zg_dot``
        (..., R, 4) [m, m/s]. ``loads`` (R) the loads the states were under (default: the
        current ones).

        Returns
        -------
        dict
            ``body_acc`` (..., R, 4): the body's acceleration above each wheel centre
            [m/s^2]; ``unsprung_acc`` (..., R, 4); ``damping_force`` (..., R, 4) [N];
            ``rel_velocity`` (..., R, 4) [m/s]; all gravity removed.
        """
        n, nb = self.n, self.nb
        maps = self._output_maps(tuple(self.loads if loads is None else loads))
        q, qd = y[..., :n], y[..., n : 2 * n]
        v = _lincomb(maps["d"], qd)
        force = np.where(v > 0.0, self.c_ext, self.c_cmp) * v
        push = force
        if self.nonlinear:  # the laws' residual pushes the body up, as a damper force down
            push = force - self._law_residual(_lincomb(maps["d"], q))
        body = _lincomb(maps["body_q"], q) + _lincomb(maps["body_f"], push) + maps["body_c"]
        wheel = _lincomb(maps["wheel_q"], q) + (push + self.ku * zg) / self.mu
        if self.tyre_damped:
            wheel = wheel + self.bu * (zg_dot - qd[..., nb:]) / self.mu
        return {
            "body_acc": body,
            "unsprung_acc": wheel,
            "damping_force": force,
            "rel_velocity": v,
        }

    def _output_maps(self, loads: tuple[BodyLoad, ...]) -> dict[str, FloatArray]:
        """The runs' output maps stacked (R, ...), for these loads (cached)."""
        if loads not in self._maps:
            mats = [self._run_matrices(r, ld) for r, ld in enumerate(loads)]
            self._maps[loads] = {
                key: np.stack([m[key] for m in mats])
                for key in ("d", "body_q", "body_f", "body_c", "wheel_q")
            }
        return self._maps[loads]

    def energy(self, y: FloatArray, zg: FloatArray) -> FloatArray:
        """Mechanical energy [J] (R,) of states ``y`` (R, 2n) over roads ``zg`` (R, 4).

        Kinetic plus the springs', bars', tyres' and frame's, relative to the reference
        equilibrium (meaningful while every run carries its reference load).
        """
        n, nb = self.n, self.nb
        out = np.empty(self.r)
        for r in range(self.r):
            m = self._out[r]
            q, qd = y[r, :n], y[r, n : 2 * n]
            x = m["d"] @ q
            tyre = q[nb:] - zg[r]
            out[r] = (
                0.5 * qd @ m["mass"] @ qd
                + 0.5 * x @ m["spring"] @ x
                + 0.5 * tyre @ (self.ku * tyre)
                + 0.5 * q @ m["frame"] @ q
            )
        return out


def _lincomb(coef: FloatArray, x: FloatArray) -> FloatArray:
    """``out[..., r, i] = sum_j coef[r, i, j] x[..., r, j]``, elementwise in a fixed order.

    No BLAS: each element is the same sum in the same order whatever the leading shape.
    """
    out = coef[:, :, 0] * x[..., 0:1]
    for j in range(1, coef.shape[2]):
        out = out + coef[:, :, j] * x[..., j : j + 1]
    return np.asarray(out)


__all__ = [
    "BodyLoad",
    "FullVehicleBank",
    "axle_weights",
    "body_gravity",
    "body_mass_matrix",
    "effective_track",
]
