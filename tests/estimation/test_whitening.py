"""The prewhitening filter: the block form equals scipy's lfilter, and it whitens what it says."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from can_mass.dsp import BlockFilter, biquad_from_ba, biquad_step
from can_mass.errors import ConfigError
from can_mass.estimation import PceMlConfig
from can_mass.estimation.whitening import whitening_filter

TS = 0.005


@pytest.mark.parametrize("order", [2, 4])
def test_blocks_of_any_length_equal_one_lfilter_pass(order: int) -> None:
    num, den = whitening_filter(982.0, 5292.0, 63528.0, 1.5, TS)
    if order == 4:  # a cascade with a low-pass: BlockFilter takes any order
        lp_num, lp_den = signal.butter(2, 15.0, fs=1.0 / TS)
        num, den = np.convolve(num, lp_num), np.convolve(den, lp_den)
    block = BlockFilter.of(num, den, 20)
    assert block.order == order
    u = np.random.default_rng(1).standard_normal((3, 137, 5))
    state = np.zeros((3, block.order, 5))
    pieces, start = [], 0
    for n in (20, 20, 7, 1, 20, 20, 20, 19, 10):
        pieces.append(block.apply(u[:, start : start + n], state))
        start += n
    assert start == u.shape[1]
    expected = signal.lfilter(num, den, u, axis=1)
    np.testing.assert_allclose(np.concatenate(pieces, axis=1), expected, rtol=0, atol=1e-10)


def test_the_filter_whitens_the_residual_of_input_noise() -> None:
    """|W|^2 (1 + r^2 |G|^2) = 1 at every frequency, G the quarter car's transmissibility."""
    m, b, k, r = 1100.0, 7000.0, 63528.0, 1.3
    num, den = whitening_filter(m, b, k, r, TS)
    freqs = np.array([0.05, 0.5, 1.2, 2.0, 5.0, 12.0, 30.0])
    _, w = signal.freqz(num, den, worN=freqs, fs=1.0 / TS)
    # The bilinear transform warps frequency: compare at the analog frequency it maps to.
    s = 1j * 2.0 / TS * np.tan(np.pi * freqs * TS)
    g = (b * s + k) / (m * s * s + b * s + k)
    np.testing.assert_allclose(np.abs(w) ** 2 * (1.0 + r * r * np.abs(g) ** 2), 1.0, rtol=1e-9)


def test_ratio_zero_is_the_identity() -> None:
    num, den = whitening_filter(982.0, 5292.0, 63528.0, 0.0, TS)
    _, w = signal.freqz(num, den, worN=[0.1, 1.0, 10.0, 90.0], fs=1.0 / TS)
    np.testing.assert_allclose(np.abs(w), 1.0, rtol=1e-12)


@pytest.mark.parametrize(
    ("field", "value"), [("whitening_ratio", -1.0), ("whitening_ratio", float("nan"))]
)
def test_bad_whitening_settings_are_config_errors(field: str, value: float) -> None:
    with pytest.raises(ConfigError, match=field):
        PceMlConfig(**{field: value})


def test_a_second_order_block_filter_is_the_biquad_step_over_a_block() -> None:
    """Same transposed-direct-form state as :func:`can_mass.dsp.biquad_step`."""
    num, den = whitening_filter(1100.0, 7000.0, 63528.0, 1.0, TS)
    block = BlockFilter.of(num, den, 20)
    u = np.random.default_rng(2).standard_normal((1, 20, 3))
    state = np.zeros((1, 2, 3))
    out = block.apply(u, state)
    section, step_state = biquad_from_ba(num, den), np.zeros((2, 3))
    stepped = np.array([biquad_step(section, step_state, u[0, k]) for k in range(20)])
    np.testing.assert_allclose(out[0], stepped, rtol=0, atol=1e-12)
    np.testing.assert_allclose(state[0], step_state, rtol=0, atol=1e-12)
