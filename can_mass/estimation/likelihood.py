"""The exact quadratic form of the output-error likelihood, and its global minimum.

The collocation model's output is linear in the node outputs, ``zs''_hat(xi) = L(xi) . y``
(:mod:`.collocation`), so the sum of squared output errors of a whole drive,

    J(xi) = sum_t (z_t - L(xi) . y_t)^2 - sigma_u^2 L(xi) . g
          = S_zz - 2 L . s + L^T G L - sigma_u^2 L . g,

is an exact function of ``xi`` computed from running sums: ``S_zz = sum z^2``,
``s = sum z y``, ``G = sum y y^T`` (Q x Q) and ``g``, the summed squared response of each node
to unit white noise on its input (a "noise twin" driven by a fixed pseudo-random sequence,
through the node's own damper branches). The last term removes the errors-in-variables bias:
the measured unsprung acceleration carries sensor noise of variance ``sigma_u^2``, which adds
``sigma_u^2 g(xi)`` to the expected residual and would otherwise pull the estimate towards the
parameters with the smallest noise gain (heavier masses: +0.4 % at 300 s on a drive of weak
body-band excitation, tools/compare_ml_methods.py).

The estimate is the global minimum over the interpolation box ``[-1, 1]^3``: the exact ``J`` at
every node (``S_zz - 2 s_q + G_qq - sigma_u^2 g_q``) is the coarse grid, and projected Newton
steps on the interpolant refine from the best of the node and the previous estimate.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from scipy.linalg import blas

from .base import FloatArray
from .collocation import HESSIAN_ROWS, Axis, tensor_products, tensor_value

#: The sums a block of data adds to (not the prior terms; the score variance has its own update).
_DATA_FIELDS = ("szz", "s", "gram", "noise", "n")


@dataclass
class Sums:
    """Running sums of one data window for ``count`` estimators.

    Attributes
    ----------
    szz : ndarray, shape (count,)
        ``sum z^2`` [(m/s^2)^2].
    s : ndarray, shape (count, Q)
        ``sum z y_q``.
    gram : ndarray, shape (count, Q, Q)
        ``sum y_q y_r``.
    noise : ndarray, shape (count, Q)
        ``sum ytwin_q^2``: the nodes' response to unit input noise.
    n : ndarray, shape (count,)
        Weighted number of samples.
    score_var : ndarray, shape (count, 3, 3)
        Long-run variance of the summed score (Newey-West, see :class:`ScoreVariance`).
    prior_hess, prior_lin, prior_const : ndarray, shapes (count, 3, 3), (count, 3), (count,)
        A quadratic term ``xi^T A xi / 2 - xi . b + c`` carried for data no longer held: what a
        saved state learnt (its curvature ``A = H`` about its estimate ``xi0``, ``b = H xi0``).
        Zero unless a state was loaded.
    """

    szz: FloatArray
    s: FloatArray
    gram: FloatArray
    noise: FloatArray
    n: FloatArray
    score_var: FloatArray
    prior_hess: FloatArray
    prior_lin: FloatArray
    prior_const: FloatArray

    @classmethod
    def zeros(cls, count: int, q: int) -> Sums:
        return cls(
            szz=np.zeros(count),
            s=np.zeros((count, q)),
            gram=np.zeros((count, q, q)),
            noise=np.zeros((count, q)),
            n=np.zeros(count),
            score_var=np.zeros((count, 3, 3)),
            prior_hess=np.zeros((count, 3, 3)),
            prior_lin=np.zeros((count, 3)),
            prior_const=np.zeros(count),
        )

    def accumulate(
        self, y: FloatArray, z: FloatArray, weight: FloatArray, twin: FloatArray
    ) -> None:
        """Add one block of samples: outputs ``y`` (count, B, Q), measurements ``z`` (count, B),
        0/1 ``weight`` (count, B) and the twins' summed squares ``twin`` (count, Q).

        The Gram matrix is updated in place by BLAS (``G += Yw^T Yw``; ``w^2 = w``): one pass
        over it instead of a product, a scaling and a sum (measured 61 against 96 us for four
        corners, more when the caches are cold).
        """
        yw = y * weight[:, :, None]
        for c in range(len(self.szz)):
            # G is symmetric, so its C-ordered memory is also its Fortran-ordered self.
            blas.dgemm(1.0, yw[c].T, yw[c].T, beta=1.0, c=self.gram[c].T, trans_b=1, overwrite_c=1)
        self.szz += np.einsum("cb,cb->c", weight, z * z)
        self.s += np.matmul(z[:, None, :], yw)[:, 0]
        self.noise += twin
        self.n += weight.sum(axis=1)

    def data_copy(self) -> Sums:
        """A copy of the data sums alone (a snapshot): no score variance, no prior terms."""
        out = Sums.zeros(*self.s.shape)
        for name in _DATA_FIELDS:
            getattr(out, name)[...] = getattr(self, name)
        return out

    def minus(self, earlier: Sums) -> Sums:
        """The data between a snapshot ``earlier`` and now: a window of the latest samples."""
        out = Sums.zeros(*self.s.shape)
        for name in _DATA_FIELDS:
            np.subtract(getattr(self, name), getattr(earlier, name), out=getattr(out, name))
        return out

    def copy_from(self, other: Sums, mask: np.ndarray) -> None:
        for f in fields(self):
            getattr(self, f.name)[mask] = getattr(other, f.name)[mask]

    def clear(self, mask: np.ndarray) -> None:
        for f in fields(self):
            getattr(self, f.name)[mask] = 0.0

    def clear_prior(self, mask: np.ndarray) -> None:
        for name in ("prior_hess", "prior_lin", "prior_const"):
            getattr(self, name)[mask] = 0.0

    def add_prior(self, center: FloatArray, hess: FloatArray, mask: np.ndarray) -> None:
        """Carry a learnt quadratic ``(xi - center)^T hess (xi - center) / 2`` (count, 3)."""
        lin = np.einsum("cij,cj->ci", hess, center)
        self.prior_hess[mask] += hess[mask]
        self.prior_lin[mask] += lin[mask]
        self.prior_const[mask] += 0.5 * np.einsum("ci,ci->c", center, lin)[mask]

    def prior_at_nodes(self, nodes: FloatArray) -> FloatArray:
        """The carried quadratic at every node (Q, 3), per estimator: (count, Q)."""
        quad = 0.5 * np.einsum("qi,cij,qj->cq", nodes, self.prior_hess, nodes)
        return np.asarray(quad - self.prior_lin @ nodes.T + self.prior_const[:, None])

    def prior_value(self, xi: FloatArray) -> FloatArray:
        """The carried quadratic at ``xi`` (count, 3)."""
        quad = 0.5 * np.einsum("ci,cij,cj->c", xi, self.prior_hess, xi)
        return np.asarray(quad - np.einsum("ci,ci->c", xi, self.prior_lin) + self.prior_const)


@dataclass
class Fit:
    """The objective at a point, for ``count`` estimators.

    Attributes
    ----------
    xi : ndarray, shape (count, 3)
    value : ndarray, shape (count,)
        ``J(xi)`` [(m/s^2)^2].
    grad : ndarray, shape (count, 3)
    hess : ndarray, shape (count, 3, 3)
    basis, basis_grad : ndarray, shapes (count, Q), (count, 3, Q)
        ``L(xi)`` and its gradient (the sensitivities of the model output).
    """

    xi: FloatArray
    value: FloatArray
    grad: FloatArray
    hess: FloatArray
    basis: FloatArray
    basis_grad: FloatArray


def evaluate(axes: tuple[Axis, ...], sums: Sums, noise_var: FloatArray, xi: FloatArray) -> Fit:
    """``J``, its gradient and Hessian at ``xi`` (count, 3) for every estimator.

    ``grad_i = 2 dL_i . r`` and ``hess_ij = 2 (d2L_ij . r + dL_i^T G dL_j)`` with
    ``r = G L - s - sigma_u^2 g / 2``.
    """
    prods = tensor_products(axes, xi)  # (count, 10, Q)
    g_prods = np.matmul(sums.gram, prods[:, :4].transpose(0, 2, 1))  # (count, Q, 4)
    noise = noise_var[:, None] * sums.noise
    r = g_prods[:, :, 0] - sums.s - 0.5 * noise
    value = sums.szz + np.einsum("cq,cq->c", prods[:, 0], r - sums.s - 0.5 * noise)
    rows = 2.0 * np.einsum("ckq,cq->ck", prods, r)  # grad (1:4) and Hessian curvature (4:10)
    hess = rows[:, HESSIAN_ROWS] + 2.0 * np.einsum("ciq,cqj->cij", prods[:, 1:4], g_prods[:, :, 1:])
    grad = rows[:, 1:4]
    if sums.prior_hess.any():
        value = value + sums.prior_value(xi)
        grad = grad + np.einsum("cij,cj->ci", sums.prior_hess, xi) - sums.prior_lin
        hess = hess + sums.prior_hess
    return Fit(xi, value, grad, hess, prods[:, 0], prods[:, 1:4])


def value_only(
    axes: tuple[Axis, ...], sums: Sums, noise_var: FloatArray, xi: FloatArray
) -> FloatArray:
    """``J(xi)`` alone (line searches)."""
    basis = tensor_value(axes, xi)
    g_basis = np.einsum("cqr,cr->cq", sums.gram, basis)
    return np.asarray(
        sums.szz
        + np.einsum("cq,cq->c", basis, g_basis - 2.0 * sums.s - noise_var[:, None] * sums.noise)
        + (sums.prior_value(xi) if sums.prior_hess.any() else 0.0)
    )


def node_values(sums: Sums, noise_var: FloatArray, nodes: FloatArray) -> FloatArray:
    """Exact ``J`` at every node ``nodes`` (Q, 3), per estimator (count, Q): the coarse grid."""
    diag = np.diagonal(sums.gram, axis1=1, axis2=2)
    return np.asarray(
        sums.szz[:, None]
        - 2.0 * sums.s
        + diag
        - noise_var[:, None] * sums.noise
        + sums.prior_at_nodes(nodes)
    )


def newton_direction(fit: Fit) -> tuple[FloatArray, np.ndarray]:
    """Newton step with the Hessian's eigenvalues floored (a descent direction where not PD),
    and where the Hessian is positive definite."""
    w, vecs = np.linalg.eigh(fit.hess)
    positive = w.min(axis=1) > 0.0
    floor = 1e-9 * np.maximum(np.abs(w).max(axis=1, keepdims=True), 1e-300)
    w = np.maximum(np.abs(w), floor)
    coords = np.einsum("cji,cj->ci", vecs, fit.grad) / w
    return np.asarray(-np.einsum("cij,cj->ci", vecs, coords)), positive


#: A Newton step no longer than this (in xi, 1 % of a variable's half range) on a positive
#: definite Hessian is taken without a line search: the quadratic model is exact to far below
#: what a block of data moves the minimum.
TRUSTED_STEP = 0.02


def newton_step(
    axes: tuple[Axis, ...], sums: Sums, noise_var: FloatArray, fit: Fit, halvings: int = 4
) -> FloatArray:
    """One projected Newton step from ``fit`` with backtracking; returns the new point.

    A small step on a positive definite Hessian (:data:`TRUSTED_STEP`) is taken as it is; any
    other is taken where it lowers ``J``, else halved up to ``halvings`` times; an estimator
    that finds no lower point stays where it is.
    """
    xi = fit.xi
    step, positive = newton_direction(fit)
    landing = xi + step
    trusted = (
        positive & (np.abs(step).max(axis=1) <= TRUSTED_STEP) & (np.abs(landing) <= 1.0).all(axis=1)
    )
    out = np.where(trusted[:, None], landing, xi)
    pending = ~trusted
    scale = 1.0
    for _ in range(halvings + 1):
        if not pending.any():
            break
        candidate = np.clip(xi + scale * step, -1.0, 1.0)
        lower = pending & (value_only(axes, sums, noise_var, candidate) < fit.value)
        out[lower] = candidate[lower]
        pending &= ~lower
        scale *= 0.5
    return out


def anchored_newton(
    sums: Sums, noise_var: FloatArray, anchor: Fit, hess_inv: FloatArray
) -> FloatArray:
    """The Newton step from ``anchor`` with today's sums but the anchor's basis and curvature.

    Between two full evaluations (a second apart) a block of data moves the minimum very
    little, so the gradient at the anchor (one product with the Gram matrix: the basis and its
    gradient are the anchor's) and the anchor's inverse Hessian ``hess_inv`` (count, 3, 3) give
    the minimum of the local quadratic model: the estimate every 0.1 s for a tenth of the cost
    of evaluating the basis again (measured ~20 against ~280 us per block for four corners).
    Returns the new point, clipped to the box; zero ``hess_inv`` (not ready) leaves the anchor.
    """
    # Batched matrix-vector products (BLAS), not einsum: the Gram product is most of the cost.
    g_basis = np.matmul(sums.gram, anchor.basis[:, :, None])[:, :, 0]
    r = g_basis - sums.s - 0.5 * noise_var[:, None] * sums.noise
    grad = 2.0 * np.matmul(anchor.basis_grad, r[:, :, None])[:, :, 0]
    if sums.prior_hess.any():
        grad += np.einsum("cij,cj->ci", sums.prior_hess, anchor.xi) - sums.prior_lin
    step = np.einsum("cij,cj->ci", hess_inv, grad)
    return np.asarray(np.clip(anchor.xi - step, -1.0, 1.0))


def minimize(
    axes: tuple[Axis, ...],
    sums: Sums,
    noise_var: FloatArray,
    start: FloatArray,
    iterations: int,
) -> Fit:
    """Projected Newton on the box ``[-1, 1]^3`` from ``start`` (count, 3).

    Returns the fit at the last point reached; it never has a larger ``J`` than ``start``.
    """
    fit = evaluate(axes, sums, noise_var, np.clip(start, -1.0, 1.0))
    for _ in range(iterations):
        xi = newton_step(axes, sums, noise_var, fit)
        if np.array_equal(xi, fit.xi):
            break
        fit = evaluate(axes, sums, noise_var, xi)
    return fit


def global_minimum(
    axes: tuple[Axis, ...],
    sums: Sums,
    noise_var: FloatArray,
    nodes: FloatArray,
    previous: FloatArray,
    iterations: int = 1,
) -> Fit:
    """The global minimum: refine from the previous estimate; where some node has a lower ``J``
    (so the refined point cannot be the global minimum), refine from the best node too and keep
    the lower.

    Parameters
    ----------
    nodes : ndarray, shape (Q, 3)
        The collocation nodes (the coarse grid).
    previous : ndarray, shape (count, 3)
        The last estimate (warm start).
    iterations : int
        Newton iterations from the warm start; a cold start from a node gets six.
    """
    warm = minimize(axes, sums, noise_var, previous, iterations)
    at_nodes = node_values(sums, noise_var, nodes)
    best = np.argmin(at_nodes, axis=1)
    beaten = at_nodes[np.arange(len(best)), best] < warm.value
    if not beaten.any():
        return warm
    start = np.where(beaten[:, None], nodes[best], warm.xi)
    cold = minimize(axes, sums, noise_var, start, 6)
    take = beaten & (cold.value < warm.value)
    for name in ("xi", "value", "grad", "hess", "basis", "basis_grad"):
        getattr(warm, name)[take] = getattr(cold, name)[take]
    return warm


class ScoreVariance:
    """Newey-West long-run variance of block scores: the coloured-residual correction.

    The output error is not white (input noise filtered by the suspension, model error), so the
    curvature alone overstates the information. With the score of each 0.1 s block
    ``S_b = dJ_b/dxi`` at the current estimate, the variance of the summed score is estimated
    as ``sum_b S_b S_b^T + sum_{l=1..K} w_l (S_b S_{b-l}^T + S_{b-l} S_b^T)`` with Bartlett
    weights ``w_l = 1 - l / (K + 1)``; the estimate's covariance is then the sandwich
    ``H^-1 V H^-1`` (``H`` the Hessian of ``J``). Equivalently, the white-noise covariance
    corrected by an effective sample count.

    Parameters
    ----------
    shape : tuple of int
        Leading shape of the scores (e.g. ``(windows, count)``).
    lags : int
        ``K``, in blocks.
    """

    def __init__(self, shape: tuple[int, ...], lags: int) -> None:
        self.lags = lags
        self.ring = np.zeros((*shape, lags, 3))
        self.weights = 1.0 - np.arange(1, lags + 1) / (lags + 1.0)
        self._head = 0  # slot of the newest score

    def push(self, score: FloatArray) -> FloatArray:
        """Add one block's scores (..., 3); returns this block's contribution (..., 3, 3)."""
        # Slot (head - l) mod K holds the score of l blocks ago.
        order = (self._head - np.arange(self.lags)) % self.lags
        cross = np.matmul(self.weights, self.ring[..., order, :])
        outer = score[..., :, None] * score[..., None, :]
        mixed = score[..., :, None] * cross[..., None, :]
        self._head = (self._head + 1) % self.lags
        self.ring[..., self._head, :] = score
        return np.asarray(outer + mixed + np.swapaxes(mixed, -1, -2))

    def clear(self, mask: np.ndarray) -> None:
        self.ring[mask] = 0.0
