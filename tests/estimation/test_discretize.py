import numpy as np
import pytest
from scipy.integrate import solve_ivp

from can_mass.errors import ConfigError
from can_mass.estimation.discretize import discretize

A = np.array([[0.0, 1.0], [-79.0, -8.7]])  # a quarter car's body mode, 1.4 Hz, zeta 0.49
B = np.array([0.0, -1.0])
TS = 0.005


def _exact(u_of_t, t_end):
    sol = solve_ivp(
        lambda t, x: A @ x + B * u_of_t(t), (0.0, t_end), [0.0, 0.0], rtol=1e-11, atol=1e-13,
        max_step=TS / 4,
    )
    return sol.y[:, -1]


def _run(phi, g0, g1, u):
    x = np.zeros(2)
    for k in range(len(u) - 1):
        x = phi @ x + g0 * u[k] + g1 * u[k + 1]
    return x


def test_first_order_hold_is_exact_for_piecewise_linear_input():
    rng = np.random.default_rng(3)
    u = rng.normal(size=41)
    t = np.arange(41) * TS
    phi, g0, g1 = discretize(A, B, TS, "foh")
    np.testing.assert_allclose(_run(phi, g0, g1, u), _exact(lambda s: np.interp(s, t, u), t[-1]),
                               rtol=1e-7, atol=1e-11)


def test_zero_order_hold_is_exact_for_piecewise_constant_input():
    rng = np.random.default_rng(4)
    u = rng.normal(size=41)
    phi, g0, g1 = discretize(A, B, TS, "zoh")
    assert not g1.any()

    def held(s):
        return u[min(int(s / TS + 1e-9), 39)]

    np.testing.assert_allclose(_run(phi, g0, g1, u), _exact(held, 40 * TS), rtol=1e-6, atol=1e-10)


def test_holds_agree_on_a_constant_input():
    phi_f, g0_f, g1_f = discretize(A, B, TS, "foh")
    phi_z, g0_z, _ = discretize(A, B, TS, "zoh")
    np.testing.assert_allclose(phi_f, phi_z)
    np.testing.assert_allclose(g0_f + g1_f, g0_z, rtol=1e-12)


def test_discretize_refuses_bad_arguments():
    with pytest.raises(ConfigError, match=r"sample time 0.0 must be a finite number > 0"):
        discretize(A, B, 0.0)
    with pytest.raises(ConfigError, match=r"sample time -0.1 must be a finite number > 0"):
        discretize(A, B, -0.1)
    with pytest.raises(ConfigError, match=r"hold 'cubic' must be one of \('foh', 'zoh'\)"):
        discretize(A, B, TS, "cubic")
