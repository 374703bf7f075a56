"""Resampling by timestamp onto the 5 ms grid (issue 22): exact on what linear interpolation
is exact on, small on a suspension's signals, causal, and gaps and late samples counted."""

import math

import numpy as np
import pytest

from can_mass import ConfigError
from can_mass.core.resample import CornerJoin, LinearResampler, resample_series

TS = 0.005


def test_a_straight_line_is_reproduced_exactly_at_every_grid_point():
    t = list(0.0013 + 0.01 * np.arange(50))  # 100 Hz, off the grid
    ks, values = resample_series(t, [3.0 - 2.0 * x for x in t], TS, 0.03)
    assert ks == list(range(1, 99))  # grid points inside the samples' span, each once
    assert np.allclose(values, [3.0 - 2.0 * k * TS for k in ks], atol=1e-12)


@pytest.mark.parametrize("rate_hz", [100.0, 250.0, 500.0])
def test_a_wheel_hop_sine_is_within_the_linear_interpolation_bound(rate_hz):
    freq, period = 10.0, 1.0 / rate_hz
    t = list(0.0007 + period * np.arange(int(2 * rate_hz)))
    ks, values = resample_series(t, [math.sin(2 * math.pi * freq * x) for x in t], TS, 3 * period)
    truth = np.sin(2 * math.pi * freq * np.asarray(ks) * TS)
    # |error| <= h^2 / 8 * max|f''| for linear interpolation over a step h.
    bound = period**2 / 8 * (2 * math.pi * freq) ** 2
    assert np.max(np.abs(np.asarray(values) - truth)) <= bound * (1 + 1e-9)
    assert len(ks) == pytest.approx(2 * 200, abs=2)


def test_a_grid_point_is_out_as_soon_as_the_first_sample_after_it_arrives():
    resampler = LinearResampler(TS, 0.05)
    assert resampler.push(0.0, 1.0) == [(0, 1.0)]  # on a grid point
    assert resampler.push(0.004, 2.0) == []  # k = 1 lies after it
    assert resampler.push(0.012, 4.0) == [(1, pytest.approx(2.25)), (2, pytest.approx(3.5))]


def test_a_long_gap_is_left_to_the_pipeline_and_late_samples_are_dropped():
    resampler = LinearResampler(TS, 0.025)
    resampler.push(0.001, 0.0)
    assert resampler.push(0.011, 1.0) == [(1, pytest.approx(0.4)), (2, pytest.approx(0.9))]
    assert resampler.push(0.051, 5.0) == []  # 40 ms without a sample: nothing made up
    assert resampler.counters.gaps == 1
    assert resampler.push(0.050, 9.0) == [] and resampler.push(0.051, 9.0) == []
    assert resampler.counters.late == 2
    assert resampler.push(0.061, 6.0) == [(11, pytest.approx(5.4)), (12, pytest.approx(5.9))]


def test_bad_periods_are_config_errors():
    with pytest.raises(ConfigError, match=r"max_gap_s 0 must be a finite number > 0"):
        LinearResampler(TS, 0)
    with pytest.raises(ConfigError, match=r"period nan must be a finite number > 0"):
        LinearResampler(float("nan"), 0.1)


def test_the_join_pairs_body_and_axle_and_forgets_a_partner_that_never_comes():
    join = CornerJoin(horizon=4)
    assert join.add(0, 1, 0.5) is None
    assert join.add(1, 1, -0.5) == (1, 0.5, -0.5)
    assert join.add(1, 2, 1.0) is None  # its body never comes
    for k in range(3, 9):
        assert join.add(0, k, 1.0) is None
        assert join.add(1, k, 2.0) == (k, 1.0, 2.0)
    assert join.add(0, 2, 7.0) is None  # too late: the axle's value of 2 was forgotten
