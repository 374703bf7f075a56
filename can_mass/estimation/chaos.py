"""Two-variable Legendre polynomial chaos and its Galerkin matrices (paper Section II.B-C).

The basis is ``Phi_kappa(xi1, xi2) = phi_i(xi1) phi_j(xi2)`` for total degree ``i + j <= S``,
ordered as the paper orders it, ``kappa = i (S + (3 - i) / 2) + j`` (``i`` major), which
gives ``sigma + 1 = (S + 1)(S + 2) / 2`` terms with ``sigma = S (S + 3) / 2``.

The inner product is the paper's, ``<f, g> = int_{-1}^{1} int_{-1}^{1} f g dxi1 dxi2``
(without the uniform density's 1/4, which cancels in ``A_DET = Xi^-1 A_PCE``).
All integrals are evaluated exactly with Gauss-Legendre quadrature: every integrand is a
polynomial of degree at most ``2S + 1`` in each variable, which ``S + 1`` nodes integrate
exactly; ``S + 2`` are used for margin.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
from numpy.polynomial import legendre as npleg

from can_mass.errors import ConfigError

from .base import FloatArray

IntArray = np.ndarray


def check_order(order: int) -> int:
    """Validate the polynomial order ``S`` (an integer >= 1)."""
    if isinstance(order, bool) or not isinstance(order, int | np.integer) or order < 1:
        raise ConfigError(f"polynomial order S = {order!r} must be an integer >= 1")
    return int(order)


def term_count(order: int) -> int:
    """Number of basis terms ``sigma + 1 = (S + 1)(S + 2) / 2``."""
    s = check_order(order)
    return (s + 1) * (s + 2) // 2


def kappa(i: int, j: int, order: int) -> int:
    """The paper's index ``kappa = i (S + (3 - i) / 2) + j`` of ``phi_i(xi1) phi_j(xi2)``."""
    if i < 0 or j < 0 or i + j > order:
        raise ConfigError(f"degrees (i, j) = ({i}, {j}) outside i + j <= S = {order}")
    # i (2S + 3 - i) is always even, so the division is exact.
    return i * (2 * order + 3 - i) // 2 + j


@cache
def multi_indices(order: int) -> tuple[IntArray, IntArray]:
    """Degrees ``(i, j)`` of every basis term, in the paper's kappa order.

    Returns
    -------
    i, j : ndarray of int, shape (sigma + 1,)
        Degree in ``xi1`` and in ``xi2`` of term ``kappa``.
    """
    s = check_order(order)
    pairs = [(i, j) for i in range(s + 1) for j in range(s + 1 - i)]
    assert all(kappa(i, j, s) == k for k, (i, j) in enumerate(pairs))
    i_deg = np.array([p[0] for p in pairs], dtype=np.intp)
    j_deg = np.array([p[1] for p in pairs], dtype=np.intp)
    i_deg.flags.writeable = False
    j_deg.flags.writeable = False
    return i_deg, j_deg


def legendre_power_matrix(order: int) -> FloatArray:
    """Monomial coefficients of the Legendre polynomials and of their derivatives.

    Returns
    -------
    ndarray, shape (S + 1, 2 (S + 1))
        Column block ``[:, :S+1]`` holds ``phi_i`` and ``[:, S+1:]`` holds ``phi_i'``, so
        that ``powers(xi) @ M`` gives ``[phi_0 .. phi_S, phi_0' .. phi_S']`` at ``xi``,
        where ``powers(xi) = [1, xi, .., xi^S]``. On ``[-1, 1]`` and ``S <= 10`` this loses
        fewer than three digits to cancellation.
    """
    s = check_order(order)
    values = np.zeros((s + 1, s + 1))
    slopes = np.zeros((s + 1, s + 1))
    for i in range(s + 1):
        unit = np.zeros(i + 1)
        unit[i] = 1.0
        coef = npleg.leg2poly(unit)
        values[: coef.size, i] = coef
        deriv = np.polynomial.polynomial.polyder(coef)
        slopes[: deriv.size, i] = deriv
    return np.hstack([values, slopes])


def legendre(order: int, xi: np.ndarray) -> tuple[FloatArray, FloatArray]:
    """Legendre values and derivatives by the three-term recurrence (paper Section II.B).

    Parameters
    ----------
    order : int
        Highest degree ``S``.
    xi : ndarray, any shape
        Points in ``[-1, 1]``.

    Returns
    -------
    phi, dphi : ndarray, shape ``xi.shape + (S + 1,)``
        ``phi_n(xi)`` and ``phi_n'(xi)`` for ``n = 0..S``.
    """
    s = check_order(order)
    x = np.asarray(xi, dtype=np.float64)
    phi = np.empty((*x.shape, s + 1))
    dphi = np.empty_like(phi)
    phi[..., 0] = 1.0
    dphi[..., 0] = 0.0
    phi[..., 1] = x
    dphi[..., 1] = 1.0
    for n in range(1, s):
        # phi_{n+1} = ((2n+1) xi phi_n - n phi_{n-1}) / (n+1), and its derivative term by term
        phi[..., n + 1] = ((2 * n + 1) * x * phi[..., n] - n * phi[..., n - 1]) / (n + 1)
        dphi[..., n + 1] = (
            (2 * n + 1) * (phi[..., n] + x * dphi[..., n]) - n * dphi[..., n - 1]
        ) / (n + 1)
    return phi, dphi


@dataclass(frozen=True)
class GalerkinMatrices:
    """The paper's ``Xi, Xi1, Xi2, Xi12`` (Section II.C), each ``(sigma + 1, sigma + 1)``.

    ``Xi[n, k] = <Phi_n, Phi_k>`` (diagonal), ``Xi1[n, k] = <Phi_n, xi1 Phi_k>``,
    ``Xi2[n, k] = <Phi_n, xi2 Phi_k>``, ``Xi12[n, k] = <Phi_n, xi1 xi2 Phi_k>``.
    """

    order: int
    xi: FloatArray
    xi1: FloatArray
    xi2: FloatArray
    xi12: FloatArray


@cache
def galerkin_matrices(order: int) -> GalerkinMatrices:
    """Compute the Galerkin matrices exactly by tensor Gauss-Legendre quadrature."""
    s = check_order(order)
    nodes, weights = npleg.leggauss(s + 2)
    phi, _ = legendre(s, nodes)  # (q, S+1)
    i_deg, j_deg = multi_indices(s)
    # Phi_kappa at every 2-D node: (q, q, sigma+1), node axes (xi1, xi2).
    basis = phi[:, None, i_deg] * phi[None, :, j_deg]
    w2 = weights[:, None] * weights[None, :]
    x1 = np.broadcast_to(nodes[:, None], w2.shape)
    x2 = np.broadcast_to(nodes[None, :], w2.shape)

    def project(weight: np.ndarray) -> FloatArray:
        wb = (w2 * weight)[..., None] * basis
        out: FloatArray = np.einsum("abn,abk->nk", wb, basis)
        # Symmetric by definition; summation order leaves 1-ulp differences otherwise.
        out = 0.5 * (out + out.T)
        # Entries that are zero by orthogonality come out at 1e-17; make them exact zeros
        # so the sparsity the paper relies on is real.
        out[np.abs(out) < 1e-13] = 0.0
        out.flags.writeable = False
        return out

    ones = np.ones_like(w2)
    return GalerkinMatrices(
        order=s,
        xi=project(ones),
        xi1=project(x1),
        xi2=project(x2),
        xi12=project(x1 * x2),
    )


def deterministic_system(
    order: int,
    spring_stiffness: float,
    mu: tuple[float, float],
    damping: tuple[float, float],
) -> tuple[FloatArray, FloatArray]:
    """``A_DET`` and ``B_DET`` of the paper's Eqs. (4)-(5).

    Parameters
    ----------
    order : int
        Polynomial order ``S``.
    spring_stiffness : float
        ``k_s`` [N/m].
    mu : (float, float)
        ``(mu0, mu1)``: ``mu(xi1) = mu0 + mu1 xi1`` [1/kg].
    damping : (float, float)
        ``(b0, b1)``: ``b_s(xi2) = b0 + b1 xi2`` [N*s/m].

    Returns
    -------
    a_det : ndarray, shape (2 (sigma+1), 2 (sigma+1))
    b_det : ndarray, shape (2 (sigma+1),)
        For the state ``X = [x1_0 .. x1_sigma, x2_0 .. x2_sigma]`` driven by ``zu''``.
    """
    g = galerkin_matrices(order)
    mu0, mu1 = mu
    b0, b1 = damping
    m = g.xi.shape[0]
    zero = np.zeros((m, m))
    a_pce = np.block(
        [
            [zero, g.xi],
            [
                -spring_stiffness * (mu0 * g.xi + mu1 * g.xi1),
                -(mu0 * b0 * g.xi + mu1 * b0 * g.xi1 + mu0 * b1 * g.xi2 + mu1 * b1 * g.xi12),
            ],
        ]
    )
    b_pce = np.zeros(2 * m)
    b_pce[m] = -g.xi[0, 0]
    inv_diag = 1.0 / np.concatenate([np.diag(g.xi), np.diag(g.xi)])
    return inv_diag[:, None] * a_pce, inv_diag * b_pce
