"""Drive reports (``can-mass replay --report``) opened in headless Chromium: the figures
are there, with the data of the replay, and the file needs nothing but itself."""

from __future__ import annotations

import csv
import re
import shutil
from typing import Any

import pytest

from can_mass.cli import main
from can_mass.services.report import STATUS_COLOURS
from can_mass.wire.logs import write_log
from tests.support import drive


def _figures(page: Any) -> list[dict[str, Any]]:
    return page.eval_on_selector_all(
        "svg.fig",
        """figs => figs.map(f => ({
          label: f.getAttribute('aria-label'),
          points: (f.querySelector('polyline')?.getAttribute('points') || '').trim()
                    .split(/\\s+/).filter(Boolean).length,
          band: !!f.querySelector('polygon.band'),
          fills: [...f.querySelectorAll('rect[fill]')].map(r => r.getAttribute('fill')),
          width: f.getBoundingClientRect().width,
        }))""",
    )


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    """Two drives' logs (60 s and 20 s) and a file that is not a log, in one directory. The
    first is one body (the full-vehicle world) for the default vehicle estimator: four
    independent quarter cars are no rigid body, and its residual-misfit test (issue 20)
    rightly makes them DEGRADED."""
    folder = tmp_path_factory.mktemp("fleet")
    write_log(folder / "a.log", drive(duration=60.0, seed=1, model="full"))
    write_log(folder / "b.log", drive(duration=20.0, seed=2))
    shutil.copy(folder / "b.log", folder / "notes.txt")  # not a log: skipped
    return folder


def test_a_drive_report_renders_its_figures_from_the_replay(page, fleet, tmp_path, capsys):
    report, summary = tmp_path / "report.html", tmp_path / "summary.csv"
    args = ["replay", str(fleet / "a.log"), "--report", str(report), "--summary", str(summary)]
    assert main(args) == 0
    assert f"wrote {report}" in capsys.readouterr().err
    text = report.read_text()
    # Self-contained: no script, nothing fetched (no src, no link to a stylesheet or a CDN).
    assert "<script" not in text and not re.search(r"\ssrc=|<link|https?://(?!www\.w3)", text)
    page.goto(report.as_uri())
    figures = _figures(page)
    labels = [f["label"] for f in figures]
    assert labels == ["FL [kg]", "FR [kg]", "RL [kg]", "RR [kg]", "total [kg]", "statuses"]
    for fig in figures[:5]:
        assert fig["points"] >= 400 and fig["band"] and fig["width"] > 300, fig
        assert STATUS_COLOURS["CONVERGED"] in fig["fills"], fig
    assert STATUS_COLOURS["INIT"] in figures[5]["fills"]
    # The summary table holds the replay's own result (its --summary), to its 0.1 kg.
    with open(summary, encoding="utf-8") as f:
        table = list(csv.DictReader(f))
    expected = [float(row["mass_kg"]) for row in table]
    rows = page.eval_on_selector_all(
        "section:first-of-type tr", "rs => rs.slice(1).map(r => r.cells[1].textContent)"
    )
    assert [float(r) for r in rows] == pytest.approx(expected, abs=0.051)
    ok = page.locator("td", has_text=re.compile("^ok$")).locator("xpath=../td[2]").inner_text()
    assert int(ok) == int(table[0]["frames"]) > 0  # a clean log: every frame is ok


def test_per_file_reports_have_an_index_that_links_each(page, fleet, tmp_path, capsys):
    out = tmp_path / "reports"
    # The 20 s quarter-car drive: the per-corner estimator learns it within its 20 s (the
    # vehicle estimator, for one body, is still INIT there and draws no estimate).
    args = ["replay", str(fleet), "--per-file", "--report", str(out), "--model", "corner"]
    assert main(args) == 0
    assert "wrote 2 reports and" in capsys.readouterr().err
    page.goto((out / "index.html").as_uri())
    links = page.eval_on_selector_all("a", "as => as.map(a => a.textContent)")
    assert [link.rsplit("/", 1)[-1] for link in links] == ["a.log", "b.log"]
    page.click("text=b.log")
    assert page.url.endswith("0002-b.log.html")
    assert "b.log" in page.inner_text("h1")
    figures = _figures(page)
    assert all(f["points"] >= 100 for f in figures[:5]), figures
