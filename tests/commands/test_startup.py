"""Start-up (issue 13): what ``can-mass --help`` and ``can-mass replay`` import (fresh process)."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

from can_mass.wire.logs import write_log
from tests.support import drive, run_while_working

REPO = Path(__file__).resolve().parents[2]
SIMULATOR = ("can_mass.sim", "can_mass.services.simulator", "can_mass.services.demo")

_PROBE = """
import json, sys
from can_mass.cli import main
try:
    status = main(sys.argv[1:])
except SystemExit as stop:
    status = stop.code
print(json.dumps([status, sorted(sys.modules)]), file=sys.stderr)
"""


def _imported(*args: str) -> tuple[int, set[str]]:
    """The exit status of ``can-mass ARGS`` and every module it imported."""
    env = dict(os.environ, PYTHONPATH=str(REPO))
    command = [sys.executable, "-c", _PROBE, *args]
    done = run_while_working(command, env=env)
    status, modules = json.loads(done.stderr.strip().splitlines()[-1])
    return status, set(modules)


def _under(modules: set[str], packages: tuple[str, ...]) -> set[str]:
    return {m for m in modules if any(m == p or m.startswith(p + ".") for p in packages)}


@pytest.fixture(scope="module")
def short_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("startup") / "short.log"
    write_log(path, drive(duration=2.0))
    return path


def test_help_imports_no_estimator_no_simulator_and_no_scipy():
    status, modules = _imported("--help")
    assert status == 0
    assert not _under(modules, ("scipy", "can_mass.estimation", "can_mass.core", *SIMULATOR))


def test_replay_imports_no_simulator(short_log):
    status, modules = _imported("replay", str(short_log), "--method", "paper")
    assert status == 0 and "can_mass.services.replay" in modules
    assert not _under(modules, SIMULATOR)


def test_replay_imports_no_scipy_signal(short_log):
    status, modules = _imported("replay", str(short_log), "--method", "paper")
    assert status == 0 and not _under(modules, ("scipy.signal",))


NUMERICS = (
    "numpy", "scipy", "pandas", "can_mass.estimation", "can_mass.core.pipeline", "can_mass.sim"
)


def test_command_writes_a_key_without_numpy_scipy_or_the_estimator(tmp_path):
    status, modules = _imported("command", "--new-key", str(tmp_path / "cmd.key"))
    assert status == 0 and (tmp_path / "cmd.key").exists()
    assert not _under(modules, NUMERICS)


def test_command_sends_a_frame_without_numpy_scipy_or_the_estimator(tmp_path):
    status, modules = _imported(
        "command", "hold", "--insecure", "--interface", "virtual", "--channel", "startup"
    )
    assert status == 0 and "can_mass.services.command_sender" in modules
    assert not _under(modules, NUMERICS)


def test_a_command_process_still_reads_mf4_when_it_handles_logs(short_log):
    # Only the subcommands without log files leave python-can's MF4 backend out.
    pytest.importorskip("asammdf")
    status, modules = _imported("replay", str(short_log), "--method", "paper")
    assert status == 0 and "asammdf" in modules
