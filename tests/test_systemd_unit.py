"""tools/systemd/can-mass-estimate.service, run as systemd runs it: ExecStart with the unit's
environment, NOTIFY_SOCKET and WATCHDOG_USEC; the test plays systemd's notify socket."""

from __future__ import annotations

import os
import re
import shlex
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from tests.support import BusProcess, datagrams, free_port, notify_socket, stop

UNIT = Path(__file__).parents[1] / "tools" / "systemd" / "can-mass-estimate.service"


def _unit() -> dict[str, dict[str, list[str]]]:
    """Sections -> key -> values in order (systemd allows a key more than once)."""
    sections: dict[str, dict[str, list[str]]] = {}
    current: dict[str, list[str]] = {}
    for text in UNIT.read_text().splitlines():
        line = text.strip()
        if not line or line.startswith("#"):
            continue
        if line.startswith("["):
            current = sections.setdefault(line.strip("[]"), {})
        else:
            key, value = line.split("=", 1)
            current.setdefault(key, []).append(value)
    return sections


def _exec_start(service: dict[str, list[str]], env: dict[str, str]) -> list[str]:
    """ExecStart as systemd expands it: ``${VAR}`` in a word, ``$VAR`` split into words."""
    argv: list[str] = []
    for word in shlex.split(service["ExecStart"][0]):
        if re.fullmatch(r"\$\w+", word):
            argv += env.get(word[1:], "").split()
        else:
            argv.append(re.sub(r"\$\{(\w+)\}", lambda m: env.get(m.group(1), ""), word))
    assert argv[0].endswith("/can-mass")  # this checkout's instead of the installed one:
    return [sys.executable, "-m", "can_mass", *argv[1:]]


def _environment(service: dict[str, list[str]], overrides: dict[str, str]) -> dict[str, str]:
    env: dict[str, str] = {}
    for line in service.get("Environment", []):
        env.update(word.split("=", 1) for word in shlex.split(line))
    assert service["EnvironmentFile"] == ["-/etc/default/can-mass"]  # optional: "-"
    env.update(overrides)  # what /etc/default/can-mass would set
    return env


def test_the_unit_is_a_notify_service_with_a_watchdog_restarted_on_failure():
    service = _unit()["Service"]
    assert service["Type"] == ["notify"]
    assert service["Restart"] == ["on-failure"]
    assert float(service["WatchdogSec"][0]) > 0
    assert "${STATE_DIRECTORY}" in service["ExecStart"][0] and service["StateDirectory"]
    assert _unit()["Install"]["WantedBy"] == ["multi-user.target"]


def _start(
    overrides: dict[str, str], notify_path: str, state_dir: str
) -> tuple[subprocess.Popen[str], float, float]:
    service = _unit()["Service"]
    watchdog_s = float(service["WatchdogSec"][0])
    unit_env = _environment(service, {**overrides, "STATE_DIRECTORY": state_dir})
    env = {
        **os.environ,
        **unit_env,
        "NOTIFY_SOCKET": notify_path,
        "WATCHDOG_USEC": str(int(watchdog_s * 1e6)),
        "PYTHONUNBUFFERED": "1",
        "PYTHONPATH": str(UNIT.parents[2]),
    }
    proc = subprocess.Popen(
        _exec_start(service, unit_env),
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
    )
    return proc, watchdog_s, float(service["TimeoutStopSec"][0])


@pytest.mark.slow
def test_ready_watchdog_and_a_clean_stop_as_systemd_sees_them():
    with notify_socket() as (notify_path, notify), BusProcess() as bus:
        state_dir = os.path.dirname(notify_path)
        overrides = {"CAN_INTERFACE": "remote", "CAN_CHANNEL": bus.url}
        proc, watchdog_s, stop_s = _start(overrides, notify_path, state_dir)
        try:
            ready = datagrams(notify, "READY=1", 60.0)  # TimeoutStartSec
            assert ready and ready[-1].startswith("READY=1"), (ready, proc.poll())
            # systemd restarts a unit silent for WatchdogSec: a ping within it.
            t0 = time.monotonic()
            pings = [g for g in datagrams(notify, "WATCHDOG=1", watchdog_s) if g == "WATCHDOG=1"]
            assert len(pings) >= 1 and time.monotonic() - t0 <= watchdog_s + 0.5
            proc.send_signal(signal.SIGTERM)  # systemctl stop
            t0 = time.monotonic()
            code, _, err = stop(proc, timeout=stop_s)
            stopped_s = time.monotonic() - t0
        finally:
            if proc.poll() is None:
                stop(proc)
        assert "STOPPING=1" in datagrams(notify, "STOPPING=1", 1.0)
        # In the StateDirectory, for the next start.
        assert (Path(state_dir) / "estimator-state.json").is_file()
    assert code == 0 and stopped_s < stop_s, err  # exit 0: Restart=on-failure leaves it


def test_a_bus_that_is_not_there_fails_so_systemd_restarts_it():
    with tempfile.TemporaryDirectory(prefix="cm-") as tmp:
        url = f"ws://127.0.0.1:{free_port()}/"
        proc, _, _ = _start({"CAN_INTERFACE": "remote", "CAN_CHANNEL": url}, "", tmp)
        try:
            _, err = proc.communicate(timeout=60)  # TimeoutStartSec
        finally:
            stop(proc)
        code = proc.returncode
    # After waiting --connect-timeout (10 s, said on the first line) for the bus.
    last = err.strip().splitlines()[-1]
    assert code != 0 and last.startswith("error: cannot open CAN bus"), err  # on-failure
