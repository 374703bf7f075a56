"""sd_notify over real AF_UNIX datagram sockets: a path in a temp dir and the abstract namespace."""

from __future__ import annotations

import os
import socket
import uuid

import pytest

from can_mass.services.systemd import SystemdNotifier, notify_address, watchdog_interval_s


@pytest.fixture
def notify_socket(tmp_path):
    """A datagram socket systemd would listen on; yields (its path, the socket)."""
    path = tmp_path / "notify"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(path))
    sock.settimeout(2.0)
    try:
        yield str(path), sock
    finally:
        sock.close()


def test_ready_status_watchdog_stopping_arrive_as_datagrams(notify_socket):
    path, sock = notify_socket
    with SystemdNotifier({"NOTIFY_SOCKET": path}) as notifier:
        assert notifier.enabled and notifier.watchdog_s is None
        assert notifier.ready("resumed from\n/var/lib/x.json")
        assert sock.recv(4096) == b"READY=1\nSTATUS=resumed from /var/lib/x.json"
        assert notifier.watchdog(123.0)
        assert sock.recv(4096) == b"WATCHDOG=1"
        assert notifier.status("800 frames/s")
        assert sock.recv(4096) == b"STATUS=800 frames/s"
        assert notifier.stopping()
        assert sock.recv(4096) == b"STOPPING=1"
    notifier.close()  # twice is fine


def test_the_abstract_namespace_form():
    name = f"can-mass-test-{uuid.uuid4().hex}"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind("\0" + name)
    sock.settimeout(2.0)
    try:
        with SystemdNotifier({"NOTIFY_SOCKET": "@" + name}) as notifier:
            assert notifier.address == "\0" + name
            assert notifier.ready()
            assert sock.recv(4096) == b"READY=1"
    finally:
        sock.close()


def test_without_notify_socket_nothing_is_sent_and_nothing_fails():
    notifier = SystemdNotifier({})
    assert not notifier.enabled
    assert notifier.ready("x") is False and notifier.watchdog() is False
    assert notify_address("") is None


def test_a_vanished_socket_is_logged_once_and_never_raises(tmp_path, caplog):
    notifier = SystemdNotifier({"NOTIFY_SOCKET": str(tmp_path / "gone")})
    with caplog.at_level("WARNING", logger="can_mass.services.systemd"):
        assert notifier.ready() is False
        assert notifier.watchdog() is False
    notifier.close()
    assert len(caplog.records) == 1
    assert "cannot notify systemd" in caplog.records[0].getMessage()


def test_a_full_queue_drops_the_message_instead_of_blocking(notify_socket):
    path, _sock = notify_socket
    notifier = SystemdNotifier({"NOTIFY_SOCKET": path})
    sent = [notifier.watchdog() for _ in range(5000)]  # nobody reads: the queue fills
    notifier.close()
    assert sent[0] and not sent[-1]  # dropped, and the call came back


def test_an_unsupported_address_form_is_ignored_with_a_warning(caplog):
    with caplog.at_level("WARNING", logger="can_mass.services.systemd"):
        assert notify_address("vsock:2:1234") is None
    assert "not a socket path" in caplog.text


@pytest.mark.parametrize(
    ("environ", "expected"),
    [
        ({"WATCHDOG_USEC": "10000000"}, 10.0),
        ({"WATCHDOG_USEC": "2500000", "WATCHDOG_PID": str(os.getpid())}, 2.5),
        ({"WATCHDOG_USEC": "2500000", "WATCHDOG_PID": "1"}, None),  # another process's
        ({"WATCHDOG_USEC": "0"}, None),
        ({"WATCHDOG_USEC": "ten"}, None),
        ({}, None),
    ],
)
def test_watchdog_interval(environ, expected):
    assert watchdog_interval_s(environ) == expected


def test_no_watchdog_without_a_notify_socket():
    assert SystemdNotifier({"WATCHDOG_USEC": "1000000"}).watchdog_s is None
