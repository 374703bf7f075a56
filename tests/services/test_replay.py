"""The replay engine over real log files: the live daemon's frames, faults, formats, paths."""

import threading

import can
import numpy as np
import pytest

import can_mass.services.replay as engine
import can_mass.wire._candump as candump
from can_mass.core.node import EstimatorNode
from can_mass.core.pipeline import PipelineConfig
from can_mass.estimation import PceConfig
from can_mass.services.daemon import EstimatorDaemon
from can_mass.services.replay import Outputs, replay_drive
from can_mass.testing import ProgressDeadline
from can_mass.wire.codec import Encoder, decode_reference
from can_mass.wire.dbc import MASS_EST_IDS, SUSP_ACCEL_IDS
from can_mass.wire.logs import LOG_SUFFIXES, write_log
from tests.core.test_bulk import faulty
from tests.support import MASSES

PAPER = PipelineConfig(estimator=PceConfig())


class Collect(can.Listener):
    def __init__(self):
        self.frames = []

    def on_message_received(self, msg):
        self.frames.append(msg)


def _estimates(messages):
    return [(m.arbitration_id, bytes(m.data)) for m in messages if m.arbitration_id in MASS_EST_IDS]


@pytest.mark.slow
def test_replay_equals_the_live_daemon_on_the_same_frames(frames, drive_log):
    sent = Collect()
    replay_drive([drive_log], outputs=Outputs(log_out=sent))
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
        want = len(_estimates(sent.frames))
        # Waits for as long as the daemon keeps sending: a loaded machine made a 60 s
        # deadline fail it (issue 22); only 60 s without a frame is a stuck daemon.
        stalled = ProgressDeadline(60.0)
        while len(_estimates(live)) < want and not stalled.expired(len(live)):
            m = listener.recv(timeout=1.0)
            while m is not None:  # take what is queued before counting again
                live.append(m)
                m = listener.recv(timeout=0)
    finally:
        stop.set()
        worker.join()
        for bus in (sensors, daemon_bus, listener):
            bus.shutdown()
    replayed = _estimates(sent.frames)
    assert len(replayed) == 4 * 1250
    # Bit for bit the same estimate frames, E2E counters and CRCs included.
    assert _estimates(live)[: len(replayed)] == replayed


def _injected(frames, seed=42):
    rng = np.random.default_rng(seed)
    faulty_frames: list[can.Message] = []
    dropped = corrupted = duplicated = 0
    for f in frames:
        r = rng.random()
        if r < 0.01:
            dropped += 1
            continue
        if r < 0.015:
            data = bytearray(f.data)
            data[int(rng.integers(1, 8))] ^= 1 << int(rng.integers(0, 8))
            faulty_frames.append(
                can.Message(timestamp=f.timestamp, arbitration_id=f.arbitration_id,
                            is_extended_id=False, data=bytes(data))
            )
            corrupted += 1
            continue
        faulty_frames.append(f)
        if r < 0.018:
            faulty_frames.append(f)
            duplicated += 1
    return faulty_frames, dropped, corrupted, duplicated


@pytest.mark.parametrize("streaming", [True, False], ids=["streaming", "fast"])
def test_replay_with_injected_faults_converges_and_counts_each_fault(frames, tmp_path, streaming):
    faulty_frames, dropped, corrupted, duplicated = _injected(frames)
    path = tmp_path / "faulty.log"
    write_log(path, faulty_frames)
    (result,) = replay_drive([path], PAPER, streaming=streaming)
    c = result.counters
    assert result.engine == ("streaming" if streaming else "fast")
    assert result.frames == len(faulty_frames) and not result.error
    assert (c["lost"], c["crc_error"], c["repeated"]) == (dropped, corrupted, duplicated)
    assert result.bad_frames == corrupted + duplicated
    assert c["bridged"] > 0.9 * (dropped + corrupted)
    for corner, truth in zip(result.corners, MASSES, strict=True):
        assert corner.status.name == "CONVERGED" and abs(corner.mass / truth - 1) < 0.10
        assert corner.sample_time_s == pytest.approx(124.9)


def test_the_fast_path_gives_the_streaming_paths_results_and_counts(frames, tmp_path):
    path = tmp_path / "faulty.log"
    write_log(path, faulty(frames[: 800 * 30], seed=5))
    (fast,) = replay_drive([path], PAPER)
    (slow,) = replay_drive([path], PAPER, streaming=True)
    assert (fast.engine, slow.engine) == ("fast", "streaming")
    assert fast.counters == slow.counters
    assert fast.counters["timeouts"] > 0 and fast.counters["unknown_id"] > 0
    assert (fast.frames, fast.bad_frames) == (slow.frames, slow.bad_frames)
    for a, b in zip(fast.corners, slow.corners, strict=True):
        assert (a.status, a.sample_time_s, a.first_converged_s) == (
            b.status, b.sample_time_s, b.first_converged_s)
        for x, y in ((a.mass, b.mass), (a.mass_std, b.mass_std), (a.damping, b.damping)):
            assert x == pytest.approx(y, rel=1e-9)


def _with_sensor_status(frames, at):
    """``frames`` with frame ``at`` re-encoded as SensorStatus 1 (same counter, valid CRC)."""
    return _with_values(frames, at, SensorStatus=1)


def test_a_log_with_a_sensor_status_goes_through_the_streaming_node(frames, tmp_path):
    path = tmp_path / "status.log"
    write_log(path, _with_sensor_status(list(frames[:8000]), at=4001))
    (fast,) = replay_drive([path], PAPER)
    (slow,) = replay_drive([path], PAPER, streaming=True)
    assert fast.engine == "streaming"  # handed over, whole
    assert fast.counters["status_not_ok"] == 1 and fast.bad_frames == 1
    assert fast.counters == slow.counters and fast.corners == slow.corners


def _with_values(frames, at, **values):
    """``frames`` with frame ``at`` re-encoded with other signal values (same counter)."""
    old = frames[at]
    name = ("SuspAccel_FL", "SuspAccel_FR", "SuspAccel_RL", "SuspAccel_RR")[
        SUSP_ACCEL_IDS.index(old.arbitration_id)
    ]
    encoder = Encoder()
    encoder.set_counter(name, old.data[1] & 0x0F)
    values = dict(decode_reference(old.arbitration_id, old.data), **values)
    new = encoder.encode(name, values, timestamp=old.timestamp)
    return [*frames[:at], new, *frames[at + 1 :]]


@pytest.mark.parametrize(
    "fault",
    ["implausible", "second sender"],
)
def test_what_only_the_node_judges_sends_the_log_to_the_streaming_node(frames, tmp_path, fault):
    # The node's plausibility filter and second-sender watch (issue 11) have no array
    # version: a log that might need them is replayed whole through the node.
    head = list(frames[:8000])
    if fault == "implausible":
        faulty_frames = _with_values(head, 4001, UnsprungAccel=150.0)
    else:  # the same counter again, another payload: a second sender's evidence
        other = _with_values(head, 4001, SprungAccel=1.0)[4001]
        faulty_frames = [*head[:4002], other, *head[4002:]]
    path = tmp_path / "node.log"
    write_log(path, faulty_frames)
    (fast,) = replay_drive([path], PAPER)
    (slow,) = replay_drive([path], PAPER, streaming=True)
    assert fast.engine == "streaming"
    assert fast.counters == slow.counters and fast.corners == slow.corners
    if fault == "implausible":
        assert fast.counters["implausible"] == 1


@pytest.mark.parametrize("suffix", [s for s in LOG_SUFFIXES if s != ".log"])
def test_replay_reads_every_format_alike(frames, tmp_path, suffix):
    if suffix == ".mf4":
        pytest.importorskip("asammdf", reason="the mf4 extra")
    ref, path = tmp_path / "ref.log", tmp_path / f"drive{suffix}"
    write_log(ref, frames[:8000])
    write_log(path, frames[:8000])
    (a,) = replay_drive([path], PAPER)
    (b,) = replay_drive([ref], PAPER)
    assert a.corners == b.corners and a.frames == b.frames == 8000


@pytest.mark.parametrize("suffix", [".log", ".log.gz", ".asc"])
@pytest.mark.parametrize("streaming", [False, True], ids=["fast", "streaming"])
def test_the_bytes_read_grow_to_the_files_size(frames, tmp_path, suffix, streaming, monkeypatch):
    monkeypatch.setattr(candump, "BLOCK_BYTES", 1 << 16)  # several blocks of a small file
    monkeypatch.setattr(engine, "_BYTES_EVERY", 512)
    monkeypatch.setattr(engine._FastEngine, "chunk_frames", 2000)
    path = tmp_path / f"drive{suffix}"
    write_log(path, frames[:12000])
    seen = []
    replay_drive([path], PAPER, streaming=streaming, on_bytes=lambda f, n: seen.append((f, n)))
    counts = [n for _, n in seen]
    assert {f for f, _ in seen} == {str(path)} and len(counts) > 3
    assert counts == sorted(counts) and 0 < counts[len(counts) // 2] < path.stat().st_size
    assert counts[-1] == path.stat().st_size
