"""A seeded signal source for estimator tests that do not need the full vehicle simulator.

It drives the *true* linear base-excitation model of the paper's Eq. (1)-(2),

    m_s x'' + b_s x' + k_s x = -m_s zu''(t),     zs'' = zu'' + x'' ,

with a smooth unsprung acceleration zu''(t): band-limited Gaussian noise generated at
``oversample`` times the sample rate. The model is integrated exactly (first-order hold) on that
fine grid and then sampled every ``sample_time``, so the estimator sees what a continuous
system would give it, not a signal built to suit its own discretization.
"""

from __future__ import annotations

import numpy as np
from scipy import signal


def base_excitation_data(
    mass: float = 803.0,
    damping: float = 7000.0,
    stiffness: float = 63528.0,
    duration: float = 300.0,
    sample_time: float = 0.005,
    seed: int = 0,
    zu_std: float = 9.3,
    bandwidth_hz: float = 12.0,
    oversample: int = 8,
) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(zu_dd, zs_dd)``, each of shape ``(T,)`` [m/s^2], T = duration / sample_time."""
    rng = np.random.default_rng(seed)
    n = round(duration / sample_time)
    h = sample_time / oversample
    fine = n * oversample + 1
    # Band-limited input: 4th-order Butterworth low-pass of white noise, run forward and back
    # so it has no phase lag and no start-up transient worth speaking of.
    sos = signal.butter(4, bandwidth_hz, fs=1.0 / h, output="sos")
    u = signal.sosfiltfilt(sos, rng.standard_normal(fine + 2000))[1000 : 1000 + fine]
    u *= zu_std / np.std(u)
    # The transmissibility zs''/zu'' = (b s + k) / (m s^2 + b s + k) discretized on the fine
    # grid with a first-order hold: on a signal this smooth (bandwidth << 1/h) it is exact to
    # far below anything the estimator could resolve.
    num = [damping / mass, stiffness / mass]
    den = [1.0, damping / mass, stiffness / mass]
    bd, ad, _ = signal.cont2discrete((num, den), h, method="foh")
    zs_fine = signal.lfilter(np.ravel(bd), np.ravel(ad), u)
    return u[: n * oversample : oversample].copy(), zs_fine[: n * oversample : oversample].copy()
