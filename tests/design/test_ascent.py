"""The batched projected BFGS of the eq. 51 refinement, against scipy's L-BFGS-B run on each
problem alone."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import optimize

from fmi_pd.design.ascent import maximize_batched

RNG = np.random.default_rng(7)
K, D = 12, 4
CENTRES = RNG.uniform(-2.0, 2.0, (K, D))
CURVATURES = RNG.uniform(0.5, 5.0, (K, D))
LOWER, UPPER = np.array([-np.inf, -1.0, -1.0, 0.0]), np.array([np.inf, 1.0, 1.0, 1.5])


def smooth(x: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """A concave function per problem (a scaled quadratic bowl plus a coupling term), its
    maximiser inside or outside the box."""
    c, w = CENTRES[rows], CURVATURES[rows]
    return -np.sum(w * (x - c) ** 2, axis=1) - 0.3 * (x[:, 0] - x[:, 1]) ** 2 + np.sin(x[:, 2])


def alone(k: int) -> np.ndarray:
    res = optimize.minimize(lambda z: -smooth(z[None], np.array([k]))[0], np.zeros(D),
                            method="L-BFGS-B", bounds=list(zip(LOWER, UPPER)),
                            options={"ftol": 1e-14, "gtol": 1e-10})
    return res.x


def test_each_problem_reaches_its_own_maximiser_in_the_box():
    x, f = maximize_batched(smooth, np.zeros((K, D)), LOWER, UPPER)
    expected = np.array([alone(k) for k in range(K)])
    np.testing.assert_allclose(x, expected, atol=1e-4)
    np.testing.assert_allclose(f, smooth(x, np.arange(K)))
    assert np.any(np.isclose(x, UPPER) | np.isclose(x, LOWER))  # some bounds are active


def test_a_problem_has_the_same_result_alone_as_in_a_batch():
    together, _ = maximize_batched(smooth, np.zeros((K, D)), LOWER, UPPER)
    for k in (0, 5, 11):
        one = maximize_batched(lambda x, rows: smooth(x, rows + k), np.zeros((1, D)),
                               LOWER, UPPER)[0]
        np.testing.assert_allclose(one[0], together[k], rtol=0, atol=1e-12)


def test_the_functions_of_all_unfinished_problems_are_asked_together():
    calls = []

    def counted(x, rows):
        calls.append(len(rows))
        return smooth(x, rows)

    maximize_batched(counted, np.zeros((K, D)), LOWER, UPPER)
    assert calls[0] == K * (D + 1)  # the first gradients: every problem in one call
    assert len(calls) < 0.5 * sum(calls) / (D + 1)  # far fewer calls than problem-steps


@pytest.mark.parametrize("start", [np.zeros(D), np.array([5.0, 3.0, -4.0, 9.0])])
def test_starts_outside_the_box_are_clipped_and_the_result_stays_inside(start):
    x, _ = maximize_batched(smooth, np.repeat(start[None], K, axis=0), LOWER, UPPER)
    assert np.all(x >= LOWER) and np.all(x <= UPPER)
