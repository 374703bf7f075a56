"""The estimator node: frames in, frames out, on sample time (no bus, no clock)."""

import can
import numpy as np

from can_mass.core.j1939 import J1939Config, J1939Publisher
from can_mass.core.node import EstimatorNode
from can_mass.wire.codec import Encoder
from can_mass.wire.dbc import ESTIMATOR_CMD_ID, MASS_EST_IDS, SUSP_ACCEL_IDS, Command, EstStatus
from can_mass.wire.e2e import e2e_crc
from can_mass.wire.j1939 import PGN_VEHICLE_WEIGHT, request_frame


def _cmd(encoder, command, mask):
    return encoder.encode("EstimatorCmd", {"Command": int(command), "CornerMask": mask})


def test_bad_command_frames_are_ignored_and_counted(frames):
    node = EstimatorNode(insecure_commands=True)  # the E2E checks of an ICD v1 command
    enc = Encoder()
    for f in frames[:8000]:
        node.receive(f, 0.0)
    before = node.pipeline.estimator.mass.copy()
    good = _cmd(enc, Command.HOLD, 0b0011)
    bad_crc = can.Message(
        arbitration_id=ESTIMATOR_CMD_ID,
        is_extended_id=False,
        data=bytes([good.data[0] ^ 0x5A, *good.data[1:]]),
    )
    short = can.Message(
        arbitration_id=ESTIMATOR_CMD_ID,
        is_extended_id=False,
        data=bytes(_cmd(enc, Command.RESET, 0xF).data[:5]),
    )
    # Command 7 is not in the value table: out of range, never applied.
    unknown = _cmd(enc, Command.RESUME, 0xF)
    raw = bytearray(unknown.data)
    raw[1] = (raw[1] & 0x0F) | (7 << 4)
    raw[0] = e2e_crc(ESTIMATOR_CMD_ID, raw)
    unknown = can.Message(arbitration_id=ESTIMATOR_CMD_ID, is_extended_id=False, data=bytes(raw))
    reset_all = _cmd(enc, Command.RESET, 0xF)
    reset_bad = can.Message(
        arbitration_id=ESTIMATOR_CMD_ID,
        is_extended_id=False,
        data=bytes([reset_all.data[0] ^ 1, *reset_all.data[1:]]),
    )
    for msg in (bad_crc, short, unknown, reset_bad):
        assert node.receive(msg, 0.0) == []
    np.testing.assert_array_equal(node.pipeline.estimator.mass, before)
    assert node.diag_counters()["RejectedCmds"] == 4
    node.take_published()
    node.receive(good, 0.0)
    assert node.pipeline.counters.commands == 1
    for f in frames[8000:12000]:
        node.receive(f, 0.0)
    out = node.take_published()
    assert len(out) == 50
    statuses = {p.batch.corners[0].status for p in out} | {p.batch.corners[1].status for p in out}
    assert statuses == {EstStatus.HOLD}
    assert node.diag_counters()["RejectedCmds"] == 4


def test_node_state_round_trip_keeps_counters_and_estimates(frames):
    node = EstimatorNode()
    for f in frames[:6000]:
        node.receive(f, 0.0)
    state = node.state_dict()
    again = EstimatorNode()
    again.load_state_dict(state)
    assert again.diag_counters() == node.diag_counters()
    # To rounding: the vehicle estimator's corner loads are recomputed from its saved M, a, e.
    np.testing.assert_allclose(
        again.pipeline.estimator.mass, node.pipeline.estimator.mass, rtol=1e-12
    )
    # The E2E counters of the estimate frames continue where they were.
    assert again.encoder.next_counter("MassEst_FL") == node.encoder.next_counter("MassEst_FL")


def test_estimate_frames_carry_not_available_for_a_faulted_corner(frames):
    node = EstimatorNode()
    rl = 0x112
    sent = []
    for f in frames[:8000]:
        if f.arbitration_id == rl and f.timestamp > 5.0:
            continue
        sent.extend(node.receive(f, f.timestamp))
    est = [m for m in sent if m.arbitration_id == MASS_EST_IDS[2]]
    # Raw 0xFFFF in SprungMass: not available, once RL has been silent for > 2 s.
    assert est[-1].data[2:4] == b"\xff\xff"
    assert est[-1].data[1] >> 4 == EstStatus.FAULT


def test_diagnostics_go_out_even_when_no_frame_is_good(frames):
    node = EstimatorNode()
    sent = []
    for i, f in enumerate(frames[:4000]):
        bad = can.Message(
            arbitration_id=f.arbitration_id,
            is_extended_id=False,
            data=bytes([f.data[0] ^ 0xFF, *f.data[1:]]),
        )
        t = i * 0.00125
        sent.extend(node.receive(bad, t))
        sent.extend(node.tick(t))
    diag = [m for m in sent if m.arbitration_id == 0x320]
    assert diag, "EstimatorDiag must explain a bus of corrupt frames"
    assert all(m.arbitration_id == 0x320 for m in sent)  # no estimate without a sample
    assert node.diag_counters()["CrcErrors"] == 4000


def test_idle_republication_is_never_fresh(frames):
    node = EstimatorNode()
    for f in frames[:8000]:
        node.receive(f, 0.0)
    node.take_published()
    out = node.tick(0.1) + node.tick(0.1 + 1e-6) + node.tick(0.2005)
    batches = [p.batch for p in node.take_published()]
    assert out and batches
    assert all(ce.status == EstStatus.DEGRADED for b in batches for ce in b.corners)


def test_a_silence_longer_than_the_counter_cycle_does_not_drop_the_next_frame(frames):
    node = EstimatorNode()
    fl = [f for f in frames if f.arbitration_id == 0x110]
    for i, f in enumerate(fl[:100]):
        node.receive(f, i * 0.005)
    # 14 frames lost: the 15th has the counter of the last one received.
    late = fl[114]
    node.receive(late, 114 * 0.005)
    stats = node.checker.stats(0x110)
    assert stats.counts[3] == 0  # REPEATED: none
    assert stats.accepted == 101


def test_its_filters_pass_the_sensors_commands_and_requests_to_it_and_nothing_else():
    node = EstimatorNode(j1939=J1939Publisher(J1939Config(source_address=0x2A)))
    frames = [
        (SUSP_ACCEL_IDS[0], False),
        (SUSP_ACCEL_IDS[3], False),
        (ESTIMATOR_CMD_ID, False),
        (MASS_EST_IDS[0], False),  # what it sends itself
        (request_frame(PGN_VEHICLE_WEIGHT, 0x2A, 0x10).arbitration_id, True),
        (request_frame(PGN_VEHICLE_WEIGHT, 0xFF, 0x11).arbitration_id, True),
        (request_frame(PGN_VEHICLE_WEIGHT, 0x2B, 0x10).arbitration_id, True),  # to another
        (SUSP_ACCEL_IDS[0], True),  # a 29-bit ID of the same value
    ]
    rx = can.Bus(interface="virtual", channel="node-filters", can_filters=node.can_filters())
    tx = can.Bus(interface="virtual", channel="node-filters")
    try:
        for fid, ext in frames:
            tx.send(can.Message(arbitration_id=fid, is_extended_id=ext, data=bytes(8)))
        got = [(m.arbitration_id, m.is_extended_id) for m in iter(lambda: rx.recv(0.05), None)]
    finally:
        rx.shutdown()
        tx.shutdown()
    assert got == [frames[i] for i in (0, 1, 2, 4, 5)]
    answer = node.receive(request_frame(PGN_VEHICLE_WEIGHT, 0x2A, 0x10), 0.0)
    assert [m.arbitration_id for m in answer] == [0x18FEEA2A, 0x18FEEA2A]  # front, rear
    assert EstimatorNode().can_filters() == node.can_filters()[:5]  # no J1939: no Requests
