"""The estimator protocol, as every estimator (PCE, RLS, EKF) must follow it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from can_mass.errors import ConfigError, InputError, StateFileError
from can_mass.estimation import (
    EkfConfig,
    EkfEstimator,
    EstimateRun,
    Estimator,
    PceConfig,
    PceEstimator,
    PceMlConfig,
    PceMlEstimator,
    RlsConfig,
    RlsEstimator,
)
from tests.estimation.linear_source import base_excitation_data

# A 3 s warm-up for the RLS (default 10 s) so the tests below see it learn within a few
# seconds; its high-pass filters settle in about that long after a restart.
MAKERS = {
    "pce": lambda count: PceEstimator(PceConfig(), count=count),
    "rls": lambda count: RlsEstimator(RlsConfig(warmup=3.0), count=count),
    "ekf": lambda count: EkfEstimator(EkfConfig(), count=count),
    "pce_ml": lambda count: PceMlEstimator(PceMlConfig(), count=count),
}
CONFIGS = {"pce": PceConfig, "rls": RlsConfig, "ekf": EkfConfig, "pce_ml": PceMlConfig}
#: The estimators with two damper branches (extension, compression).
BRANCHED = {"pce_ml"}


@pytest.fixture(scope="module")
def record() -> tuple[np.ndarray, np.ndarray]:
    """Two corners of noise-free linear data, 20 s."""
    cols = [base_excitation_data(m, 7000.0, duration=20.0, seed=30 + i) for i, m in
            enumerate((850.0, 1200.0))]
    return np.stack([c[0] for c in cols], axis=1), np.stack([c[1] for c in cols], axis=1)


def _learnt(name: str, record: tuple[np.ndarray, np.ndarray], samples: int) -> Estimator:
    """A two-corner estimator that has learnt from the first ``samples`` of ``record``."""
    est = MAKERS[name](2)
    est.run(record[0][:samples], record[1][:samples])
    return est


def _feed(est: Estimator, zu: np.ndarray, zs: np.ndarray) -> np.ndarray:
    out = np.empty((zu.shape[0], est.count))
    for k in range(zu.shape[0]):
        est.step(zu[k], zs[k])
        out[k] = est.mass
    return out


@pytest.mark.parametrize("name", sorted(MAKERS))
def test_every_estimator_follows_the_protocol(name: str) -> None:
    est = MAKERS[name](3)
    assert isinstance(est, Estimator)
    assert est.count == 3
    for prop in (est.mass, est.damping, est.mass_std, est.converged):
        assert prop.shape == (3,)
    res = est.run(np.zeros(5), np.zeros(5))
    assert isinstance(res, EstimateRun) and res.mass.shape == (5, 3)
    if name in BRANCHED:
        assert res.damping_ext.shape == res.damping_cmp.shape == (5, 3)  # type: ignore[union-attr]
    else:
        assert res.damping_ext is None and res.damping_cmp is None
    json.dumps(est.state_dict())  # JSON-friendly


@pytest.mark.parametrize("name", sorted(MAKERS))
@pytest.mark.parametrize(
    ("zu", "zs", "adapt", "message"),
    [
        ([np.nan, 0.1], [0.0, 0.0], None, r"zu_dd sample nan is not finite"),
        ([0.1, 0.2], [0.0, np.inf], None, r"zs_dd sample inf is not finite"),
        (np.array([0.1, -np.inf]), np.zeros(2), None, r"zu_dd sample -inf is not finite"),
        ([0.1, 0.2, 0.3], [0.0, 0.0], None, r"zu_dd has shape \(3,\), expected \(2,\)"),
        (0.5, [0.0, 0.0], None, r"zu_dd has shape \(\), expected \(2,\)"),
        ([0.1, 0.2], np.zeros((2, 1)), None, r"zs_dd has shape \(2, 1\), expected \(2,\)"),
        ([0.1, "x"], [0.0, 0.0], None, r"zu_dd \[0.1, 'x'\] is not a sample of numbers"),
        ([0.1, 0.2], [0.0, 0.0], np.array([1, 0]), r"adapt mask has dtype int64"),
    ],
)
def test_a_refused_sample_changes_nothing(
    record: tuple[np.ndarray, np.ndarray], name: str, zu: object, zs: object,
    adapt: object, message: str,
) -> None:
    # The refused step must leave every piece of state as it was, the filter included:
    # after it, the estimator continues exactly like one that never saw the sample.
    data_u, data_s = record
    hit, clean = MAKERS[name](2), MAKERS[name](2)
    _feed(hit, data_u[:1000], data_s[:1000])
    _feed(clean, data_u[:1000], data_s[:1000])
    before = hit.state_dict()
    with pytest.raises(InputError, match=message):
        hit.step(zu, zs, adapt=adapt)  # type: ignore[arg-type]
    assert hit.state_dict() == before
    np.testing.assert_array_equal(
        _feed(hit, data_u[1000:1400], data_s[1000:1400]),
        _feed(clean, data_u[1000:1400], data_s[1000:1400]),
    )


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
def test_an_update_that_would_overflow_changes_nothing(
    record: tuple[np.ndarray, np.ndarray],
) -> None:
    data_u, data_s = record
    hit, clean = PceEstimator(PceConfig(), count=2), PceEstimator(PceConfig(), count=2)
    _feed(hit, data_u[:500], data_s[:500])
    _feed(clean, data_u[:500], data_s[:500])
    with pytest.raises(InputError, match=r"estimator update is not finite"):
        hit.step([1e308, 1.0], [1e308, 1.0])
    np.testing.assert_array_equal(hit.filter_state, clean.filter_state)
    np.testing.assert_array_equal(
        _feed(hit, data_u[500:800], data_s[500:800]),
        _feed(clean, data_u[500:800], data_s[500:800]),
    )


@pytest.mark.parametrize("name", sorted(MAKERS))
def test_step_equals_run_with_every_kind_of_sample(
    record: tuple[np.ndarray, np.ndarray], name: str
) -> None:
    zu, zs = (a[:800, :1] for a in record)
    res = MAKERS[name](1).run(zu, zs)
    as_float, as_list = MAKERS[name](1), MAKERS[name](1)
    for k in range(zu.shape[0]):
        as_float.step(float(zu[k, 0]), float(zs[k, 0]))
        as_list.step([float(zu[k, 0])], [float(zs[k, 0])])
        assert as_float.mass[0] == res.mass[k, 0] and as_list.mass[0] == res.mass[k, 0]
    np.testing.assert_array_equal(as_float.mass_std, res.mass_std[-1])
    assert res.mass[-1, 0] != res.mass[0, 0]


def _after_a_pause(
    name: str, record: tuple[np.ndarray, np.ndarray], hold: bool
) -> tuple[np.ndarray, np.ndarray, EstimateRun]:
    """Learn 6 s on both corners, then 6 s where corner 0 is held (adapt False) or not fed
    at all (``hold=False``: the samples are skipped), then 4 s of learning again."""
    zu, zs = record
    est = _learnt(name, record, 1200)
    learnt = np.stack([est.mass, est.damping])
    if hold:
        for k in range(1200, 2400):
            est.step(zu[k], zs[k], adapt=np.array([False, True]))
    during = np.stack([est.mass, est.damping])
    return learnt, during, est.run(zu[2400:3200], zs[2400:3200])


@pytest.mark.parametrize("name", sorted(MAKERS))
def test_adapt_false_propagates_but_learns_nothing(
    record: tuple[np.ndarray, np.ndarray], name: str
) -> None:
    learnt, during, after = _after_a_pause(name, record, hold=True)
    assert np.all(during[:, 0] == learnt[:, 0])  # corner 0 learnt nothing
    assert np.all(during[:, 1] != learnt[:, 1])  # corner 1 did
    # The held filter ran on with the signal, so learning resumes without the kick a
    # stale filter gives (measured: 0.2 / 20 / 0.1 kg against 150 / 92 / 32 kg for RLS,
    # PCE and EKF).
    _, _, skipped = _after_a_pause(name, record, hold=False)
    kick = np.abs(after.mass[:, 0] - learnt[0, 0]).max()
    stale_kick = np.abs(skipped.mass[:, 0] - learnt[0, 0]).max()
    assert kick < 0.5 * stale_kick


@pytest.mark.parametrize("name", sorted(MAKERS))
def test_restart_filter_keeps_what_was_learnt(
    record: tuple[np.ndarray, np.ndarray], name: str
) -> None:
    zu, zs = record
    est = _learnt(name, record, 2000)
    mass, std = est.mass.copy(), est.mass_std.copy()
    est.restart_filter(np.array([True, False]))
    np.testing.assert_array_equal(est.mass, mass)
    np.testing.assert_array_equal(est.mass_std, std)
    # After a gap of 5 s it re-settles and stays near what it had learnt.
    hold = np.array([False, True])
    for k in range(3000, 3400):
        est.step(zu[k], zs[k], adapt=hold)
    _feed(est, zu[3400:], zs[3400:])
    assert abs(est.mass[0] / 850.0 - 1) < max(0.03, 2 * abs(mass[0] / 850.0 - 1))


@pytest.mark.parametrize("name", sorted(MAKERS))
def test_a_loaded_state_gives_the_learnt_mass_at_once(
    record: tuple[np.ndarray, np.ndarray], name: str
) -> None:
    first = _learnt(name, record, 3000)
    state = json.loads(json.dumps(first.state_dict()))
    zu, zs = record
    resumed = MAKERS[name](2)
    resumed.load_state_dict(state)
    np.testing.assert_array_equal(resumed.mass, first.mass)
    np.testing.assert_array_equal(resumed.damping, first.damping)
    # PCE-ML publishes the 1-sigma of its last check (every 2 s) beside the estimate refreshed
    # every 0.1 s; a loaded state is judged afresh at that estimate.
    np.testing.assert_allclose(resumed.mass_std, first.mass_std, rtol=1e-3)
    assert resumed.state_dict() == state
    # It learns on from a fresh filter.
    _feed(resumed, zu[3000:], zs[3000:])
    assert np.all(np.abs(resumed.mass / np.array([850.0, 1200.0]) - 1) < 0.05)


@pytest.mark.parametrize(
    ("name", "field", "value", "message"),
    [
        ("rls", "p00", [1e9, 1.0], r"'p00' value 1000000000.0 outside \[0, 25\]"),
        ("rls", "p01", [0.0, float("nan")], r"'p01' value nan outside"),
        ("rls", "p01", [300.0, 0.0], r"'p00', 'p01', 'p11' of estimator 0 .* not a positive"),
        ("rls", "weight_sum", [0.5, 1.0], r"'weight_sum' value 0.5 outside \[1, 5000\]"),
        ("rls", "theta_mass", ["800", 900.0], r"'theta_mass' holds '800' \(str\)"),
        ("ekf", "mu_scaled", [3.0, 1.0], r"'mu_scaled' value 3.0 outside \[0.56, 1.44\]"),
        ("ekf", "damping_scaled", [False, 1.0], r"'damping_scaled' holds False \(bool\)"),
        ("ekf", "param_cov", [[[1e9, 0.0], [0.0, 0.1]]] * 2, r"'param_cov' of estimator 0"),
        ("ekf", "param_cov", [[[0.1, 0.2], [0.2, 0.1]]] * 2, r"positive definite"),
        ("ekf", "param_cov", [[0.1, 0.0]] * 2, r"'param_cov' has shape \(2, 2\), expected"),
    ],
)
def test_saved_fields_are_checked(name: str, field: str, value: object, message: str) -> None:
    state = MAKERS[name](2).state_dict()
    target = MAKERS[name](2)
    before = target.state_dict()
    with pytest.raises(StateFileError, match=message):
        target.load_state_dict({**state, field: value})
    assert target.state_dict() == before


@pytest.mark.parametrize("name", sorted(MAKERS))
def test_a_state_of_another_kind_or_configuration_is_refused(name: str) -> None:
    state = MAKERS[name](2).state_dict()
    other = next(n for n in MAKERS if n != name)
    with pytest.raises(StateFileError, match=r"state kind .* is not"):
        MAKERS[other](2).load_state_dict(state)
    with pytest.raises(StateFileError, match=r"state has 2 estimators, expected 4"):
        MAKERS[name](4).load_state_dict(state)
    changed = CONFIGS[name](spring_stiffness=60000.0)
    cls = type(MAKERS[name](1))
    with pytest.raises(StateFileError, match=r"saved with configuration .* this estimator has"):
        cls(changed, count=2).load_state_dict(state)  # type: ignore[call-arg, arg-type]


@pytest.mark.parametrize("name", sorted(CONFIGS))
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"mass_range": (900.0, 900.0)}, r"lower bound 900.0 must be below upper bound 900.0"),
        ({"mass_range": (1800.0, 700.0)}, r"lower bound 1800.0 must be below upper"),
        ({"damping_range": (4000.0, 4000.0)}, r"lower bound 4000.0 must be below upper"),
        ({"spring_stiffness": 0.0}, r"0.0 must be a finite number > 0"),
        ({"spring_stiffness": -63528.0}, r"-63528.0 must be a finite number > 0"),
        ({"spring_stiffness": True}, r"True must be a finite number > 0"),
        ({"converged_rel_std": 0.0}, r"0.0 must be a finite number > 0"),
    ],
)
def test_an_empty_prior_or_a_non_positive_spring_is_a_config_error(
    name: str, kwargs: dict[str, object], message: str
) -> None:
    with pytest.raises(ConfigError, match=message):
        CONFIGS[name](**kwargs)  # type: ignore[arg-type]
