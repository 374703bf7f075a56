"""tools/compare_ml_methods.py (tools/ml_design): the quick run writes a page with one table per
design choice, every figure finite and plausible, and the linear-damping variant is what it says."""

from __future__ import annotations

import json
import math
import re
from typing import Any

import numpy as np
import pytest
from numpy.polynomial import legendre as npleg

from can_mass.estimation import PceMlConfig, PceMlEstimator
from tools import compare_ml_methods
from tools.ml_design.accuracy import DEFAULT
from tools.ml_design.config import QUICK
from tools.ml_design.page import COMMAND, SECTIONS
from tools.ml_design.variants import LinearDampingConfig

# The quick run is every experiment on 6 s drives: about 10 s of CPU (two dozen estimator runs).
pytestmark = pytest.mark.slow

ACCURACY_TABLES = (
    "galerkin_vs_collocation",
    "nodes",
    "damping_axis",
    "input_noise_compensation",
    "crossing_correction",
)


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], str]:
    out = tmp_path_factory.mktemp("mldesign") / "ml_design.md"
    assert compare_ml_methods.main(["--quick", "--out", str(out)]) == 0
    data = json.loads(out.with_suffix(".json").read_text(encoding="utf-8"))
    page = out.read_text(encoding="utf-8")
    # The page is drawn from its numbers alone: redrawn, it is the same page.
    out.write_text("", encoding="utf-8")
    assert compare_ml_methods.main(["--redraw", "--out", str(out)]) == 0
    assert out.read_text(encoding="utf-8") == page
    return data, page


def _rows(tab: dict[str, Any]) -> list[dict[str, Any]]:
    return [dict(zip(tab["columns"], row, strict=True)) for row in tab["rows"]]


def test_page_has_every_section_with_its_table_and_command(quick: tuple[dict, str]) -> None:
    data, page = quick
    assert data["quick"] is True
    assert set(data["tables"]) == set(SECTIONS)
    assert "--quick" in page
    for name, (experiment, title, _) in SECTIONS.items():
        assert f"## {title}" in page
        assert f"`{COMMAND} --only {experiment}`" in page
        first_row = " | ".join(data["tables"][name]["columns"])
        assert first_row in page, name
    assert not re.search(r"\|\s*(nan|inf|never)\s*\|", page, flags=re.IGNORECASE)


def test_every_figure_is_a_finite_number_or_a_label(quick: tuple[dict, str]) -> None:
    data, _ = quick
    for name, tab in data["tables"].items():
        assert tab["rows"], name
        for row in tab["rows"]:
            assert len(row) == len(tab["columns"]), name
            for cell in row:
                assert isinstance(cell, str) or (isinstance(cell, float) and math.isfinite(cell))


def test_accuracy_tables_compare_the_default_with_each_alternative(
    quick: tuple[dict, str],
) -> None:
    data, _ = quick
    marks = QUICK.accuracy.marks
    for name in ACCURACY_TABLES:
        rows = _rows(data["tables"][name])
        variants = {r["variant"] for r in rows}
        assert DEFAULT in variants and len(variants) >= 2, name
        for r in rows:
            for t in marks:
                worst, mean = r[f"worst {t:g} s [%]"], r[f"mean {t:g} s [%]"]
                assert 0.0 <= mean <= worst < 50.0, (name, r)
            assert abs(r[f"mean signed {marks[-1]:g} s [%]"]) <= r[f"mean {marks[-1]:g} s [%]"]
        # The "all" row pools the corners of every drive set of its noise case.
        for noise in {r["noise [m/s^2]"] for r in rows}:
            mine = [r for r in rows if r["noise [m/s^2]"] == noise and r["variant"] == DEFAULT]
            total = next(r for r in mine if r["terrain"] == "all")
            assert total["corners"] == sum(r["corners"] for r in mine if r is not total)
    # Noise-free, even 6 s of drive puts the default within a few per cent: a broken estimator,
    # drive or error column would not be.
    last = f"worst {marks[-1]:g} s [%]"
    bias = [r for r in _rows(data["tables"]["nodes"]) if r["noise [m/s^2]"] == 0.0]
    assert all(r[last] < 3.0 for r in bias if r["variant"] == DEFAULT)
    galerkin = {r["variant"] for r in _rows(data["tables"]["galerkin_vs_collocation"])}
    assert any(v.startswith("Galerkin ML") and "compensated" in v for v in galerkin)


def test_costs_are_ratios_of_the_default_step(quick: tuple[dict, str]) -> None:
    rows = _rows(quick[0]["tables"]["costs"])
    default = next(r for r in rows if r["what"].startswith("PCE-ML step, default"))
    assert default["x the default step"] == pytest.approx(1.0)
    for r in rows:
        us = r["us per four-corner sample"]
        assert 0.0 < us < 1e5
        assert r["x the default step"] == pytest.approx(us / default["us per four-corner sample"])


def test_linear_damping_variant_spreads_the_damping_nodes_evenly_in_b() -> None:
    config = LinearDampingConfig()
    lo, hi = config.damping_range
    nodes, _ = npleg.leggauss(config.nodes[1])
    expected = 0.5 * (hi + lo) + 0.5 * (hi - lo) * nodes
    bank = config.bank()
    assert np.allclose(np.unique(bank.b_ext), np.sort(expected))
    assert not np.allclose(np.unique(PceMlConfig().bank().b_ext), np.sort(expected))
    # The whole estimator runs on it and reports the branches on the same physical scale.
    est = PceMlEstimator(config, count=1)
    assert lo <= float(est.damping_ext[0]) <= hi
