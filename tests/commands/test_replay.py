"""``can-mass replay``: CSV, log and summary from the command line; one-line errors."""

import csv

import can
import cantools
import pytest

from can_mass.cli import main
from can_mass.wire.dbc import DBC_PATH, MASS_EST_IDS, EstStatus
from can_mass.wire.j1939 import J1939_DBC_PATH
from tests.support import MASSES


def test_replay_cli_writes_csv_and_log_and_a_summary(drive_log, tmp_path, capsys):
    out_csv = tmp_path / "est.csv"
    out_log = tmp_path / "est.log"
    assert main(["replay", str(drive_log), "--out", str(out_csv), "--log-out", str(out_log)]) == 0
    text = capsys.readouterr().out
    assert "replayed 100000 frames" in text and "x real time" in text
    with open(out_csv, newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["time_s", "corner", "mass_kg", "damping_Nspm", "mass_std_kg", "status"]
    assert len(rows) == 1 + 4 * 1250
    assert rows[1][:2] == ["0.000", "FL"] and rows[-1][:2] == ["124.900", "RR"]
    last_rr = float(rows[-1][2])
    assert abs(last_rr / MASSES[3] - 1) < 0.10
    assert {r[5] for r in rows[1:]} <= {"INIT", "CONVERGING", "CONVERGED", "DEGRADED"}
    replayed_frames = list(can.LogReader(out_log))
    assert sum(m.arbitration_id in MASS_EST_IDS for m in replayed_frames) == 4 * 1250
    # What the daemon would have sent is logged as sent (Tx), not as received (issue 10).
    assert not any(m.is_rx for m in replayed_frames)


def test_replay_of_a_missing_or_unknown_file_is_one_error_line(tmp_path, capsys):
    assert main(["replay", str(tmp_path / "nope.log")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "nope.log" in err and err.count("\n") == 1
    bad = tmp_path / "drive.txt"
    bad.write_text("x")
    assert main(["replay", str(bad)]) == 1
    assert "drive.txt" in capsys.readouterr().err


def test_replay_of_a_missing_directory_says_it_does_not_exist(tmp_path, capsys):
    # It said "unknown suffix '(none)'": a path that is not there has no suffix to judge.
    missing = f"{tmp_path / 'nodir'}/"
    assert main(["replay", missing]) == 1
    assert capsys.readouterr().err == f"error: {missing}: no such file or directory\n"


def test_replay_with_j1939_sends_vw_and_cvw_that_cantools_decodes_as_the_corner_sums(
    drive_log, tmp_path, capsys
):
    out_log = tmp_path / "est.log"
    args = ["replay", str(drive_log), "--log-out", str(out_log), "--j1939"]
    assert main([*args, "--j1939-source-address", "0x2A", "--j1939-trailer-mass", "5000"]) == 0
    capsys.readouterr()
    db = cantools.database.load_file(J1939_DBC_PATH, frame_id_mask=0x3FFFF00)  # by PGN
    estimates = cantools.database.load_file(DBC_PATH)
    corners: dict[int, float] = {}
    checked = {"VW": 0, "CVW": 0}
    for msg in can.LogReader(out_log):
        if msg.arbitration_id in MASS_EST_IDS:
            est = estimates.decode_message(msg.arbitration_id, msg.data, decode_choices=False)
            if est["EstStatus"] in (EstStatus.CONVERGED, EstStatus.HOLD):
                corners[MASS_EST_IDS.index(msg.arbitration_id)] = est["SprungMass"]
            else:
                corners.pop(MASS_EST_IDS.index(msg.arbitration_id), None)
            continue
        if not msg.is_extended_id:
            continue
        assert msg.arbitration_id & 0xFF == 0x2A and msg.arbitration_id >> 26 == 6
        assert not msg.is_rx
        spec = db.get_message_by_frame_id(msg.arbitration_id)
        name, values = spec.name, spec.decode(msg.data, decode_choices=False)
        if name == "VW":
            assert values["AxleLocation"] in (0x0F, 0x1F)
            summed = (0, 1) if values["AxleLocation"] == 0x0F else (2, 3)
            key = "AxleWeight"
        else:
            summed, key = (0, 1, 2, 3), "PoweredVehicleWeight"
        if not all(c in corners for c in summed):  # a corner not learned yet: not available
            assert values[key] == 0xFFFF * spec.get_signal_by_name(key).scale
            continue
        # MassEst carries 0.1 kg steps, VW 0.5 kg, CVW 10 kg: the sums agree to half of
        # the receiver's resolution plus the MassEst rounding of each corner summed.
        total = sum(corners[c] for c in summed)
        if name == "VW":
            assert values["AxleWeight"] == pytest.approx(total, abs=0.35)
        else:
            assert values["PoweredVehicleWeight"] == pytest.approx(total, abs=5.2)
            assert values["GrossCombinationVehicleWeight"] == pytest.approx(total + 5000, abs=5.2)
        checked[name] += 1
    # Every 1 s of the 125 s drive, once every corner has converged.
    assert checked["VW"] >= 2 * 40 and checked["CVW"] >= 40, checked


def test_the_summary_line_says_the_wall_time_of_the_run_not_the_files_sum():
    # --jobs 2 took 64.9 s and said "in 109.6 s": the files' own times overlap.
    from can_mass.commands.replay import _report  # noqa: PLC0415
    from can_mass.services.replay import FileResult  # noqa: PLC0415

    results = [FileResult(f, frames=10, sample_time_s=100.0, wall_s=8.0) for f in "ab"]
    line = _report(results, per_file=True, wall_s=10.0).splitlines()[-1]
    assert line == (
        "replayed 20 frames of 2 files, 200.0 s of sample time in 10.0 s (20x real time), "
        "16.0 s of work over the files; 0 failed"
    )
    one = _report(results[:1], per_file=True, wall_s=8.1).splitlines()[-1]
    assert one.endswith("100.0 s of sample time in 8.1 s (12x real time); 0 failed")
