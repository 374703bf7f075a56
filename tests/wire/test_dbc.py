"""The DBC against ICD v1: every message and signal, strict loading, canmatrix cross-check."""

from __future__ import annotations

from pathlib import Path

import canmatrix.formats
import cantools
import pytest

from can_mass.errors import WireError
from can_mass.wire import dbc
from can_mass.wire.dbc import (
    CORNERS,
    DIAG_PAGES,
    Command,
    EstStatus,
    SensorStatus,
    corner_mask,
    load_database,
)

REPO_DBC = Path(__file__).resolve().parents[2] / "dbc" / "can_mass.dbc"

# (name, start, length, signed, scale, offset, min, max, unit) per ICD v1 and docs/icd.md.
E2E = [("CRC", 0, 8, False, 1, 0, 0, 255, None), ("Counter", 8, 4, False, 1, 0, 0, 14, None)]
SUSP = [
    *E2E,
    ("SensorStatus", 12, 4, False, 1, 0, 0, 15, None),
    ("SampleIndex", 16, 16, False, 1, 0, 0, 65535, None),
    ("SprungAccel", 32, 16, True, 0.005, 0, -163.84, 163.835, "m/s^2"),
    ("UnsprungAccel", 48, 16, True, 0.005, 0, -163.84, 163.835, "m/s^2"),
]
MASS = [
    *E2E,
    ("EstStatus", 12, 4, False, 1, 0, 0, 5, None),
    ("SprungMass", 16, 16, False, 0.1, 0, 0, 6500, "kg"),  # ICD v1.3: a 12 t truck's corner
    ("Damping", 32, 16, False, 1, 0, 0, 65534, "N*s/m"),
    ("MassStd", 48, 16, False, 0.1, 0, 0, 6553.4, "kg"),
]
VEHICLE = [
    *E2E,
    ("EstStatus", 12, 4, False, 1, 0, 0, 5, None),
    ("TotalMass", 16, 16, False, 0.5, 0, 0, 16000, "kg"),  # ICD v1.2
    ("TotalMassStd", 32, 16, False, 0.1, 0, 0, 6553.4, "kg"),
    ("CornerMask", 48, 4, False, 1, 0, 0, 15, None),
]
DIAG = [*E2E, ("DiagPage", 12, 4, False, 1, 0, 0, 7, None)] + [  # page 7: ICD v1.4
    (name, 16 if i == 0 else 40, 24, False, 1, 0, 0, 16777215, None)
    for page in DIAG_PAGES
    for i, name in enumerate(page)
]
DAMPER = [
    *E2E,
    ("Corner", 12, 4, False, 1, 0, 0, 3, None),
    ("DampingExt", 16, 16, False, 1, 0, 0, 65534, "N*s/m"),
    ("DampingCmp", 32, 16, False, 1, 0, 0, 65534, "N*s/m"),
    ("SensorNoise", 48, 16, False, 0.001, 0, 0, 65.534, "m/s^2"),
]
# ICD v1.3: the vehicle estimator's centre of gravity, axle loads and inertias.
CG = [
    *E2E,
    ("EstStatus", 12, 4, False, 1, 0, 0, 5, None),
    ("CgFromFront", 16, 14, False, 0.001, 0, 0, 12, "m"),
    ("CgLateral", 30, 12, False, 0.001, -2.047, -2, 2, "m"),
    ("CgFromFrontStd", 42, 11, False, 0.001, 0, 0, 2.046, "m"),
    ("CgLateralStd", 53, 11, False, 0.001, 0, 0, 2.046, "m"),
]
AXLES = [
    *E2E,
    ("EstStatus", 12, 4, False, 1, 0, 0, 5, None),
    ("FrontAxleLoad", 16, 14, False, 1, 0, 0, 16000, "kg"),
    ("RearAxleLoad", 30, 14, False, 1, 0, 0, 16000, "kg"),
    ("FrontAxleLoadStd", 44, 10, False, 1, 0, 0, 1022, "kg"),
    ("RearAxleLoadStd", 54, 10, False, 1, 0, 0, 1022, "kg"),
]
INERTIA = [
    *E2E,
    ("EstStatus", 12, 4, False, 1, 0, 0, 5, None),
    ("PitchInertia", 16, 16, False, 2, 0, 0, 120000, "kg*m^2"),
    ("RollInertia", 32, 16, False, 2, 0, 0, 120000, "kg*m^2"),
]
CMD = [
    *E2E,
    ("Command", 12, 4, False, 1, 0, 1, 3, None),
    ("CornerMask", 16, 4, False, 1, 0, 1, 15, None),
    ("Reserved", 20, 4, False, 1, 0, 0, 15, None),  # ICD v1.2: value table 0 only
    ("FreshnessTrunc", 24, 8, False, 1, 0, 0, 255, None),
    ("Mac", 32, 32, False, 1, 0, 0, 4294967295, None),
]
ACK = [  # ICD v1.3
    *E2E,
    ("Result", 12, 4, False, 1, 0, 0, 5, None),
    ("CmdCounter", 16, 4, False, 1, 0, 0, 14, None),
    ("CmdCommand", 20, 4, False, 1, 0, 1, 3, None),
    ("CmdFreshnessTrunc", 24, 8, False, 1, 0, 0, 255, None),
    ("LastFreshness", 32, 32, False, 1, 0, 0, 4294967295, None),
]
AUTH = [  # ICD v1.3
    *E2E,
    ("Reserved", 12, 4, False, 1, 0, 0, 15, None),
    ("FreshnessTrunc", 16, 16, False, 1, 0, 0, 65535, None),
    ("Mac", 32, 32, False, 1, 0, 0, 4294967295, None),
]
# (name, frame id, cycle ms, sender, signals)
ICD = (
    [(f"SuspAccel_{c}", 0x110 + i, 5, f"SUSP_{c}", SUSP) for i, c in enumerate(CORNERS)]
    + [(f"MassEst_{c}", 0x300 + i, 100, "MASS_EST", MASS) for i, c in enumerate(CORNERS)]
    + [
        ("DamperEst", 0x304, 1000, "MASS_EST", DAMPER),
        ("VehicleMass", 0x310, 100, "MASS_EST", VEHICLE),
        ("VehicleCg", 0x311, 100, "MASS_EST", CG),
        ("AxleLoad", 0x312, 100, "MASS_EST", AXLES),
        ("VehicleInertia", 0x313, 1000, "MASS_EST", INERTIA),
        ("EstimatorDiag", 0x320, 1000, "MASS_EST", DIAG),
        ("EstimatorCmd", 0x0F0, 0, "GATEWAY", CMD),
        ("EstimatorCmdAck", 0x0F1, 0, "MASS_EST", ACK),
        ("EstimateAuth", 0x31F, 100, "MASS_EST", AUTH),
    ]
)
NA_SIGNALS = {
    **{f"MassEst_{c}": {"SprungMass", "Damping", "MassStd"} for c in CORNERS},
    "VehicleMass": {"TotalMass", "TotalMassStd"},
    "DamperEst": {"DampingExt", "DampingCmp", "SensorNoise"},
    "VehicleCg": {"CgFromFront", "CgLateral", "CgFromFrontStd", "CgLateralStd"},
    "AxleLoad": {"FrontAxleLoad", "RearAxleLoad", "FrontAxleLoadStd", "RearAxleLoadStd"},
    "VehicleInertia": {"PitchInertia", "RollInertia"},
}


def test_the_package_dbc_is_the_repository_dbc_and_loads_strictly():
    assert dbc.DBC_PATH.resolve() == REPO_DBC.resolve()
    db = cantools.database.load_file(str(REPO_DBC), strict=True)
    assert load_database() is load_database()  # cached
    assert {m.name for m in db.messages} == {row[0] for row in ICD}
    assert {m.name: m.frame_id for m in db.messages} == dbc.MESSAGE_IDS


def test_nodes_and_bus_attributes():
    db = load_database()
    assert [n.name for n in db.nodes] == [
        "SUSP_FL",
        "SUSP_FR",
        "SUSP_RL",
        "SUSP_RR",
        "MASS_EST",
        "GATEWAY",
    ]
    assert all(n.comment for n in db.nodes)
    assert db.dbc.attributes["Baudrate"].value == 500000
    assert db.dbc.attributes["BusType"].value == "CAN"


@pytest.mark.parametrize(("name", "frame_id", "cycle", "sender", "signals"), ICD)
def test_every_message_and_signal_as_the_icd_states(name, frame_id, cycle, sender, signals):
    msg = load_database().get_message_by_name(name)
    assert msg.frame_id == frame_id
    assert not msg.is_extended_frame
    assert msg.length == 8
    assert msg.senders == [sender]
    assert msg.dbc.attributes["GenMsgCycleTime"].value == cycle
    assert msg.dbc.attributes["GenMsgSendType"].value == (1 if cycle == 0 else 0)  # Event / Cyclic
    assert msg.comment
    assert sorted(s.name for s in msg.signals) == sorted(s[0] for s in signals)
    for sname, start, length, signed, scale, offset, lo, hi, unit in signals:
        sig = msg.get_signal_by_name(sname)
        got = (
            sig.start,
            sig.length,
            sig.is_signed,
            sig.scale,
            sig.offset,
            sig.minimum,
            sig.maximum,
            sig.unit,
            sig.byte_order,
        )
        assert got == (start, length, signed, scale, offset, lo, hi, unit, "little_endian"), sname
        assert sig.comment, f"{name}.{sname} has no comment"
    for sname in NA_SIGNALS.get(name, ()):
        sig = msg.get_signal_by_name(sname)
        all_ones = (1 << sig.length) - 1  # ICD v1.3: all ones of any width, 0xFFFF of 16 bits
        assert sig.choices == {all_ones: "NOT_AVAILABLE"}
        assert f"0x{all_ones:X}" in sig.comment and "not available" in sig.comment


def test_diag_is_multiplexed_by_page():
    msg = load_database().get_message_by_name("EstimatorDiag")
    assert msg.get_signal_by_name("DiagPage").is_multiplexer
    for page, names in enumerate(DIAG_PAGES):
        for sname in names:
            assert msg.get_signal_by_name(sname).multiplexer_ids == [page]


@pytest.mark.parametrize(
    ("enum_cls", "table", "signal_owner"),
    [
        (SensorStatus, "SensorStatus", "SuspAccel_FL"),
        (EstStatus, "EstStatus", "MassEst_RR"),
        (Command, "Command", "EstimatorCmd"),
    ],
)
def test_python_enums_equal_the_dbc_value_tables(enum_cls, table, signal_owner):
    db = load_database()
    expected = {m.value: m.name for m in enum_cls}
    assert dict(db.dbc.value_tables[table]) == expected
    signal = "Command" if table == "Command" else table
    choices = db.get_message_by_name(signal_owner).get_signal_by_name(signal).choices
    assert {int(k): str(v) for k, v in choices.items()} == expected


def test_vehicle_mass_status_uses_the_est_status_table():
    choices = load_database().get_message_by_name("VehicleMass").get_signal_by_name("EstStatus")
    assert {int(k): str(v) for k, v in choices.choices.items()} == {
        m.value: m.name for m in EstStatus
    }


def test_canmatrix_reads_the_same_layout():
    matrix = canmatrix.formats.loadp(str(REPO_DBC))[""]
    assert {f.name for f in matrix.frames} == {row[0] for row in ICD}
    for name, frame_id, cycle, _sender, signals in ICD:
        frame = matrix.frame_by_name(name)
        assert frame.arbitration_id.id == frame_id
        assert not frame.arbitration_id.extended
        assert frame.size == 8
        assert frame.cycle_time == cycle
        assert sorted(s.name for s in frame.signals) == sorted(s[0] for s in signals)
        for sname, start, length, signed, scale, offset, lo, hi, unit in signals:
            sig = frame.signal_by_name(sname)
            got = (
                sig.start_bit,
                sig.size,
                sig.is_signed,
                float(sig.factor),
                float(sig.offset),
                float(sig.min),
                float(sig.max),
                sig.unit or None,
                sig.is_little_endian,
            )
            assert got == (start, length, signed, scale, offset, lo, hi, unit, True), sname
    diag = matrix.frame_by_name("EstimatorDiag")
    assert diag.signal_by_name("DiagPage").is_multiplexer
    assert diag.signal_by_name("Timeouts").mux_val == 1


def test_missing_dbc_is_a_wire_error(tmp_path):
    with pytest.raises(WireError, match=r"DBC file .*nope\.dbc not found"):
        load_database(str(tmp_path / "nope.dbc"))


def test_a_dbc_with_overlapping_signals_does_not_load_strictly(tmp_path):
    text = REPO_DBC.read_text().replace(
        " SG_ SampleIndex : 16|16@1+", " SG_ SampleIndex : 12|16@1+", 1
    )
    bad = tmp_path / "bad.dbc"
    bad.write_text(text)
    with pytest.raises(WireError, match=r"bad\.dbc does not load strictly"):
        load_database(str(bad))


def test_message_and_signal_lookups():
    assert dbc.message("VehicleMass").frame_id == 0x310
    assert dbc.signal_range("SuspAccel_FL", "SprungAccel") == (-163.84, 163.835)
    with pytest.raises(WireError, match='message "Nope" is not in ICD v1'):
        dbc.message("Nope")
    with pytest.raises(WireError, match='signal "Nope" is not in message "MassEst_FL"'):
        dbc.signal_range("MassEst_FL", "Nope")


def test_cycle_times_in_seconds():
    assert dbc.cycle_time_s("SuspAccel_RL") == 0.005
    assert dbc.cycle_time_s("MassEst_FL") == 0.1
    assert dbc.cycle_time_s("EstimatorDiag") == 1.0
    assert dbc.cycle_time_s("EstimatorCmd") is None


def test_corner_masks():
    assert corner_mask("FL") == 1
    assert corner_mask(("FR", "RR")) == 0b1010
    assert corner_mask(["FL", "RL"]) == 0b0101
    assert corner_mask(list(CORNERS)) == 0b1111
    with pytest.raises(WireError, match='corner "XX" is not one of FL, FR, RL, RR'):
        corner_mask("XX")
