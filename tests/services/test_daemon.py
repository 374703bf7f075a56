"""The live daemon in-process over python-can's virtual bus; resuming and saving its state."""

import json
import threading
import time

import can
import numpy as np
import pytest

from can_mass.core.node import EstimatorNode
from can_mass.core.pipeline import PipelineConfig
from can_mass.core.state import StateStore
from can_mass.estimation import PceConfig
from can_mass.services.daemon import EstimatorDaemon
from can_mass.services.gateway import GatewayView
from can_mass.services.pacing import burst as pacer_burst
from can_mass.testing import ProgressDeadline
from can_mass.wire.dbc import MASS_EST_IDS
from tests.support import MASSES, drive


def test_daemon_on_a_virtual_bus_converges_and_publishes(frames, tmp_path):
    channel = "test-daemon"
    sensors = can.Bus(interface="virtual", channel=channel)
    daemon_bus = can.Bus(interface="virtual", channel=channel)
    gateway_bus = can.Bus(interface="virtual", channel=channel)
    store = StateStore(tmp_path / "state.json")
    # Unpaced: the frames come as fast as this process can send them.
    node = EstimatorNode(keep_published=False)
    daemon = EstimatorDaemon(daemon_bus, node, store, 1.0, send_speedup=None)
    stop = threading.Event()
    worker = threading.Thread(target=daemon.run, args=(stop,))
    worker.start()
    view = GatewayView()
    try:
        for i, frame in enumerate(frames):
            sensors.send(frame)
            if i % 64 == 0:  # keep the gateway's queue short
                while (msg := gateway_bus.recv(timeout=0)) is not None:
                    view.receive(msg)
        # Until the daemon has worked off its queue: then, with the sensors silent, it
        # re-publishes the estimates as stale every 100 ms. For as long as frames come:
        # a loaded machine is slower, only a daemon silent for 60 s is stuck.
        stalled = ProgressDeadline(60.0)
        while not stalled.expired(view.checker.total.accepted):
            msg = gateway_bus.recv(timeout=1.0)
            if msg is None:
                continue
            view.receive(msg)
            if view.traces[3].status[-1:] == ["DEGRADED"] and view.traces[3].frames > 1240:
                break
    finally:
        stop.set()
        worker.join()
        for bus in (sensors, daemon_bus, gateway_bus):
            bus.shutdown()
    for c, truth in enumerate(MASSES):
        trace = view.traces[c]
        assert trace.frames >= 1240  # 10 Hz over 124 s, sample time
        fresh = [i for i, st in enumerate(trace.status) if st in ("CONVERGING", "CONVERGED")]
        t = np.array(trace.times)[fresh]
        m = np.array(trace.mass, dtype=float)[fresh]
        late = t >= 120.0
        assert late.any() and np.all(np.abs(m[late] / truth - 1) < 0.10)
    assert view.vehicle is not None and view.vehicle["CornerMask"] == 0xF
    assert view.diag["RxFrames"] >= 0.9 * len(frames)
    assert store.load()["kind"] == "EstimatorNode"


def _daemon(path, config=None):
    bus = can.Bus(interface="virtual", channel="test-state")
    return EstimatorDaemon(bus, EstimatorNode(config), StateStore(path)), bus


def test_a_converged_state_is_resumed(tmp_path):
    node = EstimatorNode()
    for f in drive(duration=40.0):
        node.receive(f, 0.0)
    StateStore(tmp_path / "s.json").save(node.state_dict())
    daemon, bus = _daemon(tmp_path / "s.json")
    try:
        assert daemon.resume().startswith("resumed from")
        assert daemon.report.resumed
        assert list(daemon.node.pipeline.estimator.mass) == list(node.pipeline.estimator.mass)
    finally:
        bus.shutdown()


@pytest.mark.parametrize(
    ("content", "reason"),
    [
        ("{not json", "is corrupt"),
        ("[1, 2]", "does not hold a JSON object"),
        (
            json.dumps({"kind": "EstimatorNode", "pipeline": {"kind": "x"}}),
            "not an EstimatorPipeline",
        ),
    ],
)
def test_an_unusable_state_file_is_reported_and_set_aside(tmp_path, content, reason):
    path = tmp_path / "state.json"
    path.write_text(content)
    daemon, bus = _daemon(path)
    try:
        message = daemon.resume()
    finally:
        bus.shutdown()
    assert message.startswith("warning: ") and reason in message and "starting fresh" in message
    assert not path.exists()
    aside = list(tmp_path.glob("state.json.bad-*"))
    assert len(aside) == 1 and aside[0].read_text() == content


def test_a_state_of_another_configuration_is_set_aside(tmp_path):
    path = tmp_path / "state.json"
    StateStore(path).save(EstimatorNode().state_dict())
    other = PipelineConfig(estimator=PceConfig(order=5))
    daemon, bus = _daemon(path, other)
    try:
        message = daemon.resume()
    finally:
        bus.shutdown()
    assert "saved with configuration" in message and "starting fresh" in message
    assert not path.exists()


def test_a_state_that_cannot_be_saved_is_reported_once_and_estimation_goes_on(tmp_path, caplog):
    blocker = tmp_path / "file"
    blocker.write_text("")
    daemon, bus = _daemon(blocker / "state.json")  # a directory that cannot exist
    try:
        daemon.save()
        daemon.save()
    finally:
        bus.shutdown()
    warned = [r for r in caplog.records if "warning: cannot save state" in r.getMessage()]
    assert len(warned) == 1 and warned[0].levelname == "WARNING"
    assert daemon.save_failed


def test_a_malformed_state_with_the_right_fingerprint_is_set_aside(tmp_path):
    state = EstimatorNode().state_dict()
    state["pipeline"]["counters"] = []
    path = tmp_path / "state.json"
    StateStore(path).save(state)
    message = _resume(path)
    assert message.startswith("warning: ") and "malformed" in message
    state = EstimatorNode().state_dict()
    state["pipeline"]["estimator"] = []
    StateStore(path).save(state)
    daemon, bus = _daemon(path)
    try:
        assert "starting fresh" in daemon.resume()
    finally:
        bus.shutdown()


def test_a_state_that_cannot_be_set_aside_is_kept_and_not_overwritten(tmp_path, monkeypatch):
    path = tmp_path / "state.json"
    path.write_text("{broken")

    def refuse(*args):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr("can_mass.core.state.os.replace", refuse)
    daemon, bus = _daemon(path)
    try:
        message = daemon.resume()
        daemon.save()
    finally:
        bus.shutdown()
    assert "starting fresh without saving state" in message
    assert path.read_text() == "{broken"


def test_a_storm_of_samples_is_sent_at_the_icd_rate_and_counted_as_overruns(frames):
    """Issue 11: samples arriving far faster than real time made the daemon publish at their
    rate (40k MassEst frames in 15 s). Now each message keeps its 100 ms cycle, the newest
    estimate still goes out, and the backlog (latency over 100 ms) counts as overruns."""
    burst = frames[:16_000]  # 4000 samples: 20 s of sample time, 200 estimate batches
    rx = can.Bus(interface="virtual", channel="storm-rate")
    tx = can.Bus(interface="virtual", channel="storm-rate")
    listener = can.Bus(interface="virtual", channel="storm-rate")
    for f in burst:
        tx.send(f)
    daemon = EstimatorDaemon(rx, EstimatorNode(keep_published=False), None, poll_s=0.0)
    stop = threading.Event()
    done_at: list[float] = []

    def settle(now: float) -> None:
        if not done_at and daemon.loop.stats.frames >= len(burst):
            done_at.append(now)
        if done_at and now - done_at[0] > 0.3:  # the frames held back go out
            stop.set()

    daemon.loop.every(0.0, settle)
    start = time.monotonic()
    try:
        daemon.run(stop, duration_s=60.0)
        elapsed = time.monotonic() - start
        sent = list(iter(lambda: listener.recv(0), None))
    finally:
        for bus in (rx, tx, listener):
            bus.shutdown()
    reference = EstimatorNode()
    expected = [m for f in burst for m in reference.receive(f, 0.0)]
    for fid in MASS_EST_IDS:
        mine = [m for m in sent if m.arbitration_id == fid]
        theirs = [m for m in expected if m.arbitration_id == fid]
        assert len(theirs) == 200
        assert 1 <= len(mine) <= elapsed / 0.1 + pacer_burst(0.1) + 1
        # The newest estimate of the burst went out (then, the sensors silent, stale ones).
        assert bytes(theirs[-1].data) in [bytes(m.data) for m in mine]
    assert daemon.node.overruns > 0


def _resume(path):
    """What a daemon with the state file ``path`` says when it resumes."""
    daemon, bus = _daemon(path)
    try:
        return daemon.resume()
    finally:
        bus.shutdown()


def _mutated(mutate):
    state = EstimatorNode().state_dict()
    mutate(state)
    return json.dumps(state).encode()


@pytest.mark.parametrize(
    ("content", "reason"),
    [
        (bytes(range(256)) * 16, "is not UTF-8 text"),
        (_mutated(lambda s: s.__setitem__("frame_counts", [-5] * 8)), "'frame_counts' value -5"),
        (_mutated(lambda s: s.__setitem__("cmd_counts", [True] * 8)), "'cmd_counts' value True"),
        (_mutated(lambda s: s["pipeline"].__setitem__("adapted", ["7"] * 4)), "'adapted' value"),
        (
            _mutated(lambda s: s["pipeline"]["estimator"].__setitem__("xi", [[1e9] * 3] * 4)),
            "'xi'",
        ),
        (_mutated(lambda s: s.__setitem__("cmd_freshness", -1)), "'cmd_freshness' value -1"),
        (_mutated(lambda s: s.__setitem__("guard_counts", [1, 2])), "guard_counts"),
    ],
)
def test_a_state_that_would_stop_the_daemon_is_set_aside_in_one_line(tmp_path, content, reason):
    """Issue 11: a binary file ended every start in a UnicodeDecodeError traceback; negative
    frame counts in a WireError at the first EstimatorDiag; strings and booleans were read as
    counts. Each is now one warning line, the file set aside, and a fresh start that runs."""
    path = tmp_path / "state.json"
    path.write_bytes(content)
    daemon, bus = _daemon(path)
    try:
        message = daemon.resume()
        daemon.node.diag_frames(0.0)  # what a negative count made raise
    finally:
        bus.shutdown()
    assert message.startswith("warning: ") and reason in message, message
    assert "\n" not in message and message.endswith("starting fresh")
    assert not path.exists() and len(list(tmp_path.glob("state.json.bad-*"))) == 1


def test_a_state_path_that_is_not_a_file_says_nothing_was_moved(tmp_path):
    """Issue 11: "moved it to None"."""
    blocker = tmp_path / "file"
    blocker.write_text("")
    daemon, bus = _daemon(blocker / "state.json")
    try:
        message = daemon.resume()
    finally:
        bus.shutdown()
    assert "None" not in message
    assert "nothing was moved aside" in message and "is not a regular file" in message


def test_stale_temporary_files_are_removed_at_start_and_said(tmp_path):
    path = tmp_path / "state.json"
    StateStore(path).save(EstimatorNode().state_dict())
    for name in (".state.json.k9a.tmp", ".state.json.k9b.tmp"):
        (tmp_path / name).write_text('{"kind": "Estim')
    message = _resume(path)
    assert message.startswith("resumed from") and "removed 2 temporary files" in message
    assert [p.name for p in tmp_path.iterdir()] == ["state.json"]


def test_a_state_saved_before_a_corner_learnt_anything_resumes(frames):
    """A daemon stopped at once (SIGHUP right after the start), or one with a dead sensor,
    saves corners that have learnt nothing: their zero curvature used to make the next start
    set the whole state aside as "not positive definite", losing the other corners too."""
    fresh = EstimatorNode()
    resumed = EstimatorNode()
    resumed.load_state_dict(fresh.state_dict())
    assert list(resumed.pipeline.estimator.mass_std) == list(fresh.pipeline.estimator.mass_std)
    rr_dead = EstimatorNode()
    for f in frames[:40_000]:  # 50 s, RR silent throughout
        if f.arbitration_id != 0x113:
            rr_dead.receive(f, 0.0)
    again = EstimatorNode()
    again.load_state_dict(rr_dead.state_dict())
    learnt = rr_dead.pipeline.estimator.mass[:3]
    assert np.all(np.abs(learnt - 1008.0) > 30)  # FL, FR, RL have moved off the prior
    assert list(again.pipeline.estimator.mass[:3]) == list(learnt)
