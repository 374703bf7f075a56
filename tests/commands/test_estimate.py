"""``can-mass estimate`` as people see it: what it says about the state, and its signals."""

import signal

from can_mass.cli import main
from tests.support import can_mass, stop, wait_while_working


def test_a_failed_final_save_is_an_error_not_state_saved(tmp_path, capsys):
    """Issue 11: "state saved to X" was printed, with exit 0, after every save had failed."""
    blocker = tmp_path / "file"
    blocker.write_text("")
    state = blocker / "state.json"
    argv = ["estimate", "-i", "virtual", "-c", "t-est-save", "--duration", "0.3"]
    code = main([*argv, "--state", str(state)])
    err = capsys.readouterr().err
    assert code == 1
    assert "state saved" not in err
    assert f"error: the state was not saved: cannot save state to {state}" in err
    assert main([*argv, "--state", str(tmp_path / "good.json")]) == 0
    assert f"state saved to {tmp_path / 'good.json'}" in capsys.readouterr().err


def test_sighup_saves_and_exits_0(tmp_path):
    """Issue 11: SIGHUP killed the daemon without saving."""
    state = tmp_path / "state.json"
    proc = can_mass(
        "estimate", "-i", "virtual", "-c", "t-hup", "--state", str(state), "--save-every", "600"
    )
    try:
        first = proc.stderr.readline()
        assert "starting fresh" in first, first
        proc.send_signal(signal.SIGHUP)
        code = wait_while_working(proc)  # no SIGINT from stop() before SIGHUP has ended it
    finally:
        _, _, err = stop(proc)
    assert code == 0, err
    assert f"state saved to {state}" in err and state.is_file()


def test_command_keys_are_refused_unless_0600_and_insecure_commands_warn(
    tmp_path, capsys, monkeypatch
):
    """Issue 11 item 1: a key others can read is no secret; no key must be said aloud."""
    monkeypatch.delenv("CAN_MASS_CMD_KEY", raising=False)
    key = tmp_path / "cmd.key"
    key.write_text("ab" * 16 + "\n")
    key.chmod(0o640)
    argv = ["estimate", "-i", "virtual", "-c", "t-est-key", "--duration", "0.2", "--no-state"]
    assert main([*argv, "--cmd-key-file", str(key)]) == 1
    assert f"command key file {key} has mode 0640; it must be 0600" in capsys.readouterr().err
    monkeypatch.setenv("CAN_MASS_CMD_KEY", "not hex")
    assert main(argv) == 1
    assert "command key in $CAN_MASS_CMD_KEY must be 32 hexadecimal digits" in (
        capsys.readouterr().err
    )
    monkeypatch.delenv("CAN_MASS_CMD_KEY")
    assert main([*argv, "--insecure-commands"]) == 0
    assert "warning: --insecure-commands: anyone on the bus can RESET" in capsys.readouterr().err


def test_the_daemon_says_which_estimator_it_runs(capsys):
    argv = ["estimate", "-i", "virtual", "-c", "t-est-which", "--duration", "0.2", "--no-state"]
    assert main(argv) == 0
    assert "can-mass estimate: estimator: PCE-ML (--method ml)" in capsys.readouterr().err
    assert main([*argv, "--method", "paper", "--order", "5"]) == 0
    err = capsys.readouterr().err
    assert "estimator: the paper's PCE with its MIT rule (--method paper), S = 5" in err
