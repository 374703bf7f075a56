"""The prewhitening filter of the output-error likelihood (generalized least squares).

At the true parameters the residual of the base-excitation model is not white: the measured
unsprung acceleration carries sensor noise ``n_u`` that the model passes to its output, so

    e = zs'' - zs''_hat = n_s - G(s) n_u,    G(s) = (b s + k) / (m s^2 + b s + k),

the sprung channel's own noise ``n_s`` plus the input noise through the quarter car's
transmissibility (paper Eq. 1). Its spectrum is ``sigma_s^2 + sigma_u^2 |G|^2``: up to several
times the white floor around the body resonance (~1-1.5 Hz), exactly where the data are weak
at low speed. Least squares on that coloured residual is unbiased (with the errors-in-variables
term of :mod:`.likelihood`) but not efficient. Filtering the measurement and every model output
by the same fixed minimum-phase ``W = A / D``, with

    A(s) = m s^2 + b s + k,    |D(jw)|^2 = |A(jw)|^2 + r^2 |b jw + k|^2,

makes the residual ``W e`` white for ``r = sigma_u / sigma_s`` at the nominal (m, b): the
maximum-likelihood weighting. It leaves the likelihood an exact quadratic form (the filter is
linear and the same for all nodes), so nothing else changes; the filter's two states are part of
the node filters (restarted with them, not saved).

Measured (``python -m tools.compare_ml_methods``, docs/ml_design.md): at 1.5 m/s the worst of 80
corner-runs at 30 s falls from 3.6 % to 2.1 % with ``r = 1.5``; at 8 m/s, where the model's own
error dominates, it moves the mean bias by about -0.05 points.

The filter runs on blocks (20 samples): the outputs of a block and the state after it are two
small matrix products with the block's impulse-response (Toeplitz) matrix, instead of a Python
loop over the samples (no ``scipy.signal``, which the replay start-up does not import).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .base import FloatArray


def whitening_filter(
    mass: float,
    damping: float,
    stiffness: float,
    ratio: float,
    sample_time: float,
    cutoff: float = 0.0,
) -> tuple[FloatArray, FloatArray]:
    """Discrete ``W = A / D``, times a 2nd-order Butterworth low-pass at ``cutoff`` [Hz] if it
    is positive, by the bilinear transform: (numerator, denominator), ``den[0] = 1``.

    Parameters: the nominal sprung mass [kg], linear damping [N*s/m] and spring rate [N/m]; the
    noise ratio ``r = sigma_u / sigma_s`` (0: ``W = 1``); the sample time [s]. The low-pass
    keeps ``W`` from weighting the band above the wheel hop, where the sampled model's own error
    (the input's hold between samples) grows and the body carries little information.
    """
    d2, d0 = mass, math.sqrt(1.0 + ratio**2) * stiffness
    # |D(jw)|^2 = d2^2 w^4 + (d1^2 - 2 d0 d2) w^2 + d0^2 matched to |A|^2 + r^2 |B|^2.
    d1 = math.sqrt((1.0 + ratio**2) * damping**2 - 2.0 * stiffness * mass + 2.0 * d2 * d0)
    num, den = _bilinear((mass, damping, stiffness), (d2, d1, d0), sample_time)
    if cutoff > 0.0:
        # Pre-warped, so that the -3 dB point is at ``cutoff`` after the transform.
        wc = 2.0 / sample_time * math.tan(math.pi * cutoff * sample_time)
        low_pass = (0.0, 0.0, wc * wc), (1.0, math.sqrt(2.0) * wc, wc * wc)
        lp_num, lp_den = _bilinear(*low_pass, sample_time)
        num, den = np.convolve(num, lp_num), np.convolve(den, lp_den)
    return num, den


def _bilinear(
    num: tuple[float, float, float], den: tuple[float, float, float], sample_time: float
) -> tuple[FloatArray, FloatArray]:
    """Second-order ``(n2 s^2 + n1 s + n0) / (d2 s^2 + d1 s + d0)`` with ``s = K (z-1)/(z+1)``,
    ``K = 2 / Ts``; coefficients of ``z^0, z^-1, z^-2``."""
    k = 2.0 / sample_time

    def poly(c: tuple[float, float, float]) -> FloatArray:
        c2, c1, c0 = c[0] * k * k, c[1] * k, c[2]
        return np.array([c2 + c1 + c0, 2.0 * (c0 - c2), c2 - c1 + c0])

    b, a = poly(num), poly(den)
    return b / a[0], a / a[0]


@dataclass(frozen=True)
class BlockFilter:
    """A linear filter applied to blocks of up to ``length`` samples along axis 1 of
    ``(count, n, M)``.

    The transposed direct form's state ``x`` (``order`` values per channel) follows
    ``y_k = b0 u_k + x_1``, ``x' = F x + g u_k``; over a block of ``n`` samples
    ``y = T_n u + O_n x0`` and ``x_n = P_n x0 + S_n u``, all four matrices precomputed.
    """

    toeplitz: FloatArray  # (L, L): T[k, j] = impulse response at k - j
    observe: FloatArray  # (L, order): row k = C F^k
    carry: tuple[FloatArray, ...]  # per n: (order, order + n) = [F^n, F^(n-1-j) g]

    @classmethod
    def of(cls, num: FloatArray, den: FloatArray, length: int) -> BlockFilter:
        order = len(den) - 1
        f = np.zeros((order, order))
        f[:, 0] = -np.asarray(den[1:])
        f[:-1, 1:] = np.eye(order - 1)
        g = np.asarray(num[1:]) - np.asarray(den[1:]) * num[0]
        c = np.eye(order)[0]
        powers = [np.eye(order)]
        for _ in range(length):
            powers.append(f @ powers[-1])
        impulse = np.array([num[0]] + [c @ powers[i] @ g for i in range(length - 1)])
        idx = np.arange(length)
        lag = idx[:, None] - idx[None, :]
        toeplitz = np.where(lag >= 0, impulse[np.clip(lag, 0, None)], 0.0)
        observe = np.array([c @ powers[i] for i in range(length)])
        carry = tuple(
            np.hstack([powers[n]] + [(powers[n - 1 - j] @ g)[:, None] for j in range(n)])
            for n in range(length + 1)
        )
        return cls(toeplitz, observe, carry)

    @property
    def order(self) -> int:
        return int(self.observe.shape[1])

    def apply(self, u: FloatArray, state: FloatArray) -> FloatArray:
        """Filter ``u`` (count, n, M) from ``state`` (count, order, M); ``state`` is updated in
        place to the end of the block. Returns the filtered (count, n, M)."""
        n = u.shape[1]
        out = np.matmul(self.toeplitz[:n, :n], u)
        out += np.matmul(self.observe[:n], state)
        carry = self.carry[n]
        k = self.order
        state[...] = np.matmul(carry[:, :k], state) + np.matmul(carry[:, k:], u)
        return np.asarray(out)
