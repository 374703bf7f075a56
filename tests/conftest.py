"""Shared fixtures."""

from can_mass._blas import limit_blas_threads

# Same single-threaded BLAS as the can-mass processes, and no oversubscription of CI's 2 cores.
limit_blas_threads()
