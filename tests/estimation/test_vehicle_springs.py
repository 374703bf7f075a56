"""The vehicle estimator on a spring law (issue 20): the rates follow the load it estimates."""

from pathlib import Path

import numpy as np
import pytest

import can_mass
from can_mass import VehicleProfile
from can_mass.estimation import VehicleConfig, VehicleEstimator
from can_mass.estimation.rigid_body import SensitivityModel, spring_rates, stiffness_matrix
from can_mass.sim import Scenario, simulate
from tools.spring_mc import linear_profile

EXAMPLE = Path(can_mass.__file__).parent / "vehicles" / "examples" / "hmmwv_progressive.toml"


def _theta(mass, a=1.65, e=0.0):
    return np.array([mass, a, e, 0.9 * mass * a * (3.3 - a), 0.8 * mass * 0.81, 0.0,
                     3400.0, 10500.0, 3400.0, 10500.0])  # fmt: skip


def test_linear_springs_keep_their_one_rate():
    hmmwv = VehicleProfile.named("hmmwv")
    rates, slopes, _ = spring_rates(hmmwv, _theta(6000.0), (np.ones((50, 4)), np.ones(4)))
    assert np.array_equal(rates, np.full(4, 63528.0))
    assert not slopes.any()
    assert np.array_equal(stiffness_matrix(hmmwv, _theta(6000.0)), stiffness_matrix(hmmwv))


def test_a_heavier_estimate_means_stiffer_progressive_springs_with_the_right_derivative():
    profile = VehicleProfile.from_toml(EXAMPLE)
    light, _, _ = spring_rates(profile, _theta(3000.0))
    heavy, slopes, _ = spring_rates(profile, _theta(7000.0, a=2.0))
    assert np.all(heavy > 1.3 * light)
    assert heavy[2] > heavy[0]  # the CG behind: the rear corners carry more
    for j, step in ((0, 1.0), (1, 1e-4), (2, 1e-4)):
        theta = _theta(7000.0, a=2.0)
        theta[j] += step
        moved, _, _ = spring_rates(profile, theta)
        np.testing.assert_allclose((moved - heavy) / step, slopes[:, j], rtol=2e-2, atol=1e-3)


def test_a_jacked_up_suspension_works_on_a_softer_part_of_the_law():
    # The damper's mean force lifts the body while driving: the model's mean extension > 0.
    profile = VehicleProfile.from_toml(EXAMPLE)
    static, _, centre0 = spring_rates(profile, _theta(5000.0))
    rng = np.random.default_rng(1)
    x = 0.03 + 0.01 * rng.standard_normal((800, 4))
    driving, _, centre = spring_rates(profile, _theta(5000.0), (x, static))
    assert np.all(driving < 0.95 * static)
    # The mean deflection on the law's axis: 3 cm above the static one (less the curvature's).
    np.testing.assert_allclose(centre - x.mean(axis=0), centre0 - 0.03, atol=0.005)


def test_the_model_keeps_its_deflections_for_the_next_generation():
    profile = VehicleProfile.from_toml(EXAMPLE)
    model = SensitivityModel(profile, _theta(5000.0), 0.005, 0.1)
    rng = np.random.default_rng(2)
    model.advance(rng.standard_normal((400, 4)))
    assert model.history.shape == (80, 4)
    again = model.retarget(_theta(5200.0))
    assert np.array_equal(again.history, model.history)
    assert not np.array_equal(again.rates, model.rates)


@pytest.fixture(scope="module")
def progressive_drive():
    profile = VehicleProfile.from_toml(EXAMPLE)
    scenario = Scenario(vehicle=profile, total_mass=3500.0, cg_from_front=1.3, duration=45.0,
                        seed=5, speed=8.0)  # fmt: skip
    return profile, simulate(scenario)


def test_a_short_progressive_drive_with_the_law_and_without(progressive_drive):
    # Measured (this drive, 45 s): the law -1.2 %, one rate +16 % (a light load on a progressive
    # spring is softer than the rate at the prior's middle).
    profile, drive = progressive_drive
    law = VehicleEstimator(VehicleConfig(profile=profile)).run(drive.zu_dd, drive.zs_dd)
    assert abs(law.total_mass[-1] / 3500.0 - 1.0) < 0.03
    one_rate = VehicleConfig(profile=linear_profile(profile))
    before = VehicleEstimator(one_rate).run(drive.zu_dd, drive.zs_dd)
    assert before.total_mass[-1] / 3500.0 - 1.0 > 0.10
