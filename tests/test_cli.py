import re

import pytest

from can_mass import ConfigError, InputError, WireError
from can_mass.cli import main, plain_text
from can_mass.commands import SUBCOMMANDS
from can_mass.errors import CanMassError


def test_every_error_is_a_can_mass_error_and_its_builtin():
    assert issubclass(ConfigError, CanMassError) and issubclass(ConfigError, ValueError)
    assert issubclass(InputError, ValueError)
    assert issubclass(WireError, CanMassError)


def test_unknown_subcommand_is_one_error_line(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["no-such-command"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1


def test_version_is_the_packages(capsys):
    from importlib.metadata import version  # noqa: PLC0415

    from can_mass import __version__  # noqa: PLC0415

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out == f"can-mass {__version__}\n"
    assert __version__ == version("can-mass")  # the installed metadata says the same


def test_a_subcommands_log_option_is_not_taken_for_the_logging_options(tmp_path, capsys):
    # `--log` of simulate once stopped as "ambiguous option: --log could match --log-level,
    # --log-file": the top-level parser took it for an abbreviation of its own.
    log = tmp_path / "drive.log"
    assert main(["--log-level", "WARNING", "simulate", "--log", str(log), "--duration", "1"]) == 0
    assert log.stat().st_size > 0
    assert "ambiguous" not in capsys.readouterr().err


@pytest.mark.parametrize("command", [*SUBCOMMANDS, None])
def test_help_is_plain_text_without_rest_markup(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"] if command is None else [command, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "``" not in out and not re.search(r":(mod|class|func|meth|data|attr):`", out), out
    if command is not None:
        assert out.count(f"can-mass {command}") >= 1  # the docstring's first line, unmarked


def test_plain_text_keeps_the_words_of_roles_and_literals():
    text = "simulator (:mod:`can_mass.sim`, :class:`~can_mass.sim.Scenario`); ``--format\njson``"
    assert plain_text(text) == "simulator (can_mass.sim, Scenario); --format\njson"
