"""The loopback remote bus server: python-can-remote on 127.0.0.1, in a thread.

Separate processes on a machine without kernel CAN share one bus through it, as
clients with ``--interface remote --channel ws://127.0.0.1:54701/``.

Pitfalls of python-can-remote 0.3 handled here (measured on this machine):

* Its server listens on 0.0.0.0 by default; :class:`RemoteBusServer` binds
  127.0.0.1 only.
* Its ``send_periodic`` runs on the server with a frozen payload (no
  ``modifier_callback``), so E2E counters and CRCs would not roll: send cyclic
  frames client-side, against absolute deadlines.
* Its server sends each client's frames from one thread that reads the carried bus and
  blocks in ``socket.sendall``: behind a client that does not read (``can-mass
  simulate`` only sends), the carried virtual bus's unbounded queue grew by 1.4 MB/s
  at 5k frames/s (issue 11). Here each client has a bounded queue
  (:data:`DEFAULT_CLIENT_QUEUE` frames) between the bus and a writer thread, and a
  client whose queue is full is dropped, logged and counted
  (:attr:`RemoteBusServer.dropped_clients`). The kernel's send buffer per client is
  bounded too (:data:`CLIENT_SNDBUF`), so at most a few hundred kB wait for a client.
"""

from __future__ import annotations

import contextlib
import logging
import queue
import socket
import threading
import uuid
from typing import Any, Self

from can_mass.errors import BusError
from can_mass.wire.bus import DEFAULT_REMOTE_PORT, LOOPBACK_HOST, describe_bus, one_line

log = logging.getLogger(__name__)

#: Virtual channel the ``can-mass bus`` server carries by default.
DEFAULT_SERVER_CHANNEL = "can-mass"
#: Frames queued for one client before it counts as not reading and is dropped: 10 s of
#: the four corners at 200 Hz, 2 s of a 5k frames/s storm (a frame is some 400 bytes).
DEFAULT_CLIENT_QUEUE = 8192
#: Kernel send buffer [bytes] of each client's socket (Linux doubles it): some 5 000
#: frames of 25 bytes, so a stalled client cannot hide megabytes in the kernel either.
CLIENT_SNDBUF = 65536
#: Seconds a writer waits for the send lock when the server closes a client politely.
_CLOSE_WAIT_S = 0.2


def _loopback_server_class() -> type:  # noqa: C901  (three small classes of one library)
    """python-can-remote's server with a bounded queue per client (over 50 lines: it
    subclasses the library's server, its request handler and its protocol together)."""
    try:
        from can_remote.server import (  # noqa: PLC0415  (optional extra)
            ClientRequestHandler,
            RemoteServer,
            RemoteServerProtocol,
        )
        from can_remote.websocket import WebSocket, get_accept_key  # noqa: PLC0415
    except ImportError as err:
        raise BusError(
            "the remote bus needs python-can-remote: pip install 'can-mass[remote]'"
        ) from err

    class BoundedProtocol(RemoteServerProtocol):
        """One client: the carried bus -> a bounded queue -> a writer thread -> the socket.

        The library's own ``_send_to_client`` blocks in ``sendall`` while the bus queue
        behind it grows; here the bus is always drained into :attr:`outbox`, and a full
        outbox drops the client.
        """

        def __init__(self, server: Any, websocket: Any, address: str) -> None:
            super().__init__(server.config, websocket)
            self.address = address
            self.outbox: queue.Queue[Any] = queue.Queue(maxsize=server.client_queue)
            self._on_full = server.drop_client
            self._writer = threading.Thread(
                target=self._write_to_client, name=f"{threading.current_thread().name}-writer"
            )

        def run(self) -> None:
            self._writer.start()
            try:
                super().run()
            finally:
                self.running = False
                self._writer.join(3)

        def _send_to_client(self) -> None:
            """The library's send thread: from the bus into the outbox, never blocking."""
            try:
                while self.running:
                    try:
                        msg = self.bus.recv(0.5)
                    except Exception:  # the carried bus failed: end this client
                        log.debug("carried bus failed for client %s", self.address, exc_info=True)
                        break
                    if msg is None:
                        continue
                    try:
                        self.outbox.put_nowait(msg)
                    except queue.Full:
                        self._on_full(self)
                        break
            finally:
                self.running = False
                self.bus.shutdown()

        def _write_to_client(self) -> None:
            while self.running:
                try:
                    msg = self.outbox.get(timeout=0.5)
                except queue.Empty:
                    continue
                try:
                    self.send_msg(msg)
                except OSError:  # the client went away, or was dropped
                    self.running = False

    class BoundedHandler(ClientRequestHandler):
        """The library's ``start_websocket`` with :class:`BoundedProtocol` (the same steps)."""

        def start_websocket(self) -> None:
            self.send_response(101)
            self.send_header("Upgrade", "WebSocket")
            self.send_header("Connection", "Upgrade")
            self.send_header(
                "Sec-WebSocket-Accept", get_accept_key(self.headers["Sec-WebSocket-Key"])
            )
            offered = self.headers.get("Sec-WebSocket-Protocol", "can.json.v1")
            binary = "can.binary+json.v1" in [p.strip() for p in offered.split(",")]
            protocol_name = "can.binary+json.v1" if binary else "can.json.v1"
            self.send_header("Sec-WebSocket-Protocol", protocol_name)
            self.end_headers()
            websocket = WebSocket(None, protocol_name, sock=self.request)
            host, port = self.client_address[:2]
            address = f"{host}:{port}"
            protocol = BoundedProtocol(self.server, websocket, address)
            self.server.clients.append(protocol)
            try:
                protocol.run()
            finally:
                self.server.clients.remove(protocol)

    class LoopbackServer(RemoteServer):
        """RemoteServer that bounds each client's queue and tracks its connections."""

        # Non-daemon handler threads: server_close() joins them, so a stopped
        # server has shut down every bus it opened.
        daemon_threads = False
        block_on_close = True

        def __init__(self, *args: Any, client_queue: int, **kwargs: Any) -> None:
            self._requests: set[socket.socket] = set()
            self._requests_lock = threading.Lock()
            self.client_queue = client_queue
            self.dropped_clients = 0
            super().__init__(*args, **kwargs)
            self.RequestHandlerClass = BoundedHandler

        def process_request(self, request: socket.socket, client_address: Any) -> None:
            with contextlib.suppress(OSError):
                request.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, CLIENT_SNDBUF)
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

        def drop_client(self, protocol: BoundedProtocol) -> None:
            """A client whose queue is full: cut its connection (both its threads end)."""
            self.dropped_clients += 1
            log.warning(
                "warning: remote bus client %s did not read %d frames queued for it; "
                "dropped (%d so far)",
                protocol.address,
                self.client_queue,
                self.dropped_clients,
            )
            protocol.running = False
            with contextlib.suppress(OSError):
                protocol._ws.socket.shutdown(socket.SHUT_RDWR)

        def close_connections(self) -> None:
            for protocol in list(self.clients):
                # A polite close frame, unless a writer is stuck in sendall holding the
                # send lock (a client that does not read): then only the socket shutdown.
                lock = protocol._ws._send_lock
                if lock.acquire(timeout=_CLOSE_WAIT_S):
                    lock.release()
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
    client_queue
        Frames queued for a client before it counts as not reading and is dropped.
    **bus_kwargs
        Further options for the carried bus (e.g. ``bitrate``).

    Examples
    --------
    >>> with RemoteBusServer(port=0) as server:            # doctest: +SKIP
    ...     bus = can_mass.wire.bus.open_bus("remote", server.url)
    """

    def __init__(
        self,
        port: int = DEFAULT_REMOTE_PORT,
        *,
        interface: str = "virtual",
        channel: object = None,
        client_queue: int = DEFAULT_CLIENT_QUEUE,
        **bus_kwargs: Any,
    ) -> None:
        if not 0 <= port <= 65535:
            raise BusError(f"remote bus port {port} outside [0, 65535]")
        if isinstance(client_queue, bool) or not isinstance(client_queue, int) or client_queue < 1:
            raise BusError(f"client queue {client_queue!r} must be an integer >= 1 frames")
        self.client_queue = client_queue
        self._dropped = 0  # kept after stop()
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

    @property
    def dropped_clients(self) -> int:
        """Clients dropped since start because they did not read (see the module doc)."""
        return self._server.dropped_clients if self._server is not None else self._dropped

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
                server = server_class(
                    LOOPBACK_HOST,
                    self._requested_port,
                    client_queue=self.client_queue,
                    **self._bus_config,
                )
            except OSError as err:
                raise BusError(
                    f"cannot listen on {LOOPBACK_HOST}:{self._requested_port} for the remote "
                    f"bus: {one_line(err)}"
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
        self._dropped = server.dropped_clients
        server.shutdown()  # ends serve_forever: no new clients
        server.close_connections()
        server.server_close()  # joins the client threads, which shut their buses down
        if thread is not None:
            thread.join()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
