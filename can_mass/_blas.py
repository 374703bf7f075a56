"""Keep BLAS single-threaded in can-mass processes.

The estimator multiplies small matrices (72 x 72 at S = 7) 200 times a second. A
multi-threaded BLAS spends more on waking its threads than on the product: measured
here, a (256, 74) x (74, 72) product took 55 us on one thread and 256 us on two.
Entry points call :func:`limit_blas_threads` before numpy is first imported; it only sets
defaults, so a user's own ``OPENBLAS_NUM_THREADS`` still wins.
"""

from __future__ import annotations

import os

_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def limit_blas_threads() -> None:
    for name in _VARIABLES:
        os.environ.setdefault(name, "1")
