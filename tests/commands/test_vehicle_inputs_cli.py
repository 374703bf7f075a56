"""Issue 22's acceptance: ``can-mass replay truck-own-format.log --vehicle examples/truck.toml``
gives the estimates of the same drive in ICD format within 0.2 % of mass; ``--channel`` picks
one channel of a multi-channel log, in every format; ``simulate --vehicle`` writes the truck's
own messages."""

import csv
import dataclasses
import shutil
from pathlib import Path

import can
import pytest

from can_mass.cli import main
from can_mass.services.vehicle_frames import vehicle_log_frames, write_vehicle_log
from can_mass.sim import Scenario
from can_mass.vehicles import VehicleProfile

EXAMPLE = Path(__file__).parents[2] / "examples" / "truck.toml"
#: The acceptance drive: the simulator's default off-road drive, long enough (150 s) for
#: every corner to converge (Scenario defaults, seed 0), in the quarter-car world: the
#: per-corner estimator (with the hmmwv's suspension) must converge on it for the comparison
#: to mean something, and ``simulate --vehicle`` would drive the truck itself (issue 18).
SECONDS = "150"


def _summary(path):
    with open(path, newline="") as f:
        return {row["corner"]: row for row in csv.DictReader(f)}


@pytest.fixture(scope="module")
def two_formats(tmp_path_factory):
    """The same simulated drive as SuspAccel frames (ICD) and in the truck's own format."""
    folder = tmp_path_factory.mktemp("truck")
    icd, own = folder / "icd-format.log", folder / "truck-own-format.log"
    assert (
        main(["simulate", "--log", str(icd), "--duration", SECONDS, "--model", "quarter-car"]) == 0
    )
    inputs = VehicleProfile.from_toml(EXAMPLE).inputs
    drive = Scenario(model="quarter-car", duration=float(SECONDS))
    assert write_vehicle_log(own, drive, inputs) > 0
    return icd, own


def test_simulate_vehicle_writes_the_trucks_own_messages_of_a_truck_drive(tmp_path):
    log = tmp_path / "truck.log"
    assert main(["simulate", "--log", str(log), "--duration", "2", "--vehicle", str(EXAMPLE)]) == 0
    frames = list(can.LogReader(log))
    assert {f.arbitration_id for f in frames} == {0x18FF5A10, 0x18FF5A11, 0x18FF5A12, 0x18FF5A13}
    truck = VehicleProfile.from_toml(EXAMPLE)
    drive = Scenario(vehicle=truck, duration=2.0, total_mass=8000.0, cg_from_front=2.6)
    expected = list(vehicle_log_frames(drive, truck.inputs))
    assert [bytes(f.data) for f in frames] == [bytes(f.data) for f in expected]


def _hmmwv_read_as_the_truck(folder: Path) -> Path:
    """The hmmwv profile with the example truck's ``[inputs]`` (its DBC beside it)."""
    example = VehicleProfile.from_toml(EXAMPLE)
    shutil.copy(EXAMPLE.parent / "truck.dbc", folder / "truck.dbc")
    path = folder / "hmmwv-own-signals.toml"
    hmmwv = dataclasses.replace(VehicleProfile.named("hmmwv"), inputs=example.inputs)
    path.write_text(hmmwv.to_toml())
    return path


@pytest.mark.slow
def test_a_truck_log_in_its_own_format_estimates_as_the_same_drive_in_icd_format(
    two_formats, tmp_path, capsys
):
    icd, own = two_formats
    frames = list(can.LogReader(own))
    assert {f.arbitration_id for f in frames} == {0x18FF5A10, 0x18FF5A11, 0x18FF5A12, 0x18FF5A13}
    assert all(f.is_extended_id for f in frames)
    ours, theirs = tmp_path / "icd.csv", tmp_path / "own.csv"
    # The drive is the hmmwv's four quarter cars: both formats through the same estimator,
    # the per-corner one on the hmmwv, read once from SuspAccel and once through [inputs].
    profile = _hmmwv_read_as_the_truck(tmp_path)
    assert main(["replay", str(icd), "--model", "corner", "--summary", str(ours)]) == 0
    args = ["replay", str(own), "--vehicle", str(profile), "--model", "corner"]
    assert main([*args, "--summary", str(theirs)]) == 0
    out = capsys.readouterr().out
    assert "crc_error" not in out and "input_gaps" not in out  # nothing bad, nothing dropped
    icd_rows, own_rows = _summary(ours), _summary(theirs)
    for corner in ("FL", "FR", "RL", "RR"):
        a, b = icd_rows[corner], own_rows[corner]
        assert a["status"] == b["status"] == "CONVERGED"
        assert abs(float(b["mass_kg"]) / float(a["mass_kg"]) - 1) < 0.002, corner
        assert b["error"] == ""


def test_replay_channel_picks_one_channel_of_a_multi_channel_log(two_formats, tmp_path, capsys):
    """The truck's frames on channel 1 of a Vector .asc, corrupted copies on channel 0."""
    _, own = two_formats
    log = tmp_path / "two-channels.asc"
    with can.Logger(str(log)) as writer:
        for i, frame in enumerate(can.LogReader(own)):
            if i >= 8000:  # 10 s
                break
            frame.channel = 1
            writer.on_message_received(frame)
            bad = bytearray(frame.data)
            bad[7] ^= 0xFF
            writer.on_message_received(
                can.Message(
                    timestamp=frame.timestamp,
                    arbitration_id=frame.arbitration_id,
                    is_extended_id=True,
                    data=bytes(bad),
                    channel=0,
                )
            )
    channel = str(next(iter(can.LogReader(log))).channel)  # python-can's number for it
    summary = tmp_path / "s.csv"
    args = ["replay", str(log), "--vehicle", str(EXAMPLE), "--summary", str(summary)]
    assert main([*args, "--channel", "1" if channel == "1" else "0"]) == 0
    out = capsys.readouterr().out
    assert "crc_error" not in out and "other_channel 8000" in out
    assert main(args) == 0
    assert "crc_error 8000" in capsys.readouterr().out


def test_an_unknown_channel_or_a_bad_profile_is_one_error_line(two_formats, tmp_path, capsys):
    _, own = two_formats
    assert main(["replay", str(own), "--vehicle", str(EXAMPLE), "--channel", "can7"]) == 1
    assert "no usable frame" in capsys.readouterr().out
    bad = tmp_path / "bad.toml"
    bad.write_text(EXAMPLE.read_text().replace("scale = 9.80665 }", "scale = 0 }", 1))
    assert main(["replay", str(own), "--vehicle", str(bad)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "FL.body: scale 0 must be a finite number > 0" in err
