"""The rooms of can_mass/ and which way they may import (README, "What is where")."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "can_mass"

#: Leaves at the top that every package may import: the error hierarchy, the shared
#: pure-numerics helpers (the biquad of the simulator and the RLS peer) and the vehicle
#: profiles (the one description of a vehicle).
SHARED = {"errors", "dsp", "vehicles"}
#: Package -> the can_mass packages it may import (besides itself, SHARED and the private
#: helpers at the top, such as _blas).
ALLOWED = {
    "wire": set(),
    "estimation": set(),
    "sim": {"wire"},
    "core": {"estimation", "wire"},
    "services": {"core", "sim", "wire"},
    "commands": {"core", "estimation", "services", "sim", "wire"},
}
#: Packages that stay free of the command line (printing is checked by ruff's T20).
NO_ARGPARSE = ("wire", "sim", "core", "services")


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
    return names


def test_imports_point_one_way():
    wrong = []
    for package, allowed in ALLOWED.items():
        for path in (ROOT / package).rglob("*.py"):
            for name in _imports(path):
                parts = name.split(".")
                if parts[0] == "can_mass" and len(parts) > 1:
                    target = parts[1]
                    if target not in {package, *SHARED, *allowed} and not target.startswith("_"):
                        wrong.append(f"{path.relative_to(ROOT)} imports {name}")
    for leaf in SHARED:
        paths = [ROOT / f"{leaf}.py"] if (ROOT / f"{leaf}.py").exists() else []
        paths += sorted((ROOT / leaf).rglob("*.py")) if (ROOT / leaf).is_dir() else []
        assert paths, f"shared leaf {leaf} is missing"
        for path in paths:
            for name in _imports(path):
                inside = name.startswith(f"can_mass.{leaf}")
                if name.startswith("can_mass.") and name != "can_mass.errors" and not inside:
                    wrong.append(f"{path.relative_to(ROOT)} imports {name}")
    assert not wrong


def test_no_command_imports_another_and_no_argparse_below_the_commands():
    wrong = []
    for path in (ROOT / "commands").glob("*.py"):
        for name in _imports(path):
            if name.startswith("can_mass.commands.") and not name.split(".")[2].startswith("_"):
                wrong.append(f"{path.name} imports {name}")
    for package in NO_ARGPARSE:
        wrong += [str(p) for p in (ROOT / package).rglob("*.py") if "argparse" in _imports(p)]
    assert not wrong
