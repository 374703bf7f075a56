"""Vehicle profiles: the shipped ones, a round trip through TOML, and each bad-profile error."""

import copy
import tomllib
from pathlib import Path

import pytest

import can_mass
from can_mass import ConfigError, VehicleProfile
from can_mass.estimation import PceConfig, PceMlConfig
from can_mass.estimation.ekf import EkfConfig
from can_mass.estimation.rls import RlsConfig
from can_mass.sim import QuarterCarParams
from can_mass.vehicles import shipped_profiles


def _hmmwv_tables():
    return VehicleProfile.named("hmmwv").to_dict()


def test_the_shipped_profiles_include_the_papers_vehicle_and_a_truck():
    assert {"hmmwv", "truck"} <= set(shipped_profiles())
    hmmwv = VehicleProfile.named("hmmwv")
    assert hmmwv.front.spring_stiffness == 63528.0  # Table I
    assert hmmwv.prior.corner_mass == (700.0, 1800.0)  # paper Section III.C
    truck = VehicleProfile.named("truck")
    assert truck.rear.spring_stiffness > truck.front.spring_stiffness
    assert truck.front.anti_roll_stiffness > 0


@pytest.mark.parametrize("name", shipped_profiles())
def test_a_profile_goes_through_toml_and_back_unchanged(name, tmp_path):
    profile = VehicleProfile.named(name)
    path = tmp_path / f"{name}.toml"
    path.write_text(profile.to_toml())
    again = VehicleProfile.from_toml(path)
    assert again == profile
    assert again.source == str(path)
    assert VehicleProfile.load(path) == profile
    assert VehicleProfile.load(name) == profile


def test_static_loads_sum_to_the_mass_and_put_the_centre_where_it_is():
    profile = VehicleProfile.named("truck")
    mass, a, e = 9000.0, 2.9, 0.12
    loads = profile.static_corner_loads(mass, a, e)
    assert sum(loads) == pytest.approx(mass)
    x = [p[0] for p in profile.corner_positions()]
    y = [p[1] for p in profile.corner_positions()]
    assert sum(m * xi for m, xi in zip(loads, x, strict=True)) / mass == pytest.approx(-a)
    assert sum(m * yi for m, yi in zip(loads, y, strict=True)) / mass == pytest.approx(e)
    front, rear = profile.static_axle_loads(mass, a)
    assert front == pytest.approx(loads[0] + loads[1])
    assert rear == pytest.approx(loads[2] + loads[3])


def test_the_corner_prior_defaults_to_the_loads_the_ranges_allow():
    tables = _hmmwv_tables()
    del tables["prior"]["corner_mass"]
    profile = VehicleProfile.from_dict(tables)
    lo, hi = profile.prior.corner_mass
    # Lightest: the lightest vehicle, its CG at the far end and the far side.
    assert lo == pytest.approx(2800.0 * (0.9 / 3.3) * (0.5 - 0.3 / 1.8))
    assert hi == pytest.approx(7200.0 * (1 - 0.9 / 3.3) * (0.5 + 0.3 / 1.8))


def _broken(change):
    tables = _hmmwv_tables()
    change(tables)
    return tables


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            lambda t: t["front"].pop("spring_stiffness"),
            r"\[front\] needs exactly one of 'spring_stiffness' .* and 'spring_force' .*neither",
        ),
        (lambda t: t.pop("prior"), r"missing key 'prior'"),
        (
            lambda t: t["rear"].__setitem__("spring_stiffnes", 1.0),
            r"\[rear\] unknown key 'spring_stiffnes' \(known keys: .*spring_stiffness",
        ),
        (lambda t: t.__setitem__("wheel_base", 3.0), r"unknown key 'wheel_base'"),
        (
            lambda t: t["front"].__setitem__("spring_stiffness", -5.0),
            r"\[front\] spring_stiffness -5.0 must be a finite number > 0",
        ),
        (
            lambda t: t["rear"].__setitem__("anti_roll_stiffness", -1.0),
            r"\[rear\] anti_roll_stiffness -1.0 must be a finite number >= 0",
        ),
        (
            lambda t: t["front"].__setitem__("tyre_stiffness", "stiff"),
            r"\[front\] tyre_stiffness 'stiff' must be a number",
        ),
        (
            lambda t: t["prior"].__setitem__("total_mass", [7200.0, 2800.0]),
            r"\[prior\] total_mass \[7200.0, 2800.0\]: the low end 7200 must be below the high end",
        ),
        (
            lambda t: t["prior"].__setitem__("cg_from_front", [0.5, 3.5]),
            r"cg_from_front \[0.5, 3.5\]: the high end must be below the wheelbase 3.3 m",
        ),
        (
            lambda t: t["prior"].__setitem__("cg_lateral", [-1.0, 0.3]),
            r"cg_lateral \[-1.0, 0.3\] must lie inside \+-0.9 m",
        ),
        (lambda t: t["prior"].__setitem__("total_mass", [1.0]), r"must be a \[low, high\] pair"),
        (lambda t: t.__setitem__("wheelbase", 0), r"wheelbase 0 must be a finite number > 0"),
        (lambda t: t.__setitem__("name", ""), r"name '' must be a non-empty string"),
    ],
)
def test_a_bad_profile_gets_one_error_naming_the_key_the_value_and_the_bound(change, message):
    with pytest.raises(ConfigError, match=message):
        VehicleProfile.from_dict(_broken(change), source="bad.toml")


def test_a_file_error_names_the_file(tmp_path):
    with pytest.raises(ConfigError, match=r"'nowhere.toml' does not exist"):
        VehicleProfile.from_toml("nowhere.toml")
    path = tmp_path / "broken.toml"
    path.write_text("name = \n")
    with pytest.raises(ConfigError, match=r"broken.toml' cannot be read"):
        VehicleProfile.from_toml(path)
    text = VehicleProfile.named("hmmwv").to_toml().replace("63528.0", "-63528.0", 1)
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"broken.toml': \[front\] spring_stiffness -63528.0"):
        VehicleProfile.from_toml(path)
    with pytest.raises(ConfigError, match=r"no shipped vehicle profile 'tank'"):
        VehicleProfile.named("tank")
    with pytest.raises(ConfigError, match=r"'tank' is neither a shipped profile"):
        VehicleProfile.load("tank")


def test_every_corner_estimator_takes_its_vehicle_from_the_profile():
    hmmwv = VehicleProfile.named("hmmwv")
    for config in (PceConfig(), PceMlConfig(), RlsConfig(), EkfConfig()):
        assert config.spring_stiffness == hmmwv.front.spring_stiffness
        assert config.mass_range == hmmwv.prior.corner_mass
    assert QuarterCarParams() == QuarterCarParams.from_axle(hmmwv.front)
    truck = VehicleProfile.named("truck")
    rear = PceMlConfig().for_vehicle(truck, axle=1)
    assert rear.spring_stiffness == truck.rear.spring_stiffness
    assert rear.damping_range == truck.prior.damping
    # The paper's estimator keeps the paper's damping prior.
    assert PceConfig().for_vehicle(truck).damping_range == PceConfig().damping_range


def test_the_tables_are_not_shared_between_profiles():
    tables = _hmmwv_tables()
    keep = copy.deepcopy(tables)
    VehicleProfile.from_dict(tables)
    assert tables == keep
    assert tomllib.loads(VehicleProfile.named("hmmwv").to_toml()) == keep


# -- the tolerances and [calibration] (issue 20) --------------------------------------------
_SHA = "ab" * 32


def _calibrated_tables():
    tables = _hmmwv_tables()
    tables["calibration"] = {
        "spring_factor": [1.08, 0.95],
        "spring_factor_std": [0.004, 0.006],
        "drive": "weighed.log",
        "drive_sha256": _SHA,
        "date": "2026-12-20T05:00:00+00:00",
        "total_mass": 5000.0,
        "axle_loads": [2600.0, 2400.0],
    }
    return tables


def test_an_uncalibrated_profile_has_the_default_tolerances():
    hmmwv = VehicleProfile.named("hmmwv")
    assert hmmwv.spring_tolerance == 0.05
    assert hmmwv.sensor_gain_tolerance == 0.01
    assert hmmwv.calibration is None
    assert hmmwv.spring_rate_tolerance(1) == 0.05
    # "about 5 %": the springs' 5 % and the gain ratio's 0.7 x 1.41 % added as variances.
    assert hmmwv.mass_scale_tolerance(0) == pytest.approx(0.05098, abs=1e-4)


def test_a_calibration_scales_the_springs_and_goes_through_toml_and_back(tmp_path):
    nominal = VehicleProfile.named("hmmwv")
    profile = VehicleProfile.from_dict(_calibrated_tables())
    assert profile.front.spring_stiffness == pytest.approx(1.08 * nominal.front.spring_stiffness)
    assert profile.rear.spring_stiffness == pytest.approx(0.95 * nominal.rear.spring_stiffness)
    assert profile.nominal_axle(0) == nominal.front
    assert profile.spring_rate_tolerance(0) == 0.004
    assert profile.mass_scale_tolerance(1) == 0.006
    path = tmp_path / "truck-042.toml"
    path.write_text(profile.to_toml())
    again = VehicleProfile.from_toml(path)
    assert again == profile
    assert again.calibration == profile.calibration
    assert tomllib.loads(path.read_text())["front"]["spring_stiffness"] == 63528.0
    # The estimators' configurations take the effective rate.
    assert (
        PceMlConfig().for_vehicle(profile, axle=1).spring_stiffness == profile.rear.spring_stiffness
    )
    # Calibrating again starts from the nominal rates, not the calibrated ones.
    twice = profile.calibrated(profile.calibration)
    assert twice.front.spring_stiffness == pytest.approx(profile.front.spring_stiffness)


def _bad_calibration(key, value):
    tables = _calibrated_tables()
    if value is None:
        del tables["calibration"][key]
    else:
        tables["calibration"][key] = value
    return tables


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("spring_factor", [1.0, 2.5], r"spring_factor\[1\] 2.5 must lie in \(0.5, 2\)"),
        ("spring_factor", [1.0], r"spring_factor \[1.0\] must be a list of 2 numbers"),
        ("spring_factor_std", [-0.1, 0.0], r"spring_factor_std\[0\] -0.1 must lie in \[0, 0.5\)"),
        ("spring_factor_std", None, r"missing key 'spring_factor_std'"),
        ("drive_sha256", "xyz", r"drive_sha256 'xyz' must be 64 lower-case hex digits"),
        ("drive", "", r"drive '' must be a non-empty string"),
        (
            "axle_loads",
            [1.0, 2.0],
            r"axle_loads \[1.0, 2.0\] sum to 3 kg, more than 1 % from total",
        ),
        ("total_mass", 0, r"total_mass 0 must lie in \(0, inf\)"),
        ("sensor_gain_ratio", [1, 1, 1, 3], r"sensor_gain_ratio\[3\] 3 must lie in \(0.8, 1.25\)"),
        ("spring_rate", 1.0, r"unknown key 'spring_rate' \(known keys: axle_loads"),
    ],
)
def test_a_bad_calibration_table_gets_one_error_naming_file_table_key_value_bound(
    key, value, message
):
    with pytest.raises(ConfigError, match=r"'truck-042.toml': \[calibration\] " + message):
        VehicleProfile.from_dict(_bad_calibration(key, value), source="truck-042.toml")


def test_a_calibration_needs_the_load_it_came_from_and_tolerances_are_bounded():
    tables = _bad_calibration("total_mass", None)
    del tables["calibration"]["axle_loads"]
    with pytest.raises(ConfigError, match=r"needs the known load it came from"):
        VehicleProfile.from_dict(tables)
    tables = _hmmwv_tables()
    tables["spring_tolerance"] = 0.7
    with pytest.raises(ConfigError, match=r"spring_tolerance 0.7 must be below 0.5"):
        VehicleProfile.from_dict(tables)
    tables["spring_tolerance"] = -0.01
    with pytest.raises(ConfigError, match=r"spring_tolerance -0.01 must be a finite number >= 0"):
        VehicleProfile.from_dict(tables)
    tables["spring_tolerance"] = 0.0  # a vehicle known exactly
    assert VehicleProfile.from_dict(tables).mass_scale_tolerance(0) > 0.0  # its gains remain

EXAMPLE = Path(can_mass.__file__).parent / "vehicles" / "examples" / "hmmwv_progressive.toml"
PROGRESSIVE = [[0.0, 0.0], [0.1, 5000.0], [0.2, 11000.0], [0.3, 18000.0]]


def _with_law(**front):
    tables = _hmmwv_tables()
    del tables["front"]["spring_stiffness"]
    tables["front"].update({"spring_force": PROGRESSIVE, **front})
    return tables


def test_a_spring_law_goes_through_toml_and_back_unchanged(tmp_path):
    stops = {"bump_stop": {"deflection": 0.25, "stiffness": 4e5},
             "rebound_stop": {"deflection": 0.05, "stiffness": 3e5}}  # fmt: skip
    profile = VehicleProfile.from_dict(_with_law(**stops))
    assert profile.front.spring_force == tuple(tuple(p) for p in PROGRESSIVE)
    assert profile.front.bump_stop == (0.25, 4e5)
    assert not profile.front.linear_spring and profile.rear.linear_spring
    path = tmp_path / "law.toml"
    path.write_text(profile.to_toml())
    assert VehicleProfile.from_toml(path) == profile
    assert "spring_stiffness" not in tomllib.loads(path.read_text())["front"]
    # The one rate of a law: its local rate at the prior's middle load (1250 kg a corner).
    law = profile.front.spring_law
    sag = law.static_deflection(1250.0 * 9.80665)
    assert profile.front.spring_stiffness == pytest.approx(float(law.stiffness(sag)))
    assert 6e4 < profile.front.spring_stiffness < 7e4  # between 0.2 m (60 kN/m) and 0.3 m


def test_the_example_profile_has_a_progressive_spring_and_stops():
    profile = VehicleProfile.from_toml(EXAMPLE)
    law = profile.front.spring_law
    rates, _ = law.stiffness_at_load([700.0, 1250.0, 1800.0])
    assert rates[0] < rates[1] < rates[2]  # progressive
    assert rates[2] / rates[0] > 1.5
    assert profile.front.bump_stop is not None and profile.front.rebound_stop is not None
    heavy = float(law.static_deflection(1800.0 * 9.80665))
    assert profile.front.bump_stop[0] - heavy == pytest.approx(0.05, abs=0.002)


def test_a_one_rate_table_is_the_linear_spring():
    tables = _with_law()
    tables["front"]["spring_force"] = [[0.0, 0.0], [1.0, 63528.0]]
    profile = VehicleProfile.from_dict(tables)
    assert profile.front.linear_spring
    assert profile.front.spring_stiffness == 63528.0


@pytest.mark.parametrize(
    ("front", "message"),
    [
        ({"spring_stiffness": 63528.0},
         r"needs exactly one of .* not spring_stiffness and spring_force"),
        ({"spring_force": [[0.0, 0.0]]}, r"spring_force \[\[0.0, 0.0\]\] must be a list of >= 2"),
        ({"spring_force": [[0.0, 0.0], [0.1]]}, r"spring_force\[1\] \[0.1\] must be a \["),
        ({"spring_force": [[0.0, 0.0], [0.2, 9.0], [0.1, 10.0]]},
         r"spring_force\[2\] deflection 0.1 m must be above the previous point's 0.2"),
        ({"spring_force": [[0.0, 0.0], [0.1, 900.0], [0.2, 800.0]]},
         r"spring_force\[2\] force 800.0 N must be above the previous point's 900.0"),
        ({"spring_force": [[0.0, "a"], [0.1, 900.0]]}, r"spring_force\[0\]\[1\] 'a' must be"),
        ({"bump_stop": {"deflection": -0.1, "stiffness": 4e5}},
         r"bump_stop.deflection -0.1 must be a finite number >= 0"),
        ({"rebound_stop": {"deflection": 0.05, "stiffness": 0.0}},
         r"rebound_stop.stiffness 0.0 must be a finite number > 0"),
        ({"bump_stop": {"deflection": 0.3}}, r"bump_stop: missing key 'stiffness'"),
        ({"bump_stop": [0.3, 4e5]}, r"bump_stop \[0.3, 400000.0\] must be a table"),
        ({"bump_stop": {"deflection": 0.1, "stiffness": 1.0},
          "rebound_stop": {"deflection": 0.2, "stiffness": 1.0}},
         r"rebound_stop deflection 0.2 must be below bump_stop deflection 0.1"),
    ],
)  # fmt: skip
def test_a_bad_spring_law_gets_one_error_naming_the_key_the_value_and_the_bound(front, message):
    with pytest.raises(ConfigError, match=r"'bad.toml': \[front\] " + message):
        VehicleProfile.from_dict(_with_law(**front), source="bad.toml")


def test_a_calibration_scales_a_spring_law_as_a_whole_and_writes_the_file_s_table(tmp_path):
    nominal = VehicleProfile.from_toml(EXAMPLE)
    calibration = VehicleProfile.from_dict(_calibrated_tables()).calibration
    assert calibration is not None
    profile = nominal.calibrated(calibration)
    law, base = profile.front.spring_law, nominal.front.spring_law
    for deflection in (0.05, 0.1, 0.15):
        assert float(law.force(deflection)) == pytest.approx(1.08 * float(base.force(deflection)))
    assert profile.front.bump_stop == nominal.front.bump_stop  # the stops are not the spring
    path = tmp_path / "progressive-042.toml"
    path.write_text(profile.to_toml())
    again = VehicleProfile.from_toml(path)
    assert again.front.spring_force == profile.front.spring_force
    written = tomllib.loads(path.read_text())["front"]["spring_force"]
    assert [tuple(p) for p in written] == list(nominal.front.spring_force)
