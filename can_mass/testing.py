"""pytest plugin: the can-mass daemon and the simulator on a virtual CAN bus, in-process.

pytest loads it by itself once can-mass is installed (entry point ``pytest11``, name
``can_mass.testing``; ``-p no:can_mass.testing`` turns it off). In a checkout that is not
installed, load it with ``pytest_plugins = ["can_mass.testing"]`` in a test module or
``pytest -p can_mass.testing``. Three fixtures, each stopped and closed after the test:

``can_mass_bus`` : :class:`CanMassBus`
    The test's own end of a fresh python-can ``virtual`` bus, with a
    :class:`~can_mass.services.gateway.GatewayView` that decodes what it reads (the
    checks of any receiver: E2E, counter, range).
``can_mass_daemon`` : :class:`DaemonThread`
    ``can-mass estimate`` (:class:`~can_mass.services.daemon.EstimatorDaemon`) in a thread
    on that bus, no state file. Its configuration is the ``can_mass_config`` fixture
    (a :class:`~can_mass.core.pipeline.PipelineConfig`, the default estimator): override
    that fixture to test another.
``can_mass_simulator`` : :class:`SimulatorThread`
    The vehicle simulator sending SuspAccel frames onto the bus from a thread:
    ``can_mass_simulator.drive(duration=60, masses=(...), speedup=20)``.

A HIL test then reads estimates in a few lines (README, "Testing with the pytest plugin";
tests/test_plugin_example.py is that example, run with the suite).

Every pytest run in an environment with can-mass installed imports this module, so it
imports nothing but pytest at the top: python-can, numpy and the rest of can-mass are
imported when a test first uses a fixture.
"""

from __future__ import annotations

import itertools
import threading
import time
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:
    import can

    from can_mass.core.node import EstimatorNode
    from can_mass.core.pipeline import PipelineConfig
    from can_mass.services.daemon import EstimatorDaemon
    from can_mass.services.gateway import GatewayView
    from can_mass.services.simulator import SendReport

_channels = itertools.count()


class CanMassBus:
    """The test's end of the virtual bus ``channel``; decodes what it reads into :attr:`view`."""

    def __init__(self, channel: str) -> None:
        import can  # noqa: PLC0415  (the plugin imports lazily: module docstring)

        from can_mass.services.gateway import GatewayView  # noqa: PLC0415

        self.channel = channel
        #: The latest estimates, per-corner traces, diagnostics and J1939 weights read.
        self.view: GatewayView = GatewayView()
        # No can_filters: python-can's software filters stop recv(timeout=0) at the first
        # frame they drop (wire/bus.py, open_bus); the view drops the sensors' frames.
        self.bus: can.BusABC = can.Bus(interface="virtual", channel=channel)

    def read(self, timeout_s: float = 0.0) -> int:
        """Take in every frame queued, waiting up to ``timeout_s`` [s] for the first;
        returns how many."""
        count = 0
        msg = self.bus.recv(timeout=timeout_s)
        while msg is not None:
            self.view.receive(msg)
            count += 1
            msg = self.bus.recv(timeout=0.0)
        return count

    def wait_for(self, condition: Callable[[GatewayView], bool], timeout_s: float = 30.0) -> None:
        """Read until ``condition(view)`` holds; AssertionError after ``timeout_s`` [s]
        of wall time."""
        deadline = time.monotonic() + timeout_s
        while not condition(self.view):
            if time.monotonic() > deadline:
                raise AssertionError(f"not seen on the bus within {timeout_s:g} s")
            self.read(timeout_s=0.05)

    def close(self) -> None:
        self.bus.shutdown()


class DaemonThread:
    """An :class:`~can_mass.services.daemon.EstimatorDaemon` on its own end of the bus,
    running in a thread until :meth:`stop`.

    ``send_speedup``: the daemon's (``estimate --speedup``): a simulator driving K times
    faster than real time gets every estimate frame with K, one in K with 1 (the default).
    """

    def __init__(
        self, channel: str, config: PipelineConfig | None = None, send_speedup: float = 1.0
    ) -> None:
        import can  # noqa: PLC0415

        from can_mass.core.node import EstimatorNode  # noqa: PLC0415
        from can_mass.services.daemon import EstimatorDaemon  # noqa: PLC0415

        self.node: EstimatorNode = EstimatorNode(config, keep_published=False)
        self._bus = can.Bus(interface="virtual", channel=channel)
        self.daemon: EstimatorDaemon = EstimatorDaemon(
            self._bus, self.node, store=None, send_speedup=send_speedup
        )
        self._stop = threading.Event()
        self._failure: Exception | None = None
        self._thread = threading.Thread(target=self._run, name="can-mass-daemon", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            self.daemon.run(self._stop)
        except Exception as err:  # noqa: BLE001  (handed to the test by stop())
            self._failure = err

    def stop(self) -> None:
        """Stop the daemon and close its bus; re-raises what stopped it early, if anything."""
        self._stop.set()
        self._thread.join()
        self._bus.shutdown()
        if self._failure is not None:
            raise self._failure


class SimulatorThread:
    """The vehicle simulator (:mod:`can_mass.sim`) sending onto its own end of the bus."""

    def __init__(self, channel: str) -> None:
        import can  # noqa: PLC0415

        self._bus = can.Bus(interface="virtual", channel=channel)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.report: SendReport | None = None

    def drive(self, speedup: float = 20.0, wait: bool = True, **scenario: Any) -> None:
        """Send a simulated drive, ``speedup`` x real time.

        ``scenario``: fields of :class:`can_mass.sim.Scenario` (``duration`` [s],
        ``masses`` [kg] of FL, FR, RL, RR, ``seed``, ...). ``wait``: return when the drive
        is over (else at once; :meth:`wait` waits).
        """
        from can_mass.services.simulator import send_paced  # noqa: PLC0415
        from can_mass.sim import Scenario  # noqa: PLC0415

        if self._thread is not None:
            self.wait()
        plan = Scenario(**scenario)

        def send() -> None:
            self.report = send_paced(self._bus, plan, speedup, stop=self._stop)

        self._thread = threading.Thread(target=send, name="can-mass-simulator", daemon=True)
        self._thread.start()
        if wait:
            self.wait()

    def wait(self) -> None:
        """Until the drive is sent."""
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    def stop(self) -> None:
        self._stop.set()
        self.wait()
        self._bus.shutdown()


@pytest.fixture
def can_mass_channel() -> str:
    """A virtual bus channel no other test uses."""
    return f"can-mass-test-{next(_channels)}"


@pytest.fixture
def can_mass_config() -> PipelineConfig | None:
    """The daemon's configuration: None is the default of ``can-mass estimate``."""
    return None


@pytest.fixture
def can_mass_bus(can_mass_channel: str) -> Iterator[CanMassBus]:
    """The test's end of the virtual bus (:class:`CanMassBus`)."""
    bus = CanMassBus(can_mass_channel)
    try:
        yield bus
    finally:
        bus.close()


@pytest.fixture
def can_mass_daemon(
    can_mass_bus: CanMassBus, can_mass_config: PipelineConfig | None
) -> Iterator[DaemonThread]:
    """The estimator daemon in a thread on the test's bus (:class:`DaemonThread`)."""
    daemon = DaemonThread(can_mass_bus.channel, can_mass_config)
    try:
        yield daemon
    finally:
        daemon.stop()


@pytest.fixture
def can_mass_simulator(can_mass_bus: CanMassBus) -> Iterator[SimulatorThread]:
    """The simulator on the test's bus (:class:`SimulatorThread`); nothing sent until
    :meth:`SimulatorThread.drive`."""
    sim = SimulatorThread(can_mass_bus.channel)
    try:
        yield sim
    finally:
        sim.stop()


__all__ = [
    "CanMassBus",
    "DaemonThread",
    "SimulatorThread",
    "can_mass_bus",
    "can_mass_channel",
    "can_mass_config",
    "can_mass_daemon",
    "can_mass_simulator",
]
