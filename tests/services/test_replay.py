"""The replay engine: the daemon's node over real log files."""

import threading
import time

import can
import numpy as np
import pytest

from can_mass.core.node import EstimatorNode
from can_mass.services.daemon import EstimatorDaemon
from can_mass.services.replay import replay
from can_mass.wire.dbc import MASS_EST_IDS
from can_mass.wire.logs import write_log
from tests.support import MASSES


def _estimates(messages):
    return [(m.arbitration_id, bytes(m.data)) for m in messages if m.arbitration_id in MASS_EST_IDS]


def test_replay_equals_the_live_daemon_on_the_same_frames(frames, drive_log):
    sent: list[can.Message] = []
    replay(
        [drive_log],
        EstimatorNode(),
        log_out=type("L", (), {"on_message_received": lambda self, m: sent.append(m)})(),
    )
    channel = "test-replay-live"
    sensors = can.Bus(interface="virtual", channel=channel)
    daemon_bus = can.Bus(interface="virtual", channel=channel)
    listener = can.Bus(interface="virtual", channel=channel)
    # Unpaced: the frames come as fast as this process can send them.
    daemon = EstimatorDaemon(
        daemon_bus, EstimatorNode(keep_published=False), None, send_speedup=None
    )
    stop = threading.Event()
    worker = threading.Thread(target=daemon.run, args=(stop,))
    worker.start()
    live = []
    try:
        for i, f in enumerate(frames):
            sensors.send(f)
            if i % 64 == 0:
                while (m := listener.recv(timeout=0)) is not None:
                    live.append(m)
        want = len(_estimates(sent))
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and len(_estimates(live)) < want:
            m = listener.recv(timeout=1.0)
            while m is not None:  # take what is queued before counting again
                live.append(m)
                m = listener.recv(timeout=0)
    finally:
        stop.set()
        worker.join()
        for bus in (sensors, daemon_bus, listener):
            bus.shutdown()
    replayed = _estimates(sent)
    assert len(replayed) == 4 * 1250
    # Bit for bit the same estimate frames, E2E counters and CRCs included.
    assert _estimates(live)[: len(replayed)] == replayed


def test_replay_with_injected_faults_converges_and_counts_each_fault(frames, tmp_path):
    rng = np.random.default_rng(42)
    faulty: list[can.Message] = []
    dropped = corrupted = duplicated = 0
    for f in frames:
        r = rng.random()
        if r < 0.01:
            dropped += 1
            continue
        if r < 0.015:
            data = bytearray(f.data)
            data[int(rng.integers(1, 8))] ^= 1 << int(rng.integers(0, 8))
            faulty.append(
                can.Message(
                    timestamp=f.timestamp,
                    arbitration_id=f.arbitration_id,
                    is_extended_id=False,
                    data=bytes(data),
                )
            )
            corrupted += 1
            continue
        faulty.append(f)
        if r < 0.018:
            faulty.append(f)
            duplicated += 1
    path = tmp_path / "faulty.log"
    write_log(path, faulty)
    node = EstimatorNode()
    batches = []
    result = replay([path], node, on_published=lambda p: batches.append(p.batch))
    diag = node.diag_counters()
    assert diag["RxFrames"] == len(faulty)
    assert diag["LostFrames"] == dropped
    assert diag["CrcErrors"] == corrupted
    assert diag["RepeatedFrames"] == duplicated
    assert result.frames_in == len(faulty)
    assert node.pipeline.counters.bridged > 0.9 * (dropped + corrupted)
    for c, truth in enumerate(MASSES):
        late = [b.corners[c].mass for b in batches if b.time_s >= 120.0]
        assert late and all(abs(m / truth - 1) < 0.10 for m in late)


@pytest.mark.parametrize("suffix", [".asc", ".blf"])
def test_replay_reads_asc_and_blf_alike(frames, drive_log, tmp_path, suffix):
    path = tmp_path / f"drive{suffix}"
    write_log(path, frames[:20000])
    a, b = [], []
    replay([path], EstimatorNode(), on_published=lambda p: a.append(p.batch))
    ref = tmp_path / "ref.log"
    write_log(ref, frames[:20000])
    replay([ref], EstimatorNode(), on_published=lambda p: b.append(p.batch))
    assert [x.corners for x in a] == [x.corners for x in b]
