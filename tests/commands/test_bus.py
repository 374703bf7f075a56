"""`can-mass bus`: the loopback remote bus server as a foreground process."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from can_mass.cli import main
from can_mass.services.bus_server import RemoteBusServer
from can_mass.wire.bus import BUS_FAULTS, close_bus, open_bus
from can_mass.wire.codec import Encoder, FrameChecker, FrameClass
from tests.support import wait_while_working

REPO = Path(__file__).resolve().parents[2]


def _start_server():
    proc = subprocess.Popen(
        [sys.executable, "-m", "can_mass", "bus", "--port", "0"],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    line = proc.stdout.readline()
    match = re.search(r"ws://127\.0\.0\.1:(\d+)/", line)
    if match is None:
        proc.kill()
        proc.wait()
        pytest.fail(f"can-mass bus printed {line!r}, stderr {proc.stderr.read()!r}")
    return proc, match.group(0)


def test_help_has_examples(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["bus", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "examples:" in out and "can-mass bus --port 0" in out and "127.0.0.1" in out


@pytest.mark.parametrize("stop_signal", [signal.SIGTERM, signal.SIGINT])
def test_serves_separate_clients_and_stops_with_exit_0(stop_signal):
    proc, url = _start_server()
    try:
        enc = Encoder()
        a = open_bus("remote", url)
        b = open_bus("remote", url)
        try:
            for k in range(5):
                a.send(enc.encode("EstimatorCmd", {"Command": 1 + k % 3, "CornerMask": 15}))
            checker = FrameChecker()
            got = [checker.check(b.recv(5.0)) for _ in range(5)]
        finally:
            close_bus(a)
            close_bus(b)
        assert [r.frame_class for r in got] == [FrameClass.OK] * 5
        assert [r.values["Command"] for r in got] == [1, 2, 3, 1, 2]
        proc.send_signal(stop_signal)
        assert wait_while_working(proc) == 0
        assert "stopping" in proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_stops_cleanly_with_a_client_still_connected():
    proc, url = _start_server()
    bus = open_bus("remote", url)
    try:
        proc.send_signal(signal.SIGTERM)
        assert wait_while_working(proc) == 0
    finally:
        close_bus(bus)
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_a_killed_server_is_a_bus_fault_for_its_clients():
    proc, url = _start_server()
    bus = open_bus("remote", url)
    try:
        proc.kill()  # SIGKILL: no close handshake at all
        wait_while_working(proc)
        with pytest.raises(BUS_FAULTS):
            bus.recv(5.0)
    finally:
        close_bus(bus)
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_a_port_in_use_is_one_error_line(capsys):
    with RemoteBusServer(port=0) as holder:
        port = holder.port
        assert main(["bus", "--port", str(port)]) == 1
    err = capsys.readouterr().err
    assert re.fullmatch(rf"error: cannot listen on 127\.0\.0\.1:{port} .*\n", err)
