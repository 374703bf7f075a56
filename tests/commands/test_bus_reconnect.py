"""The simulator and the daemon wait for their bus at start, and come back when the bus
server restarts (issue 21: they exited; issue 22: "connection refused" at start)."""

from __future__ import annotations

import time

from can_mass.services.bus_server import RemoteBusServer
from can_mass.wire.bus import close_bus, exact_filters, open_bus
from can_mass.wire.dbc import MESSAGE_IDS
from tests.support import can_mass, free_port, stop

SENSOR_FL = MESSAGE_IDS["SuspAccel_FL"]
MASS_FL = MESSAGE_IDS["MassEst_FL"]


def _both_arrive(url: str, timeout_s: float = 60.0) -> set[int]:
    """The IDs of SuspAccel_FL and MassEst_FL seen on the bus within ``timeout_s``
    (a bound for a loaded machine, not a speed claim: it ends as soon as both came)."""
    bus = open_bus("remote", url, consumes=exact_filters([SENSOR_FL, MASS_FL]))
    seen: set[int] = set()
    deadline = time.monotonic() + timeout_s
    try:
        while seen != {SENSOR_FL, MASS_FL} and time.monotonic() < deadline:
            msg = bus.recv(1.0)
            if msg is not None:
                seen.add(msg.arbitration_id)
    finally:
        close_bus(bus)
    return seen


def _lines_until(proc, text: str) -> list[str]:
    lines: list[str] = []
    while not lines or text not in lines[-1]:
        line = proc.stderr.readline()
        assert line, f"exited ({proc.wait()}) before saying {text!r}: {lines}"
        lines.append(line)
    return lines


def test_clients_wait_for_a_late_bus_and_reconnect_after_it_restarts():
    port = free_port()
    remote = ["--interface", "remote", "--channel", f"ws://127.0.0.1:{port}/"]
    sim = can_mass("simulate", *remote, "--duration", "600", "--connect-timeout", "60")
    est = can_mass("estimate", *remote, "--no-state", "--connect-timeout", "60")
    said = {"sim": [], "est": []}
    try:
        for name, proc in (("sim", sim), ("est", est)):  # both wait: the bus is late
            said[name] += _lines_until(proc, "waiting up to 60 s for the bus")
        with RemoteBusServer(port=port) as server:
            before = _both_arrive(server.url)
        # The server is gone: both lose it; a new one on the same port.
        time.sleep(1.0)
        with RemoteBusServer(port=port) as server:
            after = _both_arrive(server.url)
    finally:
        sim_code, _, sim_err = stop(sim)
        est_code, _, est_err = stop(est)
    sim_err = "".join(said["sim"]) + sim_err
    est_err = "".join(said["est"]) + est_err
    assert before == {SENSOR_FL, MASS_FL}, (sim_err, est_err)
    assert after == {SENSOR_FL, MASS_FL}, (sim_err, est_err)
    for err in (sim_err, est_err):
        assert "waiting up to 60 s for the bus" in err, err
        assert "reconnecting" in err and "reconnected to" in err, err
    assert (sim_code, est_code) == (0, 0), (sim_err, est_err)


def test_a_bus_that_never_comes_is_one_error_after_the_connect_timeout():
    url = f"ws://127.0.0.1:{free_port()}/"
    proc = can_mass("simulate", "-i", "remote", "-c", url, "--connect-timeout", "0.5")
    try:
        _, err = proc.communicate(timeout=60)
    finally:
        stop(proc)
    code = proc.returncode
    lines = err.strip().splitlines()
    assert code == 1
    assert lines[0].startswith("can-mass simulate: waiting up to 0.5 s for the bus"), err
    assert lines[-1].startswith("error: cannot open CAN bus (interface 'remote'"), err
