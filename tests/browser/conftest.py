"""Headless Chromium for the browser tests: Debian's ``chromium`` driven by Playwright.

The system browser, never a download (``playwright install`` is not run: the machines
have no internet): ``CAN_MASS_CHROMIUM`` names another binary. Without Playwright or the
browser the tests are skipped with a loud reason, unless ``CAN_MASS_REQUIRE_BROWSER=1``
(``.ci/run`` sets it once chromium is installed), when they fail instead. A failed test
leaves a screenshot of its page in ``test-artifacts/`` (gitignored) and in its tmp_path.
"""

from __future__ import annotations

import os
import re
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

CHROMIUM = os.environ.get("CAN_MASS_CHROMIUM", "/usr/bin/chromium")
#: Offline, no first-run work, a throw-away profile (the fixture's user-data-dir).
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
ARTIFACTS = Path(__file__).parents[2] / "test-artifacts"


def _unavailable(reason: str) -> None:
    if os.environ.get("CAN_MASS_REQUIRE_BROWSER") == "1":
        pytest.fail(f"browser tests required (CAN_MASS_REQUIRE_BROWSER=1) but {reason}")
    pytest.skip(f"BROWSER TESTS SKIPPED: {reason}")


@pytest.fixture(scope="session")
def browser(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    """A Playwright browser context of the system Chromium, for the whole session."""
    try:
        from playwright.sync_api import sync_playwright  # noqa: PLC0415
    except ImportError:
        _unavailable("Playwright is not installed (pip install -e '.[browser]')")
    if not os.access(CHROMIUM, os.X_OK):
        _unavailable(f"no Chromium at {CHROMIUM} (apt-get install chromium)")
    with sync_playwright() as pw:
        context = pw.chromium.launch_persistent_context(
            str(tmp_path_factory.mktemp("chromium-profile")),
            executable_path=CHROMIUM,
            headless=True,
            args=CHROMIUM_ARGS,
            viewport={"width": 1280, "height": 900},
        )
        try:
            yield context
        finally:
            context.close()


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]) -> Any:
    report = yield
    if report.when == "call":
        item.stash[_FAILED] = report.failed
    return report


_FAILED = pytest.StashKey[bool]()


@pytest.fixture
def page(browser: Any, request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Any]:
    """A fresh tab; its screenshot is saved if the test fails."""
    tab = browser.new_page()
    tab.set_default_timeout(10_000)  # ms: a missing element fails in seconds, not in 30
    try:
        yield tab
    finally:
        if request.node.stash.get(_FAILED, False):
            name = re.sub(r"[^\w.-]", "_", request.node.name) + ".png"
            ARTIFACTS.mkdir(exist_ok=True)
            # As bytes, written here: with a path Playwright leaves a writer thread behind.
            png = tab.screenshot(full_page=True)
            for folder in (ARTIFACTS, tmp_path):
                (folder / name).write_bytes(png)
        tab.close()


class LiveGateway:
    """The gateway's web view (:class:`~can_mass.services.web.LiveFeed` in the receive
    loop, :class:`~can_mass.services.web.LiveServer` on a free port) on its own end of
    the test's bus (``interface``, ``channel``: the plugin's, so ``--can-mass-interface``
    and ``--can-mass-channel`` put it on a real bus too), in a thread, as ``can-mass
    gateway --web`` runs it."""

    def __init__(self, interface: str, channel: str | None, window_s: float) -> None:
        from can_mass.services.receive import ReceiveLoop  # noqa: PLC0415
        from can_mass.services.web import PUSH_S, LiveFeed, LiveServer  # noqa: PLC0415
        from can_mass.wire.bus import open_bus  # noqa: PLC0415

        self.feed = LiveFeed(window_s=window_s)
        self._bus = open_bus(interface, channel)
        self.server = LiveServer(self.feed, "127.0.0.1", 0)
        loop = ReceiveLoop(self._bus, [self.feed])
        loop.every(PUSH_S, self.feed.publish)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=loop.run, args=(self._stop,), name="gateway")
        self._thread.start()

    @property
    def url(self) -> str:
        return self.server.url

    def close(self) -> None:
        from can_mass.wire.bus import close_bus  # noqa: PLC0415

        self._stop.set()
        self._thread.join()
        self.server.close()
        close_bus(self._bus)


@pytest.fixture
def live_gateway(can_mass_bus: Any) -> Iterator[LiveGateway]:
    """The live web view on the test's bus, keeping 10 s of sample time (so that a 30 s
    drive fills its window three times)."""
    gateway = LiveGateway(can_mass_bus.interface, can_mass_bus.channel, window_s=10.0)
    try:
        yield gateway
    finally:
        gateway.close()
