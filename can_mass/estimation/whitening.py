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

The filter runs on blocks (20 samples) as :class:`can_mass.dsp.BlockFilter`: small matrix
products instead of a Python loop over the samples (no ``scipy.signal``, which the replay
start-up does not import).
"""

from __future__ import annotations

import math

import numpy as np

from .base import FloatArray


def whitening_filter(
    mass: float,
    damping: float,
    stiffness: float,
    ratio: float,
    sample_time: float,
) -> tuple[FloatArray, FloatArray]:
    """Discrete ``W = A / D`` by the bilinear transform: (numerator, denominator), 3 each,
    ``den[0] = 1``.

    Parameters: the nominal sprung mass [kg], linear damping [N*s/m] and spring rate [N/m]; the
    noise ratio ``r = sigma_u / sigma_s`` (0: ``W = 1``); the sample time [s]. A low-pass on
    ``W`` (15 or 25 Hz, tried) did not reduce the bias it adds on well-excited drives: that lies
    in the 2-10 Hz band, not above the wheel hop.
    """
    d2, d0 = mass, math.sqrt(1.0 + ratio**2) * stiffness
    # |D(jw)|^2 = d2^2 w^4 + (d1^2 - 2 d0 d2) w^2 + d0^2 matched to |A|^2 + r^2 |B|^2.
    d1 = math.sqrt((1.0 + ratio**2) * damping**2 - 2.0 * stiffness * mass + 2.0 * d2 * d0)
    return _bilinear((mass, damping, stiffness), (d2, d1, d0), sample_time)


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
