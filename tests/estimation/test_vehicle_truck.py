"""The vehicle estimator on the truck (issue 19's acceptance): clipped sensors cost in the
1-sigma, not in the estimate; a short drive below the clipping speeds is within a bound
measured on can_mass.sim (docs/ml_design.md, "The vehicle estimator")."""

from __future__ import annotations

from dataclasses import replace
from functools import cache
from typing import Any

import numpy as np
import pytest

from can_mass import VehicleProfile
from can_mass.errors import ConfigError
from can_mass.estimation import VehicleConfig, VehicleEstimator
from can_mass.sim import Scenario, SimResult, simulate

TRUCK = VehicleProfile.named("truck")
HMMWV = VehicleProfile.named("hmmwv")
FULL_SCALE = 163.0  # VehicleConfig.saturation


@cache
def drive(vehicle: str, speed: float, seed: int = 1) -> SimResult:
    """60 s of can_mass.sim's full vehicle on its default terrain, a rigid frame."""
    return simulate(
        Scenario(duration=60.0, speed=speed, vehicle=VehicleProfile.named(vehicle),
                 total_mass=8000.0 if vehicle == "truck" else 4500.0,
                 cg_from_front=2.6 if vehicle == "truck" else 1.7, cg_lateral=0.1,
                 pitch_index=1.1, roll_index=0.9, track_coherence=0.5, seed=seed)
    )  # fmt: skip


def clipped_share(d: SimResult, excited: np.ndarray) -> float:
    """Share of the excited samples with any of the eight readings at full scale."""
    readings = np.abs(np.concatenate((d.zu_dd, d.zs_dd), axis=1))
    at_scale = np.asarray(np.any(readings >= FULL_SCALE, axis=1), dtype=bool)
    return float(at_scale[excited].mean())


@pytest.mark.slow
def test_clipping_costs_in_the_std_and_not_in_the_estimate() -> None:
    d = drive("truck", 8.0)
    cfg = VehicleConfig(profile=TRUCK)
    r = VehicleEstimator(cfg).run(d.zu_dd, d.zs_dd)
    free = VehicleEstimator(VehicleConfig(profile=TRUCK, clip_rel_std=0.0, clip_cg_std=0.0))
    r0 = free.run(d.zu_dd, d.zs_dd)
    share = clipped_share(d, r.excited)
    # The world: the truck at 8 m/s clips (measured 6.8 % of the excited samples here).
    assert share > 0.03
    np.testing.assert_array_equal(r.total_mass, r0.total_mass)
    np.testing.assert_array_equal(r.cg_from_front, r0.cg_from_front)
    # The total's 1-sigma: the fit's and the clipping's in quadrature.
    rel, rel0 = r.total_mass_std[-1] / r.total_mass[-1], r0.total_mass_std[-1] / r0.total_mass[-1]
    assert rel == pytest.approx(np.hypot(rel0, cfg.clip_rel_std * share), rel=0.02)
    assert np.all(r.corner_load_std[-1] > r0.corner_load_std[-1])
    assert r.cg_from_front_std[-1] > r0.cg_from_front_std[-1]
    # ... and it covers the error (measured +0.64 % against 1.9 %).
    assert abs(r.total_mass[-1] / d.total_mass[-1] - 1.0) < 2.0 * rel


@pytest.mark.slow
def test_an_unclipped_drive_pays_nothing_for_clipping() -> None:
    d = drive("hmmwv", 8.0)
    r = VehicleEstimator(VehicleConfig(profile=HMMWV)).run(d.zu_dd, d.zs_dd)
    r0 = VehicleEstimator(VehicleConfig(profile=HMMWV, clip_rel_std=0.0, clip_cg_std=0.0)).run(
        d.zu_dd, d.zs_dd
    )
    assert clipped_share(d, r.excited) == 0.0
    np.testing.assert_allclose(r.total_mass_std, r0.total_mass_std, rtol=1e-12)
    np.testing.assert_allclose(r.corner_load_std, r0.corner_load_std, rtol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_a_short_truck_drive_below_the_clipping_speeds(seed: int) -> None:
    """60 s at 4 m/s, no clipping: measured -0.56 and -0.73 % in total (the truck's own model
    error, about -0.5 % on noise-free drives too), 3 mm and 0 mm in ``a``."""
    d = drive("truck", 4.0, seed)
    r = VehicleEstimator(VehicleConfig(profile=TRUCK)).run(d.zu_dd, d.zs_dd)
    assert clipped_share(d, r.excited) == 0.0
    assert r.ready[-1] and not r.out_of_prior[-1]
    assert abs(r.total_mass[-1] / d.total_mass[-1] - 1.0) < 0.015
    assert abs(r.cg_from_front[-1] - d.cg_from_front[-1]) < 0.02
    assert np.all(np.abs(r.corner_load[-1] / d.mass[-1] - 1.0) < 0.02)


def test_clip_settings_are_checked() -> None:
    for name in ("clip_hold_s", "clip_rel_std", "clip_cg_std"):
        with pytest.raises(ConfigError, match=name):
            changes: dict[str, Any] = {name: -0.1}
            replace(VehicleConfig(profile=TRUCK), **changes)
