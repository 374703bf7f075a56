"""A vehicle's own frames (issue 22): the example truck's DBC, encoded and checked; every
fault the DBC declares is counted in its class, never raised."""

from pathlib import Path

import can
import pytest

from can_mass import ConfigError, VehicleProfile
from can_mass.wire.codec import FrameClass
from can_mass.wire.e2e import crc8_sae_j1850
from can_mass.wire.vehicle_signals import VehicleFrameEncoder, VehicleSignalChecker

EXAMPLE = Path(__file__).parents[2] / "can_mass" / "vehicles" / "examples" / "truck.toml"
BODY = (0.5, -1.0, 2.0, -3.0)
AXLE = (4.0, -5.0, 6.5, -7.25)


@pytest.fixture
def inputs():
    profile = VehicleProfile.from_toml(EXAMPLE)
    assert profile.inputs is not None
    return profile.inputs


def _frames(inputs, samples):
    """``samples`` x (one frame per corner) at 200 Hz, timestamped by sample time."""
    encoder = VehicleFrameEncoder(inputs, 0.005)
    out = []
    for k in range(samples):
        out += encoder.frames(k, BODY, AXLE, k * 0.005)
    return out


def test_frames_of_the_truck_decode_back_to_the_accelerations_within_the_dbc_resolution(inputs):
    frames = _frames(inputs, 3)
    assert len(frames) == 12  # 200 Hz: every 5 ms sample, four messages
    assert {f.arbitration_id for f in frames} == {0x18FF5A10, 0x18FF5A11, 0x18FF5A12, 0x18FF5A13}
    assert all(f.is_extended_id and len(f.data) == 8 for f in frames)
    checker = VehicleSignalChecker(inputs)
    values = {}
    for frame in frames:
        reading = checker.check(frame)
        assert reading is not None and reading.frame_class == FrameClass.OK
        for corner, kind, accel in reading.values:
            values[corner, kind] = accel
    for c in range(4):
        assert values[c, 0] == pytest.approx(BODY[c], abs=0.0005 * 9.81)
        assert values[c, 1] == pytest.approx(AXLE[c], abs=0.001 * 9.81)
    assert checker.total.accepted == 12 and checker.total.rejected == 0


def test_the_checksum_is_the_crc8_of_the_other_bytes_big_endian_values(inputs):
    frame = _frames(inputs, 1)[0]
    data = bytes(frame.data)
    assert data[7] == crc8_sae_j1850(data[:7])
    assert int.from_bytes(data[0:2], "big", signed=True) == round(BODY[0] / 9.80665 / 0.0005)


def _bad(frame, data=None, **kw):
    return can.Message(
        timestamp=frame.timestamp,
        arbitration_id=kw.get("arbitration_id", frame.arbitration_id),
        is_extended_id=kw.get("is_extended_id", True),
        data=frame.data if data is None else data,
        channel=kw.get("channel", frame.channel),
        is_remote_frame=kw.get("is_remote_frame", False),
    )


def test_each_fault_is_counted_in_its_class_and_nothing_is_raised(inputs):
    fl = [f for f in _frames(inputs, 8) if f.arbitration_id == 0x18FF5A10]
    checker = VehicleSignalChecker(inputs)
    assert checker.check(fl[0]).frame_class == FrameClass.OK
    assert checker.check(fl[0]).frame_class == FrameClass.REPEATED  # the same counter again
    corrupt = bytearray(fl[1].data)
    corrupt[2] ^= 0x40
    assert checker.check(_bad(fl[1], bytes(corrupt))).frame_class == FrameClass.CRC_ERROR
    assert checker.check(_bad(fl[2], bytes(fl[2].data)[:6])).frame_class == FrameClass.WRONG_DLC
    # Frames 1 and 2 were rejected before their counter was read, 3 and 4 never came.
    reading = checker.check(fl[5])
    assert reading.frame_class == FrameClass.COUNTER_JUMP and reading.lost == 2
    # A body acceleration of 16.38 g: in the signal's 16 bits, beyond the DBC's [-16, 16].
    high = bytearray(fl[6].data)
    high[0:2] = (0x7FFF).to_bytes(2, "big")
    high[7] = crc8_sae_j1850(bytes(high[:7]))
    assert checker.check(_bad(fl[6], bytes(high))).frame_class == FrameClass.OUT_OF_RANGE
    assert checker.check(fl[7]).frame_class == FrameClass.OK
    stats = checker.total
    assert (
        stats[FrameClass.REPEATED],
        stats[FrameClass.CRC_ERROR],
        stats[FrameClass.WRONG_DLC],
    ) == (
        1,
        1,
        1,
    )
    assert stats[FrameClass.OUT_OF_RANGE] == 1 and stats.lost == 2 and stats.received == 7


def test_other_ids_channels_remote_frames_and_standard_ids_are_not_taken(inputs):
    frame = _frames(inputs, 1)[0]
    checker = VehicleSignalChecker(inputs)
    assert checker.check(_bad(frame, arbitration_id=0x18FF5A20)) is None
    assert checker.check(_bad(frame, is_extended_id=False, arbitration_id=0x110)) is None
    assert checker.check(_bad(frame, is_remote_frame=True)) is None
    assert checker.total.received == 0
    profile = VehicleProfile.from_toml(EXAMPLE)
    tables = profile.to_dict()
    for corner in tables["inputs"].values():
        for sig in corner.values():
            sig["channel"] = "can1"
    on_can1 = VehicleProfile.from_dict(tables, base=EXAMPLE.parent).inputs
    checker = VehicleSignalChecker(on_can1)
    assert checker.check(_bad(frame, channel="can0")) is None
    assert checker.check(_bad(frame, channel="can1")).frame_class == FrameClass.OK


def test_a_silent_message_starts_a_new_counter_sequence(inputs):
    fl = [f for f in _frames(inputs, 3) if f.arbitration_id == 0x18FF5A10]
    checker = VehicleSignalChecker(inputs)
    checker.check(fl[0])
    late = _bad(fl[2])
    late.timestamp = fl[0].timestamp + 16 * 0.005  # 16 cycles: the 4-bit counter came round
    assert checker.check(late).frame_class == FrameClass.OK and checker.total.lost == 0


DBC_WITHOUT_E2E = """VERSION ""
NS_ :
BS_:
BU_: S
BO_ 256 Acc: 4 S
 SG_ Body : 0|16@1- (0.01,0) [-300|300] "m/s2" S
 SG_ Axle : 16|16@1- (0.01,0) [-300|300] "m/s2" S
"""


def _one_message_inputs(tmp_path, dbc_text, **extra):
    (tmp_path / "v.dbc").write_text(dbc_text)
    tables = VehicleProfile.named("hmmwv").to_dict()
    tables["inputs"] = {
        c: {
            "body": {"dbc": "v.dbc", "message": "Acc", "signal": "Body", **extra},
            "axle": {"dbc": "v.dbc", "message": "Acc", "signal": "Axle", **extra},
        }
        for c in ("FL", "FR", "RL", "RR")
    }
    for i, c in enumerate(("FL", "FR", "RL", "RR")):
        tables["inputs"][c]["body"]["channel"] = str(i)
        tables["inputs"][c]["axle"]["channel"] = str(i)
    return VehicleProfile.from_dict(tables, base=tmp_path).inputs


def test_a_message_without_e2e_attributes_is_checked_for_length_and_range(tmp_path):
    inputs = _one_message_inputs(tmp_path, DBC_WITHOUT_E2E)
    checker = VehicleSignalChecker(inputs)
    ok = can.Message(arbitration_id=256, is_extended_id=False, data=b"\x10\x00\xf0\xff", channel=2)
    reading = checker.check(ok)
    assert reading.frame_class == FrameClass.OK
    assert reading.values == ((2, 0, pytest.approx(0.16)), (2, 1, pytest.approx(-0.16)))
    assert checker.check(ok).frame_class == FrameClass.OK  # no counter: no repeat to see
    beyond = can.Message(
        arbitration_id=256, is_extended_id=False, data=b"\x00\x80\x00\x00", channel=0
    )
    assert checker.check(beyond).frame_class == FrameClass.OUT_OF_RANGE


def test_what_the_profile_names_must_be_in_the_dbc(tmp_path):
    with pytest.raises(ConfigError, match=r"vehicle DBC '.*nope\.dbc' does not exist"):
        VehicleSignalChecker(_one_message_inputs(tmp_path, DBC_WITHOUT_E2E, dbc="nope.dbc"))
    inputs = _one_message_inputs(tmp_path, DBC_WITHOUT_E2E.replace("Axle", "AxleZ"))
    with pytest.raises(ConfigError, match=r"FL\.axle: signal 'Axle' is not in message 'Acc'"):
        VehicleSignalChecker(inputs)
    bad_e2e = DBC_WITHOUT_E2E + (
        'BA_DEF_ BO_ "E2E_CounterSignal" STRING ;\nBA_DEF_DEF_ "E2E_CounterSignal" "";\n'
        'BA_ "E2E_CounterSignal" BO_ 256 "Cnt";\n'
    )
    with pytest.raises(ConfigError, match=r"E2E_CounterSignal 'Cnt' is not a signal of Acc"):
        VehicleSignalChecker(_one_message_inputs(tmp_path, bad_e2e))
    (tmp_path / "broken.dbc").write_text("BO_ x")
    with pytest.raises(ConfigError, match=r"broken\.dbc does not load strictly"):
        VehicleSignalChecker(_one_message_inputs(tmp_path, DBC_WITHOUT_E2E, dbc="broken.dbc"))


def test_the_encoder_needs_cycle_times_on_the_simulators_grid(tmp_path):
    dbc = DBC_WITHOUT_E2E + (
        'BA_DEF_ BO_ "GenMsgCycleTime" INT 0 10000;\nBA_DEF_DEF_ "GenMsgCycleTime" 0;\n'
        'BA_ "GenMsgCycleTime" BO_ 256 4;\n'
    )
    with pytest.raises(
        ConfigError, match=r"cycle time 4 ms is not a multiple of the simulator's 5 ms"
    ):
        VehicleFrameEncoder(_one_message_inputs(tmp_path, dbc), 0.005)
