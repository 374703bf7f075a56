"""The estimator core: pure numerics, no I/O, no clock, no bus.

* :mod:`.chaos` — 2-D Legendre polynomial chaos, Galerkin matrices, ``A_DET``/``B_DET``
  (paper Section II.B-C, Eqs. 4-5).
* :mod:`.discretize` — exact first/zero-order-hold discretization at the sample time.
* :mod:`.pce` — the paper's estimator: PCE filter + MIT rule (Section II.D), batched.
"""

from .base import EstimateRun
from .pce import PceConfig, PceEstimator

__all__ = ["EstimateRun", "PceConfig", "PceEstimator"]
