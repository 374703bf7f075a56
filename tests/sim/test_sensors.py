"""Accelerometer ADC: saturation and quantization to the ICD v1 wire format."""

import numpy as np
from scipy.signal import freqz

from can_mass.sim.sensors import (
    RESOLUTION,
    WIRE_MAX,
    WIRE_MIN,
    butter2_lowpass,
    saturate_quantize,
)


def test_wire_limits_are_int16_counts():
    assert WIRE_MIN == -163.84
    assert WIRE_MAX == 163.835
    assert RESOLUTION == 0.005


def test_quantization_to_the_wire_resolution():
    rng = np.random.default_rng(0)
    x = rng.normal(0, 20, 10_000)
    q, sat = saturate_quantize(x, None)
    assert not sat.any()
    counts = q / RESOLUTION
    np.testing.assert_allclose(counts, np.rint(counts), atol=1e-9)
    assert np.max(np.abs(q - x)) <= RESOLUTION / 2 + 1e-12


def test_saturation_at_the_wire_limits_and_at_a_lower_range():
    x = np.array([-500.0, -163.9, 0.0, 163.86, 400.0])
    q, sat = saturate_quantize(x, None)
    np.testing.assert_allclose(q, [WIRE_MIN, WIRE_MIN, 0.0, WIRE_MAX, WIRE_MAX])
    np.testing.assert_array_equal(sat, [True, True, False, True, True])
    q, sat = saturate_quantize(np.array([-20.0, 3.0, 19.0]), 16.0)
    np.testing.assert_allclose(q, [-16.0, 3.0, 16.0])
    np.testing.assert_array_equal(sat, [True, False, True])


def test_antialias_filter_is_unit_gain_at_dc_and_minus_3db_at_cutoff():
    b, a = butter2_lowpass(30.0, 800.0)
    assert abs(np.sum(b) / np.sum(a) - 1.0) < 1e-12
    _, h = freqz(b, a, worN=[30.0], fs=800.0)
    assert abs(20 * np.log10(abs(h[0])) + 3.0103) < 0.01
