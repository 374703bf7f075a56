"""ICD v1.3: the vehicle estimator's messages as stock cantools and can-mass's checker read them."""

from __future__ import annotations

import os
import subprocess
import sys

import cantools
import pytest

from can_mass.errors import WireError
from can_mass.wire.codec import Encoder, FrameChecker, FrameClass, FrameStats, diag_counters
from can_mass.wire.dbc import (
    AXLE_LOAD_ID,
    DBC_PATH,
    VEHICLE_CG_ID,
    VEHICLE_INERTIA_ID,
    EstStatus,
    not_available_raw,
)
from can_mass.wire.e2e import e2e_crc

CG = {
    "EstStatus": EstStatus.CONVERGED,
    "CgFromFront": 1.734,
    "CgLateral": -0.052,
    "CgFromFrontStd": 0.011,
    "CgLateralStd": None,
}
AXLES = {
    "EstStatus": EstStatus.CONVERGING,
    "FrontAxleLoad": 5150.0,
    "RearAxleLoad": 6850.0,  # a 12 t truck
    "FrontAxleLoadStd": 41.0,
    "RearAxleLoadStd": 38.0,
}
INERTIA = {"EstStatus": EstStatus.HOLD, "PitchInertia": 61234.0, "RollInertia": None}


def test_stock_cantools_decodes_the_new_messages_as_sent():
    stock = cantools.database.load_file(str(DBC_PATH), strict=True)
    enc = Encoder()
    for name, values in (("VehicleCg", CG), ("AxleLoad", AXLES), ("VehicleInertia", INERTIA)):
        frame = enc.encode(name, values)
        decoded = stock.decode_message(frame.arbitration_id, bytes(frame.data))
        for key, value in values.items():
            got = decoded[key]
            if value is None:
                assert str(got) == "NOT_AVAILABLE", (name, key, got)
            elif key == "EstStatus":
                assert str(got) == EstStatus(value).name
            else:
                assert got == pytest.approx(value, abs=1e-9), (name, key)


def test_the_checker_takes_them_with_e2e_and_not_available_of_any_width():
    enc = Encoder()
    checker = FrameChecker(ids=(VEHICLE_CG_ID, AXLE_LOAD_ID, VEHICLE_INERTIA_ID))
    cg = checker.check(enc.encode("VehicleCg", CG))
    assert cg.frame_class is FrameClass.OK
    assert cg.values is not None and cg.values["CgLateralStd"] is None
    assert cg.values["CgLateral"] == pytest.approx(-0.052)
    inertia = checker.check(enc.encode("VehicleInertia", INERTIA)).values
    assert inertia == {"EstStatus": 3, "PitchInertia": 61234, "RollInertia": None}
    # A corrupted payload byte breaks the CRC; a repeated counter is dropped.
    frame = enc.encode("AxleLoad", AXLES)
    assert checker.check(frame).frame_class is FrameClass.OK
    assert checker.check(frame).frame_class is FrameClass.REPEATED
    bad = enc.encode("AxleLoad", AXLES)
    bad.data[3] ^= 0x10
    assert checker.check(bad).frame_class is FrameClass.CRC_ERROR


def test_values_beyond_a_12_t_truck_are_refused_on_both_sides():
    enc = Encoder()
    with pytest.raises(WireError, match=r'"FrontAxleLoad" value 16500.0 outside \[0.0, 16000.0\]'):
        enc.encode("AxleLoad", {**AXLES, "FrontAxleLoad": 16500.0})
    # Raw 16001 kg on the wire (below the 14-bit not-available 16383) is out of range.
    frame = enc.encode("AxleLoad", AXLES)
    word = int.from_bytes(frame.data, "little") & ~(0x3FFF << 16) | (16001 << 16)
    data = bytearray(word.to_bytes(8, "little"))
    data[0] = e2e_crc(AXLE_LOAD_ID, data)
    got = FrameChecker(ids=(AXLE_LOAD_ID,)).check_frame(AXLE_LOAD_ID, bytes(data))
    assert got.frame_class is FrameClass.OUT_OF_RANGE


def test_not_available_is_the_all_ones_raw_value_named_so():
    assert not_available_raw(16, {0xFFFF: "NOT_AVAILABLE"}) == 0xFFFF
    assert not_available_raw(14, {0x3FFF: "NOT_AVAILABLE"}) == 0x3FFF
    assert not_available_raw(14, {0xFFFF: "NOT_AVAILABLE"}) is None
    assert not_available_raw(4, {5: "FAULT", 15: "NOT_AVAILABLE"}) is None  # an enum


def test_diag_page_6_carries_the_vehicle_estimators_counter():
    stats = FrameStats()
    # Page 6 is always sent (StuckSensor beside it); a per-corner daemon's count is 0.
    plain = Encoder().encode_diag(diag_counters(stats, timeouts=0, rejected_cmds=0, overruns=0))
    vehicle = diag_counters(stats, timeouts=0, rejected_cmds=0, overruns=0, sensor_inconsistent=3)
    frames = Encoder().encode_diag(vehicle)
    assert len(frames) == len(plain) == 8  # page 7 since ICD v1.4
    checker = FrameChecker()
    values = [checker.check(f).values for f in frames]
    assert values[6] is not None and values[6]["DiagPage"] == 6
    assert values[6]["SensorInconsistent"] == 3


def test_diag_page_7_carries_the_model_misfit_counter():
    """ICD v1.4 (issue 20): the vehicle estimator's residual-misfit test, page 7, one counter;
    a per-corner daemon sends 0, and stock cantools reads it."""
    stats = FrameStats()
    plain = Encoder().encode_diag(diag_counters(stats, timeouts=0, rejected_cmds=0, overruns=0))
    vehicle = diag_counters(stats, timeouts=0, rejected_cmds=0, overruns=0, model_misfit=2)
    frames = Encoder().encode_diag(vehicle)
    assert FrameChecker().check(plain[7]).values["ModelMisfit"] == 0
    values = FrameChecker().check(frames[7]).values
    assert values["DiagPage"] == 7 and values["ModelMisfit"] == 2
    assert frames[7].data[5:] == bytes(3)  # bits 40-63 free
    db = cantools.database.load_file(str(DBC_PATH))
    assert db.decode_message("EstimatorDiag", bytes(frames[7].data))["ModelMisfit"] == 2
    assert FrameChecker().check(plain[6]).values["SensorInconsistent"] == 0


def test_cantools_command_line_decodes_a_log_of_them(tmp_path):
    enc = Encoder()
    lines = []
    for name, values in (("VehicleCg", CG), ("AxleLoad", AXLES)):
        f = enc.encode(name, values)
        lines.append(f"(0.0) can0 {f.arbitration_id:03X}#{bytes(f.data).hex().upper()}\n")
    out = subprocess.run(
        [sys.executable, "-m", "cantools", "decode", "--single-line", str(DBC_PATH)],
        input="".join(lines),
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, "PYTHONPATH": ""},
        timeout=60,
    ).stdout
    assert "EstStatus: CONVERGED, CgFromFront: 1.734 m, CgLateral: -0.052" in out
    assert "CgLateralStd: NOT_AVAILABLE" in out
    assert "EstStatus: CONVERGING, FrontAxleLoad: 5150 kg, RearAxleLoad: 6850 kg" in out
