"""Parameter boxes and the vertex lemmas (Lemmas 2, 3 and 4)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from fmi_pd.design.boxes import (
    empty_box,
    function_box,
    parameter_box,
    product_box,
    quadratic_substitution,
)
from fmi_pd.errors import InputError


def test_vertices_of_lemma_2():
    box = parameter_box({"p1": (0.0, 1.0), "p2": (0.0, 0.1), "fixed": 3.0})
    v = box.vertices()
    assert v.shape == (4, 3) and np.all(v[:, 2] == 3.0)
    assert {tuple(x) for x in v[:, :2]} == set(itertools.product((0.0, 1.0), (0.0, 0.1)))
    assert empty_box().vertices().shape == (1, 0)


def test_min_greater_than_max_is_a_one_line_error_naming_the_field():
    with pytest.raises(InputError, match=r"^box field 'K': min 3.5 > max 0.5$"):
        parameter_box({"M": (0.5, 1.5), "K": (3.5, 0.5)})


def _sym_lambda_min(H):
    return np.linalg.eigvalsh(H + np.swapaxes(H, -1, -2))[..., 0]


def test_lemma_2_multiaffine_ratio_extremum_at_a_vertex():
    rng = np.random.default_rng(3)
    H0, H1, H2, H12 = rng.normal(size=(4, 3, 3))
    box = parameter_box({"p1": (-1.0, 2.0), "p2": (0.5, 1.5)})

    def H(p):  # multi-affine numerator over a positive multi-affine denominator (eq. 29)
        p1, p2 = p[..., 0, None, None], p[..., 1, None, None]
        return (H0 + H1 * p1 + H2 * p2 + H12 * p1 * p2) / (2.0 + 0.3 * p1 + 0.2 * p1 * p2)

    grid = np.stack(np.meshgrid(np.linspace(-1, 2, 61), np.linspace(0.5, 1.5, 61)), -1)
    dense = _sym_lambda_min(H(grid.reshape(-1, 2))).min()
    vertex = _sym_lambda_min(H(box.vertices())).min()
    assert vertex == pytest.approx(dense, abs=1e-12)


def test_lemma_3_substitution_gives_a_lower_estimate():
    rng = np.random.default_rng(4)
    H0, H1, H2 = rng.normal(size=(3, 2, 2))
    box = parameter_box({"p": (-1.0, 2.0)})
    qbox = quadratic_substitution(box)
    assert qbox.names == ("p", "p'") and len(qbox.vertices()) == 4

    def H(p):  # quadratic in p (eq. 30)
        p = p[..., 0, None, None]
        return H0 + H1 * p + H2 * p * p

    def H_a(pa):  # p^2 replaced by p p' (Lemma 3)
        p, q = pa[..., 0, None, None], pa[..., 1, None, None]
        return H0 + H1 * p + H2 * p * q

    dense = _sym_lambda_min(H(np.linspace(-1, 2, 3001)[:, None])).min()
    estimate = _sym_lambda_min(H_a(qbox.vertices())).min()
    assert estimate <= dense + 1e-12


def test_lemma_4_box_of_bounded_functions():
    beta = parameter_box({"b2": (-11 * np.pi / 12, -np.pi / 12), "b3": (-11 * np.pi / 12,
                                                                       -np.pi / 12)})
    box = function_box({"c2": lambda b: np.cos(b[:, 0]),
                        "c23": lambda b: np.cos(b[:, 0] + b[:, 1])}, beta)
    assert box.lower[0] == pytest.approx(np.cos(11 * np.pi / 12), abs=1e-9)
    assert box.upper[0] == pytest.approx(np.cos(np.pi / 12), abs=1e-9)
    # b2 + b3 spans [-11 pi/6, -pi/6], which contains -pi: cos reaches -1.
    assert box.lower[1] == pytest.approx(-1.0, abs=1e-9)
    assert box.upper[1] == pytest.approx(np.cos(np.pi / 6), abs=1e-9)
    assert product_box(parameter_box({"p1": (0, 1)}), box).names == ("p1", "c2", "c23")
