"""can_mass.testing as pytest loads it: an entry point, cheap to import."""

import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).parents[1]


def test_the_plugin_is_an_entry_point_that_imports_nothing_heavy():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["entry-points"]["pytest11"] == {"can_mass.testing": "can_mass.testing"}
    # pytest imports it in every run of the environment: it must cost next to nothing.
    probe = (
        "import sys, can_mass.testing; print(sorted({'can', 'numpy', 'cantools'} & {*sys.modules}))"
    )
    out = subprocess.run(
        [sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == "[]"
