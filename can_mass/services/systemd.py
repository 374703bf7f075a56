"""systemd's notify protocol (``sd_notify(3)``) without a dependency.

Under a unit with ``Type=notify`` systemd passes the path of a datagram socket in
``NOTIFY_SOCKET`` (a file path, or ``@name`` for the abstract namespace) and, with
``WatchdogSec=``, the watchdog interval in ``WATCHDOG_USEC`` (for the process in
``WATCHDOG_PID``, when that is set). The daemon sends ``READY=1`` once its bus is open
and its state is loaded, ``WATCHDOG=1`` from its receive loop at half the interval (so a
loop that hangs is restarted by systemd), ``STATUS=...`` lines for ``systemctl status``,
and ``STOPPING=1`` on its way out. Without ``NOTIFY_SOCKET`` every call does nothing.

Sending never raises and never blocks: a notify socket that has gone away, or whose
queue is full because nobody reads it, is logged once and the message dropped, and the
daemon estimates on (systemd itself then decides what to do about a missing watchdog).
A blocking send to a full queue would stop the receive loop, SIGTERM included.
"""

from __future__ import annotations

import logging
import os
import socket
from collections.abc import Mapping
from typing import Self

log = logging.getLogger(__name__)


def notify_address(value: str | None) -> str | None:
    """The socket address of a ``NOTIFY_SOCKET`` value; None when there is none to use.

    ``@name`` is the abstract namespace (a leading NUL byte on the wire); a path must be
    absolute. Other forms (``vsock:...`` of newer systemd versions) are not supported:
    they are logged and ignored.
    """
    if not value:
        return None
    if value.startswith("@"):
        return "\0" + value[1:]
    if value.startswith("/"):
        return value
    log.warning("NOTIFY_SOCKET %r is not a socket path or @name; not notifying systemd", value)
    return None


def watchdog_interval_s(environ: Mapping[str, str], pid: int | None = None) -> float | None:
    """The watchdog interval [s] systemd expects pings within; None without a watchdog.

    ``WATCHDOG_USEC`` in microseconds; ignored when ``WATCHDOG_PID`` names another
    process (the watchdog then belongs to it) or the value is not a positive integer.
    """
    usec = environ.get("WATCHDOG_USEC")
    if not usec:
        return None
    owner = environ.get("WATCHDOG_PID")
    if owner and owner != str(os.getpid() if pid is None else pid):
        return None
    try:
        value = int(usec)
    except ValueError:
        log.warning("WATCHDOG_USEC %r is not an integer; no watchdog pings", usec)
        return None
    return value / 1e6 if value > 0 else None


class SystemdNotifier:
    """Messages to systemd over ``NOTIFY_SOCKET``; inert when systemd did not ask for them.

    Parameters
    ----------
    environ : mapping, optional
        Where to read ``NOTIFY_SOCKET``, ``WATCHDOG_USEC`` and ``WATCHDOG_PID``
        (default :data:`os.environ`).
    """

    def __init__(self, environ: Mapping[str, str] | None = None) -> None:
        env = os.environ if environ is None else environ
        self.address = notify_address(env.get("NOTIFY_SOCKET"))
        #: The watchdog interval [s], or None; ping at least twice per interval.
        self.watchdog_s = watchdog_interval_s(env) if self.address is not None else None
        self._sock: socket.socket | None = None
        self._failed = False

    @property
    def enabled(self) -> bool:
        """True when systemd gave a notify socket."""
        return self.address is not None

    def notify(self, *assignments: str) -> bool:
        """Send ``KEY=value`` assignments in one datagram; True if it was sent."""
        if self.address is None or not assignments:
            return False
        payload = "\n".join(assignments).encode()
        try:
            if self._sock is None:
                self._sock = socket.socket(
                    socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC | socket.SOCK_NONBLOCK
                )
            self._sock.sendto(payload, self.address)
        except OSError as err:
            if not self._failed:
                log.warning("cannot notify systemd at %r: %s", self.address, err)
            self._failed = True
            return False
        self._failed = False
        return True

    def ready(self, status: str | None = None) -> bool:
        """``READY=1``: the bus is open and the state is loaded."""
        return self.notify("READY=1", *_status(status))

    def watchdog(self, now: float | None = None) -> bool:
        """``WATCHDOG=1``; ``now`` is ignored (the signature of a receive-loop callback)."""
        return self.notify("WATCHDOG=1")

    def status(self, text: str) -> bool:
        """``STATUS=text``: one line for ``systemctl status``."""
        return self.notify(*_status(text))

    def stopping(self) -> bool:
        """``STOPPING=1``: shutting down on purpose (SIGTERM, ``--duration``)."""
        return self.notify("STOPPING=1")

    def close(self) -> None:
        """Close the socket; safe to call twice."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _status(text: str | None) -> tuple[str, ...]:
    # One line: systemd takes the rest of the datagram after a newline as more assignments.
    return () if text is None else ("STATUS=" + " ".join(text.split()),)


__all__ = ["SystemdNotifier", "notify_address", "watchdog_interval_s"]
