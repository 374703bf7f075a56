"""tools/departures.py's bookkeeping on short drives (the figures are docs/results.md's)."""

from __future__ import annotations

from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from can_mass.sim import simulate
from tools import departures as dep

DURATION, COVER_FROM = 6.0, 3.0


@cache
def runs() -> tuple[dict[str, Any], ...]:
    return tuple(dep.measure((name, 0, DURATION, 1.0, COVER_FROM))
                 for name in ("nominal", "37 Hz vibration", "all"))  # fmt: skip


def test_the_departed_vehicle_and_scenario_differ_only_where_named() -> None:
    hm = dep.HMMWV
    both = dep.vehicle(("tyre", "unsprung"))
    for axle, base in ((both.front, hm.front), (both.rear, hm.rear)):
        assert axle.tyre_stiffness == pytest.approx(0.8 * base.tyre_stiffness)
        assert axle.unsprung_mass == pytest.approx(1.15 * base.unsprung_mass)
        assert axle.spring_stiffness == base.spring_stiffness  # what the estimator is given
    assert dep.vehicle(("bias",)) is hm
    nominal, noisy = dep.scenario((), 3, DURATION), dep.scenario(("noise", "bias"), 3, DURATION)
    assert nominal.bias == 0.0 and noisy.bias == dep.BIAS
    assert noisy.noise_std == pytest.approx(3.0 * nominal.noise_std)
    assert (nominal.model, nominal.masses, nominal.speed) == ("quarter-car", dep.MASSES, 8.0)


def test_the_vibration_is_a_37_hz_sine_added_to_every_channel() -> None:
    drive = simulate(dep.scenario((), 0, 1.0))
    zu, zs = dep.measured(drive, ("vibration",), 0.7, 5)
    shake = np.hstack([zu - drive.zu_dd, zs - drive.zs_dd])
    np.testing.assert_allclose(shake, dep.vibration(200, 8, 0.7, 5), atol=1e-12)
    assert np.max(np.abs(shake)) == pytest.approx(0.7, abs=0.01)
    # One period is 1/37 s: the sine repeats after 37 periods (200 samples = 1 s).
    full = dep.vibration(400, 8, 0.7, 5)
    np.testing.assert_allclose(full[200:], full[:200], atol=1e-9)
    untouched = dep.measured(drive, ("bias",), 0.7, 5)
    assert untouched[0] is drive.zu_dd and untouched[1] is drive.zs_dd


def test_shifts_are_against_the_same_seeds_nominal_and_the_table_has_every_row() -> None:
    results = list(runs())
    by = dep.shifts(results)
    for label in dep.ESTIMATORS:
        np.testing.assert_array_equal(by[("nominal", 0)][label]["shift"], np.zeros(4))
    r = results[2]
    moved = np.array(r["est"]["shipped"]["mass"]) - results[0]["est"]["shipped"]["mass"]
    want = 100.0 * moved / np.array(r["truth"])
    np.testing.assert_allclose(by[("all", 0)]["shipped"]["shift"], want)
    for res in results:
        assert res["truth"] == list(dep.MASSES)
        for label in dep.ESTIMATORS:
            in2 = np.asarray(res["est"][label]["in2"])
            assert in2.shape == (4,) and np.all((in2 >= 0.0) & (in2 <= 1.0))
        # The tolerance only widens the std.
        assert np.all(np.asarray(res["est"]["shipped"]["std"])
                      > np.asarray(res["est"]["tol 0"]["std"]))  # fmt: skip
    text = dep.tables(results, DURATION, COVER_FROM)
    rows = [line for line in text.splitlines() if line.startswith("| all |")]
    assert len(rows) == 2  # one per seed, one in the summary
    assert "over 1 seed(s), 2 departures and 4 corners" in text


@pytest.mark.parametrize(("shift", "verdict"), [(0.4, "PASS"), (0.6, "FAIL")])
def test_the_acceptance_line_follows_the_worst_shift(shift: float, verdict: str) -> None:
    nominal, departed = (dict(r) for r in runs()[:2])
    truth = np.array(nominal["truth"])
    moved = (np.array(nominal["est"]["shipped"]["mass"]) + shift / 100.0 * truth).tolist()
    departed["est"] = {k: {**v, "mass": moved} for k, v in departed["est"].items()}
    text = dep.tables([nominal, departed], DURATION, COVER_FROM)
    assert f"worst shift {shift:.2f} points" in text and f"**{verdict}**" in text


def test_main_replaces_its_section_in_results_md(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    page = tmp_path / "results.md"
    page.write_text("# Results\n\n<!-- departures:begin -->\nold\n<!-- departures:end -->\n",
                    encoding="utf-8")  # fmt: skip
    monkeypatch.setattr(dep, "RESULTS", page)
    argv = ["--seeds", "1", "--duration", "2", "--cover-from", "1", "--jobs", "1", "--write"]
    assert dep.main(argv) == 0
    out = page.read_text(encoding="utf-8")
    assert out.count("## Model departures (issue 20)") == 1 and "old" not in out
    assert "python -m tools.departures --seeds 1 --duration 2" in out
    assert out.count("| noise x3 | 0 |") == 1 and "7 runs in" in out
    assert "Acceptance (the robust row stays within 0.5 points)" in capsys.readouterr().out
