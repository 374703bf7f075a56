"""The full-vehicle simulator on a spring law (issue 20): gravity sets the operating point."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import can_mass
from can_mass import ConfigError, VehicleProfile
from can_mass.sim import Scenario, simulate
from can_mass.sim.body import BodyLoad, FullVehicleBank
from can_mass.vehicles.springs import GRAVITY, SpringLaw

EXAMPLE = Path(can_mass.__file__).parent / "vehicles" / "examples" / "hmmwv_progressive.toml"
DRIVE = {"duration": 6.0, "seed": 4, "speed": 8.0, "noise_std": 0.0, "cg_lateral": 0.1}


def _axles(profile, **change):
    return dataclasses.replace(
        profile,
        front=dataclasses.replace(profile.front, **change),
        rear=dataclasses.replace(profile.rear, **change),
    )


def test_a_heavier_corner_sits_deeper_and_stiffer_on_a_progressive_spring():
    profile = VehicleProfile.from_toml(EXAMPLE)
    loads = [BodyLoad.from_indices(profile, m, 1.65, 0.0, 1.0, 1.0) for m in (3000.0, 7000.0)]
    bank = FullVehicleBank(profile, loads, 1.25e-3)
    light, heavy = bank.s0
    assert np.all(heavy > light + 0.1)  # 750 -> 1750 kg a corner: 10+ cm deeper
    assert np.all(bank.rates[1] > 1.4 * bank.rates[0])
    # Each static deflection carries its corner's load: F(s0) = m g (no bars, on the centre).
    law = profile.front.spring_law
    np.testing.assert_allclose(law.force(heavy), 1750.0 * GRAVITY, rtol=1e-9)


def test_standing_still_on_the_law_is_static_equilibrium():
    profile = VehicleProfile.from_toml(EXAMPLE)
    res = simulate(Scenario(vehicle=profile, total_mass=6000.0, cg_from_front=2.1,
                            **{**DRIVE, "speed": 0.0, "duration": 2.0}))  # fmt: skip
    assert np.max(np.abs(res.zs_dd_true)) < 1e-9
    assert np.max(np.abs(res.zu_dd_true)) < 1e-9


def test_a_one_rate_table_is_the_linear_spring_bit_for_bit():
    hmmwv = VehicleProfile.named("hmmwv")
    table = _axles(hmmwv, spring_force=((0.0, 0.0), (1.0, 63528.0)))
    assert table.front.linear_spring
    a = simulate(Scenario(vehicle=hmmwv, total_mass=5000.0, **DRIVE))
    b = simulate(Scenario(vehicle=table, total_mass=5000.0, **DRIVE))
    assert np.array_equal(a.zs_dd, b.zs_dd) and np.array_equal(a.zu_dd, b.zu_dd)


def test_the_laws_machinery_on_a_linear_spring_is_the_linear_model():
    # A stop 10 m away is never touched: the law's path (static solve, the residual held over
    # each step) must then be the linear model to rounding.
    hmmwv = VehicleProfile.named("hmmwv")
    far = _axles(hmmwv, bump_stop=(10.0, 1e5))
    assert not far.front.linear_spring
    a = simulate(Scenario(vehicle=hmmwv, total_mass=5000.0, **DRIVE))
    b = simulate(Scenario(vehicle=far, total_mass=5000.0, **DRIVE))
    rms = float(np.std(a.zs_dd_true))
    assert np.max(np.abs(a.zs_dd_true - b.zs_dd_true)) < 1e-10 * rms
    assert np.max(np.abs(a.zu_dd_true - b.zu_dd_true)) < 1e-10 * float(np.std(a.zu_dd_true))


def test_a_progressive_spring_makes_a_heavy_body_ring_faster_than_the_linear_one():
    # At 7000 kg the law's local rate is 1.2 x the one rate: the body's heave is stiffer, so the
    # body accelerations over the same road are larger than on the linear spring.
    law = VehicleProfile.from_toml(EXAMPLE)
    one_rate = _axles(law, spring_force=None, bump_stop=None, rebound_stop=None)
    a = simulate(Scenario(vehicle=law, total_mass=7000.0, **DRIVE))
    b = simulate(Scenario(vehicle=one_rate, total_mass=7000.0, **DRIVE))
    assert float(np.std(a.zs_dd_true)) > 1.05 * float(np.std(b.zs_dd_true))


def test_the_quarter_car_refuses_a_spring_law():
    with pytest.raises(ConfigError, match="the quarter-car model has a linear spring"):
        Scenario(model="quarter-car", vehicle=VehicleProfile.from_toml(EXAMPLE))


def test_the_law_interpolates_its_table_and_adds_its_stops():
    law = SpringLaw(((0.0, 0.0), (0.1, 5000.0), (0.2, 12000.0)), (0.25, 1e5), (0.02, 2e5))
    np.testing.assert_allclose(law.force([0.05, 0.15, 0.3, 0.0]),
                               [2500.0, 8500.0, 19000.0 + 5000.0, -4000.0])  # fmt: skip
    # The table goes on at its end rate (70 kN/m) beyond 0.2 m, the bump stop adds 1e5 x 0.05.
    # The local rate: continuous, the segments' rates between their midpoints.
    np.testing.assert_allclose(law.stiffness([0.05, 0.1, 0.15]), [50000.0, 60000.0, 70000.0])
    assert law.static_deflection(8500.0) == pytest.approx(0.15, abs=1e-12)
    k, dk = law.stiffness_at_load(6400.0 / GRAVITY)  # at 0.12 m, between the midpoints
    step = 1e-3
    k1, _ = law.stiffness_at_load(6400.0 / GRAVITY + step)
    assert dk == pytest.approx((k1 - k) / step, rel=1e-3)
