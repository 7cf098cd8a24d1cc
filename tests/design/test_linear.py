"""Appendix A: the stability statements of Examples A1-A3."""

from __future__ import annotations

import numpy as np
import pytest

from fmi_pd.design.linear import (
    a3_boundary,
    closed_loop_eigenvalues,
    example_a1_matrix,
    example_a2_matrix,
    example_a2_vector_field,
    example_a3_matrix,
    stability_intervals,
    thresholds,
)


def test_a1_unstable_for_K_below_one():
    (lo, k1, stable_lo), (k1b, hi, stable_hi) = stability_intervals(example_a1_matrix, 0.5, 3.5)
    assert not stable_lo and stable_hi and k1 == pytest.approx(1.0, abs=1e-9)


def test_a2_unstable_for_M_below_four_fifths():
    """eq. A8 linearised at r = 0: M e'' + 2 e' + (5 M - 4) e = 0 (numerical Jacobian)."""
    np.testing.assert_allclose(example_a2_matrix(0.7), [[0, 1], [-(5 * 0.7 - 4) / 0.7, -2 / 0.7]],
                               atol=1e-8)
    intervals = stability_intervals(example_a2_matrix, 0.5, 1.5)
    assert [s for *_, s in intervals] == [False, True]
    assert intervals[0][1] == pytest.approx(0.8, abs=1e-9)
    # The nonlinear field has e = 0 as an equilibrium for every M.
    assert example_a2_vector_field(0.6)(np.zeros(2)) == pytest.approx([0, 0])


@pytest.mark.parametrize("a", [5.0, 10.0, 20.0, 30.0, 40.0, 50.0])
def test_a3_boundary_between_the_printed_lines(a):
    R, intervals = a3_boundary(a)
    assert 0.102 * a - 0.30 < R < 0.102 * a - 0.15
    # Below the boundary unstable, above stable -- except a tiny stable pocket at R -> 0 the
    # paper does not mention (R below 0.04 for a = 5, 2e-4 for a = 50).
    assert [s for *_, s in intervals] == [True, False, True]
    assert intervals[0][1] < 0.04


@pytest.mark.parametrize("a", [5.0, 20.0, 50.0])
def test_a3_eigenvalues_at_R_equal_2a(a):
    lam = closed_loop_eigenvalues(example_a3_matrix(a, 2 * a)) / a
    np.testing.assert_allclose(np.sort_complex(lam), [-18.0, -1 - 1j, -1 + 1j], rtol=0.07)


def _a3_routh(a: float, R: float, L: float = 0.1, H: float = 1.0, K: float = 1.0) -> tuple:
    """The characteristic polynomial of eq. A16 derived by hand, det(sI - A) =
    s^3 + (K + R/L) s^2 + (K R/L + c2) s + c1, c1 = 2 a^2 H g / L, c2 = (H^2 + H g (2a - 1)) / L
    with g = R; and the Routh-Hurwitz quantity (K + R/L)(K R/L + c2) - c1 (> 0: stable)."""
    g = R
    c1, c2 = 2 * a * a * H * g / L, (H * H + H * g * (2 * a - 1)) / L
    coefficients = [1.0, K + R / L, K * R / L + c2, c1]
    return coefficients, (K + R / L) * (K * R / L + c2) - c1


def test_a3_matrix_has_the_hand_derived_polynomial():
    rng = np.random.default_rng(2)
    for a, R, L, H, K in rng.uniform([2, 0.1, 0.05, 0.5, 0.5], [30, 5, 0.5, 2, 2], (5, 5)):
        coefficients, _ = _a3_routh(a, R, L, H, K)
        np.testing.assert_allclose(np.poly(example_a3_matrix(a, R, L=L, H=H, K=K)),
                                   coefficients, rtol=1e-10)


@pytest.mark.parametrize("a", [5.0, 10.0, 20.0])
def test_a3_thresholds_are_the_routh_hurwitz_roots(a):
    """With the paper's L, H, K the Routh-Hurwitz quantity is 10 (200 a R^2 + (20 a + 100 -
    20 a^2) R + 10): its two roots are the end of the stable pocket and R*(a)."""
    quadratic = [200 * a, 20 * a + 100 - 20 * a * a, 10]
    pocket, boundary = np.sort(np.roots(quadratic).real)
    assert _a3_routh(a, boundary)[1] == pytest.approx(0.0, abs=1e-8 * a ** 3)
    found = thresholds(lambda R: example_a3_matrix(a, R), "R", 1e-9, 0.2 * a + 1, n=800)
    assert [(t.name, t.stable) for t in found] == [("R_pocket", "R < R_pocket"), ("R*", "R > R*")]
    assert found[0].value == pytest.approx(pocket, rel=1e-9)
    assert found[1].value == pytest.approx(boundary, rel=1e-9)
    assert found[1].value == pytest.approx(a3_boundary(a)[0], rel=1e-12)


def test_a1_and_a2_thresholds_with_other_gains():
    """eq. A4 with M: M e''' + (Kd + K - K_hat) e'' + Kp e' + Ki e, Hurwitz iff
    (Kd + K - K_hat) Kp > Ki M; eq. A8 at r = 0: stiffness Kp - (M_hat - M) g0 > 0."""
    (k,) = thresholds(lambda K: example_a1_matrix(K, K_hat=2.0, Kp=3.0, Kd=1.0, Ki=1.5, M=2.0),
                      "K", 0.0, 10.0)
    assert k.name == "K*" and k.value == pytest.approx(2.0 * 1.5 / 3.0 + 2.0 - 1.0, rel=1e-9)
    (m,) = thresholds(lambda M: example_a2_matrix(M, M_hat=1.2, Kp=2.0, Kd=1.0, g0=4.0, K=1.0),
                      "M", 0.01, 5.0)
    assert m.name == "M*" and m.value == pytest.approx(1.2 - 2.0 / 4.0, rel=1e-7)
