"""What a PCE maximum-likelihood fit is worth: its sandwich covariance, and damper pooling.

Pure functions on batched arrays, shared by the two data windows of
:class:`~can_mass.estimation.pce_ml.PceMlEstimator`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import BoolArray, FloatArray
from .collocation import ParameterMap
from .likelihood import Fit, Sums


@dataclass(frozen=True)
class Judged:
    """One window's estimate, per estimator.

    Attributes
    ----------
    mass : ndarray, shape (count,)
        Unclipped mass at the fit [kg].
    std : ndarray, shape (count,)
        Its 1-sigma [kg] (the prior's own where not ready).
    ready : ndarray of bool, shape (count,)
        Enough data and a positive definite curvature.
    cov : ndarray, shape (count, 3, 3)
        Covariance of ``xi`` (the sandwich), zero where not ready.
    hess_inv : ndarray, shape (count, 3, 3)
        Inverse Hessian of ``J`` at the fit, zero where it is not positive definite.
    """

    mass: FloatArray
    std: FloatArray
    ready: BoolArray
    cov: FloatArray
    hess_inv: FloatArray


def judge(
    fit: Fit,
    sums: Sums,
    pmap: ParameterMap,
    *,
    min_samples: float,
    model_floor: float,
    prior_std: float,
) -> Judged:
    """The sandwich covariance ``H^-1 V H^-1`` of a fit, and the mass 1-sigma it implies.

    ``H`` is the Hessian of ``J`` and ``V`` the Newey-West variance of the summed score
    (:class:`~.likelihood.ScoreVariance`): the curvature corrected for coloured residuals. The
    delta method maps ``xi1`` to mass; ``model_floor`` (relative) is added in quadrature.
    """
    mass = pmap.mass(fit.xi[:, 0])
    h = fit.hess
    # Positive definite by Sylvester's criterion: three leading minors (cheaper than eigh).
    minor2 = h[:, 0, 0] * h[:, 1, 1] - h[:, 0, 1] * h[:, 1, 0]
    det = np.linalg.det(h)
    pd = (h[:, 0, 0] > 0.0) & (minor2 > 0.0) & (det > 0.0)
    h_inv = np.linalg.inv(np.where(pd[:, None, None], h, np.eye(3)))
    cov = h_inv @ sums.score_var @ h_inv
    var = cov[:, 0, 0]
    ready = pd & (var > 0.0) & (sums.n >= min_samples)
    std = pmap.mass_slope(fit.xi[:, 0]) * np.sqrt(np.maximum(var, 0.0))
    std = np.sqrt(std * std + (model_floor * mass) ** 2)
    std = np.where(ready, np.minimum(std, prior_std), prior_std)
    return Judged(
        mass,
        std,
        ready,
        np.where(ready[:, None, None], cov, 0.0),
        np.where(pd[:, None, None], h_inv, 0.0),
    )


#: Chi-square 99.9 % points for 2 and 6 degrees of freedom (pairs, groups of four corners).
_CHI2_999 = {2: 13.82, 6: 22.46}


def pool_dampers(
    xi: FloatArray,
    judged: Judged,
    group: int,
    pmap: ParameterMap,
    *,
    model_floor: float,
    prior_std: float,
) -> tuple[FloatArray, FloatArray]:
    """Masses and 1-sigmas [kg] of corners that share a damper part.

    Consecutive groups of ``group`` estimators (a vehicle's four corners) share the two damper
    branches. Each corner's locally Gaussian likelihood (``xi`` with covariance ``cov``) is
    combined with the damping information of the other corners of its group, leave-one-out so
    that no corner's data count twice, and its mass read off the combination: four corners know
    the damper four times as well as one, and mass and damping are correlated (measured at
    1.5 m/s: the worst error at 30 s falls from 3.9 % to 2.4 %, tools/compare_ml_methods.py).
    A group whose dampings disagree (chi-square at 0.1 %) is split into axles, and an axle
    that disagrees is not pooled: different dampers are never averaged.

    Returns the unpooled ``judged`` values where pooling does not apply.
    """
    mass, std = judged.mass, judged.std
    count = len(mass)
    if group < 2 or count % group:
        return mass, std
    prec_d, usable = _damping_precision(judged)
    pooled = np.zeros(count, dtype=bool)
    for size in (group, 2) if group > 2 else (group,):
        if count % size:
            continue
        agree = _groups_agree(xi[:, 1:], prec_d, usable, size) & ~pooled
        if agree.any():
            new = _condition_on_group(xi, judged.cov, prec_d, usable, size, pmap)
            sd = np.sqrt(new[1] ** 2 + (model_floor * new[0]) ** 2)
            mass = np.where(agree, new[0], mass)
            std = np.where(agree, np.minimum(sd, prior_std), std)
            pooled |= agree
    return mass, std


def _damping_precision(judged: Judged) -> tuple[FloatArray, BoolArray]:
    """Marginal precision of the two damper variables (count, 2, 2), zero where unusable."""
    cov = judged.cov
    usable = judged.ready & (np.linalg.det(cov) > 0.0) & (np.linalg.det(cov[:, 1:, 1:]) > 0.0)
    safe = np.where(usable[:, None, None], cov[:, 1:, 1:], np.eye(2))
    return np.where(usable[:, None, None], np.linalg.inv(safe), 0.0), usable


def _groups_agree(xi_d: FloatArray, prec_d: FloatArray, usable: BoolArray, size: int) -> BoolArray:
    """Per estimator: every corner of its group is usable and their dampings agree."""
    n_groups = len(xi_d) // size
    info = prec_d.reshape(n_groups, size, 2, 2)
    points = xi_d.reshape(n_groups, size, 2)
    total = info.sum(axis=1)
    safe = np.where((np.linalg.det(total) > 0.0)[:, None, None], total, np.eye(2))
    weighted = np.einsum("gkij,gkj->gi", info, points)
    mean = np.linalg.solve(safe, weighted[:, :, None])[:, :, 0]
    dev = points - mean[:, None, :]
    stat = np.einsum("gki,gkij,gkj->g", dev, info, dev)
    ok = usable.reshape(n_groups, size).all(axis=1) & (stat <= _CHI2_999[2 * (size - 1)])
    return np.repeat(ok, size)


def _condition_on_group(
    xi: FloatArray,
    cov: FloatArray,
    prec_d: FloatArray,
    usable: BoolArray,
    size: int,
    pmap: ParameterMap,
) -> tuple[FloatArray, FloatArray]:
    """Mass and its 1-sigma of each corner given its own likelihood and the others' damping."""
    info = prec_d.reshape(-1, size, 2, 2)
    weighted = np.einsum("cij,cj->ci", prec_d, xi[:, 1:]).reshape(-1, size, 2)
    others_info = (info.sum(axis=1, keepdims=True) - info).reshape(-1, 2, 2)
    others_w = (weighted.sum(axis=1, keepdims=True) - weighted).reshape(-1, 2)
    own = np.linalg.inv(np.where(usable[:, None, None], cov, np.eye(3)))
    prec = own.copy()
    prec[:, 1:, 1:] += others_info
    rhs = np.einsum("cij,cj->ci", own, xi)
    rhs[:, 1:] += others_w
    post_cov = np.linalg.inv(prec)
    xi1 = np.clip(np.einsum("cj,cj->c", post_cov[:, 0], rhs), -1.0, 1.0)
    sd = pmap.mass_slope(xi1) * np.sqrt(np.maximum(post_cov[:, 0, 0], 0.0))
    return pmap.mass(xi1), sd
