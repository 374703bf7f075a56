"""tools/reproduce_paper.py: the quick run writes every figure and a page of finite numbers."""

from __future__ import annotations

import importlib.util
import json
import math
import re
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "tools" / "reproduce_paper.py"
FIGURES = {
    "fig05_mass_vs_order.png",
    "fig06_damping_vs_order.png",
    "fig07_gamma.png",
    "fig08_speed.png",
    "fig09_noise.png",
    "fig10_pce_vs_rls.png",
    "fig11_peers.png",
}
TABLES = {
    "orders",
    "cpu",
    "rls_sweep",
    "rls_diagnosis",
    "gamma",
    "speed",
    "noise",
    "summary",
    "calibration",
}


def _load() -> ModuleType:
    spec = importlib.util.spec_from_file_location("reproduce_paper", SCRIPT)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    # dataclasses look their module up in sys.modules while the class is being built.
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("repro")
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), "--quick", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


def test_quick_writes_every_figure_as_png(quick: Path) -> None:
    data = json.loads((quick / "results.json").read_text())
    assert data["quick"] is True
    assert set(data["figures"]) == FIGURES
    page = (quick / "results.md").read_text()
    assert "QUICK RUN" in page
    for name in FIGURES:
        png = quick / "figures" / name
        blob = png.read_bytes()
        assert blob[:8] == b"\x89PNG\r\n\x1a\n", name
        assert len(blob) > 10_000, name
        assert f"(figures/{name})" in page, name


def test_quick_tables_are_finite(quick: Path) -> None:
    data = json.loads((quick / "results.json").read_text())
    tables = data["tables"]
    assert set(tables) == TABLES
    for name, tab in tables.items():
        assert tab["rows"], name
        for row in tab["rows"]:
            assert len(row) == len(tab["columns"]), name
            for col, cell in zip(tab["columns"], row, strict=True):
                if cell is None:
                    # Only a time-to-within can be "never".
                    assert col.startswith("t "), (name, col)
                elif isinstance(cell, float):
                    assert math.isfinite(cell), (name, col, cell)
    summary = tables["summary"]
    names = [r[0] for r in summary["rows"]]
    assert names == ["PCE", "RLS (chosen)", "RLS (defaults)", "RLS (defaults, unclamped)", "EKF"]
    cols = summary["columns"]
    for row in summary["rows"]:
        errs = [v for c, v in zip(cols, row, strict=True) if c.startswith("err ")]
        assert errs and all(isinstance(v, float) and math.isfinite(v) for v in errs)
        cpu = row[cols.index("CPU s / sim s")]
        assert 0.0 < cpu < 1.0
    page = (quick / "results.md").read_text()
    assert not re.search(r"\bnan\b", page, flags=re.IGNORECASE)


def test_quick_pce_meets_paper_claim_noise_free(quick: Path) -> None:
    # The paper's Figs. 5-6 claim for S >= 3; the quick run is 120 s, long enough for it.
    tab = json.loads((quick / "results.json").read_text())["tables"]["orders"]
    cols = tab["columns"]
    for row in tab["rows"]:
        if int(row[0]) >= 3:
            assert abs(row[cols.index("mass err worst [%]")]) < 1.5
            assert abs(row[cols.index("damping err worst [%]")]) < 3.0


def test_time_within_stays_inside_to_the_end() -> None:
    mod = _load()
    ts = mod.TS
    err = np.array([[0.5, 0.01, 0.5], [0.2, 0.01, 0.01], [0.05, 0.01, 0.3], [0.04, 0.01, 0.2]])
    t = mod.time_within(err, 0.1)
    # Column 0: last outside at sample 1 -> stays inside from sample 2; column 1: always
    # inside; column 2: outside at the end -> never.
    assert t[0] == pytest.approx(2 * ts)
    assert t[1] == 0.0
    assert math.isinf(t[2])


def test_table_marks_never_and_formats() -> None:
    mod = _load()
    tab = mod.Table("x", ["a", "t b [s]"])
    tab.add("row", (math.inf, ".1f"))
    tab.add("row2", (1.25, ".1f"))
    assert tab.as_json()["rows"] == [["row", None], ["row2", 1.25]]
    md = tab.markdown().splitlines()
    assert md[2] == "| row | never |"
    assert md[3] == "| row2 | 1.2 |"
