"""The estimator core: pure numerics, no I/O, no clock, no bus.

* :mod:`.base` — the :class:`Estimator` protocol every estimator follows, the one shared
  ``step``/``run`` loop (:class:`BatchEstimator`), input and saved-state checks.
* :mod:`.chaos` — 2-D Legendre polynomial chaos, Galerkin matrices, ``A_DET``/``B_DET``
  (paper Section II.B-C, Eqs. 4-5).
* :mod:`.discretize` — exact first/zero-order-hold discretization at the sample time.
* :mod:`.pce` — the paper's estimator: PCE filter + MIT rule (Section II.D), batched.
* :mod:`.rls` — the base-excitation RLS baseline of the paper's Fig. 10 (its ref. [1]).
* :mod:`.ekf` — a joint extended Kalman filter on the same model, the usual alternative.
* :mod:`.pce_ml` — the default: the paper's model and chaos, with the damper's two branches,
  estimated by the exact global maximum likelihood instead of the MIT rule; built on
  :mod:`.collocation` (the non-intrusive chaos of the nonlinear model), :mod:`.likelihood`
  (the quadratic form and its global minimum) and :mod:`.confidence` (the sandwich 1-sigma,
  damper pooling across corners).

All of them run ``count`` estimators as one batch behind the same interface (``step``,
``run``, ``reset``, ``restart_filter``, ``mass``, ``damping``, ``mass_std``, ``converged``,
``state_dict``), so they compare run for run and plug into the same pipeline.
"""

from .base import BatchEstimator, EstimateRun, Estimator
from .ekf import EkfConfig, EkfEstimator
from .methods import DEFAULT_METHOD, METHODS, describe, estimator_for, method_of
from .pce import PceConfig, PceEstimator
from .pce_ml import PceMlConfig, PceMlEstimator
from .rls import RlsConfig, RlsEstimator

__all__ = [
    "DEFAULT_METHOD",
    "METHODS",
    "BatchEstimator",
    "EkfConfig",
    "EkfEstimator",
    "EstimateRun",
    "Estimator",
    "PceConfig",
    "PceEstimator",
    "PceMlConfig",
    "PceMlEstimator",
    "RlsConfig",
    "RlsEstimator",
    "describe",
    "estimator_for",
    "method_of",
]
