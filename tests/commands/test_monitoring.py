"""A real daemon process watched as systemd and Prometheus would: the notify socket, /metrics,
/health, and the log options."""

from __future__ import annotations

import json
import math
import os
import socket
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from can_mass.cli import main
from can_mass.testing import ProgressDeadline
from tests.support import (
    BusProcess,
    can_mass,
    cpu_ticks,
    datagrams,
    free_port,
    http_get,
    notify_socket,
    stop,
)


def _wait_get(
    url: str,
    working: subprocess.Popen[str],
    until: Callable[[int, str], bool] = lambda status, body: True,
) -> tuple[int, str]:
    """GET ``url`` until ``until(status, body)``: for as long as ``working`` uses CPU, and
    at most while it uses 30 s of CPU (the process's own time, not the wall clock's)."""
    stalled = ProgressDeadline(30.0)
    budget = cpu_ticks(working) + 30 * os.sysconf("SC_CLK_TCK")
    while True:
        try:
            status, body = http_get(url)
            if until(status, body):
                return status, body
        except OSError:  # not listening yet
            pass
        used = cpu_ticks(working)
        assert not stalled.expired(used), f"{url}: {working.args} used no CPU for 30 s"
        assert used < budget, f"{url}: not so after 30 s of {working.args}'s CPU time"
        time.sleep(0.1)


@pytest.mark.slow
def test_a_daemon_under_systemd_and_prometheus():
    with notify_socket() as (path, notify):
        _run_watched_daemon(notify, path)


def _run_watched_daemon(notify: socket.socket, path: str) -> None:
    parser = pytest.importorskip("prometheus_client.parser")  # the metrics extra
    port = free_port()
    env = dict(os.environ, NOTIFY_SOCKET=path, WATCHDOG_USEC="1000000")
    with BusProcess() as bus:
        remote = ["--interface", "remote", "--channel", bus.url]
        est = can_mass("estimate", *remote, "--no-state", "--metrics-port", str(port), env=env)
        sim = None
        try:
            ready = datagrams(notify, "READY=1", 30.0, working=(est,))
            assert ready[-1].startswith("READY=1\nSTATUS=no state file"), ready
            # Pinged again and again (every 0.5 s, half of WATCHDOG_USEC: the interval is
            # tests/test_systemd_unit.py's to check); counted, not timed.
            pings = datagrams(notify, "WATCHDOG=1", 30.0, working=(est,))
            pings += datagrams(notify, "WATCHDOG=1", 30.0, working=(est,))
            assert pings.count("WATCHDOG=1") >= 2, pings
            base = f"http://127.0.0.1:{port}"
            status, body = _wait_get(base + "/health", est)
            assert status == 503 and json.loads(body)["status"] == "no sensor frame received yet"
            # Long enough to be still driving when the metrics are read; stopped after.
            sim = can_mass("simulate", *remote, "--duration", "120", "--speedup", "2")
            _wait_get(base + "/health", est, until=lambda status, body: status == 200)

            def samples_of(text: str) -> dict[tuple[str, tuple[tuple[str, str], ...]], float]:
                return {
                    (s.name, tuple(sorted(s.labels.items()))): s.value
                    for f in parser.text_string_to_metric_families(text)
                    for s in f.samples
                }

            def counted(status: int, text: str) -> bool:  # past a few metric updates
                got = samples_of(text) if status == 200 else {}
                # And past INIT (8 s of driving), which publishes no mass: NaN here.
                rl = got.get(("can_mass_corner_mass_kg", (("corner", "RL"),)), math.nan)
                return (
                    got.get(("can_mass_latency_seconds_count", ()), 0) > 10
                    and got.get(("can_mass_diag_rx_frames_total", ()), 0) > 2000
                    and math.isfinite(rl)
                )

            status, text = _wait_get(base + "/metrics", est, until=counted)
            samples = samples_of(text)
            rx = samples[("can_mass_frames_per_second", (("direction", "received"),))]
            assert (
                200 < rx <= 1700
            )  # at most the simulator's 4 x 200 Hz at 2x (a busy machine lags)
            assert samples[("can_mass_diag_rx_frames_total", ())] > 1000
            assert samples[("can_mass_diag_crc_errors_total", ())] == 0
            assert 100 < samples[("can_mass_corner_mass_kg", (("corner", "RL"),))] < 3000
            assert samples[("can_mass_latency_seconds_count", ())] > 10
            stop(sim)  # the frames stop
            status, body = _wait_get(base + "/health", est, until=lambda status, _: status == 503)
            assert json.loads(body)["status"] == "sensor frames stale"
        finally:
            code, _, err = stop(est)
            if sim is not None:
                stop(sim)
    assert code == 0, err
    assert any("STOPPING=1" in d for d in datagrams(notify, "STOPPING=1", 5.0)), "no STOPPING"


def test_log_file_and_level_are_configured_once_and_undone(tmp_path):
    log = tmp_path / "est.log"
    argv = ["estimate", "-i", "virtual", "-c", "log-test", "--no-state", "--duration", "0.2"]
    assert main([*argv, "--metrics-port", "0", "--log-file", str(log)]) == 0
    text = log.read_text()
    assert " INFO can_mass.services.metrics: metrics on http://127.0.0.1:" in text
    assert text[:4].isdigit()  # a timestamp first
    assert main([*argv, "--metrics-port", "0", "--log-file", str(log), "--log-level", "error"]) == 0
    assert log.read_text() == text  # nothing below ERROR was added
    import logging  # noqa: PLC0415

    assert not logging.getLogger("can_mass").handlers  # undone after each run


def test_a_log_file_that_cannot_be_written_is_one_error_line(tmp_path, capsys):
    bad = tmp_path / "no" / "such" / "dir.log"
    assert main(["gateway", "-i", "virtual", "--duration", "0.1", "--log-file", str(bad)]) == 1
    assert capsys.readouterr().err == (
        f"error: cannot write log file {bad}: No such file or directory\n"
    )


def test_the_log_options_go_before_or_after_the_subcommand():
    from can_mass.cli import build_parser  # noqa: PLC0415

    parser = build_parser()
    assert parser.parse_args(["--log-level", "debug", "gateway"]).log_level == "DEBUG"
    assert parser.parse_args(["gateway", "--log-level", "warning"]).log_level == "WARNING"
    assert parser.parse_args(["gateway"]).log_level == "INFO"
    assert Path(parser.parse_args(["bus", "--log-file", "x.log"]).log_file) == Path("x.log")
