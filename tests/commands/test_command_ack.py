"""Issue 21 defect 6: ``can-mass command`` learns what the daemon made of its command.

On main it printed "sent RESUME" and exited 0 whether the daemon obeyed, refused (another
sender's freshness ahead, a lost freshness file) or was not there at all. Now it waits for
the EstimatorCmdAck (ICD v1.3) and exits 1 unless the command was obeyed; a sender
behind the daemon (two senders sharing a key) moves its freshness on and is heard. And
the daemon refuses to start with a command key but no accepted-freshness file.
"""

import contextlib
import json
import threading

import can
import pytest

from can_mass.cli import main
from can_mass.core.node import EstimatorNode
from can_mass.core.state import AcceptedFreshnessFile
from can_mass.services.daemon import EstimatorDaemon

pytest.importorskip("cryptography")


@contextlib.contextmanager
def _daemon(channel, key, freshness_file):
    """A real EstimatorDaemon with a keyed node on a virtual bus, in a thread."""
    bus = can.Bus(interface="virtual", channel=channel)
    node = EstimatorNode(command_key=key, keep_published=False)
    node.authenticator.accept(freshness_file.load())
    node.save_freshness = freshness_file.save
    daemon = EstimatorDaemon(bus, node, None, 60.0, poll_s=0.005)
    stop = threading.Event()
    worker = threading.Thread(target=daemon.run, args=(stop,))
    worker.start()
    try:
        yield node
    finally:
        stop.set()
        worker.join()
        bus.shutdown()


def _command(*args, channel, timeout="10"):
    return main(["command", *args, "--timeout", timeout, "-i", "virtual", "-c", channel])


def test_the_sender_hears_accepted_refused_and_nothing(tmp_path, capsys):
    key_file = tmp_path / "cmd.key"
    assert main(["command", "--new-key", str(key_file)]) == 0
    key = bytes.fromhex(key_file.read_text())
    accepted = AcceptedFreshnessFile(tmp_path / "accepted.json")
    accepted.save(0)
    mine, other = tmp_path / "mine.json", tmp_path / "other.json"
    keyed = ["--cmd-key-file", str(key_file)]
    capsys.readouterr()
    with _daemon("t-ack", key, accepted) as node:
        assert (
            _command(
                "hold", "--corners", "FL", *keyed, "--freshness-file", str(mine), channel="t-ack"
            )
            == 0
        )
        assert "sent HOLD for FL: accepted (freshness 1)" in capsys.readouterr().err
        assert accepted.load() == 1 and node.pipeline.counters.commands == 1
        # Another sender with the same key goes on to 3000 ...
        other.write_text(json.dumps({"kind": "CommandFreshness", "version": 1, "freshness": 2999}))
        assert _command("resume", *keyed, "--freshness-file", str(other), channel="t-ack") == 0
        assert accepted.load() == 3000
        # ... so this one is behind: refused STALE, it moves on past 3000 and is heard.
        assert _command("resume", *keyed, "--freshness-file", str(mine), channel="t-ack") == 0
        err = capsys.readouterr().err
        assert "freshness 2 is behind the daemon's 3000: moved on, sending again" in err
        assert "accepted (freshness 3001)" in err
        # A sender with another key is told it was refused, and why: exit 1.
        bad = tmp_path / "bad.key"
        assert main(["command", "--new-key", str(bad)]) == 0
        assert (
            _command(
                "reset",
                "--cmd-key-file",
                str(bad),
                "--freshness-file",
                str(tmp_path / "b.json"),
                channel="t-ack",
            )
            == 1
        )
        assert "refused, BAD_MAC" in capsys.readouterr().err
        assert node.pipeline.counters.commands == 3
    # No daemon at all: not seen, exit 1 (main said "sent" and exited 0).
    assert (
        _command("hold", *keyed, "--freshness-file", str(mine), timeout="0.3", channel="t-ack") == 1
    )
    assert "but no acknowledgement came within 0.3 s" in capsys.readouterr().err


def test_a_daemon_with_a_key_and_no_freshness_file_refuses_to_start(tmp_path, capsys):
    """Defect 2: a fresh or set-aside state started the freshness at 0 again."""
    key_file = tmp_path / "cmd.key"
    assert main(["command", "--new-key", str(key_file)]) == 0
    state = tmp_path / "state.json"
    fresh = tmp_path / "state.cmd-freshness.json"
    argv = [
        "estimate",
        "-i",
        "virtual",
        "-c",
        "t-fresh",
        "--duration",
        "0.3",
        "--state",
        str(state),
        "--cmd-key-file",
        str(key_file),
    ]
    capsys.readouterr()
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert f"no command freshness file {fresh}" in err and "--reset-freshness N" in err
    assert main([*argv, "--reset-freshness", "41"]) == 0
    assert AcceptedFreshnessFile(fresh).load() == 41
    assert main(argv) == 0
    # A state set aside (here: removed) takes the freshness nowhere.
    state.unlink()
    assert main(argv) == 0 and AcceptedFreshnessFile(fresh).load() == 41


def test_a_sender_far_ahead_is_told_and_resyncs_when_asked(tmp_path, capsys):
    """Main: a sender more than 16 x 256 ahead was locked out for good, and told nothing."""
    key_file = tmp_path / "cmd.key"
    assert main(["command", "--new-key", str(key_file)]) == 0
    accepted = AcceptedFreshnessFile(tmp_path / "accepted.json")
    accepted.save(100)
    ahead = tmp_path / "ahead.json"
    ahead.write_text(json.dumps({"kind": "CommandFreshness", "version": 1, "freshness": 9000}))
    keyed = ["--cmd-key-file", str(key_file), "--freshness-file", str(ahead)]
    capsys.readouterr()
    with _daemon("t-resync", bytes.fromhex(key_file.read_text()), accepted) as node:
        assert _command("hold", *keyed, channel="t-resync") == 1
        err = capsys.readouterr().err
        assert "refused, BAD_MAC" in err and "--resync takes the daemon's value" in err
        assert "the daemon's last accepted freshness is 100" in err
        assert _command("hold", *keyed, "--resync", channel="t-resync") == 0
        assert "accepted (freshness 101)" in capsys.readouterr().err
        assert node.pipeline.counters.commands == 1 and accepted.load() == 101
