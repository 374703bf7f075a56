"""PCE-ML's collocation model rebuilt from its pieces, with the damping nodes linear or in log b.

:class:`can_mass.estimation.collocation.ParameterMap` fixes the damping nodes in ``log b``; to
measure that choice the model is rebuilt here from the package's public pieces (``Axis``,
``NodeBank``, ``tensor_value``, ``Sums``, ``global_minimum``) with either map, and measured in
two ways on the same drives:

* the **interpolation error** of the model output: the node outputs interpolated to the true
  parameters against the same discretized model simulated at the true parameters (relative
  rms): the collocation error alone, what the choice of nodes decides;
* the **mass bias** of the noise-free maximum-likelihood fit, once against that model at the
  true parameters (the interpolation's bias alone) and once against the simulator's sprung
  acceleration (interpolation plus the discretization's error, PCE-ML's model floor).

The fit here is the bare likelihood (no noise twins, windows or damper pooling): the model's
bias, not the estimator's.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from can_mass.estimation import PceMlConfig
from can_mass.estimation.collocation import Axis, NodeBank, ParameterMap, tensor_value
from can_mass.estimation.discretize import discretize
from can_mass.estimation.likelihood import Sums, global_minimum, minimize
from can_mass.sim import QuarterCarParams

FloatArray = NDArray[np.float64]
_TABLE_I = QuarterCarParams()


@dataclass(frozen=True)
class LinearDampingMap(ParameterMap):
    """``b = beta0 + beta1 xi`` [N*s/m]: damping nodes evenly spread in ``b`` itself (the fields
    keep their names; here they are the mid-range and half-range of ``b``)."""

    @classmethod
    def linear(
        cls, mass_domain: tuple[float, float], damping_domain: tuple[float, float]
    ) -> LinearDampingMap:
        log_map = ParameterMap.of(mass_domain, damping_domain)
        lo, hi = damping_domain
        return cls(log_map.mu0, log_map.mu1, 0.5 * (hi + lo), 0.5 * (hi - lo))

    def damping(self, xi: FloatArray) -> FloatArray:
        return np.asarray(self.beta0 + self.beta1 * np.asarray(xi))

    def xi_of_damping(self, b: FloatArray | float) -> FloatArray:
        return np.asarray((np.asarray(b) - self.beta0) / self.beta1)


def node_bank(nodes: tuple[int, int, int], spacing: str, ml: PceMlConfig) -> NodeBank:
    """The collocation model of ``ml``'s domain on a ``nodes`` grid, damping nodes ``"log"``
    (PCE-ML's) or ``"linear"`` in ``b``."""
    axes = tuple(Axis.gauss(n) for n in nodes)
    if spacing == "log":
        pmap = ParameterMap.of(ml.mass_domain, ml.damping_range)
    else:
        pmap = LinearDampingMap.linear(ml.mass_domain, ml.damping_range)
    return NodeBank(axes, pmap, ml.spring_stiffness, ml.sample_time)


@dataclass(frozen=True)
class Points:
    """Parameter points of the base-excitation model: steps (C or 1, 2, 2, 4, P) per damper
    branch and row ``[x, v]`` acting on ``[x, v, u_prev, u]``, and ``mu``, ``b_ext``, ``b_cmp``
    (C or 1, P)."""

    step: FloatArray
    mu: FloatArray
    b_ext: FloatArray
    b_cmp: FloatArray

    @classmethod
    def of_bank(cls, bank: NodeBank) -> Points:
        """Every node of ``bank``, shared by all drives."""
        step = bank.step.reshape(1, 2, 2, 4, bank.size)
        return cls(step, bank.mu[None], bank.b_ext[None], bank.b_cmp[None])

    @classmethod
    def truth(cls, masses: FloatArray, ml: PceMlConfig) -> Points:
        """Each drive's own true parameters (Table I's damper branches), one point per drive."""
        branches = (_TABLE_I.c_ext, _TABLE_I.c_cmp)
        steps = np.stack([[_exact_step(1.0 / m, b, ml) for b in branches] for m in masses])
        ones = np.ones((len(masses), 1))
        return cls(steps[..., None], 1.0 / masses[:, None], branches[0] * ones, branches[1] * ones)


def _exact_step(mu: float, b: float, ml: PceMlConfig) -> FloatArray:
    """``[[x], [v]]_new = S [x, v, u_prev, u]``, S (2, 4): paper Eq. (2) with one branch, exact
    under a first-order hold of ``zu''``."""
    a = np.array([[0.0, 1.0], [-ml.spring_stiffness * mu, -b * mu]])
    phi, g_prev, g_now = discretize(a, np.array([0.0, -1.0]), ml.sample_time, "foh")
    return np.column_stack([phi, g_prev, g_now])


def outputs(points: Points, ks: float, zu: FloatArray, block: int = 20) -> Iterator[FloatArray]:
    """Model outputs ``-mu (k_s x + F(v))`` of every point driven by each drive's ``zu''``
    (T, C), block by block: (C, B, P).

    Each step takes the branch of the velocity at its start (as PCE-ML does, without its
    optional crossing correction); the state starts at rest holding the first input.
    """
    count, size = zu.shape[1], points.step.shape[-1]
    step = np.broadcast_to(points.step, (count, *points.step.shape[1:]))
    work = np.zeros((count, 4, size))
    work[:, 3] = zu[0][:, None]
    states = np.empty((count, block, 2, size))
    for start in range(0, zu.shape[0], block):
        n = min(block, zu.shape[0] - start)
        for i in range(n):
            work[:, 2] = work[:, 3]
            work[:, 3] = zu[start + i][:, None]
            ext = work[:, 1:2] > 0.0
            both = np.einsum("cbjkq,ckq->bcjq", step, work)
            work[:, :2] = np.where(ext, both[0], both[1])
            states[:, i] = work[:, :2]
        x, v = states[:, :n, 0], states[:, :n, 1]
        damping = np.where(v > 0.0, points.b_ext[:, None], points.b_cmp[:, None])
        yield -points.mu[:, None] * (ks * x + damping * v)


@dataclass
class Measured:
    """What one pass of :func:`measure` found, per drive (C,)."""

    interp_rms: FloatArray  # rms(interpolated - true model) / rms(true model) [1]
    mass_own: FloatArray  # ML mass against the model at the true parameters [kg]
    mass_sim: FloatArray  # ML mass against the simulator's zs'' [kg]


def measure(
    bank: NodeBank, zu: FloatArray, zs: FloatArray, masses: FloatArray, ml: PceMlConfig
) -> Measured:
    """Interpolation error and noise-free ML masses of ``bank``'s model on drives (T, C).

    The first ``warmup_s`` (the nodes forgetting their start from rest) are left out of both.
    """
    count, block = zu.shape[1], 20
    xi_true = np.column_stack(
        [
            bank.pmap.xi_of_mass(masses),
            np.full(count, bank.pmap.xi_of_damping(_TABLE_I.c_ext)),
            np.full(count, bank.pmap.xi_of_damping(_TABLE_I.c_cmp)),
        ]
    )
    lagrange = tensor_value(bank.axes, xi_true)
    own, sim = Sums.zeros(count, bank.size), Sums.zeros(count, bank.size)
    sim.gram, sim.n = own.gram, own.n  # the same outputs: only the target differs
    err2, ref2 = np.zeros(count), np.zeros(count)
    warm = round(ml.warmup_s / ml.sample_time)
    pairs = zip(
        outputs(Points.of_bank(bank), bank.ks, zu, block),
        outputs(Points.truth(masses, ml), bank.ks, zu, block),
        strict=True,
    )
    for start, (y_all, truth_all) in zip(range(0, zu.shape[0], block), pairs, strict=True):
        keep = slice(max(0, warm - start), None)
        y, truth = y_all[:, keep], truth_all[:, keep, 0]
        if not y.shape[1]:
            continue
        z_sim = zs[start : start + y_all.shape[1]][keep].T
        err2 += ((np.einsum("cbq,cq->cb", y, lagrange) - truth) ** 2).sum(axis=1)
        ref2 += (truth**2).sum(axis=1)
        own.accumulate(y, truth, np.ones(truth.shape), np.zeros((count, bank.size)))
        sim.szz += np.einsum("cb,cb->c", z_sim, z_sim)
        sim.s += np.einsum("cbq,cb->cq", y, z_sim)
    return Measured(np.sqrt(err2 / ref2), _ml_mass(bank, own), _ml_mass(bank, sim))


def _ml_mass(bank: NodeBank, sums: Sums) -> FloatArray:
    """Mass [kg] at the global minimum of ``J`` (unclipped: the model's own bias)."""
    count = len(sums.szz)
    zero = np.zeros(count)
    fit = global_minimum(bank.axes, sums, zero, bank.xi, np.zeros((count, 3)))
    fit = minimize(bank.axes, sums, zero, fit.xi, 30)
    return np.asarray(bank.pmap.mass(fit.xi[:, 0]))
