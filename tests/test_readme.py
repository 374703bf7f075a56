"""The README's Quick start: two commands, and CI runs the second one verbatim."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _quick_start_commands():
    text = (ROOT / "README.md").read_text()
    section = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    return [b.strip() for b in re.findall(r"```sh\n(.*?)```", section, flags=re.DOTALL)]


def test_quick_start_is_two_commands_demo_then_tests():
    commands = _quick_start_commands()
    assert len(commands) == 2 and all("\n" not in c for c in commands)
    assert commands[0].endswith("can-mass demo") and "pip install -e '.[demo]'" in commands[0]
    tests = commands[1].split("&&")[-1].strip()
    assert tests.startswith(".venv/bin/python -m pytest")
    assert "pip install -e '.[dev]'" in commands[1]


def test_ci_runs_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text()
    test_command = _quick_start_commands()[1]
    assert test_command in ci.splitlines()


def test_the_plugin_example_is_the_test_file_that_runs():
    text = (ROOT / "README.md").read_text()
    section = text.split("**Testing with the pytest plugin.**", 1)[1]
    example = re.search(r"```python\n(.*?)```", section, flags=re.DOTALL).group(1)
    assert example == (ROOT / "tests" / "test_plugin_example.py").read_text()


def test_the_loopback_example_runs_the_daemon_as_fast_as_the_simulator():
    # Without estimate --speedup the daemon sends one estimate in four of a 4x drive.
    text = (ROOT / "README.md").read_text()
    block = text.split("**Without kernel CAN**", 1)[1].split("```sh\n", 1)[1].split("```", 1)[0]
    speedups = {
        line.split()[1]: re.search(r"--speedup (\S+)", line)
        for line in block.splitlines()
        if line.split()[1:2] in (["estimate"], ["simulate"])
    }
    assert speedups["simulate"] is not None and speedups["estimate"] is not None
    assert speedups["estimate"].group(1) == speedups["simulate"].group(1)
