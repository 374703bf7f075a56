"""Opening buses through python-can's configuration, the loopback remote server, and
cyclic sending; in-process over `virtual`, and across two processes over `remote`."""

from __future__ import annotations

import argparse
import subprocess
import sys
import textwrap
from pathlib import Path

import can
import pytest

from can_mass.errors import BusError
from can_mass.wire.bus import (
    BUS_FAULTS,
    DEFAULT_REMOTE_URL,
    PeriodicSender,
    RemoteBusServer,
    add_bus_arguments,
    close_bus,
    free_port,
    open_bus,
    open_bus_from_args,
    resolve_bus_config,
    translate_bus_faults,
)
from can_mass.wire.codec import Encoder, FrameChecker, FrameClass

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(autouse=True)
def _no_ambient_can_config(monkeypatch, tmp_path):
    """The developer's ~/.canrc or CAN_* variables must not change these tests."""
    for var in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_BITRATE", "CAN_CONFIG"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr(can.util, "CONFIG_FILES", [str(tmp_path / "no-such-can.conf")])
    monkeypatch.setattr(can, "rc", {})


def _accel(enc, index):
    return enc.encode(
        "SuspAccel_FL",
        {
            "SensorStatus": 0,
            "SampleIndex": index,
            "SprungAccel": 0.1 * index,
            "UnsprungAccel": -0.2 * index,
        },
    )


def test_send_and_receive_on_the_virtual_bus():
    enc = Encoder()
    with open_bus("virtual", "wire-test") as tx, open_bus("virtual", "wire-test") as rx:
        for k in range(20):
            tx.send(_accel(enc, k))
        checker = FrameChecker()
        results = [checker.check(rx.recv(1.0)) for _ in range(20)]
        assert rx.recv(0.0) is None
    assert [r.frame_class for r in results] == [FrameClass.OK] * 20
    assert [r.values["SampleIndex"] for r in results] == list(range(20))


def test_environment_configures_the_bus(monkeypatch):
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", "from-env")
    config = resolve_bus_config()
    assert config["interface"] == "virtual" and config["channel"] == "from-env"
    bus = open_bus()
    try:
        assert bus.channel_info == "Virtual bus channel from-env"
    finally:
        close_bus(bus)
        close_bus(bus)  # twice is fine


def test_arguments_override_the_environment(monkeypatch):
    monkeypatch.setenv("CAN_INTERFACE", "remote")
    monkeypatch.setenv("CAN_CHANNEL", "ws://127.0.0.1:1/")
    config = resolve_bus_config("virtual", "cli")
    assert (config["interface"], config["channel"]) == ("virtual", "cli")


def test_a_config_file_and_its_context(tmp_path):
    conf = tmp_path / "can.ini"
    conf.write_text(
        "[default]\ninterface = virtual\nchannel = from-file\nbitrate = 250000\n"
        "[rig]\ninterface = virtual\nchannel = rig-channel\n"
    )
    assert resolve_bus_config(config_file=str(conf))["channel"] == "from-file"
    assert resolve_bus_config(config_file=str(conf))["bitrate"] == 250000
    assert resolve_bus_config(config_file=str(conf), context="rig")["channel"] == "rig-channel"


def test_remote_without_channel_defaults_to_the_loopback_url():
    assert resolve_bus_config("remote")["channel"] == DEFAULT_REMOTE_URL == "ws://127.0.0.1:54701/"


def test_argparse_options_reach_open_bus():
    parser = argparse.ArgumentParser()
    add_bus_arguments(parser)
    args = parser.parse_args(["--interface", "virtual", "--channel", "argv", "--bitrate", "500000"])
    assert (args.interface, args.channel, args.bitrate, args.bus_config) == (
        "virtual",
        "argv",
        500000,
        None,
    )
    bus = open_bus_from_args(args, receive_own_messages=True)
    try:
        bus.send(can.Message(arbitration_id=0x10, data=b"\x01", is_extended_id=False))
        assert bus.recv(1.0).arbitration_id == 0x10  # receive_own_messages got through
    finally:
        close_bus(bus)
    unset = parser.parse_args([])
    assert (unset.interface, unset.channel, unset.bitrate) == (None, None, None)


def test_no_interface_anywhere_is_one_clear_error():
    with pytest.raises(BusError, match=r"^no CAN interface configured: give --interface"):
        open_bus()


def test_unknown_interface():
    with pytest.raises(
        BusError, match=r"interface 'nosuch', channel 'x'\): Unknown interface type \"nosuch\""
    ):
        open_bus("nosuch", "x")


def test_socketcan_device_that_does_not_exist():
    with pytest.raises(
        BusError,
        match=r"cannot open CAN bus \(interface 'socketcan', "
        r"channel 'nosuchcan9'\)",
    ):
        open_bus("socketcan", "nosuchcan9")


def test_refused_remote_connection_names_interface_and_channel():
    url = f"ws://127.0.0.1:{free_port()}/"
    with pytest.raises(
        BusError,
        match=rf"cannot open CAN bus \(interface 'remote', channel '{url}'\): .*refused.*"
        r"is `can-mass bus` running",
    ):
        open_bus("remote", url)


def test_remote_bus_server_in_process_exchange():
    enc = Encoder()
    with RemoteBusServer(port=0) as server:
        assert server.url.startswith("ws://127.0.0.1:") and server.port > 0
        assert server._server.server_address[0] == "127.0.0.1"  # never 0.0.0.0
        a = open_bus("remote", server.url)
        b = open_bus("remote", server.url, bitrate=500000)
        try:
            for k in range(10):
                a.send(_accel(enc, k))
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
    neither a CanError); translate_bus_faults makes it a BusError; close never raises."""
    server = RemoteBusServer(port=0).start()
    first = open_bus("remote", server.url)
    second = open_bus("remote", server.url)
    try:
        server.stop()  # clients are disconnected
        with pytest.raises(BUS_FAULTS):
            first.recv(2.0)
        failed = r"CAN bus .* on ws://127\.0\.0\.1:\d+/ failed: "
        with pytest.raises(BusError, match=failed), translate_bus_faults(second):
            second.recv(2.0)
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
            assert proc.wait(timeout=20) == 0
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert [r.frame_class for r in results] == [FrameClass.OK] * 50
    assert [r.values["SampleIndex"] for r in results] == list(range(50))
    assert results[-1].name == "SuspAccel_RL"


def test_periodic_sender_rolls_counters_client_side():
    enc = Encoder()
    index = iter(range(10_000))

    def frames():
        return [_accel(enc, next(index))]

    with open_bus("virtual", "periodic") as tx, open_bus("virtual", "periodic") as rx:
        sender = PeriodicSender(tx, 0.002, frames).start()
        checker = FrameChecker()
        results = [checker.check(rx.recv(2.0)) for _ in range(30)]
        sender.stop()
        sender.stop()
    assert sender.error is None and sender.sent >= 30 and sender.cycles == sender.sent
    assert [r.frame_class for r in results] == [FrameClass.OK] * 30  # counters roll, CRCs match
    assert [r.values["SampleIndex"] for r in results] == list(range(30))
    with pytest.raises(BusError, match=r"period 0 s must be > 0"):
        PeriodicSender(tx, 0, frames)


def test_periodic_sender_stops_on_a_bus_fault():
    bus = open_bus("virtual", "faulty")
    close_bus(bus)  # sending on a shut-down virtual bus raises CanOperationError
    sender = PeriodicSender(bus, 0.001, lambda: [can.Message(arbitration_id=1, data=b"")])
    sender.start()
    sender._thread.join(2.0)
    assert isinstance(sender.error, can.CanError)
    sender.stop()
