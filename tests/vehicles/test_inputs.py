"""A profile's [inputs] (issue 22): the example truck, a round trip through TOML, and each
bad-table error naming the key, the value and the bound."""

import copy
import tomllib
from pathlib import Path

import pytest

from can_mass import ConfigError, VehicleProfile
from can_mass.vehicles.inputs import InputSignal

EXAMPLE = Path(__file__).parents[2] / "can_mass" / "vehicles" / "examples" / "truck.toml"


def _tables():
    return tomllib.loads(EXAMPLE.read_text())


def test_the_example_truck_reads_each_corner_from_its_own_message_relative_to_the_profile():
    profile = VehicleProfile.from_toml(EXAMPLE)
    assert profile.inputs is not None
    fl_body = profile.inputs.body[0]
    assert (fl_body.message, fl_body.signal) == ("SuspSensFL", "AccZ_Body_FL")
    assert fl_body.scale == pytest.approx(9.80665)
    assert Path(fl_body.dbc_path) == EXAMPLE.absolute().parent / "truck.dbc"
    assert [s.message for s in profile.inputs.axle] == [
        f"SuspSens{c}" for c in ["FL", "FR", "RL", "RR"]
    ]
    # The same truck as the shipped one, which reads the ICD's SuspAccel frames.
    shipped = VehicleProfile.named("truck")
    assert shipped.inputs is None
    assert (profile.front, profile.rear, profile.prior) == (
        shipped.front,
        shipped.rear,
        shipped.prior,
    )


def test_the_example_in_the_checkout_is_the_one_in_the_package():
    assert (Path(__file__).parents[2] / "examples" / "truck.toml").resolve() == EXAMPLE.resolve()


def test_inputs_go_through_toml_and_back_unchanged(tmp_path):
    tables = _tables()
    tables["inputs"]["RR"]["axle"].update(offset=-9.80665, sign=-1, channel="can1")
    tables["inputs"]["FL"]["body"]["channel"] = 2
    profile = VehicleProfile.from_dict(tables, base=EXAMPLE.parent)
    path = tmp_path / "truck.toml"
    path.write_text(profile.to_toml())
    again = VehicleProfile.from_toml(path)
    assert again == profile
    assert again.inputs is not None and again.inputs.axle[3].sign == -1
    assert again.inputs.body[0].channel == "2"
    assert Path(again.inputs.body[0].dbc_path) == tmp_path / "truck.dbc"  # beside the file
    assert profile.inputs is not None
    rr = profile.inputs.axle[3]
    assert rr.to_m_s2(rr.from_m_s2(1.234)) == pytest.approx(1.234)
    assert rr.to_m_s2(1.0) == pytest.approx(-(9.80665 - 9.80665))


def test_an_absolute_dbc_path_stays_as_written(tmp_path):
    tables = _tables()
    tables["inputs"]["FR"]["body"]["dbc"] = "/somewhere/truck.dbc"
    profile = VehicleProfile.from_dict(tables, base=tmp_path)
    assert profile.inputs is not None and profile.inputs.body[1].dbc_path == "/somewhere/truck.dbc"


def _set(tables, path, value):
    *head, last = path
    table = tables
    for key in head:
        table = table[key]
    if value is _DELETE:
        del table[last]
    else:
        table[last] = value


_DELETE = object()


@pytest.mark.parametrize(
    ("path", "value", "match"),
    [
        (("inputs", "RL"), _DELETE, r"\[inputs\] missing corner 'RL'"),
        (("inputs", "XX"), {}, r"\[inputs\] unknown key 'XX' \(known keys: FL, FR, RL, RR\)"),
        (("inputs", "FR", "axle"), _DELETE, r"\[inputs\] FR: missing key 'axle'"),
        (("inputs", "FR", "wheel"), {}, r"\[inputs\] FR: unknown key 'wheel'"),
        (("inputs", "FL", "body", "scael"), 9.81, r"FL\.body: unknown key 'scael' \(known keys:"),
        (("inputs", "FL", "body", "signal"), _DELETE, r"FL\.body: missing key 'signal'"),
        (
            ("inputs", "FL", "body", "scale"),
            0.0,
            r"FL\.body: scale 0\.0 must be a finite number > 0",
        ),
        (
            ("inputs", "RR", "axle", "scale"),
            -9.81,
            r"RR\.axle: scale -9\.81 must be a finite number > 0",
        ),
        (
            ("inputs", "FL", "body", "scale"),
            float("nan"),
            r"FL\.body: scale nan must be a finite number",
        ),
        (("inputs", "FL", "body", "scale"), "g", r"FL\.body: scale 'g' must be a finite number"),
        (("inputs", "FL", "body", "offset"), float("inf"), r"offset inf must be a finite number"),
        (("inputs", "FL", "axle", "sign"), 2, r"FL\.axle: sign 2 must be 1 or -1"),
        (("inputs", "FL", "axle", "sign"), True, r"FL\.axle: sign True must be 1 or -1"),
        (("inputs", "FL", "axle", "channel"), 1.5, r"channel 1\.5 must be a string or an integer"),
        (
            ("inputs", "FL", "axle", "message"),
            "",
            r"FL\.axle: message '' must be a non-empty string",
        ),
        (("inputs", "FL"), 3, r"\[inputs\] FL must be a table, not int"),
        (("inputs",), [1], r"\[inputs\] must be a table, not list"),
    ],
)
def test_each_bad_inputs_table_is_one_config_error_naming_key_value_and_bound(path, value, match):
    tables = copy.deepcopy(_tables())
    _set(tables, path, value)
    with pytest.raises(ConfigError, match=match):
        VehicleProfile.from_dict(tables, source="truck.toml")


def test_two_accelerations_of_one_signal_are_an_error():
    tables = _tables()
    tables["inputs"]["FR"]["body"] = dict(tables["inputs"]["FL"]["body"])
    with pytest.raises(
        ConfigError, match=r"FR\.body reads the same signal SuspSensFL\.AccZ_Body_FL as FL\.body"
    ):
        VehicleProfile.from_dict(tables)


def test_an_input_signal_needs_no_more_than_its_message_and_signal():
    sig = InputSignal.from_dict({"dbc": "a.dbc", "message": "M", "signal": "S"}, "", None)
    assert (sig.scale, sig.offset, sig.sign, sig.channel) == (1.0, 0.0, 1, None)
    assert sig.to_dict() == {"dbc": "a.dbc", "message": "M", "signal": "S"}
