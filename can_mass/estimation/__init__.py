"""The estimator core: pure numerics, no I/O, no clock, no bus.

* :mod:`.chaos` — 2-D Legendre polynomial chaos, Galerkin matrices, ``A_DET``/``B_DET``
  (paper Section II.B-C, Eqs. 4-5).
* :mod:`.discretize` — exact first/zero-order-hold discretization at the sample time.
* :mod:`.pce` — the paper's estimator: PCE filter + MIT rule (Section II.D), batched.
* :mod:`.rls` — the base-excitation RLS baseline of the paper's Fig. 10 (its ref. [1]).
* :mod:`.ekf` — a joint extended Kalman filter on the same model, the usual alternative.

All three share one batched interface (``step``, ``run``, ``reset``, ``mass``,
``damping``, ``mass_std``), so they compare run for run.
"""

from .base import EstimateRun
from .ekf import EkfConfig, EkfEstimator
from .pce import PceConfig, PceEstimator
from .rls import RlsConfig, RlsEstimator

__all__ = [
    "EkfConfig",
    "EkfEstimator",
    "EstimateRun",
    "PceConfig",
    "PceEstimator",
    "RlsConfig",
    "RlsEstimator",
]
