"""``can-mass simulate``: the vehicle from a file, the world, the load, one-line errors."""

import re
import shutil
from importlib import resources

import cantools
import numpy as np
import pytest

from can_mass.cli import main
from can_mass.commands.simulate import speed_profile
from can_mass.services.simulator import log_frames
from can_mass.sim import Payload, Scenario, simulate
from can_mass.vehicles import VehicleProfile
from can_mass.wire.dbc import DBC_PATH
from can_mass.wire.logs import read_log


def _sprung(path):
    """Decoded SprungAccel per corner of a log, (T, 4)."""
    db = cantools.database.load_file(str(DBC_PATH))
    columns: dict[str, list[float]] = {}
    for msg in read_log(path):
        frame = db.get_message_by_frame_id(msg.arbitration_id)
        columns.setdefault(frame.name, []).append(frame.decode(msg.data)["SprungAccel"])
    return np.array([columns[f"SuspAccel_{c}"] for c in ("FL", "FR", "RL", "RR")]).T


def test_a_truck_described_only_by_its_file(tmp_path, capsys, monkeypatch):
    shipped = resources.files("can_mass.vehicles").joinpath("truck.toml")
    with resources.as_file(shipped) as source:
        shutil.copy(source, tmp_path / "truck.toml")
    monkeypatch.chdir(tmp_path)
    assert (
        main(["simulate", "--vehicle", "truck.toml", "--log", "drive.log", "--duration", "6"]) == 0
    )
    out = capsys.readouterr().err
    assert "Two-axle truck (example), one body (rigid): 8000 kg" in out
    assert "wrote 4800 frames (6 s of driving) to drive.log" in out
    # the frames are the full-vehicle drive of that truck at the middle of its prior
    truck = VehicleProfile.from_toml(tmp_path / "truck.toml")
    expected = simulate(
        Scenario(vehicle=truck, duration=6.0, total_mass=8000.0, cg_from_front=2.6, cg_lateral=0.0)
    )
    np.testing.assert_allclose(_sprung(tmp_path / "drive.log"), expected.zs_dd, atol=1e-9)


def test_the_scenario_options_reach_the_scenario(tmp_path, capsys):
    log = tmp_path / "load.log"
    args = [
        "simulate", "--log", str(log), "--duration", "30", "--stop", "10", "10",
        "--total-mass", "4000", "--cg", "1.8", "0.1", "--pitch-index", "0.9",
        "--roll-index", "1.2", "--coherence", "0.4", "--frame-torsion", "2e6",
        "--payload", "12", "500", "2.5", "-0.2", "--seed", "3",
    ]  # fmt: skip
    assert main(args) == 0
    assert "frame 2e+06 N*m/rad): 4000 kg, CG 1.8 m behind the front axle and 0.100 m left" in (
        capsys.readouterr().err
    )
    scenario = Scenario(
        duration=30.0, speed_profile=speed_profile(Scenario().speed, [(10, 10)], 30.0), seed=3,
        total_mass=4000.0, cg_from_front=1.8, cg_lateral=0.1, pitch_index=0.9, roll_index=1.2,
        track_coherence=0.4, frame_torsion=2e6, payloads=(Payload(12.0, 500.0, 2.5, -0.2),),
    )  # fmt: skip
    frames = list(read_log(log))
    expected = list(log_frames(scenario))
    assert [bytes(f.data) for f in frames] == [bytes(f.data) for f in expected]


def test_the_quarter_car_model_is_the_paper_world(tmp_path, capsys):
    log = tmp_path / "qc.log"
    masses = ["803", "880", "1100", "1250"]
    assert main(["simulate", "--model", "quarter-car", "--masses", *masses, "--log", str(log),
                 "--duration", "2"]) == 0  # fmt: skip
    assert "four quarter cars, masses 803 880 1100 1250 kg" in capsys.readouterr().err
    quarter = Scenario(model="quarter-car", duration=2.0, masses=(803.0, 880.0, 1100.0, 1250.0))
    assert [bytes(f.data) for f in read_log(log)] == [bytes(f.data) for f in log_frames(quarter)]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--coherence", "1.5"], r"track_coherence 1.5 must be in \[0, 1\]"),
        (["--cg", "3.4", "0"], r"cg_from_front 3.4 m must be in \(0, 3.3\)"),
        (["--cg", "1.5", "0.95"], r"cg_lateral 0.95 m must be in \(-0.9, 0.9\)"),
        (["--pitch-index", "0"], r"pitch_index 0.0 must be > 0"),
        (["--frame-torsion", "-5"], r"frame_torsion -5.0 must be > 0"),
        (["--total-mass", "-1"], r"total_mass -1.0 must be > 0"),
        (["--payload", "0.5", "100", "1", "0"], r"payload at 0.5 s while moving"),
        (["--payload", "5", "x", "1", "0"], r"payload mass 'x' is not a number"),
        (["--model", "quarter-car", "--total-mass", "3000"], r"total_mass 3000.0 belongs to"),
        (["--model", "quarter-car", "--vehicle", "truck"], r"two different axles"),
        (["--vehicle", "nope"], r"vehicle 'nope' is neither a shipped profile"),
    ],
)
def test_bad_options_are_one_error_line_naming_value_and_bound(tmp_path, capsys, extra, message):
    assert main(["simulate", "--log", str(tmp_path / "x.log"), "--duration", "1", *extra]) != 0
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("error")]
    assert len(err) == 1
    assert re.search(message, err[0]), err[0]
