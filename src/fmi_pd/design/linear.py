"""Linear-analysis helpers for the examples of Appendix A.

* :func:`spectral_abscissa`, :func:`closed_loop_eigenvalues`, :func:`linearize`,
  :func:`companion`: eigenvalues of closed-loop matrices and Jacobian linearisation;
* :func:`stability_intervals`: where a one-parameter family of matrices is stable (the
  boundaries are zeros of the spectral abscissa, located by Brent's method), and
  :func:`thresholds`, its boundaries as named :class:`Threshold` values;
* the matrices of Examples A1 (eqs. A4/A5), A2 (eq. A8 linearised at ``r = 0``) and A3
  (eq. A16), with the paper's values as defaults and every other value of the plant and
  controller as a keyword, and :func:`a3_boundary`, the stability boundary ``R(a)`` of
  Example A3.

Example
-------
>>> [round(x, 6) for x in stability_intervals(example_a1_matrix, 0.5, 3.5)[0][:2]]
[0.5, 1.0]
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from fmi_pd.design.majorant import check_a
from fmi_pd.errors import InputError

__all__ = [
    "closed_loop_eigenvalues",
    "spectral_abscissa",
    "companion",
    "linearize",
    "stability_intervals",
    "Threshold",
    "thresholds",
    "example_a1_matrix",
    "example_a2_vector_field",
    "example_a2_matrix",
    "example_a3_matrix",
    "a3_boundary",
]


def closed_loop_eigenvalues(A: np.ndarray) -> np.ndarray:
    """Eigenvalues of ``A``, sorted by decreasing real part."""
    lam = np.linalg.eigvals(np.asarray(A, dtype=float))
    return lam[np.argsort(-lam.real, kind="stable")]


def spectral_abscissa(A: np.ndarray) -> float:
    """``max Re(lambda(A))``: the system ``dx/dt = A x`` is asymptotically stable iff ``< 0``."""
    return float(np.max(np.linalg.eigvals(np.asarray(A, dtype=float)).real))


def companion(coefficients: Sequence[float]) -> np.ndarray:
    """Companion matrix of ``s^n + c_1 s^(n-1) + ... + c_n`` (``coefficients = [c_1..c_n]``).

    Examples
    --------
    >>> companion([3.0, 2.0]).tolist()        # s^2 + 3 s + 2
    [[0.0, 1.0], [-2.0, -3.0]]
    """
    c = np.asarray(coefficients, dtype=float)
    n = c.size
    A = np.zeros((n, n))
    A[:-1, 1:] = np.eye(n - 1)
    A[-1] = -c[::-1]
    return A


def linearize(
    fun: Callable[[np.ndarray], np.ndarray], x0: Sequence[float], eps: float = 1e-6
) -> np.ndarray:
    """Jacobian ``d fun / dx`` at ``x0`` by central differences."""
    x0 = np.asarray(x0, dtype=float)
    cols = []
    for i in range(x0.size):
        dx = np.zeros_like(x0)
        dx[i] = eps * max(1.0, abs(x0[i]))
        cols.append((np.asarray(fun(x0 + dx)) - np.asarray(fun(x0 - dx))) / (2 * dx[i]))
    return np.stack(cols, axis=1)


def stability_intervals(
    matrix_of: Callable[[float], np.ndarray], lo: float, hi: float, n: int = 400
) -> list[tuple[float, float, bool]]:
    """Split ``[lo, hi]`` into intervals where ``matrix_of(k)`` is stable or not.

    The spectral abscissa is sampled on ``n`` points and each sign change refined by
    ``brentq``. Returns ``[(k_start, k_end, stable), ...]``.
    """
    from scipy import optimize  # here: importing it takes a second

    if not hi > lo:
        raise InputError(f"hi: must be > lo = {lo}, got {hi}")
    grid = np.linspace(lo, hi, int(n))
    sa = np.array([spectral_abscissa(matrix_of(k)) for k in grid])
    cuts = [float(lo)]
    for i in np.flatnonzero(np.sign(sa[:-1]) != np.sign(sa[1:])):
        if sa[i] == 0.0:
            cuts.append(float(grid[i]))
        elif sa[i + 1] != 0.0:
            cuts.append(optimize.brentq(lambda k: spectral_abscissa(matrix_of(k)),
                                        grid[i], grid[i + 1], xtol=1e-13))
    cuts.append(float(hi))
    return [
        (c0, c1, spectral_abscissa(matrix_of(0.5 * (c0 + c1))) < 0)
        for c0, c1 in zip(cuts[:-1], cuts[1:]) if c1 > c0
    ]


@dataclass(frozen=True)
class Threshold:
    """A stability boundary of a one-parameter family of matrices (:func:`thresholds`).

    Attributes
    ----------
    name : str
        ``"K*"`` where the family turns stable above it, ``"K_pocket"`` where a stable
        interval below it ends (for the symbol ``K``; numbered when there are several).
    value : float
    stable : str
        The stability condition next to the boundary, e.g. ``"K > K*"``.
    """

    name: str
    value: float
    stable: str


def thresholds(matrix_of: Callable[[float], np.ndarray], symbol: str, lo: float, hi: float,
               n: int = 400) -> list[Threshold]:
    """The boundaries of :func:`stability_intervals` on ``[lo, hi]``, named after `symbol`.

    Examples
    --------
    >>> [(t.name, round(t.value, 9), t.stable) for t in thresholds(example_a1_matrix, "K", 0, 4)]
    [('K*', 1.0, 'K > K*')]
    """
    intervals = stability_intervals(matrix_of, lo, hi, n)
    cuts = [(left[1], right[2]) for left, right in zip(intervals, intervals[1:])
            if left[2] != right[2]]
    rising = [c for c, stable_above in cuts if stable_above]
    falling = [c for c, stable_above in cuts if not stable_above]
    out = []
    for values, suffix, relation in ((falling, "_pocket", "<"), (rising, "*", ">")):
        for k, value in enumerate(values):
            name = f"{symbol}{suffix}{k + 1 if len(values) > 1 else ''}"
            out.append(Threshold(name, float(value), f"{symbol} {relation} {name}"))
    return sorted(out, key=lambda t: t.value)


def example_a1_matrix(
    K: float, K_hat: float = 2.0, Kp: float = 2.0, Kd: float = 2.0, Ki: float = 2.0,
    M: float = 1.0,
) -> np.ndarray:
    """Error dynamics of Example A1 (eq. A4): ``M e''' + (Kd + K - K_hat) e'' + Kp e' + Ki e``.

    The AGV ``M y'' + K y' = u + d`` under the law A3 (``M = 1`` in the paper). With the
    paper's ``K_hat = Kp = Kd = Ki = 2`` this is eq. A5, ``e''' + K e'' + 2 e' + 2 e``.
    """
    return companion([(Kd + K - K_hat) / M, Kp / M, Ki / M])


def example_a2_vector_field(
    M: float, r: float = 0.0, *, M_hat: float = 1.0, Kp: float = 1.0, Kd: float = 1.0,
    g0: float = 5.0, K: float = 1.0,
) -> Callable[[np.ndarray], np.ndarray]:
    """Unforced error dynamics of Example A2 (eq. A8) for a constant reference ``r``.

    The AGV ``M y'' + K y' + M g0 sin(y) = u`` under the law A7,
    ``u = M_hat g0 sin(y) + Kp e + Kd e'``: ``M e'' + (K + Kd) e' + Kp e =
    (M - M_hat) g0 sin(r - e)`` (``d = 0``, ``dr = ddr = 0``), as ``x = [e, de] -> dx/dt``.
    With the paper's values (``M_hat = Kp = Kd = K = 1``, ``g0 = 5``) this is eq. A8.
    """

    def field(x: np.ndarray) -> np.ndarray:
        e, de = x
        return np.array([de, ((M - M_hat) * g0 * np.sin(r - e) - (K + Kd) * de - Kp * e) / M])

    return field


def example_a2_matrix(M: float, **values: float) -> np.ndarray:
    """Eq. A8 linearised at ``r = 0``, ``e = de = 0`` (numerical Jacobian); `values` as for
    :func:`example_a2_vector_field`."""
    return linearize(example_a2_vector_field(M, **values), [0.0, 0.0])


def example_a3_matrix(a: float, R: float, *, L: float = 0.1, H: float = 1.0, K: float = 1.0,
                      g: float | None = None) -> np.ndarray:
    """The matrix ``A`` of eq. A16 (DC-motor actuator, ``x = [e, de, u]``).

    The AGV ``y'' + K y' = u + d`` driven by ``u' = -(R/L) u - (H^2/L) y' + (H g/L) v``
    (eq. A10) under the law A13 with ``Kp = 2 a^2``, ``Kd = 2 a``; the amplifier gain is
    ``g = R`` unless given (eq. A11), and the paper's ``L = 0.1``, ``H = 1``, ``K = 1`` give
    eq. A16.
    """
    a = check_a(a)
    g = R if g is None else g
    return np.array([
        [0.0, 1.0, 0.0],
        [0.0, -K, -1.0],
        [H * g / L * 2.0 * a * a, (H * H + H * g * (2.0 * a - 1.0)) / L, -R / L],
    ])


def a3_boundary(a: float, R_max: float | None = None) -> tuple[float, list[tuple]]:
    """Stability boundary ``R(a)`` of Example A3: the ``R`` above which eq. A16 is stable.

    Returns ``(R_boundary, intervals)`` with the :func:`stability_intervals` of
    ``R`` in ``(0, R_max]`` (``R_max = 0.2 a + 1`` by default).
    """
    a = check_a(a)
    R_max = 0.2 * a + 1.0 if R_max is None else float(R_max)
    intervals = stability_intervals(lambda R: example_a3_matrix(a, R), 1e-9, R_max, n=800)
    if not intervals[-1][2]:
        raise InputError(f"R_max: eq. A16 is still unstable at R = {R_max:g} for a = {a:g}")
    return intervals[-1][0], intervals
