"""``can-mass command``: one EstimatorCmd frame the daemon obeys."""

import json
import os

import can
import pytest

from can_mass.cli import main
from can_mass.core.node import EstimatorNode
from can_mass.wire.dbc import ESTIMATOR_CMD_ID, EstStatus
from can_mass.wire.secoc import read_key_file

pytest.importorskip("cryptography")


def _send(args, channel):
    rx = can.Bus(interface="virtual", channel=channel)
    try:
        # No daemon answers here: the acknowledgement (ICD v1.3) is tested in test_command_ack.
        code = main(["command", *args, "--no-wait", "-i", "virtual", "-c", channel])
        frame = rx.recv(timeout=1.0)
    finally:
        rx.shutdown()
    assert code == 0 and frame is not None and frame.arbitration_id == ESTIMATOR_CMD_ID
    return frame


def test_the_command_subcommand_sends_a_frame_the_daemon_obeys(frames, capsys, tmp_path):
    key_file, fresh = tmp_path / "cmd.key", tmp_path / "fresh.json"
    assert main(["command", "--new-key", str(key_file)]) == 0
    assert os.stat(key_file).st_mode & 0o777 == 0o600
    keyed = ["--cmd-key-file", str(key_file), "--freshness-file", str(fresh)]
    frame = _send(["hold", "--corners", "FL", "RR", *keyed], "test-command")
    # The freshness counter is kept: the next command carries the next value.
    assert json.loads(fresh.read_text())["freshness"] == 1
    node = EstimatorNode(command_key=read_key_file(key_file))
    for f in frames[:4000]:
        node.receive(f, 0.0)
    node.take_published()
    node.receive(frame, 0.0)
    for f in frames[4000:4400]:
        node.receive(f, 0.0)
    statuses = [[ce.status for ce in p.batch.corners] for p in node.take_published()]
    assert all(s[0] == EstStatus.HOLD and s[3] == EstStatus.HOLD for s in statuses)
    assert all(s[1] != EstStatus.HOLD for s in statuses)
    assert "sent HOLD for FL RR" in capsys.readouterr().err
    resume = _send(["resume", *keyed], "test-command")
    assert json.loads(fresh.read_text())["freshness"] == 2 and resume.data[3] == 2
    # A daemon without the key obeys nothing and counts it.
    blind = EstimatorNode()
    blind.receive(resume, 0.0)
    assert blind.pipeline.counters.commands == 0 and blind.diag_counters()["RejectedCmds"] == 1


def test_a_key_others_can_read_or_no_key_at_all_is_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("CAN_MASS_CMD_KEY", raising=False)
    key_file = tmp_path / "cmd.key"
    key_file.write_text("00" * 16 + "\n")
    key_file.chmod(0o644)
    fresh = ["--freshness-file", str(tmp_path / "fresh.json"), "-i", "virtual", "-c", "nokey"]
    assert main(["command", "reset", "--cmd-key-file", str(key_file), *fresh]) == 1
    assert f"has mode 0644; it must be 0600 (chmod 600 {key_file})" in capsys.readouterr().err
    assert main(["command", "reset", *fresh]) == 1
    assert "no command key: give --cmd-key-file FILE or set $CAN_MASS_CMD_KEY" in (
        capsys.readouterr().err
    )
    assert not (tmp_path / "fresh.json").exists()
