"""The PCE maximum-likelihood estimator on the real simulator: accuracy, confidence, load
changes, standstill, the prior's edges, bad input, saved states."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import signal

from can_mass.errors import ConfigError, InputError, StateFileError
from can_mass.estimation import PceMlConfig, PceMlEstimator
from can_mass.estimation.collocation import tensor_value
from can_mass.estimation.likelihood import node_values, value_only
from can_mass.estimation.whitening import whitening_filter
from can_mass.sim import LoadChange, Scenario, simulate

TS = 0.005
MASSES = (700.0, 950.0, 1300.0, 1800.0)


def _at(t: float) -> int:
    return round(t / TS) - 1


@pytest.fixture(scope="module")
def noise_free() -> tuple[np.ndarray, np.ndarray]:
    """Table-I piecewise damper, no sensor noise, 60 s, the prior's edges and two inside."""
    res = simulate(
        Scenario(model="quarter-car", duration=60.0, masses=MASSES, noise_std=0.0, seed=3)
    )
    return res.zu_dd, res.zs_dd


@pytest.fixture(scope="module")
def noisy() -> tuple[np.ndarray, np.ndarray]:
    """The default off-road drive (0.54 m/s^2 noise), 120 s."""
    res = simulate(Scenario(model="quarter-car", duration=120.0, masses=MASSES, seed=11))
    return res.zu_dd, res.zs_dd


@pytest.mark.slow
def test_noise_free_masses_and_both_damper_branches(
    noise_free: tuple[np.ndarray, np.ndarray],
) -> None:
    res = PceMlEstimator(PceMlConfig(), count=4).run(*noise_free)
    # The model carries the piecewise damper (measured: -0.32 % at 30 s and -0.34 % at 60 s at
    # 950 kg, the rest within 0.18 %; unwhitened: 0.11 %). What is left is the sampled model's
    # own error, which the whitening filter weights more (docs/ml_design.md, section 5).
    np.testing.assert_allclose(res.mass[_at(30)], MASSES, rtol=0.004)
    np.testing.assert_allclose(res.mass[-1], MASSES, rtol=0.004)
    np.testing.assert_allclose(res.damping_ext[-1], 3428.0, rtol=0.03)  # type: ignore[index]
    np.testing.assert_allclose(res.damping_cmp[-1], 10571.0, rtol=0.03)  # type: ignore[index]
    np.testing.assert_allclose(res.damping[-1], 7000.0, rtol=0.03)


@pytest.mark.slow
def test_noisy_drive_is_accurate_and_its_confidence_covers_the_error(
    noisy: tuple[np.ndarray, np.ndarray],
) -> None:
    est = PceMlEstimator(PceMlConfig(), count=4)
    res = est.run(*noisy)
    err = np.abs(res.mass - MASSES) / MASSES
    assert err[_at(30)].max() < 0.03
    assert err[_at(60)].max() < 0.02
    assert err[-1].max() < 0.015
    # Every error within 3 sigma from 30 s on, and the 1-sigma not absurdly wide either.
    late = slice(_at(30), None)
    assert np.all(np.abs(res.mass[late] - MASSES) <= 3.0 * res.mass_std[late])
    assert np.all(res.mass_std[-1] / res.mass[-1] < 0.01)
    assert est.converged.all() and est.ready.all() and not est.out_of_prior.any()
    np.testing.assert_allclose(est.noise_std, 0.54, rtol=0.05)


@pytest.mark.slow
def test_a_slow_drive_meets_the_accuracy_rules_early() -> None:
    """1.5 m/s, where the road excites the body least (issue 9's hardest case): two drives of
    four corners across the prior. Measured: worst 1.42 / 0.80 / 0.48 % at 30 / 60 / 120 s, 2 sigma
    covering the error 100 % of the time from 60 s on."""
    masses = [(760.0, 1020.0, 1350.0, 1720.0), (1650.0, 1500.0, 900.0, 720.0)]
    runs = [
        simulate(Scenario(model="quarter-car", speed=1.5, duration=120.0, masses=m, seed=s))
        for s, m in zip((21, 22), masses, strict=True)
    ]
    zu, zs, truth = (
        np.concatenate([getattr(r, a) for r in runs], axis=1) for a in ("zu_dd", "zs_dd", "mass")
    )
    res = PceMlEstimator(PceMlConfig(), count=8).run(zu, zs)
    err = np.abs(res.mass - truth) / truth
    for t, bound in ((30, 0.03), (60, 0.02), (120, 0.015)):
        assert err[_at(t)].max() < bound, (t, err[_at(t)])
    z = (err * truth / res.mass_std)[_at(60) :]
    assert (z <= 2.0).mean() >= 0.9


@pytest.mark.parametrize("ratio", [0.0, 1.5])
def test_what_is_passed_for_an_unlearnt_sample_does_not_reach_the_estimate(
    noisy: tuple[np.ndarray, np.ndarray], ratio: float
) -> None:
    """A bridged gap's zs'' is not measured (the pipeline passes 0): neither through the
    whitening filter's memory nor through the noise estimate's differences (which span block
    boundaries) may it reach the samples after it."""
    zu, zs = (a[:6000] for a in noisy)
    gaps = np.zeros(zu.shape, dtype=bool)
    gaps[1500::97, 1] = gaps[1501::97, 1] = gaps[2000::61, 3] = True
    results = []
    for fill in (None, 0.0):
        est = PceMlEstimator(PceMlConfig(whitening_ratio=ratio), count=4)
        zs_passed = zs if fill is None else np.where(gaps, fill, zs)
        for k in range(zu.shape[0]):
            est.step(zu[k], zs_passed[k], adapt=~gaps[k])
        results.append((est.mass.copy(), est.mass_std.copy()))
    np.testing.assert_array_equal(results[0][0], results[1][0])
    np.testing.assert_array_equal(results[0][1], results[1][1])


@pytest.mark.parametrize("ratio", [0.0, 1.5])
def test_the_quadratic_form_is_the_exact_sum_of_squared_errors(
    noise_free: tuple[np.ndarray, np.ndarray], ratio: float
) -> None:
    """J at a node is that node's own summed squared output error (prewhitened by
    scipy.signal.lfilter when the filter is on), computed independently by a scalar loop;
    between nodes, J is the same quadratic form of the interpolated model."""
    zu, zs = (a[:800, 0] for a in noise_free)
    cfg = PceMlConfig(
        input_noise_std=0.0, warmup_s=0.1, crossing_correction=False, whitening_ratio=ratio
    )
    est = PceMlEstimator(cfg, count=1)
    est.run(zu, zs)
    bank = cfg.bank()
    q = 5  # any node
    x = v = 0.0
    u_prev = zu[0]
    outputs = np.empty(len(zu))
    for k in range(len(zu)):
        r = bank.step[0 if v > 0.0 else 1][:, q]
        x, v = (
            r[0] * x + r[1] * v + r[2] * u_prev + r[3] * zu[k],
            r[4] * x + r[5] * v + r[6] * u_prev + r[7] * zu[k],
        )
        u_prev = zu[k]
        outputs[k] = -bank.mu[q] * (bank.ks * x + (bank.b_ext[q] if v > 0.0 else bank.b_cmp[q]) * v)
    error = zs - outputs
    if ratio:
        num, den = whitening_filter(
            cfg.centre_mass, cfg.centre_damping, cfg.spring_stiffness, ratio, TS
        )
        error = signal.lfilter(num, den, error)
    sse = float(np.sum(error[round(0.1 / TS) :] ** 2))
    sums = est._windows.long  # the test checks the internal sums themselves
    assert node_values(sums, np.zeros(1), bank.xi)[0, q] == pytest.approx(sse, rel=1e-10)
    xi = bank.xi[q : q + 1] * 0.5
    basis = tensor_value(bank.axes, xi)[0]
    direct = sums.szz[0] - 2.0 * basis @ sums.s[0] + basis @ sums.gram[0] @ basis
    assert value_only(bank.axes, sums, np.zeros(1), xi)[0] == pytest.approx(direct, rel=1e-12)


def test_a_batch_equals_single_runs_and_step_equals_run(
    noise_free: tuple[np.ndarray, np.ndarray],
) -> None:
    zu, zs = (a[:1000] for a in noise_free)
    cfg = PceMlConfig(damper_group=1)
    batch = PceMlEstimator(cfg, count=4).run(zu, zs)
    for c in range(4):
        # BLAS may sum a batched product in another order, and a Newton step that the line
        # search takes or refuses on a 1e-16 difference moves on from there: equal to 1e-7
        # (measured: 9e-9 at the prior's edge), not to the bit. The daemon and replay use
        # the same batch of four, so they agree to the bit (tests/services).
        single = PceMlEstimator(cfg, count=1).run(zu[:, c], zs[:, c])
        np.testing.assert_allclose(single.mass[:, 0], batch.mass[:, c], rtol=1e-7)
        np.testing.assert_allclose(single.mass_std[:, 0], batch.mass_std[:, c], rtol=1e-6)
    # run() snapshots only when the estimates are refreshed: every sample still equals step().
    stepped = PceMlEstimator(cfg, count=4)
    seen = np.empty((zu.shape[0], 3, 4))
    for k in range(zu.shape[0]):
        stepped.step(zu[k], zs[k])
        seen[k] = stepped.mass, stepped.mass_std, stepped.damping_ext
    np.testing.assert_array_equal(seen[:, 0], batch.mass)
    np.testing.assert_array_equal(seen[:, 1], batch.mass_std)
    np.testing.assert_array_equal(seen[:, 2], batch.damping_ext)


def test_masses_beyond_the_prior_are_reported_at_its_edge_and_flagged() -> None:
    res = simulate(
        Scenario(model="quarter-car", duration=40.0, masses=(2300.0, 560.0, 1000.0, 1000.0), seed=5)
    )
    est = PceMlEstimator(PceMlConfig(damper_group=1), count=4)
    est.run(res.zu_dd, res.zs_dd)
    np.testing.assert_array_equal(est.mass[:2], [1800.0, 700.0])
    np.testing.assert_array_equal(est.out_of_prior, [True, True, False, False])
    assert not est.converged[:2].any()


@pytest.mark.slow
def test_a_parked_vehicle_holds_and_cargo_loaded_at_a_stop_is_relearnt() -> None:
    stop = ((0.0, 3.2), (100.0, 3.2), (103.0, 0.0), (125.0, 0.0), (128.0, 3.2))
    loads = (LoadChange(110.0, 2, 1250.0), LoadChange(110.0, 3, 1250.0))
    masses = (850.0, 850.0, 900.0, 900.0)
    res = simulate(
        Scenario(
            model="quarter-car",
            duration=185.0,
            speed_profile=stop,
            masses=masses,
            load_changes=loads,
            seed=8,
        )
    )
    est = PceMlEstimator(PceMlConfig(), count=4)
    standing, excited = [], []
    for k in range(res.zu_dd.shape[0]):
        est.step(res.zu_dd[k], res.zs_dd[k])
        if 106.0 <= (k + 1) * TS <= 124.0:
            standing.append(est.mass.copy())
            excited.append(est.excited.copy())
    standing_arr = np.array(standing)
    # Parked: nothing is learnt and the estimate says so (not excited: HOLD). Only the
    # loading itself shakes the body for a moment (measured: 1.9x the noise power for 0.5 s).
    assert np.array(excited).mean() < 0.05
    assert np.abs(standing_arr - standing_arr[0]).max() < 0.5
    # 45 s after the change (drive resumed at 128 s) the rear corners have the new mass and
    # the front corners were never disturbed.
    truth = np.array([850.0, 850.0, 1250.0, 1250.0])
    assert np.all(np.abs(est.mass / truth - 1) < 0.03)
    np.testing.assert_array_equal(est.changes, [0, 0, 1, 1])
    assert not est.verifying.any()


@pytest.mark.slow
def test_a_load_change_while_moving_is_followed() -> None:
    """Two drives joined without a stop: the mass jumps by a third under way."""
    first = simulate(Scenario(model="quarter-car", duration=60.0, masses=(900.0,) * 4, seed=21))
    second = simulate(Scenario(model="quarter-car", duration=75.0, masses=(1200.0,) * 4, seed=22))
    zu = np.concatenate([first.zu_dd, second.zu_dd])
    zs = np.concatenate([first.zs_dd, second.zs_dd])
    est = PceMlEstimator(PceMlConfig(), count=4)
    res = est.run(zu, zs)
    assert np.all(np.abs(res.mass[_at(60)] / 900.0 - 1) < 0.02)
    assert np.all(np.abs(res.mass[_at(105)] / 1200.0 - 1) < 0.03)
    assert np.all(est.changes == 1)


def test_bad_samples_raise_and_change_nothing() -> None:
    est = PceMlEstimator(PceMlConfig(), count=2)
    est.run(np.full((50, 2), 0.3), np.full((50, 2), 0.1))
    before = est.state_dict()
    for zu, zs, message in (
        ([np.nan, 0.0], [0.0, 0.0], r"zu_dd sample nan is not finite"),
        ([0.0, 0.0], [np.inf, 0.0], r"zs_dd sample inf is not finite"),
        ([2e4, 0.0], [0.0, 0.0], r"estimator update is not finite"),
    ):
        with pytest.raises(InputError, match=message):
            est.step(zu, zs)
    assert est.state_dict() == before


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"mass_range": (900.0, 900.0)}, r"mass_range lower bound 900.0 must be below"),
        ({"damping_range": (0.0, 9000.0)}, r"damping range lower bound 0.0 must be > 0"),
        ({"spring_stiffness": -1.0}, r"spring_stiffness -1.0 must be a finite number > 0"),
        ({"nodes": (7, 1, 4)}, r"nodes \(7, 1, 4\) must be three integers in \[2, 12\]"),
        ({"input_noise_std": -0.1}, r"input noise std -0.1 must be >= 0 or None"),
        ({"damper_group": 0}, r"damper group 0 must be an integer >= 1"),
        ({"change_window_s": 0.0}, r"change window s 0.0 must be a finite number > 0"),
    ],
)
def test_config_errors_name_the_value_and_the_bound(
    kwargs: dict[str, object], message: str
) -> None:
    with pytest.raises(ConfigError, match=message):
        PceMlConfig(**kwargs)  # type: ignore[arg-type]


def test_a_saved_state_resumes_the_learnt_mass_and_verifies_it(
    noisy: tuple[np.ndarray, np.ndarray],
) -> None:
    zu, zs = noisy
    first = PceMlEstimator(PceMlConfig(damper_group=1), count=4)
    first.run(zu[:8000], zs[:8000])
    state = json.loads(json.dumps(first.state_dict()))
    resumed = PceMlEstimator(PceMlConfig(damper_group=1), count=4)
    resumed.load_state_dict(state)
    np.testing.assert_allclose(resumed.mass, first.mass, rtol=1e-12)
    np.testing.assert_allclose(resumed.mass_std, first.mass_std, rtol=1e-9)
    assert resumed.verifying.all() and not resumed.converged.any()
    resumed.run(zu[8000:], zs[8000:])
    assert np.all(np.abs(resumed.mass / MASSES - 1) < 0.015)
    assert not resumed.verifying.any()


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("xi", [[0.0, 0.0, 2.0]] * 4, r"'xi' value 2.0 outside \[-1, 1\]"),
        ("samples", [-5.0, 0.0, 0.0, 0.0], r"'samples' value -5.0 outside"),
        ("changes", ["1", 0, 0, 0], r"'changes' holds '1' \(str\)"),
        ("hessian", [[[1.0, 0, 0], [0, -1.0, 0], [0, 0, 1.0]]] * 4, r"not positive definite"),
        ("score_var", [[[1.0, 2.0, 0], [0, 1.0, 0], [0, 0, 1.0]]] * 4, r"not symmetric"),
    ],
)
def test_saved_fields_are_checked(field: str, value: object, message: str) -> None:
    est = PceMlEstimator(PceMlConfig(), count=4)
    state = est.state_dict()
    state["hessian"] = [np.eye(3).tolist()] * 4
    state["score_var"] = [np.eye(3).tolist()] * 4
    before = est.state_dict()
    with pytest.raises(StateFileError, match=message):
        est.load_state_dict({**state, field: value})
    assert est.state_dict() == before
