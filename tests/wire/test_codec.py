"""Encoder and FrameChecker: round trips, equivalence with cantools, every frame class."""

from __future__ import annotations

import math

import can
import numpy as np
import pytest
from cantools.database.errors import DecodeError
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from can_mass.errors import WireError
from can_mass.wire.codec import (
    ACCEPTED_CLASSES,
    Encoder,
    FrameChecker,
    FrameClass,
    decode_reference,
    diag_counters,
)
from can_mass.wire.dbc import (
    CORNERS,
    DIAG_COUNTERS,
    MASS_EST_IDS,
    MESSAGE_IDS,
    SUSP_ACCEL_IDS,
    Command,
    EstStatus,
    SensorStatus,
    load_database,
)
from can_mass.wire.e2e import e2e_crc

DB = load_database()
ALL_NAMES = list(MESSAGE_IDS)


def _raw_range(sig):
    lo = math.ceil((sig.minimum - sig.offset) / sig.scale - 1e-9)
    hi = math.floor((sig.maximum - sig.offset) / sig.scale + 1e-9)
    return lo, hi


def _na(sig):
    """The "not available" raw value of a value signal: all ones of its width (ICD v1.3)."""
    return {(1 << sig.length) - 1}


def _value_strategy(sig):
    """Physical values the DBC allows for ``sig``, drawn as raw integers (exact steps)."""
    choices = {int(k) for k in (sig.choices or {})}
    if choices and choices != _na(sig):
        return st.sampled_from(sorted(choices))
    lo, hi = _raw_range(sig)
    raws = st.integers(lo, hi)
    scale, offset = sig.scale, sig.offset
    values = raws.map(lambda r: r * scale + offset if (scale, offset) != (1, 0) else r)
    if choices == _na(sig):
        return st.one_of(st.none(), values)
    return values


@st.composite
def message_values(draw, name):
    msg = DB.get_message_by_name(name)
    page = None
    values = {}
    for sig in msg.signals:
        if sig.name in ("CRC", "Counter"):
            continue
        if sig.is_multiplexer:
            pages = sorted({p for other in msg.signals for p in other.multiplexer_ids or ()})
            page = draw(st.sampled_from(pages))
            values[sig.name] = page
    for sig in msg.signals:
        if sig.name in ("CRC", "Counter") or sig.is_multiplexer:
            continue
        if sig.multiplexer_ids and page not in sig.multiplexer_ids:
            continue
        values[sig.name] = draw(_value_strategy(sig))
    return values


def _frame(frame_id, payload):
    return can.Message(
        arbitration_id=frame_id, data=payload, is_extended_id=False, dlc=len(payload)
    )


def _with_crc(frame_id, payload):
    payload = bytearray(payload)
    payload[0] = e2e_crc(frame_id, payload)
    return payload


def _susp(encoder, corner="FL", status=SensorStatus.OK, index=0, *, sprung=0.5, unsprung=-1.25):
    return encoder.encode(
        f"SuspAccel_{corner}",
        {
            "SensorStatus": status,
            "SampleIndex": index,
            "SprungAccel": sprung,
            "UnsprungAccel": unsprung,
        },
    )


# ---------------------------------------------------------------- round trips


@pytest.mark.parametrize("name", ALL_NAMES)
@settings(
    max_examples=60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
@given(data=st.data())
def test_encode_then_decode_round_trips_for_every_message(name, data):
    values = data.draw(message_values(name))
    counter = data.draw(st.integers(0, 14))
    encoder = Encoder()
    encoder.set_counter(name, counter)
    frame = encoder.encode(name, values, timestamp=1.5)
    assert frame.arbitration_id == MESSAGE_IDS[name]
    assert not frame.is_extended_id and frame.dlc == 8 and len(frame.data) == 8
    assert frame.timestamp == 1.5
    assert frame.data[1] & 0x0F == counter
    assert frame.data[0] == e2e_crc(frame.arbitration_id, frame.data)
    result = FrameChecker().check(frame)
    expected_class = FrameClass.OK
    if name.startswith("SuspAccel") and values["SensorStatus"] != SensorStatus.OK:
        expected_class = FrameClass.STATUS_NOT_OK
    assert result.frame_class == expected_class
    assert result.name == name
    reference = decode_reference(frame.arbitration_id, frame.data)
    assert reference == values  # cantools decodes what was encoded, exactly
    if expected_class == FrameClass.OK:
        assert result.accepted
        assert result.values == values
    else:
        assert result.values is None and result.status == values["SensorStatus"]


@pytest.mark.parametrize("name", ALL_NAMES)
@settings(max_examples=150, deadline=None, derandomize=True)
@given(payload=st.binary(min_size=8, max_size=8), counter=st.integers(0, 14))
def test_fast_decoder_equals_cantools_on_any_payload(name, payload, counter):
    """The generated decoders agree with cantools wherever they accept a frame, and
    reject exactly the payloads with a value outside the DBC's ranges or tables."""
    fid = MESSAGE_IDS[name]
    data = bytearray(payload)
    data[1] = (data[1] & 0xF0) | counter
    data = _with_crc(fid, data)
    result = FrameChecker().check(_frame(fid, data))
    msg = DB.get_message_by_frame_id(fid)
    try:
        raw = msg.decode(bytes(data), decode_choices=False, scaling=False)
    except DecodeError:  # cantools: a DiagPage without signals
        assert result.frame_class == FrameClass.OUT_OF_RANGE
        return
    in_range = True
    for sname, value in raw.items():
        sig = msg.get_signal_by_name(sname)
        choices = {int(k) for k in (sig.choices or {})}
        if sname in ("CRC", "Counter"):
            continue
        if choices and choices != _na(sig):
            in_range &= value in choices
        elif choices == _na(sig) and {value} == _na(sig):
            continue
        else:
            lo, hi = _raw_range(sig)
            in_range &= lo <= value <= hi
    if not in_range:
        assert result.frame_class == FrameClass.OUT_OF_RANGE
        return
    reference = decode_reference(fid, data)
    if name.startswith("SuspAccel") and reference["SensorStatus"] != 0:
        assert result.frame_class == FrameClass.STATUS_NOT_OK
        assert result.status == reference["SensorStatus"]
    else:
        assert result.frame_class == FrameClass.OK
        assert result.values == reference
        for key, value in reference.items():  # same types: ints stay ints
            assert type(result.values[key]) is type(value)


def test_not_available_encodes_as_0xffff_and_decodes_to_none():
    encoder = Encoder()
    frame = encoder.encode(
        "MassEst_RL",
        {"EstStatus": EstStatus.INIT, "SprungMass": None, "Damping": None, "MassStd": None},
    )
    assert bytes(frame.data[2:]) == b"\xff" * 6
    result = FrameChecker().check(frame)
    assert result.frame_class == FrameClass.OK
    assert result.values == {"EstStatus": 0, "SprungMass": None, "Damping": None, "MassStd": None}


def test_the_encoder_counts_0_to_14_per_message_and_never_sends_15():
    encoder = Encoder()
    counters = [_susp(encoder).data[1] & 0x0F for _ in range(40)]
    assert counters == [i % 15 for i in range(40)]
    # Another message has its own counter.
    assert encoder.next_counter("SuspAccel_FR") == 0
    assert encoder.next_counter("SuspAccel_FL") == 40 % 15


def test_an_encoded_frame_is_one_we_send():
    frame = _susp(Encoder())
    assert not frame.is_rx and not frame.is_extended_id and frame.dlc == 8


# ---------------------------------------------------------------- frame classes


def test_every_frame_class_is_detected_and_counted():
    enc = Encoder()
    checker = FrameChecker()
    fl = 0x110

    first = checker.check(_susp(enc, index=1))
    assert first.frame_class == FrameClass.OK and first.lost == 0
    assert first.values == {
        "SensorStatus": 0,
        "SampleIndex": 1,
        "SprungAccel": 0.5,
        "UnsprungAccel": -1.25,
    }

    ok = _susp(enc, index=2)
    assert checker.check(ok).frame_class == FrameClass.OK
    # repeated: same counter again, dropped
    repeated = checker.check(ok)
    assert repeated.frame_class == FrameClass.REPEATED and not repeated.accepted

    # crc_error: one bit flipped
    bad = _susp(enc, index=3)
    bad.data[4] ^= 0x10
    assert checker.check(bad).frame_class == FrameClass.CRC_ERROR

    # The slot the corrupted frame filled is not a lost frame.
    after = checker.check(_susp(enc, index=4))
    assert after.frame_class == FrameClass.OK and after.lost == 0

    # counter_jump: three frames never arrive; the next one is accepted
    for _ in range(3):
        _susp(enc)
    jump = checker.check(_susp(enc, index=8))
    assert jump.frame_class == FrameClass.COUNTER_JUMP and jump.lost == 3
    assert jump.accepted and jump.values["SampleIndex"] == 8

    # wrong_dlc
    short = _frame(fl, bytes(_susp(enc).data[:6]))
    assert checker.check(short).frame_class == FrameClass.WRONG_DLC

    # unknown_id: a foreign ID, and an ICD ID as an extended / remote / FD frame
    assert checker.check(_frame(0x123, bytes(8))).frame_class == FrameClass.UNKNOWN_ID
    ext = _susp(enc)
    ext.is_extended_id = True
    assert checker.check(ext).frame_class == FrameClass.UNKNOWN_ID
    rtr = can.Message(arbitration_id=fl, is_extended_id=False, is_remote_frame=True, dlc=8)
    assert checker.check(rtr).frame_class == FrameClass.UNKNOWN_ID
    fd = _susp(enc)
    fd.is_fd = True
    assert checker.check(fd).frame_class == FrameClass.UNKNOWN_ID

    # out_of_range: SensorStatus 7 is not in its value table (valid CRC and counter)
    data = bytearray(_susp(enc).data)
    data[1] = (7 << 4) | (data[1] & 0x0F)
    oor = checker.check(_frame(fl, _with_crc(fl, data)))
    assert oor.frame_class == FrameClass.OUT_OF_RANGE
    # ... it is a genuine frame of the sequence, so the gap before it is measured: three
    # counters were used since the jump frame (short, ext, fd); the short frame arrived
    # (wrong_dlc, it filled its slot), the extended and FD frames are not this ID's.
    assert oor.lost == 2

    # out_of_range: Counter 15 is never sent
    data = bytearray(_susp(enc).data)
    data[1] = (data[1] & 0xF0) | 15
    assert checker.check(_frame(fl, _with_crc(fl, data))).frame_class == FrameClass.OUT_OF_RANGE

    # status_not_ok: a SATURATED sample never reaches the estimator
    sat = checker.check(_susp(enc, status=SensorStatus.SATURATED))
    assert sat.frame_class == FrameClass.STATUS_NOT_OK
    assert sat.status == SensorStatus.SATURATED and sat.values is None

    stats = checker.stats(fl)
    assert stats.as_dict() == {
        "ok": 3,
        "counter_jump": 1,
        "crc_error": 1,
        "repeated": 1,
        "wrong_dlc": 1,
        "unknown_id": 0,
        "out_of_range": 2,
        "status_not_ok": 1,
        "lost": 5,
    }
    # The Counter=15 frame filled a slot too: the saturated frame followed it directly.
    total = checker.stats()
    assert total[FrameClass.UNKNOWN_ID] == 4
    assert total.received == stats.received + 4
    assert total.lost == stats.lost
    assert stats.accepted == 4 and stats.rejected == stats.received - 4
    assert checker.stats("SuspAccel_FL") is stats


def test_counter_wrap_14_to_0_is_in_sequence():
    enc = Encoder()
    checker = FrameChecker()
    enc.set_counter("SuspAccel_RR", 13)
    results = [checker.check(_susp(enc, corner="RR", index=i)) for i in range(4)]
    assert [r.frame_class for r in results] == [FrameClass.OK] * 4
    assert [r.lost for r in results] == [0, 0, 0, 0]
    assert checker.stats("SuspAccel_RR").lost == 0


@pytest.mark.parametrize("start", range(15))
def test_the_first_frame_is_accepted_whatever_its_counter(start):
    enc = Encoder()
    enc.set_counter("SuspAccel_FR", start)
    result = FrameChecker().check(_susp(enc, corner="FR"))
    assert result.frame_class == FrameClass.OK and result.lost == 0


def test_reset_makes_the_next_frame_a_first_frame():
    enc = Encoder()
    checker = FrameChecker()
    checker.check(_susp(enc))
    for _ in range(5):
        _susp(enc)
    checker.reset(0x110)
    result = checker.check(_susp(enc))
    assert result.frame_class == FrameClass.OK and result.lost == 0
    assert checker.stats(0x110)[FrameClass.OK] == 2  # counts are kept
    checker.reset()


def test_a_receiver_restricted_to_some_ids_treats_others_as_unknown():
    checker = FrameChecker(ids=["SuspAccel_FL", 0x0F0])
    assert checker.frame_ids == (0x110, 0x0F0)
    enc = Encoder()
    assert checker.check(_susp(enc, corner="FR")).frame_class == FrameClass.UNKNOWN_ID
    with pytest.raises(WireError, match="frame ID 0x111 is not accepted by this checker"):
        checker.stats(0x111)
    with pytest.raises(WireError, match='message "Nope" is not in ICD v1'):
        FrameChecker(ids=["Nope"])
    with pytest.raises(WireError, match="frame ID 0x123 is not in ICD v1"):
        FrameChecker(ids=[0x123])


def test_command_frames_with_an_unknown_command_or_no_corner_are_out_of_range():
    enc = Encoder()
    checker = FrameChecker(ids=["EstimatorCmd"])
    good = enc.encode("EstimatorCmd", {"Command": Command.HOLD, "CornerMask": 0b0011})
    assert checker.check(good).values == {
        "Command": 2, "CornerMask": 3, "Reserved": 0, "FreshnessTrunc": 0, "Mac": 0
    }
    # Reserved bits 20-23 set (ICD v1.2: they must be 0) are out of range too (issue 11).
    for command, mask in ((0, 1), (4, 1), (15, 1), (1, 0), (1, 0x11), (1, 0x81)):
        data = bytearray(enc.encode("EstimatorCmd", {"Command": 1, "CornerMask": 1}).data)
        data[1] = (command << 4) | (data[1] & 0x0F)
        data[2] = mask
        result = checker.check(_frame(0x0F0, _with_crc(0x0F0, data)))
        assert result.frame_class == FrameClass.OUT_OF_RANGE, (command, mask)
    assert checker.stats("EstimatorCmd").rejected == 6


def test_injected_faults_are_each_counted_exactly():
    """~1 % dropped, 0.5 % corrupted, 0.5 % duplicated over 4 corners: the checker
    counts each exactly (the diag contract of the daemon). Faults are not put on the
    first or last frame of an ID, where no receiver could see a drop."""
    rng = np.random.default_rng(2641)
    enc = Encoder()
    checker = FrameChecker()
    n_samples = 2500
    dropped = corrupted = duplicated = delivered = 0
    for k in range(n_samples):
        for corner in CORNERS:
            frame = _susp(
                enc,
                corner=corner,
                index=k % 65536,
                sprung=float(rng.normal(0, 3)),
                unsprung=float(rng.normal(0, 9)),
            )
            u = rng.random() if 0 < k < n_samples - 1 else 1.0
            if u < 0.01:
                dropped += 1
                continue
            if u < 0.015:
                frame.data[int(rng.integers(2, 8))] ^= 1 << int(rng.integers(0, 8))
                corrupted += 1
                checker.check(frame)
                continue
            checker.check(frame)
            delivered += 1
            if u < 0.02:
                duplicated += 1
                checker.check(frame)
    total = checker.stats()
    assert dropped > 50 and corrupted > 25 and duplicated > 25  # the run did inject
    assert total.lost == dropped
    assert total[FrameClass.CRC_ERROR] == corrupted
    assert total[FrameClass.REPEATED] == duplicated
    assert total.accepted == delivered
    assert total.received == delivered + corrupted + duplicated


# ---------------------------------------------------------------- never raises


@st.composite
def any_frame(draw):
    known = list(MESSAGE_IDS.values())
    frame_id = draw(st.one_of(st.sampled_from(known), st.integers(0, 0x1FFFFFFF)))
    data = bytearray(draw(st.binary(min_size=0, max_size=64)))
    if data and draw(st.booleans()):
        data[0] = e2e_crc(frame_id & 0xFFFF, data)  # reach the checks behind the CRC
    return can.Message(
        arbitration_id=frame_id,
        data=data,
        dlc=draw(st.integers(0, 64)),
        is_extended_id=draw(st.booleans()),
        is_remote_frame=draw(st.booleans()),
        is_error_frame=draw(st.booleans()),
        is_fd=draw(st.booleans()),
    )


@settings(max_examples=500, deadline=None, derandomize=True)
@given(frames=st.lists(any_frame(), min_size=1, max_size=30))
def test_the_checker_never_raises_and_counts_every_frame(frames):
    checker = FrameChecker()
    for frame in frames:
        result = checker.check(frame)
        assert isinstance(result.frame_class, FrameClass)
        assert result.accepted == (result.frame_class in ACCEPTED_CLASSES)
    assert checker.stats().received == len(frames)


# ---------------------------------------------------------------- encoder errors


def test_out_of_range_names_signal_value_bounds_and_message():
    enc = Encoder()
    with pytest.raises(
        WireError,
        match=r'signal "SprungAccel" value 170\.2 outside \[-163\.84, 163\.835\] '
        r'in message "SuspAccel_FL"',
    ):
        _susp(enc, sprung=170.2)
    with pytest.raises(WireError, match=r'signal "SprungMass" value -1 outside \[0\.0, 6500\.0\]'):
        enc.encode("MassEst_FL", {"EstStatus": 0, "SprungMass": -1, "Damping": 1, "MassStd": 1})
    with pytest.raises(WireError, match=r"value nan outside"):
        _susp(enc, unsprung=float("nan"))
    assert enc.next_counter("SuspAccel_FL") == 0  # a failed encode does not use a counter


@pytest.mark.parametrize(
    ("values", "match"),
    [
        (
            {"Command": 7, "CornerMask": 1},
            r'signal "Command" value 7 is not one of RESET=1, HOLD=2, RESUME=3 in message "Esti',
        ),
        ({"Command": "STOP", "CornerMask": 1}, r'signal "Command" value "STOP" is not one of'),
        ({"Command": 1.5, "CornerMask": 1}, r'signal "Command" value 1\.5 is not one of'),
        ({"Command": 1, "CornerMask": 0}, r'signal "CornerMask" value 0 outside \[1\.0, 15\.0\]'),
        ({"Command": 1}, r'cannot encode message "EstimatorCmd": .*CornerMask'),
        (
            {"Command": 1, "CornerMask": 1, "Bogus": 2},
            r'signal "Bogus" is not in message "EstimatorCmd"',
        ),
        (
            {"Command": 1, "CornerMask": 1, "Counter": 2},
            r'signal "Counter" of message "EstimatorCmd" is set by the encoder',
        ),
        (
            {"Command": 1, "CornerMask": None},
            r'signal "CornerMask" of message "EstimatorCmd" has no "not available" value',
        ),
        ({"Command": 1, "CornerMask": "3"}, r'signal "CornerMask" value \'3\' is not a number'),
    ],
)
def test_encoder_errors(values, match):
    with pytest.raises(WireError, match=match):
        Encoder().encode("EstimatorCmd", values)


def test_encoder_accepts_enum_names():
    frame = Encoder().encode("EstimatorCmd", {"Command": "RESUME", "CornerMask": 15})
    assert FrameChecker().check(frame).values == {
        "Command": 3, "CornerMask": 15, "Reserved": 0, "FreshnessTrunc": 0, "Mac": 0
    }


def test_unknown_message_and_bad_counter():
    enc = Encoder()
    with pytest.raises(WireError, match=r'message "Nope" is not in ICD v1 \(known: EstimatorCmd'):
        enc.encode("Nope", {})
    with pytest.raises(WireError, match=r'counter 15 outside \[0, 14\] for message "VehicleMass"'):
        enc.set_counter("VehicleMass", 15)


def test_decode_reference_errors():
    with pytest.raises(WireError, match="cannot decode frame 0x123"):
        decode_reference(0x123, bytes(8))
    with pytest.raises(WireError, match="cannot decode frame 0x110"):
        decode_reference(0x110, bytes(3))


def test_frame_class_labels():
    assert [c.label for c in FrameClass] == [
        "ok",
        "counter_jump",
        "crc_error",
        "repeated",
        "wrong_dlc",
        "unknown_id",
        "out_of_range",
        "status_not_ok",
    ]
    assert str(FrameClass.CRC_ERROR) == "crc_error"


# ---------------------------------------------------------------- diagnostics


def test_diag_frames_carry_every_counter_modulo_2_24():
    checker = FrameChecker()
    enc = Encoder()
    checker.check(_susp(enc))
    bad = _susp(enc)
    bad.data[3] ^= 1
    checker.check(bad)
    for _ in range(2):
        _susp(enc)
    checker.check(_susp(enc))
    counters = diag_counters(checker.stats(), timeouts=3, rejected_cmds=2, overruns=(1 << 24) + 5)
    assert counters["RxFrames"] == 3 and counters["CrcErrors"] == 1 and counters["LostFrames"] == 2
    frames = Encoder().encode_diag(counters, timestamp=4.0)
    assert [f.data[1] >> 4 for f in frames] == [0, 1, 2, 3, 4, 5, 6, 7]  # page 7: ICD v1.4
    merged = {}
    gateway = FrameChecker(ids=["EstimatorDiag"])
    for frame in frames:
        result = gateway.check(frame)
        assert result.frame_class == FrameClass.OK
        merged.update(result.values)
    del merged["DiagPage"]
    assert merged == {**counters, "Overruns": 5}


def test_diag_counter_errors():
    full = dict.fromkeys(DIAG_COUNTERS, 0)
    with pytest.raises(WireError, match=r"missing counters \['Timeouts'\], unknown \[\]"):
        Encoder().encode_diag({k: v for k, v in full.items() if k != "Timeouts"})
    with pytest.raises(WireError, match=r"unknown \['Bogus'\]"):
        Encoder().encode_diag({**full, "Bogus": 1})
    with pytest.raises(WireError, match=r'counter "Overruns" value -1 is negative'):
        Encoder().encode_diag({**full, "Overruns": -1})


def test_corner_order_of_the_frame_ids():
    assert [SUSP_ACCEL_IDS.index(0x110 + i) for i in range(4)] == [0, 1, 2, 3]
    assert [MASS_EST_IDS.index(0x300 + i) for i in range(4)] == [0, 1, 2, 3]
