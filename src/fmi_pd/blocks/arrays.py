"""Arithmetic on signal rows: one ``(N,)`` array per signal, one value per point of a batch.

Each point's result must not depend on the batch it runs in (a point gives the same numbers
alone or among 255 others), so products of matrices with signals are written here as sums in
a fixed order over the rows, never through BLAS, whose blocking may change with ``N``.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

__all__ = ["matmul", "solve", "rows"]


def rows(values: Sequence, n: int | None = None) -> np.ndarray:
    """`values` (arrays of shape ``(N,)`` or numbers) as one ``(len(values), N)`` array."""
    if n is None:
        n = max((np.size(v) for v in values), default=1)
    out = np.empty((len(values), n))
    for row, value in zip(out, values):
        row[...] = value
    return out


def matmul(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``A @ x`` for a constant ``(p, m)`` matrix and signal rows ``x`` of shape ``(m, N)``,
    summed over ``j = 0 .. m-1`` in that order for every point.

    >>> matmul(np.array([[1.0, 2.0], [0.0, 1.0]]), np.array([[1.0, 0.0], [1.0, 2.0]]))
    array([[3., 4.],
           [1., 2.]])
    """
    A = np.asarray(A, dtype=float)
    out = A[:, 0:1] * x[0]
    for j in range(1, A.shape[1]):
        out = out + A[:, j:j + 1] * x[j]
    return out


def solve(J: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``J_i^{-1} v_i`` for every point ``i``: `J` of shape ``(m, m, N)``, `v` of ``(m, N)``;
    each point's system is solved on its own (LAPACK per matrix), whatever the batch."""
    return np.linalg.solve(np.moveaxis(J, 2, 0), v.T[..., None])[..., 0].T
