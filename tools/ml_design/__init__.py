"""The measurements behind PCE-ML's design choices (can_mass/estimation/pce_ml.py and its modules).

Run from the repository root: ``python -m tools.compare_ml_methods [--quick] [--only NAME ...]
[--jobs N] [--redraw]`` (it writes docs/ml_design.md and docs/ml_design.json and prints every
table). Layout:

* :mod:`.config` -- one frozen size per experiment; ``FULL`` and ``QUICK``.
* :mod:`.drives` -- simulated four-corner drives, a vehicle with different front and rear
  dampers, an ISO 8608 sinusoid road on the simulator's quarter cars, PCE-ML run to marks.
* :mod:`.galerkin` -- the issue's cause-1 estimator: the paper's Galerkin system (S = 7) and the
  exact quadratic form of its output error over the 2-D prior, minimized globally.
* :mod:`.nodes` -- the collocation model's pieces rebuilt here, so that the damping nodes can be
  placed linearly in ``b`` (PCE-ML fixes them in ``log b``) and the interpolation measured alone.
* :mod:`.variants` -- the whole estimator with its damping nodes linear in ``b``.
* :mod:`.accuracy` -- every design variant on the same drives: one table per choice.
* :mod:`.experiments`, :mod:`.costs` -- the model alone, the noise bias over realizations,
  damper pooling, the per-sample costs.
* :mod:`.page` -- docs/ml_design.md from the stored numbers.

Nothing here is imported by can_mass: these are measurements of it.
"""

from can_mass._blas import limit_blas_threads

# Before numpy is first imported (why: can_mass/_blas.py).
limit_blas_threads()
