import itertools
import json

import numpy as np
import pytest

from can_mass.errors import ConfigError, InputError, StateFileError
from can_mass.estimation import PceConfig, PceEstimator
from can_mass.estimation.chaos import legendre, multi_indices
from tests.estimation.linear_source import base_excitation_data

TRUE_MASS, TRUE_DAMPING = 803.0, 7000.0


def predicted_output(est, xi):
    """Model output ``C(xi) P(xi) X_k`` [m/s^2] and its gradient in ``xi`` (Section II.C-D).

    Evaluated from the estimator's filter state with the Legendre three-term recurrence,
    independently of the estimator's own fast path, so each checks the other.

    Returns ``y`` (count,) and ``dy/dxi`` (count, 2) at ``xi`` (count, 2).
    """
    cfg = est.config
    xi = np.asarray(xi, dtype=np.float64)
    phi, dphi = legendre(cfg.order, xi)  # (count, 2, S+1)
    i_deg, j_deg = multi_indices(cfg.order)
    p = phi[:, 0, i_deg] * phi[:, 1, j_deg]  # (count, sigma+1)
    dp1 = dphi[:, 0, i_deg] * phi[:, 1, j_deg]
    dp2 = phi[:, 0, i_deg] * dphi[:, 1, j_deg]
    x = est.filter_state.reshape(est.count, 2, -1)
    mu = cfg.mu0 + cfg.mu1 * xi[:, 0]
    b = cfg.b0 + cfg.b1 * xi[:, 1]

    def q(v):  # k_s v.X1 + b v.X2
        return cfg.spring_stiffness * np.sum(v * x[:, 0], axis=1) + b * np.sum(v * x[:, 1], axis=1)

    y = -mu * q(p)
    grad = np.stack(
        [-cfg.mu1 * q(p) - mu * q(dp1), -mu * (cfg.b1 * np.sum(p * x[:, 1], axis=1) + q(dp2))],
        axis=1,
    )
    return y, grad


def learned_xi(est):
    return np.array(est.state_dict()["xi"])


@pytest.fixture(scope="module")
def linear_record():
    """300 s of noise-free data from the true linear model (paper Figs. 5-6 setting)."""
    return base_excitation_data(mass=TRUE_MASS, damping=TRUE_DAMPING, duration=300.0, seed=11)


def test_default_config_is_the_papers_estimator():
    cfg = PceConfig()
    assert cfg.order == 7 and cfg.sample_time == 0.005 and cfg.gains == (0.1, 0.1)
    assert cfg.spring_stiffness == 63528.0 and cfg.hold == "foh"
    assert cfg.mu0 == pytest.approx(1 / 1008, rel=1e-14)
    assert cfg.mu1 == pytest.approx(11 / 25200, rel=1e-14)
    assert (cfg.b0, cfg.b1) == (7000.0, 4500.0)
    est = PceEstimator(cfg)
    assert est.mass[0] == pytest.approx(1008.0) and est.damping[0] == 7000.0


@pytest.mark.parametrize("order", [1, 3, 5, 7])
def test_output_at_fixed_xi_reproduces_the_deterministic_model(order):
    # With the gains at zero xi never moves; the PCE output at xi* must then be the true
    # 2-DOF base-excitation model with mu(xi*), b(xi*), to within the truncation error.
    xi_star = np.array([[0.6, -0.5]])
    cfg = PceConfig(order=order, gains=(0.0, 0.0))
    mu = cfg.mu0 + cfg.mu1 * xi_star[0, 0]
    b = cfg.b0 + cfg.b1 * xi_star[0, 1]
    zu, zs = base_excitation_data(mass=1 / mu, damping=b, duration=12.0, seed=2)
    est = PceEstimator(cfg)
    predicted = np.empty(zu.size)
    for k in range(zu.size):
        est.step(zu[k], zs[k])
        predicted[k] = predicted_output(est, xi_star)[0][0]
    settled = slice(400, None)  # after the initial transient of X(0) = 0
    rel_rms = np.sqrt(np.mean((predicted[settled] - zs[settled]) ** 2)) / zs.std()
    # Measured: 0.141, 0.038, 0.015, 0.006 for S = 1, 3, 5, 7.
    bound = {1: 0.2, 3: 0.06, 5: 0.025, 7: 0.01}[order]
    assert rel_rms < bound


def test_truncation_error_falls_with_order():
    xi_star = np.array([[-0.7, 0.8]])
    errors = []
    for order in (1, 2, 4, 7):
        cfg = PceConfig(order=order, gains=(0.0, 0.0))
        mu = cfg.mu0 + cfg.mu1 * xi_star[0, 0]
        b = cfg.b0 + cfg.b1 * xi_star[0, 1]
        zu, zs = base_excitation_data(mass=1 / mu, damping=b, duration=8.0, seed=5)
        est = PceEstimator(cfg)
        out = []
        for k in range(zu.size):
            est.step(zu[k], zs[k])
            out.append(predicted_output(est, xi_star)[0][0])
        errors.append(np.sqrt(np.mean((np.array(out)[400:] - zs[400:]) ** 2)))
    assert all(later < earlier for earlier, later in itertools.pairwise(errors))


def test_update_is_the_mit_rule_on_the_recurrence_output(linear_record):
    # The step evaluates e_k and d zs''_hat / d xi with regrouped monomial polynomials;
    # here the same MIT-rule update is rebuilt from the three-term recurrence:
    # xi_{k+1} = clip(xi_k + Ts gamma e_k dy/dxi), e_k = zs''_k - y(xi_k), y from X_k.
    zu, zs = linear_record
    cfg = PceConfig()
    rates = cfg.sample_time * np.array(cfg.gains)
    for count in (1, 3):
        est = PceEstimator(cfg, count=count)
        checked = 0
        for k in range(1500):
            xi_k = learned_xi(est)
            est.step(np.full(count, zu[k]), np.full(count, zs[k]))
            if k % 97 == 0 and k > 0:
                y, grad = predicted_output(est, xi_k)
                expected = np.clip(xi_k + rates * (zs[k] - y)[:, None] * grad, -1.0, 1.0)
                moved = learned_xi(est) - xi_k
                np.testing.assert_allclose(moved, expected - xi_k, rtol=1e-9, atol=1e-15)
                checked += np.count_nonzero(moved)
        assert checked > 0  # xi did move, so the comparison had something to see


@pytest.mark.parametrize("order", [3, 5, 7])
def test_noise_free_convergence_matches_paper_figs_5_6(linear_record, order):
    zu, zs = linear_record
    res = PceEstimator(PceConfig(order=order)).run(zu, zs)
    mass_err = abs(res.mass[-1, 0] / TRUE_MASS - 1)
    damp_err = abs(res.damping[-1, 0] / TRUE_DAMPING - 1)
    # Paper: < 1.5 % mass and < 3 % damping for S >= 3.
    assert mass_err < 0.015 and damp_err < 0.03
    if order == 7:
        # Our aim: 0.5 % and 1 % (measured 0.05 % and 0.07 %).
        assert mass_err < 0.005 and damp_err < 0.01


def test_first_order_hold_removes_the_zero_order_hold_bias(linear_record):
    zu, zs = linear_record
    foh = PceEstimator(PceConfig(hold="foh")).run(zu, zs)
    zoh = PceEstimator(PceConfig(hold="zoh")).run(zu, zs)
    # Average over the last 100 s so the MIT rule's wander does not decide the test.
    tail = slice(-20000, None)
    foh_damp = abs(foh.damping[tail, 0].mean() / TRUE_DAMPING - 1)
    zoh_damp = abs(zoh.damping[tail, 0].mean() / TRUE_DAMPING - 1)
    assert foh_damp < 0.002
    assert zoh_damp > 0.015 and zoh_damp > 5 * foh_damp


def test_step_and_run_agree(linear_record):
    zu, zs = (a[:3000] for a in linear_record)
    res = PceEstimator(PceConfig(order=5)).run(zu, zs)
    est = PceEstimator(PceConfig(order=5))
    for k in range(zu.size):
        est.step(zu[k], zs[k])
        assert est.mass[0] == pytest.approx(res.mass[k, 0], rel=1e-12, abs=0)
        assert est.damping[0] == pytest.approx(res.damping[k, 0], rel=1e-12, abs=0)
    assert est.mass_std[0] == pytest.approx(res.mass_std[-1, 0], rel=1e-12)


def test_batch_of_four_equals_four_single_runs():
    records = [base_excitation_data(mass=m, damping=d, duration=30.0, seed=s)
               for s, (m, d) in enumerate([(750, 6000), (900, 8000), (1200, 4000), (1500, 9000)])]
    zu = np.stack([r[0] for r in records], axis=1)
    zs = np.stack([r[1] for r in records], axis=1)
    batch = PceEstimator(PceConfig(), count=4).run(zu, zs)
    for c in range(4):
        single = PceEstimator(PceConfig()).run(zu[:, c], zs[:, c])
        np.testing.assert_allclose(batch.mass[:, c], single.mass[:, 0], rtol=1e-12)
        np.testing.assert_allclose(batch.damping[:, c], single.damping[:, 0], rtol=1e-12)
        np.testing.assert_allclose(batch.mass_std[:, c], single.mass_std[:, 0], rtol=1e-12)
    # The streaming batched step gives the same numbers too.
    est = PceEstimator(PceConfig(), count=4)
    for k in range(zu.shape[0]):
        est.step(zu[k], zs[k])
    np.testing.assert_allclose(est.mass, batch.mass[-1], rtol=1e-12)


def test_a_batch_of_twelve_equals_three_batches_of_four():
    # One code path for every count: the batch size must not change the numbers.
    rng = np.random.default_rng(12)
    count = 12
    zu, zs = base_excitation_data(mass=900.0, damping=6000.0, duration=20.0, seed=3)
    zu_b = zu[:, None] + rng.normal(0, 0.5, (zu.size, count))
    zs_b = zs[:, None] + rng.normal(0, 0.5, (zu.size, count))
    big = PceEstimator(PceConfig(), count=count).run(zu_b, zs_b)
    for lo in range(0, count, 4):
        small = PceEstimator(PceConfig(), count=4).run(zu_b[:, lo : lo + 4], zs_b[:, lo : lo + 4])
        np.testing.assert_allclose(big.mass[:, lo : lo + 4], small.mass, rtol=1e-12)
        np.testing.assert_allclose(big.damping[:, lo : lo + 4], small.damping, rtol=1e-12)
        np.testing.assert_allclose(big.mass_std[:, lo : lo + 4], small.mass_std, rtol=1e-12)


def test_float_list_and_array_samples_give_the_same_numbers(linear_record):
    zu, zs = (a[:600] for a in linear_record)
    as_float, as_list, as_array = (PceEstimator(PceConfig()) for _ in range(3))
    for k in range(zu.size):
        as_float.step(float(zu[k]), float(zs[k]))
        as_list.step([float(zu[k])], [float(zs[k])])
        as_array.step(zu[k : k + 1], zs[k : k + 1])
    assert as_float.mass[0] != 1008.0
    assert as_float.state_dict() == as_list.state_dict() == as_array.state_dict()
    np.testing.assert_array_equal(as_float.filter_state, as_array.filter_state)


def test_estimates_stay_inside_the_prior_range():
    rng = np.random.default_rng(8)
    zu = rng.normal(0, 30, 4000)
    zs = rng.normal(0, 30, 4000)  # no relation to zu: the gradient pushes xi to the bounds
    est = PceEstimator(PceConfig(gains=(5.0, 5.0)), count=1)
    res = est.run(zu, zs)
    assert np.all((res.mass >= 700 - 1e-9) & (res.mass <= 1800 + 1e-9))
    assert np.all((res.damping >= 2500 - 1e-9) & (res.damping <= 11500 + 1e-9))
    assert np.isfinite(res.mass_std).all()


def test_adapt_mask_holds_xi_but_propagates_the_filter(linear_record):
    zu, zs = (a[:400] for a in linear_record)
    est = PceEstimator(PceConfig(), count=2)
    for k in range(200):
        est.step([zu[k]] * 2, [zs[k]] * 2)
    xi_before = learned_xi(est)
    state_before = est.filter_state
    for k in range(200, 400):
        est.step([zu[k]] * 2, [zs[k], 0.0], adapt=np.array([True, False]))
    assert np.all(learned_xi(est)[1] == xi_before[1])
    assert np.any(learned_xi(est)[0] != xi_before[0])
    assert np.any(est.filter_state[1] != state_before[1])


def test_confidence_shrinks_as_the_estimate_converges(linear_record):
    zu, zs = linear_record
    res = PceEstimator(PceConfig()).run(zu, zs)
    std = res.mass_std[:, 0]
    err = np.abs(res.mass[:, 0] - TRUE_MASS)
    assert std[0] == pytest.approx((1800 - 700) / np.sqrt(12))
    assert std[-1] < 0.05 * TRUE_MASS and std[-1] < std[2000] < std[0]
    # After the transient the error lies within 2 sigma.
    assert np.all(err[-20000:] < 2 * std[-20000:])
    est = PceEstimator(PceConfig())
    est.run(zu, zs)
    assert est.converged[0]


def test_reset_with_a_mask_restarts_only_those(linear_record):
    zu, zs = (a[:2000] for a in linear_record)
    est = PceEstimator(PceConfig(), count=3)
    est.run(zu, zs)
    moved = est.mass.copy()
    est.reset(np.array([False, True, False]))
    assert est.mass[1] == pytest.approx(1008.0)
    assert est.mass[0] == moved[0] and est.mass[2] == moved[2]
    assert not est.filter_state[1].any() and est.samples[1] == 0


def test_restart_filter_keeps_the_estimate_and_reconverges(linear_record):
    zu, zs = linear_record
    est = PceEstimator(PceConfig(), count=2)
    est.run(zu[:30000], zs[:30000])
    learnt = est.mass.copy()
    est.restart_filter(np.array([True, False]))
    assert not est.filter_state[0].any() and est.filter_state[1].any()
    np.testing.assert_array_equal(est.mass, learnt)
    # Skip 10 s of the record (a long gap), hold adaptation for 2 s, then carry on.
    resume = 32000
    for k in range(resume, resume + 400):
        est.step([zu[k]] * 2, [zs[k]] * 2, adapt=np.array([False, True]))
    assert est.mass[0] == learnt[0]
    for k in range(resume + 400, resume + 6000):
        est.step([zu[k]] * 2, [zs[k]] * 2)
    assert abs(est.mass[0] / TRUE_MASS - 1) < 0.01


def test_a_resumed_estimator_keeps_what_was_learnt_and_relearns_from_a_fresh_filter(
    linear_record,
):
    zu, zs = linear_record
    a = PceEstimator(PceConfig(), count=2)
    a.run(zu[:12000], zs[:12000])
    state = json.loads(json.dumps(a.state_dict()))
    learnt = {"xi", "mass_std", "samples", "contraction", "mean_mass", "mass_var", "mass_rate",
              "mean_sensitivity"}
    assert set(state) == learnt | {"kind", "version", "fingerprint", "config", "count"}
    b = PceEstimator(PceConfig(), count=2)
    b.load_state_dict(state)
    # The saved mass and std at once, from a filter restarted at X = 0.
    np.testing.assert_array_equal(b.mass, a.mass)
    np.testing.assert_array_equal(b.damping, a.damping)
    np.testing.assert_array_equal(b.mass_std, a.mass_std)
    np.testing.assert_array_equal(b.samples, a.samples)
    assert not b.filter_state.any() and a.filter_state.any()
    # Skip 10 s (the daemon was down), hold adaptation for 2 s while X re-settles, go on.
    resume = 14000
    for k in range(resume, resume + 400):
        b.step([zu[k]] * 2, [zs[k]] * 2, adapt=np.zeros(2, dtype=bool))
    np.testing.assert_array_equal(b.mass, a.mass)
    res = b.run(zu[resume + 400 :], zs[resume + 400 :])
    assert np.all(np.abs(res.mass[-1] / TRUE_MASS - 1) < 0.005)
    assert b.converged.all()


def test_state_of_another_configuration_or_count_is_refused():
    state = PceEstimator(PceConfig(), count=2).state_dict()
    with pytest.raises(StateFileError, match=r"saved with configuration .* this estimator has"):
        PceEstimator(PceConfig(order=5), count=2).load_state_dict(state)
    with pytest.raises(StateFileError, match=r"state has 2 estimators, expected 3"):
        PceEstimator(PceConfig(), count=3).load_state_dict(state)
    with pytest.raises(StateFileError, match=r"state kind 'RlsEstimator' is not 'PceEstimator'"):
        PceEstimator(PceConfig(), count=2).load_state_dict({**state, "kind": "RlsEstimator"})
    with pytest.raises(StateFileError, match=r"state version 1 is not 2"):
        PceEstimator(PceConfig(), count=2).load_state_dict({**state, "version": 1})
    with pytest.raises(StateFileError, match=r"state is a list, not a PceEstimator state"):
        PceEstimator(PceConfig(), count=2).load_state_dict([state])


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("xi", [[0.0, 0.0]], r"'xi' has shape \(1, 2\), expected \(2, 2\)"),
        ("xi", [[2.0, 0.0]] * 2, r"'xi' value 2.0 outside \[-1, 1\]"),
        ("xi", [[float("nan"), 0.0]] * 2, r"'xi' value nan outside \[-1, 1\]"),
        ("xi", [["0.1", 0.0]] * 2, r"'xi' holds '0.1' \(str\), expected float"),
        ("xi", [[True, 0.0]] * 2, r"'xi' holds True \(bool\), expected float"),
        ("mass_std", [1e9, 10.0], r"'mass_std' value 1000000000.0 outside \[0, 317.543\]"),
        ("mass_std", [-1.0, 10.0], r"'mass_std' value -1.0 outside \[0, "),
        ("samples", [-5, 10], r"'samples' value -5 outside \[0, 4.61169e\+18\]"),
        ("samples", [5.5, 10], r"'samples' holds 5.5 \(float\), expected int"),
        ("samples", ["false", 10], r"'samples' holds 'false' \(str\), expected int"),
        ("mean_mass", [5000.0, 900.0], r"'mean_mass' value 5000.0 outside \[700, 1800\]"),
        ("mass_var", [-1.0, 0.0], r"'mass_var' value -1.0 outside \[0, "),
        ("contraction", [float("inf"), 0.0], r"'contraction' value inf outside \[0, inf\]"),
        ("mass_rate", [1e6, 0.0], r"'mass_rate' value 1000000.0 outside \[-11000, 11000\]"),
        ("mean_sensitivity", [[1.0], [1.0]], r"'mean_sensitivity' has shape \(2, 1\)"),
        ("mean_mass", [[1.0], [1.0, 2.0]], r"'mean_mass' holds \[1.0\] \(list\), expected float"),
    ],
)
def test_every_state_field_is_checked_before_anything_changes(field, value, message):
    source = PceEstimator(PceConfig(), count=2)
    zu, zs = base_excitation_data(duration=3.0, seed=4)
    source.run(zu, zs)
    state = json.loads(json.dumps(source.state_dict()))
    target = PceEstimator(PceConfig(), count=2)
    target.run(zu[:300], zs[:300])
    before = (target.state_dict(), target.filter_state)
    with pytest.raises(StateFileError, match=message):
        target.load_state_dict({**state, field: value})
    assert target.state_dict() == before[0]
    np.testing.assert_array_equal(target.filter_state, before[1])


def test_a_missing_state_field_is_named():
    state = PceEstimator(PceConfig(), count=2).state_dict()
    with pytest.raises(StateFileError, match=r"state field 'samples' is missing"):
        PceEstimator(PceConfig(), count=2).load_state_dict(
            {k: v for k, v in state.items() if k != "samples"}
        )


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"order": 0}, r"polynomial order S = 0 must be an integer >= 1"),
        ({"order": 2.5}, r"polynomial order S = 2.5 must be an integer >= 1"),
        ({"spring_stiffness": 0.0}, r"spring_stiffness 0.0 must be a finite number > 0"),
        ({"spring_stiffness": -5.0}, r"spring_stiffness -5.0 must be a finite number > 0"),
        ({"mass_range": (1800.0, 700.0)}, r"mass_range lower bound 1800.0 must be below upper"),
        ({"mass_range": (700.0, 700.0)}, r"mass_range lower bound 700.0 must be below upper"),
        ({"mass_range": (0.0, 700.0)}, r"mass_range lower bound 0.0 must be > 0"),
        ({"mass_range": (1.0,)}, r"mass_range \(1.0,\) must be a pair"),
        ({"damping_range": (9000.0, 2000.0)}, r"damping range lower bound 9000.0 must be below"),
        ({"damping_range": (-10.0, 2000.0)}, r"damping range lower bound -10.0 must be >= 0"),
        ({"gains": (-0.1, 0.1)}, r"gain gamma1 = -0.1 must be finite and >= 0"),
        ({"gains": (0.1, float("nan"))}, r"gain gamma2 = nan must be finite and >= 0"),
        ({"gains": (0.1,)}, r"gains \(0.1,\) must be a pair"),
        ({"sample_time": 0.0}, r"sample_time 0.0 must be a finite number > 0"),
        ({"hold": "linear"}, r"hold 'linear' must be one of \('foh', 'zoh'\)"),
        ({"confidence_window": -1.0}, r"confidence window -1.0 must be a finite number > 0"),
        ({"model_floor": -0.1}, r"model floor -0.1 must be finite and >= 0"),
    ],
)
def test_config_refuses_invalid_values(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        PceConfig(**kwargs)


def test_invalid_samples_are_refused_and_leave_the_estimator_untouched():
    est = PceEstimator(PceConfig(), count=2)
    est.step([0.5, 0.5], [0.1, 0.1])
    before = est.state_dict()
    with pytest.raises(InputError, match=r"zu_dd sample nan is not finite"):
        est.step([float("nan"), 0.0], [0.0, 0.0])
    with pytest.raises(InputError, match=r"zs_dd sample inf is not finite"):
        est.step([0.0, 0.0], [0.0, float("inf")])
    with pytest.raises(InputError, match=r"zu_dd has shape \(3,\), expected \(2,\)"):
        est.step([0.0, 0.0, 0.0], [0.0, 0.0])
    with pytest.raises(InputError, match=r"mask has dtype int64 and shape \(2,\), expected bool"):
        est.step([0.0, 0.0], [0.0, 0.0], adapt=np.array([1, 0]))
    assert est.state_dict() == before
    single = PceEstimator(PceConfig())
    with pytest.raises(InputError, match=r"zs_dd sample nan is not finite"):
        single.step(0.0, float("nan"))
    with pytest.raises(InputError, match=r"zu_dd\[2, 0\] = nan is not finite"):
        single.run([0.0, 1.0, float("nan")], [0.0, 0.0, 0.0])
    with pytest.raises(InputError, match=r"zu_dd has shape \(3, 1\) but zs_dd has shape \(2, 1\)"):
        single.run([0.0, 1.0, 2.0], [0.0, 0.0])
    with pytest.raises(InputError, match=r"zu_dd has shape \(3, 2\), expected \(T,\) or \(T, 1\)"):
        single.run(np.zeros((3, 2)), np.zeros((3, 2)))
    with pytest.raises(ConfigError, match=r"count 0 must be an integer >= 1"):
        PceEstimator(PceConfig(), count=0)


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
def test_absurd_input_is_refused_not_turned_into_nan():
    est = PceEstimator(PceConfig(), count=2)
    est.step([1.0, 1.0], [1.0, 1.0])
    with pytest.raises(InputError, match=r"update is not finite"):
        est.step([1e308, 1.0], [1e308, 1.0])
    assert np.isfinite(est.mass).all()
