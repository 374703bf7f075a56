"""The gateway's live web view: one page that updates itself by server-sent events.

:class:`LiveFeed` is a listener of the gateway's receive loop. It decodes the estimate
frames with its own :class:`~can_mass.services.gateway.GatewayView` (the checks of any
receiver) and keeps, for the page, the latest values of every accepted message by its DBC
name and a bounded history (the last ``window_s`` of sample time) of every value that comes
with a 1-sigma (see :func:`banded_signals`). :class:`LiveServer` serves it on one origin:

``/``, ``/live.js``, ``/live.css``
    the page (package data in ``services/static``, no build step, no CDN: a vehicle PC has
    no internet);
``/events``
    ``text/event-stream``: first an ``init`` event (the DBC's units and resolutions, the
    status colours, the history so far), then an ``update`` event with what is new at most
    every ``push_s`` of wall time;
``/state.json``
    the same as one JSON object, for a script or ``curl``.

Nothing else: no write endpoint (other methods get 501 from http.server), no CORS header.
When bound to a loopback address, a request naming another ``Host`` is refused (a page of
another site that rebinds its DNS name to 127.0.0.1 cannot read the estimates).

Why server-sent events on :mod:`http.server`: the view only ever flows from the gateway to
the page, which SSE does over plain HTTP with no dependency, and ``EventSource`` reconnects
by itself; :class:`http.server.ThreadingHTTPServer` gives each page its own thread, so a
slow page never holds up the receive loop (which only appends to deques under a lock).
"""

from __future__ import annotations

import ipaddress
import json
import threading
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import Any, Self

import can

from can_mass.errors import ConfigError
from can_mass.services.gateway import ESTIMATE_PERIOD_S, GatewayView
from can_mass.services.report import DRAWN_STATUSES, NOT_FAULTS, STATUS_COLOURS
from can_mass.wire.codec import decimals_of, readable_values
from can_mass.wire.dbc import CORNERS, MASS_EST_NAMES, load_database

#: Where ``--web`` binds without a value: loopback only.
DEFAULT_WEB_ADDRESS = ("127.0.0.1", 8765)
#: Sample time [s] of history the page shows by default ("the last minutes").
DEFAULT_WINDOW_S = 300.0
#: Longest wall time [s] between two updates pushed to a page.
PUSH_S = 0.25
#: A comment line this often [s] keeps idle proxies from closing the stream.
KEEPALIVE_S = 15.0
#: Signals a page never shows: the E2E fields and the multiplexer selector.
_HIDDEN = frozenset({"CRC", "Counter", "DiagPage"})
_STATIC = {"/": ("live.html", "text/html"), "/live.js": ("live.js", "text/javascript"),
           "/live.css": ("live.css", "text/css")}  # fmt: skip


def parse_address(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (``[::1]:8765`` for IPv6; ``:PORT`` for the default host) as a pair.

    Raises
    ------
    ConfigError
        If the port is not a number in 0..65535 (0: any free port).
    """
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = text, str(DEFAULT_WEB_ADDRESS[1])
    host = host.strip("[]") or DEFAULT_WEB_ADDRESS[0]
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ConfigError(f"--web {text}: port {port!r} is not a number in 0..65535")
    return host, int(port)


def banded_signals(message: Any) -> dict[str, str]:
    """The signals of a DBC message that come with a 1-sigma, mapped to that sigma's signal.

    The rule (so that a message added to the DBC is drawn without code): a signal whose
    name ends in ``Std`` is the 1-sigma of the signal named without it (``TotalMassStd``:
    ``TotalMass``), else of the first signal before it with the same unit (``MassStd``:
    ``SprungMass``).
    """
    signals = [s for s in message.signals if s.name not in _HIDDEN]
    names = {s.name for s in signals}
    out: dict[str, str] = {}
    for i, sig in enumerate(signals):
        if not sig.name.endswith("Std"):
            continue
        base = sig.name.removesuffix("Std")
        if base in names:
            out[base] = sig.name
            continue
        same_unit = [s.name for s in signals[:i] if s.unit == sig.unit and s.name not in out]
        if same_unit:
            out[same_unit[0]] = sig.name
    return out


def schema(frame_ids: tuple[int, ...]) -> dict[str, Any]:
    """What the page needs to know of each message: each signal's unit and decimals, and
    which signals are drawn with a band (:func:`banded_signals`)."""
    db = load_database()
    out: dict[str, Any] = {}
    for fid in frame_ids:
        msg = db.get_message_by_frame_id(fid)
        out[msg.name] = {
            "signals": {
                s.name: {"unit": s.unit or "", "decimals": decimals_of(s.scale)}
                for s in msg.signals
                if s.name not in _HIDDEN
            },
            "bands": banded_signals(msg),
        }
    return out


@dataclass
class _Series:
    """The recent points of one banded signal: (seq, sample time [s], value, sigma, status)."""

    points: deque[tuple[int, float, float | None, float | None, str | None]]


class LiveFeed(can.Listener):
    """What the page shows, kept from the frames the gateway accepts (module docstring).

    Parameters
    ----------
    view : GatewayView or None
        The view that checks and decodes the frames for the page (its J1939 source
        address, its estimate key and bounds); a :class:`GatewayView` of its own, not
        the one of a table or a record beside it. None: the defaults, no history.
    window_s : float
        Sample time [s] of history kept per banded signal; older points are dropped, so
        the memory is bounded whatever the run's length.

    Notes
    -----
    The receive loop calls :meth:`on_message_received` and :meth:`publish`; page threads
    call :meth:`delta` and :meth:`wait`. A lock guards the state; every point carries a
    sequence number, so each page takes exactly what is new to it, however slow it is.
    """

    def __init__(self, view: GatewayView | None = None, window_s: float = DEFAULT_WINDOW_S) -> None:
        if not window_s > 0:
            raise ConfigError(f"web history window {window_s} s must be > 0")
        self.view = view if view is not None else GatewayView(keep_history=False)
        self.window_s = window_s
        self.schema = schema(self.view.checker.frame_ids)
        self._maxlen = int(window_s / ESTIMATE_PERIOD_S) + 1
        self._bands = {name: spec["bands"] for name, spec in self.schema.items()}
        self._latest: dict[str, tuple[int, dict[str, Any]]] = {}
        self._series: dict[str, _Series] = {}
        self._seq = 0
        self._published = 0
        self._cond = threading.Condition()
        self.closed = False

    # ------------------------------------------------------------ the receive loop's side
    def on_message_received(self, msg: can.Message) -> None:
        got = self.view.receive(msg)
        # With an estimate key, a cycle's frames come in at its EstimateAuth (RecordWriter).
        for held in self.view.take_released():
            self._take(*held)
        if got is not None:
            self._take(msg, *got)

    def _take(self, msg: can.Message, name: str, values: dict[str, Any], t: float | None) -> None:
        if msg.is_extended_id:  # J1939: keyed by axle, the values already rounded
            location = values.get("AxleLocation")
            key = name if location is None else f"{name} {location}"
            shown: dict[str, Any] = dict(values)
        else:
            corner = values.get("Corner")  # DamperEst: one frame per corner, kept apart
            key = name if corner is None else f"{name}_{CORNERS[int(corner)]}"
            readable = readable_values(msg.arbitration_id, values).items()
            shown = {k: v for k, v in readable if k not in _HIDDEN}
        time_s = self.view.sample_time_s if t is None else t
        with self._cond:
            self._seq += 1
            old = self._latest.get(key)
            # Merged: a multiplexed message (EstimatorDiag) brings a page of signals at a time.
            merged = {**old[1], **shown} if old is not None else shown
            self._latest[key] = (self._seq, {**merged, "time_s": round(time_s, 3)})
            for signal, sigma in self._bands.get(name, {}).items():
                self._point(f"{name}.{signal}", time_s, shown, signal, sigma)

    def _point(
        self, key: str, time_s: float, shown: dict[str, Any], signal: str, sigma: str
    ) -> None:
        series = self._series.get(key)
        if series is None:
            series = self._series[key] = _Series(deque(maxlen=self._maxlen))
        status = shown.get("EstStatus")
        series.points.append(
            (self._seq, round(time_s, 3), shown.get(signal), shown.get(sigma),
             None if status is None else str(status))
        )  # fmt: skip
        # (1 ms below the window's edge: 39.9 - 5.0 is 34.900000000000006 in floats)
        while series.points and series.points[0][1] < time_s - self.window_s - 1e-3:
            series.points.popleft()

    def publish(self, now: float | None = None) -> None:
        """Wake the pages if anything is new (the receive loop's periodic callback)."""
        with self._cond:
            if self._seq != self._published:
                self._published = self._seq
                self._cond.notify_all()

    def close(self) -> None:
        """Wake every page for the last time: their streams end."""
        with self._cond:
            self.closed = True
            self._cond.notify_all()

    # ------------------------------------------------------------ the pages' side
    def wait(self, seen: int, timeout_s: float) -> int:
        """Until something newer than ``seen`` is published (or ``timeout_s`` [s]); the
        newest published sequence number."""
        with self._cond:
            self._cond.wait_for(lambda: self._published > seen or self.closed, timeout_s)
            return self._published

    def delta(self, since: int) -> tuple[int, dict[str, Any]]:
        """Everything newer than sequence number ``since`` (0: everything kept), and the
        sequence number it is complete up to."""
        with self._cond:
            upto = self._seq
            messages = {k: v for k, (seq, v) in self._latest.items() if seq > since}
            series = {}
            for key, s in self._series.items():
                new = [list(p[1:]) for p in _newer(s.points, since)]
                if new:
                    series[key] = new
            stats = self.view.checker.total
            out = {
                "sample_time_s": round(self.view.sample_time_s, 3),
                "messages": messages,
                "series": series,
                "weights": dict(self.view.weights),
                "frames": {
                    "accepted": stats.accepted + self.view.j1939.accepted,
                    "lost": stats.lost,
                    "refused": self.view.refusal,
                },
                "trust": {
                    "verified": self.view.verifier is not None,
                    "cycles": self.view.authenticated_cycles,
                    "refused": {k: v for k, v in self.view.refused.items() if v},
                    "latest": self.view.distrust,
                },
            }
        return upto, out

    def init(self) -> tuple[int, dict[str, Any]]:
        """The first event of a page: the schema, the colours, and everything kept."""
        upto, out = self.delta(0)
        out.update(
            schema=self.schema,
            status_colours=STATUS_COLOURS,
            not_faults=sorted(NOT_FAULTS),
            drawn_statuses=sorted(DRAWN_STATUSES),
            window_s=self.window_s,
            corners=list(MASS_EST_NAMES),
            j1939_source_address=self.view.j1939.source_address,
        )
        return upto, out


def _newer(points: deque[Any], since: int) -> Iterator[Any]:
    """The points of ``points`` (in sequence order) with a sequence number above ``since``."""
    start = len(points)
    while start > 0 and points[start - 1][0] > since:
        start -= 1
    for i in range(start, len(points)):
        yield points[i]


class LiveServer:
    """:class:`LiveFeed` served over HTTP at ``host:port`` (port 0: any free one) from a
    thread, until :meth:`close` (also on leaving a ``with``; safe to call twice)."""

    def __init__(self, feed: LiveFeed, host: str, port: int) -> None:
        self.feed = feed
        try:
            self._httpd = ThreadingHTTPServer((host, port), _handler(feed, host))
        except OSError as err:
            raise ConfigError(f"--web {host}:{port}: cannot listen: {err.strerror}") from err
        self._httpd.daemon_threads = True
        self.host, self.port = host, int(self._httpd.server_address[1])
        self._thread = threading.Thread(
            target=self._httpd.serve_forever, name="can-mass-web", daemon=True
        )
        self._thread.start()

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    def close(self) -> None:
        if self._thread.is_alive():
            self.feed.close()
            self._httpd.shutdown()
            self._thread.join()
        self._httpd.server_close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


class _LiveHandler(BaseHTTPRequestHandler):
    """One request: a static file, the state, or the event stream (module docstring)."""

    # HTTP/1.0: one request per connection, so no idle keep-alive connection holds a
    # thread after a page is served; the event stream ends when the connection does.
    protocol_version = "HTTP/1.0"
    server_version = "can-mass"
    #: A connection that sends no request within this [s] is closed (its thread ends).
    timeout = 10.0
    #: Set on the subclass :func:`_handler` makes for one server.
    feed: LiveFeed
    loopback: bool

    def log_message(self, format: str, *args: Any) -> None:
        pass  # a page reloading is not the gateway's news

    def do_GET(self) -> None:
        path = self.path.split("?", 1)[0]
        if self.loopback and not self._host_is_local():
            self._send(HTTPStatus.FORBIDDEN, b"not this host\n", "text/plain")
        elif path in _STATIC:
            name, kind = _STATIC[path]
            body = (resources.files("can_mass.services") / "static" / name).read_bytes()
            self._send(HTTPStatus.OK, body, kind)
        elif path == "/state.json":
            self._send(HTTPStatus.OK, json.dumps(self.feed.init()[1]).encode(), "application/json")
        elif path == "/events":
            self._stream()
        else:
            self._send(HTTPStatus.NOT_FOUND, b"not found\n", "text/plain")

    def _host_is_local(self) -> bool:
        host = (self.headers.get("Host") or "").rsplit(":", 1)[0].strip("[]")
        return _is_loopback(host)

    def _headers(self, status: HTTPStatus, kind: str) -> None:
        self.send_response(status)
        self.send_header("Content-Type", f"{kind}; charset=utf-8")
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header(
            "Content-Security-Policy",
            "default-src 'self'; img-src 'self' data:; frame-ancestors 'none'",
        )

    def _send(self, status: HTTPStatus, body: bytes, kind: str) -> None:
        self._headers(status, kind)
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def _stream(self) -> None:
        self._headers(HTTPStatus.OK, "text/event-stream")
        self.end_headers()
        feed = self.feed
        try:
            seen, first = feed.init()
            self._event("init", first)
            while not feed.closed:
                newest = feed.wait(seen, KEEPALIVE_S)
                if feed.closed:
                    break
                if newest == seen:
                    self.wfile.write(b": keep-alive\n\n")
                    self.wfile.flush()
                    continue
                seen, update = feed.delta(seen)
                self._event("update", update)
        except (BrokenPipeError, ConnectionResetError):
            pass  # the page went away

    def _event(self, name: str, data: dict[str, Any]) -> None:
        self.wfile.write(f"event: {name}\ndata: {json.dumps(data)}\n\n".encode())
        self.wfile.flush()


def _handler(feed: LiveFeed, bound_host: str) -> type[_LiveHandler]:
    """The handler class of one server: its feed, and whether to check the Host header."""
    attrs = {"feed": feed, "loopback": _is_loopback(bound_host)}
    return type("LiveHandler", (_LiveHandler,), attrs)


__all__ = [
    "DEFAULT_WEB_ADDRESS",
    "DEFAULT_WINDOW_S",
    "PUSH_S",
    "LiveFeed",
    "LiveServer",
    "banded_signals",
    "parse_address",
    "schema",
]
