"""``can-mass estimate`` as people see it: what it says about the state, and its signals."""

import signal

from can_mass.cli import main
from tests.support import can_mass, stop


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
        code = proc.wait(timeout=30)  # no SIGINT from stop() before SIGHUP has ended it
    finally:
        _, _, err = stop(proc)
    assert code == 0, err
    assert f"state saved to {state}" in err and state.is_file()
