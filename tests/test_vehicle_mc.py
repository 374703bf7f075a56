"""tools/vehicle_mc.py: ``--recompute vehicle`` reruns only the vehicle estimator on cached runs."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from tools import vehicle_mc

SENTINEL = 123.0


@pytest.mark.slow
def test_recompute_vehicle_keeps_the_baselines(tmp_path: Path) -> None:
    small = ["--seeds", "1", "--speeds", "4", "--duration", "35", "--payload-seeds", "0",
             "--jobs", "1", "--cache", str(tmp_path)]  # fmt: skip
    assert vehicle_mc.main(small) == 0
    (path,) = tmp_path.glob("*.json")
    first = json.loads(path.read_text(encoding="utf-8"))
    assert set(first["methods"]) == set(vehicle_mc.METHODS)
    for method in vehicle_mc.METHODS:
        first["methods"][method]["corner_300"] = SENTINEL
    path.write_text(json.dumps(first), encoding="utf-8")
    assert vehicle_mc.main([*small, "--cached-only", "--recompute", "vehicle"]) == 0
    again = json.loads(path.read_text(encoding="utf-8"))
    assert again["methods"]["PCE-ML"]["corner_300"] == SENTINEL
    assert again["methods"]["paper"]["corner_300"] == SENTINEL
    # The vehicle estimator was run again: its own figure, the same as the first time.
    assert again["methods"]["vehicle"]["corner_300"] != SENTINEL
    assert again["methods"]["vehicle"]["total"] == first["methods"]["vehicle"]["total"] != {}


def test_antialias_runs_are_their_own_drives_in_the_cache(tmp_path: Path) -> None:
    """``--antialias`` simulates another drive: its scenario filters, its cache file differs."""
    plain = vehicle_mc.draw(1, 4.0, 30.0)
    filtered = replace(plain, antialias_hz=50.0)
    assert plain.scenario().antialias_hz is None
    assert filtered.scenario().antialias_hz == 50.0
    assert vehicle_mc._cache_path(tmp_path, plain.__dict__) != vehicle_mc._cache_path(
        tmp_path, filtered.__dict__
    )
    legacy = {k: v for k, v in plain.__dict__.items() if k != "antialias_hz"}  # older caches
    assert vehicle_mc._cache_path(tmp_path, legacy) == vehicle_mc._cache_path(
        tmp_path, plain.__dict__
    )
