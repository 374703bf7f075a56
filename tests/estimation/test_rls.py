"""Tests of the base-excitation RLS baseline against the true linear model."""

from __future__ import annotations

import numpy as np
import pytest

from can_mass.errors import ConfigError, InputError
from can_mass.estimation.base import EstimateRun
from can_mass.estimation.rls import RlsConfig, RlsEstimator
from tests.estimation.linear_source import base_excitation_data

MASS, DAMPING, TS = 803.0, 7000.0, 0.005
NOISE = 0.54  # m/s^2 on both channels, the paper's Section IV
SEEDS = (0, 1)


def _index(t: float) -> int:
    return round(t / TS) - 1


@pytest.fixture(scope="module")
def long_run() -> EstimateRun:
    """300 s runs; columns: seed 0 clean, seed 0 noisy, seed 1 clean, seed 1 noisy."""
    zu_cols, zs_cols = [], []
    for seed in SEEDS:
        zu, zs = base_excitation_data(MASS, DAMPING, duration=300.0, sample_time=TS, seed=seed)
        rng = np.random.default_rng(100 + seed)
        zu_cols += [zu, zu + NOISE * rng.standard_normal(zu.shape)]
        zs_cols += [zs, zs + NOISE * rng.standard_normal(zs.shape)]
    est = RlsEstimator(RlsConfig(), count=4)
    return est.run(np.stack(zu_cols, axis=1), np.stack(zs_cols, axis=1))


def _errors(res: EstimateRun, t: float, cols: slice) -> tuple[np.ndarray, np.ndarray]:
    i = _index(t)
    return (
        np.abs(res.mass[i, cols] / MASS - 1.0),
        np.abs(res.damping[i, cols] / DAMPING - 1.0),
    )


@pytest.mark.slow
@pytest.mark.parametrize("t", [60.0, 120.0, 300.0])
def test_noise_free_converges_to_truth(long_run: EstimateRun, t: float) -> None:
    # Measured: 0.04 % mass, 0.06 % damping (8 seeds) -- what is left is the trapezoidal
    # integrator's gain error at the upper end of the 12 Hz excitation band.
    mass_err, damp_err = _errors(long_run, t, slice(0, None, 2))
    assert mass_err.max() < 0.005
    assert damp_err.max() < 0.005


@pytest.mark.slow
def test_noisy_within_5_percent_by_300_s(long_run: EstimateRun) -> None:
    # Measured over 8 seeds: at most 3.0 % mass and 3.8 % damping at 300 s, mean mass error
    # -2 %: noise on zs'' sits in the regressor and biases least squares low.
    mass_err, damp_err = _errors(long_run, 300.0, slice(1, None, 2))
    assert mass_err.max() < 0.05
    assert damp_err.max() < 0.06


def test_mass_std_positive_finite_and_reflects_noise(long_run: EstimateRun) -> None:
    std = long_run.mass_std
    assert np.all(np.isfinite(std))
    assert np.all(std > 0.0)
    # The noisy runs leave a larger residual, hence a larger spread, than the clean ones.
    assert np.all(std[-1, 1::2] > 10.0 * std[-1, 0::2])


def test_outputs_never_leave_configured_ranges(long_run: EstimateRun) -> None:
    cfg = RlsConfig()
    assert np.all((long_run.mass >= cfg.mass_range[0]) & (long_run.mass <= cfg.mass_range[1]))
    assert np.all(
        (long_run.damping >= cfg.damping_range[0]) & (long_run.damping <= cfg.damping_range[1])
    )


def test_holds_initial_values_during_warmup(long_run: EstimateRun) -> None:
    cfg = RlsConfig()
    warm = round(cfg.warmup / TS)
    assert np.all(long_run.mass[:warm] == cfg.initial_mass)
    assert np.all(long_run.damping[:warm] == cfg.initial_damping)
    assert np.all(long_run.mass[warm + 200] != cfg.initial_mass)


@pytest.mark.slow
def test_third_order_highpass_removes_accelerometer_offset() -> None:
    zu, zs = base_excitation_data(MASS, DAMPING, duration=80.0, sample_time=TS, seed=3)
    zs_biased = zs + 0.1  # a constant offset on the sprung accelerometer [m/s^2]
    window = slice(_index(30.0), None)
    errs = {}
    for order in (2, 3):
        res = RlsEstimator(RlsConfig(highpass_order=order)).run(zu, zs_biased)
        errs[order] = np.abs(res.mass[window, 0] / MASS - 1.0).max()
    # Order 2 leaves bias / w_c^2 in the filtered displacement (measured: 2.0 % worst mass
    # error over 30-80 s), order 3 removes it (measured: 0.04 %).
    assert errs[3] < 0.002
    assert errs[2] > 0.01


def _short_data(count: int, seconds: float = 15.0) -> tuple[np.ndarray, np.ndarray]:
    cols = [
        base_excitation_data(MASS + 100.0 * j, DAMPING, duration=seconds, seed=10 + j)
        for j in range(count)
    ]
    return np.stack([c[0] for c in cols], axis=1), np.stack([c[1] for c in cols], axis=1)


def test_step_equals_run() -> None:
    cfg = RlsConfig(warmup=2.0)
    zu, zs = _short_data(2)
    res = RlsEstimator(cfg, count=2).run(zu, zs)
    est = RlsEstimator(cfg, count=2)
    for k in range(zu.shape[0]):
        est.step(zu[k], zs[k])
        np.testing.assert_allclose(est.mass, res.mass[k], rtol=0, atol=1e-12)
        np.testing.assert_allclose(est.damping, res.damping[k], rtol=0, atol=1e-12)
        np.testing.assert_allclose(est.mass_std, res.mass_std[k], rtol=1e-12, atol=0)
    # The run did move away from the initial values, so the comparison had something to see.
    assert np.all(np.abs(res.mass[-1] - cfg.initial_mass) > 50.0)


def test_batch_of_four_equals_four_single_runs() -> None:
    cfg = RlsConfig(warmup=2.0)
    zu, zs = _short_data(4)
    batched = RlsEstimator(cfg, count=4).run(zu, zs)
    for j in range(4):
        single = RlsEstimator(cfg).run(zu[:, j], zs[:, j])
        np.testing.assert_allclose(batched.mass[:, j], single.mass[:, 0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(
            batched.damping[:, j], single.damping[:, 0], rtol=0, atol=1e-12
        )
        np.testing.assert_allclose(
            batched.mass_std[:, j], single.mass_std[:, 0], rtol=1e-12, atol=0
        )


def test_scalar_step_for_single_estimator() -> None:
    est = RlsEstimator(RlsConfig(warmup=0.0))
    for _ in range(5):
        est.step(1.0, 0.5)
    assert est.mass.shape == (1,)
    assert np.isfinite(est.mass[0])


def test_one_dimensional_series_feeds_every_estimator() -> None:
    zu, zs = base_excitation_data(duration=5.0, seed=4)
    res = RlsEstimator(RlsConfig(warmup=1.0), count=3).run(zu, zs)
    assert res.mass.shape == (zu.size, 3)
    assert np.all(res.mass == res.mass[:, :1])


def test_reset_restores_initial_values_for_masked_estimators() -> None:
    cfg = RlsConfig(warmup=2.0)
    zu, zs = _short_data(3)
    est = RlsEstimator(cfg, count=3)
    fresh_std = est.mass_std.copy()
    est.run(zu, zs)
    moved = est.mass.copy()
    est.reset(np.array([True, False, True]))
    assert est.mass[0] == cfg.initial_mass and est.mass[2] == cfg.initial_mass
    assert est.damping[0] == cfg.initial_damping
    assert est.mass_std[0] == pytest.approx(fresh_std[0], rel=1e-12)
    assert est.mass[1] == moved[1]
    # After a full reset the estimators repeat their first run exactly.
    est.reset()
    again = est.run(zu, zs)
    first = RlsEstimator(cfg, count=3).run(zu, zs)
    np.testing.assert_array_equal(again.mass, first.mass)


# --- error paths ------------------------------------------------------------------------


def test_nan_sample_is_refused() -> None:
    est = RlsEstimator(RlsConfig(), count=2)
    with pytest.raises(InputError, match=r"zs_dd sample .*nan.* is not finite"):
        est.step([0.0, 0.0], [0.0, np.nan])


def test_inf_in_series_is_refused() -> None:
    zu = np.zeros((10, 2))
    zs = np.zeros((10, 2))
    zu[4, 1] = np.inf
    with pytest.raises(InputError, match=r"zu_dd\[4, 1\] = .*inf.* is not finite"):
        RlsEstimator(RlsConfig(), count=2).run(zu, zs)


def test_wrong_sample_shape_is_refused() -> None:
    est = RlsEstimator(RlsConfig(), count=4)
    with pytest.raises(InputError, match=r"zu_dd has shape \(3,\), expected \(4,\)"):
        est.step(np.zeros(3), np.zeros(4))


def test_mismatched_series_lengths_are_refused() -> None:
    with pytest.raises(InputError, match=r"zu_dd has shape \(10, 1\) but zs_dd has shape"):
        RlsEstimator().run(np.zeros(10), np.zeros(11))


def test_bad_reset_mask_is_refused() -> None:
    est = RlsEstimator(RlsConfig(), count=3)
    with pytest.raises(InputError, match=r"reset mask .* expected bool \(3,\)"):
        est.reset(np.array([1, 0, 1]))


def test_bad_count_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"count 0 must be an integer >= 1"):
        RlsEstimator(RlsConfig(), count=0)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"spring_stiffness": 0.0}, r"spring_stiffness 0.0 must be a finite number > 0"),
        ({"spring_stiffness": -5.0}, r"spring_stiffness -5.0 must be"),
        ({"sample_time": 0.0}, r"sample_time 0.0 must be a finite number > 0"),
        ({"forgetting": 0.0}, r"forgetting 0.0 must lie in \(0, 1\]"),
        ({"forgetting": 1.01}, r"forgetting 1.01 must lie in \(0, 1\]"),
        ({"highpass_hz": -0.1}, r"highpass_hz -0.1 must be a finite number > 0"),
        ({"highpass_hz": 100.0}, r"highpass_hz 100.0 must be below the Nyquist frequency 100.0"),
        ({"highpass_order": 1}, r"highpass_order 1 must be an integer in \[2, 8\]"),
        ({"highpass_order": 2.0}, r"highpass_order 2.0 must be an integer"),
        ({"warmup": -1.0}, r"warmup -1.0 must be a finite number >= 0"),
        ({"mass_range": (900.0, 900.0)}, r"mass_range lower bound 900.0 must be below upper"),
        ({"damping_range": (9.0, 1.0)}, r"damping_range lower bound 9.0 must be below upper"),
        ({"mass_range": (-1.0, 10.0)}, r"mass_range lower bound -1.0 must be > 0"),
        ({"initial_mass_std": 0.0}, r"initial_mass_std 0.0 must be a finite number > 0"),
        ({"residual_std": -1.0}, r"residual_std -1.0 must be a finite number > 0"),
    ],
)
def test_bad_config_is_refused(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        RlsConfig(**kwargs)  # type: ignore[arg-type]


def test_forgetting_of_one_is_allowed() -> None:
    assert RlsConfig(forgetting=1.0).forgetting == 1.0
