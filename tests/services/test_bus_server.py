"""The loopback remote bus server, in-process and across two processes."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import can
import pytest

from can_mass.errors import BusError
from can_mass.services.bus_server import RemoteBusServer
from can_mass.services.receive import ReceiveLoop
from can_mass.wire.bus import BUS_FAULTS, NO_FRAMES, close_bus, open_bus
from can_mass.wire.codec import Encoder, FrameChecker, FrameClass
from can_mass.wire.dbc import MESSAGE_IDS
from tests.support import accel_frame, wait_while_working

REPO = Path(__file__).resolve().parents[2]


def test_remote_bus_server_in_process_exchange():
    enc = Encoder()
    with RemoteBusServer(port=0) as server:
        assert server.url.startswith("ws://127.0.0.1:") and server.port > 0
        assert server._server.server_address[0] == "127.0.0.1"  # never 0.0.0.0
        a = open_bus("remote", server.url)
        b = open_bus("remote", server.url, bitrate=500000)
        try:
            for k in range(10):
                a.send(accel_frame(enc, k))
            checker = FrameChecker()
            got = [checker.check(b.recv(2.0)) for _ in range(10)]
            assert a.recv(0.2) is None  # a client does not see its own frames
            assert server.client_count == 2
        finally:
            close_bus(a)
            close_bus(b)
    assert [r.frame_class for r in got] == [FrameClass.OK] * 10
    assert [r.values["SampleIndex"] for r in got] == list(range(10))


def test_stop_is_safe_twice_and_before_start():
    server = RemoteBusServer(port=0)
    server.stop()
    server.start()
    assert server.running
    server.stop()
    server.stop()
    assert not server.running


def test_a_port_in_use_is_a_bus_error():
    with RemoteBusServer(port=0) as first:
        second = RemoteBusServer(port=first.port)
        with pytest.raises(BusError, match=rf"cannot listen on 127\.0\.0\.1:{first.port}"):
            second.start()
    with pytest.raises(BusError, match=r"port 70000 outside \[0, 65535\]"):
        RemoteBusServer(port=70000)


def test_a_dead_server_is_a_bus_fault_not_a_hang():
    """The first recv after the server went away raises (WebsocketClosed or OSError,
    neither a CanError); the receive loop makes it a BusError; close never raises."""
    server = RemoteBusServer(port=0).start()
    first = open_bus("remote", server.url)
    second = open_bus("remote", server.url)
    try:
        server.stop()  # clients are disconnected
        with pytest.raises(BUS_FAULTS):
            first.recv(2.0)
        failed = r"CAN bus .* on ws://127\.0\.0\.1:\d+/ failed: "
        with pytest.raises(BusError, match=failed):
            ReceiveLoop(second, []).run(threading.Event(), duration_s=5.0)
    finally:
        close_bus(first)  # never raises, even now
        close_bus(second)


def test_two_processes_exchange_over_the_loopback_remote_bus(tmp_path):
    """A sender in a separate process, this test as the receiver; the test owns the server."""
    sender = textwrap.dedent(
        """
        import sys, time
        from can_mass.wire.bus import open_bus, close_bus
        from can_mass.wire.codec import Encoder
        bus = open_bus("remote", sys.argv[1])
        print("connected", flush=True)
        sys.stdin.readline()  # wait until the receiver is connected too
        enc = Encoder()
        for k in range(50):
            bus.send(enc.encode("SuspAccel_RL", {"SensorStatus": 0, "SampleIndex": k,
                                                 "SprungAccel": 0.01 * k, "UnsprungAccel": 0.0}))
        time.sleep(0.2)
        close_bus(bus)
        """
    )
    with RemoteBusServer(port=0) as server:
        proc = subprocess.Popen(
            [sys.executable, "-c", sender, server.url],
            cwd=REPO,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            assert proc.stdout.readline().strip() == "connected"
            rx = open_bus("remote", server.url)
            try:
                proc.stdin.write("go\n")
                proc.stdin.flush()
                checker = FrameChecker()
                results = []
                while len(results) < 50:
                    msg = rx.recv(5.0)
                    assert msg is not None, f"only {len(results)} of 50 frames arrived"
                    results.append(checker.check(msg))
            finally:
                close_bus(rx)
            assert wait_while_working(proc) == 0
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert [r.frame_class for r in results] == [FrameClass.OK] * 50
    assert [r.values["SampleIndex"] for r in results] == list(range(50))
    assert results[-1].name == "SuspAccel_RL"


@pytest.mark.slow
def test_a_client_that_does_not_read_loses_its_oldest_frames_not_its_connection(caplog):
    """Issue 11 bounded the server's memory behind a client that never reads; issue 21:
    by dropping that client's oldest frames (counted, logged), not the client. A client
    that reads gets every frame."""
    enc = Encoder()
    total = 20_000
    with RemoteBusServer(port=0, client_queue=1024) as server:
        sender = open_bus("remote", server.url)
        reader = open_bus("remote", server.url)
        idle = open_bus("remote", server.url)  # connected, never reads
        got: list[int] = []

        def read() -> None:
            while len(got) < total and (msg := reader.recv(5.0)) is not None:
                got.append(msg.data[2] | msg.data[3] << 8)

        worker = threading.Thread(target=read)
        worker.start()
        try:
            for k in range(total):
                values = {"SensorStatus": 0, "SampleIndex": k % 65536, "SprungAccel": 0.0}
                sender.send(enc.encode("SuspAccel_FL", {**values, "UnsprungAccel": 0.0}))
                if k % 8 == 7:
                    time.sleep(0.001)  # at most 8k frames/s: the reader keeps up
            worker.join(60)
            dropped = server.dropped_frames
            clients = server.client_count
            idle.send(enc.encode("EstimatorCmd", {"Command": 1, "CornerMask": 15}))
            still_there = reader.recv(5.0)
        finally:
            worker.join(60)
            for bus in (sender, reader, idle):
                close_bus(bus)
    assert clients == 3  # the idle client is still connected
    # What the kernel's buffers did not take of the idle client's frames was dropped.
    assert 0 < dropped < total
    assert got == [k % 65536 for k in range(total)]
    assert still_there is not None and still_there.arbitration_id == MESSAGE_IDS["EstimatorCmd"]
    assert any("reads too slowly" in r.getMessage() for r in caplog.records)


def test_each_client_gets_only_the_frames_its_filters_ask_for():
    """Issue 21: remote clients got every frame (filters applied on SocketCAN only), so a
    storm of other IDs filled the queues of the daemon and of the simulator, which only
    sends. open_bus sends a remote client's filters to the server, which applies them."""
    enc = Encoder()
    with RemoteBusServer(port=0) as server:
        storm = open_bus("remote", server.url)
        sensors = open_bus("remote", server.url, consumes=[_exact(0x110)])
        sends_only = open_bus("remote", server.url, consumes=NO_FRAMES)
        try:
            for k in range(200):
                storm.send(
                    can.Message(arbitration_id=0x0F0 + k % 3, data=bytes(8), is_extended_id=False)
                )
                if k % 50 == 0:
                    storm.send(accel_frame(enc, k))
            got = []
            while (msg := sensors.recv(1.0)) is not None:
                got.append(msg.arbitration_id)
            nothing = sends_only.recv(0.5)
        finally:
            for bus in (storm, sensors, sends_only):
                close_bus(bus)
    assert got == [0x110] * 4
    assert nothing is None


def _exact(fid: int) -> dict[str, object]:
    return {"can_id": fid, "can_mask": 0x7FF, "extended": False}
