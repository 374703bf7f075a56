"""Digital filters shared by the simulator and the estimators: one biquad step, and a
filter of any order applied to whole blocks of samples.

A second-order section ``(b0, b1, b2, a1, a2)`` (``a0 == 1``) runs in transposed direct
form II, the form :func:`scipy.signal.sosfilt` uses, with two state values per section:

    y      = b0 x + z0
    z0_new = b1 x - a1 y + z1
    z1_new = b2 x - a2 y

The step is elementwise, so ``x`` may be an array of any shape (a batch of channels) and
the state carries that shape after its leading 2. Neutral ground: :mod:`can_mass.sim`
(the anti-alias filter) and :mod:`can_mass.estimation` (the RLS high-pass, PCE-ML's
whitening filter) import it, and it imports neither.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from can_mass.errors import ConfigError

FloatArray = NDArray[np.float64]

#: One second-order section ``(b0, b1, b2, a1, a2)``, normalized so that ``a0 == 1``.
Biquad = tuple[float, float, float, float, float]


def biquad_from_ba(b: ArrayLike, a: ArrayLike) -> Biquad:
    """A section from numerator ``b`` and denominator ``a`` (3 coefficients each).

    The coefficients are divided by ``a[0]``; :func:`scipy.signal.butter` already
    returns ``a[0] == 1``, for which the values are unchanged.
    """
    bb = np.asarray(b, dtype=np.float64)
    aa = np.asarray(a, dtype=np.float64)
    if bb.shape != (3,) or aa.shape != (3,) or aa[0] == 0.0:
        raise ConfigError(
            f"a biquad needs b and a of 3 coefficients with a[0] != 0, got {b!r}, {a!r}"
        )
    if aa[0] != 1.0:
        bb, aa = bb / aa[0], aa / aa[0]
    return (float(bb[0]), float(bb[1]), float(bb[2]), float(aa[1]), float(aa[2]))


def biquads_from_sos(sos: ArrayLike) -> tuple[Biquad, ...]:
    """Sections from scipy's ``sos`` array, shape (n_sections, 6) ``[b0 b1 b2 a0 a1 a2]``."""
    arr = np.asarray(sos, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 6:
        raise ConfigError(f"sos has shape {arr.shape}, expected (n_sections, 6)")
    return tuple(biquad_from_ba(row[:3], row[3:]) for row in arr)


def biquad_step(section: Biquad, state: FloatArray, x: FloatArray) -> FloatArray:
    """One sample through one section; updates ``state`` in place.

    Parameters
    ----------
    section : Biquad
        ``(b0, b1, b2, a1, a2)``.
    state : ndarray, shape (2, *x.shape)
        Transposed-direct-form-II state ``(z0, z1)``; zeros = at rest.
    x : ndarray
        Input sample(s).

    Returns
    -------
    ndarray, shape of ``x``
        Output sample(s).
    """
    b0, b1, b2, a1, a2 = section
    y: FloatArray = b0 * x + state[0]
    state[0] = b1 * x - a1 * y + state[1]
    state[1] = b2 * x - a2 * y
    return y


def sos_step(sections: Sequence[Biquad], state: FloatArray, x: FloatArray) -> FloatArray:
    """One sample through a cascade of sections; ``state`` has shape (n_sections, 2, *x.shape)."""
    for i, section in enumerate(sections):
        x = biquad_step(section, state[i], x)
    return x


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
