"""Issue 9's cause-1 estimator: the paper's Galerkin system and its exact output-error likelihood.

The Galerkin state ``X(t)`` of the paper's Eqs. (4)-(5) (S = 7: 72 states) is driven by the
measured ``zu''`` alone, whatever the estimate; the model output at any ``xi`` is
``zs''_hat(xi) = C(xi) P(xi) X = w(xi) . X`` (Section II.C), so the summed squared output error
of a whole drive is the exact quadratic form

    J(xi) = sum z^2 - 2 w(xi) . sum z X + w(xi)^T (sum X X^T) w(xi),

computable at any time from running sums. Its global minimum over the prior box (a grid over
``xi``, then bounded quasi-Newton from the grid's best point) is the Galerkin maximum
likelihood: the paper's model with one linear damping, without the MIT rule's gain.

Errors in variables: white noise of variance ``sigma^2`` on ``zu''`` adds
``n sigma^2 w^T Sigma w`` to the expected ``J``, ``Sigma`` the stationary covariance of ``X`` per
unit input noise (a discrete Lyapunov equation); :meth:`GalerkinMl.fit` can subtract it, the
compensation PCE-ML makes with its noise twins.

Here only for measurement (tools/compare_ml_methods.py); not part of can_mass.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import solve_discrete_lyapunov
from scipy.optimize import minimize

from can_mass.estimation import PceConfig, PceMlConfig
from can_mass.estimation.chaos import deterministic_system, legendre, multi_indices
from can_mass.estimation.discretize import discretize

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class GalerkinSums:
    """Running sums of ``count`` drives: ``sum z^2`` (C,), ``sum z X`` (C, M), ``sum X X^T``
    (C, M, M), samples ``n`` (C,)."""

    szz: FloatArray
    s: FloatArray
    gram: FloatArray
    n: FloatArray


class GalerkinMl:
    """The Galerkin maximum-likelihood estimator on the PCE-ML prior (mass) and the paper's
    estimator's damping range (one linear damping).

    Parameters
    ----------
    order : int
        Polynomial order ``S`` (7: 72 states).
    ml : PceMlConfig
        Spring rate, sample time, the mass domain (the prior widened by the same margin, so
        that the prior's edges are inside the expansion), warm-up and the prior to clip to.
    damping_range : (float, float)
        ``b_s`` uniform on it [N*s/m] (the paper's estimator's default).
    """

    def __init__(
        self,
        order: int = 7,
        ml: PceMlConfig | None = None,
        damping_range: tuple[float, float] | None = None,
    ) -> None:
        self.ml = ml = ml if ml is not None else PceMlConfig()
        b_lo, b_hi = damping_range if damping_range is not None else PceConfig().damping_range
        mu_lo, mu_hi = 1.0 / ml.mass_domain[1], 1.0 / ml.mass_domain[0]
        self.mu = (0.5 * (mu_hi + mu_lo), 0.5 * (mu_hi - mu_lo))
        self.b = (0.5 * (b_hi + b_lo), 0.5 * (b_hi - b_lo))
        self.order = order
        a_det, b_det = deterministic_system(order, ml.spring_stiffness, self.mu, self.b)
        self.phi, self.gamma0, self.gamma1 = discretize(a_det, b_det, ml.sample_time, "foh")
        self.states = a_det.shape[0]
        self._degrees = multi_indices(order)

    def weights(self, xi: FloatArray) -> FloatArray:
        """``w(xi) = C(xi) P(xi)`` (N, M) at points ``xi`` (N, 2): the output is ``w . X``."""
        i_deg, j_deg = self._degrees
        phi1, _ = legendre(self.order, xi[:, 0])
        phi2, _ = legendre(self.order, xi[:, 1])
        basis = phi1[:, i_deg] * phi2[:, j_deg]
        mu = self.mu[0] + self.mu[1] * xi[:, 0]
        b = self.b[0] + self.b[1] * xi[:, 1]
        ks = self.ml.spring_stiffness
        return np.hstack([-ks * mu[:, None] * basis, -(b * mu)[:, None] * basis])

    def noise_covariance(self) -> FloatArray:
        """Stationary covariance of ``X`` (M, M) per unit white noise on ``zu''``.

        ``X_k+1 = Phi X_k + G0 e_k + G1 e_k+1``; ``Y_k = X_k - G1 e_k`` is driven by ``e_k``
        alone through ``h = Phi G1 + G0``, so ``Cov X = P + G1 G1^T``, ``P = Phi P Phi^T + h h^T``.
        """
        h = self.phi @ self.gamma1 + self.gamma0
        p = solve_discrete_lyapunov(self.phi, np.outer(h, h))
        return np.asarray(p + np.outer(self.gamma1, self.gamma1))

    def accumulate(
        self, zu: FloatArray, zs: FloatArray, marks: Sequence[int], block: int = 20
    ) -> list[GalerkinSums]:
        """Propagate ``X`` over the record (T, C) and return the sums at each mark [samples].

        The state starts at rest holding the first input (as PCE-ML's nodes do); the first
        ``warmup_s`` are not summed. Sums are folded every ``block`` samples (PCE-ML's 0.1 s).
        """
        count, m = zu.shape[1], self.states
        sums = GalerkinSums(
            np.zeros(count), np.zeros((count, m)), np.zeros((count, m, m)), np.zeros(count)
        )
        buf, zbuf = np.zeros((count, block, m)), np.zeros((count, block))
        x, u_prev = np.zeros((count, m)), zu[0].copy()
        phi_t, warm = self.phi.T.copy(), round(self.ml.warmup_s / self.ml.sample_time)
        out, pos, wanted = [], 0, set(marks)
        for k in range(zu.shape[0]):
            x = x @ phi_t + np.outer(u_prev, self.gamma0) + np.outer(zu[k], self.gamma1)
            u_prev = zu[k]
            if k >= warm:
                buf[:, pos], zbuf[:, pos] = x, zs[k]
                pos += 1
            if pos == block or (k + 1 in wanted and pos):
                _fold(sums, buf[:, :pos], zbuf[:, :pos])
                pos = 0
            if k + 1 in wanted:
                out.append(GalerkinSums(*(a.copy() for a in (sums.szz, sums.s, sums.gram, sums.n))))
        return out

    def fit(self, sums: GalerkinSums, noise_var: float = 0.0, grid: int = 41) -> FloatArray:
        """Masses [kg] (C,) at the global minimum of ``J``, clipped to the prior.

        ``noise_var`` [(m/s^2)^2]: the input noise to compensate (0: none, the issue's
        prototype). Each drive: ``J`` on a ``grid x grid`` lattice over ``[-1, 1]^2``, then
        L-BFGS-B within the box from the lattice's best point.
        """
        axis = np.linspace(-1.0, 1.0, grid)
        lattice = np.stack(np.meshgrid(axis, axis, indexing="ij"), axis=-1).reshape(-1, 2)
        w_lattice = self.weights(lattice)
        bias = noise_var * self.noise_covariance() if noise_var else 0.0
        masses = np.empty(len(sums.szz))
        for c in range(len(masses)):
            gram = sums.gram[c] - sums.n[c] * bias
            values = _quadratic(w_lattice, sums.szz[c], sums.s[c], gram)
            res = minimize(
                lambda xi, c=c, gram=gram: float(
                    _quadratic(self.weights(xi[None, :]), sums.szz[c], sums.s[c], gram)[0]
                ),
                lattice[np.argmin(values)],
                method="L-BFGS-B",
                bounds=[(-1.0, 1.0)] * 2,
            )
            masses[c] = 1.0 / (self.mu[0] + self.mu[1] * res.x[0])
        return np.asarray(np.clip(masses, *self.ml.mass_range))


def _fold(sums: GalerkinSums, x: FloatArray, z: FloatArray) -> None:
    """Add a block of states (C, B, M) and measurements (C, B) to ``sums`` in place."""
    sums.gram[...] += np.matmul(x.transpose(0, 2, 1), x)
    sums.s[...] += np.einsum("cbm,cb->cm", x, z)
    sums.szz[...] += np.einsum("cb,cb->c", z, z)
    sums.n[...] += z.shape[1]


def _quadratic(
    w: FloatArray, szz: float | FloatArray, s: FloatArray, gram: FloatArray
) -> FloatArray:
    """``J`` (N,) at the weight rows ``w`` (N, M)."""
    return np.asarray(szz - 2.0 * w @ s + np.einsum("ni,ij,nj->n", w, gram, w))
