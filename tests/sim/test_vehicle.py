"""The quarter-car world: the calibrated default, four corners, events, faults, streaming == batch.

Every scenario here asks for ``model="quarter-car"`` (the paper's world, whose numbers these
tests pin); tests/sim/test_full_vehicle.py has the full model's.
"""

import numpy as np
import pytest
from scipy.signal import lfilter

from can_mass.errors import ConfigError, InputError
from can_mass.sim import (
    CORNERS,
    WIRE_MAX,
    WIRE_MIN,
    LoadChange,
    QuarterCarParams,
    Scenario,
    SensorFault,
    VehicleStream,
    simulate,
    simulate_many,
)
from can_mass.sim.sensors import butter2_lowpass
from can_mass.wire.dbc import SensorStatus


def QuarterCarScenario(**fields):
    """A Scenario of the quarter-car world."""
    return Scenario(model="quarter-car", **fields)


STOP = ((0.0, 3.0), (8.0, 3.0), (10.0, 0.0), (20.0, 0.0), (22.0, 3.0))


@pytest.fixture(scope="module")
def default_run():
    return simulate(QuarterCarScenario(seed=0))


def test_result_shapes_and_sample_times(default_run):
    res = default_run
    t = 60_000
    np.testing.assert_array_equal(res.time, np.arange(t) * 0.005)
    for name in (
        "zs_dd",
        "zu_dd",
        "zs_dd_true",
        "zu_dd_true",
        "mass",
        "damping_force",
        "rel_velocity",
        "road",
    ):
        arr = getattr(res, name)
        assert arr.shape == (t, len(CORNERS)) and arr.dtype == np.float64, name
    assert res.sensor_status.dtype == np.uint8 and res.sensor_status.shape == (t, 4)
    assert res.present.dtype == bool and res.present.all()
    assert (res.sensor_status == SensorStatus.OK).all()
    np.testing.assert_array_equal(res.mass, 803.0)


def test_default_scenario_matches_the_paper_sigmas(default_run):
    # Section IV: noise-free std 3.6 (sprung) and 9.3 (unsprung) m/s^2, within 10%.
    s_s = default_run.zs_dd_true.std(axis=0)
    s_u = default_run.zu_dd_true.std(axis=0)
    assert np.all(np.abs(s_s / 3.6 - 1) < 0.10), s_s
    assert np.all(np.abs(s_u / 9.3 - 1) < 0.10), s_u
    assert abs(s_s.mean() / 3.6 - 1) < 0.05
    assert abs(s_u.mean() / 9.3 - 1) < 0.05


def test_measured_signals_carry_the_stated_noise_on_the_wire_grid(default_run):
    res = default_run
    for meas, true in ((res.zs_dd, res.zs_dd_true), (res.zu_dd, res.zu_dd_true)):
        err = meas - true
        assert np.all(np.abs(err.std(axis=0) / 0.54 - 1) < 0.02)
        assert np.all(np.abs(err.mean(axis=0)) < 0.01)
        counts = meas / 0.005
        np.testing.assert_allclose(counts, np.rint(counts), atol=1e-6)
    # Independent noise per channel and corner.
    e = np.concatenate([res.zs_dd - res.zs_dd_true, res.zu_dd - res.zu_dd_true], axis=1)
    corr = np.corrcoef(e.T)
    assert np.max(np.abs(corr - np.eye(8))) < 0.03


def test_damping_force_is_the_table_one_damper(default_run):
    v = default_run.rel_velocity
    np.testing.assert_allclose(
        default_run.damping_force, np.where(v > 0, 3428.0, 10571.0) * v, rtol=1e-14
    )
    assert (v > 0).mean() > 0.3 and (v < 0).mean() > 0.3  # both branches are exercised


def test_left_and_right_tracks_are_independent(default_run):
    # Compare road slopes, not levels: an integrated profile wanders.
    slope = np.diff(default_run.road, axis=0)
    corr = np.corrcoef(slope.T)
    assert abs(corr[0, 1]) < 0.05 and abs(corr[2, 3]) < 0.05
    acc = np.corrcoef(default_run.zu_dd_true.T)
    assert abs(acc[0, 1]) < 0.05


def test_rear_wheels_see_the_front_profile_delayed_by_wheelbase_over_speed():
    # 3.3 m at 3.3 m/s: exactly 1 s = 200 samples.
    res = simulate(QuarterCarScenario(duration=40.0, speed=3.3, seed=2))
    np.testing.assert_allclose(res.road[200:, 2], res.road[:-200, 0], atol=1e-12)
    np.testing.assert_allclose(res.road[200:, 3], res.road[:-200, 1], atol=1e-12)
    assert np.max(np.abs(res.road[200:, 2] - res.road[200:, 0])) > 1e-3
    # Once both axles are on the same road and at steady state, the rear responds
    # as the front did one second earlier.
    np.testing.assert_allclose(res.zs_dd_true[2200:, 2], res.zs_dd_true[2000:-200, 0], atol=1e-6)


def test_rear_follows_the_front_track_in_distance_at_variable_speed():
    res = simulate(QuarterCarScenario(duration=30.0, speed_profile=STOP, seed=4))
    s = res.distance
    late = s > 3.3 + 1.0
    front_at = np.interp(s[late] - 3.3, s, res.road[:, 0])
    # The front road is sampled every 5 ms (<= 1.5 cm at 3 m/s): interpolation error only.
    assert np.max(np.abs(res.road[late, 2] - front_at)) < 2e-3
    assert np.max(np.abs(res.road[late, 2] - res.road[late, 0])) > 1e-2


def test_standing_still_is_static_equilibrium():
    # At rest on the road (whose height under each tire is not 0): only rounding.
    res = simulate(QuarterCarScenario(duration=5.0, speed=0.0))
    assert np.max(np.abs(res.road[0])) > 1e-4
    for arr in (res.zs_dd_true, res.zu_dd_true, res.damping_force):
        assert np.max(np.abs(arr)) < 1e-10


def test_same_seed_same_numbers_other_seed_other_terrain_and_noise():
    a = simulate(QuarterCarScenario(duration=10.0, seed=7))
    b = simulate(QuarterCarScenario(duration=10.0, seed=7))
    c = simulate(QuarterCarScenario(duration=10.0, seed=8))
    np.testing.assert_array_equal(a.zs_dd, b.zs_dd)
    np.testing.assert_array_equal(a.zu_dd_true, b.zu_dd_true)
    assert not np.allclose(a.road, c.road)
    assert not np.allclose(a.zs_dd - a.zs_dd_true, c.zs_dd - c.zs_dd_true, atol=0.1)


def _events_scenario(**kw):
    base = {
        "duration": 30.0,
        "speed_profile": STOP,
        "seed": 5,
        "bias": (0.1, -0.2),
        "load_changes": (LoadChange(12.0, None, 1100.0), LoadChange(15.0, 2, 700.0)),
        "sensor_faults": (
            SensorFault("dropout", 0, 2.0, 3.0),
            SensorFault("stuck", 1, 4.0, 5.0),
            SensorFault("saturation", 2, 6.0, 6.5, channel="unsprung"),
            SensorFault("stuck", 3, 0.0, 0.5, channel="sprung", reported=False),
        ),
    }
    base.update(kw)
    return QuarterCarScenario(**base)


@pytest.mark.parametrize("antialias_hz", [None, 40.0])
def test_streaming_equals_batch_exactly(antialias_hz):
    sc = _events_scenario(antialias_hz=antialias_hz)
    res = simulate(sc)
    stream = VehicleStream(sc)
    samples = list(stream)
    assert stream.done and len(samples) == res.time.size
    assert [s.sample_index for s in samples[:3]] == [0, 1, 2]
    for field, attr in (
        ("zs_dd", "zs_dd"),
        ("zu_dd", "zu_dd"),
        ("zs_dd_true", "zs_dd_true"),
        ("zu_dd_true", "zu_dd_true"),
        ("mass", "mass"),
        ("damping_force", "damping_force"),
        ("road", "road"),
        ("status", "sensor_status"),
        ("present", "present"),
    ):
        got = np.array([getattr(s, field) for s in samples])
        np.testing.assert_array_equal(got, getattr(res, attr), err_msg=field)
    with pytest.raises(InputError, match=r"cannot advance 1 samples from sample 6000"):
        stream.step()


def test_simulate_many_equals_simulate_per_run():
    scen = [QuarterCarScenario(duration=20.0, seed=s) for s in range(3)]
    scen.append(QuarterCarScenario(duration=10.0, seed=9, damper="linear"))  # its own group
    many = simulate_many(scen)
    assert [r.scenario for r in many] == scen
    for sc, r in zip(scen, many, strict=True):
        one = simulate(sc)
        np.testing.assert_allclose(r.zs_dd_true, one.zs_dd_true, rtol=0, atol=1e-12)
        np.testing.assert_allclose(r.zu_dd_true, one.zu_dd_true, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(r.road, one.road)
    with pytest.raises(ConfigError, match=r"no scenarios"):
        simulate_many([])
    with pytest.raises(ConfigError, match=r"scenario 0 is a str, not a Scenario"):
        simulate_many(["fast"])  # type: ignore[list-item]


def test_load_change_during_a_stop_changes_the_mass():
    res = simulate(_events_scenario())
    t = res.time
    before, after12, after15 = t < 12.0, (t >= 12.0) & (t < 15.0), t >= 15.0
    np.testing.assert_array_equal(res.mass[before], 803.0)
    np.testing.assert_array_equal(res.mass[after12], 1100.0)
    np.testing.assert_array_equal(res.mass[after15][:, [0, 1, 3]], 1100.0)
    np.testing.assert_array_equal(res.mass[after15][:, 2], 700.0)
    # The new load is a step of gravity force on the sprung mass.
    k = int(np.argmax(after12))
    np.testing.assert_allclose(
        res.zs_dd_true[k] - res.zs_dd_true[k - 1], -297.0 * 9.80665 / 1100.0, atol=0.02
    )
    # Settled by the end of the stop: the body rests again.
    stopped_late = (t > 19.0) & (t < 20.0)
    assert np.max(np.abs(res.zs_dd_true[stopped_late])) < 0.05


def test_faults_show_in_status_and_presence():
    res = simulate(_events_scenario())
    t = res.time
    drop = (t >= 2.0) & (t < 3.0)
    assert not res.present[drop, 0].any() and res.present[~drop, 0].all()
    assert np.isnan(res.zs_dd[drop, 0]).all() and np.isnan(res.zu_dd[drop, 0]).all()
    assert (res.sensor_status[drop, 0] == SensorStatus.FAULT).all()
    assert res.present[:, 1:].all()

    stuck = (t >= 4.0) & (t < 5.0)
    k0 = int(np.argmax(stuck))
    np.testing.assert_array_equal(res.zs_dd[stuck, 1], res.zs_dd[k0 - 1, 1])
    np.testing.assert_array_equal(res.zu_dd[stuck, 1], res.zu_dd[k0 - 1, 1])
    assert (res.sensor_status[stuck, 1] == SensorStatus.FAULT).all()
    assert (res.sensor_status[~stuck, 1] == SensorStatus.OK).all()

    sat = (t >= 6.0) & (t < 6.5)
    assert (res.sensor_status[sat, 2] == SensorStatus.SATURATED).all()
    assert np.isin(res.zu_dd[sat, 2], [WIRE_MIN, WIRE_MAX]).all()
    assert not np.isin(res.zs_dd[sat, 2], [WIRE_MIN, WIRE_MAX]).any()

    # A silent stuck sprung channel: constant value, status OK.
    silent = t < 0.5
    np.testing.assert_array_equal(res.zs_dd[silent, 3], 0.0)
    assert (res.sensor_status[silent, 3] == SensorStatus.OK).all()
    assert np.ptp(res.zu_dd[silent, 3]) > 0


def test_bias_shifts_the_measured_mean():
    res = simulate(_events_scenario(sensor_faults=()))
    np.testing.assert_allclose((res.zs_dd - res.zs_dd_true).mean(axis=0), 0.1, atol=0.02)
    np.testing.assert_allclose((res.zu_dd - res.zu_dd_true).mean(axis=0), -0.2, atol=0.02)


def test_a_lower_range_saturates_and_says_so():
    res = simulate(QuarterCarScenario(duration=20.0, accel_range=10.0, seed=1))
    over = np.abs(res.zu_dd_true) > 10.0 + 6 * 0.54  # beyond the range whatever the noise
    assert over.sum() > 10
    assert np.max(np.abs(res.zu_dd)) == 10.0
    assert (res.sensor_status[over] == SensorStatus.SATURATED).all()
    calm = (np.abs(res.zu_dd_true) < 10.0 - 6 * 0.54) & (np.abs(res.zs_dd_true) < 6.0)
    assert (res.sensor_status[calm] == SensorStatus.OK).all()


def test_noise_free_measurement_is_the_quantized_truth():
    res = simulate(QuarterCarScenario(duration=10.0, noise_std=0.0, seed=3))
    assert np.max(np.abs(res.zs_dd - res.zs_dd_true)) <= 0.0025 + 1e-12
    assert np.max(np.abs(res.zu_dd - res.zu_dd_true)) <= 0.0025 + 1e-12


def test_antialias_filter_is_the_same_butterworth_on_both_channels():
    # With one substep the filter runs at the output rate, so it can be checked
    # against scipy's lfilter on the true signals.
    sc = QuarterCarScenario(duration=10.0, noise_std=0.0, substeps=1, antialias_hz=5.0, seed=6)
    res = simulate(sc)
    b, a = butter2_lowpass(5.0, 200.0)
    for meas, true in ((res.zs_dd, res.zs_dd_true), (res.zu_dd, res.zu_dd_true)):
        assert np.max(np.abs(meas - lfilter(b, a, true, axis=0))) <= 0.0025 + 1e-9
    # The wheel-hop content (~8 Hz) is cut, the body motion (~1.2 Hz) passes.
    assert res.zu_dd.std() < 0.8 * res.zu_dd_true.std()
    assert res.zs_dd.std() > 0.8 * res.zs_dd_true.std()


def test_linear_damper_option():
    res = simulate(QuarterCarScenario(duration=10.0, damper="linear", seed=1))
    np.testing.assert_allclose(res.damping_force, 7000.0 * res.rel_velocity, rtol=1e-14)


def test_integration_converges_with_substeps():
    coarse = simulate(QuarterCarScenario(duration=20.0, seed=1, noise_std=0.0))
    fine = simulate(QuarterCarScenario(duration=20.0, seed=1, noise_std=0.0, substeps=16))
    for a, b in ((coarse.zs_dd_true, fine.zs_dd_true), (coarse.zu_dd_true, fine.zu_dd_true)):
        rms = np.sqrt(np.mean((a - b) ** 2, axis=0))
        assert np.all(rms < 0.01 * b.std(axis=0))


def test_tire_damping_option_changes_only_the_vehicle_response():
    base = simulate(QuarterCarScenario(duration=20.0, seed=2, noise_std=0.0))
    damped = simulate(
        QuarterCarScenario(duration=20.0, seed=2, noise_std=0.0, params=QuarterCarParams(bu=500.0))
    )
    assert np.isfinite(damped.zu_dd_true).all()
    assert damped.zu_dd_true.std() != base.zu_dd_true.std()
    np.testing.assert_array_equal(damped.road, base.road)
