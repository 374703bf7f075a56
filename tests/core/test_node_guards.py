"""Issue 11: commands only with a key (ICD v1.2), implausible samples and a second sender.

Each test here fails on main before issue 11: main obeys any EstimatorCmd with a good CRC,
estimates from full-scale samples, and lets a second sender take a corner over unnoticed.
"""

import can
import numpy as np
import pytest

from can_mass.core.node import EstimatorNode, NodeOptions
from can_mass.services.command_sender import command_frame
from can_mass.services.replay import Outputs, replay_drive
from can_mass.wire.codec import Encoder
from can_mass.wire.dbc import ESTIMATOR_CMD_ID, Command, EstStatus
from can_mass.wire.e2e import e2e_crc
from can_mass.wire.logs import write_log
from tests.support import drive

KEY = bytes(range(16))
FL = 0x110


def _estimates(node):
    return [p.batch for p in node.take_published()]


def _masses(batches):
    return [[ce.mass for ce in b.corners] for b in batches]


def _random_commands(n, t, seed=11):
    """``n`` random EstimatorCmd payloads with a valid E2E CRC, at time ``t`` [s]."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        data = bytearray(rng.integers(0, 256, 8, dtype=np.uint8).tobytes())
        data[0] = e2e_crc(ESTIMATOR_CMD_ID, data)
        out.append(
            can.Message(
                timestamp=t + i * 1e-5,
                arbitration_id=ESTIMATOR_CMD_ID,
                is_extended_id=False,
                data=bytes(data),
            )
        )
    return out


@pytest.mark.parametrize("key", [None, KEY], ids=["no key", "keyed"])
def test_a_v1_reset_and_5000_random_valid_crc_commands_move_no_estimate(frames, tmp_path, key):
    pytest.importorskip("cryptography")
    head, tail = list(frames[:8000]), list(frames[8000:10000])
    t = head[-1].timestamp
    v1_reset = Encoder().encode("EstimatorCmd", {"Command": 1, "CornerMask": 15}, timestamp=t)
    clean, attacked = tmp_path / "clean.blf", tmp_path / "attacked.blf"
    write_log(clean, head + tail)
    write_log(attacked, [*head, v1_reset, *_random_commands(5000, t), *tail])
    runs = []
    for path in (clean, attacked):
        got: list = []
        outputs = Outputs(on_published=lambda p, got=got: got.append(p.batch))
        (result,) = replay_drive([path], outputs=outputs, options=NodeOptions(command_key=key))
        runs.append((got, result.counters))
    (ref, _), (got, counters) = runs
    assert _masses(got) == _masses(ref)
    assert counters["commands"] == 0
    # Every command frame is counted: those the E2E or range checks refuse, and the rest.
    assert counters["rejected_cmds"] == 5001


def test_an_authenticated_reset_resets_and_the_same_frame_again_is_rejected(frames):
    pytest.importorskip("cryptography")
    node = EstimatorNode(command_key=KEY)
    prior = EstimatorNode().pipeline.estimator.mass.copy()
    for f in frames[:8000]:
        node.receive(f, 0.0)
    assert not np.allclose(node.pipeline.estimator.mass, prior)
    reset = command_frame(Command.RESET, 0xF, 1, key=KEY, freshness=1)
    node.receive(reset, 0.0)
    assert node.pipeline.counters.commands == 1
    np.testing.assert_allclose(node.pipeline.estimator.mass, prior)
    for f in frames[8000:9000]:
        node.receive(f, 0.0)
    moved = node.pipeline.estimator.mass.copy()
    node.receive(command_frame(Command.HOLD, 0b0001, 2, key=KEY, freshness=2), 0.0)
    assert node.pipeline.counters.commands == 2
    # The recorded RESET again (its E2E counter is no repeat now): stale, refused, counted.
    node.receive(reset, 0.0)
    assert node.pipeline.counters.commands == 2 and node.unauthenticated_cmds == 1
    np.testing.assert_array_equal(node.pipeline.estimator.mass, moved)
    # ... and after a restart from the saved state as well.
    again = EstimatorNode(command_key=KEY)
    again.load_state_dict(node.state_dict())
    assert again.unauthenticated_cmds == 1  # counted since the first start
    again.receive(command_frame(Command.RESUME, 1, 5, key=KEY, freshness=1), 0.0)
    assert again.pipeline.counters.commands == node.pipeline.counters.commands
    # A wrong key, or a freshness value far beyond the accepted window, is refused too.
    again.receive(command_frame(Command.RESUME, 1, 6, key=bytes(16), freshness=3), 0.0)
    again.receive(command_frame(Command.RESUME, 1, 7, key=KEY, freshness=2 + 256 * 17), 0.0)
    assert again.unauthenticated_cmds == 4  # the replayed RESET, RESUME and these two
    again.receive(command_frame(Command.RESUME, 1, 8, key=KEY, freshness=3 + 256 * 5), 0.0)
    assert again.pipeline.counters.commands == node.pipeline.counters.commands + 1


def test_without_a_key_commands_are_refused_unless_insecure(frames):
    hold = Encoder().encode("EstimatorCmd", {"Command": Command.HOLD, "CornerMask": 15})
    strict, bench = EstimatorNode(), EstimatorNode(insecure_commands=True)
    for node in (strict, bench):
        node.receive(hold, 0.0)
    assert strict.pipeline.counters.commands == 0 and strict.diag_counters()["RejectedCmds"] == 1
    assert bench.pipeline.counters.commands == 1 and bench.diag_counters()["RejectedCmds"] == 0


def _with_accel(frame, sprung):
    """``frame`` with SprungAccel set to ``sprung`` [m/s^2] and a fresh CRC."""
    data = bytearray(frame.data)
    data[4:6] = round(sprung / 0.005).to_bytes(2, "little", signed=True)
    data[0] = e2e_crc(frame.arbitration_id, data)
    return can.Message(
        timestamp=frame.timestamp,
        arbitration_id=frame.arbitration_id,
        is_extended_id=False,
        data=bytes(data),
    )


def test_full_scale_and_impossible_steps_never_reach_the_estimator(frames):
    # Defect 3: one second of +-163.8 m/s^2 on FL moved its final estimate 4 % on main.
    head, storm, tail = frames[:8000], frames[8000:8800], frames[8800:12000]
    spoofed = [
        _with_accel(f, 163.83 if i % 2 else -163.84) if f.arbitration_id == FL else f
        for i, f in enumerate(storm)
    ]
    without = [f for f in storm if f.arbitration_id != FL]
    runs = []
    for middle in (spoofed, without):
        node = EstimatorNode()
        for f in (*head, *middle, *tail):
            node.receive(f, f.timestamp)
        runs.append(node)
    attacked, reference = runs
    np.testing.assert_array_equal(
        attacked.pipeline.estimator.mass, reference.pipeline.estimator.mass
    )
    assert attacked.diag_counters()["Implausible"] == 200
    # A step of 110 m/s^2 in 5 ms, both sides within the +-80 m/s^2 bound.
    node = EstimatorNode()
    first, second = (f for f in frames[:8] if f.arbitration_id == FL)
    node.receive(_with_accel(first, 40.0), 0.0)
    node.receive(_with_accel(second, -70.0), 0.0)
    assert node.plausibility.implausible == 1


def _spoof(frame, encoder, shift):
    """A second module's FL frame: its own counter, SampleIndex ``shift`` ahead."""
    data = bytearray(frame.data)
    index = (int.from_bytes(data[2:4], "little") + shift) % 65536
    data[2:4] = index.to_bytes(2, "little")
    counter = encoder.next_counter("SuspAccel_FL")
    encoder.set_counter("SuspAccel_FL", (counter + 1) % 15)
    data[1] = (data[1] & 0xF0) | counter
    data[0] = e2e_crc(FL, data)
    return can.Message(
        timestamp=frame.timestamp + 1e-4,
        arbitration_id=FL,
        is_extended_id=False,
        data=bytes(data),
    )


def test_a_second_sender_on_a_sensor_id_puts_that_corner_to_fault(frames):
    node = EstimatorNode()
    for f in frames[:8000]:
        node.receive(f, f.timestamp)
    node.take_published()
    enc = Encoder()
    enc.set_counter("SuspAccel_FL", 9)
    for f in frames[8000:12000]:
        node.receive(f, f.timestamp)
        if f.arbitration_id == FL:
            node.receive(_spoof(f, enc, 3), f.timestamp)
    during = _estimates(node)
    assert node.taken_over == [True, False, False, False]
    assert node.diag_counters()["SecondSender"] > 100
    assert all(b.corners[0].status == EstStatus.FAULT for b in during[5:])
    assert all(b.corners[1].status != EstStatus.FAULT for b in during)
    # The second sender gone, FL comes back once a second has passed without it.
    for f in frames[12000:16000]:
        node.receive(f, f.timestamp)
    assert node.taken_over == [False] * 4
    assert _estimates(node)[-1].corners[0].status != EstStatus.FAULT


def test_error_remote_extended_and_unknown_frames_are_counted_by_kind():
    # Issue 11 item 11: they showed only in RxFrames.
    node = EstimatorNode()
    for msg in (
        can.Message(is_error_frame=True, arbitration_id=0, data=b""),
        can.Message(is_remote_frame=True, arbitration_id=0x110, is_extended_id=False, dlc=8),
        can.Message(arbitration_id=0x18FEF100, is_extended_id=True, data=bytes(8)),
        can.Message(arbitration_id=0x7DF, is_extended_id=False, data=bytes(8)),
        can.Message(arbitration_id=0x7E8, is_extended_id=False, data=bytes(8)),
    ):
        assert node.receive(msg, 0.0) == []
    assert node.foreign == {
        "error_frames": 1,
        "remote_frames": 1,
        "extended_frames": 1,
        "unknown_id_frames": 2,
    }
    assert node.diag_counters()["RxFrames"] == 5


def test_a_second_simulator_on_every_id_is_fault_with_values_not_available():
    """Issue 21: a second sender on every sensor ID (a second simulator on the bus) left
    the last estimates standing, with values; the ICD says FAULT, values not available."""
    genuine, second = drive(duration=30.0, seed=7), drive(duration=20.0, seed=8)
    node = EstimatorNode()
    for f in genuine[:8000]:
        node.receive(f, f.timestamp)
    node.take_published()
    both = sorted(
        [(f.timestamp, 0, f) for f in genuine[8000:]]
        + [(f.timestamp + 10.0, 1, f) for f in second[:16000]],
        key=lambda t: t[:2],
    )
    for t, _, f in both:
        node.receive(f, t)
        node.tick(t)
    last = node.take_published()[-20:]
    assert node.taken_over == [True] * 4
    assert len(last) == 20  # estimates still go out, every 100 ms of the node's clock
    for pub in last:
        assert all(c.status == EstStatus.FAULT and c.mass is None for c in pub.batch.corners)
        assert pub.batch.vehicle.total_mass is None
