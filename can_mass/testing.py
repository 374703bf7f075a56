"""pytest plugin: the can-mass daemon and the simulator on a CAN bus, in-process or HIL.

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

Three options point the same tests at a real bus and a device under test:

``--can-mass-interface NAME`` and ``--can-mass-channel CHANNEL``
    The bus of the fixtures (python-can's interface and channel: ``socketcan can0``,
    ``remote ws://127.0.0.1:54701/``) instead of a fresh in-process virtual bus.
``--can-mass-dut thread|external``
    ``thread`` (the default): ``can_mass_daemon`` runs the daemon in a thread on that
    bus. ``external``: it starts nothing; the test checks whatever device answers on
    the bus (a ``can-mass estimate`` started separately, or an ECU), and the simulator
    still plays the sensors.

Waiting (:meth:`CanMassBus.wait_for`) is bounded by sample time and by a stall of the
frames, never by the wall clock alone (:class:`ProgressDeadline`): a slow machine
slows a test down but does not fail it.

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

#: The interface of the fixtures' bus unless --can-mass-interface says another.
VIRTUAL = "virtual"
#: ``--can-mass-dut``: the daemon in a thread of the test, or a device already on the bus.
DUT_THREAD, DUT_EXTERNAL = "thread", "external"
#: Wall seconds without a new frame after which :meth:`CanMassBus.wait_for` gives up.
STALL_S = 30.0


class ProgressDeadline:
    """A wall-clock deadline that moves on for as long as something makes progress.

    :meth:`expired` is True only once ``stall_s`` [s] of wall time have passed with
    ``progress`` unchanged: a loaded machine that is slow but still moving (frames read,
    sample time advancing, a process printing) is never failed for being slow.

    Parameters
    ----------
    stall_s : float
        Wall time [s] without progress that counts as stuck.
    """

    def __init__(self, stall_s: float) -> None:
        self.stall_s = stall_s
        self._progress: object = None
        self._since = time.monotonic()

    def expired(self, progress: object) -> bool:
        """Whether ``progress`` (any value that changes while things go on: a count, a
        sample time) has stood still for ``stall_s``."""
        now = time.monotonic()
        if progress != self._progress:
            self._progress = progress
            self._since = now
            return False
        return now - self._since > self.stall_s


def _open(interface: str, channel: str | None) -> can.BusABC:
    """A bus of the fixtures: python-can's, with can-mass's one-line errors."""
    from can_mass.wire.bus import open_bus  # noqa: PLC0415  (lazy: module docstring)

    return open_bus(interface, channel)


class CanMassBus:
    """The test's end of the bus ``channel``; decodes what it reads into :attr:`view`."""

    def __init__(self, channel: str | None, interface: str = VIRTUAL) -> None:
        from can_mass.services.gateway import GatewayView  # noqa: PLC0415

        self.channel = channel
        self.interface = interface
        #: The latest estimates, per-corner traces, diagnostics and J1939 weights read.
        self.view: GatewayView = GatewayView()
        # No can_filters: python-can's software filters stop recv(timeout=0) at the first
        # frame they drop (wire/bus.py, open_bus); the view drops the sensors' frames.
        self.bus: can.BusABC = _open(interface, channel)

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

    def wait_for(
        self,
        condition: Callable[[GatewayView], bool],
        timeout_s: float = STALL_S,
        sample_time_s: float = 600.0,
    ) -> None:
        """Read until ``condition(view)`` holds.

        AssertionError once ``sample_time_s`` [s] of estimates (the view's sample time)
        have been read without it, or after ``timeout_s`` [s] of wall time without a new
        estimate frame: the limits follow the device's progress, not the wall clock.
        """
        stalled = ProgressDeadline(timeout_s)
        while not condition(self.view):
            progress = self.view.checker.total.accepted
            if self.view.sample_time_s > sample_time_s:
                raise AssertionError(
                    f"not seen on the bus in {self.view.sample_time_s:.1f} s of sample time "
                    f"(limit {sample_time_s:g} s)"
                )
            if stalled.expired(progress):
                raise AssertionError(
                    f"not seen on the bus: no estimate frame for {timeout_s:g} s "
                    f"({progress} read, {self.view.sample_time_s:.1f} s of sample time)"
                )
            self.read(timeout_s=0.05)

    def close(self) -> None:
        from can_mass.wire.bus import close_bus  # noqa: PLC0415

        close_bus(self.bus)


class DaemonThread:
    """An :class:`~can_mass.services.daemon.EstimatorDaemon` on its own end of the bus,
    running in a thread until :meth:`stop`.

    ``send_speedup``: the daemon's (``estimate --speedup``): a simulator driving K times
    faster than real time gets every estimate frame with K, one in K with 1 (the default).
    """

    def __init__(
        self,
        channel: str | None,
        config: PipelineConfig | None = None,
        interface: str = VIRTUAL,
        send_speedup: float = 1.0,
    ) -> None:
        from can_mass.core.node import EstimatorNode  # noqa: PLC0415
        from can_mass.services.daemon import EstimatorDaemon  # noqa: PLC0415

        self.node: EstimatorNode = EstimatorNode(config, keep_published=False)
        self._bus = _open(interface, channel)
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
        from can_mass.wire.bus import close_bus  # noqa: PLC0415

        self._stop.set()
        self._thread.join()
        close_bus(self._bus)
        if self._failure is not None:
            raise self._failure


class ExternalDevice:
    """``--can-mass-dut external``: the device under test is already on the bus.

    Nothing is started or stopped; the test reads what the device sends
    (:attr:`CanMassBus.view`). Where the daemon's own :attr:`DaemonThread.node` would be
    looked at, there is none: a test that needs it cannot run against a device.
    """

    node = None

    def __init__(self, interface: str, channel: str | None) -> None:
        self.interface = interface
        self.channel = channel

    def stop(self) -> None:
        """Nothing to stop: the device is not the test's."""


class SimulatorThread:
    """The vehicle simulator (:mod:`can_mass.sim`) sending onto its own end of the bus."""

    def __init__(self, channel: str | None, interface: str = VIRTUAL) -> None:
        self._bus = _open(interface, channel)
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
        from can_mass.wire.bus import close_bus  # noqa: PLC0415

        self._stop.set()
        self.wait()
        close_bus(self._bus)


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("can-mass", "can-mass fixtures (HIL: a real bus, a device under test)")
    group.addoption(
        "--can-mass-interface",
        default=None,
        metavar="NAME",
        help="python-can interface of the fixtures' bus (socketcan, remote, pcan, ...); "
        "default: a fresh in-process virtual bus per test",
    )
    group.addoption(
        "--can-mass-channel",
        default=None,
        metavar="CHANNEL",
        help="channel of that bus (can0, ws://127.0.0.1:54701/, ...); needs "
        "--can-mass-interface",
    )
    group.addoption(
        "--can-mass-dut",
        choices=(DUT_THREAD, DUT_EXTERNAL),
        default=DUT_THREAD,
        help="thread: can_mass_daemon runs the daemon in the test process (default); "
        "external: it starts nothing and the tests check the device that answers on the bus",
    )


def pytest_configure(config: pytest.Config) -> None:
    _interface(config)  # a wrong combination of the options stops the run at once (exit 4)


def _interface(config: pytest.Config) -> str:
    interface: str | None = config.getoption("--can-mass-interface")
    channel: str | None = config.getoption("--can-mass-channel")
    if interface is None and channel is not None:
        raise pytest.UsageError("--can-mass-channel needs --can-mass-interface")
    if interface is None and config.getoption("--can-mass-dut") == DUT_EXTERNAL:
        raise pytest.UsageError(
            "--can-mass-dut external needs --can-mass-interface: a device is not on a "
            "virtual bus of the test's own"
        )
    return VIRTUAL if interface is None else interface


@pytest.fixture
def can_mass_channel(request: pytest.FixtureRequest) -> str | None:
    """The bus channel of the test: ``--can-mass-channel``, else on the virtual bus a
    channel no other test uses (on another interface, None: python-can's configuration
    decides, and remote means the loopback bus)."""
    channel: str | None = request.config.getoption("--can-mass-channel")
    if channel is None and _interface(request.config) == VIRTUAL:
        return f"can-mass-test-{next(_channels)}"
    return channel


@pytest.fixture
def can_mass_config() -> PipelineConfig | None:
    """The daemon's configuration: None is the default of ``can-mass estimate``."""
    return None


@pytest.fixture
def can_mass_bus(
    request: pytest.FixtureRequest, can_mass_channel: str | None
) -> Iterator[CanMassBus]:
    """The test's end of the bus (:class:`CanMassBus`)."""
    bus = CanMassBus(can_mass_channel, _interface(request.config))
    try:
        yield bus
    finally:
        bus.close()


@pytest.fixture
def can_mass_daemon(
    request: pytest.FixtureRequest,
    can_mass_bus: CanMassBus,
    can_mass_config: PipelineConfig | None,
) -> Iterator[DaemonThread | ExternalDevice]:
    """The estimator daemon in a thread on the test's bus (:class:`DaemonThread`), or with
    ``--can-mass-dut external`` the device already there (:class:`ExternalDevice`)."""
    daemon: DaemonThread | ExternalDevice
    if request.config.getoption("--can-mass-dut") == DUT_EXTERNAL:
        daemon = ExternalDevice(can_mass_bus.interface, can_mass_bus.channel)
    else:
        daemon = DaemonThread(can_mass_bus.channel, can_mass_config, can_mass_bus.interface)
    try:
        yield daemon
    finally:
        daemon.stop()


@pytest.fixture
def can_mass_simulator(can_mass_bus: CanMassBus) -> Iterator[SimulatorThread]:
    """The simulator on the test's bus (:class:`SimulatorThread`); nothing sent until
    :meth:`SimulatorThread.drive`."""
    sim = SimulatorThread(can_mass_bus.channel, can_mass_bus.interface)
    try:
        yield sim
    finally:
        sim.stop()


__all__ = [
    "CanMassBus",
    "DaemonThread",
    "ExternalDevice",
    "ProgressDeadline",
    "SimulatorThread",
    "can_mass_bus",
    "can_mass_channel",
    "can_mass_config",
    "can_mass_daemon",
    "can_mass_simulator",
    "pytest_addoption",
    "pytest_configure",
]
