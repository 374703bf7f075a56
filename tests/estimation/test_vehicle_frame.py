"""A frame that twists (issue 19): the vehicle estimator's eleventh unknown, the frame's
torsional stiffness, where the profile gives ``[prior] frame_torsion``.

The model's sensitivities are checked against finite differences, its stiff end against the
rigid body, and the estimator against can_mass.sim's twisting and rigid trucks (bounds
measured there, docs/ml_design.md, "A frame that twists")."""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import replace
from functools import cache

import numpy as np
import pytest
from scipy.signal import lfilter

from can_mass import VehicleProfile
from can_mass.errors import ConfigError, StateFileError
from can_mass.estimation import VehicleConfig, VehicleEstimator
from can_mass.estimation.rigid_body import (
    RIGID_THETA,
    SensitivityModel,
    frame_twist,
    twists,
    warp_vector,
)
from can_mass.sim import Scenario, SimResult, simulate

TRUCK = VehicleProfile.named("truck")
RIGID_TRUCK = replace(TRUCK, prior=replace(TRUCK.prior, frame_torsion=None))
TS = 0.005


@cache
def drive(frame_torsion: float | None, speed: float = 4.0, duration: float = 60.0) -> SimResult:
    """can_mass.sim's truck, a load off the centre, on its default terrain."""
    return simulate(
        Scenario(duration=duration, speed=speed, vehicle=TRUCK, total_mass=7000.0,
                 cg_from_front=2.9, cg_lateral=0.12, pitch_index=1.1, roll_index=0.9,
                 track_coherence=0.4, frame_torsion=frame_torsion, seed=5)
    )  # fmt: skip


def theta_of(d: SimResult, log_torsion: float) -> np.ndarray:
    """The simulated truck's own parameters (the dampers nominal), ``ln k_t`` as given."""
    f, r = TRUCK.front, TRUCK.rear
    return np.array([d.total_mass[-1], d.cg_from_front[-1], d.cg_lateral[-1],
                     d.pitch_inertia[-1], d.roll_inertia[-1], d.product_inertia[-1],
                     f.damper_extension, f.damper_compression, r.damper_extension,
                     r.damper_compression, log_torsion])  # fmt: skip


def model_outputs(profile: VehicleProfile, theta: np.ndarray, zu: np.ndarray):  # type: ignore[no-untyped-def]
    model = SensitivityModel(profile, theta, TS, 0.1)
    states, sens = model.advance(zu)
    return model.outputs(states, sens)


def test_the_profile_says_whether_the_frame_twists() -> None:
    assert twists(TRUCK) and VehicleEstimator(VehicleConfig(profile=TRUCK)).theta.shape == (
        RIGID_THETA + 1,
    )
    hmmwv = VehicleProfile.named("hmmwv")
    assert not twists(hmmwv)
    assert VehicleEstimator(VehicleConfig(profile=hmmwv)).theta.shape == (RIGID_THETA,)
    data = TRUCK.to_dict()
    assert data["prior"]["frame_torsion"] == [1.0e5, 1.0e9]
    assert VehicleProfile.from_dict(data).prior.frame_torsion == (1.0e5, 1.0e9)
    assert VehicleProfile.from_dict(tomllib.loads(TRUCK.to_toml())).prior == TRUCK.prior
    # A rigid profile's tables are what they were (saved states keep their fingerprints).
    assert "frame_torsion" not in VehicleProfile.named("hmmwv").to_dict()["prior"]
    for bad, words in (([3e7, 1e5], "below the high end"), ([0.0, 1e9], "frame_torsion[0]"),
                       ("stiff", "[low, high] pair")):  # fmt: skip
        data["prior"]["frame_torsion"] = bad
        with pytest.raises(ConfigError, match=re.escape(words)):
            VehicleProfile.from_dict(data)


def test_the_twist_mode_is_what_the_warp_check_sees() -> None:
    theta = theta_of(drive(None), math.log(1e6))
    j, dj, iw, diw = frame_twist(TRUCK, theta)
    # w^T j = 1 / |w_u| (the body's warp is the twist), whatever the load's CG, with
    # w_u = (1/t_f, -1/t_f, -1/t_r, 1/t_r) the warp vector before it is scaled to unit norm.
    tf, tr = TRUCK.axle_track(0), TRUCK.axle_track(1)
    unscaled = np.array([1 / tf, -1 / tf, -1 / tr, 1 / tr])
    assert float(warp_vector(TRUCK) @ j) == pytest.approx(1 / np.linalg.norm(unscaled), rel=1e-12)
    # the inertia: the roll inertia shared by the axle loads' fractions
    a, length = theta[1], TRUCK.wheelbase
    assert iw == pytest.approx(theta[4] * (length - a) * a / length**2, rel=1e-12)
    for k in range(len(theta)):  # derivatives by central differences
        h = 1e-6 * max(abs(theta[k]), 1.0)
        up, down = theta.copy(), theta.copy()
        up[k] += h
        down[k] -= h
        jp, _, ip, _ = frame_twist(TRUCK, up)
        jm, _, im, _ = frame_twist(TRUCK, down)
        np.testing.assert_allclose((jp - jm) / (2 * h), dj[k], atol=1e-7)
        assert (ip - im) / (2 * h) == pytest.approx(diw[k], abs=1e-6 * max(iw, 1.0))


def test_sensitivities_are_the_outputs_derivatives() -> None:
    d = drive(5e5)
    theta = theta_of(d, math.log(8e5))
    zu = d.zu_dd[:1200]
    _, dy = model_outputs(TRUCK, theta, zu)
    for k in range(len(theta)):
        h = 1e-6 * max(abs(theta[k]), 1.0 if k != 5 else math.sqrt(theta[3] * theta[4]))
        up, down = theta.copy(), theta.copy()
        up[k] += h
        down[k] -= h
        fd = (model_outputs(TRUCK, up, zu)[0] - model_outputs(TRUCK, down, zu)[0]) / (2 * h)
        err = np.linalg.norm(fd - dy[:, :, k]) / np.linalg.norm(fd)
        assert err < 1e-5, (k, err)


def test_the_model_is_the_simulators_twisting_frame() -> None:
    """At the simulated truck's own parameters the model's body accelerations are the
    simulator's (noise-free, both through the estimator's high-pass); a rigid body's are not.
    Measured: 0.14 m/s^2 rms against 3.6 for the rigid body (the accelerations are 6.1)."""
    d = drive(5e5)
    zu, zs = d.zu_dd_true[:6000], d.zs_dd_true[:6000]
    b, a = VehicleConfig(profile=TRUCK).highpass()

    def misfit(profile: VehicleProfile, theta: np.ndarray) -> float:
        y, _ = model_outputs(profile, theta, zu)
        return float(np.sqrt(np.mean(lfilter(b, a, y - zs, axis=0)[1000:] ** 2)))

    frame = misfit(TRUCK, theta_of(d, math.log(5e5)))
    rigid = misfit(RIGID_TRUCK, theta_of(d, 0.0)[:RIGID_THETA])
    assert frame < 0.1 * rigid
    assert frame < 0.05 * float(np.sqrt(np.mean(lfilter(b, a, zs, axis=0)[1000:] ** 2)))


@pytest.mark.slow
def test_a_twisting_frame_is_fitted_and_the_rigid_body_cannot_be() -> None:
    d = drive(5e5)
    r = VehicleEstimator(VehicleConfig(profile=TRUCK)).run(d.zu_dd, d.zs_dd)
    rigid = VehicleEstimator(VehicleConfig(profile=RIGID_TRUCK)).run(d.zu_dd, d.zs_dd)
    total = r.total_mass[-1] / d.total_mass[-1] - 1.0
    # Measured: -0.98 % in total (-0.88 % noise-free; the rigid truck's own error on this
    # drive is -0.5 %), 3 mm in a, k_t -2 %; the rigid body +2.2 % at the end, +7.4 % at 50 s.
    assert r.ready[-1] and not r.out_of_prior[-1]
    assert abs(total) < 0.015, total
    assert abs(r.cg_from_front[-1] - d.cg_from_front[-1]) < 0.02
    assert abs(r.frame_torsion[-1] / 5e5 - 1.0) < 0.1
    # the frame model's own error is in the 1-sigma (with the profile's spring tolerance)
    floor = VehicleConfig().frame_floor
    assert r.total_mass_std[-1] / r.total_mass[-1] > math.hypot(
        floor, TRUCK.mass_scale_tolerance(0)
    )
    assert np.max(np.abs(rigid.total_mass[-2000:] / d.total_mass[-1] - 1.0)) > 2 * abs(total)
    assert not r.sensor_inconsistent.any()
    assert np.all(np.isnan(rigid.frame_torsion))


@pytest.mark.slow
def test_a_rigid_truck_is_found_rigid() -> None:
    d = drive(None)
    r = VehicleEstimator(VehicleConfig(profile=TRUCK)).run(d.zu_dd, d.zs_dd)
    rigid = VehicleEstimator(VehicleConfig(profile=RIGID_TRUCK)).run(d.zu_dd, d.zs_dd)
    assert r.ready[-1]
    assert r.frame_torsion[-1] == math.inf  # the search's rigid fit won ...
    # ... and from then on it is the rigid body's estimator, sample for sample.
    after = int(np.flatnonzero(np.isinf(r.frame_torsion))[0])
    np.testing.assert_array_equal(r.total_mass[after + 1 :], rigid.total_mass[after + 1 :])
    assert abs(r.total_mass[-1] / d.total_mass[-1] - 1.0) < 0.015


def test_the_search_and_its_start() -> None:
    with pytest.raises(ConfigError, match="start_torsion"):
        VehicleEstimator(VehicleConfig(profile=TRUCK), start_torsion=-1.0)
    assert VehicleEstimator(VehicleConfig(profile=TRUCK), start_torsion=math.inf).theta.shape == (
        RIGID_THETA,
    )
    searched = VehicleEstimator(VehicleConfig(profile=TRUCK))
    assert len(searched._rivals) == 2  # the other start, and a rigid body
    assert [r.theta.shape[0] for r in searched._rivals] == [RIGID_THETA + 1, RIGID_THETA]
    started = VehicleEstimator(VehicleConfig(profile=TRUCK), start_torsion=2e6)
    assert not started._rivals
    assert started.theta[RIGID_THETA] == pytest.approx(math.log(2e6))


def test_state_round_trip_with_the_frame() -> None:
    d = drive(5e5, duration=20.0)
    est = VehicleEstimator(VehicleConfig(profile=TRUCK))
    est.run(d.zu_dd, d.zs_dd)
    state = est.state_dict()
    assert len(state["theta"]) == RIGID_THETA + 1
    other = VehicleEstimator(VehicleConfig(profile=TRUCK))
    other.load_state_dict(state)
    assert not other._rivals  # the state knows its frame
    assert other.theta[RIGID_THETA] == pytest.approx(est.theta[RIGID_THETA], abs=0.05)
    with pytest.raises(StateFileError):
        VehicleEstimator(VehicleConfig(profile=RIGID_TRUCK)).load_state_dict(state)
