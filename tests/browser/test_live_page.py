"""The live web view in headless Chromium, fed by a real gateway on a virtual bus.

The daemon (the pytest plugin's, in a thread) estimates a simulated drive sent twenty times
faster than real time (the plugin's HIL options put all of it on a real bus, and
``--can-mass-dut external`` tests a device there instead); the gateway's web view
(tests/browser/conftest.py, LiveGateway) decodes the estimate frames and pushes them to the
page. The test reads the same frames
on its own end of the bus and holds the page to them. Everything waits on sample time
(what the frames say), never on how fast this machine is; a wait gives up only when neither
the bus nor the page has moved on for HANG_S of wall time (a hang, not a slow machine).
"""

from __future__ import annotations

import time
from collections import defaultdict
from typing import Any

import pytest

from can_mass.services.report import STATUS_COLOURS
from can_mass.services.web import LiveServer
from can_mass.testing import ProgressDeadline
from can_mass.wire.dbc import MASS_EST_NAMES, load_database
from tests.support import MASSES, http_get

pytest_plugins = ["can_mass.testing"]

#: Sample time [s] of the drive: 30 s after the first window of 10 s is full, and some.
DRIVE_S = 44.0
#: Sample time [s] the page is watched after its first memory measurement.
WATCH_S = 30.0
SPEEDUP = 20.0
#: A stuck page or daemon fails the test after this much wall time [s].
HANG_S = 60.0


class FrameLog:
    """Every estimate frame the test's end of the bus accepts, by DBC name, with the
    sample time the gateway gives it: ``{name: {time_s: values}}``."""

    def __init__(self, bus: Any) -> None:
        self.bus = bus
        self.seen: dict[str, dict[float, dict[str, Any]]] = defaultdict(dict)

    def read(self) -> None:
        view = self.bus.view
        msg = self.bus.bus.recv(timeout=0.0)
        while msg is not None:
            got = view.receive(msg)
            if got is not None and not msg.is_extended_id:
                name, values, t = got
                self.seen[name][round(view.sample_time_s if t is None else t, 3)] = values
            msg = self.bus.bus.recv(timeout=0.0)


def _resolution(message: str, signal: str) -> float:
    return float(load_database().get_message_by_name(message).get_signal_by_name(signal).scale)


def _shown(page: Any) -> list[dict[str, Any]]:
    """What the page shows now: each corner's and the vehicle's mass, time and status."""
    return page.evaluate(
        """() => {
        const out = [];
        for (const card of document.querySelectorAll('#corners .card')) {
          const v = card.querySelector('.value'), b = card.querySelector('.badge');
          out.push({message: card.dataset.message, signal: 'SprungMass', text: v.textContent,
                    time: v.dataset.time, status: b.dataset.status, colour: b.style.background});
        }
        const v = document.getElementById('total-mass');
        const b = document.querySelector('#vehicle .badge');
        out.push({message: 'VehicleMass', signal: 'TotalMass', text: v.textContent,
                  time: v.dataset.time, status: b.dataset.status, colour: b.style.background});
        return out;
      }"""
    )


def _rgb(hex_colour: str) -> str:
    r, g, b = (int(hex_colour[i : i + 2], 16) for i in (1, 3, 5))
    return f"rgb({r}, {g}, {b})"


def _memory(page: Any, cdp: Any) -> tuple[int, int]:
    """DOM elements, and the JS heap used after a full garbage collection [bytes]."""
    cdp.send("HeapProfiler.collectGarbage")
    heap = cdp.send("Runtime.getHeapUsage")["usedSize"]
    return page.evaluate("document.getElementsByTagName('*').length"), int(heap)


def _until(condition: Any, what: str, log: FrameLog) -> None:
    stalled = ProgressDeadline(HANG_S)
    while not condition():
        log.read()
        progress = sum(len(frames) for frames in log.seen.values())
        assert not stalled.expired(progress), f"{what}: no new frame for {HANG_S:g} s"
        time.sleep(0.1)


@pytest.fixture
def paced_daemon(request, can_mass_bus):
    """The plugin's daemon, sending every estimate of the sped-up drive (``--speedup``), on
    the plugin's bus; with ``--can-mass-dut external`` the device already there (it must
    send at the drive's pace too: ``can-mass estimate --speedup 20``)."""
    from can_mass.testing import DUT_EXTERNAL, DaemonThread, ExternalDevice  # noqa: PLC0415

    daemon: DaemonThread | ExternalDevice
    if request.config.getoption("--can-mass-dut") == DUT_EXTERNAL:
        daemon = ExternalDevice(can_mass_bus.interface, can_mass_bus.channel)
    else:
        daemon = DaemonThread(
            can_mass_bus.channel, interface=can_mass_bus.interface, send_speedup=SPEEDUP
        )
    try:
        yield daemon
    finally:
        daemon.stop()


def test_the_live_page_follows_the_bus_in_a_bounded_page(
    page, live_gateway, paced_daemon, can_mass_simulator, can_mass_bus
):
    log = FrameLog(can_mass_bus)
    page.goto(live_gateway.url)
    page.wait_for_selector("#link:not(.down)")
    cdp = page.context.new_cdp_session(page)
    can_mass_simulator.drive(duration=DRIVE_S, masses=MASSES, speedup=SPEEDUP, wait=False)

    def sample_time() -> float:
        return float(page.evaluate("window.canMassStats.sampleTime || 0"))

    compared, statuses = 0, {}
    memory: list[tuple[float, int, int]] = []
    stalled = ProgressDeadline(HANG_S)
    while not memory or sample_time() - memory[0][0] < WATCH_S:
        # Gives up only when the page's sample time stands still for HANG_S (a hang).
        assert not stalled.expired(sample_time()), f"page stuck at {sample_time():.1f} s"
        log.read()
        for shown in _shown(page):
            statuses.setdefault(shown["status"], set()).add(shown["colour"])
            if shown["time"] is None or shown["text"] in ("-", "n/a"):
                continue
            t = round(float(shown["time"]), 3)
            _until(lambda n=shown["message"], t=t: t in log.seen[n], "the frame shown", log)
            value = log.seen[shown["message"]][t][shown["signal"]]
            step = _resolution(shown["message"], shown["signal"])
            assert abs(float(shown["text"]) - value) <= step / 2 + 1e-9, (shown, value)
            compared += 1
        t_now = sample_time()
        if t_now >= 11.0 and (not memory or t_now - memory[-1][0] >= 10.0):
            memory.append((t_now, *_memory(page, cdp)))
        time.sleep(0.1)
    memory.append((sample_time(), *_memory(page, cdp)))
    assert compared >= 50, f"only {compared} values compared"
    # Statuses change colour: at least INIT, then CONVERGING or CONVERGED, each its own.
    seen = {s for s in statuses if s}
    assert len(seen) >= 2 and "INIT" in seen, statuses
    for status in seen:
        assert statuses[status] == {_rgb(STATUS_COLOURS[status])}, (status, statuses[status])
    # 30 s of sample time past a full window: the DOM and the heap stay where they were.
    # A section's rows appear once, when its message first arrives (the vehicle estimator's
    # CG and axle loads once past INIT, before the second measurement): bounded, not equal.
    nodes = [m[1] for m in memory]
    assert max(nodes[1:]) == min(nodes[1:]), f"DOM elements grew: {memory}"
    assert nodes[-1] - nodes[0] <= 16, f"DOM elements grew: {memory}"
    heaps = [m[2] for m in memory]
    assert max(heaps) - heaps[0] < 1_000_000, f"JS heap grew: {memory}"
    stats = page.evaluate("window.canMassStats")
    # Each series (the 4 corners and the total; the vehicle estimator's axle loads and CG
    # too) keeps the page's window (10 s at 10 points per s), no more: the window is full
    # (a few frames lost to the daemon's pacing on a loaded machine).
    assert stats["series"] >= 5, stats
    assert stats["series"] * 80 <= stats["points"] <= stats["series"] * 101, stats
    assert stats["updates"] >= 10, stats
    print(f"memory (sample s, DOM elements, heap bytes): {memory}; page stats: {stats}")


def test_the_page_says_not_published_until_a_message_arrives(request, page, live_gateway):
    if request.config.getoption("--can-mass-dut") == "external":
        pytest.skip("a device under test already publishes on the bus: nothing to wait for")
    page.goto(live_gateway.url)
    page.wait_for_selector("#link:not(.down)")
    for section in ("#cg", "#axles", "#j1939"):
        assert page.inner_text(f"{section} .none") == "not published"
    assert page.inner_text("#total-mass") == "-"
    assert page.eval_on_selector_all("#corners .card", "cs => cs.map(c => c.dataset.message)") == [
        *MASS_EST_NAMES
    ]


def test_the_server_serves_only_its_page_to_its_own_host(live_gateway):
    status, body = http_get(live_gateway.url + "state.json")
    assert status == 200 and '"MassEst_FL"' in body
    assert http_get(live_gateway.url + "../../etc/passwd")[0] == 404
    import urllib.request  # noqa: PLC0415

    req = urllib.request.Request(live_gateway.url, headers={"Host": "evil.example:8765"})
    with pytest.raises(urllib.error.HTTPError, match="403"):
        urllib.request.urlopen(req, timeout=5)
    req = urllib.request.Request(live_gateway.url + "state.json", data=b"{}", method="POST")
    with pytest.raises(urllib.error.HTTPError, match="501"):
        urllib.request.urlopen(req, timeout=5)
    assert isinstance(live_gateway.server, LiveServer)
