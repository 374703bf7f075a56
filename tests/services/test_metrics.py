"""The daemon's status line and its Prometheus metrics and /health, in-process."""

from __future__ import annotations

import json
import logging
import threading
import time

import can
import pytest

from can_mass.core.node import EstimatorNode
from can_mass.core.pipeline import PipelineConfig
from can_mass.errors import ConfigError
from can_mass.estimation import PceMlConfig
from can_mass.services.daemon import EstimatorDaemon, status_line
from can_mass.services.metrics import MetricsExporter
from can_mass.wire.codec import decode_reference
from can_mass.wire.dbc import CORNERS, DIAG_COUNTERS, MASS_EST_IDS, EstStatus
from tests.support import http_get


@pytest.fixture
def fed_daemon(frames):
    """A daemon (not running) that has taken the first 30 s of the drive, frame by frame."""
    bus = can.Bus(interface="virtual", channel="test-metrics")
    # Unpaced: what it sent is its estimates after 30 s, not the first burst the ICD's
    # cycle lets out of frames that come 30 s at once (those are INIT, without values).
    # The per-corner estimator of the quarter-car drive (the vehicle estimator is INIT at 30 s).
    node = EstimatorNode(PipelineConfig(estimator=PceMlConfig()), keep_published=False)
    daemon = EstimatorDaemon(bus, node, send_speedup=None)
    try:
        for msg in frames[: 30 * 800]:
            daemon.on_message_received(msg)
        daemon.loop.stats.frames = 30 * 800  # what the loop would have counted
        yield daemon
    finally:
        bus.shutdown()


def _samples(text: str) -> dict[tuple[str, tuple[tuple[str, str], ...]], float]:
    return {
        (s.name, tuple(sorted(s.labels.items()))): s.value
        for family in pytest.importorskip(
            "prometheus_client.parser"
        ).text_string_to_metric_families(text)
        for s in family.samples
    }


def test_the_status_line_has_rates_faults_and_the_estimates_as_sent(fed_daemon, caplog):
    before = fed_daemon.status(now=100.0)
    after = fed_daemon.status(now=110.0)
    assert after.frames_in == 24000 and after.rx_by_message["SuspAccel_RL"] == 6000
    expected_fl = decode_reference(MASS_EST_IDS[0], fed_daemon.last_sent[MASS_EST_IDS[0]].data)
    assert after.corners[0].mass == pytest.approx(expected_fl["SprungMass"], abs=1e-9)
    assert after.corners[0].status == EstStatus(expected_fl["EstStatus"]).name
    line = status_line(before, after)  # the same counts 10 s apart
    assert line.startswith("0 frames/s in") and "faults Overruns" in line
    for name in CORNERS:
        assert f"{name} {after.corners[CORNERS.index(name)].mass:.1f} +/- " in line
    with caplog.at_level(logging.INFO, logger="can_mass.services.daemon"):
        fed_daemon.log_status()
    assert [r.getMessage() for r in caplog.records][-1].endswith(line.split(" | ", 2)[2])


def test_a_scrape_serves_what_the_daemon_did(fed_daemon):
    pytest.importorskip("prometheus_client")  # the metrics extra (CI installs it with dev)
    exporter = MetricsExporter(fed_daemon, port=0)
    exporter.update(now=time.monotonic())
    with exporter:
        status, text = http_get(f"http://127.0.0.1:{exporter.port}/metrics")
    assert status == 200
    got = _samples(text)
    st = fed_daemon.status()
    for c, name in enumerate(CORNERS):
        assert got[("can_mass_corner_mass_kg", (("corner", name),))] == st.corners[c].mass
        assert got[("can_mass_corner_mass_std_kg", (("corner", name),))] == st.corners[c].std
        state = (("can_mass_corner_status", st.corners[c].status), ("corner", name))
        assert got[("can_mass_corner_status", state)] == 1.0
    counters = fed_daemon.node.diag_counters()
    assert set(counters) == set(DIAG_COUNTERS)
    for name, value in counters.items():
        metric = "can_mass_diag_" + "".join(
            "_" + ch.lower() if ch.isupper() else ch for ch in name
        ).lstrip("_")
        assert got[(metric + "_total", ())] == value, name
        assert f"# TYPE {metric}_total counter" in text
    assert got[("can_mass_diag_rx_frames_total", ())] == 24000
    report = fed_daemon.report
    assert got[("can_mass_latency_seconds_count", ())] == report.latency_count == 300
    assert got[("can_mass_vehicle_mass_kg", ())] == st.vehicle.mass


def test_health_is_200_while_sensor_frames_are_fresh_and_503_when_they_stop(fed_daemon, frames):
    pytest.importorskip("prometheus_client")  # the metrics extra (CI installs it with dev)
    exporter = MetricsExporter(fed_daemon, port=0, stale_after_s=0.3)
    exporter.update()
    with exporter:
        url = f"http://127.0.0.1:{exporter.port}/health"
        fed_daemon.on_message_received(frames[30 * 800])  # the next sensor frame
        status, body = http_get(url)
        assert status == 200 and json.loads(body)["status"] == "ok"
        time.sleep(0.4)
        status, body = http_get(url)
        assert status == 503 and json.loads(body)["status"] == "sensor frames stale"
    exporter.stop()  # twice is fine


def test_frames_of_other_ids_do_not_make_health_fresh(fed_daemon):
    """Issue 21: with the sensors silent and frames of other IDs coming, /health said 200
    "ok" while every corner was FAULT."""
    pytest.importorskip("prometheus_client")
    exporter = MetricsExporter(fed_daemon, port=0, stale_after_s=0.3)
    with exporter:
        url = f"http://127.0.0.1:{exporter.port}/health"
        time.sleep(0.4)  # the sensors fall silent
        for fid in (0x0F0, 0x123, 0x7FF):  # a command, a foreign ID, another
            fed_daemon.on_message_received(
                can.Message(arbitration_id=fid, data=bytes(8), is_extended_id=False)
            )
        status, body = http_get(url)
    answer = json.loads(body)
    assert status == 503 and answer["status"] == "sensor frames stale"
    assert answer["last_frame_age_s"] < answer["last_sensor_frame_age_s"]


def test_health_is_503_when_every_corner_is_fault(fed_daemon, frames):
    pytest.importorskip("prometheus_client")
    exporter = MetricsExporter(fed_daemon, port=0, stale_after_s=60.0)
    fed_daemon.on_message_received(frames[30 * 800])  # fresh
    fault = dict.fromkeys(CORNERS, EstStatus.FAULT.name)
    healthy, before = exporter.health()
    # Every corner's sensor silent long enough, on the node's clock: FAULT all round.
    for frame in fed_daemon.node.tick(time.monotonic() + 3.0):
        fed_daemon.last_sent[frame.arbitration_id] = frame
    exporter.update()
    sick, after = exporter.health()
    assert healthy and before["status"] == "ok" and before["corners"] != fault
    assert not sick and after["status"] == "every corner is FAULT"
    assert after["corners"] == fault


def test_no_frame_yet_is_503_and_a_busy_port_is_a_config_error():
    pytest.importorskip("prometheus_client")  # the metrics extra (CI installs it with dev)
    bus = can.Bus(interface="virtual", channel="test-metrics-empty")
    try:
        daemon = EstimatorDaemon(bus, EstimatorNode(keep_published=False))
        with MetricsExporter(daemon, port=0) as first:
            status, body = http_get(f"http://127.0.0.1:{first.port}/health")
            assert status == 503 and json.loads(body)["last_frame_age_s"] is None
            with pytest.raises(
                ConfigError, match=rf"cannot serve metrics on 127.0.0.1:{first.port}"
            ):
                MetricsExporter(daemon, port=first.port).start()
    finally:
        bus.shutdown()


def _burst(url: str, count: int) -> list[str]:
    """``count`` GETs at once (a barrier releases them together); the failures."""
    barrier = threading.Barrier(count)
    failures: list[str] = []

    def get() -> None:
        barrier.wait()
        try:
            status, _ = http_get(url)
            if status not in (200, 503):
                failures.append(str(status))
        except OSError as err:
            failures.append(repr(err))

    workers = [threading.Thread(target=get) for _ in range(count)]
    for w in workers:
        w.start()
    for w in workers:
        w.join(60)
    return failures


def test_200_concurrent_requests_all_get_an_answer(fed_daemon):
    """Issue 21: with socketserver's listen backlog of 5, 113 of 200 failed."""
    pytest.importorskip("prometheus_client")
    with MetricsExporter(fed_daemon, port=0) as exporter:
        failures = _burst(f"http://127.0.0.1:{exporter.port}/health", 200)
        backlog = exporter._server.request_queue_size
    assert failures == [] and backlog >= 200


def test_diag_counters_are_prometheus_counters_that_follow_the_node(fed_daemon, frames):
    pytest.importorskip("prometheus_client")
    exporter = MetricsExporter(fed_daemon, port=0)
    exporter.update(now=time.monotonic())
    for msg in frames[30 * 800 : 31 * 800]:  # one more second of the drive
        fed_daemon.on_message_received(msg)
    exporter.update(now=time.monotonic())
    exporter.update(now=time.monotonic())  # taking the same counts twice adds nothing
    with exporter:
        _, text = http_get(f"http://127.0.0.1:{exporter.port}/metrics")
    got = _samples(text)
    assert "# TYPE can_mass_diag_rx_frames_total counter" in text
    assert got[("can_mass_diag_rx_frames_total", ())] == 31 * 800
    assert ("can_mass_diag_rx_frames", ()) not in got  # no Gauge of that name is left
