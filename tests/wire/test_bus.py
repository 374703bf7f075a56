"""Opening buses through python-can's configuration: arguments > environment > file."""

from __future__ import annotations

import errno
import os

import can
import pytest

from can_mass.errors import BusError, ConfigError
from can_mass.wire.bus import (
    CAN_INV_FILTER,
    DEFAULT_REMOTE_URL,
    NO_FRAMES,
    close_bus,
    exact_filters,
    narrowed_filters,
    open_bus,
    resolve_bus_config,
)
from can_mass.wire.codec import Encoder, FrameChecker, FrameClass
from tests.support import accel_frame, free_port

pytestmark = pytest.mark.usefixtures("no_ambient_can_config")


def test_send_and_receive_on_the_virtual_bus():
    enc = Encoder()
    with open_bus("virtual", "wire-test") as tx, open_bus("virtual", "wire-test") as rx:
        for k in range(20):
            tx.send(accel_frame(enc, k))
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


def _passes(filters, frames, channel):
    """The frames a virtual bus with ``filters`` delivers (python-can's own matching)."""
    rx = can.Bus(interface="virtual", channel=channel, can_filters=filters)
    tx = can.Bus(interface="virtual", channel=channel)
    try:
        for fid, ext in frames:
            tx.send(can.Message(arbitration_id=fid, is_extended_id=ext, data=bytes(8)))
        return [(m.arbitration_id, m.is_extended_id) for m in iter(lambda: rx.recv(0.05), None)]
    finally:
        rx.shutdown()
        tx.shutdown()


def test_a_users_filter_narrows_the_ids_a_process_takes():
    own = exact_filters([0x100, 0x101, 0x200]) + exact_filters([0x18EAFC00], extended=True)
    frames = [(0x100, False), (0x101, False), (0x200, False), (0x102, False), (0x18EAFC00, True)]
    assert _passes(own, frames, "own") == [frames[0], frames[1], frames[2], frames[4]]
    narrowed = narrowed_filters(own, [{"can_id": 0x100, "can_mask": 0x7FE}])
    assert _passes(narrowed, frames, "narrowed") == [(0x100, False), (0x101, False)]
    assert narrowed_filters(own, None) == own


def test_a_filter_that_leaves_nothing_or_is_inverted_is_a_config_error():
    own = exact_filters([0x100, 0x200])
    with pytest.raises(ConfigError, match=r"--filter 300:7FF passes none of .*0x100, 0x200"):
        narrowed_filters(own, [{"can_id": 0x300, "can_mask": 0x7FF}])
    with pytest.raises(ConfigError, match="inverted"):
        narrowed_filters(own, [{"can_id": 0x100 | CAN_INV_FILTER, "can_mask": 0x7FF}])


def test_a_sender_takes_no_frames_whatever_its_filter():
    frames = [(0x000, False), (0x7FF, False), (0x800, True), (0x1FFFFFFF, True)]
    assert _passes(NO_FRAMES, frames, "nothing") == []
    assert narrowed_filters(NO_FRAMES, [{"can_id": 0x100, "can_mask": 0x7FF}]) == NO_FRAMES


@pytest.mark.parametrize(
    ("code", "channel", "hint"),
    [
        (errno.EAFNOSUPPORT, "vcan0", "this kernel has no SocketCAN; on Linux with the vcan"),
        (errno.ENODEV, "vcan1", "no such interface; create it: sudo modprobe vcan; "),
        (errno.ENODEV, "can0", "no such interface; `ip link` lists them"),
    ],
)
def test_socketcan_errors_say_how_to_get_the_interface(code, channel, hint, monkeypatch):
    def refuse(**config):
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr(can, "Bus", refuse)
    with pytest.raises(BusError, match=rf"\[Errno {code}\] ") as raised:
        open_bus("socketcan", channel)
    assert hint in str(raised.value)
    if channel.startswith("vcan"):
        assert (
            f"sudo modprobe vcan; sudo ip link add dev {channel} type vcan; "
            f"sudo ip link set up {channel}"
        ) in str(raised.value)


def test_what_a_process_takes_goes_to_the_kernel_only(monkeypatch):
    own = exact_filters([0x110, 0x111])
    bus = open_bus("virtual", "consumes", consumes=own)
    try:  # python-can would filter in Python, stopping recv(timeout=0) at a foreign frame
        assert bus.filters is None
    finally:
        close_bus(bus)
    user = [{"can_id": 0x110, "can_mask": 0x7FF}]
    with pytest.raises(ConfigError, match="passes none"):  # checked on every interface
        open_bus(
            "virtual", "consumes", consumes=own, can_filters=[{"can_id": 1, "can_mask": 0x7FF}]
        )
    opened = {}
    monkeypatch.setattr(can, "Bus", lambda **config: opened.update(config))
    open_bus("socketcan", "can0", consumes=own, can_filters=user)
    assert opened["can_filters"] == [{"can_id": 0x110, "can_mask": 0x7FF, "extended": False}]
