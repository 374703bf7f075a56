"""Exact sample-time discretization of a linear system driven by a sampled input.

For ``x' = A x + B u`` and samples ``u_k = u(k Ts)``, the returned matrices give

    x_{k+1} = Phi x_k + Gamma0 u_k + Gamma1 u_{k+1}

exactly, for an input that is held between samples:

* ``"foh"`` first-order (triangle) hold: ``u`` linear between ``u_k`` and ``u_{k+1}``.
  Unsprung acceleration is smooth at 200 Hz, so this is what it really does between
  samples; on noise-free data it removes the +4 % damping / +1 % mass bias a zero-order
  hold leaves (measured in tests/estimation/test_pce.py).
* ``"zoh"`` zero-order hold: ``u = u_k`` on the whole interval (``Gamma1 = 0``), the
  fixed-step choice of a Simulink model like the paper's; kept for comparison.

Both come from one matrix exponential of an augmented matrix (Franklin, Powell &
Workman, *Digital Control of Dynamic Systems*, Sec. 6.3).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from scipy.linalg import expm

from can_mass.errors import ConfigError

from .base import FloatArray, check_positive

Hold = Literal["foh", "zoh"]
HOLDS: tuple[str, ...] = ("foh", "zoh")


def discretize(
    a: FloatArray, b: FloatArray, sample_time: float, hold: str = "foh"
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Discretize ``x' = A x + B u`` (single input) at ``sample_time`` [s].

    Parameters
    ----------
    a : ndarray, shape (n, n)
    b : ndarray, shape (n,)
    sample_time : float
        ``Ts`` [s], > 0.
    hold : {"foh", "zoh"}

    Returns
    -------
    phi : ndarray, shape (n, n)
    gamma0, gamma1 : ndarray, shape (n,)
        Weights of ``u_k`` and ``u_{k+1}``.
    """
    check_positive("sample time", sample_time)
    if hold not in HOLDS:
        raise ConfigError(f"hold {hold!r} must be one of {HOLDS}")
    n = a.shape[0]
    if hold == "zoh":
        aug = np.zeros((n + 1, n + 1))
        aug[:n, :n] = a
        aug[:n, n] = b
        e = expm(aug * sample_time)
        return e[:n, :n], e[:n, n].copy(), np.zeros(n)
    # [[A, B, 0], [0, 0, 1/Ts], [0, 0, 0]]: the input's ramp rate enters as a second state.
    aug = np.zeros((n + 2, n + 2))
    aug[:n, :n] = a
    aug[:n, n] = b
    aug[n, n + 1] = 1.0 / sample_time
    e = expm(aug * sample_time)
    gamma_hold = e[:n, n]  # response to u_k held
    gamma_ramp = e[:n, n + 1]  # response to the ramp (u_{k+1} - u_k)
    return e[:n, :n], gamma_hold - gamma_ramp, gamma_ramp.copy()
