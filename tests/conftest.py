"""Shared fixtures: single-threaded BLAS, and no test may leak a bus, a thread or a process."""

import threading
import time

import can.interfaces.virtual
import pytest

from can_mass._blas import limit_blas_threads

# Same single-threaded BLAS as the can-mass processes, and no oversubscription of CI's 2 cores.
limit_blas_threads()


@pytest.fixture(autouse=True)
def _no_leaked_buses_or_threads():
    """Like python-can's own conftest: every virtual channel is closed after a test."""
    threads_before = set(threading.enumerate())
    yield
    leaked = list(can.interfaces.virtual.channels)
    can.interfaces.virtual.channels.clear()  # do not cascade into the next test
    assert not leaked, f"test leaked virtual bus channels: {leaked}"
    # Threads a test started must be stopped by the test (servers, senders).
    deadline = time.monotonic() + 2.0
    while True:
        extra = [t for t in threading.enumerate() if t not in threads_before and t.is_alive()]
        if not extra or time.monotonic() > deadline:
            break
        time.sleep(0.02)
    assert not extra, f"test leaked threads: {[t.name for t in extra]}"
