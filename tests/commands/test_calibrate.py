"""``can-mass calibrate``: the spring factors from one weighed drive (issue 20), its refusals,
and the calibrated profile taken by replay like any other."""

from __future__ import annotations

import csv
import math
import tomllib
from dataclasses import replace
from pathlib import Path

import pytest

from can_mass import VehicleProfile
from can_mass.cli import build_parser, main
from can_mass.commands._options import pipeline_config_from_args, vehicle_from_args
from can_mass.estimation import PceMlConfig, VehicleConfig
from can_mass.estimation.calibration import (
    CalibrationRefused,
    WeighedEstimate,
    spring_factors,
)
from can_mass.vehicles import Calibration

HMMWV = VehicleProfile.named("hmmwv")
#: The real vehicle's springs against the profile's: front 8 % stiffer, rear 6 % softer.
TRUE_FACTORS = (1.08, 0.94)
#: The weighed drive's load: total sprung mass [kg] and CG (behind the front axle, left) [m].
WEIGHED_MASS, WEIGHED_CG = 5000.0, (1.5, 0.0)


def _true_vehicle(tmp: Path) -> Path:
    axles = [
        replace(axle, spring_stiffness=axle.spring_stiffness * f)
        for axle, f in zip((HMMWV.front, HMMWV.rear), TRUE_FACTORS, strict=True)
    ]
    path = tmp / "true.toml"
    path.write_text(replace(HMMWV, front=axles[0], rear=axles[1]).to_toml())
    return path


def _simulate(vehicle: Path, log: Path, mass: float, cg: tuple[float, float], seed: int,
              duration: float = 75.0, speed: float = 8.0, *extra: str) -> Path:  # fmt: skip
    argv = ["simulate", "--vehicle", str(vehicle), "--total-mass", str(mass), "--cg",
            str(cg[0]), str(cg[1]), "--speed", str(speed), "--duration", str(duration),
            "--seed", str(seed), "--log", str(log), *extra]  # fmt: skip
    assert main(argv) == 0
    return log


@pytest.fixture(scope="module")
def weighed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A 90 s weighed drive of the true vehicle and the profile calibrated on it."""
    tmp = tmp_path_factory.mktemp("calibrate")
    log = _simulate(_true_vehicle(tmp), tmp / "weighed.log", WEIGHED_MASS, WEIGHED_CG, seed=1,
                    duration=90.0)  # fmt: skip
    front, rear = HMMWV.static_axle_loads(WEIGHED_MASS, WEIGHED_CG[0])
    out = tmp / "truck-042.toml"
    argv = ["calibrate", str(log), "--vehicle", "hmmwv", "--axle-loads", str(front), str(rear),
            "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    return log, out


@pytest.mark.slow
def test_calibrate_finds_the_springs_and_writes_a_profile_replay_takes(weighed):
    _, out = weighed
    profile = VehicleProfile.from_toml(out)
    cal = profile.calibration
    assert cal is not None and cal.drive == "weighed.log" and cal.axle_loads is not None
    for axle in (0, 1):
        # The factor within 2 of its own 1-sigma (and 1.5 %) of the truth.
        error = cal.spring_factor[axle] / TRUE_FACTORS[axle] - 1.0
        assert abs(error) < max(2.0 * cal.spring_factor_std[axle], 0.015), (axle, error)
        assert 0.0 < cal.spring_factor_std[axle] <= 0.015
        assert profile.axle(axle).spring_stiffness == pytest.approx(
            HMMWV.axle(axle).spring_stiffness * cal.spring_factor[axle]
        )
    # The file keeps the nominal rates; the [calibration] table holds the factors.
    tables = tomllib.loads(out.read_text())
    assert tables["front"]["spring_stiffness"] == HMMWV.front.spring_stiffness
    assert len(tables["calibration"]["drive_sha256"]) == 64


@pytest.mark.slow
def test_a_calibrated_profile_weighs_another_drive_within_one_percent(weighed, tmp_path):
    """Another road (seed), speed and load (a 1500 kg payload: 30 % of the vehicle), through
    replay --vehicle FILE; the uncalibrated profile puts the CG off."""
    _, calibrated = weighed
    log = _simulate(_true_vehicle(tmp_path), tmp_path / "other.log", 6500.0, (1.8, 0.1),
                    seed=2, duration=75.0, speed=6.0)  # fmt: skip
    totals = {}
    for name, vehicle in (("calibrated", str(calibrated)), ("nominal", "hmmwv")):
        summary = tmp_path / f"{name}.csv"
        assert main(["replay", str(log), "--vehicle", vehicle, "--summary", str(summary)]) == 0
        with summary.open() as f:
            totals[name] = next(r for r in csv.DictReader(f) if r["corner"] == "total")
    cal = totals["calibrated"]
    assert cal["status"] == "CONVERGED"
    assert abs(float(cal["mass_kg"]) / 6500.0 - 1.0) < 0.01
    assert abs(float(cal["cg_from_front_m"]) - 1.8) < 0.03
    # The nominal springs shift the CG towards the stiffer-than-thought front's load; its
    # std is the uncalibrated "about 5 %", the calibrated one the calibration's ~1 %.
    assert abs(float(totals["nominal"]["cg_from_front_m"]) - 1.8) > 0.05
    assert float(totals["nominal"]["mass_std_kg"]) > 0.045 * 6500.0
    assert float(cal["mass_std_kg"]) < 0.02 * 6500.0


def test_calibrate_refuses_a_short_drive_and_no_load(tmp_path, capsys):
    log = _simulate(Path(_true_vehicle(tmp_path)), tmp_path / "short.log", 5000.0, (1.5, 0.0),
                    seed=3, duration=20.0)  # fmt: skip
    out = tmp_path / "cal.toml"
    argv = ["calibrate", str(log), "--vehicle", "hmmwv", "--out", str(out)]
    assert main([*argv, "--total-mass", "5000"]) == 1
    err = capsys.readouterr().err
    assert "the drive is 19.9 s long; calibrating needs >= 60 s" in err, err
    assert main(argv) == 1
    assert "calibrating needs the known load: --total-mass and/or --axle-loads" in (
        capsys.readouterr().err
    )
    assert main([*argv, "--total-mass", "-5"]) == 1
    assert "the known total mass load -5.0 kg must be > 0" in capsys.readouterr().err
    assert not out.exists()
    assert main(["calibrate", str(tmp_path / "nope.log"), "--total-mass", "5000",
                 "--out", str(out)]) == 1  # fmt: skip
    assert "nope.log" in capsys.readouterr().err


def test_calibrate_refuses_a_smooth_drive_naming_what_is_missing():
    short = WeighedEstimate(120.0, False, 0.0, 0.0, (0.0, 0.0), (0.0, 0.0))
    with pytest.raises(
        CalibrationRefused, match=r"never converged on the 120.0 s drive \(too smooth"
    ):
        spring_factors(short, total_mass=5000.0)
    vague = WeighedEstimate(120.0, True, 5000.0, 60.0, (2700.0, 2300.0), (20.0, 40.0))
    with pytest.raises(CalibrationRefused, match=r"rear load is 1.74 % \(1-sigma\) uncertain; "
                       r"calibrating needs <= 1.5 %"):  # fmt: skip
        spring_factors(vague, axle_loads=(2727.0, 2273.0))
    # From a total alone: one factor for both axles, which keeps 1/sqrt(2) of the springs'
    # tolerance per axle (the total fixes their mean, not their difference).
    one = spring_factors(vague, total_mass=5200.0, spring_tolerance=0.05)
    assert one.factor == (1.04, 1.04)
    assert one.factor_std[0] == pytest.approx(math.hypot(0.012, 0.05 / math.sqrt(2.0)))


def test_a_smooth_road_is_refused_by_the_command(tmp_path, capsys):
    log = _simulate(Path(_true_vehicle(tmp_path)), tmp_path / "smooth.log", 5000.0, (1.5, 0.0),
                    4, 65.0, 1.0, "--terrain-class", "A")  # fmt: skip
    argv = ["calibrate", str(log), "--vehicle", "hmmwv", "--total-mass", "5000", "--out",
            str(tmp_path / "cal.toml")]  # fmt: skip
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert "calibrating needs" in err and "rougher road" in err, err


@pytest.mark.parametrize("command", ["estimate", "replay", "demo"])
def test_estimate_replay_and_demo_take_a_calibrated_profile_with_its_factors(tmp_path, command):
    cal = Calibration((1.07, 0.95), (0.004, 0.005), "weighed.log", "ab" * 32, "2026-12-20",
                      total_mass=5000.0)  # fmt: skip
    path = tmp_path / "truck-042.toml"
    path.write_text(HMMWV.calibrated(cal).to_toml())
    positional = ["drive.log"] if command == "replay" else []
    argv = [command, *positional, "--vehicle", str(path)]
    args = build_parser(command).parse_args(argv)
    profile = vehicle_from_args(args)
    assert profile.calibration == cal
    assert profile.front.spring_stiffness == pytest.approx(1.07 * HMMWV.front.spring_stiffness)
    if command == "demo":
        return  # the demo simulates and estimates this same profile (its --vehicle)
    estimator = pipeline_config_from_args(args).estimator
    assert isinstance(estimator, VehicleConfig)
    assert estimator.profile.rear.spring_stiffness == pytest.approx(
        0.95 * HMMWV.rear.spring_stiffness
    )
    assert estimator.profile.mass_scale_tolerance(1) == 0.005
    corner = pipeline_config_from_args(
        build_parser(command).parse_args([*argv, "--model", "corner"])
    ).estimator
    assert isinstance(corner, PceMlConfig)
    assert corner.spring_stiffness == pytest.approx(1.07 * HMMWV.front.spring_stiffness)
    assert corner.mass_scale_tolerance == 0.004
