"""The J1939 weight DBC against J1939-71 / J1939DA, and the encoder, decoder and requests."""

from __future__ import annotations

from pathlib import Path

import can
import canmatrix.formats
import cantools
import pytest

from can_mass.errors import ConfigError, WireError
from can_mass.wire import j1939
from can_mass.wire.j1939 import (
    FRONT_AXLE,
    PGN_COMBINATION_VEHICLE_WEIGHT,
    PGN_VEHICLE_WEIGHT,
    REAR_AXLE,
    Indicator,
    J1939Decoder,
    J1939Encoder,
    check_source_address,
    load_j1939_database,
    pgn_of,
    request_filters,
    request_frame,
    requested_pgn,
    weight_filters,
)

REPO_DBC = Path(__file__).resolve().parents[2] / "dbc" / "j1939_weight.dbc"

# (name, PGN, SPNs by signal: (start, length, scale, max, unit, SPN)), per J1939DA (2018):
# VW bytes 1 / 2-3 / 4-5 / 6-7; CVW bytes 1-2 / 3-4.
LAYOUT = {
    "VW": (
        65258,
        {
            "AxleLocation": (0, 8, 1, 255, None, 928),
            "AxleWeight": (8, 16, 0.5, 32127.5, "kg", 582),
            "TrailerWeight": (24, 16, 2, 128510, "kg", 180),
            "CargoWeight": (40, 16, 2, 128510, "kg", 181),
        },
    ),
    "CVW": (
        65136,
        {
            "PoweredVehicleWeight": (0, 16, 10, 642550, "kg", 1585),
            "GrossCombinationVehicleWeight": (16, 16, 10, 642550, "kg", 1760),
        },
    ),
}


def test_the_package_dbc_is_the_repository_dbc_and_loads_strictly():
    assert j1939.J1939_DBC_PATH.resolve() == REPO_DBC.resolve()
    db = cantools.database.load_file(str(REPO_DBC), strict=True)
    assert {m.name for m in db.messages} == set(LAYOUT)
    assert load_j1939_database() is load_j1939_database()


@pytest.mark.parametrize("name", sorted(LAYOUT))
def test_each_message_is_a_29_bit_priority_6_j1939_group_with_its_spns(name):
    pgn, signals = LAYOUT[name]
    msg = load_j1939_database().get_message_by_name(name)
    assert msg.is_extended_frame and msg.protocol == "j1939" and msg.length == 8
    assert pgn_of(msg.frame_id) == pgn and msg.frame_id >> 26 == 6
    assert msg.frame_id & 0xFF == j1939.DEFAULT_SOURCE_ADDRESS
    assert msg.comment and "On request" in msg.comment
    assert {s.name for s in msg.signals} == set(signals)
    for sname, (start, length, scale, hi, unit, spn) in signals.items():
        sig = msg.get_signal_by_name(sname)
        got = (sig.start, sig.length, sig.scale, sig.offset, sig.minimum, sig.maximum)
        assert got == (start, length, scale, 0, 0, hi), sname
        assert (sig.unit, sig.spn, sig.byte_order, sig.is_signed) == (
            unit,
            spn,
            "little_endian",
            False,
        )
        assert sig.comment and f"SPN {spn}" in sig.comment


def test_canmatrix_reads_the_same_j1939_layout():
    matrix = canmatrix.formats.loadp(str(REPO_DBC))[""]
    for name, (pgn, signals) in LAYOUT.items():
        frame = matrix.frame_by_name(name)
        assert frame.arbitration_id.extended and frame.arbitration_id.pgn == pgn
        assert frame.arbitration_id.j1939_source == j1939.DEFAULT_SOURCE_ADDRESS
        for sname, (start, length, scale, hi, _unit, _spn) in signals.items():
            sig = frame.signal_by_name(sname)
            assert (sig.start_bit, sig.size, float(sig.factor), float(sig.max)) == (
                start,
                length,
                scale,
                hi,
            )


def test_frames_decode_with_stock_cantools_by_pgn_from_any_source_address():
    enc = J1939Encoder(source_address=0x2F)
    db = cantools.database.load_file(str(REPO_DBC), strict=True, frame_id_mask=0x3FFFF00)
    front = enc.vehicle_weight(FRONT_AXLE, 1683.4)
    cvw = enc.combination_weight(4051.0, Indicator.ERROR)
    assert front.arbitration_id == 0x18FEEA2F and front.is_extended_id and not front.is_rx
    got = db.get_message_by_frame_id(front.arbitration_id).decode(front.data)
    assert got == {
        "AxleLocation": "FRONT_AXLE",
        "AxleWeight": 1683.5,  # to the 0.5 kg resolution
        "TrailerWeight": "NOT_AVAILABLE",
        "CargoWeight": "NOT_AVAILABLE",
    }
    assert front.data[7] == 0xFF  # a byte no parameter uses
    got = db.get_message_by_frame_id(cvw.arbitration_id).decode(cvw.data)
    assert got == {"PoweredVehicleWeight": 4050, "GrossCombinationVehicleWeight": "ERROR"}
    assert bytes(cvw.data[4:]) == b"\xff" * 4


def test_the_decoder_maps_j1939_ranges_and_takes_only_its_sender():
    enc = J1939Encoder()
    dec = J1939Decoder()
    rec = dec.decode(enc.vehicle_weight(REAR_AXLE, Indicator.NOT_AVAILABLE))
    assert rec is not None and rec.name == "VW" and rec.source_address == 0xFC
    assert rec.values["AxleLocation"] == REAR_AXLE
    assert rec.values["AxleWeight"] is Indicator.NOT_AVAILABLE
    # 0xFExx is "error", 0xFFxx (not only 0xFFFF) "not available", 0xFAFF the last value.
    for raw, expected in ((0xFE17, Indicator.ERROR), (0xFF00, Indicator.NOT_AVAILABLE)):
        data = bytes([0x0F, raw & 0xFF, raw >> 8]) + b"\xff" * 5
        msg = can.Message(arbitration_id=0x18FEEAFC, is_extended_id=True, data=data)
        assert dec.decode(msg).values["AxleWeight"] is expected
    data = bytes([0x0F, 0xFF, 0xFA]) + b"\xff" * 5
    msg = can.Message(arbitration_id=0x18FEEAFC, is_extended_id=True, data=data)
    assert dec.decode(msg).values["AxleWeight"] == 32127.5
    other = J1939Encoder(source_address=0x0B).combination_weight(10.0, 10.0)
    assert dec.decode(other) is None and J1939Decoder(None).decode(other) is not None
    assert dec.decode(can.Message(arbitration_id=0x300, data=bytes(8))) is None
    short = can.Message(arbitration_id=0x18FE70FC, is_extended_id=True, data=b"\x01\x02")
    assert dec.decode(short) is None and dec.rejected == 1


def test_out_of_range_weights_and_addresses_are_errors():
    enc = J1939Encoder()
    with pytest.raises(WireError, match=r"weight 40000 kg outside \[0, 32127.5\] kg"):
        enc.vehicle_weight(FRONT_AXLE, 40000.0)
    with pytest.raises(WireError, match="axle location 0x2F"):
        enc.vehicle_weight(0x2F, 10.0)
    with pytest.raises(ConfigError, match=r"J1939 source address 254 is not in \[0, 253\]"):
        check_source_address(254)
    assert check_source_address(0) == 0


def test_requests_to_this_node_or_to_all_and_their_filters():
    to_me = request_frame(PGN_VEHICLE_WEIGHT, 0xFC, 0xF9)
    to_all = request_frame(PGN_COMBINATION_VEHICLE_WEIGHT, 0xFF, 0x00)
    to_other = request_frame(PGN_VEHICLE_WEIGHT, 0x0B, 0xF9)
    assert to_me.arbitration_id == 0x18EAFCF9 and bytes(to_me.data) == b"\xea\xfe\x00"
    assert requested_pgn(to_me, 0xFC) == PGN_VEHICLE_WEIGHT
    assert requested_pgn(to_all, 0xFC) == PGN_COMBINATION_VEHICLE_WEIGHT
    assert requested_pgn(to_other, 0xFC) is None
    bus = can.Bus(interface="virtual", channel="j1939-filters", can_filters=request_filters(0xFC))
    tx = can.Bus(interface="virtual", channel="j1939-filters")
    try:
        for msg in (to_other, to_me, J1939Encoder().combination_weight(1.0, 1.0), to_all):
            tx.send(msg)
        got = [m.arbitration_id for m in iter(lambda: bus.recv(0.2), None)]
    finally:
        bus.shutdown()
        tx.shutdown()
    assert got == [to_me.arbitration_id, to_all.arbitration_id]
    weights = weight_filters(0xFC)
    assert {f["can_id"] & 0x3FFFFFF for f in weights} == {0xFEEAFC, 0xFE70FC}
