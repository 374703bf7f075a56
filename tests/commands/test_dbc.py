"""``can-mass dbc``: the installed DBC files, for stock tools."""

from pathlib import Path

import cantools

from can_mass.cli import main


def _paths(capsys, *names: str) -> tuple[int, list[Path], str]:
    code = main(["dbc", *names])
    out, err = capsys.readouterr()
    return code, [Path(line) for line in out.splitlines()], err


def test_dbc_prints_every_installed_dbc_and_cantools_loads_each(capsys):
    code, paths, _ = _paths(capsys)
    assert code == 0 and [p.name for p in paths] == ["can_mass.dbc", "j1939_weight.dbc"]
    assert all(p.is_absolute() for p in paths)
    icd, j1939 = (cantools.database.load_file(str(p)) for p in paths)
    assert icd.get_message_by_name("MassEst_FL").frame_id == 0x300
    assert {m.name for m in j1939.messages} >= {"VW", "CVW"}


def test_dbc_prints_the_one_named(capsys):
    code, paths, _ = _paths(capsys, "j1939_weight")
    assert code == 0 and [p.name for p in paths] == ["j1939_weight.dbc"]


def test_an_unknown_name_is_one_error_line(capsys):
    code, paths, err = _paths(capsys, "truck")
    assert code == 1 and paths == []
    assert err == "error: no DBC file 'truck': choose from can_mass, j1939_weight\n"
