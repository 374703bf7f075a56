"""The vehicle estimator (issue 19): API, protocol, saved state, accuracy on a rigid-body drive."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from functools import cache

import numpy as np
import pytest

from can_mass import VehicleProfile
from can_mass.errors import ConfigError, InputError, StateFileError
from can_mass.estimation import Estimator, VehicleConfig, VehicleEstimator
from can_mass.estimation.rigid_body import (
    body_of_mass_matrix,
    corner_jacobian,
    mass_matrix,
    warp_vector,
)
from can_mass.sim import Scenario, SimResult
from can_mass.sim import simulate as simulate_full
from can_mass.sim.scenario import Payload

from .vehicle_drive import Drive, simulate

HMMWV = VehicleProfile.named("hmmwv")
TRUCK = VehicleProfile.named("truck")


@cache
def clean_drive() -> Drive:
    """20 s, nearly noise-free (0.05 m/s^2), 8 m/s, off-centre load: what the model must fit."""
    return simulate(HMMWV, 4800.0, 1.8, 0.1, pitch_index=1.1, roll_index=0.9,
                    duration=20.0, speed=8.0, noise=0.05, seed=5)  # fmt: skip


def test_warp_vector_is_the_left_null_space_of_the_body() -> None:
    for prof in (HMMWV, TRUCK):
        assert np.abs(warp_vector(prof) @ corner_jacobian(prof)).max() < 1e-12


def test_mass_matrix_round_trip() -> None:
    theta = np.array([5000.0, 1.7, 0.05, 12000.0, 3000.0, 40.0])
    assert np.allclose(body_of_mass_matrix(mass_matrix(theta)), theta)


def test_api_shapes_and_protocol() -> None:
    est = VehicleEstimator(VehicleConfig(profile=TRUCK))
    assert isinstance(est, Estimator)
    rng = np.random.default_rng(0)
    zu = rng.normal(0, 3.0, (300, 4))
    zs = 0.3 * zu + rng.normal(0, 0.5, (300, 4))
    r = est.run(zu, zs)
    scalars = ("total_mass", "total_mass_std", "cg_from_front", "cg_lateral",
               "cg_from_front_std", "cg_lateral_std", "pitch_inertia", "roll_inertia")  # fmt: skip
    for name in scalars:
        assert getattr(r, name).shape == (300,), name
    for name, width in (("corner_load", 4), ("corner_load_std", 4), ("axle_load", 2),
                        ("axle_load_std", 2), ("mass", 4), ("sensor_inconsistent", 4)):  # fmt: skip
        assert getattr(r, name).shape == (300, width), name
    # corner loads sum to the total, axle loads too
    assert np.allclose(r.corner_load.sum(axis=1), r.total_mass)
    assert np.allclose(r.axle_load.sum(axis=1), r.total_mass)
    lo, hi = TRUCK.prior.total_mass
    assert np.all((r.total_mass >= lo) & (r.total_mass <= hi))


def test_step_equals_run_and_bad_input_changes_nothing() -> None:
    rng = np.random.default_rng(1)
    zu = rng.normal(0, 3.0, (250, 4))
    zs = 0.3 * zu + rng.normal(0, 0.5, (250, 4))
    a, b = VehicleEstimator(), VehicleEstimator()
    r = a.run(zu, zs)
    for k in range(250):
        b.step(zu[k].tolist(), zs[k])
    assert np.array_equal(b.mass, r.mass[-1])
    assert b.total_mass == r.total_mass[-1]
    before = b.state_dict()
    with pytest.raises(InputError):
        b.step([0.0, np.nan, 0.0, 0.0], [0.0] * 4)
    with pytest.raises(InputError):
        b.step([0.0] * 3, [0.0] * 4)
    assert b.state_dict() == before


def test_one_vehicle_only() -> None:
    with pytest.raises(ConfigError):
        VehicleEstimator(count=8)


def test_clean_drive_is_recovered() -> None:
    d = clean_drive()
    r = VehicleEstimator(VehicleConfig(profile=HMMWV)).run(d.zu, d.zs)
    assert r.ready[-1]
    assert abs(r.total_mass[-1] / d.mass[-1] - 1.0) < 0.02
    assert abs(r.cg_from_front[-1] - d.a[-1]) < 0.05
    assert abs(r.cg_lateral[-1] - d.e[-1]) < 0.03
    assert np.all(np.abs(r.corner_load[-1] / d.loads[-1] - 1.0) < 0.04)


def test_standstill_learns_nothing() -> None:
    d = clean_drive()
    est = VehicleEstimator(VehicleConfig(profile=HMMWV))
    est.run(d.zu, d.zs)
    rng = np.random.default_rng(2)
    # Parked: both sensors read their noise alone.
    r = est.run(rng.normal(0, 0.05, (4000, 4)), rng.normal(0, 0.05, (4000, 4)))
    # The excitation measure forgets the drive within seconds; from then on nothing moves.
    assert not r.excited[1000:].any()
    assert np.all(r.total_mass[1000:] == r.total_mass[1000])
    assert np.all(r.total_mass_std[1000:] == r.total_mass_std[1000])


def test_state_round_trip_and_bad_states() -> None:
    d = clean_drive()
    est = VehicleEstimator(VehicleConfig(profile=HMMWV))
    est.run(d.zu[:2000], d.zs[:2000])
    state = json.loads(json.dumps(est.state_dict()))
    other = VehicleEstimator(VehicleConfig(profile=HMMWV))
    other.load_state_dict(state)
    assert other.total_mass == pytest.approx(est.total_mass, rel=1e-6)
    assert other.verifying == other.ready
    with pytest.raises(StateFileError):
        VehicleEstimator(VehicleConfig(profile=TRUCK)).load_state_dict(state)
    bad = dict(state, theta=[float("nan")] * 10)
    with pytest.raises(StateFileError):
        other.load_state_dict(bad)
    bad = dict(state, sts=[[1.0] * 10] * 9)
    with pytest.raises(StateFileError):
        other.load_state_dict(bad)


def test_reset_returns_to_the_prior() -> None:
    d = clean_drive()
    est = VehicleEstimator(VehicleConfig(profile=HMMWV))
    est.run(d.zu[:2000], d.zs[:2000])
    est.reset()
    assert not est.ready
    fresh = VehicleEstimator(VehicleConfig(profile=HMMWV))
    assert est.total_mass == fresh.total_mass


# ---------------------------------------------------------------------- on the full-vehicle sim
@cache
def full_drive(
    vehicle: str, frame_torsion: float | None = None, payload: bool = False
) -> SimResult:
    """A drive of can_mass.sim's full vehicle (60 s at 8 m/s; with ``payload``, 700 kg put on
    at a 10 s stop at 30 s and 50 s of driving after it)."""
    prof = VehicleProfile.named(vehicle)
    kw: dict[str, object] = {}
    duration = 60.0
    if payload:
        v = 8.0
        kw["speed_profile"] = ((0.0, v), (28.0, v), (30.0, 0.0), (40.0, 0.0), (42.0, v))
        kw["payloads"] = (Payload(35.0, 700.0, 0.8 * prof.wheelbase, -0.3),)
        duration = 92.0
    return simulate_full(
        Scenario(duration=duration, speed=8.0, vehicle=prof,
                 total_mass=0.5 * sum(prof.prior.total_mass), cg_from_front=0.5 * prof.wheelbase,
                 cg_lateral=0.05, pitch_index=1.1, roll_index=0.9, track_coherence=0.3,
                 frame_torsion=frame_torsion, seed=3, **kw)  # type: ignore[arg-type]
    )  # fmt: skip


@pytest.mark.slow
def test_full_vehicle_drive_is_recovered() -> None:
    d = full_drive("truck")
    r = VehicleEstimator(VehicleConfig(profile=TRUCK)).run(d.zu_dd, d.zs_dd)
    assert r.ready[-1] and not r.out_of_prior[-1]
    assert abs(r.total_mass[-1] / d.total_mass[-1] - 1.0) < 0.02
    assert abs(r.cg_from_front[-1] - d.cg_from_front[-1]) < 0.05
    assert np.all(np.abs(r.axle_load[-1] / d.axle_loads[-1] - 1.0) < 0.03)
    # The 1-sigma holds the profile's spring and gain tolerances (issue 20): "about 5 %" on an
    # uncalibrated truck, whatever the drive, while the fit itself is converged.
    tol = TRUCK.mass_scale_tolerance(0)
    assert tol * d.total_mass[-1] < r.total_mass_std[-1] < (tol + 0.01) * d.total_mass[-1]
    # A vehicle known exactly (tolerances 0) publishes the fit's own spread: neither absurdly
    # wide nor absurdly narrow. The truck at 8 m/s clips (7.8 % of its samples here), which
    # its 1-sigma pays for (VehicleConfig.clip_rel_std).
    exact = replace(TRUCK, spring_tolerance=0.0, sensor_gain_tolerance=0.0)
    est = VehicleEstimator(VehicleConfig(profile=exact))
    r0 = est.run(d.zu_dd, d.zs_dd)
    readings = np.abs(np.concatenate((d.zu_dd, d.zs_dd), axis=1))
    at_scale = np.asarray(np.any(readings >= 163.0, axis=1), dtype=bool)
    clip = VehicleConfig().clip_rel_std * float(at_scale[r0.excited].mean())
    assert 0.0005 < r0.total_mass_std[-1] / d.total_mass[-1] < math.hypot(0.02, clip)
    assert np.array_equal(r0.total_mass, r.total_mass)  # the tolerance changes no estimate


@pytest.mark.slow
def test_a_wrong_sensor_is_named_and_a_twisting_frame_is_not() -> None:
    clean = full_drive("hmmwv")
    est = VehicleEstimator(VehicleConfig(profile=HMMWV))
    est.run(clean.zu_dd, clean.zs_dd)
    assert not est.sensor_inconsistent_count.any()
    flipped = clean.zs_dd * np.array([1.0, 1.0, 1.0, -1.0])  # RR mounted upside down
    est = VehicleEstimator(VehicleConfig(profile=HMMWV))
    r = est.run(clean.zu_dd, flipped)
    assert r.sensor_inconsistent[-1].tolist() == [False, False, False, True]
    assert est.sensor_inconsistent_count[3] > 0 and not est.sensor_inconsistent_count[:3].any()
    twisting = full_drive("truck", frame_torsion=5e5)
    est = VehicleEstimator(VehicleConfig(profile=TRUCK))
    est.run(twisting.zu_dd, twisting.zs_dd)
    assert not est.sensor_inconsistent_count.any()


@pytest.mark.slow
def test_payload_at_a_stop_is_relearnt_and_parking_holds() -> None:
    d = full_drive("hmmwv", payload=True)
    r = VehicleEstimator(VehicleConfig(profile=HMMWV)).run(d.zu_dd, d.zs_dd)
    parked = (d.speed == 0.0) & (d.time > 33.0)  # stopped at 30 s; HOLD within 3 s
    held = r.total_mass[parked]
    assert np.all(held == held[0])  # no drift while parked
    end = -1  # 50 s of driving after the stop
    assert abs(r.total_mass[end] / d.total_mass[end] - 1.0) < 0.01
    assert abs(r.cg_from_front[end] - d.cg_from_front[end]) < 0.03


def test_samples_not_adapted_are_not_learnt() -> None:
    d = clean_drive()
    held = VehicleEstimator(VehicleConfig(profile=HMMWV))
    no = np.zeros(4, dtype=bool)
    for k in range(2000):
        held.step(d.zu[k], d.zs[k], adapt=no)
    assert not held.ready
    assert held.total_mass == VehicleEstimator(VehicleConfig(profile=HMMWV)).total_mass
    one_missing = np.array([True, True, False, True])  # a corner bridged: the body learns nothing
    for k in range(2000, 2400):
        held.step(d.zu[k], d.zs[k], adapt=one_missing)
    assert not held.ready
