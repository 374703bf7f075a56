"""Helpers for the service tests: real frames from the real simulator, written to real logs."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Self

import can

from can_mass.services.simulator import log_frames
from can_mass.sim import Scenario
from can_mass.testing import ProgressDeadline
from can_mass.wire.codec import Encoder

MASSES = (803.0, 880.0, 1100.0, 1250.0)


def drive(duration: float = 125.0, seed: int = 7, **kw: object) -> list[can.Message]:
    """The SuspAccel frames of a default off-road drive with four different loads.

    Four quarter cars (``model="quarter-car"``, unless ``kw`` says otherwise): the services'
    tests check the per-corner estimates against ``MASSES``, the truth of that world.
    """
    fields = {"model": "quarter-car", "duration": duration, "masses": MASSES, "seed": seed, **kw}
    return list(log_frames(Scenario(**fields)))  # type: ignore[arg-type]


def accel_frame(encoder: Encoder, index: int) -> can.Message:
    """A SuspAccel_FL frame whose values follow from ``index`` (SampleIndex = index)."""
    return encoder.encode(
        "SuspAccel_FL",
        {
            "SensorStatus": 0,
            "SampleIndex": index,
            "SprungAccel": 0.1 * index,
            "UnsprungAccel": -0.2 * index,
        },
    )


def can_mass(*args: str, env: dict[str, str] | None = None, **kw: object) -> subprocess.Popen[str]:
    """Start ``can-mass ARGS`` as a real separate process (text pipes), in ``env``
    (default: this one's) with this checkout on PYTHONPATH."""
    env = dict(
        os.environ if env is None else env,
        PYTHONUNBUFFERED="1",
        PYTHONPATH=str(Path(__file__).parents[1]),
    )
    return subprocess.Popen(  # type: ignore[call-overload]
        [sys.executable, "-m", "can_mass", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
        env=env,
        **kw,
    )


def stop(proc: subprocess.Popen[str], timeout: float = 15.0) -> tuple[int, str, str]:
    """SIGINT, wait, and kill if it does not go; returns (code, stdout, stderr)."""
    if proc.poll() is None:
        proc.send_signal(2)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    return proc.returncode, out, err


class BusProcess:
    """``can-mass bus --port 0`` as a separate process; its URL from its first line."""

    def __init__(self) -> None:
        self.proc = can_mass("bus", "--port", "0")
        line = self.proc.stdout.readline() if self.proc.stdout else ""
        if " at ws://" not in line:
            _, _, err = stop(self.proc)
            raise RuntimeError(f"can-mass bus did not start: {line!r} {err!r}")
        self.url = line.split(" at ", 1)[1].split()[0]

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        stop(self.proc)


def free_port() -> int:
    """A TCP port free on 127.0.0.1 right now: where no server runs (a refused connection)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


def http_get(url: str) -> tuple[int, str]:
    """Status and body of a GET, an HTTP error's too."""
    try:
        with urllib.request.urlopen(url, timeout=5) as resp:
            return resp.status, resp.read().decode()
    except urllib.error.HTTPError as err:
        return err.code, err.read().decode()


@contextmanager
def notify_socket() -> Iterator[tuple[str, socket.socket]]:
    """The datagram socket systemd listens on (``NOTIFY_SOCKET``): (its path, the socket),
    in a temporary directory of its own with a short path (AF_UNIX allows 108 bytes)."""
    with tempfile.TemporaryDirectory(prefix="cm-") as tmp:
        path = os.path.join(tmp, "notify")
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        sock.bind(path)
        try:
            yield path, sock
        finally:
            sock.close()


def datagrams(
    sock: socket.socket,
    until: str,
    timeout: float,
    working: tuple[subprocess.Popen[str], ...] = (),
) -> list[str]:
    """The notify messages that arrive until one contains ``until`` or ``timeout`` [s].

    With ``working`` processes, ``timeout`` is wall time in which none of them has used
    CPU (a hang): a loaded machine that starts them slowly does not end the wait early.
    """
    got: list[str] = []
    stalled = ProgressDeadline(timeout)
    while not any(until in g for g in got):
        if stalled.expired(cpu_ticks(*working) if working else None):
            break
        sock.settimeout(0.1)
        try:
            got.append(sock.recv(4096).decode())
        except TimeoutError:
            continue
    return got


def _stats() -> dict[int, list[str]]:
    """Every process's ``/proc/PID/stat`` fields after the command name, by PID."""
    out = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat", encoding="ascii", errors="replace") as stat:
                    out[int(entry)] = stat.read().rsplit(")", 1)[1].split()
            except OSError:  # gone meanwhile
                continue
    return out


def cpu_ticks(*procs: subprocess.Popen[str]) -> int:
    """CPU time the processes and all their descendants have used so far, in clock ticks
    (Linux ``/proc``; a pool's parent waits while its workers compute): it grows for as
    long as they work, however slowly a loaded machine lets them."""
    stats = _stats()
    children: dict[int, list[int]] = {}
    for pid, fields in stats.items():
        children.setdefault(int(fields[1]), []).append(pid)  # ppid
    total = 0
    todo = [proc.pid for proc in procs]
    while todo:
        pid = todo.pop()
        fields = stats.get(pid)
        if fields is None:  # it has exited
            continue
        # utime, stime, and the children's it has waited for (cutime, cstime).
        total += sum(int(f) for f in fields[11:15])
        todo += children.get(pid, [])
    return total


def wait_while_working(
    proc: subprocess.Popen[str], *working: subprocess.Popen[str], stall_s: float = 60.0
) -> int:
    """Wait for ``proc`` to exit; AssertionError only when neither it nor the processes
    ``working`` with it have used any CPU for ``stall_s`` [s] (a hang, not a slow
    machine). Returns its exit code. Its output should go to files, not pipes."""
    stalled = ProgressDeadline(stall_s)
    while proc.poll() is None:
        if stalled.expired(cpu_ticks(proc, *working)):
            proc.kill()
            raise AssertionError(f"{proc.args} used no CPU for {stall_s:g} s: hung")
        time.sleep(0.2)
    return proc.returncode


def run_while_working(
    command: list[str], *, input: str | None = None, **kw: Any
) -> subprocess.CompletedProcess[str]:
    """:func:`subprocess.run` (text, output captured, not checked) that waits for as long
    as the process works (:func:`wait_while_working`), not for a fixed wall time."""
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        proc = subprocess.Popen(
            command,
            stdin=subprocess.PIPE if input is not None else subprocess.DEVNULL,
            stdout=out,
            stderr=err,
            text=True,
            **kw,
        )
        try:
            if input is not None and proc.stdin is not None:
                proc.stdin.write(input)
                proc.stdin.close()
            code = wait_while_working(proc)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        out.seek(0)
        err.seek(0)
        return subprocess.CompletedProcess(command, code, out.read(), err.read())
