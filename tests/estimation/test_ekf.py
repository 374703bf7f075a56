"""Tests of the joint EKF peer against the true linear base-excitation model."""

from __future__ import annotations

import numpy as np
import pytest

from can_mass.errors import ConfigError, InputError
from can_mass.estimation.base import EstimateRun
from can_mass.estimation.ekf import EkfConfig, EkfEstimator
from tests.estimation.linear_source import base_excitation_data

MASS, DAMPING, TS = 803.0, 7000.0, 0.005
NOISE = 0.54  # m/s^2 on both channels, the paper's Section IV
SEEDS = (0, 1)


def _index(t: float) -> int:
    return round(t / TS) - 1


@pytest.fixture(scope="module")
def long_run() -> tuple[EkfEstimator, EstimateRun]:
    """300 s runs; columns: seed 0 clean, seed 0 noisy, seed 1 clean, seed 1 noisy."""
    zu_cols, zs_cols = [], []
    for seed in SEEDS:
        zu, zs = base_excitation_data(MASS, DAMPING, duration=300.0, sample_time=TS, seed=seed)
        rng = np.random.default_rng(100 + seed)
        zu_cols += [zu, zu + NOISE * rng.standard_normal(zu.shape)]
        zs_cols += [zs, zs + NOISE * rng.standard_normal(zs.shape)]
    est = EkfEstimator(EkfConfig(), count=4)
    return est, est.run(np.stack(zu_cols, axis=1), np.stack(zs_cols, axis=1))


def _errors(res: EstimateRun, t: float, cols: slice) -> tuple[np.ndarray, np.ndarray]:
    i = _index(t)
    return (
        np.abs(res.mass[i, cols] / MASS - 1.0),
        np.abs(res.damping[i, cols] / DAMPING - 1.0),
    )


@pytest.mark.slow
@pytest.mark.parametrize("t", [60.0, 120.0, 300.0])
def test_noise_free_converges_to_truth(
    long_run: tuple[EkfEstimator, EstimateRun], t: float
) -> None:
    # Measured (8 seeds): at most 0.07 % mass and 0.06 % damping from 10 s on.
    mass_err, damp_err = _errors(long_run[1], t, slice(0, None, 2))
    assert mass_err.max() < 0.005
    assert damp_err.max() < 0.005


@pytest.mark.slow
@pytest.mark.parametrize("t", [120.0, 300.0])
def test_noisy_converges(long_run: tuple[EkfEstimator, EstimateRun], t: float) -> None:
    # Measured (8 seeds): at most 0.4 % mass and 0.9 % damping at 120 s and 300 s.
    mass_err, damp_err = _errors(long_run[1], t, slice(1, None, 2))
    assert mass_err.max() < 0.02
    assert damp_err.max() < 0.03


def test_mass_std_positive_finite_and_consistent(
    long_run: tuple[EkfEstimator, EstimateRun],
) -> None:
    est, res = long_run
    assert np.all(np.isfinite(res.mass_std))
    assert np.all(res.mass_std > 0.0)
    # Uncertainty shrinks from the prior (300 kg) as data arrive.
    assert np.all(res.mass_std[-1] < 0.05 * res.mass_std[0])
    # In the noisy runs the final error is within 3 sigma.
    err = np.abs(res.mass[-1, 1::2] - MASS)
    assert np.all(err < 3.0 * res.mass_std[-1, 1::2])
    np.testing.assert_array_equal(est.mass_std, res.mass_std[-1])


def test_covariance_stays_symmetric_positive_definite(
    long_run: tuple[EkfEstimator, EstimateRun],
) -> None:
    cov = long_run[0]._cov
    np.testing.assert_array_equal(cov, cov.transpose(0, 2, 1))
    assert np.all(np.linalg.eigvalsh(cov) > 0.0)


def test_prediction_jacobian_matches_finite_differences() -> None:
    est = EkfEstimator(EkfConfig(), count=1)
    z = np.array([[0.03, -0.4, 1.2, 0.9]])
    u0, u1 = np.array([2.0]), np.array([-3.0])

    def predict(zz: np.ndarray) -> np.ndarray:
        x1, x2, _ = est._predict(zz, u0, u1)
        return np.array([x1[0], x2[0], zz[0, 2], zz[0, 3]])

    _, _, jac = est._predict(z, u0, u1)
    numeric = np.empty((4, 4))
    for j in range(4):
        dz = np.zeros((1, 4))
        dz[0, j] = 1e-6 * max(1.0, abs(z[0, j]))
        numeric[:, j] = (predict(z + dz) - predict(z - dz)) / (2.0 * dz[0, j])
    np.testing.assert_allclose(jac[0], numeric, rtol=1e-7, atol=1e-10)


def test_true_mass_outside_range_is_clamped_not_nan() -> None:
    cfg = EkfConfig()
    zu, zs = base_excitation_data(2500.0, DAMPING, duration=20.0, seed=7)
    res = EkfEstimator(cfg).run(zu, zs)
    assert np.all(np.isfinite(res.mass)) and np.all(np.isfinite(res.mass_std))
    assert res.mass.max() <= cfg.mass_range[1] * (1.0 + 1e-12)
    assert res.mass[-1, 0] == pytest.approx(cfg.mass_range[1], rel=1e-9)


def _short_data(count: int, seconds: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
    cols = [
        base_excitation_data(MASS + 100.0 * j, DAMPING, duration=seconds, seed=10 + j)
        for j in range(count)
    ]
    return np.stack([c[0] for c in cols], axis=1), np.stack([c[1] for c in cols], axis=1)


def test_step_equals_run() -> None:
    cfg = EkfConfig()
    zu, zs = _short_data(2)
    res = EkfEstimator(cfg, count=2).run(zu, zs)
    est = EkfEstimator(cfg, count=2)
    for k in range(zu.shape[0]):
        est.step(zu[k], zs[k])
        np.testing.assert_allclose(est.mass, res.mass[k], rtol=0, atol=1e-12)
        np.testing.assert_allclose(est.damping, res.damping[k], rtol=0, atol=1e-12)
        np.testing.assert_allclose(est.mass_std, res.mass_std[k], rtol=1e-12, atol=0)
    assert np.all(np.abs(res.mass[-1] - cfg.initial_mass) > 50.0)


def test_batch_of_four_equals_four_single_runs() -> None:
    cfg = EkfConfig()
    zu, zs = _short_data(4)
    batched = EkfEstimator(cfg, count=4).run(zu, zs)
    for j in range(4):
        single = EkfEstimator(cfg).run(zu[:, j], zs[:, j])
        np.testing.assert_allclose(batched.mass[:, j], single.mass[:, 0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(
            batched.damping[:, j], single.damping[:, 0], rtol=0, atol=1e-12
        )
        np.testing.assert_allclose(
            batched.mass_std[:, j], single.mass_std[:, 0], rtol=1e-12, atol=0
        )


def test_scalar_step_for_single_estimator() -> None:
    est = EkfEstimator()
    for _ in range(5):
        est.step(1.0, 0.5)
    assert est.mass.shape == (1,)
    assert np.isfinite(est.mass[0])


def test_reset_restores_initial_values_for_masked_estimators() -> None:
    cfg = EkfConfig()
    zu, zs = _short_data(3, seconds=3.0)
    est = EkfEstimator(cfg, count=3)
    fresh_std = est.mass_std.copy()
    assert fresh_std[0] == pytest.approx(cfg.initial_mass_std, rel=1e-12)
    est.run(zu, zs)
    moved = est.mass.copy()
    est.reset(np.array([False, True, False]))
    assert est.mass[1] == pytest.approx(cfg.initial_mass, rel=1e-15)
    assert est.damping[1] == pytest.approx(cfg.initial_damping, rel=1e-15)
    assert est.mass_std[1] == pytest.approx(fresh_std[1], rel=1e-12)
    assert est.mass[0] == moved[0] and est.mass[2] == moved[2]
    est.reset()
    again = est.run(zu, zs)
    first = EkfEstimator(cfg, count=3).run(zu, zs)
    np.testing.assert_array_equal(again.mass, first.mass)


# --- error paths ------------------------------------------------------------------------


def test_nan_sample_is_refused() -> None:
    est = EkfEstimator(EkfConfig(), count=2)
    with pytest.raises(InputError, match=r"zu_dd sample .*nan.* is not finite"):
        est.step([np.nan, 0.0], [0.0, 0.0])


def test_wrong_sample_shape_is_refused() -> None:
    est = EkfEstimator(EkfConfig(), count=2)
    with pytest.raises(InputError, match=r"zs_dd has shape \(2, 1\), expected \(2,\)"):
        est.step(np.zeros(2), np.zeros((2, 1)))


def test_wrong_series_shape_is_refused() -> None:
    with pytest.raises(InputError, match=r"zu_dd has shape \(10, 3\), expected \(T,\) or \(T, 2\)"):
        EkfEstimator(EkfConfig(), count=2).run(np.zeros((10, 3)), np.zeros((10, 2)))


def test_mismatched_series_lengths_are_refused() -> None:
    with pytest.raises(InputError, match=r"zu_dd has shape \(10, 1\) but zs_dd has shape"):
        EkfEstimator().run(np.zeros(10), np.zeros(12))


def test_bad_reset_mask_is_refused() -> None:
    with pytest.raises(InputError, match=r"reset mask .* expected bool \(2,\)"):
        EkfEstimator(EkfConfig(), count=2).reset(np.array([True]))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"spring_stiffness": 0.0}, r"spring_stiffness 0.0 must be a finite number > 0"),
        ({"sample_time": -0.005}, r"sample_time -0.005 must be a finite number > 0"),
        ({"mass_range": (1800.0, 700.0)}, r"mass_range lower bound 1800.0 must be below upper"),
        ({"damping_range": (5.0, 5.0)}, r"damping_range lower bound 5.0 must be below upper"),
        ({"initial_mass": 0.0}, r"initial_mass 0.0 must be a finite number > 0"),
        ({"initial_damping_std": -1.0}, r"initial_damping_std -1.0 must be a finite number > 0"),
        ({"initial_velocity_std": 0.0}, r"initial_velocity_std 0.0 must be"),
        ({"measurement_noise_std": 0.0}, r"measurement_noise_std 0.0 must be a finite number > 0"),
        ({"input_noise_std": -0.1}, r"input_noise_std -0.1 must be a finite number >= 0"),
        ({"mass_walk_std": -1.0}, r"mass_walk_std -1.0 must be a finite number >= 0"),
        ({"damping_walk_std": float("nan")}, r"damping_walk_std nan must be a finite number >= 0"),
    ],
)
def test_bad_config_is_refused(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        EkfConfig(**kwargs)  # type: ignore[arg-type]


def test_zero_process_noise_is_allowed() -> None:
    cfg = EkfConfig(input_noise_std=0.0, mass_walk_std=0.0, damping_walk_std=0.0)
    zu, zs = base_excitation_data(duration=2.0, seed=5)
    res = EkfEstimator(cfg).run(zu, zs)
    assert np.all(np.isfinite(res.mass))
