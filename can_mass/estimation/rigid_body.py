"""The rigid sprung body of a two-axle vehicle, as the vehicle estimator sees it.

Axes (ISO 8855, docs/vehicle.md): x forward, y left, z up; corners FL FR RL RR. The body's
generalized coordinates are taken at the **front axle's centre** (a point whose position does not
depend on the load): heave ``h``, pitch ``theta`` and roll ``phi``, such that the body point above
corner ``i`` moves by

    z_i = h + X_i theta + Y_i phi,   X_i = distance behind the front axle, Y_i = to the left,

i.e. ``z = J q`` with the fixed ``J`` (4, 3) of :func:`corner_jacobian`. A body of mass
``M`` with its centre of gravity ``a`` behind the front axle and ``e`` to the left, pitch and
roll inertias ``Iyy`` and ``Ixx`` about it (and a product ``Ixy``) has, about that point, the
mass matrix

    M0 = M u u^T + [[0, 0, 0], [0, Iyy, Ixy], [0, Ixy, Ixx]],   u = (1, a, e),

and the vertical suspension forces ``F`` (4,) on it give ``M0 q'' = J^T F``. So the four body
accelerations are

    zs'' = J W J^T F,   W = M0^-1,

linear in ``W`` for known forces, and the forces are linear in the damper branches: that is the
structure the estimator (:mod:`.vehicle`) exploits. ``J`` has a one-dimensional left null space,
the warp vector ``w`` of :func:`warp_vector`: ``w^T zs'' = 0`` for any rigid body, whatever its
load; what is left of it is sensor noise, frame twist or a sensor that is wrong.
"""

from __future__ import annotations

import math

import numpy as np

from can_mass.vehicles import VehicleProfile
from can_mass.vehicles.profile import CORNER_AXLE, CORNER_SIDE
from can_mass.vehicles.springs import GRAVITY, SpringLaw

from .base import BoolArray, FloatArray

#: Parameters of the body, in the order of the estimator's parameter vector.
BODY_PARAMETERS = ("total_mass", "cg_from_front", "cg_lateral", "pitch_inertia", "roll_inertia",
                   "product_inertia")  # fmt: skip
#: The damper branches, per axle (left and right pooled).
DAMPER_PARAMETERS = ("front_extension", "front_compression", "rear_extension", "rear_compression")
#: Parameters of a rigid body: six of the body, four damper branches; a fit of a frame that
#: twists has an eleventh, ``ln k_t`` (k_t in N*m/rad), and the model takes it from len(theta).
RIGID_THETA = 10


def twists(profile: VehicleProfile) -> bool:
    """Does the profile's frame twist (``[prior] frame_torsion`` given)?"""
    return profile.prior.frame_torsion is not None


def frame_twist(
    profile: VehicleProfile, theta: FloatArray
) -> tuple[FloatArray, FloatArray, float, FloatArray]:
    """The twist mode of a frame: ``j`` (4,), ``dj / dtheta`` (n, 4), ``I_w``, ``dI_w / dtheta``.

    The frame's front and rear halves roll by ``phi_f`` and ``phi_r`` about the line through
    the centre of gravity (``y = e``), and its load, inertias included, is shared between them
    in proportion to the axle loads (``w_f = (L - a) / L``, ``w_r = a / L``): the simulator's
    frame (can_mass.sim.body). With the rigid roll ``phi = w_f phi_f + w_r phi_r`` and the twist
    ``tau = phi_f - phi_r`` the kinetic energy separates: ``tau`` has the inertia
    ``I_w = Ixx w_f w_r`` and no coupling to heave, pitch or roll. The corners move by
    ``z = J q + j tau``, ``j = (Y - e) (w_r, w_r, -w_f, -w_f)`` (``Y`` to the left), and
    ``w^T j = 1 / |w|`` for the warp vector ``w``: the twist is what a rigid body's warp check
    sees. (Twisting about the centre line instead, the twist couples to the roll wherever
    ``e`` is not 0; fitted to the simulator's frame that left -1 to +4 % in total mass on two
    drives, so the axis is where the simulator has it.)
    """
    n = len(theta)
    length = profile.wheelbase
    a, e, ixx = float(theta[1]), float(theta[2]), float(theta[4])
    wf, wr = (length - a) / length, a / length
    pattern = np.array([wr, wr, -wf, -wf])
    arms = np.array([y for _, y in profile.corner_positions()]) - e
    j = arms * pattern
    dj = np.zeros((n, 4))
    dj[1] = arms / length
    dj[2] = -pattern
    share = wf * wr
    iw = ixx * share
    diw = np.zeros(n)
    diw[1] = ixx * (length - 2.0 * a) / length**2
    diw[4] = share
    return j, dj, iw, diw


def corner_jacobian(profile: VehicleProfile) -> FloatArray:
    """``J`` (4, 3): rows ``(1, X_i, Y_i)``, ``X`` behind the front axle, ``Y`` to the left [m]."""
    rows = [(1.0, -x, y) for x, y in profile.corner_positions()]
    return np.array(rows)


def warp_vector(profile: VehicleProfile) -> FloatArray:
    """``w`` (4,) with ``w^T J = 0``: ``(1/t_f, -1/t_f, -1/t_r, 1/t_r)`` scaled to unit norm."""
    tf, tr = profile.axle_track(0), profile.axle_track(1)
    w = np.array([1.0 / tf, -1.0 / tf, -1.0 / tr, 1.0 / tr])
    return np.asarray(w / np.linalg.norm(w))


def stiffness_matrix(
    profile: VehicleProfile, theta: FloatArray | None = None, rates: FloatArray | None = None
) -> FloatArray:
    """``K`` (4, 4): the spring and anti-roll forces on the body are ``-K x``, ``x = zs - zu``.

    An axle's bar pushes its left corner with ``-k_arb (x_L - x_R)`` and its right with
    ``+k_arb (x_L - x_R)`` (can_mass.vehicles.profile.AxleProfile). A spring law (a table or
    stops) gives each corner its local rate at the static deflection of the corner load that
    ``theta`` (the body's ``M, a, e``) puts on it (:func:`spring_rates`); one rate is that rate.
    ``rates`` (4,): the springs' rates as given (:func:`spring_rates` already evaluated).
    """
    k = np.diag(spring_rates(profile, theta)[0] if rates is None else rates)
    for axle, (left, right) in enumerate(((0, 1), (2, 3))):
        bar = profile.axle(axle).anti_roll_stiffness
        k[left, left] += bar
        k[right, right] += bar
        k[left, right] -= bar
        k[right, left] -= bar
    return np.asarray(k)


def spring_rates(
    profile: VehicleProfile,
    theta: FloatArray | None = None,
    history: tuple[FloatArray, FloatArray] | None = None,
    stops: bool = False,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Each corner's spring rate (4,) [N/m] and its derivatives (4, 10) by ``theta``.

    The one place the estimator's springs come from. With linear springs (one rate, no stops)
    it is ``spring_stiffness``, derivatives 0. With a spring law, the static equilibrium
    ``m_c g = F(s_c)`` of the corner loads ``m_c`` that ``theta``'s ``(M, a, e)`` put on the
    corners (:func:`corner_load_jacobian`) sets each static deflection ``s_c``: a heavier
    corner sits deeper and, on a progressive spring, stiffer. That dependence is in the
    derivatives, so the load's own information in the rate is used.

    ``history``: the model's recent suspension extensions ``x`` (n, 4) [m] and the rates (4,)
    it ran with. Driving, a suspension does not work about its static deflection: the
    piecewise damper's mean force jacks the body up (``mean F_d = -k x_mean``, some 3 cm on
    the hmmwv at 8 m/s) and the law's curvature moves it again. The rate is then the law's
    rate averaged over the deflections the model went through, ``E k(s_c - d - xi)`` (the
    statistical linearization of the law, by Stein's lemma for Gaussian motion), ``xi`` the
    model's fluctuations about its mean and ``d`` the mean shift with which the law's mean
    force equals the one the model's springs carried (docs/ml_design.md, "Spring laws"). The
    stops are in that average where ``stops`` (``SensitivityModel.STOPS = "model"``, the
    default), else left out (``"gate"``: their travel is not learnt from,
    :meth:`SensitivityModel.on_stops`; ``"ignore"``).

    The third array (4,) is each corner's deflection [m] on the law's axis at the model's zero
    extension (``s = centre - x``); NaN for linear springs.
    """
    rates = np.array(profile.corner_values("spring_stiffness"))
    slopes = np.zeros((4, 10))
    centre = np.full(4, np.nan)
    if theta is None or all(axle.linear_spring for axle in profile.corner_axles):
        return rates, slopes, centre
    loads, jac = corner_load_jacobian(profile, float(theta[0]), float(theta[1]), float(theta[2]))
    for c, axle in enumerate(profile.corner_axles):
        if axle.linear_spring:
            continue
        law = axle.spring_law
        k, dk = law.stiffness_at_load(loads[c])
        centre[c] = float(law.static_deflection(loads[c] * GRAVITY))
        if history is not None and len(history[0]):
            static = centre[c]
            law = law if stops else law.without_stops()
            x = history[0][:, c]
            shift = _mean_shift(law, static, x - x.mean(), -float(history[1][c]) * x.mean())
            s = static - shift - (x - x.mean())
            centre[c] = static - shift + x.mean()
            # d E k / d s by a central difference: the stops' steps, smoothed by the motion,
            # are part of it
            step = 2e-3
            rise = np.mean(law.stiffness(s + step)) - np.mean(law.stiffness(s - step))
            dk = rise / (2.0 * step) * law.sag_rate(loads[c])
            k = np.asarray(np.mean(law.stiffness(s)))
        rates[c] = float(k)
        slopes[c, :3] = float(dk) * jac[c]
    return rates, slopes, centre


def _mean_shift(law: SpringLaw, static: float, xi: FloatArray, mean_force: float) -> float:
    """The mean compression ``d`` [m] from ``static`` at which the law's mean force over the
    fluctuations ``xi`` (extensions about the mean, m) is ``mean_force`` [N] above the static
    one: ``mean F(static - d - xi) = F(static) + mean_force``."""
    target = float(law.force(static)) + mean_force
    lo, hi = -0.5, 0.5  # m: F decreases in d
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if float(np.mean(law.force(static - mid - xi))) > target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def damper_masks(profile: VehicleProfile) -> FloatArray:
    """(2, 4): which corners belong to the front (row 0) and rear (row 1) axle."""
    del profile  # the corner order is fixed
    return np.array([[1.0 if CORNER_AXLE[c] == axle else 0.0 for c in range(4)] for axle in (0, 1)])


def mass_matrix(theta: FloatArray) -> FloatArray:
    """``M0`` (3, 3) about the front axle's centre from the first six parameters."""
    m, a, e, iyy, ixx, ixy = (float(v) for v in theta[:6])
    u = np.array([1.0, a, e])
    m0 = m * np.outer(u, u)
    m0[1, 1] += iyy
    m0[2, 2] += ixx
    m0[1, 2] += ixy
    m0[2, 1] += ixy
    return np.asarray(m0)


def mass_matrix_derivatives(theta: FloatArray) -> FloatArray:
    """``d M0 / d theta_j`` (6, 3, 3) for the six body parameters."""
    m, a, e = (float(v) for v in theta[:3])
    u = np.array([1.0, a, e])
    e2, e3 = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    out = np.empty((6, 3, 3))
    out[0] = np.outer(u, u)
    out[1] = m * (np.outer(e2, u) + np.outer(u, e2))
    out[2] = m * (np.outer(e3, u) + np.outer(u, e3))
    out[3] = np.outer(e2, e2)
    out[4] = np.outer(e3, e3)
    out[5] = np.outer(e2, e3) + np.outer(e3, e2)
    return out


def body_of_mass_matrix(m0: FloatArray) -> FloatArray:
    """The six body parameters of a (symmetric) ``M0``: the inverse of :func:`mass_matrix`."""
    m = m0[0, 0]
    a, e = m0[0, 1] / m, m0[0, 2] / m
    return np.array([m, a, e, m0[1, 1] - m * a * a, m0[2, 2] - m * e * e, m0[1, 2] - m * a * e])


def corner_load_jacobian(
    profile: VehicleProfile, mass: float, a: float, e: float
) -> tuple[FloatArray, FloatArray]:
    """Static corner loads (4,) [kg] and their derivatives (4, 3) by ``(M, a, e)``.

    The loads are :meth:`VehicleProfile.static_corner_loads`; the derivatives give their 1-sigma
    by the delta method.
    """
    length = profile.wheelbase
    loads = np.array(profile.static_corner_loads(mass, a, e))
    jac = np.empty((4, 3))
    for c in range(4):
        t = profile.axle_track(CORNER_AXLE[c])
        along = (length - a) / length if CORNER_AXLE[c] == 0 else a / length
        dalong = -1.0 / length if CORNER_AXLE[c] == 0 else 1.0 / length
        share = 0.5 + CORNER_SIDE[c] * e / t
        jac[c] = (along * share, mass * dalong * share, mass * along * CORNER_SIDE[c] / t)
    return loads, jac


__all__ = [
    "BODY_PARAMETERS",
    "DAMPER_PARAMETERS",
    "RIGID_THETA",
    "SensitivityModel",
    "body_of_mass_matrix",
    "corner_jacobian",
    "corner_load_jacobian",
    "damper_masks",
    "frame_twist",
    "mass_matrix",
    "mass_matrix_derivatives",
    "spring_rates",
    "stiffness_matrix",
    "twists",
    "warp_vector",
]


def _continuous(
    profile: VehicleProfile,
    theta: FloatArray,
    warp_hz: float,
    springs: tuple[FloatArray, FloatArray],
    warp_zeta: float = 0.7,
) -> tuple[FloatArray, FloatArray, dict[str, FloatArray]]:
    """The deflection dynamics ``A_b`` (16, S, S) of every damper branch combination, the
    derivatives ``dA_b / dtheta`` (16, n, S, S) and the output maps (see
    :class:`SensitivityModel`; ``S`` 8, or 10 with a frame's twist; ``n`` the parameters);
    ``springs`` the rates and their derivatives (4,), (4, n) (:func:`spring_rates`)."""
    n = len(theta)
    frame = n > RIGID_THETA
    size = 10 if frame else 8
    jac = corner_jacobian(profile)
    w = warp_vector(profile)
    w0 = np.linalg.inv(mass_matrix(theta))
    g = jac @ w0 @ jac.T
    dm = mass_matrix_derivatives(theta)
    dg = np.zeros((n, 4, 4))
    dg[:6] = -np.einsum("ab,jbc,cd,ed->jae", jac @ w0, dm, w0, jac)
    rates, dk = springs
    k = stiffness_matrix(profile, theta, rates)  # dk (4, n): K's derivative is diagonal
    # The twist (a frame): z'' = G F + j tau'', I_w tau'' = j^T F - k_t tau, so the corners
    # see H = G + j j^T / I_w and the frame's spring through g_t = j / I_w.
    twist = np.zeros(4)
    dtwist = np.zeros((n, 4))
    kt, dkt = 0.0, np.zeros(n)
    iw, diw = 1.0, np.zeros(n)
    if frame:
        j, dj, iw, diw = frame_twist(profile, theta)
        twist = j / iw
        dtwist = dj / iw - np.outer(diw, j) / iw**2
        kt = math.exp(float(theta[RIGID_THETA]))
        dkt[RIGID_THETA] = kt
        g = g + np.outer(j, twist)
        dg = dg + np.einsum("ja,b->jab", dj, twist) + np.einsum("a,jb->jab", j, dtwist)
    om = 2.0 * math.pi * warp_hz
    warp = np.outer(w, w)
    axle = np.array(CORNER_AXLE)
    bits = ((np.arange(16)[:, None] >> np.arange(4)[None, :]) & 1).astype(bool)  # 1: extension
    branch = np.where(bits, 2 * axle, 2 * axle + 1)  # (16, 4): index into the dampers
    c = theta[6:RIGID_THETA][branch]  # (16, 4)
    a = np.zeros((16, size, size))
    a[:, :4, 4:8] = np.eye(4)
    a[:, 4:8, :4] = -g @ k - om * om * warp
    a[:, 4:8, 4:8] = -g[None] * c[:, None, :] - 2.0 * warp_zeta * om * warp
    da = np.zeros((16, n, size, size))
    da[:, :, 4:8, :4] = -(dg @ k)[None]
    if np.any(dk):  # a spring law: the rates follow the corner loads
        da[:, :, 4:8, :4] -= (g[None] * dk.T[:, None, :])[None]
    da[:, :, 4:8, 4:8] = -dg[None] * c[:, None, None, :]
    for b in range(4):
        da[:, 6 + b, 4:8, 4:8] -= g[None] * (branch == b)[:, None, :]
    # the frame's spring as the corners see it, k_t j / I_w, and its derivatives (n, 4)
    frame_gain, dframe_gain = twist * kt, dtwist * kt + np.outer(dkt, twist)
    if frame:
        _add_twist(a, da, (twist, dtwist, kt, dkt, iw, diw), dframe_gain, k, dk, c, branch, w,
                   (om, warp_zeta, float(w @ j)))  # fmt: skip
    maps = {"gain": g, "dgain": dg, "twist": frame_gain, "dtwist": dframe_gain}
    return a, da, maps


def _add_twist(
    a: FloatArray,
    da: FloatArray,
    mode: tuple[FloatArray, FloatArray, float, FloatArray, float, FloatArray],
    dframe_gain: FloatArray,
    k: FloatArray,
    dk: FloatArray,
    c: FloatArray,
    branch: FloatArray,
    w: FloatArray,
    leak: tuple[float, float, float],
) -> None:
    """The frame's rows and columns of ``A_b`` and ``dA_b`` (:func:`_continuous`, in place):
    ``mode`` is ``(j / I_w, its derivatives, k_t, dk_t, I_w, dI_w)``, ``dframe_gain`` the
    derivatives (n, 4) of ``k_t j / I_w``, ``leak`` the warp leak's ``(omega, zeta)`` and
    ``beta = w^T j``."""
    twist, dtwist, kt, dkt, iw, diw = mode
    om, warp_zeta, beta = leak
    # The leak holds the road's twist only, ``w^T x - beta tau`` (beta a constant): leaking
    # the frame's share of the warp too cost 0.2-0.3 points of total mass (measured on a
    # twisting truck, noise-free).
    a[:, 4:8, 8] = -twist * kt + om * om * beta * w
    a[:, 4:8, 9] = 2.0 * warp_zeta * om * beta * w
    a[:, 8, 9] = 1.0
    a[:, 9, :4] = -twist @ k
    a[:, 9, 4:8] = -twist[None] * c
    a[:, 9, 8] = -kt / iw
    da[:, :, 4:8, 8] = -dframe_gain[None]
    da[:, :, 9, :4] = -(dtwist @ k)[None]
    if np.any(dk):
        da[:, :, 9, :4] -= (twist[None, :] * dk.T)[None]
    da[:, :, 9, 4:8] = -dtwist[None] * c[:, None, :]
    for b in range(4):
        da[:, 6 + b, 9, 4:8] -= twist[None] * (branch == b)
    da[:, :, 9, 8] = -(dkt / iw - kt * diw / iw**2)[None]


def _padded(slopes: FloatArray, n: int) -> FloatArray:
    """:func:`spring_rates`' derivatives (4, 10) with zero columns to ``n`` parameters."""
    out = np.zeros((slopes.shape[0], n))
    out[:, : slopes.shape[1]] = slopes
    return out


class SensitivityModel:
    """The suspension deflections of a body ``theta`` driven by the measured unsprung
    accelerations, with their sensitivities to ``theta``.

    State ``s = (x, v)`` (8,): the four deflections ``zs - zu`` and their rates. With
    ``G = J W J^T``, ``F = -K x - C_b v`` (``C_b`` the branch of each corner's damper):

        x' = v,   v' = G F - zu'' - w (2 zeta omega w^T v + omega^2 w^T x).

    ``G`` has no warp component (``w^T G = 0``): the warp deflection is the road's twist, held by
    no spring, a double integral of ``w^T zu''``; the last term is a weak leak (``warp_hz``) that
    keeps it from drifting. A step is the trapezoidal rule (bilinear), in the branch of each
    damper at the step's start: ``N s' = P s + h B (u + u')`` with ``N = I - h A_b``,
    ``P = I + h A_b``, ``h = Ts / 2``; the body's modes (1-2 Hz) are 100 times below the sample
    rate, where its frequency error is 1e-4. The sensitivities ``sigma = ds / dtheta`` (8, 10)
    follow exactly: ``N sigma' = P sigma + h dA_b (s + s')``.

    **A frame that twists** (``[prior] frame_torsion``, :func:`frame_twist`): two more states,
    the twist ``tau`` and its rate, ``s = (x, v, tau, tau')`` (10,), and an eleventh parameter
    ``ln k_t``. The corners move by ``J q + j tau``, so with ``H = G + j j^T / I_w``:

        v' = H F - (k_t / I_w) j tau - zu'' - (the leak),   I_w tau'' = j^T F - k_t tau.

    The road's twist now loads the frame through the springs' warp deflection, and the
    frame's twist takes part of it; a stiff frame (``k_t`` at the prior's high end) is the
    rigid body but for a fast, weakly excited twist mode.

    :meth:`advance` runs a block of samples; :meth:`outputs` turns the states into the body
    accelerations (``G F``; ``H F - (k_t / I_w) j tau`` with a frame) and their sensitivities.
    """

    #: Deflection history kept for a spring law's rate (:func:`spring_rates`): every 5th
    #: sample of the last 20 s at 5 ms.
    HISTORY_EVERY, HISTORY_LEN = 5, 800
    #: A spring law's stops: ``"model"`` (the rate averages them in with the rest of the law),
    #: ``"gate"`` (the samples the model puts on a stop, and the next ``STOP_HOLD_S``, are not
    #: learnt from: :meth:`on_stops`; the rate leaves the stops out) or ``"ignore"`` (the rate
    #: leaves them out, every sample learnt). "model" is what the numbers chose
    #: (docs/ml_design.md, "Spring laws"); the others stay for ``python -m tools.spring_mc
    #: --stops``.
    STOPS = "model"
    STOP_HOLD_S = 0.25

    def __init__(
        self,
        profile: VehicleProfile,
        theta: FloatArray,
        sample_time: float,
        warp_hz: float,
        history: tuple[FloatArray, FloatArray] | None = None,
    ) -> None:
        self.profile, self.sample_time, self.warp_hz = profile, sample_time, warp_hz
        self.theta = np.asarray(theta, dtype=np.float64).copy()
        self.rates, self.stiffness_slopes, self.centre = spring_rates(
            profile, self.theta, history, stops=self.STOPS == "model"
        )
        self._law = not all(axle.linear_spring for axle in profile.corner_axles)
        self._stops = [
            (axle.spring_law.bump_stop, axle.spring_law.rebound_stop)
            for axle in profile.corner_axles
        ]
        self._gating = (
            self._law
            and self.STOPS == "gate"
            and any(b is not None or r is not None for b, r in self._stops)
        )
        self._hold = 0  # samples still not learnt after the model was on a stop
        self._warp = warp_vector(profile)
        self.history = np.zeros((0, 4)) if history is None else history[0]
        self.count = len(self.theta)  # 10, or 11 with a frame's twist
        self.stiffness_slopes = _padded(self.stiffness_slopes, self.count)
        springs = (self.rates, self.stiffness_slopes)
        a, da, maps = _continuous(profile, self.theta, warp_hz, springs)
        size = a.shape[1]
        h = 0.5 * sample_time
        n_inv = np.linalg.inv(np.eye(size)[None] - h * a)
        self.phi = n_inv @ (np.eye(size)[None] + h * a)  # (16, S, S)
        self.gamma = -h * n_inv[:, :, 4:8]  # (16, S, 4): B = (0, -I, 0)
        self.dphi = h * np.einsum("bac,bjcd->bjad", n_inv, da)  # (16, n, S, S)
        self._weights = 1 << np.arange(4)
        self.gain, self.dgain = maps["gain"], maps["dgain"]  # H = J W J^T (+ j j^T / I_w)
        self.frame_gain, self.dframe_gain = maps["twist"], maps["dtwist"]  # k_t j / I_w
        self.stiffness = stiffness_matrix(profile, self.theta, self.rates)
        self._ext_of = 2 * np.array(CORNER_AXLE)  # each corner's extension branch in theta[6:]
        self.state = np.zeros(size)
        self.u_prev = np.zeros(4)
        self.sens = np.zeros((size, self.count))
        self.fresh = True

    def retarget(self, theta: FloatArray) -> SensitivityModel:
        """The same model at another ``theta``, carrying the state and sensitivities on."""
        history = (self.history, self.rates) if self._law else None
        out = SensitivityModel(self.profile, theta, self.sample_time, self.warp_hz, history)
        out.state[:] = self.state
        out.u_prev[:] = self.u_prev
        out.sens[:] = self.sens
        out.fresh = self.fresh
        out._hold = self._hold
        return out

    def restart(self) -> None:
        """From rest at the next sample (the first input held over the step before it)."""
        self.state[:] = 0.0
        self.sens[:] = 0.0
        self.fresh = True

    def advance(self, zu: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Run ``zu`` (n, 4); returns the states (n, S) and their sensitivities (n, S, p)."""
        n = zu.shape[0]
        states = np.empty((n, self.state.shape[0]))
        sens_out = np.empty((n, *self.sens.shape))
        s, sens, u_prev = self.state, self.sens, self.u_prev
        if self.fresh:
            u_prev[:] = zu[0]
            self.fresh = False
        phi, gamma, dphi, weights = self.phi, self.gamma, self.dphi, self._weights
        for k in range(n):
            u = zu[k]
            combo = int(weights @ (s[4:8] > 0.0))
            new = phi[combo] @ s + gamma[combo] @ (u_prev + u)
            sens = phi[combo] @ sens + (dphi[combo] @ (s + new)).T
            s = new
            u_prev = u
            states[k] = s
            sens_out[k] = sens
        self.state, self.sens = s, sens
        self.u_prev = np.array(u_prev, dtype=np.float64)
        if self._law:
            recent = self._body_deflection(states[:: self.HISTORY_EVERY])
            kept = np.concatenate((self.history, recent))
            self.history = kept[-self.HISTORY_LEN :]
        return states, sens_out

    def _body_deflection(self, states: FloatArray) -> FloatArray:
        """The deflections (n, 4) of states (n, 8) without their warp: the body's heave, pitch
        and roll, which the model follows; its warp is a leaky double integral of the road's
        twist (no spring holds it), tens of cm off at low speed, and would be taken for
        travel onto a stop."""
        x = states[:, :4]
        return np.asarray(x - np.outer(x @ self._warp, self._warp))

    def on_stops(self, states: FloatArray) -> BoolArray:
        """Which samples of ``states`` (n, 8) not to learn from (``STOPS = "gate"``): where the
        model puts a corner on a bump or rebound stop, and the ``STOP_HOLD_S`` after (the body
        still rings with the stop's impulse, which the model's linear rate does not have)."""
        n = states.shape[0]
        if not self._gating:
            return np.zeros(n, dtype=bool)
        s = self.centre[None, :] - self._body_deflection(states)
        touch = np.zeros(n, dtype=bool)
        for c, (bump, rebound) in enumerate(self._stops):
            if bump is not None:
                touch |= s[:, c] > bump[0]
            if rebound is not None:
                touch |= s[:, c] < rebound[0]
        hold = round(self.STOP_HOLD_S / self.sample_time)
        last = np.maximum.accumulate(np.where(touch, np.arange(n), -(10**9)))
        out = (np.arange(n) - last <= hold) | (np.arange(n) < self._hold)
        if last[-1] >= 0:
            self._hold = max(hold - (n - 1 - int(last[-1])), 0)
        else:
            self._hold = max(self._hold - n, 0)
        return np.asarray(out)

    def outputs(self, states: FloatArray, sens: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Body accelerations ``H F - k_t tau j / I_w`` (n, 4) and their sensitivities
        (n, 4, p)."""
        x, v = states[:, :4], states[:, 4:8]
        sx, sv = sens[:, :4], sens[:, 4:8]
        dampers = self.theta[6:RIGID_THETA]
        ext = v > 0.0
        c = np.where(ext, dampers[self._ext_of], dampers[self._ext_of + 1])
        force = -x @ self.stiffness.T - c * v  # (n, 4)
        y = force @ self.gain.T
        dforce = -np.einsum("ab,nbj->naj", self.stiffness, sx) - c[:, :, None] * sv
        if self._law:  # the rates' own dependence on theta: d(-k_c x_c) = -x_c dk_c
            dforce -= x[:, :, None] * self.stiffness_slopes[None]
        # A damper branch's own parameter: -v where the corner is in that branch.
        for k in range(4):
            axle, is_ext = divmod(k, 2)
            corners = np.array(CORNER_AXLE) == axle
            inside = (ext if is_ext == 0 else ~ext) & corners[None, :]
            dforce[:, :, 6 + k] -= np.where(inside, v, 0.0)
        dy = np.einsum("ab,nbj->naj", self.gain, dforce)
        dy += np.einsum("jab,nb->naj", self.dgain, force)
        if self.count > RIGID_THETA:  # the frame's spring on the twist
            tau = states[:, 8]
            y -= np.outer(tau, self.frame_gain)
            dy -= tau[:, None, None] * self.dframe_gain.T[None]
            dy -= np.einsum("a,nj->naj", self.frame_gain, sens[:, 8])
        return y, dy
