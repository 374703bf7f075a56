import numpy as np
import pytest
from numpy.polynomial import legendre as npleg
from scipy import integrate

from can_mass.errors import ConfigError
from can_mass.estimation.chaos import (
    deterministic_system,
    galerkin_matrices,
    kappa,
    legendre,
    legendre_power_matrix,
    multi_indices,
    term_count,
)


@pytest.mark.parametrize("order", [1, 2, 3, 5, 7, 9])
def test_term_count_and_paper_ordering(order):
    i_deg, j_deg = multi_indices(order)
    sigma = order * (order + 3) // 2  # the paper's sigma = S (S + 3) / 2
    assert term_count(order) == sigma + 1 == len(i_deg)
    for k, (i, j) in enumerate(zip(i_deg, j_deg, strict=True)):
        assert i + j <= order
        # kappa = i (S + (3 - i) / 2) + j, evaluated as the paper writes it
        assert k == kappa(i, j, order) == int(i * (order + (3 - i) / 2) + j)
    assert len(set(zip(i_deg, j_deg, strict=True))) == len(i_deg)


def test_kappa_and_order_refuse_invalid_values():
    with pytest.raises(ConfigError, match=r"\(i, j\) = \(3, 1\) outside i \+ j <= S = 3"):
        kappa(3, 1, 3)
    for bad in (0, -2, 1.5, True):
        with pytest.raises(ConfigError, match=r"polynomial order S = .* must be an integer >= 1"):
            term_count(bad)


def test_legendre_recurrence_matches_numpy():
    xi = np.linspace(-1, 1, 41)
    phi, dphi = legendre(8, xi)
    pw = xi[:, None] ** np.arange(9)
    both = pw @ legendre_power_matrix(8)
    for n in range(9):
        unit = np.eye(9)[n]
        np.testing.assert_allclose(phi[:, n], npleg.legval(xi, unit), atol=1e-13)
        np.testing.assert_allclose(dphi[:, n], npleg.legval(xi, npleg.legder(unit)), atol=1e-12)
        np.testing.assert_allclose(both[:, n], phi[:, n], atol=1e-12)
        np.testing.assert_allclose(both[:, 9 + n], dphi[:, n], atol=1e-11)


def _brute_force(order, weight):
    """<Phi_n, w Phi_k> on a 30x30 Gauss grid with numpy's own Legendre evaluation."""
    nodes, weights = npleg.leggauss(30)
    i_deg, j_deg = multi_indices(order)
    x1, x2 = np.meshgrid(nodes, nodes, indexing="ij")
    w2 = np.outer(weights, weights) * weight(x1, x2)
    eye = np.eye(order + 1)
    pairs = zip(i_deg, j_deg, strict=True)
    basis = np.stack([npleg.legval(x1, eye[i]) * npleg.legval(x2, eye[j]) for i, j in pairs])
    return np.einsum("ab,nab,kab->nk", w2, basis, basis)


@pytest.mark.parametrize("order", [1, 3, 7])
def test_galerkin_matrices_match_brute_force_quadrature(order):
    g = galerkin_matrices(order)
    np.testing.assert_allclose(g.xi, _brute_force(order, lambda a, b: 1.0 + 0 * a), atol=1e-13)
    np.testing.assert_allclose(g.xi1, _brute_force(order, lambda a, b: a), atol=1e-13)
    np.testing.assert_allclose(g.xi2, _brute_force(order, lambda a, b: b), atol=1e-13)
    np.testing.assert_allclose(g.xi12, _brute_force(order, lambda a, b: a * b), atol=1e-13)
    for mat in (g.xi, g.xi1, g.xi2, g.xi12):
        np.testing.assert_array_equal(mat, mat.T)
    assert (np.count_nonzero(g.xi1, axis=1) <= 2).all()
    assert (np.count_nonzero(g.xi2, axis=1) <= 2).all()
    assert (np.count_nonzero(g.xi12, axis=1) <= 4).all()
    i_deg, j_deg = multi_indices(order)
    np.testing.assert_allclose(np.diag(g.xi), 4.0 / ((2 * i_deg + 1) * (2 * j_deg + 1)))


def test_one_entry_against_adaptive_integration():
    # <Phi_kappa(2,1), xi1 xi2 Phi_kappa(1,0)> with scipy's adaptive dblquad, independent of
    # any Gauss rule.
    order = 3
    g = galerkin_matrices(order)
    n, k = kappa(2, 1, order), kappa(1, 0, order)

    def integrand(x2, x1):
        return (1.5 * x1**2 - 0.5) * x2 * x1 * x2 * x1

    value, _ = integrate.dblquad(integrand, -1, 1, -1, 1)
    assert g.xi12[n, k] == pytest.approx(value, abs=1e-12)
    assert value != 0.0


def test_deterministic_system_shape_input_and_stability():
    a_det, b_det = deterministic_system(7, 63528.0, (1 / 1008, 11 / 25200), (7000.0, 4500.0))
    assert a_det.shape == (72, 72) and b_det.shape == (72,)
    # B_DET = blockdiag(Xi)^-1 B_PCE puts -1 on x2_0 only: zu'' enters the mean stroke rate.
    expected = np.zeros(72)
    expected[36] = -1.0
    np.testing.assert_allclose(b_det, expected)
    # Every member of the prior family is a damped oscillator, so A_DET is stable.
    assert np.linalg.eigvals(a_det).real.max() < 0
