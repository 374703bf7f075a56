"""Shared fixtures: single-threaded BLAS, and no test may leak a bus, a thread or a process."""

import threading
import time

import can
import can.interfaces.virtual
import can.util
import pytest

from can_mass._blas import limit_blas_threads
from can_mass.testing import ProgressDeadline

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
    # Threads a test started must be stopped by the test (servers, senders). They may end
    # a little after: waited for while they go on ending, 2 s without one ending is a leak.
    stalled = ProgressDeadline(2.0)
    while True:
        extra = [t for t in threading.enumerate() if t not in threads_before and t.is_alive()]
        if not extra or stalled.expired(len(extra)):
            break
        time.sleep(0.02)
    assert not extra, f"test leaked threads: {[t.name for t in extra]}"


@pytest.fixture(scope="session")
def frames():
    """The SuspAccel frames of a 125 s four-corner drive (tests.support.drive), read-only."""
    from tests.support import drive  # noqa: PLC0415  (only the tests that need it pay)

    return tuple(drive(duration=125.0))


@pytest.fixture(scope="session")
def drive_log(frames, tmp_path_factory):
    """:func:`frames` written to a candump log."""
    from can_mass.wire.logs import write_log  # noqa: PLC0415

    path = tmp_path_factory.mktemp("logs") / "drive.log"
    write_log(path, frames)
    return path


@pytest.fixture
def no_ambient_can_config(monkeypatch, tmp_path):
    """The developer's ~/.canrc or CAN_* variables must not change a test."""
    for var in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_BITRATE", "CAN_CONFIG"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr(can.util, "CONFIG_FILES", [str(tmp_path / "no-such-can.conf")])
    monkeypatch.setattr(can, "rc", {})
