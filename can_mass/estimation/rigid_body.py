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

from .base import FloatArray

#: Parameters of the body, in the order of the estimator's parameter vector.
BODY_PARAMETERS = ("total_mass", "cg_from_front", "cg_lateral", "pitch_inertia", "roll_inertia",
                   "product_inertia")  # fmt: skip
#: The damper branches, per axle (left and right pooled).
DAMPER_PARAMETERS = ("front_extension", "front_compression", "rear_extension", "rear_compression")


def corner_jacobian(profile: VehicleProfile) -> FloatArray:
    """``J`` (4, 3): rows ``(1, X_i, Y_i)``, ``X`` behind the front axle, ``Y`` to the left [m]."""
    rows = [(1.0, -x, y) for x, y in profile.corner_positions()]
    return np.array(rows)


def warp_vector(profile: VehicleProfile) -> FloatArray:
    """``w`` (4,) with ``w^T J = 0``: ``(1/t_f, -1/t_f, -1/t_r, 1/t_r)`` scaled to unit norm."""
    tf, tr = profile.axle_track(0), profile.axle_track(1)
    w = np.array([1.0 / tf, -1.0 / tf, -1.0 / tr, 1.0 / tr])
    return np.asarray(w / np.linalg.norm(w))


def stiffness_matrix(profile: VehicleProfile) -> FloatArray:
    """``K`` (4, 4): the spring and anti-roll forces on the body are ``-K x``, ``x = zs - zu``.

    An axle's bar pushes its left corner with ``-k_arb (x_L - x_R)`` and its right with
    ``+k_arb (x_L - x_R)`` (can_mass.vehicles.profile.AxleProfile).
    """
    k = np.diag(profile.corner_values("spring_stiffness"))
    for axle, (left, right) in enumerate(((0, 1), (2, 3))):
        bar = profile.axle(axle).anti_roll_stiffness
        k[left, left] += bar
        k[right, right] += bar
        k[left, right] -= bar
        k[right, left] -= bar
    return np.asarray(k)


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
    "SensitivityModel",
    "body_of_mass_matrix",
    "corner_jacobian",
    "corner_load_jacobian",
    "damper_masks",
    "mass_matrix",
    "mass_matrix_derivatives",
    "stiffness_matrix",
    "warp_vector",
]


def _continuous(
    profile: VehicleProfile, theta: FloatArray, warp_hz: float, warp_zeta: float = 0.7
) -> tuple[FloatArray, FloatArray]:
    """The deflection dynamics ``A_b`` (16, 8, 8) of every damper branch combination, and the
    derivatives ``dA_b / dtheta`` (16, 10, 8, 8) (see :class:`SensitivityModel`)."""
    jac = corner_jacobian(profile)
    w = warp_vector(profile)
    w0 = np.linalg.inv(mass_matrix(theta))
    g = jac @ w0 @ jac.T
    dm = mass_matrix_derivatives(theta)
    dg = np.zeros((10, 4, 4))
    dg[:6] = -np.einsum("ab,jbc,cd,ed->jae", jac @ w0, dm, w0, jac)
    k = stiffness_matrix(profile)
    om = 2.0 * math.pi * warp_hz
    warp = np.outer(w, w)
    axle = np.array(CORNER_AXLE)
    bits = ((np.arange(16)[:, None] >> np.arange(4)[None, :]) & 1).astype(bool)  # 1: extension
    branch = np.where(bits, 2 * axle, 2 * axle + 1)  # (16, 4): index into the dampers
    c = theta[6:][branch]  # (16, 4)
    a = np.zeros((16, 8, 8))
    a[:, :4, 4:] = np.eye(4)
    a[:, 4:, :4] = -g @ k - om * om * warp
    a[:, 4:, 4:] = -g[None] * c[:, None, :] - 2.0 * warp_zeta * om * warp
    da = np.zeros((16, 10, 8, 8))
    da[:, :, 4:, :4] = -(dg @ k)[None]
    da[:, :, 4:, 4:] = -dg[None] * c[:, None, None, :]
    for j in range(4):
        da[:, 6 + j, 4:, 4:] -= g[None] * (branch == j)[:, None, :]
    return a, da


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

    :meth:`advance` runs a block of samples; :meth:`outputs` turns the states into the body
    accelerations ``G F`` and their sensitivities.
    """

    def __init__(
        self, profile: VehicleProfile, theta: FloatArray, sample_time: float, warp_hz: float
    ) -> None:
        self.profile, self.sample_time, self.warp_hz = profile, sample_time, warp_hz
        self.theta = np.asarray(theta, dtype=np.float64).copy()
        a, da = _continuous(profile, self.theta, warp_hz)
        h = 0.5 * sample_time
        n_inv = np.linalg.inv(np.eye(8)[None] - h * a)
        self.phi = n_inv @ (np.eye(8)[None] + h * a)  # (16, 8, 8)
        self.gamma = -h * n_inv[:, :, 4:]  # (16, 8, 4): B = (0, -I)
        self.dphi = h * np.einsum("bac,bjcd->bjad", n_inv, da)  # (16, 10, 8, 8)
        self._weights = 1 << np.arange(4)
        jac = corner_jacobian(profile)
        w0 = np.linalg.inv(mass_matrix(self.theta))
        self.gain = jac @ w0 @ jac.T  # G = J W J^T
        dm = mass_matrix_derivatives(self.theta)
        self.dgain = np.zeros((10, 4, 4))
        self.dgain[:6] = -np.einsum("ab,jbc,cd,ed->jae", jac @ w0, dm, w0, jac)
        self.stiffness = stiffness_matrix(profile)
        self._ext_of = 2 * np.array(CORNER_AXLE)  # each corner's extension branch in theta[6:]
        self.state = np.zeros(8)
        self.u_prev = np.zeros(4)
        self.sens = np.zeros((8, 10))
        self.fresh = True

    def retarget(self, theta: FloatArray) -> SensitivityModel:
        """The same model at another ``theta``, carrying the state and sensitivities on."""
        out = SensitivityModel(self.profile, theta, self.sample_time, self.warp_hz)
        out.state[:] = self.state
        out.u_prev[:] = self.u_prev
        out.sens[:] = self.sens
        out.fresh = self.fresh
        return out

    def restart(self) -> None:
        """From rest at the next sample (the first input held over the step before it)."""
        self.state[:] = 0.0
        self.sens[:] = 0.0
        self.fresh = True

    def advance(self, zu: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Run ``zu`` (n, 4); returns the states (n, 8) and their sensitivities (n, 8, 10)."""
        n = zu.shape[0]
        states = np.empty((n, 8))
        sens_out = np.empty((n, 8, 10))
        s, sens, u_prev = self.state, self.sens, self.u_prev
        if self.fresh:
            u_prev[:] = zu[0]
            self.fresh = False
        phi, gamma, dphi, weights = self.phi, self.gamma, self.dphi, self._weights
        for k in range(n):
            u = zu[k]
            combo = int(weights @ (s[4:] > 0.0))
            new = phi[combo] @ s + gamma[combo] @ (u_prev + u)
            sens = phi[combo] @ sens + (dphi[combo] @ (s + new)).T
            s = new
            u_prev = u
            states[k] = s
            sens_out[k] = sens
        self.state, self.sens = s, sens
        self.u_prev = np.array(u_prev, dtype=np.float64)
        return states, sens_out

    def outputs(self, states: FloatArray, sens: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Body accelerations ``G F`` (n, 4) and their sensitivities (n, 4, 10)."""
        x, v = states[:, :4], states[:, 4:]
        sx, sv = sens[:, :4], sens[:, 4:]
        dampers = self.theta[6:]
        ext = v > 0.0
        c = np.where(ext, dampers[self._ext_of], dampers[self._ext_of + 1])
        force = -x @ self.stiffness.T - c * v  # (n, 4)
        y = force @ self.gain.T
        dforce = -np.einsum("ab,nbj->naj", self.stiffness, sx) - c[:, :, None] * sv
        # A damper branch's own parameter: -v where the corner is in that branch.
        for k in range(4):
            axle, is_ext = divmod(k, 2)
            corners = np.array(CORNER_AXLE) == axle
            inside = (ext if is_ext == 0 else ~ext) & corners[None, :]
            dforce[:, :, 6 + k] -= np.where(inside, v, 0.0)
        dy = np.einsum("ab,nbj->naj", self.gain, dforce)
        dy += np.einsum("jab,nb->naj", self.dgain, force)
        return y, dy
