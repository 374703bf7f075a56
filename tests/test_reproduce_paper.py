"""tools/paper (and its shim tools/reproduce_paper.py): the quick run writes every figure and a
page of finite numbers; the page is redrawn from results.json alone; the Monte Carlo and the
load change measure what they say."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from can_mass.errors import ConfigError
from can_mass.estimation import PceConfig, PceEstimator, RlsConfig
from can_mass.sim import TS, Scenario, simulate_many
from tests.support import run_while_working
from tools.paper import cli
from tools.paper.config import LoadChangeConfig, MonteCarloConfig
from tools.paper.estimators import PrefilteredRls, RlsChoice, Spec, registry
from tools.paper.experiments import load_change, montecarlo
from tools.paper.metrics import time_within
from tools.paper.table import Table

ROOT = Path(__file__).resolve().parents[1]
SHIM = ROOT / "tools" / "reproduce_paper.py"
FIGURES = {
    "fig05_mass_vs_order.png",
    "fig06_damping_vs_order.png",
    "fig07_gamma.png",
    "fig08_speed.png",
    "fig09_noise.png",
    "fig10_pce_vs_rls.png",
    "fig11_peers.png",
    "fig12_montecarlo.png",
    "fig13_load_change.png",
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
    "montecarlo",
    "montecarlo_edges",
    "load_change",
}


def _python(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return run_while_working([sys.executable, *args], cwd=cwd)


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("repro")
    # Through the shim the docs name, from another folder: it runs `python -m tools.paper` on
    # this checkout wherever it is called from.
    proc = _python(str(SHIM), "--quick", "--out", str(out), cwd=out)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


def _pce_spec() -> Spec:
    specs = registry(RlsChoice(RlsConfig()), RlsChoice(RlsConfig()))
    return next(s for s in specs if s.name == "PCE")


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
    assert names == [
        "PCE-ML", "PCE", "RLS (chosen)", "RLS (defaults)", "RLS (defaults, unclamped)", "EKF"
    ]
    # Every estimator table has one row (group) per registered estimator, in registry order.
    registered = [e["name"] for e in data["estimators"]]
    assert names == registered
    for name in ("cpu", "calibration", "montecarlo", "montecarlo_edges", "load_change"):
        rows = [r[0] for r in tables[name]["rows"]]
        assert list(dict.fromkeys(r for r in rows if not r.startswith("PCE S="))) == registered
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


def test_report_redraws_the_page_from_results_json_alone(quick: Path, tmp_path: Path) -> None:
    data = json.loads((quick / "results.json").read_text())
    orders = data["tables"]["orders"]
    row = next(r for r in orders["rows"] if r[0] == "7")
    row[orders["columns"].index("mass err worst [%]")] = 42.0
    (tmp_path / "results.json").write_text(json.dumps(data))
    proc = _python("-m", "tools.paper", "report", "--out", str(tmp_path), cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    old = (quick / "results.md").read_text().splitlines()
    new = (tmp_path / "results.md").read_text().splitlines()
    changed = [(a, b) for a, b in zip(old, new, strict=True) if a != b]
    # The edited cell reaches its table row and the finding computed from it; nothing else moves.
    assert len(changed) == 2, changed
    finding, table_row = (b for _, b in changed)
    assert "does NOT hold" in finding and "42.00 % mass" in finding
    assert table_row.startswith("| 7 | 72 |") and "| +42.00 |" in table_row
    for name in FIGURES:
        assert (tmp_path / "figures" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name


def test_the_report_needs_neither_simulator_nor_estimators() -> None:
    code = (
        "import sys, tools.paper.report; "
        "print([m for m in sys.modules if m.startswith(('can_mass.sim', 'can_mass.estimation'))])"
    )
    proc = _python("-c", code, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip() == "[]"


def test_command_errors_are_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["report", "--out", str(tmp_path)]) == 2
    assert f"{tmp_path / 'results.json'} does not exist" in capsys.readouterr().err
    # Checked before anything runs: nothing is written.
    assert cli.main(["--mc-speeds", "3.2", "-1", "--out", str(tmp_path)]) == 2
    assert capsys.readouterr().err == "error: Monte Carlo speeds (3.2, -1.0) m/s must be > 0\n"
    assert not any(tmp_path.iterdir())


def test_montecarlo_tiny_run_measures_each_group(tmp_path: Path) -> None:
    cfg = MonteCarloConfig(
        seeds=(5,),
        speeds=(3.2,),
        duration=40.0,
        check_times=(20.0, 40.0),
        calib_from=20.0,
        edge_seeds=(5,),
        targets=((20.0, 3.0), (40.0, 2.0)),
    )
    masses = montecarlo.drawn_masses(cfg)
    assert masses.shape == (1, 4) and np.all((masses >= 700.0) & (masses <= 1800.0))
    # A seed's masses do not depend on how many seeds run.
    np.testing.assert_array_equal(montecarlo.drawn_masses(replace(cfg, seeds=(5, 6)))[0], masses[0])
    res = montecarlo.run(cfg, [_pce_spec()])
    stats = res.stats["PCE"][3.2]
    # The same drives, simulated and estimated alone: the batch bookkeeping put each column in
    # its group (the edge drive at 1800 kg is the third).
    base = Scenario(speed=3.2, duration=40.0, seed=5)
    drives = [replace(base, masses=tuple(masses[0])), replace(base, masses=(1800.0,) * 4)]
    for sim, group in zip(simulate_many(drives), (stats.random, stats.edges[1800.0]), strict=True):
        est = PceEstimator(PceConfig(), count=4).run(sim.zu_dd, sim.zs_dd)
        err = np.abs(est.mass - sim.mass) / sim.mass
        np.testing.assert_allclose(group.abs_err[40.0], err[-1], rtol=1e-9)
        np.testing.assert_allclose(group.abs_err[20.0], err[round(20.0 / TS)], rtol=1e-9)
        late = np.abs(est.mass - sim.mass)[round(20.0 / TS) :]
        assert group.within() == pytest.approx(
            (
                np.mean(late <= est.mass_std[round(20.0 / TS) :]),
                np.mean(late <= 2 * est.mass_std[round(20.0 / TS) :]),
            )
        )
    rec = montecarlo.record(res)
    (row,) = rec["tables"]["montecarlo"]["rows"]
    cols = rec["tables"]["montecarlo"]["columns"]
    assert row[cols.index("abs err 40 s worst [%]")] == pytest.approx(
        100 * stats.random.abs_err[40.0].max()
    )
    missed = [f"{t:g} s" for t, limit in cfg.targets if 100 * stats.random.abs_err[t].max() > limit]
    for k, (w, (lo, hi)) in enumerate(zip(stats.random.within(), cfg.calib_targets, strict=True)):
        if not lo <= 100 * w <= hi:
            missed.append(f"{k + 1} sigma")
    assert row[-1] == ("met" if not missed else "missed: " + ", ".join(missed))


def test_load_change_steps_the_changed_corners_only() -> None:
    cfg = LoadChangeConfig(
        seeds=(1,), duration=30.0, change_at=12.0, stop_s=4.0, ramp_s=2.0, after_s=10.0
    )
    sim = simulate_many([load_change.scenario(cfg, 1)])[0]
    k = Scenario.event_index(cfg.change_at)
    assert sim.speed[k] == 0.0  # loaded while stopped, as the simulator requires
    np.testing.assert_array_equal(sim.mass[k - 1], [803.0] * 4)
    np.testing.assert_array_equal(sim.mass[k], [803.0, 803.0, 1153.0, 1153.0])
    res = load_change.run(cfg, [_pce_spec()])
    groups = res.groups["PCE"]
    assert groups["changed"].truth[-1] == 1153.0 and groups["unchanged"].truth[-1] == 803.0
    est = PceEstimator(PceConfig(), count=4).run(sim.zu_dd, sim.zs_dd).mass
    after = round((cfg.change_at + cfg.after_s) / TS)
    err = np.abs(est[after] - sim.mass[after]) / sim.mass[after]
    np.testing.assert_allclose(groups["changed"].abs_err["10 s after"], err[2:], rtol=1e-9)
    np.testing.assert_allclose(groups["unchanged"].abs_err["10 s after"], err[:2], rtol=1e-9)


def test_bad_experiment_configs_are_refused() -> None:
    with pytest.raises(ConfigError, match=r"times \[120.0, 300.0\] s must lie in the drive"):
        MonteCarloConfig(duration=100.0)
    with pytest.raises(ConfigError, match=r"must be some of 0\.\.3, not all"):
        LoadChangeConfig(changed_corners=(0, 1, 2, 3))
    with pytest.raises(ConfigError, match="must lie inside the 100 s drive"):
        LoadChangeConfig(duration=100.0)


def test_prefiltered_rls_steps_as_it_runs() -> None:
    rng = np.random.default_rng(3)
    zu = rng.normal(0.0, 9.3, (400, 3))
    zs = 0.4 * zu + rng.normal(0.0, 0.5, zu.shape)
    est = PrefilteredRls(RlsConfig(warmup=0.5), 3.0, count=3)
    whole = est.run(zu, zs)
    est.reset()
    for u, z in zip(zu, zs, strict=True):
        est.step(u, z)
    np.testing.assert_allclose(est.inner.mass, whole.mass[-1], rtol=1e-12)
    np.testing.assert_allclose(est.inner.damping, whole.damping[-1], rtol=1e-12)


def test_time_within_stays_inside_to_the_end() -> None:
    err = np.array([[0.5, 0.01, 0.5], [0.2, 0.01, 0.01], [0.05, 0.01, 0.3], [0.04, 0.01, 0.2]])
    t = time_within(err, 0.1)
    # Column 0: last outside at sample 1 -> stays inside from sample 2; column 1: always
    # inside; column 2: outside at the end -> never.
    assert t[0] == pytest.approx(2 * TS)
    assert t[1] == 0.0
    assert math.isinf(t[2])


def test_table_marks_never_and_formats() -> None:
    tab = Table("x", ["a", "t b [s]"])
    tab.add("row", (math.inf, ".1f"))
    tab.add("row2", (1.25, ".1f"))
    assert tab.as_json()["rows"] == [["row", None], ["row2", 1.25]]
    md = tab.markdown().splitlines()
    assert md[2] == "| row | never |"
    assert md[3] == "| row2 | 1.2 |"
    # The page renders from results.json: the same text from the stored numbers and formats.
    again = Table.from_json("x", json.loads(json.dumps(tab.as_json())))
    assert again.markdown() == tab.markdown()
    with pytest.raises(ValueError, match="row has 1 cells, expected 2"):
        tab.add("short")
