"""The estimator core: pure numerics, no I/O, no clock, no bus."""
