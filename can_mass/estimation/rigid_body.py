"""The rigid sprung body of a two-axle vehicle, as the vehicle estimator sees it.

Axes (ISO 8855, docs/vehicle.md): x forward, y left, z up; corners FL FR RL RR. The body's
generalized coordinates are taken at the **front axle's centre** (a point whose position does not
depend on the load): heave ``h``, pitch ``theta`` and roll ``phi``, such that the body point above
corner ``i`` moves by

    z_i = h + X_i theta + Y_i phi,   X_i = distance behind the front axle, Y_i = to the left,

i.e. ``z = J q`` with the fixed ``J`` (4, 3) of :func:`corner_jacobian`. A body of mass ``M`` with its
centre of gravity ``a`` behind the front axle and ``e`` to the left, pitch and roll inertias
``Iyy`` and ``Ixx`` about it (and a product ``Ixy``) has, about that point, the mass matrix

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
    return m0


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
    """The six body parameters back from a (symmetric) ``M0``: the inverse of :func:`mass_matrix`."""
    m = m0[0, 0]
    a, e = m0[0, 1] / m, m0[0, 2] / m
    return np.array(
        [m, a, e, m0[1, 1] - m * a * a, m0[2, 2] - m * e * e, m0[1, 2] - m * a * e]
    )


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
    "BodyModel",
    "alternating_fit",
    "BODY_PARAMETERS",
    "DAMPER_PARAMETERS",
    "body_of_mass_matrix",
    "corner_jacobian",
    "corner_load_jacobian",
    "damper_masks",
    "mass_matrix",
    "mass_matrix_derivatives",
    "stiffness_matrix",
    "warp_vector",
]


class BodyModel:
    """The suspension deflections of a body ``theta`` driven by the measured unsprung accelerations.

    State ``s = (x, v)`` (8,): the four deflections ``zs - zu`` and their rates. With
    ``G = J W J^T``, ``F = -K x - C_b v`` (``C_b`` the branch of each corner's damper):

        x' = v,   v' = G F - zu'' - w (2 zeta omega w^T v + omega^2 w^T x).

    ``G`` has no warp component (``w^T G = 0``): the warp deflection is the road's twist, held by
    no spring, a double integral of ``w^T zu''``; the last term is a weak leak (``warp_hz``) that
    keeps it from drifting. Each step is exact for an input linear between samples (first-order
    hold), in the branch of each damper at the step's start: 16 branch combinations, each one
    matrix (8, 16) acting on ``(s, zu''_prev, zu'')``.
    """

    def __init__(
        self,
        profile: VehicleProfile,
        theta: FloatArray,
        sample_time: float,
        warp_hz: float,
        warp_zeta: float = 0.7,
    ) -> None:
        from scipy.linalg import expm  # noqa: PLC0415

        jac = corner_jacobian(profile)
        w = warp_vector(profile)
        g = jac @ np.linalg.inv(mass_matrix(theta)) @ jac.T
        k = stiffness_matrix(profile)
        om = 2.0 * np.pi * warp_hz
        leak_x = om * om * np.outer(w, w)
        leak_v = 2.0 * warp_zeta * om * np.outer(w, w)
        axle = np.array(CORNER_AXLE)
        ext = theta[6:][2 * axle]
        cmp_ = theta[6:][2 * axle + 1]
        ts = sample_time
        self.steps = np.empty((16, 8, 16))
        for combo in range(16):
            bits = np.array([(combo >> c) & 1 for c in range(4)], dtype=bool)  # 1: extension
            c = np.diag(np.where(bits, ext, cmp_))
            a = np.zeros((8, 8))
            a[:4, 4:] = np.eye(4)
            a[4:, :4] = -g @ k - leak_x
            a[4:, 4:] = -g @ c - leak_v
            bu = np.zeros((8, 4))
            bu[4:] = -np.eye(4)
            # First-order hold: exp([[A, B, 0], [0, 0, I/Ts], [0, 0, 0]] Ts).
            big = np.zeros((16, 16))
            big[:8, :8] = a * ts
            big[:8, 8:12] = bu * ts
            big[8:12, 12:16] = np.eye(4)
            e = expm(big)
            phi, g1, g2 = e[:8, :8], e[:8, 8:12], e[:8, 12:16]
            self.steps[combo, :, :8] = phi
            self.steps[combo, :, 8:12] = g1 - g2  # the previous sample
            self.steps[combo, :, 12:16] = g2  # this sample
        self._weights = 1 << np.arange(4)

    def run(self, zu: FloatArray, state: FloatArray | None = None) -> tuple[FloatArray, FloatArray]:
        """Deflections and rates (T, 4) each after every sample of ``zu`` (T, 4); from rest
        (holding the first input over the step before it) unless ``state`` (12,) = (s, zu_prev)."""
        n = zu.shape[0]
        out = np.empty((n, 8))
        work = np.empty(16)
        if state is None:
            work[:8] = 0.0
            work[8:12] = zu[0]
        else:
            work[:12] = state
        steps, weights = self.steps, self._weights
        for k in range(n):
            work[12:] = zu[k]
            combo = int(weights @ (work[4:8] > 0.0))
            s = steps[combo] @ work
            work[:8] = s
            work[8:12] = zu[k]
            out[k] = s
        return out[:, :4], out[:, 4:]


#: A basis of the symmetric 3 x 3 matrices (6, 3, 3).
_SYM_BASIS = np.array(
    [np.outer(np.eye(3)[i], np.eye(3)[j]) + (np.outer(np.eye(3)[j], np.eye(3)[i]) if i != j else 0)
     for i, j in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))]
)  # fmt: skip


def alternating_fit(
    pp: FloatArray, pz: FloatArray, jac: FloatArray, dampers: FloatArray, iterations: int
) -> tuple[FloatArray, FloatArray]:
    """Least squares of ``z = J W (Q_0 + sum_k c_k Q_k)`` from the sums, alternately in ``W``
    (symmetric, six unknowns, for fixed dampers) and in ``c`` (four, for fixed ``W``).

    ``pp`` (15, 15) and ``pz`` (15, 4) are the sums of ``phi phi^T`` and ``phi z^T`` with
    ``phi = (Q_0, Q_1, .., Q_4)``. Each half-step is an exact linear solve, so the cost never
    rises; started at the damper prior's centre it needs no start of the body at all.
    Returns ``(W, c)``.
    """
    p = jac.T @ jac
    c = np.asarray(dampers, dtype=np.float64).copy()
    w0 = np.eye(3)
    for _ in range(iterations):
        e = np.concatenate(([1.0], c))
        ek = np.kron(e[None, :], np.eye(3))  # (3, 15)
        srr = ek @ pp @ ek.T
        srz = ek @ pz  # (3, 4)
        # A_mn = tr(E_m P E_n Srr), b_m = tr(J E_m Srz)
        pe = np.einsum("ab,nbc->nac", p, _SYM_BASIS)
        a = np.einsum("mab,nbc,ca->mn", _SYM_BASIS, pe, srr)
        a = 0.5 * (a + a.T)
        b = np.einsum("ab,mbc,ca->m", jac, _SYM_BASIS, srz)
        try:
            s = np.linalg.solve(a, b)
        except np.linalg.LinAlgError:
            break
        w0 = np.einsum("m,mab->ab", s, _SYM_BASIS)
        wpw = w0 @ p @ w0
        blocks = [slice(3 * k, 3 * k + 3) for k in range(5)]
        ak = np.array([[np.trace(wpw @ pp[blocks[k + 1], blocks[j + 1]]) for j in range(4)]
                       for k in range(4)])  # fmt: skip
        bk = np.array([np.trace(jac @ w0 @ pz[blocks[k + 1]]) - np.trace(wpw @ pp[blocks[k + 1], blocks[0]])
                       for k in range(4)])  # fmt: skip
        try:
            c = np.linalg.solve(0.5 * (ak + ak.T), bk)
        except np.linalg.LinAlgError:
            break
    return w0, c
