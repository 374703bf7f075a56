"""Non-intrusive polynomial chaos of the nonlinear base-excitation model (stochastic collocation).

The paper's Galerkin projection (Section II.C) needs a model that is polynomial in the unknowns
and linear in the state; the real suspension's damper is piecewise linear (Table I: 3 428 N*s/m
in extension, 10 571 in compression), and one linear damping cannot represent it (a bias of
1-4 % in mass, tools/compare_ml_methods.py). Stochastic collocation carries the switch instead:
the paper's base-excitation model, Eq. (1) with the damper's two branches,

    x'' = -mu (k_s x + F(x')) - zu'',      F(v) = b_ext v (v > 0), b_cmp v (v <= 0),
    zs''_hat = -mu (k_s x + F(x')),                                    (paper Eq. 2)

is simulated at the tensor Gauss-Legendre nodes of three chaos variables ``xi in [-1, 1]^3``,

    mu(xi1) = mu0 + mu1 xi1        (mu = 1 / m_s uniform, as in the paper's Section II.B)
    b_ext(xi2) = exp(beta0 + beta1 xi2),  b_cmp(xi3) = exp(beta0 + beta1 xi3),

and the output at any ``xi`` is the chaos expansion through those nodes,
``zs''_hat(xi, t) = sum_q L_q(xi) y_q(t)``, with ``L_q`` the tensor Lagrange polynomials of the
nodes (the same polynomial as the Legendre chaos series whose coefficients Gauss quadrature
projects from the nodes). Damping is expanded in its logarithm: the response has poles at
imaginary damping, which ``log b`` moves far from the real interval, so 4 nodes per branch
reach the accuracy that 8 linear ones do (measured: tools/compare_ml_methods.py).

Everything here is pure numerics and shared by every estimator of one configuration.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.polynomial import legendre as npleg

from .base import FloatArray
from .discretize import discretize

#: Number of chaos variables: 1/mass, log extension damping, log compression damping.
N_VARS = 3


def lagrange_matrix(nodes: FloatArray) -> FloatArray:
    """Inverse Legendre-Vandermonde matrix: ``legvander(x) @ M`` are the Lagrange polynomials.

    Parameters
    ----------
    nodes : ndarray, shape (n,)
        Distinct interpolation nodes in [-1, 1].

    Returns
    -------
    ndarray, shape (n, n)
        Row ``k`` holds the Legendre coefficients (the chaos coefficients) of degree ``k`` of
        every node's Lagrange polynomial; ``n <= 12`` keeps it well conditioned.
    """
    return np.asarray(np.linalg.inv(npleg.legvander(nodes, len(nodes) - 1)))


def legendre_derivative_matrices(degree: int) -> tuple[FloatArray, FloatArray]:
    """Matrices ``D1, D2``: for a row of Legendre coefficients ``c``, ``c @ D1`` holds those of
    its derivative and ``c @ D2`` those of its second derivative."""
    n = degree + 1
    d1 = np.zeros((n, n))
    d2 = np.zeros((n, n))
    for k in range(n):
        unit = np.zeros(n)
        unit[k] = 1.0
        first = npleg.legder(unit) if k else np.zeros(1)
        second = npleg.legder(unit, 2) if k > 1 else np.zeros(1)
        d1[k, : first.size] = first
        d2[k, : second.size] = second
    return d1, d2


@dataclass(frozen=True)
class Axis:
    """One chaos variable: its Gauss-Legendre nodes and its Lagrange basis with derivatives."""

    nodes: FloatArray
    # Monomial coefficients of the Lagrange polynomials, of their first and of their second
    # derivatives side by side, (n, 3n): [1, x, .., x^(n-1)] @ power = [l(x), l'(x), l''(x)].
    # Monomials cost one power and one product per evaluation (numpy's legvander ~30 calls);
    # for n <= 8 on [-1, 1] they lose under three digits.
    power: FloatArray

    @classmethod
    def gauss(cls, n: int) -> Axis:
        nodes, _ = npleg.leggauss(n)
        coef = lagrange_matrix(nodes)  # Legendre coefficients (the chaos coefficients)
        d1, d2 = legendre_derivative_matrices(n - 1)
        to_power = np.zeros((n, n))
        for k in range(n):
            unit = np.zeros(n)
            unit[k] = 1.0
            mono = npleg.leg2poly(unit)
            to_power[: mono.size, k] = mono
        blocks = [to_power @ coef, to_power @ (d1.T @ coef), to_power @ (d2.T @ coef)]
        return cls(nodes=nodes, power=np.hstack(blocks))

    @property
    def size(self) -> int:
        return len(self.nodes)

    def basis(self, x: FloatArray) -> FloatArray:
        """Lagrange values, first and second derivatives at points ``x``.

        Parameters
        ----------
        x : ndarray, shape (N,)

        Returns
        -------
        ndarray, shape (N, 3, n)
            ``[l(x), l'(x), l''(x)]`` for each node's polynomial.
        """
        n = self.size
        powers = np.asarray(x)[:, None] ** np.arange(n)
        return np.asarray((powers @ self.power).reshape(-1, 3, n))


#: The ten (value, gradient, Hessian) products of the tensor basis: derivative orders per variable.
DERIVATIVE_ORDERS = (
    (0, 0, 0),
    (1, 0, 0),
    (0, 1, 0),
    (0, 0, 1),
    (2, 0, 0),
    (1, 1, 0),
    (1, 0, 1),
    (0, 2, 0),
    (0, 1, 1),
    (0, 0, 2),
)
_FIRST = np.array([o[0] for o in DERIVATIVE_ORDERS])
_SECOND_THIRD = ((0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2))
_PAIR_I = np.array([p[0] for p in _SECOND_THIRD])
_PAIR_J = np.array([p[1] for p in _SECOND_THIRD])
_PAIR_INDEX = np.array([_SECOND_THIRD.index((o[1], o[2])) for o in DERIVATIVE_ORDERS])
#: Where each Hessian entry (i, j) sits among the ten rows of :func:`tensor_products`.
HESSIAN_ROWS = np.array([[4, 5, 6], [5, 7, 8], [6, 8, 9]])


def tensor_products(axes: tuple[Axis, ...], xi: FloatArray) -> FloatArray:
    """Tensor Lagrange basis ``L(xi)`` and its first and second partial derivatives.

    Parameters
    ----------
    axes : tuple of 3 Axis
    xi : ndarray, shape (N, 3)

    Returns
    -------
    ndarray, shape (N, 10, Q)
        Rows in the order of :data:`DERIVATIVE_ORDERS`: ``L``, its gradient (3), the six distinct
        Hessian entries. ``Q = n1 n2 n3`` in C order (the last variable fastest), the order of
        the nodes.
    """
    first, second, third = (ax.basis(xi[:, d]) for d, ax in enumerate(axes))
    n = len(xi)
    pairs = (second[:, _PAIR_I, :, None] * third[:, _PAIR_J, None, :]).reshape(n, 6, -1)
    return np.asarray(
        (first[:, _FIRST, :, None] * pairs[:, _PAIR_INDEX, None, :]).reshape(n, 10, -1)
    )


def tensor_value(axes: tuple[Axis, ...], xi: FloatArray) -> FloatArray:
    """``L(xi)`` alone, (N, Q)."""
    first, second, third = (ax.basis(xi[:, d])[:, 0] for d, ax in enumerate(axes))
    n = len(xi)
    return np.asarray(
        (first[:, :, None, None] * second[:, None, :, None] * third[:, None, None, :]).reshape(
            n, -1
        )
    )


@dataclass(frozen=True)
class ParameterMap:
    """The affine/log maps between chaos variables ``xi`` and physical parameters.

    Attributes
    ----------
    mu0, mu1 : float
        ``1 / m_s = mu0 + mu1 xi1`` [1/kg] on the interpolation domain.
    beta0, beta1 : float
        ``b = exp(beta0 + beta1 xi)`` [N*s/m] for both damper branches.
    """

    mu0: float
    mu1: float
    beta0: float
    beta1: float

    @classmethod
    def of(
        cls, mass_domain: tuple[float, float], damping_domain: tuple[float, float]
    ) -> ParameterMap:
        mu_lo, mu_hi = 1.0 / mass_domain[1], 1.0 / mass_domain[0]
        b_lo, b_hi = np.log(damping_domain[0]), np.log(damping_domain[1])
        return cls(
            mu0=0.5 * (mu_hi + mu_lo),
            mu1=0.5 * (mu_hi - mu_lo),
            beta0=float(0.5 * (b_hi + b_lo)),
            beta1=float(0.5 * (b_hi - b_lo)),
        )

    def mass(self, xi1: FloatArray) -> FloatArray:
        """Sprung mass [kg] at ``xi1``."""
        return np.asarray(1.0 / (self.mu0 + self.mu1 * np.asarray(xi1)))

    def xi_of_mass(self, mass: FloatArray | float) -> FloatArray:
        return np.asarray((1.0 / np.asarray(mass) - self.mu0) / self.mu1)

    def mass_slope(self, xi1: FloatArray) -> FloatArray:
        """``|d m / d xi1|`` [kg] at ``xi1`` (for the delta method)."""
        m = self.mass(xi1)
        return np.asarray(self.mu1 * m * m)

    def damping(self, xi: FloatArray) -> FloatArray:
        """Damping [N*s/m] of a branch at its variable ``xi``."""
        return np.asarray(np.exp(self.beta0 + self.beta1 * np.asarray(xi)))

    def xi_of_damping(self, b: FloatArray | float) -> FloatArray:
        return np.asarray((np.log(b) - self.beta0) / self.beta1)


class NodeBank:
    """The base-excitation model discretized at every collocation node (shared matrices).

    Parameters
    ----------
    axes : tuple of 3 Axis
    pmap : ParameterMap
    spring_stiffness : float
        ``k_s`` [N/m].
    sample_time : float
        ``Ts`` [s].

    Attributes
    ----------
    xi : ndarray, shape (Q, 3)
        The nodes.
    mu, b_ext, b_cmp : ndarray, shape (Q,)
        Their physical parameters.
    step : ndarray, shape (2, 8, Q)
        Per branch (0 extension, 1 compression) the exact first-order-hold step
        ``[x, v]_{k+1} = Phi [x, v]_k + Gamma0 u_k + Gamma1 u_{k+1}`` as eight coefficient rows
        ``[Phi00, Phi01, G0_0, G1_0, Phi10, Phi11, G0_1, G1_1]`` (see :mod:`.discretize`).
    """

    def __init__(
        self,
        axes: tuple[Axis, ...],
        pmap: ParameterMap,
        spring_stiffness: float,
        sample_time: float,
    ) -> None:
        grids = np.meshgrid(*(ax.nodes for ax in axes), indexing="ij")
        self.axes = axes
        self.pmap = pmap
        self.xi = np.stack([g.ravel() for g in grids], axis=1)
        self.size = self.xi.shape[0]
        self.ks = float(spring_stiffness)
        self.sample_time = float(sample_time)
        self.mu = 1.0 / pmap.mass(self.xi[:, 0])
        self.b_ext = pmap.damping(self.xi[:, 1])
        self.b_cmp = pmap.damping(self.xi[:, 2])
        self.step = np.stack([self._branch(self.b_ext), self._branch(self.b_cmp)])

    def _branch(self, damping: FloatArray) -> FloatArray:
        rows = np.empty((8, self.size))
        b_in = np.array([0.0, -1.0])  # zu'' enters x'' with sign -1 (paper Eq. 2)
        for q in range(self.size):
            a = np.array([[0.0, 1.0], [-self.ks * self.mu[q], -damping[q] * self.mu[q]]])
            phi, g0, g1 = discretize(a, b_in, self.sample_time, "foh")
            rows[:, q] = [phi[0, 0], phi[0, 1], g0[0], g1[0], phi[1, 0], phi[1, 1], g0[1], g1[1]]
        return rows

    @cached_property
    def damping_jump(self) -> FloatArray:
        """``b_cmp - b_ext`` per node [N*s/m], for the in-step crossing correction."""
        return np.asarray(self.b_cmp - self.b_ext)
