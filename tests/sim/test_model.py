"""Quarter-car model: Table I, equilibrium, free response per damper branch, energy balance."""

import numpy as np
import pytest
from scipy.integrate import simpson

from can_mass.errors import ConfigError
from can_mass.sim.model import (
    G,
    QuarterCarBank,
    QuarterCarParams,
    damper_force,
    free_response,
)

H = 0.005 / 4  # the default internal step


def test_table_one_defaults_and_damping_ratios():
    p = QuarterCarParams()
    assert (p.ms, p.ks, p.mu, p.ku, p.bu) == (803.0, 63528.0, 98.0, 204394.0, 0.0)
    assert (p.c_ext, p.c_cmp) == (3428.0, 10571.0)
    assert p.damping_ratio(p.c_ext) == pytest.approx(0.24, abs=0.005)
    assert p.damping_ratio(p.c_cmp) == pytest.approx(0.74, abs=0.005)
    assert p.body_frequency() == pytest.approx(np.sqrt(63528 / 803) / (2 * np.pi))


def test_damper_force_is_piecewise_linear_with_extension_positive():
    v = np.array([-0.2, 0.0, 0.3])
    np.testing.assert_allclose(damper_force(v, 3428.0, 10571.0), [-2114.2, 0.0, 1028.4], rtol=1e-15)


def test_static_equilibrium_stays_put_exactly():
    bank = QuarterCarBank(QuarterCarParams(), np.array([803.0, 1200.0]), H)
    zero = np.zeros(2)
    for _ in range(2000):
        bank.step(zero, zero)
    np.testing.assert_array_equal(bank.w[:, :4], 0.0)
    zs, zu, f = bank.accelerations(bank.w[:, :4], zero, zero, bank.mass, bank.m0)
    np.testing.assert_array_equal(np.concatenate([zs, zu, f]), 0.0)


def test_mass_change_settles_at_the_new_static_deflection():
    p = QuarterCarParams()
    bank = QuarterCarBank(p, np.array([803.0]), H)
    bank.set_mass(0, 1203.0)
    zero = np.zeros(1)
    for _ in range(round(20.0 / H)):
        bank.step(zero, zero)
    dm = 400.0
    # The body sinks by dm g (1/ks + 1/ku) and the wheel by dm g / ku.
    assert bank.w[0, 0] == pytest.approx(-dm * G * (1 / p.ks + 1 / p.ku), rel=1e-6)
    assert bank.w[0, 1] == pytest.approx(-dm * G / p.ku, rel=1e-6)


def _half_cycle(params, x0):
    """Wheel held (very stiff tire): time and sprung position at the first velocity zero."""
    h = 0.005 / 16
    y0 = [[x0, 0.0, 0.0, 0.0]]
    t, y = free_response(params, y0, 1.0, h)
    v = y[:, 0, 2]
    k = int(np.nonzero(np.sign(v[2:]) != np.sign(v[1:-1]))[0][0]) + 1
    # Linear interpolation of the zero crossing of v between k and k + 1.
    frac = v[k] / (v[k] - v[k + 1])
    t_zero = t[k] + frac * h
    return t_zero, y[k, 0, 0] + frac * (y[k + 1, 0, 0] - y[k, 0, 0])


@pytest.mark.parametrize(
    ("x0", "c"), [(-0.05, "c_ext"), (0.05, "c_cmp")], ids=["extension", "compression"]
)
def test_free_response_of_each_branch_matches_table_one(x0, c):
    # Released from rest, the body moves up (extension) from below equilibrium and
    # down (compression) from above: each first half-cycle is a linear oscillator
    # with that branch's damping ratio at the body frequency.
    p = QuarterCarParams(ku=1e10)
    zeta = p.damping_ratio(getattr(p, c))
    wn = 2 * np.pi * p.body_frequency()
    wd = wn * np.sqrt(1 - zeta**2)
    t_half, x_half = _half_cycle(p, x0)
    assert t_half == pytest.approx(np.pi / wd, rel=2e-3)
    ratio = -x_half / x0
    assert ratio == pytest.approx(np.exp(-zeta * np.pi / np.sqrt(1 - zeta**2)), rel=2e-3)
    # And so the Table I ratio is recovered from the response itself.
    delta = np.log(1 / ratio)
    zeta_measured = delta / np.sqrt(np.pi**2 + delta**2)
    assert zeta_measured == pytest.approx({"c_ext": 0.24, "c_cmp": 0.74}[c], abs=0.005)


def test_extension_and_compression_respond_differently():
    y0 = [[0.05, 0.0, 0.0, 0.0], [-0.05, 0.0, 0.0, 0.0]]
    _, y = free_response(QuarterCarParams(), y0, 2.0, H)
    asym = np.max(np.abs(y[:, 0, 0] + y[:, 1, 0]))
    assert asym > 0.01  # centimetres apart, not rounding
    _, y_lin = free_response(QuarterCarParams(), y0, 2.0, H, damper="linear")
    np.testing.assert_allclose(y_lin[:, 0, :], -y_lin[:, 1, :], atol=1e-15)


@pytest.mark.parametrize(
    "y0",
    [[-0.05, 0.0, 0.0, 0.0], [0.05, 0.0, 0.0, 0.0], [0.0, 0.0, 0.5, 0.0], [0.0, 0.0, 0.0, -1.0]],
)
def test_energy_balance_of_the_free_response(y0):
    # Mechanical energy lost = energy dissipated by the damper (Simpson on the
    # internal-rate samples of F(v) v), to 2e-5 of the initial energy.
    p = QuarterCarParams()
    t, y = free_response(p, [y0], 5.0, H)
    bank = QuarterCarBank(p, np.array([p.ms]), H)
    e = bank.energy(y[:, 0, :], 0.0)
    v = y[:, 0, 2] - y[:, 0, 3]
    dissipated = simpson(damper_force(v, p.c_ext, p.c_cmp) * v, x=t)
    assert e[0] - e[-1] == pytest.approx(dissipated, abs=2e-5 * e[0])
    assert e[-1] < 1e-3 * e[0]
    # Energy never increases from one step to the next.
    assert np.max(np.diff(e)) <= 1e-9 * e[0]


def test_damper_does_not_chatter():
    # v changes sign only at genuine crossings: no run of one sign lasts a single
    # step (a chattering damper would flip every step near v = 0).
    _, y = free_response(QuarterCarParams(), [[0.0, 0.02, 0.0, 0.0]], 3.0, H)
    v = y[:, 0, 2] - y[:, 0, 3]
    v = v[np.abs(v) > 1e-12]
    flips = np.nonzero(np.diff(np.sign(v)))[0]
    assert len(flips) >= 4
    assert np.min(np.diff(flips)) > 5


def test_step_size_convergence():
    y0 = [[0.03, -0.01, 0.2, -0.5]]
    # The default step (Ts / 4) agrees with a 16x finer one to 1e-4 of each
    # state's peak over the whole response.
    _, coarse = free_response(QuarterCarParams(), y0, 2.0, 0.005 / 4)
    _, fine = free_response(QuarterCarParams(), y0, 2.0, 0.005 / 64)
    peak = np.abs(fine).max(axis=(0, 1))
    err = np.abs(coarse - fine[::16]).max(axis=(0, 1))
    assert np.all(err < 1e-4 * peak)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"ms": -1.0}, r"ms -1.0 must be > 0"),
        ({"ku": 0.0}, r"ku 0.0 must be > 0"),
        ({"c_ext": -5.0}, r"c_ext -5.0 must be >= 0"),
        ({"bu": float("nan")}, r"bu nan must be >= 0"),
    ],
)
def test_params_validation(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        QuarterCarParams(**kwargs)


def test_bank_validation():
    p = QuarterCarParams()
    with pytest.raises(ConfigError, match=r"damper 'soft' must be one of"):
        QuarterCarBank(p, np.array([803.0]), H, damper="soft")
    with pytest.raises(ConfigError, match=r"internal step h 0.0 s must be > 0"):
        QuarterCarBank(p, np.array([803.0]), 0.0)
    with pytest.raises(ConfigError, match=r"sprung mass -3.0 kg must be > 0"):
        QuarterCarBank(p, np.array([803.0, -3.0]), H)
    with pytest.raises(ConfigError, match=r"linear_damping -1.0 N\*s/m must be >= 0"):
        QuarterCarBank(p, np.array([803.0]), H, linear_damping=-1.0)
    bank = QuarterCarBank(p, np.array([803.0]), H)
    with pytest.raises(ConfigError, match=r"sprung mass 0.0 kg must be > 0"):
        bank.set_mass(0, 0.0)


def test_energy_balance_with_tire_damping():
    p = QuarterCarParams(bu=300.0)
    t, y = free_response(p, [[0.0, 0.03, 0.0, 0.0]], 3.0, H)
    bank = QuarterCarBank(p, np.array([p.ms]), H)
    e = bank.energy(y[:, 0, :], 0.0)
    v = y[:, 0, 2] - y[:, 0, 3]
    power = damper_force(v, p.c_ext, p.c_cmp) * v + p.bu * y[:, 0, 3] ** 2
    assert e[0] - e[-1] == pytest.approx(simpson(power, x=t), abs=2e-5 * e[0])
