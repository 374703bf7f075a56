"""The full-vehicle world: one body on four suspensions (can_mass/sim/body.py, docs/vehicle.md)."""

import dataclasses

import numpy as np
import pytest

from can_mass.errors import ConfigError
from can_mass.sim import (
    BodyLoad,
    FullVehicleBank,
    LoadChange,
    Payload,
    QuarterCarBank,
    QuarterCarParams,
    Scenario,
    VehicleStream,
    simulate,
    simulate_many,
)
from can_mass.sim.terrain import class_gd0, load_default_ar_model
from can_mass.vehicles import VehicleProfile

HMMWV = VehicleProfile.named("hmmwv")
TRUCK = VehicleProfile.named("truck")
H = 0.005 / 4
STOP = ((0.0, 3.0), (4.0, 3.0), (6.0, 0.0), (12.0, 0.0), (14.0, 3.0))


def _tracks(steps, seed=1, speed=8.0):
    """A class-F profile under a wheel at ``speed``, (steps + 1,) [m], and the same 3.3 m behind."""
    model = load_default_ar_model()
    profile = model.generate(np.random.default_rng(seed), 20_000, class_gd0("F"))
    grid = model.ds * np.arange(20_000) - 10.0
    s = np.arange(steps + 1) * H * speed
    return np.interp(s, grid, profile), np.interp(s - 3.3, grid, profile)


def _run(bank, roads):
    """States before each step, (K, R, width)."""
    k = len(roads) - 1
    states = np.empty((k, bank.r, bank.w.shape[1]))
    bank.set_initial(roads[0])
    for i in range(k):
        states[i] = bank.w
        bank.step(roads[i], roads[i + 1])
    return states


def _quarter_cars(masses, roads):
    bank = QuarterCarBank(QuarterCarParams.from_axle(HMMWV.front), np.asarray(masses), H)
    k = len(roads) - 1
    states = np.empty((k, 4, 4))
    bank.set_initial(roads[0, 0])
    for i in range(k):
        states[i] = bank.w[:, :4]
        bank.step(roads[i, 0], roads[i + 1, 0])
    zs, zu, _ = bank.accelerations(states, roads[:-1, 0], np.zeros((k, 4)), bank.mass, bank.m0)
    return zs, zu


def _full(load, roads, **kw):
    bank = FullVehicleBank(HMMWV, [load], H, **kw)
    states = _run(bank, roads)
    n2 = 2 * bank.n
    out = bank.outputs(states[:, :, :n2], roads[:-1], np.zeros_like(roads[:-1]))
    return out["body_acc"][:, 0], out["unsprung_acc"][:, 0]


def _assert_same_signal(a, b):
    rms = np.sqrt(np.mean(b**2))
    assert np.max(np.abs(a - b)) < 1e-9 * rms, np.max(np.abs(a - b)) / rms


def test_identical_tracks_and_pitch_index_one_are_quarter_cars_at_the_static_loads():
    front, rear = _tracks(16_000)
    roads = np.stack([front, front, rear, rear], axis=-1)[:, None, :]
    load = BodyLoad.from_indices(HMMWV, 3900.0, 1.45, 0.0, pitch_index=1.0, roll_index=0.7)
    corners = HMMWV.static_corner_loads(3900.0, 1.45, 0.0)
    zs_full, zu_full = _full(load, roads)
    zs_q, zu_q = _quarter_cars(corners, roads)
    _assert_same_signal(zs_full, zs_q)
    _assert_same_signal(zu_full, zu_q)


def test_equal_front_and_rear_roads_and_roll_index_one_are_quarter_cars_in_roll():
    left, right = _tracks(16_000, seed=2)[0], _tracks(16_000, seed=3)[0]
    roads = np.stack([left, right, left, right], axis=-1)[:, None, :]
    load = BodyLoad.from_indices(HMMWV, 3400.0, 1.65, 0.0, pitch_index=0.8, roll_index=1.0)
    zs_full, zu_full = _full(load, roads)
    zs_q, zu_q = _quarter_cars([850.0] * 4, roads)
    _assert_same_signal(zs_full, zs_q)
    _assert_same_signal(zu_full, zu_q)


def test_the_full_scenario_with_coherent_tracks_equals_the_quarter_car_one():
    base = {"duration": 20.0, "seed": 4, "noise_std": 0.0, "speed": 6.0, "track_coherence": 1.0}
    full = simulate(Scenario(total_mass=4200.0, cg_from_front=1.5, cg_lateral=0.0, **base))
    corners = HMMWV.static_corner_loads(4200.0, 1.5, 0.0)
    quarter = simulate(Scenario(model="quarter-car", masses=corners, **base))
    np.testing.assert_array_equal(full.road[:, 0], full.road[:, 1])
    _assert_same_signal(full.zs_dd_true, quarter.zs_dd_true)
    _assert_same_signal(full.zu_dd_true, quarter.zu_dd_true)
    np.testing.assert_allclose(full.mass, quarter.mass, rtol=1e-12)


def _warp(res, vehicle):
    z = res.zs_dd_true
    tf, tr = vehicle.axle_track(0), vehicle.axle_track(1)
    return (z[:, 0] - z[:, 1]) / tf - (z[:, 2] - z[:, 3]) / tr


@pytest.mark.parametrize("rear_track", [None, 1.6])
def test_the_rigid_body_has_no_warp(rear_track):
    data = TRUCK.to_dict()
    if rear_track is not None:
        data["rear"]["track"] = rear_track
    vehicle = VehicleProfile.from_dict(data)
    res = simulate(
        Scenario(
            vehicle=vehicle, duration=10.0, seed=1, noise_std=0.0, total_mass=8000.0,
            cg_from_front=2.6, cg_lateral=0.1, pitch_index=1.2, roll_index=0.8,
        )
    )  # fmt: skip
    rms = np.sqrt(np.mean(res.zs_dd_true**2))
    assert rms > 0.5
    assert np.max(np.abs(_warp(res, vehicle))) < 1e-12 * rms
    # four independent quarter cars warp as much as they move
    quarter = simulate(Scenario(model="quarter-car", duration=10.0, seed=1, noise_std=0.0))
    assert np.std(_warp(quarter, HMMWV)) > 0.3 * np.sqrt(np.mean(quarter.zs_dd_true**2))


def _frame_errors(base, torsions):
    rigid = simulate(base)
    rms = np.sqrt(np.mean(rigid.zs_dd_true**2))
    out = []
    for torsion in torsions:
        res = simulate(dataclasses.replace(base, frame_torsion=torsion))
        out.append(np.sqrt(np.mean((res.zs_dd_true - rigid.zs_dd_true) ** 2)) / rms)
    return np.array(out), rigid


def test_a_stiffer_frame_tends_to_the_rigid_body():
    base = Scenario(duration=10.0, seed=2, noise_std=0.0, total_mass=3600.0, damper="linear")
    errors, _ = _frame_errors(base, (1e8, 1e9, 1e10, 1e11))
    assert errors[0] < 0.01
    assert np.all(errors[1:] < 0.2 * errors[:-1]), errors
    # with the switching damper too, to within the crossing correction's excitation of the
    # stiff twist mode (docs/vehicle.md)
    errors, _ = _frame_errors(dataclasses.replace(base, damper="piecewise"), (1e7, 1e9))
    assert errors[1] < 0.02 and errors[0] > 0.1
    # None is the rigid body itself, and a soft frame warps
    np.testing.assert_array_equal(
        simulate(dataclasses.replace(base, frame_torsion=None)).zs_dd_true,
        simulate(base).zs_dd_true,
    )
    soft = simulate(dataclasses.replace(base, frame_torsion=2e5))
    rms = np.sqrt(np.mean(soft.zs_dd_true**2))
    assert np.std(_warp(soft, HMMWV)) * HMMWV.track > 0.1 * rms


@pytest.mark.parametrize("torsion", [None, 2e5])
def test_energy_is_conserved_without_dampers(torsion):
    load = BodyLoad.from_indices(TRUCK, 7000.0, 2.4, -0.1, 1.15, 0.85)
    bank = FullVehicleBank(
        TRUCK, [load], H, damper="linear", linear_damping=0.0, frame_torsion=torsion
    )
    flat = np.zeros((1, 4))
    bank.set_initial(flat)
    n = bank.n
    bank.w[0, :n] = [0.03, 0.01, -0.02, *([0.015] if torsion else []), 0.0, 0.01, -0.01, 0.0]
    bank.w[0, n : 2 * n] = 0.05
    e0 = bank.energy(bank.w[:, : 2 * n], flat)[0]
    energies = []
    for _ in range(4000):
        bank.step(flat, flat)
        energies.append(bank.energy(bank.w[:, : 2 * n], flat)[0])
    assert e0 > 10.0
    assert np.max(np.abs(np.array(energies) / e0 - 1.0)) < 1e-9


def test_dampers_only_dissipate():
    load = BodyLoad.from_indices(HMMWV, 3600.0, 1.5, 0.05, 1.1, 0.9)
    bank = FullVehicleBank(HMMWV, [load], H)
    flat = np.zeros((1, 4))
    bank.set_initial(flat)
    bank.w[0, :7] = [0.05, 0.02, -0.03, 0.0, 0.0, 0.0, 0.0]
    energies = [bank.energy(bank.w[:, :14], flat)[0]]
    for _ in range(2000):
        bank.step(flat, flat)
        energies.append(bank.energy(bank.w[:, :14], flat)[0])
    e = np.array(energies)
    assert np.all(np.diff(e) <= 1e-9 * e[0])
    assert e[-1] < 0.01 * e[0]


def test_standing_still_on_a_warped_road_is_static_equilibrium():
    res = simulate(Scenario(duration=2.0, speed=0.0, seed=3, noise_std=0.0, total_mass=5000.0))
    assert np.ptp(res.road[0]) > 0.01  # the four wheels on four different heights
    assert np.max(np.abs(res.zs_dd_true)) < 1e-9
    assert np.max(np.abs(res.zu_dd_true)) < 1e-9


def _stop_scenario(**kw):
    return Scenario(**{"duration": 20.0, "speed_profile": STOP, "seed": 5, "noise_std": 0.0, **kw})


def test_a_payload_of_zero_kg_changes_nothing():
    plain = simulate(_stop_scenario())
    zero = simulate(_stop_scenario(payloads=(Payload(8.0, 0.0, 0.5, 0.3),)))
    for name in ("zs_dd_true", "zu_dd_true", "zs_dd", "mass", "total_mass", "pitch_inertia"):
        np.testing.assert_array_equal(getattr(zero, name), getattr(plain, name), err_msg=name)


def test_a_payload_moves_mass_cg_and_inertias_by_the_parallel_axis_theorem():
    sc = _stop_scenario(total_mass=3000.0, cg_from_front=1.5, cg_lateral=0.0)
    res = simulate(dataclasses.replace(sc, payloads=(Payload(8.0, 600.0, 2.7, 0.4),)))
    before, after = 8.0 / 0.005 - 1, 8.0 / 0.005
    m0, a0 = 3000.0, 1.5
    iyy0 = m0 * a0 * (3.3 - a0)
    ixx0 = m0 * 0.9 * 0.9
    a1, e1 = (m0 * a0 + 600.0 * 2.7) / 3600.0, 600.0 * 0.4 / 3600.0
    i = int(before)
    assert res.total_mass[i] == m0 and res.cg_from_front[i] == a0 and res.pitch_inertia[i] == iyy0
    j = int(after)
    assert res.total_mass[j] == pytest.approx(3600.0)
    assert res.cg_from_front[j] == pytest.approx(a1)
    assert res.cg_lateral[j] == pytest.approx(e1)
    assert res.pitch_inertia[j] == pytest.approx(
        iyy0 + m0 * (a0 - a1) ** 2 + 600.0 * (2.7 - a1) ** 2
    )
    assert res.roll_inertia[j] == pytest.approx(ixx0 + m0 * e1**2 + 600.0 * (0.4 - e1) ** 2)
    assert res.product_inertia[j] == pytest.approx(
        m0 * (a0 - a1) * (0.0 - e1) + 600.0 * (2.7 - a1) * (0.4 - e1)
    )
    np.testing.assert_allclose(res.mass[j], HMMWV.static_corner_loads(3600.0, a1, e1))
    np.testing.assert_allclose(res.mass.sum(axis=1), res.total_mass)
    np.testing.assert_allclose(res.axle_loads.sum(axis=1), res.total_mass)
    # the body sinks under the payload and settles: the rear sinks more than the front
    assert res.zs_dd_true[j, 2] < res.zs_dd_true[j, 0] < 0.0


def test_payload_errors_name_the_value_and_the_bound():
    with pytest.raises(ConfigError, match=r"payload at 2.0 s while moving"):
        _stop_scenario(payloads=(Payload(2.0, 100.0, 1.0, 0.0),))
    with pytest.raises(ConfigError, match=r"outside the wheels"):
        _stop_scenario(payloads=(Payload(8.0, 4000.0, 5.0, 0.0),))
    with pytest.raises(ConfigError, match=r"leaves a sprung mass -1000 kg, must be > 0"):
        _stop_scenario(payloads=(Payload(8.0, -4212.0, 1.0, 0.0),))
    with pytest.raises(ConfigError, match=r"Scenario.payloads .* belongs to the full model"):
        Scenario(model="quarter-car", speed_profile=STOP, payloads=(Payload(8.0, 1.0, 1, 0),))
    with pytest.raises(ConfigError, match=r"cg_from_front 3.5 m must be in \(0, 3.3\)"):
        Scenario(total_mass=3000.0, cg_from_front=3.5)
    with pytest.raises(ConfigError, match=r"track_coherence 1.5 must be in \[0, 1\]"):
        Scenario(track_coherence=1.5)
    with pytest.raises(ConfigError, match=r"frame_torsion -1.0 must be > 0"):
        Scenario(frame_torsion=-1.0)
    with pytest.raises(ConfigError, match=r"two different axles"):
        Scenario(model="quarter-car", vehicle=TRUCK)


def test_load_changes_make_the_load_of_the_new_corner_masses():
    res = simulate(_stop_scenario(load_changes=(LoadChange(8.0, None, 1000.0),)))
    np.testing.assert_allclose(res.mass[0], 803.0)
    np.testing.assert_allclose(res.mass[-1], 1000.0)
    assert res.total_mass[-1] == pytest.approx(4000.0)


def test_streaming_equals_batch_exactly_with_frame_payload_and_antialias():
    sc = _stop_scenario(
        vehicle=TRUCK, total_mass=6000.0, cg_from_front=2.5, frame_torsion=3e5,
        antialias_hz=60.0, payloads=(Payload(7.0, 800.0, 3.0, -0.2),), noise_std=0.3,
    )  # fmt: skip
    batch = simulate(sc)
    samples = list(VehicleStream(sc))
    for name, attr in (("zs_dd", "zs_dd"), ("zu_dd", "zu_dd"), ("zs_dd_true", "zs_dd_true"),
                       ("mass", "mass"), ("damping_force", "damping_force")):  # fmt: skip
        np.testing.assert_array_equal(
            np.array([getattr(s, attr) for s in samples]), getattr(batch, name), err_msg=name
        )
    np.testing.assert_array_equal([s.total_mass for s in samples], batch.total_mass)
    np.testing.assert_array_equal([s.roll_inertia for s in samples], batch.roll_inertia)
    np.testing.assert_array_equal(np.array([s.axle_loads for s in samples]), batch.axle_loads)


def test_simulate_many_equals_simulate_per_run():
    scenarios = [
        Scenario(
            duration=5.0,
            seed=s,
            total_mass=3000.0 + 400 * s,
            cg_lateral=0.05 * s,
            pitch_index=0.8 + 0.1 * s,
            track_coherence=0.3 * s,
        )
        for s in range(3)
    ]
    many = simulate_many(scenarios)
    for sc, res in zip(scenarios, many, strict=True):
        alone = simulate(sc)
        np.testing.assert_array_equal(res.zs_dd, alone.zs_dd)
        np.testing.assert_array_equal(res.zu_dd_true, alone.zu_dd_true)


def test_track_coherence_is_the_correlation_of_the_track_increments():
    for c in (0.0, 0.6, 1.0):
        res = simulate(Scenario(duration=40.0, seed=7, noise_std=0.0, track_coherence=c))
        dl, dr = np.diff(res.road[:, 0]), np.diff(res.road[:, 1])
        assert np.corrcoef(dl, dr)[0, 1] == pytest.approx(c, abs=0.05)


def test_indices_and_inertias_agree():
    load = BodyLoad.from_indices(TRUCK, 9000.0, 2.9, 0.12, 1.2, 0.75)
    assert load.pitch_index(TRUCK) == pytest.approx(1.2)
    assert load.roll_index(TRUCK) == pytest.approx(0.75)
    assert load.pitch_inertia == pytest.approx(1.2 * 9000.0 * 2.9 * 1.3)
    assert load.roll_inertia == pytest.approx(0.75 * 9000.0 * (1.0 - 0.12) * (1.0 + 0.12))
    sc = Scenario(total_mass=3000.0, pitch_inertia=2500.0, roll_inertia=900.0)
    assert sc.body_load.pitch_inertia == 2500.0 and sc.body_load.roll_inertia == 900.0
