"""The estimators compared on the page: one registry, from which every table and figure is made.

To add an estimator to every table (CPU, summary, calibration, Monte Carlo, load change)
and every comparison figure (Fig. 11, Monte Carlo, load change), add one line to
:func:`registry`, as PCE-ML, the default estimator, was added.

A factory takes the batch size N and returns an object with ``run(zu_dd, zs_dd)`` giving
``.mass``, ``.damping``, ``.mass_std`` (T, N), and ``count``, ``reset()``, ``step()`` for
the CPU table: the interface every estimator in can_mass.estimation has.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike
from scipy import signal

from can_mass import estimation as est

from .metrics import EstimateLike


class Estimator(Protocol):
    """The batched interface of can_mass.estimation, as far as the page uses it."""

    count: int

    def reset(self) -> None: ...

    def step(self, zu_dd: Any, zs_dd: Any) -> None: ...

    def run(self, zu_dd: ArrayLike, zs_dd: ArrayLike) -> EstimateLike: ...


@dataclass(frozen=True)
class Spec:
    """One compared estimator.

    Attributes
    ----------
    name : str
        Its row in every table.
    label : str
        Legend and prose.
    color : str
        Matplotlib colour ("C0".."C9") in every figure.
    make : callable
        ``make(count)`` builds ``count`` estimators.
    plotted : bool
        Drawn in the comparison figures (the RLS variants that only explain the RLS's bias
        stay in the tables).
    """

    name: str
    label: str
    color: str
    make: Callable[[int], Estimator]
    plotted: bool = True


def registry(rls: RlsChoice, wide: RlsChoice) -> tuple[Spec, ...]:
    """Every compared estimator, in table order.

    ``rls`` is the RLS the tuning sweep chose; ``wide`` the RLS defaults with the widened
    reporting range (what the least squares gives, not its clamp).
    """
    clamped = RlsChoice(est.RlsConfig())
    return (
        Spec("PCE-ML", "PCE-ML (defaults)", "C4", partial(est.PceMlEstimator, est.PceMlConfig())),
        Spec("PCE", "PCE (S=7, gamma 0.1)", "C0", partial(est.PceEstimator, est.PceConfig())),
        Spec("RLS (chosen)", f"RLS ({rls.label()})", "C1", rls.make),
        Spec("RLS (defaults)", "RLS (RlsConfig defaults)", "C3", clamped.make, plotted=False),
        Spec(
            "RLS (defaults, unclamped)", "RLS (defaults, unclamped)", "C5", wide.make, plotted=False
        ),
        Spec("EKF", "EKF (EkfConfig defaults)", "C2", partial(est.EkfEstimator, est.EkfConfig())),
    )


@dataclass(frozen=True)
class RlsChoice:
    """RLS settings, with an optional low-pass prefilter on both accelerations."""

    config: est.RlsConfig
    prefilter: float | None = None

    def label(self) -> str:
        c = self.config
        pre = f", low-pass {self.prefilter:g} Hz" if self.prefilter else ""
        return (
            f"high-pass {c.highpass_hz:g} Hz order {c.highpass_order}, lambda {c.forgetting:g}{pre}"
        )

    def make(self, count: int) -> Estimator:
        if self.prefilter is None:
            return est.RlsEstimator(self.config, count=count)
        return PrefilteredRls(self.config, self.prefilter, count=count)

    def widened(self, mass: tuple[float, float], damping: tuple[float, float]) -> RlsChoice:
        """The same settings reporting over ``mass``, ``damping`` instead of the clamp."""
        return replace(self, config=replace(self.config, mass_range=mass, damping_range=damping))

    def as_json(self) -> dict[str, Any]:
        c = self.config
        return {
            "highpass_hz": c.highpass_hz,
            "highpass_order": c.highpass_order,
            "forgetting": c.forgetting,
            "prefilter_hz": self.prefilter,
            "label": self.label(),
        }


class PrefilteredRls:
    """RLS fed through the same causal 2nd-order Butterworth low-pass on both accelerations.

    Not part of :class:`RlsConfig`: a variant tried by this tool. The filter is linear and
    time invariant, so for a linear damper the filtered signals satisfy the same force
    balance; it removes sensor noise above the cut-off before it enters the regressor.
    """

    def __init__(self, config: est.RlsConfig, cutoff_hz: float, count: int = 1) -> None:
        self.count = count
        self.inner = est.RlsEstimator(config, count=count)
        self.sos = signal.butter(2, cutoff_hz, fs=1.0 / config.sample_time, output="sos")
        # Filter state for stepping: (sections, channel zu/zs, count, 2).
        self._zi = np.zeros((self.sos.shape[0], 2, count, 2))

    def reset(self) -> None:
        self.inner.reset()
        self._zi[:] = 0.0

    def step(self, zu_dd: Any, zs_dd: Any) -> None:
        x = np.empty((2, self.count, 1))
        x[0, :, 0] = zu_dd
        x[1, :, 0] = zs_dd
        y, self._zi = signal.sosfilt(self.sos, x, axis=-1, zi=self._zi)
        self.inner.step(y[0, :, 0], y[1, :, 0])

    def run(self, zu_dd: ArrayLike, zs_dd: ArrayLike) -> EstimateLike:
        zu = np.asarray(zu_dd, dtype=np.float64)
        zi = np.zeros((self.sos.shape[0], 2, zu.shape[1]))
        fu, _ = signal.sosfilt(self.sos, zu, axis=0, zi=zi)
        fs, _ = signal.sosfilt(self.sos, np.asarray(zs_dd, dtype=np.float64), axis=0, zi=zi)
        return self.inner.run(fu, fs)
