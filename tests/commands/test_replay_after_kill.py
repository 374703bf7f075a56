"""Issue 21 defect 2: kill -9 inside the save window, then the captured command replayed.

On main the accepted freshness was saved only with the state, every 5 s: a daemon killed
between a command and the next save, then fed the same frame, obeyed it again (2 of 3
tries), and a fresh state started the freshness at 0. Here a real ``can-mass estimate``
process on the loopback bus (``can-mass bus``) obeys a genuine command, is killed with
SIGKILL as soon as it has acknowledged it (its state is saved only every 60 s, so always
inside the window, and never at all: each restart is from a fresh state), and the next
daemon is fed the captured frame: refused as STALE, 20 times of 20.

The daemons are forked from this (already imported) process and run the real CLI entry
point, so each start costs a fraction of a second instead of a new interpreter's imports.
"""

import multiprocessing
import os
import signal
import time

import can
import pytest

from can_mass.services.command_sender import command_frame
from can_mass.wire.codec import FrameChecker
from can_mass.wire.dbc import ESTIMATOR_CMD_ACK_ID, Command
from can_mass.wire.secoc import CmdResult, write_new_key
from tests.support import BusProcess

pytest.importorskip("cryptography")
pytest.importorskip("can_remote")

TRIES = 20
#: Seconds a daemon may take to start and answer: generous, it only bounds a failure.
START_S = 60.0


def _daemon(argv, log):
    """The child: the real ``can-mass estimate``, its output to ``log``."""
    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o600)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    from can_mass.cli import main  # noqa: PLC0415

    os._exit(main(argv))


class _Sender:
    """The test's own client on the loopback bus: sends frames, reads acknowledgements."""

    def __init__(self, url):
        self.bus = can.Bus(interface="remote", channel=url)
        self.checker = FrameChecker(ids=[ESTIMATOR_CMD_ACK_ID])

    def ack(self, frame, deadline, resend_every=None):
        """The acknowledgement of ``frame``; with ``resend_every`` [s] it is sent again
        until one comes (a probe of a daemon that is still starting)."""
        want = (frame.data[1] & 0x0F, frame.data[1] >> 4, frame.data[3])
        self.bus.send(frame)
        sent_at = time.monotonic()
        while time.monotonic() < deadline:
            msg = self.bus.recv(timeout=0.05)
            if resend_every is not None and time.monotonic() - sent_at > resend_every:
                self.bus.send(frame)
                sent_at = time.monotonic()
            values = None if msg is None else self.checker.check(msg).values
            if (
                values is not None
                and (
                    values["CmdCounter"],
                    values["CmdCommand"],
                    values["CmdFreshnessTrunc"],
                )
                == want
            ):
                return CmdResult(int(values["Result"]))
        return None


def test_a_command_replayed_after_kill_9_is_refused_20_of_20(tmp_path):
    key_file = write_new_key(tmp_path / "cmd.key")
    key = bytes.fromhex(key_file.read_text())
    state = tmp_path / "state.json"
    fork = multiprocessing.get_context("fork")
    with BusProcess() as server:
        argv = [
            "estimate",
            "-i",
            "remote",
            "-c",
            server.url,
            "--state",
            str(state),
            "--save-every",
            "60",
            "--cmd-key-file",
            str(key_file),
            "--poll-ms",
            "5",
        ]
        from can_mass.cli import main  # noqa: PLC0415

        assert main([*argv, "--reset-freshness", "0"]) == 0
        sender = _Sender(server.url)
        # A forged probe (wrong key): answered BAD_MAC once a daemon listens.
        probe = command_frame(Command.HOLD, 1, 0, key=bytes(16), freshness=15)
        children = []

        def start():
            child = fork.Process(target=_daemon, args=(argv, str(tmp_path / "daemon.log")))
            child.start()
            children.append(child)
            got = sender.ack(probe, time.monotonic() + START_S, resend_every=0.2)
            assert got is CmdResult.BAD_MAC, (tmp_path / "daemon.log").read_text()[-2000:]
            return child

        def kill(child):
            os.kill(child.pid, signal.SIGKILL)
            child.join()
            assert child.exitcode == -signal.SIGKILL

        refused = []
        try:
            daemon = start()
            for i in range(1, TRIES + 1):
                genuine = command_frame(Command.HOLD, 0b0001, i % 15, key=key, freshness=i)
                assert sender.ack(genuine, time.monotonic() + START_S) is CmdResult.ACCEPTED
                kill(daemon)  # obeyed, acknowledged, its state not saved: inside the window
                daemon = start()
                refused.append(sender.ack(genuine, time.monotonic() + START_S))
            kill(daemon)
        finally:
            for child in children:
                if child.is_alive():
                    os.kill(child.pid, signal.SIGKILL)
                    child.join()
            sender.bus.shutdown()
    assert refused == [CmdResult.STALE] * TRIES
    assert not state.exists()  # never saved: every restart was from a fresh state
