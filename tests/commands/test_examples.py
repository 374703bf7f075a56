"""Every example a subcommand's ``--help`` prints parses, and its estimator options apply."""

import importlib
import shlex

import pytest

from can_mass.cli import build_parser
from can_mass.commands import SUBCOMMANDS
from can_mass.commands._options import pipeline_config_from_args


def _examples():
    for name, (module, _) in SUBCOMMANDS.items():
        text = getattr(importlib.import_module(module), "EXAMPLES", "")
        for line in text.splitlines():
            words = shlex.split(line, comments=True)
            for redirect in ("<", ">", "|"):  # the shell's, not the command's
                words = words[: words.index(redirect)] if redirect in words else words
            while words and "=" in words[0]:  # CAN_INTERFACE=remote ... can-mass estimate
                words.pop(0)
            if words[:2] == ["can-mass", name]:
                yield pytest.param(name, words[2:], id=" ".join(words[1:])[:60])


EXAMPLES = list(_examples())


def test_there_are_examples_of_every_subcommand_with_an_estimator():
    assert {"estimate", "replay"} <= {p.values[0] for p in EXAMPLES}


@pytest.mark.parametrize(("command", "words"), EXAMPLES)
def test_every_example_of_the_help_parses_and_configures(command, words):
    args = build_parser(command).parse_args([command, *words])
    if command in ("estimate", "replay"):
        # --order 5 without --method paper was refused: "--order do(es) not apply".
        pipeline_config_from_args(args)
