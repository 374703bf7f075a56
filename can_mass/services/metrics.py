"""Prometheus metrics and a health endpoint for a running daemon (``--metrics-port``).

Needs the optional ``metrics`` extra (prometheus-client). Served over HTTP, on
127.0.0.1 unless told otherwise, from a thread of its own:

* ``/metrics``: per corner the mass, its std and the status (as the daemon last sent
  them, decoded from its MassEst frames), the vehicle's total, every EstimatorDiag
  counter, frame rates in and out (and per message received), the latency from the
  frame that completes a sample to the estimate frames as a histogram, and the age of
  the last frame received;
* ``/health``: 200 while sensor frames are fresh (the last SuspAccel frame the node
  took arrived less than ``stale_after_s`` ago, on the node's own clock) and not every
  corner is FAULT; 503 otherwise (no sensor frame yet, the sensors silent, the receive
  loop stuck, every corner FAULT), with a one-line JSON body saying which. Frames of
  other IDs do not make it fresh (issue 21: 20 frames/s of another ID kept it at 200
  while every corner was FAULT).

The numbers are taken in the daemon's own thread, once per ``update_s``, by a periodic
callback of its receive loop (:meth:`MetricsExporter.attach`): the HTTP thread only
reads prometheus-client's own thread-safe metrics, and the health answer compares the
clock with the time of the last frame.
"""

from __future__ import annotations

import json
import logging
import socket
import threading
import time
from collections.abc import Callable, Iterable
from socketserver import ThreadingMixIn
from typing import TYPE_CHECKING, Any, Self
from wsgiref.simple_server import WSGIRequestHandler, WSGIServer, make_server

from can_mass.errors import ConfigError
from can_mass.services.daemon import DaemonStatus, EstimatorDaemon, Published, rates
from can_mass.wire.bus import LOOPBACK_HOST
from can_mass.wire.dbc import CORNERS, DIAG_COUNTERS, EstStatus

if TYPE_CHECKING:
    from prometheus_client import CollectorRegistry

log = logging.getLogger(__name__)

#: Sensor frames are fresh while the last one is younger than this [s] (the node calls
#: a silent corner DEGRADED after 0.1 s and FAULT after 2 s).
STALE_AFTER_S = 1.0
#: Connections the metrics server's socket queues before it accepts them.
LISTEN_BACKLOG = 512
#: Seconds between two updates of the metrics.
UPDATE_S = 1.0
#: Latency histogram buckets [s]: the estimate frames go out every 100 ms.
LATENCY_BUCKETS = (0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0)
STATUS_NAMES = [s.name for s in EstStatus]


def _prometheus() -> Any:
    try:
        import prometheus_client  # noqa: PLC0415  (the optional extra, only with --metrics-port)
    except ImportError as err:
        raise ConfigError(
            "--metrics-port needs prometheus-client: pip install 'can-mass[metrics]'"
        ) from err
    return prometheus_client


def _snake(name: str) -> str:
    """``RxFrames`` -> ``rx_frames``."""
    return "".join("_" + ch.lower() if ch.isupper() else ch for ch in name).lstrip("_")


class _Metrics:
    """The metric objects, in their own registry (nothing global for tests to reset)."""

    def __init__(self, registry: CollectorRegistry) -> None:
        """Declare every metric in ``registry`` (over 50 lines: one declaration per metric)."""
        p = _prometheus()
        corner = ["corner"]
        self.mass = p.Gauge(
            "can_mass_corner_mass_kg", "Sprung mass estimate", corner, registry=registry
        )
        self.std = p.Gauge(
            "can_mass_corner_mass_std_kg", "1-sigma of the mass", corner, registry=registry
        )
        self.status = p.Enum(
            "can_mass_corner_status",
            "EstStatus of the corner",
            corner,
            states=STATUS_NAMES,
            registry=registry,
        )
        self.total = p.Gauge("can_mass_vehicle_mass_kg", "Total sprung mass", registry=registry)
        self.total_std = p.Gauge(
            "can_mass_vehicle_mass_std_kg", "1-sigma of the total", registry=registry
        )
        self.total_status = p.Enum(
            "can_mass_vehicle_status",
            "EstStatus of the total",
            states=STATUS_NAMES,
            registry=registry,
        )
        # Counters (exposed with the _total suffix), so that rate() and increase() apply:
        # the node's counts only grow, from the first start on (they survive restarts).
        self.diag = {
            name: p.Counter(
                f"can_mass_diag_{_snake(name)}",
                f"EstimatorDiag counter {name} (cumulative since the first start)",
                registry=registry,
            )
            for name in DIAG_COUNTERS
        }
        #: What each diag counter was last set to (a Counter is only ever increased).
        self.diag_seen = dict.fromkeys(DIAG_COUNTERS, 0)
        self.rate = p.Gauge(
            "can_mass_frames_per_second", "Frames per second", ["direction"], registry=registry
        )
        self.rate_by_message = p.Gauge(
            "can_mass_received_frames_per_second",
            "Frames per second received, by message",
            ["message"],
            registry=registry,
        )
        self.latency = p.Histogram(
            "can_mass_latency_seconds",
            "From the frame that completes a sample to its estimate frames on the bus",
            buckets=LATENCY_BUCKETS,
            registry=registry,
        )
        self.age = p.Gauge(
            "can_mass_last_frame_age_seconds",
            "Age of the last frame received",
            registry=registry,
        )


def _set(gauge: Any, value: float | None) -> None:
    gauge.set(float("nan") if value is None else value)


class MetricsExporter:
    """``/metrics`` and ``/health`` of ``daemon``; :meth:`attach`, then :meth:`start`.

    Parameters
    ----------
    daemon : EstimatorDaemon
    host : str
        Address to listen on (default 127.0.0.1; ``::1`` and other IPv6 forms work).
    port : int
        TCP port; 0 picks a free one (see :attr:`port` after :meth:`start`).
    stale_after_s : float
        Frames older than this make ``/health`` answer 503.

    Raises
    ------
    ConfigError
        Without prometheus-client, or when the port cannot be listened on.
    """

    def __init__(
        self,
        daemon: EstimatorDaemon,
        host: str = LOOPBACK_HOST,
        port: int = 0,
        stale_after_s: float = STALE_AFTER_S,
    ) -> None:
        p = _prometheus()
        self.daemon = daemon
        self.host = host
        self.stale_after_s = stale_after_s
        self.registry = p.CollectorRegistry()
        self._m = _Metrics(self.registry)
        self._m.age.set_function(self._frame_age_or_nan)
        self._before: DaemonStatus | None = None
        #: The corners' statuses as last sent, at the last update (for /health).
        self._statuses: tuple[str | None, ...] = (None,) * len(CORNERS)
        self._latencies_seen = 0
        self._requested_port = port
        self.port: int | None = None
        self._server: WSGIServer | None = None
        self._thread: threading.Thread | None = None
        self._metrics_app = p.make_wsgi_app(self.registry)

    # ------------------------------------------------------------------ numbers
    def attach(self, update_s: float = UPDATE_S) -> None:
        """Update the metrics every ``update_s`` from the daemon's receive loop."""
        self.update()
        self.daemon.loop.every(update_s, self.update)

    def update(self, now: float | None = None) -> None:
        """Take the daemon's numbers into the metrics (in the daemon's thread)."""
        m = self._m
        after = self.daemon.status(now)
        before = self._before or after
        self._before = after
        for name, pub in zip(CORNERS, after.corners, strict=True):
            self._corner(name, pub)
        self._statuses = tuple(None if pub is None else pub.status for pub in after.corners)
        if after.vehicle is not None:
            _set(m.total, after.vehicle.mass)
            _set(m.total_std, after.vehicle.std)
            m.total_status.state(after.vehicle.status)
        for name, value in after.counters.items():
            # The node's counts never go down; were one to, the counter keeps its value.
            m.diag[name].inc(max(0, value - m.diag_seen[name]))
            m.diag_seen[name] = max(value, m.diag_seen[name])
        rx, tx = rates(before, after)
        m.rate.labels("received").set(rx)
        m.rate.labels("sent").set(tx)
        dt = after.at_s - before.at_s
        for message, count in after.rx_by_message.items():
            got = count - before.rx_by_message.get(message, 0)
            m.rate_by_message.labels(message).set(got / dt if dt > 0 else 0.0)
        self._observe_latencies()

    def _corner(self, name: str, pub: Published | None) -> None:
        if pub is None:
            return
        _set(self._m.mass.labels(name), pub.mass)
        _set(self._m.std.labels(name), pub.std)
        self._m.status.labels(name).state(pub.status)

    def _observe_latencies(self) -> None:
        report = self.daemon.report
        new = min(report.latency_count - self._latencies_seen, len(report.latencies_s))
        self._latencies_seen = report.latency_count
        recent = list(report.latencies_s)[len(report.latencies_s) - new :] if new > 0 else []
        for value in recent:
            self._m.latency.observe(value)

    def _frame_age_or_nan(self) -> float:
        age = self.frame_age_s()
        return float("nan") if age is None else age

    def frame_age_s(self) -> float | None:
        """Seconds since the last frame the daemon received; None before the first."""
        last = self.daemon.last_frame_at
        return None if last is None else time.monotonic() - last

    def sensor_age_s(self) -> float | None:
        """Seconds since the last sensor frame the node took; None before the first."""
        last = self.daemon.last_sensor_frame_at
        return None if last is None else time.monotonic() - last

    def health(self) -> tuple[bool, dict[str, Any]]:
        """(healthy, the body of /health): see the module docstring."""
        age = self.sensor_age_s()
        statuses = self._statuses
        all_fault = all(s == EstStatus.FAULT.name for s in statuses)
        if age is None:
            reason = "no sensor frame received yet"
        elif age >= self.stale_after_s:
            reason = "sensor frames stale"
        elif all_fault:
            reason = "every corner is FAULT"
        else:
            reason = "ok"
        frame_age = self.frame_age_s()
        return reason == "ok", {
            "status": reason,
            "last_sensor_frame_age_s": None if age is None else round(age, 3),
            "last_frame_age_s": None if frame_age is None else round(frame_age, 3),
            "stale_after_s": self.stale_after_s,
            "corners": dict(zip(CORNERS, statuses, strict=True)),
        }

    # ------------------------------------------------------------------ HTTP
    def _app(self, environ: dict[str, Any], start_response: Callable[..., Any]) -> Iterable[bytes]:
        if environ.get("PATH_INFO") == "/health":
            return self._health(start_response)
        result: Iterable[bytes] = self._metrics_app(environ, start_response)
        return result

    def _health(self, start_response: Callable[..., Any]) -> list[bytes]:
        healthy, answer = self.health()
        body = json.dumps(answer).encode()
        start_response(
            "200 OK" if healthy else "503 Service Unavailable",
            [("Content-Type", "application/json"), ("Content-Length", str(len(body)))],
        )
        return [body]

    def start(self) -> Self:
        """Listen and serve in a thread; :attr:`port` is the port listened on."""
        server_class = _ServerV6 if ":" in self.host else _Server
        try:
            server = make_server(
                self.host,
                self._requested_port,
                self._app,
                server_class=server_class,
                handler_class=_QuietHandler,
            )
        except OSError as err:
            raise ConfigError(
                f"cannot serve metrics on {self.host}:{self._requested_port}: {err.strerror}"
            ) from err
        self._server = server
        self.port = server.server_port
        self._thread = threading.Thread(
            target=server.serve_forever,
            kwargs={"poll_interval": 0.1},
            name=f"can-mass-metrics-{self.port}",
            daemon=True,
        )
        self._thread.start()
        log.info("metrics on http://%s:%d/metrics, health on /health", self.host, self.port)
        return self

    def stop(self) -> None:
        """Stop serving and join the threads; safe to call twice."""
        server, thread = self._server, self._thread
        self._server = self._thread = None
        if server is None:
            return
        server.shutdown()
        server.server_close()
        if thread is not None:
            thread.join()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


class _Server(ThreadingMixIn, WSGIServer):
    # Requests end quickly; joining them on close keeps a stopped exporter thread-free.
    daemon_threads = False
    block_on_close = True
    # socketserver's listen backlog of 5 refused connections of a burst of scrapes and
    # health checks (issue 21: 113 errors of 200 concurrent requests).
    request_queue_size = LISTEN_BACKLOG


class _ServerV6(_Server):
    address_family = socket.AF_INET6


class _QuietHandler(WSGIRequestHandler):
    """No access log on stderr: a scrape every few seconds is not news."""

    def log_message(self, format: str, *args: Any) -> None:
        log.debug("metrics: " + format, *args)


__all__ = ["STALE_AFTER_S", "MetricsExporter"]
