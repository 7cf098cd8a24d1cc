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
