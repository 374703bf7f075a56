"""The array checker against FrameChecker, frame for frame, on streams with every fault."""

from __future__ import annotations

import itertools

import can
import numpy as np
import pytest

from can_mass.wire.arrays import ArrayChecker, crc_column
from can_mass.wire.codec import Encoder, FrameChecker, FrameClass
from can_mass.wire.dbc import ESTIMATOR_CMD_ID, SUSP_ACCEL_IDS, SUSP_ACCEL_NAMES
from can_mass.wire.e2e import e2e_crc, id_register
from can_mass.wire.logs import FrameArrays

RESET_AFTER = dict.fromkeys(SUSP_ACCEL_IDS, 0.0725)


def _faulty_stream(seed: int, samples: int = 400) -> list[can.Message]:  # noqa: C901  (one fault per branch)
    """Four corners at 200 Hz with drops, corruption, repeats, bad lengths, counter 15,
    sensor statuses (valid and invalid), pauses, commands and foreign frames."""
    rng = np.random.default_rng(seed)
    enc = Encoder()
    out: list[can.Message] = []
    t = 0.0
    for k in range(samples):
        t += 0.005 if rng.random() > 0.01 else 0.2  # now and then a pause: a reset
        for c, name in enumerate(SUSP_ACCEL_NAMES):
            status = 0 if rng.random() > 0.03 else int(rng.integers(1, 3))
            msg = enc.encode(
                name,
                {
                    "SensorStatus": status,
                    "SampleIndex": k,
                    "SprungAccel": float(rng.normal(0, 2)),
                    "UnsprungAccel": float(rng.normal(0, 8)),
                },
                timestamp=t + c * 1e-4,
            )
            r = rng.random()
            data = bytearray(msg.data)
            if r < 0.03:
                continue  # dropped
            if r < 0.05:
                data[int(rng.integers(0, 8))] ^= 1 << int(rng.integers(0, 8))
            elif r < 0.06:
                data = data[: int(rng.integers(0, 8))]
            elif r < 0.07:  # counter 15 with a valid CRC
                data[1] |= 0x0F
                data[0] = e2e_crc(msg.arbitration_id, data)
            elif r < 0.08:  # status 5: out of the value table, valid CRC
                data[1] = (data[1] & 0x0F) | 0x50
                data[0] = e2e_crc(msg.arbitration_id, data)
            frame = can.Message(
                timestamp=msg.timestamp,
                arbitration_id=msg.arbitration_id,
                is_extended_id=False,
                data=bytes(data),
            )
            out.append(frame)
            if r > 0.98:
                out.append(frame)  # repeated
        if rng.random() < 0.02:
            out.append(can.Message(timestamp=t, arbitration_id=0x123, data=b"\x00" * 8))
        if rng.random() < 0.02:
            out.append(
                can.Message(
                    timestamp=t, arbitration_id=0x110, is_extended_id=True, data=b"\x00" * 8
                )
            )
        if rng.random() < 0.01:
            out.append(enc.encode("EstimatorCmd", {"Command": 2, "CornerMask": 1}, timestamp=t))
    return out


def _arrays(frames: list[can.Message]) -> FrameArrays:
    n = len(frames)
    data = np.zeros((n, 8), dtype=np.uint8)
    for i, m in enumerate(frames):
        data[i, : len(m.data)] = np.frombuffer(bytes(m.data), dtype=np.uint8)
    return FrameArrays(
        timestamp=np.array([m.timestamp for m in frames]),
        frame_id=np.array([m.arbitration_id for m in frames], dtype=np.uint32),
        special=np.array([m.is_extended_id for m in frames]),
        dlc=np.array([len(m.data) for m in frames], dtype=np.uint8),
        data=data,
        line=np.arange(1, n + 1),
    )


def _reference(frames, ids):
    """FrameChecker one frame at a time, with the estimator node's silence rule."""
    checker = FrameChecker(ids=ids)
    last: dict[int, float] = {}
    accepted = []
    for i, m in enumerate(frames):
        limit = RESET_AFTER.get(m.arbitration_id) if not m.is_extended_id else None
        if limit is not None:
            if m.arbitration_id in last and m.timestamp - last[m.arbitration_id] > limit:
                checker.reset(m.arbitration_id)
            last[m.arbitration_id] = m.timestamp
        res = checker.check(m)
        if res.values is not None:
            accepted.append((i, res.frame_id, res.values))
        elif res.frame_class == FrameClass.STATUS_NOT_OK:
            accepted.append((i, res.frame_id, {"status": res.status}))
    return checker, accepted


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_array_checker_counts_and_accepts_as_the_frame_checker(seed):
    frames = _faulty_stream(seed)
    ids = (*SUSP_ACCEL_IDS, ESTIMATOR_CMD_ID)
    reference, want = _reference(frames, ids)
    checker = FrameChecker(ids=ids)
    arrays = ArrayChecker(checker, RESET_AFTER)
    whole = _arrays(frames)
    rng = np.random.default_rng(seed)
    cuts = sorted({0, len(frames), *rng.integers(0, len(frames), 6).tolist()})
    got = []
    for a, b in itertools.pairwise(cuts):
        part = whole.part(a, b)
        for acc in arrays.check(part.frame_id, part.special, part.dlc, part.data, part.timestamp):
            for j, row in enumerate(acc.row):
                got.append(
                    (a + int(row), acc.frame_id, {k: v[j].item() for k, v in acc.values.items()})
                )
            got += [(a + int(r), acc.frame_id, "status") for r in acc.status_row]
    assert checker.total.counts == reference.total.counts
    assert checker.total.lost == reference.total.lost
    for fid in ids:
        assert checker.stats(fid).counts == reference.stats(fid).counts
        assert checker.stats(fid).lost == reference.stats(fid).lost
    got_values = sorted((i, f, v) for i, f, v in got if v != "status")
    want_values = [(i, f, v) for i, f, v in want if "status" not in v]
    assert got_values == want_values
    assert sorted(i for i, _, v in got if v == "status") == [i for i, _, v in want if "status" in v]


def test_crc_column_is_the_e2e_crc():
    rng = np.random.default_rng(0)
    data = rng.integers(0, 256, (500, 8), dtype=np.uint8)
    for fid in (0x110, 0x0F0, 0x7FF):
        want = [e2e_crc(fid, bytes(row)) for row in data]
        assert crc_column(id_register(fid), data).tolist() == want


def _forged_commands(seed: int, count: int) -> list[can.Message]:
    """EstimatorCmd frames of random payload with a right E2E CRC (anyone can compute
    it), so random alive counters: what a forger floods a bus with."""
    rng = np.random.default_rng(seed)
    register = id_register(ESTIMATOR_CMD_ID)
    frames = []
    for k, payload in enumerate(rng.integers(0, 256, (count, 8), dtype=np.uint8)):
        data = bytearray(payload.tobytes())
        data[0] = crc_column(register, payload[None, :])[0]
        frames.append(
            can.Message(
                timestamp=k * 1e-4, arbitration_id=ESTIMATOR_CMD_ID, data=data, is_extended_id=False
            )
        )
    return frames


def test_random_commands_add_nothing_to_lost_frames_on_either_path():
    """Issue 21: 10^5 such frames added 564 k to LostFrames. EstimatorCmd is an event
    message: a gap in its counter is no frame lost on the bus (its own stats keep it)."""
    frames = _forged_commands(21, 100_000)
    ids = (*SUSP_ACCEL_IDS, ESTIMATOR_CMD_ID)
    reference, _ = _reference(frames, ids)
    checker = FrameChecker(ids=ids)
    whole = _arrays(frames)
    ArrayChecker(checker, RESET_AFTER).check(
        whole.frame_id, whole.special, whole.dlc, whole.data, whole.timestamp
    )
    assert reference.total.lost == checker.total.lost == 0
    assert reference.stats(ESTIMATOR_CMD_ID).lost == checker.stats(ESTIMATOR_CMD_ID).lost > 100_000
