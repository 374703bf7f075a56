"""The loopback remote bus server: python-can-remote on 127.0.0.1, in a thread.

Separate processes on a machine without kernel CAN share one bus through it, as
clients with ``--interface remote --channel ws://127.0.0.1:54701/``.

Pitfalls of python-can-remote 0.3 handled here (measured on this machine):

* Its server listens on 0.0.0.0 by default; :class:`RemoteBusServer` binds
  127.0.0.1 only.
* Its ``send_periodic`` runs on the server with a frozen payload (no
  ``modifier_callback``), so E2E counters and CRCs would not roll: send cyclic
  frames client-side, against absolute deadlines.
* It gives every client every frame: python-can's filters apply on SocketCAN only, and
  a client's carried virtual bus copies (``deepcopy``) each frame into an unbounded
  queue. A client that only sends (``can-mass simulate``) never read them, and one
  that fell behind filled its queue; issue 21 saw the simulator dropped at 4 000
  frames/s of other IDs and the daemon at 20 000/s. Here, with the ``virtual``
  interface, the server passes each client's frames to the others itself, through
  the filters each client asked for (``can_filters`` of its bus request, which
  :func:`~can_mass.wire.bus.open_bus` sends for ``remote``): a client that only sends
  asks for no frame (:data:`~can_mass.wire.bus.NO_FRAMES`) and is given none.
* Its server sends each client's frames from one thread that blocks in
  ``socket.sendall``. Here each client has a bounded queue
  (:data:`DEFAULT_CLIENT_QUEUE` frames) before a writer thread: a client that falls
  behind loses its *oldest* frames, counted (:attr:`RemoteBusServer.dropped_frames`)
  and logged, never its connection; memory stays bounded (issue 11). The kernel's
  send buffer per client is bounded too (:data:`CLIENT_SNDBUF`).
* Its websocket reads a frame with four ``recv`` calls and unmasks it byte by byte in
  Python: here reads are buffered and unmasking is one integer XOR
  (:mod:`~can_mass.wire.remote`), so one server thread takes a storm of some 20 000
  frames/s (``python tools/soak.py --storm``).
"""

from __future__ import annotations

import contextlib
import logging
import socket
import threading
import time
import uuid
from collections import deque
from collections.abc import Callable
from typing import Any, Self

import can

from can_mass.errors import BusError
from can_mass.wire.bus import DEFAULT_REMOTE_PORT, LOOPBACK_HOST, describe_bus, one_line
from can_mass.wire.remote import buffered_websocket_class, server_frames, take_message

log = logging.getLogger(__name__)

#: Virtual channel the ``can-mass bus`` server carries by default.
DEFAULT_SERVER_CHANNEL = "can-mass"
#: Frames queued for one client before its oldest are dropped: 10 s of the four corners
#: at 200 Hz, 0.4 s of a 20k frames/s storm that its filters let through (a queued frame
#: is some 400 bytes).
DEFAULT_CLIENT_QUEUE = 8192
#: Frames written to a client with one ``sendall`` at most.
_WRITE_BATCH = 256
#: Seconds between two warnings about one client's dropped frames.
_DROP_LOG_EVERY_S = 10.0
#: Kernel send buffer [bytes] of each client's socket (Linux doubles it): some 5 000
#: frames of 25 bytes, so a stalled client cannot hide megabytes in the kernel either.
CLIENT_SNDBUF = 65536
#: Seconds a writer waits for the send lock when the server closes a client politely.
_CLOSE_WAIT_S = 0.2


def _loopback_server_class() -> type:  # noqa: C901  (four small classes of one library)
    """python-can-remote's server with filtered fan-out and a bounded queue per client
    (over 50 lines: it subclasses the library's server, its request handler, its
    protocol and its websocket together)."""
    try:
        from can_remote.server import (  # noqa: PLC0415  (optional extra)
            ClientRequestHandler,
            RemoteServer,
            RemoteServerProtocol,
        )
        from can_remote.websocket import WebsocketClosed, get_accept_key  # noqa: PLC0415
    except ImportError as err:
        raise BusError(
            "the remote bus needs python-can-remote: pip install 'can-mass[remote]'"
        ) from err

    BufferedWebSocket = buffered_websocket_class()

    class BoundedProtocol(RemoteServerProtocol):
        """One client: frames for it -> a bounded queue -> a writer thread -> the socket.

        Frames reach :meth:`offer` from the other clients (the server's fan-out) or from
        the carried bus; a full queue loses its oldest frame, counted in
        :attr:`dropped_frames`.
        """

        def __init__(self, server: Any, websocket: Any, address: str) -> None:
            self.address = address
            self._server = server
            self._matches: Callable[[can.Message], bool] = lambda msg: False
            self.outbox: deque[Any] = deque(maxlen=server.client_queue)
            self._outbox_lock = threading.Lock()
            self._ready = threading.Event()
            self.dropped_frames = 0
            self._next_report_s = 0.0
            try:
                super().__init__(server.config, websocket)  # calls send_bus_response
            except BaseException:
                server.remove_client(self)
                raise
            self._writer = threading.Thread(
                target=self._write_to_client, name=f"{threading.current_thread().name}-writer"
            )

        def send_bus_response(self, channel_info: str) -> None:
            """Registered for the fan-out before the client hears that it is connected, so
            it misses no frame sent after that (its filters came in the bus request)."""
            self._matches = _filter_matcher(self.config.get("can_filters"))
            self._server.add_client(self)
            super().send_bus_response(channel_info)

        def run(self) -> None:
            self._writer.start()
            try:
                super().run()
            finally:
                self.running = False
                self._ready.set()
                self._writer.join(3)

        def offer(self, msg: Any) -> None:
            """Queue ``msg`` if this client asked for it (its filters); never blocks."""
            if not self._matches(msg):
                return
            with self._outbox_lock:
                full = len(self.outbox) == self.outbox.maxlen
                self.outbox.append(msg)  # a full deque drops its oldest
                if full:
                    self.dropped_frames += 1
                    self.report_drops()
            # Set only when clear (a writer about to wait): Event.set takes a lock each
            # time, and at 10^4 frames/s that was a tenth of the fan-out.
            if not self._ready.is_set():
                self._ready.set()

        def report_drops(self) -> None:
            """Log this client's lost frames, at most every :data:`_DROP_LOG_EVERY_S`."""
            now = time.monotonic()
            if now < self._next_report_s:
                return
            self._next_report_s = now + _DROP_LOG_EVERY_S
            log.warning(
                "warning: remote bus client %s reads too slowly: its oldest frames are "
                "dropped (%d so far; queue of %d frames)",
                self.address,
                self.dropped_frames,
                self.outbox.maxlen,
            )

        def _send_to_client(self) -> None:
            """The library's send thread: from the carried bus into the outbox."""
            try:
                while self.running:
                    try:
                        msg = self.bus.recv(0.5)
                    except Exception:  # the carried bus failed: end this client
                        log.debug("carried bus failed for client %s", self.address, exc_info=True)
                        break
                    if msg is not None:
                        self.offer(msg)
            finally:
                self.running = False
                self._ready.set()
                self.bus.shutdown()

        def recv(self, timeout: float | None = None) -> Any:
            """A binary CAN message from the buffer at once (:func:`take_message`), else
            the library's way."""
            msg = take_message(self._ws._buffer)
            return msg if msg is not None else super().recv(timeout)

        def _receive_from_client(self) -> None:
            """The library's loop, with the server's fan-out instead of the carried bus
            for a virtual one, and no server-side periodic sends (see the module doc)."""
            fan_out = self._server.fan_out if self._server.fans_out else None
            while self.running:
                try:
                    event = self.recv()
                except WebsocketClosed as exc:
                    log.debug("remote bus client %s closed: %s", self.address, exc)
                    break
                if event is None:
                    continue
                if isinstance(event, can.Message):
                    if fan_out is None:
                        self.bus.send(event)
                    else:
                        fan_out(self, event)
                elif event.get("type") in ("periodic_start", "periodic_stop"):
                    log.warning(
                        "warning: remote bus client %s asked for a periodic send on the "
                        "server; ignored (send cyclic frames client-side)",
                        self.address,
                    )

        def _write_to_client(self) -> None:
            """Everything queued, up to :data:`_WRITE_BATCH` frames, in one ``sendall``
            (binary clients; each frame is still a websocket frame of its own)."""
            outbox, ready = self.outbox, self._ready
            binary = self._use_binary
            while self.running:
                batch: list[can.Message] = []
                try:
                    while len(batch) < _WRITE_BATCH:
                        batch.append(outbox.popleft())
                except IndexError:
                    if not batch:
                        ready.clear()
                        if not outbox:
                            ready.wait(0.5)
                        continue
                try:
                    if binary:
                        self._ws.send_raw(server_frames(batch))
                    else:
                        for msg in batch:
                            self.send_msg(msg)
                except OSError:  # the client went away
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
            websocket = BufferedWebSocket(None, protocol_name, sock=self.request)
            host, port = self.client_address[:2]
            address = f"{host}:{port}"
            protocol = BoundedProtocol(self.server, websocket, address)  # adds itself
            try:
                protocol.run()
            finally:
                self.server.remove_client(protocol)

    class LoopbackServer(RemoteServer):
        """RemoteServer that fans frames out through each client's filters, bounds each
        client's queue and tracks its connections."""

        # Non-daemon handler threads: server_close() joins them, so a stopped
        # server has shut down every bus it opened.
        daemon_threads = False
        block_on_close = True

        def __init__(self, *args: Any, client_queue: int, **kwargs: Any) -> None:
            self._requests: set[socket.socket] = set()
            self._requests_lock = threading.Lock()
            self.client_queue = client_queue
            self._dropped_by_gone = 0  # frames lost by clients no longer connected
            # A private virtual channel: the server passes frames between its clients
            # itself (one shared, filtered hand-over instead of a deepcopy per client).
            self.fans_out = kwargs.get("interface") == "virtual"
            self._receivers: tuple[Any, ...] = ()
            super().__init__(*args, **kwargs)
            self.RequestHandlerClass = BoundedHandler

        def add_client(self, protocol: BoundedProtocol) -> None:
            with self._requests_lock:
                self.clients.append(protocol)
                self._receivers = tuple(self.clients)

        def remove_client(self, protocol: BoundedProtocol) -> None:
            with self._requests_lock:
                if protocol not in self.clients:
                    return  # its handshake failed before it was added
                self.clients.remove(protocol)
                self._receivers = tuple(self.clients)
                self._dropped_by_gone += protocol.dropped_frames

        @property
        def dropped_frames(self) -> int:
            with self._requests_lock:
                return self._dropped_by_gone + sum(c.dropped_frames for c in self.clients)

        def fan_out(self, sender: BoundedProtocol, msg: can.Message) -> None:
            """``msg`` from ``sender`` to every other client that asked for it."""
            msg.timestamp = time.time()  # as the carried virtual bus stamped it
            for client in self._receivers:
                if client is not sender:
                    client.offer(msg)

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


def _filter_matcher(filters: Any) -> Callable[[can.Message], bool]:
    """python-can's filter matching (``BusABC._matches_filters``) for one client's
    ``can_filters``; no filters: every frame."""
    if not filters:
        return lambda msg: True
    rules = [(int(f["can_id"]), int(f["can_mask"]), f.get("extended")) for f in filters]
    if all(mask == 0x7FF and ext is False for _, mask, ext in rules):
        # Exact 11-bit IDs (what the daemon asks for): one set look-up per frame.
        ids = frozenset(can_id & 0x7FF for can_id, _, _ in rules)
        return lambda msg: not msg.is_extended_id and (msg.arbitration_id & 0x7FF) in ids

    def matches(msg: can.Message) -> bool:
        fid, extended = msg.arbitration_id, msg.is_extended_id
        for can_id, can_mask, ext in rules:
            if ext is not None and ext != extended:
                continue
            if not (fid ^ can_id) & can_mask:
                return True
        return False

    return matches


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
        Frames queued for a client; past it, its oldest are dropped (and counted).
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
    def dropped_frames(self) -> int:
        """Frames dropped since start for clients that read too slowly (the oldest of
        each one's queue; see the module doc)."""
        return self._server.dropped_frames if self._server is not None else self._dropped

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
        self._dropped = server.dropped_frames
        server.shutdown()  # ends serve_forever: no new clients
        server.close_connections()
        server.server_close()  # joins the client threads, which shut their buses down
        if thread is not None:
            thread.join()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
