"""Opening and closing CAN buses through python-can's own configuration.

Buses are opened through python-can's own configuration (:func:`can.Bus` and
:func:`can.util.load_config`): explicit arguments first, then ``CAN_INTERFACE``
/ ``CAN_CHANNEL`` / ``CAN_BITRATE`` / ``CAN_CONFIG`` from the environment, then a
python-can config file (``~/.canrc``, ``~/can.conf``, ``/etc/can.conf``, or the
file given with ``--bus-config``). Nothing here invents another configuration; the
command-line options are python-can's own too (:mod:`can_mass.commands._options`).

Three ways to a bus:

* ``--interface socketcan --channel vcan0`` on Linux with the vcan module
  (tools/vcan-up.sh creates vcan0);
* ``--interface remote --channel ws://127.0.0.1:54701/`` across processes on
  any machine, served by ``can-mass bus``
  (:class:`~can_mass.services.bus_server.RemoteBusServer`);
* ``interface="virtual"`` inside one process (tests).

A dead python-can-remote server raises ``can_remote.websocket.WebsocketClosed``, which
is not a :class:`can.CanError`: catch :data:`BUS_FAULTS` around ``recv``/``send`` (the
receive loop of :mod:`can_mass.services.receive` does).
"""

from __future__ import annotations

import errno
import http.client
import logging
import threading
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import can

from can_mass.errors import BusError, ConfigError
from can_mass.wire.remote import buffer_remote_bus

log = logging.getLogger(__name__)

#: TCP port of the loopback remote bus (python-can-remote's default).
DEFAULT_REMOTE_PORT = 54701
#: The only address the remote bus server listens on.
LOOPBACK_HOST = "127.0.0.1"
#: Channel of the ``remote`` interface for the default server.
DEFAULT_REMOTE_URL = f"ws://{LOOPBACK_HOST}:{DEFAULT_REMOTE_PORT}/"


def _websocket_closed() -> tuple[type[BaseException], ...]:
    try:
        from can_remote.websocket import WebsocketClosed  # noqa: PLC0415  (optional extra)
    except ImportError:
        return ()
    return (WebsocketClosed,)


#: Exceptions meaning "the bus failed" from ``recv``/``send``/``shutdown`` of any
#: interface used here, including the remote interface's WebsocketClosed.
BUS_FAULTS: tuple[type[BaseException], ...] = (can.CanError, OSError, *_websocket_closed())

# What opening a bus can raise for a reason outside the program: a missing or
# unknown interface, a refused connection, a handshake that is not a websocket.
_OPEN_FAULTS: tuple[type[BaseException], ...] = (
    *BUS_FAULTS,
    ImportError,
    NotImplementedError,
    ValueError,
    AssertionError,  # can_remote asserts on a non-websocket HTTP response
    http.client.HTTPException,
)


# Shutting down a remote bus whose server died can also raise ValueError
# (select() on a socket can_remote has already closed).
_CLOSE_FAULTS: tuple[type[BaseException], ...] = (*BUS_FAULTS, ValueError)


#: python-can's filter: ``{"can_id": ..., "can_mask": ..., "extended": ...}``.
CanFilter = dict[str, Any]
#: The flag python-can's ``--filter ID~MASK`` sets in ``can_id`` (SocketCAN's CAN_INV_FILTER).
CAN_INV_FILTER = 0x2000_0000
#: A filter no frame passes, for a process that only sends (``simulate``, ``command``):
#: no 11-bit ID has bit 11 set. python-can takes an empty list as "every frame", and on
#: SocketCAN a socket that is never read would still fill with every frame on the bus.
NO_FRAMES: list[CanFilter] = [{"can_id": 0x800, "can_mask": 0x800, "extended": False}]


def exact_filters(ids: Iterable[int], extended: bool = False) -> list[CanFilter]:
    """python-can filters that pass exactly ``ids`` (11-bit unless ``extended``)."""
    mask = 0x1FFF_FFFF if extended else 0x7FF
    return [{"can_id": fid, "can_mask": mask, "extended": extended} for fid in ids]


def narrowed_filters(own: list[CanFilter], user: list[CanFilter] | None) -> list[CanFilter]:
    """The filters that pass a frame only when one of ``own`` and one of ``user`` pass it.

    ``own`` are the IDs a process consumes; ``user`` is a person's ``--filter``, which
    narrows them (none: ``own`` as they are). Each pair intersects to one mask filter
    or to nothing; ConfigError when nothing is left, or for an inverted (``~``) filter,
    whose intersection no mask filter expresses.
    """
    if not user or own == NO_FRAMES:
        return list(own)
    out: list[CanFilter] = []
    for u in user:
        if u["can_id"] & CAN_INV_FILTER:
            raise ConfigError(
                "--filter with ~ (an inverted filter) cannot narrow the IDs can-mass takes; "
                "give <can_id>:<can_mask> filters"
            )
        for o in own:
            both = _intersection(o, u)
            if both is not None and both not in out:
                out.append(both)
    if not out:
        given = " ".join(f"{f['can_id']:X}:{f['can_mask']:X}" for f in user)
        wanted = ", ".join(f"0x{f['can_id']:X}" for f in own)
        raise ConfigError(f"--filter {given} passes none of the frames taken here ({wanted})")
    return out


def _intersection(a: CanFilter, b: CanFilter) -> CanFilter | None:
    ext_a, ext_b = a.get("extended"), b.get("extended")
    if ext_a is not None and ext_b is not None and ext_a != ext_b:
        return None
    common = a["can_mask"] & b["can_mask"]
    if (a["can_id"] ^ b["can_id"]) & common:
        return None
    both: CanFilter = {
        "can_id": (a["can_id"] & a["can_mask"]) | (b["can_id"] & b["can_mask"]),
        "can_mask": a["can_mask"] | b["can_mask"],
    }
    extended = ext_a if ext_a is not None else ext_b
    if extended is not None:
        both["extended"] = extended
    return both


def one_line(err: BaseException) -> str:
    """The first line of an exception's message, or its type's name when it has none."""
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def describe_bus(interface: object, channel: object) -> str:
    """``interface 'remote', channel 'ws://...'`` for messages."""
    return f"interface {interface!r}, channel {channel!r}"


def resolve_bus_config(
    interface: str | None = None,
    channel: object = None,
    *,
    config_file: str | None = None,
    context: str | None = None,
    **kwargs: Any,
) -> dict[str, Any]:
    """The configuration python-can would use: arguments > environment > config file.

    Adds the default remote URL when the interface is ``remote`` and no channel
    was found.

    Raises
    ------
    BusError
        If the config file does not exist, no interface is configured or it is unknown.
    """
    if config_file is not None and not Path(config_file).is_file():
        state = "is not a file" if Path(config_file).exists() else "not found"
        raise BusError(f"bus config file {config_file} {state}")
    given = {k: v for k, v in kwargs.items() if v is not None}
    if interface is not None:
        given["interface"] = interface
    if channel is not None:
        given["channel"] = channel
    try:
        config = dict(can.util.load_config(path=config_file, config=given, context=context))
    except (ValueError, NotImplementedError, can.CanError) as err:
        if 'type "None"' in str(err):  # python-can's wording when nothing names an interface
            raise BusError(
                "no CAN interface configured: give --interface (e.g. remote, socketcan, "
                "virtual), set CAN_INTERFACE, or write a python-can config file"
            ) from err
        where = describe_bus(given.get("interface"), given.get("channel"))
        hint = ""
        if given.get("interface") == "remote":  # the interface comes with python-can-remote
            hint = " (install python-can-remote: pip install 'can-mass[remote]')"
        raise BusError(f"cannot configure CAN bus ({where}): {one_line(err)}{hint}") from err
    if config["interface"] == "remote" and config.get("channel") is None:
        config["channel"] = DEFAULT_REMOTE_URL
    return config


#: Interfaces whose ``can_filters`` are applied before the process: by the kernel
#: (SocketCAN), or by the loopback bus server (``remote``: the filters go in the bus
#: request, :mod:`~can_mass.services.bus_server` applies them), so that a process never
#: sees the frames it does not take. python-can's ``remote`` client does not filter
#: again on its side.
FILTERED_AT_SOURCE = frozenset({"socketcan", "remote"})
#: Seconds of the first wait between two tries to open a bus; it doubles up to
#: :data:`RETRY_MAX_S`.
RETRY_FIRST_S = 0.1
#: Longest wait [s] between two tries to open a bus.
RETRY_MAX_S = 2.0


def open_bus(
    interface: str | None = None,
    channel: object = None,
    *,
    config_file: str | None = None,
    context: str | None = None,
    consumes: list[CanFilter] | None = None,
    **kwargs: Any,
) -> can.BusABC:
    """Open a CAN bus with python-can's configuration layering (over 50 lines: the docstring).

    Parameters
    ----------
    interface, channel
        As for :func:`can.Bus`; None lets the environment / config file decide.
    config_file
        A python-can config file to read instead of the default locations.
    context
        Section of the config file (python-can's ``config_context``).
    consumes
        The frames the process takes (python-can filters), narrowed by the configured
        ``can_filters`` (a ``--filter``; :func:`narrowed_filters`). Given to the bus on
        :data:`FILTERED_AT_SOURCE` interfaces only: elsewhere python-can filters in Python,
        in ``recv``, and its ``recv(timeout=0)`` then returns None at the first frame it
        drops, with frames still queued behind it, so a receive loop that drains the
        queue would stop at every foreign frame and fall behind on a busy bus (``python
        tools/bench_daemon.py``); there the frame checker drops foreign IDs instead.
    **kwargs
        Interface options (``bitrate``, ``receive_own_messages``, ...); None values
        are dropped so CLI defaults do not override the configuration.

    Returns
    -------
    can.BusABC
        Shut it down with :func:`close_bus` (or use it as a context manager).

    Raises
    ------
    BusError
        One line naming interface and channel: no interface, an unknown or
        uninstalled interface, a device that does not exist, a refused
        connection (remote: is ``can-mass bus`` running?).
    """
    config = resolve_bus_config(
        interface, channel, config_file=config_file, context=context, **kwargs
    )
    if consumes is not None:
        wanted = narrowed_filters(consumes, config.get("can_filters"))
        if config["interface"] in FILTERED_AT_SOURCE:
            config["can_filters"] = wanted
    where = describe_bus(config.get("interface"), config.get("channel"))
    try:
        bus = can.Bus(ignore_config=True, **config)
    except _OPEN_FAULTS as err:
        raise BusError(
            f"cannot open CAN bus ({where}): {one_line(err)}{_open_hint(config, err)}"
        ) from err
    # remote: python-can-remote's reads and masking cost more than the node (wire/remote.py).
    return buffer_remote_bus(bus) if config["interface"] == "remote" else bus


def open_bus_waiting(
    opener: Callable[[], can.BusABC],
    timeout_s: float | None,
    *,
    stop: threading.Event | None = None,
    on_wait: Callable[[BusError, float | None], object] | None = None,
) -> can.BusABC:
    """``opener()``, tried again with back-off while the bus is not there yet.

    A bus server slow to start (``can-mass bus &`` then a client, on a loaded machine)
    or restarting refuses connections for a while: :func:`retryable` failures are tried
    again after :data:`RETRY_FIRST_S`, doubling up to :data:`RETRY_MAX_S`, until
    ``timeout_s`` [s] has passed (None: until ``stop`` is set). Any other failure, and
    the last one, is raised.

    Parameters
    ----------
    opener
        Opens the bus (:func:`open_bus` with its arguments); raises BusError.
    timeout_s
        Longest wait [s]; 0: one try; None: no bound.
    stop
        Set: give up at once (a SIGTERM while waiting), raising the last failure.
    on_wait
        Called once, at the first retryable failure, with it and ``timeout_s``: so
        that the program says it waits.
    """
    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    pause = RETRY_FIRST_S
    told = False
    while True:
        try:
            return opener()
        except BusError as err:
            left = None if deadline is None else deadline - time.monotonic()
            if not retryable(err) or (left is not None and left <= 0):
                raise
            if stop is not None and stop.is_set():
                raise
            if not told and on_wait is not None:
                on_wait(err, timeout_s)
            told = True
            wait = pause if left is None else min(pause, left)
            if stop is not None:
                stop.wait(wait)
            else:
                time.sleep(wait)
            pause = min(2 * pause, RETRY_MAX_S)


#: errno values of a bus that may come: a server not listening yet, or one that went
#: away, a network interface not up yet.
_TRANSIENT_ERRNOS = frozenset(
    {errno.ECONNREFUSED, errno.ECONNRESET, errno.ECONNABORTED, errno.ENETDOWN, errno.ENODEV}
)


def retryable(err: BaseException) -> bool:
    """True when opening a bus failed for a reason that may pass: the connection was
    refused or reset, the interface is not up (in ``err`` or what it was raised from)."""
    seen: BaseException | None = err
    for _ in range(8):  # an exception's chain, bounded
        if seen is None:
            return False
        if isinstance(seen, OSError) and seen.errno in _TRANSIENT_ERRNOS:
            return True
        if type(seen).__name__ in ("WebsocketClosed", "RemoteError"):
            return True  # can_remote: a server stopping, or not answering yet
        seen = seen.__cause__ or seen.__context__
    return False


def _open_hint(config: dict[str, Any], err: BaseException) -> str:
    if config["interface"] == "remote":
        return " (is `can-mass bus` running there?)"
    if config["interface"] != "socketcan" or not isinstance(err, OSError):
        return ""
    channel = str(config.get("channel") or "vcan0")
    create = (
        f"sudo modprobe vcan; sudo ip link add dev {channel} type vcan; "
        f"sudo ip link set up {channel} (tools/vcan-up.sh {channel} does it)"
    )
    if err.errno == errno.EAFNOSUPPORT:
        return (
            f" (this kernel has no SocketCAN; on Linux with the vcan module: {create}; "
            "without kernel CAN use the loopback remote bus: `can-mass bus` and "
            "--interface remote)"
        )
    if err.errno == errno.ENODEV:
        if channel.startswith("vcan"):
            return f" (no such interface; create it: {create})"
        return " (no such interface; `ip link` lists them)"
    return ""


def close_bus(bus: can.BusABC) -> None:
    """Shut a bus down; never raises a bus fault (a dead remote server is common here)."""
    try:
        bus.shutdown()
    except _CLOSE_FAULTS as err:
        log.debug("shutdown of %s failed: %s", bus.channel_info, err)
        # Mark it shut down so BusABC.__del__ does not try again and warn.
        can.BusABC.shutdown(bus)
