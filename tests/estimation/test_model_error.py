"""Issue 20: an honest std under model error, and the residual-misfit test.

The published std holds the profile's spring and gain tolerances (accelerations fix only
``k_s / m``); the vehicle estimator flags a model that does not fit the data (a body sensor
5 % off) within 120 s, and says nothing on the correct model."""

from __future__ import annotations

from dataclasses import replace
from functools import cache
from pathlib import Path

import numpy as np
import pytest

import can_mass.vehicles
from can_mass import VehicleProfile
from can_mass.core.corners import RUN, CornerState, Thresholds, Validity, judge
from can_mass.estimation import PceMlConfig, PceMlEstimator, VehicleConfig, VehicleEstimator
from can_mass.sim import Scenario, SimResult, simulate
from can_mass.wire.dbc import EstStatus

HMMWV = VehicleProfile.named("hmmwv")
TS = 0.005


@cache
def drive() -> SimResult:
    """60 s of the hmmwv at 8 m/s (the misfit test's first flag came at 30-34 s on such)."""
    return simulate(Scenario(duration=60.0, speed=8.0, vehicle=HMMWV, total_mass=4800.0,
                             cg_from_front=1.5, cg_lateral=0.05, seed=21))  # fmt: skip


def test_a_body_sensor_5_percent_off_is_flagged_and_the_correct_model_is_not() -> None:
    d = drive()
    ok = VehicleEstimator(VehicleConfig(profile=HMMWV)).run(d.zu_dd, d.zs_dd)
    assert not ok.model_misfit.any()
    assert ok.misfit_gain.max() < VehicleConfig().misfit_gain
    est = VehicleEstimator(VehicleConfig(profile=HMMWV))
    off = est.run(d.zu_dd, d.zs_dd * np.array([1.05, 1.0, 1.0, 1.0]))  # FL reads 5 % high
    first = np.flatnonzero(off.model_misfit)
    assert first.size and first[0] * TS < 60.0, "not flagged within 60 s (acceptance: 120 s)"
    assert est.model_misfit and est.model_misfit_count == 1
    # Not named as a broken sensor: 5 % is below the sensor check's 15 %.
    assert not off.sensor_inconsistent.any()


def test_a_missing_spring_law_is_flagged_where_the_body_reaches_its_stops() -> None:
    """The example progressive spring and bump stops at 5052 kg, estimated on the plain
    hmmwv (its law missing): flagged within 60 s (acceptance: 120 s; measured 38 and 46 s at
    4 and 8 m/s, docs/ml_design.md). What the test sees there are the bump stops' impacts; on
    a light load the missing law is not reliably flagged (3951 kg: never, measured there
    too): a one-rate model fits those data as well as the law's linearization does."""
    truth = VehicleProfile.from_toml(
        Path(can_mass.vehicles.__file__).parent / "examples" / "hmmwv_progressive.toml"
    )
    d = simulate(Scenario(duration=60.0, speed=4.0, vehicle=truth, total_mass=5052.0,
                          cg_from_front=2.33, seed=1))  # fmt: skip
    est = VehicleEstimator(VehicleConfig(profile=HMMWV))
    run = est.run(d.zu_dd, d.zs_dd)
    first = np.flatnonzero(run.model_misfit)
    assert first.size and first[0] * TS < 60.0, "the missing law not flagged within 60 s"
    assert est.model_misfit_count >= 1


def test_the_judges_clip_hold_changes_no_estimate_and_no_fingerprint() -> None:
    """A reading at full scale every 0.5 s (FL's unsprung sensor): with the judges' 1 s hold
    after each, nothing is left to judge (the misfit statistic stays 0); without it the same
    drive is judged. The estimates are bit for bit the same, and so is the fingerprint."""
    d = drive()
    zu = d.zu_dd.copy()
    zu[::100, 0] = 163.84  # clipped, every 0.5 s
    runs = {}
    for hold in (0.0, 1.0):
        cfg = VehicleConfig(profile=HMMWV, misfit_clip_hold_s=hold)
        runs[hold] = VehicleEstimator(cfg).run(zu, d.zs_dd)
    assert runs[0.0].misfit_gain.max() > 0.0
    assert runs[1.0].misfit_gain.max() == 0.0 and not runs[1.0].model_misfit.any()
    np.testing.assert_array_equal(runs[0.0].total_mass, runs[1.0].total_mass)
    np.testing.assert_array_equal(runs[0.0].corner_load_std, runs[1.0].corner_load_std)
    judged = VehicleConfig(misfit_gain=0.5, misfit_clip_hold_s=3.0, misfit_window_s=30.0)
    assert judged.fingerprint() == VehicleConfig().fingerprint()


def test_a_misfit_makes_the_status_degraded_not_converged() -> None:
    corner = CornerState(last_k=1000, mode=RUN, adapted=10**6)
    fine = Validity(converged=True)
    limits = Thresholds(bridge=4, silent=20, fault=400, resettle=400, init=200)
    assert judge(corner, 1000, limits, fine) is EstStatus.CONVERGED
    assert judge(corner, 1000, limits, replace(fine, model_misfit=True)) is EstStatus.DEGRADED


def test_the_published_std_holds_the_tolerances_of_springs_and_gains() -> None:
    """PCE-ML per corner: relative variances add; the estimate and convergence stay."""
    d = drive()
    exact = replace(HMMWV, spring_tolerance=0.0, sensor_gain_tolerance=0.0)
    runs = {}
    for name, profile in (("nominal", HMMWV), ("exact", exact)):
        est = PceMlEstimator(PceMlConfig().for_vehicle(profile, 0), 2)
        runs[name] = (est.run(d.zu_dd[:, :2], d.zs_dd[:, :2]), est.converged.copy())
    nominal, exact_run = runs["nominal"][0], runs["exact"][0]
    np.testing.assert_array_equal(nominal.mass, exact_run.mass)
    np.testing.assert_array_equal(runs["nominal"][1], runs["exact"][1])
    tol = HMMWV.mass_scale_tolerance(0)
    assert tol == pytest.approx(0.051, abs=0.001)  # "about 5 %"
    np.testing.assert_allclose(
        nominal.mass_std[-1], np.hypot(exact_run.mass_std[-1], tol * nominal.mass[-1])
    )
    assert np.all(nominal.mass_std[-1] > 0.05 * nominal.mass[-1])
