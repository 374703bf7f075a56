"""SIGINT, SIGTERM and SIGHUP end a service's loop cleanly (exit 0, state saved, bus shut down).

SIGHUP too (issue 11): its default action kills the process without a save, and a daemon
started from a terminal gets it when the terminal closes.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType

#: The signals that stop a service cleanly.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


@contextlib.contextmanager
def graceful_stop() -> Iterator[threading.Event]:
    """An event set on SIGINT, SIGTERM or SIGHUP while the block runs.

    The loop polls the event (or waits on it) and returns; its ``finally`` does the
    cleanup. Outside the main thread (where signals cannot be caught) the event is
    only set by whoever holds it.
    """
    stop = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return

    def handler(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = {sig: signal.signal(sig, handler) for sig in STOP_SIGNALS}
    try:
        yield stop
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
