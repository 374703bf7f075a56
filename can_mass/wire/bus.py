"""Opening CAN buses, the loopback remote bus server, and client-side cyclic sending.

Buses are opened through python-can's own configuration (:func:`can.Bus` and
:func:`can.util.load_config`): explicit arguments first, then ``CAN_INTERFACE``
/ ``CAN_CHANNEL`` / ``CAN_BITRATE`` / ``CAN_CONFIG`` from the environment, then a
python-can config file (``~/.canrc``, ``~/can.conf``, ``/etc/can.conf``, or the
file given with ``--bus-config``). Nothing here invents another configuration.

Three ways to a bus:

* ``--interface socketcan --channel vcan0`` on Linux with the vcan module
  (tools/vcan-up.sh creates vcan0);
* ``--interface remote --channel ws://127.0.0.1:54701/`` across processes on
  any machine, served by ``can-mass bus`` (:class:`RemoteBusServer`);
* ``interface="virtual"`` inside one process (tests).

Pitfalls of python-can-remote 0.3 handled here (measured on this machine):

* Its server listens on 0.0.0.0 by default; :class:`RemoteBusServer` binds
  127.0.0.1 only.
* Its ``send_periodic`` runs on the server with a frozen payload (no
  ``modifier_callback``), so E2E counters and CRCs would not roll: send cyclic
  frames client-side, e.g. with :class:`PeriodicSender`.
* A dead server raises ``can_remote.websocket.WebsocketClosed``, which is not a
  :class:`can.CanError`: catch :data:`BUS_FAULTS` (or use
  :func:`translate_bus_faults`) around ``recv``/``send``.
"""

from __future__ import annotations

import argparse
import contextlib
import http.client
import logging
import socket
import threading
import time
import uuid
from collections.abc import Callable, Iterable, Iterator
from typing import Any, Self

import can

from can_mass.errors import BusError

log = logging.getLogger(__name__)

#: TCP port of the loopback remote bus (python-can-remote's default).
DEFAULT_REMOTE_PORT = 54701
#: The only address the remote bus server listens on.
LOOPBACK_HOST = "127.0.0.1"
#: Channel of the ``remote`` interface for the default server.
DEFAULT_REMOTE_URL = f"ws://{LOOPBACK_HOST}:{DEFAULT_REMOTE_PORT}/"
#: Virtual channel the ``can-mass bus`` server carries by default.
DEFAULT_SERVER_CHANNEL = "can-mass"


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


def _one_line(err: BaseException) -> str:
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
        If no interface is configured or it is unknown.
    """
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
        raise BusError(f"cannot configure CAN bus ({where}): {_one_line(err)}{hint}") from err
    if config["interface"] == "remote" and config.get("channel") is None:
        config["channel"] = DEFAULT_REMOTE_URL
    return config


def open_bus(
    interface: str | None = None,
    channel: object = None,
    *,
    config_file: str | None = None,
    context: str | None = None,
    **kwargs: Any,
) -> can.BusABC:
    """Open a CAN bus with python-can's configuration layering.

    Parameters
    ----------
    interface, channel
        As for :func:`can.Bus`; None lets the environment / config file decide.
    config_file
        A python-can config file to read instead of the default locations.
    context
        Section of the config file (python-can's ``config_context``).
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
    where = describe_bus(config.get("interface"), config.get("channel"))
    try:
        return can.Bus(ignore_config=True, **config)
    except _OPEN_FAULTS as err:
        hint = ""
        if config["interface"] == "remote":
            hint = " (is `can-mass bus` running there?)"
        raise BusError(f"cannot open CAN bus ({where}): {_one_line(err)}{hint}") from err


def close_bus(bus: can.BusABC) -> None:
    """Shut a bus down; never raises a bus fault (a dead remote server is common here)."""
    try:
        bus.shutdown()
    except _CLOSE_FAULTS as err:
        log.debug("shutdown of %s failed: %s", bus.channel_info, err)
        # Mark it shut down so BusABC.__del__ does not try again and warn.
        can.BusABC.shutdown(bus)


@contextlib.contextmanager
def translate_bus_faults(bus: can.BusABC | str) -> Iterator[None]:
    """Turn a bus fault raised inside the block into :class:`BusError`.

    Example: ``with translate_bus_faults(bus): msg = bus.recv(0.1)``.
    """
    try:
        yield
    except BUS_FAULTS as err:
        name = bus if isinstance(bus, str) else bus.channel_info
        raise BusError(f"CAN bus {name} failed: {_one_line(err)}") from err


def add_bus_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--interface/--channel/--bitrate/--bus-config`` to a subcommand's parser.

    Unset options stay None so python-can's environment and config file apply.
    """
    group = parser.add_argument_group(
        "CAN bus",
        "Unset options come from CAN_INTERFACE / CAN_CHANNEL / CAN_BITRATE / CAN_CONFIG, "
        "then from a python-can config file (~/.canrc, ~/can.conf, /etc/can.conf). "
        f"Across processes without kernel CAN: --interface remote --channel {DEFAULT_REMOTE_URL} "
        "(start `can-mass bus` first); on Linux with vcan: --interface socketcan --channel vcan0.",
    )
    group.add_argument(
        "-i", "--interface", default=None, help="python-can interface (remote, socketcan, ...)"
    )
    group.add_argument(
        "-c", "--channel", default=None, help="channel (ws://127.0.0.1:54701/, vcan0, ...)"
    )
    group.add_argument("-b", "--bitrate", type=int, default=None, help="bitrate [bit/s]")
    group.add_argument(
        "--bus-config",
        metavar="FILE",
        default=None,
        help="python-can config file to read instead of the default locations",
    )


def open_bus_from_args(args: argparse.Namespace, **kwargs: Any) -> can.BusABC:
    """:func:`open_bus` with the options of :func:`add_bus_arguments`."""
    return open_bus(
        args.interface,
        args.channel,
        config_file=args.bus_config,
        bitrate=args.bitrate,
        **kwargs,
    )


def free_port() -> int:
    """A TCP port free on 127.0.0.1 right now (prefer ``RemoteBusServer(port=0)``)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind((LOOPBACK_HOST, 0))
        port: int = sock.getsockname()[1]
        return port


def _loopback_server_class() -> type:
    try:
        from can_remote.server import RemoteServer  # noqa: PLC0415  (optional extra)
    except ImportError as err:
        raise BusError(
            "the remote bus needs python-can-remote: pip install 'can-mass[remote]'"
        ) from err

    class LoopbackServer(RemoteServer):
        """RemoteServer that tracks its connections so stop() can end them."""

        # Non-daemon handler threads: server_close() joins them, so a stopped
        # server has shut down every bus it opened.
        daemon_threads = False
        block_on_close = True

        def __init__(self, *args: Any, **kwargs: Any) -> None:
            self._requests: set[socket.socket] = set()
            self._requests_lock = threading.Lock()
            super().__init__(*args, **kwargs)

        def process_request(self, request: socket.socket, client_address: Any) -> None:
            with self._requests_lock:
                self._requests.add(request)
            super().process_request(request, client_address)

        def shutdown_request(self, request: socket.socket) -> None:
            with self._requests_lock:
                self._requests.discard(request)
            super().shutdown_request(request)

        def handle_error(self, request: Any, client_address: Any) -> None:
            # A client that vanishes is routine; socketserver would print a traceback.
            log.debug("remote bus client %s ended with an error", client_address, exc_info=True)  # noqa: LOG014

        def close_connections(self) -> None:
            for protocol in list(self.clients):
                with contextlib.suppress(OSError):
                    protocol._ws.close(1001, "server stopping")
            with self._requests_lock:
                requests = list(self._requests)
            for request in requests:
                with contextlib.suppress(OSError):
                    request.shutdown(socket.SHUT_RDWR)

    return LoopbackServer


class RemoteBusServer:
    """python-can-remote's server on 127.0.0.1, carrying one bus, in a thread.

    Every client (``interface="remote"``, ``channel=server.url``) gets its own
    instance of the carried bus; with the default ``virtual`` interface the
    instances share one channel in this process, so clients see each other's
    frames (not their own).

    Parameters
    ----------
    port
        TCP port; 0 picks a free one (read :attr:`port` / :attr:`url` after start).
    interface, channel
        The bus carried. Default: a virtual channel private to this server.
    **bus_kwargs
        Further options for the carried bus (e.g. ``bitrate``).

    Examples
    --------
    >>> with RemoteBusServer(port=0) as server:            # doctest: +SKIP
    ...     bus = open_bus("remote", server.url)
    """

    def __init__(
        self,
        port: int = DEFAULT_REMOTE_PORT,
        *,
        interface: str = "virtual",
        channel: object = None,
        **bus_kwargs: Any,
    ) -> None:
        if not 0 <= port <= 65535:
            raise BusError(f"remote bus port {port} outside [0, 65535]")
        self._requested_port = port
        self._bound_port: int | None = None  # kept after stop() for messages
        if channel is None and interface == "virtual":
            channel = f"{DEFAULT_SERVER_CHANNEL}-{uuid.uuid4().hex[:8]}"
        self.interface = interface
        self.channel = channel
        # ignore_config: the carried bus is exactly this, whatever the environment
        # says (CAN_INTERFACE=remote would otherwise make the server its own client).
        self._bus_config: dict[str, Any] = {
            "interface": interface,
            "channel": channel,
            "ignore_config": True,
            **bus_kwargs,
        }
        self._server: Any = None
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    @property
    def port(self) -> int:
        """The TCP port listened on (the requested one before :meth:`start`)."""
        if self._server is not None:
            port: int = self._server.server_port
            return port
        return self._bound_port if self._bound_port is not None else self._requested_port

    @property
    def url(self) -> str:
        """Channel for clients: ``ws://127.0.0.1:<port>/``."""
        return f"ws://{LOOPBACK_HOST}:{self.port}/"

    @property
    def running(self) -> bool:
        return self._server is not None

    @property
    def client_count(self) -> int:
        """Clients connected right now."""
        return len(self._server.clients) if self._server is not None else 0

    def start(self) -> Self:
        """Bind 127.0.0.1:port and serve in a background thread.

        Raises
        ------
        BusError
            The port is in use or cannot be bound; python-can-remote is missing.
        """
        with self._lock:
            if self._server is not None:
                return self
            server_class = _loopback_server_class()
            try:
                server = server_class(LOOPBACK_HOST, self._requested_port, **self._bus_config)
            except OSError as err:
                raise BusError(
                    f"cannot listen on {LOOPBACK_HOST}:{self._requested_port} for the remote "
                    f"bus: {_one_line(err)}"
                ) from err
            thread = threading.Thread(
                target=server.serve_forever,
                kwargs={"poll_interval": 0.1},
                name=f"can-mass-remote-bus-{server.server_port}",
                daemon=True,
            )
            thread.start()
            self._server, self._thread = server, thread
            self._bound_port = server.server_port
        log.info(
            "remote bus serving %s at %s", describe_bus(self.interface, self.channel), self.url
        )
        return self

    def stop(self) -> None:
        """Stop serving, disconnect every client, shut the carried buses down.

        Safe to call twice, and before :meth:`start`.
        """
        with self._lock:
            server, thread = self._server, self._thread
            self._server = self._thread = None
        if server is None:
            return
        server.shutdown()  # ends serve_forever: no new clients
        server.close_connections()
        server.server_close()  # joins the client threads, which shut their buses down
        if thread is not None:
            thread.join()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


class PeriodicSender:
    """Send frames every ``period_s`` from the client side, against absolute deadlines.

    ``make_frames`` is called once per cycle and returns the frames to send, so
    E2E counters and CRCs roll (which python-can-remote's server-side
    ``send_periodic`` cannot do). Deadlines are ``start + k * period`` on
    :func:`time.monotonic_ns`: no drift. A cycle that starts after its next
    deadline has already passed is an overrun; the missed deadlines are counted
    in :attr:`overruns` and skipped rather than sent in a burst.

    A bus fault stops the sender; it is kept in :attr:`error`.
    """

    def __init__(
        self,
        bus: can.BusABC,
        period_s: float,
        make_frames: Callable[[], Iterable[can.Message]],
        *,
        name: str = "can-mass-periodic",
    ) -> None:
        if not period_s > 0:
            raise BusError(f"periodic send period {period_s} s must be > 0")
        self._bus = bus
        self._period_ns = round(period_s * 1e9)
        self._make_frames = make_frames
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self.sent = 0
        self.cycles = 0
        self.overruns = 0
        self.error: BaseException | None = None

    def start(self) -> Self:
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop and wait for the thread; safe to call twice."""
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run(self) -> None:
        period = self._period_ns
        due = time.monotonic_ns()
        while not self._stop.is_set():
            try:
                for frame in self._make_frames():
                    self._bus.send(frame)
                    self.sent += 1
            except BUS_FAULTS as err:
                self.error = err
                return
            self.cycles += 1
            due += period
            now = time.monotonic_ns()
            if now >= due + period:
                missed = (now - due) // period
                self.overruns += missed
                due += missed * period
            if self._stop.wait(max(due - time.monotonic_ns(), 0) / 1e9):
                return
