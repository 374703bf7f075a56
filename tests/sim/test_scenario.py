"""Scenario: defaults, validation (value and bound in every message), speed and distance."""

import dataclasses

import numpy as np
import pytest

from can_mass.errors import ConfigError
from can_mass.sim.model import QuarterCarParams
from can_mass.sim.scenario import (
    CORNERS,
    DEFAULT_CLASS,
    DEFAULT_SPEED,
    LoadChange,
    Scenario,
    SensorFault,
)
from can_mass.vehicles import VehicleProfile

STOP = ((0.0, 3.0), (10.0, 3.0), (12.0, 0.0), (20.0, 0.0), (22.0, 3.0))


def test_defaults_are_the_calibrated_off_road_scenario():
    sc = Scenario()
    assert CORNERS == ("FL", "FR", "RL", "RR")
    assert sc.duration == 300.0 and sc.n_samples == 60_000
    assert sc.speed == DEFAULT_SPEED and sc.speed_profile is None
    assert sc.terrain_class == DEFAULT_CLASS
    assert sc.masses == (803.0,) * 4
    assert sc.damper == "piecewise" and sc.linear_damping == 7000.0
    assert sc.noise_std == 0.54 and sc.bias == 0.0 and sc.antialias_hz is None
    assert sc.model == "full" and sc.vehicle == VehicleProfile.named("hmmwv")
    assert sc.wheelbase is None and sc.axle_distance == 3.3
    assert sc.params is None and sc.quarter_car_params == QuarterCarParams()


def test_scenario_is_frozen_and_hashable():
    sc = Scenario(seed=3)
    with pytest.raises(dataclasses.FrozenInstanceError):
        sc.seed = 4  # type: ignore[misc]
    assert hash(sc) == hash(Scenario(seed=3))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"duration": -1.0}, r"duration -1.0 must be > 0"),
        ({"duration": 0.001}, r"duration 0.001 s is shorter than one sample"),
        ({"speed": -2.0}, r"speed -2.0 must be >= 0"),
        ({"terrain_class": "J"}, r"terrain_class 'J' is not an ISO 8608 class \(A..H\)"),
        ({"masses": (803.0, 803.0)}, r"masses has 2 values, expected 4"),
        ({"masses": (803.0, 0.0, 803.0, 803.0)}, r"masses 0.0 must be > 0"),
        ({"damper": "magic"}, r"damper 'magic' must be one of"),
        ({"linear_damping": -1.0}, r"linear_damping -1.0 must be >= 0"),
        ({"noise_std": -0.1}, r"noise_std -0.1 must be >= 0"),
        ({"bias": (0.1, 0.2, 0.3)}, r"bias \(0.1, 0.2, 0.3\) must be a float or 2 floats"),
        ({"bias": float("inf")}, r"bias inf must be finite"),
        ({"antialias_hz": 500.0}, r"antialias_hz 500.0 must be in \(0, 400\) Hz"),
        ({"accel_range": 200.0}, r"accel_range 200.0 must be in \(0, 163.835\]"),
        ({"seed": -1}, r"seed -1 must be an integer >= 0"),
        ({"wheelbase": 0.0}, r"wheelbase 0.0 must be > 0"),
        ({"substeps": 0}, r"substeps 0 must be an integer in \[1, 64\]"),
        ({"speed_profile": ()}, r"speed_profile is empty"),
        ({"speed_profile": ((0.0, 1.0), (0.0, 2.0))}, r"time 0.0 s must be > the previous 0.0"),
        ({"speed_profile": ((0.0, 1.0), (5.0, -1.0))}, r"speed_profile speed -1.0 m/s must be"),
        ({"speed_profile": ((-1.0, 1.0),)}, r"speed_profile time -1.0 s must be >= 0"),
    ],
)
def test_validation(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        Scenario(**kwargs)


def test_load_change_only_while_stopped():
    ok = Scenario(duration=30.0, speed_profile=STOP, load_changes=(LoadChange(15.0, None, 1200.0),))
    assert ok.load_changes[0].mass == 1200.0
    with pytest.raises(ConfigError, match=r"load change at 5.0 s while moving at 3 m/s"):
        Scenario(duration=30.0, speed_profile=STOP, load_changes=(LoadChange(5.0, 0, 900.0),))
    with pytest.raises(ConfigError, match=r"while moving at 1.5 m/s"):
        Scenario(duration=30.0, speed_profile=STOP, load_changes=(LoadChange(11.0, 0, 900.0),))
    # The default scenario never stops.
    with pytest.raises(ConfigError, match=r"while moving"):
        Scenario(load_changes=(LoadChange(10.0, 1, 900.0),))


@pytest.mark.parametrize(
    ("event", "match"),
    [
        (LoadChange(15.0, 4, 900.0), r"load change corner 4 must be 0..3 or None"),
        (LoadChange(15.0, 0, -5.0), r"load change mass -5.0 kg must be > 0"),
        (LoadChange(40.0, 0, 900.0), r"load change time 40.0 s must be in \[0, 30.0\) s"),
    ],
)
def test_load_change_validation(event, match):
    with pytest.raises(ConfigError, match=match):
        Scenario(duration=30.0, speed_profile=STOP, load_changes=(event,))


@pytest.mark.parametrize(
    ("fault", "match"),
    [
        (SensorFault("melted", 0, 1.0, 2.0), r"sensor fault kind 'melted' must be one of"),
        (SensorFault("stuck", 7, 1.0, 2.0), r"sensor fault corner 7 must be 0..3"),
        (SensorFault("stuck", 0, 2.0, 2.0), r"end_s 2.0 s must be > start_s 2.0 s"),
        (SensorFault("stuck", 0, -1.0, 2.0), r"start_s -1.0 s must be >= 0"),
        (SensorFault("stuck", 0, 1.0, 2.0, channel="left"), r"channel 'left' must be one of"),
    ],
)
def test_sensor_fault_validation(fault, match):
    with pytest.raises(ConfigError, match=match):
        Scenario(duration=10.0, sensor_faults=(fault,))


def test_wrong_event_types_are_refused():
    with pytest.raises(ConfigError, match=r"is not a LoadChange"):
        Scenario(load_changes=((1.0, 0, 900.0),))  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"is not a SensorFault"):
        Scenario(sensor_faults=(("stuck", 0, 1.0, 2.0),))  # type: ignore[arg-type]


def test_speed_and_distance_of_a_piecewise_linear_profile():
    sc = Scenario(duration=40.0, speed_profile=((0.0, 0.0), (10.0, 10.0), (20.0, 10.0)))
    t = np.array([0.0, 5.0, 10.0, 15.0, 20.0, 30.0])
    np.testing.assert_allclose(sc.speed_at(t), [0, 5, 10, 10, 10, 10])
    np.testing.assert_allclose(sc.distance_at(t), [0.0, 12.5, 50.0, 100.0, 150.0, 250.0])
    # A profile starting later holds its first speed before it.
    late = Scenario(duration=10.0, speed_profile=((2.0, 4.0), (4.0, 0.0)))
    np.testing.assert_allclose(
        late.distance_at(np.array([1.0, 2.0, 4.0, 9.0])), [4.0, 8.0, 12.0, 12.0]
    )


def test_constant_speed_distance():
    sc = Scenario(speed=3.0)
    np.testing.assert_allclose(sc.distance_at(np.array([0.0, 1.0, 100.0])), [0.0, 3.0, 300.0])


def test_bias_pair():
    assert Scenario(bias=0.2).bias_pair == (0.2, 0.2)
    assert Scenario(bias=(0.1, -0.3)).bias_pair == (0.1, -0.3)
