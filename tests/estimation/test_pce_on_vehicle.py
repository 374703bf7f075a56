"""The PCE estimator against the vehicle simulator: the paper's headline, and calibration."""

import numpy as np
import pytest

from can_mass.estimation import PceConfig, PceEstimator
from can_mass.sim import LoadChange, Scenario, simulate_many

TS = 0.005


@pytest.fixture(scope="module")
def five_seeds():
    """Default off-road scenario (Table-I damper, 0.54 m/s^2 noise), 5 seeds x 4 corners."""
    runs = simulate_many([Scenario(model="quarter-car", seed=s) for s in range(5)])
    zu = np.concatenate([r.zu_dd for r in runs], axis=1)
    zs = np.concatenate([r.zs_dd for r in runs], axis=1)
    assert np.isfinite(zu).all() and np.isfinite(zs).all()  # no dropouts by default
    res = PceEstimator(PceConfig(), count=zu.shape[1]).run(zu, zs)
    return res, np.concatenate([r.mass for r in runs], axis=1)


def test_paper_headline_within_10_percent_by_120_s(five_seeds):
    res, truth = five_seeds
    err = np.abs(res.mass / truth - 1)
    # Every corner of every seed is within 10 % from 120 s to the end of the 300 s run.
    assert err[round(120 / TS) - 1 :].max() < 0.10
    # Measured: median 2.1 %, worst 4.9 % at 120 s.
    assert np.median(err[round(120 / TS) - 1]) < 0.04


def test_confidence_is_calibrated_on_the_nonlinear_vehicle(five_seeds):
    res, truth = five_seeds
    err = np.abs(res.mass - truth)
    samples = [round(t / TS) - 1 for t in range(20, 301, 10)]
    within_1 = np.mean([np.mean(err[k] < res.mass_std[k]) for k in samples])
    within_2 = np.mean([np.mean(err[k] < 2 * res.mass_std[k]) for k in samples])
    # Neither over-confident nor uselessly wide (Gaussian: 0.68 and 0.95).
    assert 0.55 < within_1 < 0.95
    assert within_2 > 0.9
    assert np.median(res.mass_std[-1]) < 0.05 * 803


def test_cargo_loaded_at_a_stop_is_relearnt_and_flagged_meanwhile():
    # Stop at 100-120 s; at 110 s every corner goes from 803 to 1200 kg.
    profile = ((0.0, 3.2), (97.0, 3.2), (100.0, 0.0), (120.0, 0.0), (123.0, 3.2), (240.0, 3.2))
    runs = simulate_many(
        [
            Scenario(
                model="quarter-car",
                seed=s,
                duration=240.0,
                speed_profile=profile,
                load_changes=(LoadChange(110.0, None, 1200.0),),
            )
            for s in range(3)
        ]
    )
    zu = np.concatenate([r.zu_dd for r in runs], axis=1)
    zs = np.concatenate([r.zs_dd for r in runs], axis=1)
    truth = np.concatenate([r.mass for r in runs], axis=1)
    res = PceEstimator(PceConfig(), count=zu.shape[1]).run(zu, zs)
    err = np.abs(res.mass / truth - 1)
    k = lambda t: round(t / TS) - 1  # noqa: E731
    assert err[k(95)].max() < 0.10
    # Right after the load change the estimate is stale, and its std says so.
    assert np.all(res.mass_std[k(125)] > 0.05 * res.mass[k(125)])
    # Within a minute of driving again (measured: worst 6.9 % at 160 s) it has re-learnt.
    assert err[k(180) :].max() < 0.10
