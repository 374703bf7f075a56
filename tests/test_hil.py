"""HIL: the README's plugin example against a daemon started separately, as real processes.

The bus server and ``can-mass estimate`` run on their own; pytest runs in a subprocess with
``--can-mass-interface remote --can-mass-channel URL --can-mass-dut external``, so its
fixtures start no daemon and test the device that answers on the bus: the one started here.
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.support import BusProcess, can_mass, stop, wait_while_working

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = "tests/test_plugin_example.py"
# The README's HIL command line, the channel aside (a free port here).
SPEEDUP = "20"  # the example's simulator runs at 20x: the daemon sends at that rate too


def _pytest(tmp_path: Path, *args: str) -> tuple[int, str]:
    """``python -m pytest ARGS`` in the checkout, as a person runs it; (exit code, output)."""
    out = tmp_path / "pytest.out"
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
    with open(out, "w") as f:
        proc = subprocess.Popen(
            [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-q", *args],
            cwd=ROOT,
            env=env,
            stdout=f,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            text=True,
        )
        try:
            code = wait_while_working(proc)
        finally:
            proc.kill()
            proc.wait()
    return code, out.read_text()


def _hil(url: str) -> list[str]:
    return ["--can-mass-interface", "remote", "--can-mass-channel", url]


def _estimate(url: str) -> subprocess.Popen[str]:
    daemon = can_mass(
        "estimate",
        "--interface",
        "remote",
        "--channel",
        url,
        "--no-state",
        "--speedup",
        SPEEDUP,
        "--model",
        "corner",  # the example's estimator, for its four quarter cars
    )
    first = daemon.stderr.readline() if daemon.stderr else ""
    if "can-mass estimate:" not in first:  # its bus is open once it says so
        _, _, err = stop(daemon)
        raise AssertionError(f"can-mass estimate did not start: {first!r} {err!r}")
    return daemon


@pytest.mark.slow
def test_the_plugin_example_passes_against_a_daemon_started_separately(tmp_path):
    with BusProcess() as bus:
        daemon = _estimate(bus.url)
        try:
            code, out = _pytest(tmp_path, *_hil(bus.url), "--can-mass-dut", "external", EXAMPLE)
        finally:
            daemon_code, _, daemon_err = stop(daemon)
    assert code == 0 and "1 passed" in out, out
    assert daemon_code == 0, daemon_err
    # The daemon, not one of the test's, did the estimating: it took the simulator's frames.
    received = int(daemon_err.split(" frames received", 1)[0].rsplit(None, 1)[-1])
    assert received > 10_000, daemon_err


@pytest.mark.slow
def test_with_no_device_on_the_bus_the_external_test_fails(tmp_path):
    # Nothing answers: the fixtures start no daemon of their own, so the example cannot pass.
    with BusProcess() as bus:
        code, out = _pytest(
            tmp_path,
            *_hil(bus.url),
            "--can-mass-dut",
            "external",
            "--can-mass-stall",
            "3",  # fail fast: nothing is coming
            EXAMPLE,
            "-o",
            "addopts=",
        )
    assert code == 1 and "1 failed" in out, out
    assert "not seen on the bus: no estimate frame for 3 s" in out


def test_a_stall_that_is_not_a_positive_number_is_a_usage_error(tmp_path):
    code, out = _pytest(tmp_path, "--can-mass-stall", "0", EXAMPLE)
    assert code == 4 and "--can-mass-stall 0: must be a number of seconds > 0" in out, out


def test_external_without_an_interface_is_a_usage_error(tmp_path):
    code, out = _pytest(tmp_path, "--can-mass-dut", "external", EXAMPLE)
    assert code == 4 and "--can-mass-dut external needs --can-mass-interface" in out, out
