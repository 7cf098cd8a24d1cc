"""Parameter boxes and their vertices (paper, Lemmas 2, 3 and 4).

A *box* is the hyper-rectangle ``[p^-, p^+]`` of Lemma 2 over which the uncertain parameters
``p`` of eq. 1 range. The vertex lemmas reduce the extremum of ``lambda_min(H + H^T)`` over the
box to its corners:

* Lemma 2 (eq. 29): ``H`` is a ratio of multi-affine functions of ``p``; the extremum is at
  one of the ``2^mu`` vertices (:func:`vertices`).
* Lemma 3 (eq. 30): ``H`` is quadratic in ``p``; replacing ``p_i^2`` by ``p_i p_{mu+i}`` gives
  a multi-affine ``H_a`` over a box of ``2 mu`` parameters whose ``2^(2 mu)`` vertices give a
  lower estimate (:func:`quadratic_substitution`).
* Lemma 4 (eq. 31): ``H`` is multi-affine in bounded functions ``g_i(pi)`` (e.g.
  ``cos(beta_2)`` of a robot); the box of their ranges gives a lower estimate
  (:func:`function_box`).

Example
-------
>>> box = parameter_box({"p1": (0.0, 1.0), "p2": (0.0, 0.1)})
>>> box.vertices().tolist()
[[0.0, 0.0], [0.0, 0.1], [1.0, 0.0], [1.0, 0.1]]
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from fmi_pd.errors import InputError

__all__ = [
    "ParameterBox",
    "parameter_box",
    "empty_box",
    "product_box",
    "quadratic_substitution",
    "function_box",
    "MAX_VERTEX_PARAMETERS",
]

#: Largest number of box parameters whose vertices are enumerated (2^20 ~ 1e6 vertices).
MAX_VERTEX_PARAMETERS = 20


@dataclass(frozen=True, eq=False)
class ParameterBox:
    """A hyper-rectangle ``[lower, upper]`` of named parameters (Lemma 2).

    Use :func:`parameter_box` to build one. A field with ``lower == upper`` is a fixed value;
    a box with no fields (``mu == 0``) has the single empty vertex.

    Attributes
    ----------
    names : tuple of str
        Field names, in the order of the parameter vector ``p``.
    lower, upper : ndarray, shape (mu,)
        Bounds ``p^-`` and ``p^+``.
    """

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        names = tuple(str(n) for n in self.names)
        lower = np.asarray(self.lower, dtype=float).reshape(-1)
        upper = np.asarray(self.upper, dtype=float).reshape(-1)
        if not (len(names) == lower.size == upper.size):
            raise InputError(
                f"box: {len(names)} names but {lower.size} min and {upper.size} max values"
            )
        if len(set(names)) != len(names):
            raise InputError(f"box: duplicate field names in {list(names)}")
        for name, lo, hi in zip(names, lower, upper):
            if not (np.isfinite(lo) and np.isfinite(hi)):
                raise InputError(f"box field '{name}': min {lo} and max {hi} must be finite")
            if lo > hi:
                raise InputError(f"box field '{name}': min {lo:g} > max {hi:g}")
        lower.setflags(write=False)
        upper.setflags(write=False)
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)

    @property
    def mu(self) -> int:
        """Number of parameters ``mu``."""
        return len(self.names)

    @property
    def center(self) -> np.ndarray:
        """Midpoint of the box (a natural nominal value ``p_hat``)."""
        return 0.5 * (self.lower + self.upper)

    @property
    def free(self) -> np.ndarray:
        """Boolean mask of the fields with ``lower < upper``."""
        return self.upper > self.lower

    def vertices(self) -> np.ndarray:
        """The ``2^mu`` vertices ``V_p`` of Lemma 2, shape ``(2^mu, mu)``.

        Fixed fields (``lower == upper``) are not duplicated, so a box with ``k`` free fields
        has ``2^k`` distinct vertices. The first field varies slowest.
        """
        free = int(self.free.sum())
        if free > MAX_VERTEX_PARAMETERS:
            raise InputError(
                f"box: {free} free fields give 2^{free} vertices "
                f"(at most {MAX_VERTEX_PARAMETERS} are enumerated)"
            )
        if self.mu == 0:
            return np.zeros((1, 0))
        choices = [(lo, hi) if hi > lo else (lo,) for lo, hi in zip(self.lower, self.upper)]
        return np.array(list(itertools.product(*choices)), dtype=float)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` points drawn uniformly in the box, shape ``(n, mu)``."""
        return self.lower + (self.upper - self.lower) * rng.random((n, self.mu))

    def contains(self, p: np.ndarray, atol: float = 0.0) -> bool:
        """Whether the point ``p`` (shape ``(mu,)``) lies in the box."""
        p = np.asarray(p, dtype=float)
        return bool(np.all(p >= self.lower - atol) and np.all(p <= self.upper + atol))

    def as_dict(self, p: np.ndarray) -> dict[str, float]:
        """Name the entries of a parameter vector ``p``."""
        return {n: float(v) for n, v in zip(self.names, np.asarray(p, dtype=float))}

    def __repr__(self) -> str:
        fields = ", ".join(
            f"{n}=[{lo:g}, {hi:g}]" for n, lo, hi in zip(self.names, self.lower, self.upper)
        )
        return f"ParameterBox({fields})"


def parameter_box(ranges: Mapping[str, tuple[float, float]] | None = None) -> ParameterBox:
    """Build a :class:`ParameterBox` from ``{name: (min, max)}``.

    Parameters
    ----------
    ranges : mapping of str to (float, float), optional
        The range of each uncertain parameter, in the order of ``p``. A single number is a
        fixed value. ``None`` or ``{}`` gives the empty box.

    Raises
    ------
    InputError
        ``min > max`` for a field, named in the one-line message.

    Examples
    --------
    >>> parameter_box({"K": (0.5, 3.5)}).mu
    1
    >>> parameter_box({"K": (3.5, 0.5)})
    Traceback (most recent call last):
    ...
    fmi_pd.errors.InputError: box field 'K': min 3.5 > max 0.5
    """
    ranges = dict(ranges or {})
    names, lower, upper = [], [], []
    for name, rng in ranges.items():
        lo, hi = (rng, rng) if np.isscalar(rng) else tuple(rng)
        names.append(name)
        lower.append(lo)
        upper.append(hi)
    return ParameterBox(tuple(names), np.array(lower, float), np.array(upper, float))


def empty_box() -> ParameterBox:
    """The box of no parameters (``mu = 0``, one empty vertex)."""
    return parameter_box({})


def product_box(*boxes: ParameterBox) -> ParameterBox:
    """The Cartesian product of boxes, fields concatenated in order."""
    return ParameterBox(
        tuple(n for b in boxes for n in b.names),
        np.concatenate([b.lower for b in boxes]) if boxes else np.zeros(0),
        np.concatenate([b.upper for b in boxes]) if boxes else np.zeros(0),
    )


def quadratic_substitution(box: ParameterBox) -> ParameterBox:
    """The ``2 mu`` box of Lemma 3 (eq. 30).

    Lemma 3 replaces each square ``p_i^2`` in ``H(p)`` by the product ``p_i p_{mu+i}``, where
    ``p_{mu+i}`` ranges over the same interval as ``p_i``. The resulting ``H_a(p_a)`` is
    multi-affine in ``p_a = [p, p']``, and its minimum of ``lambda_min(H_a + H_a^T)`` over the
    ``2^(2 mu)`` vertices of this box is a *lower estimate* of the minimum over the original
    box. The copies are named ``name + "'"``.

    Examples
    --------
    >>> quadratic_substitution(parameter_box({"p": (1.0, 2.0)})).vertices().tolist()
    [[1.0, 1.0], [1.0, 2.0], [2.0, 1.0], [2.0, 2.0]]
    """
    copies = ParameterBox(tuple(n + "'" for n in box.names), box.lower, box.upper)
    return product_box(box, copies)


def function_box(
    functions: Mapping[str, Callable[[np.ndarray], np.ndarray]],
    domain: ParameterBox,
    n_grid: int = 33,
    refine: bool = True,
) -> ParameterBox:
    """The box of the ranges of bounded functions ``g_i(pi)`` over a domain (Lemma 4, eq. 31).

    Each ``g_i`` is minimised and maximised over the compact box ``domain`` of ``pi``: on a
    grid of ``n_grid`` points per free field (capped at about 2e5 points), then refined from
    the best grid point by bounded local optimisation (L-BFGS-B). The result is the box
    ``[min g_1, max g_1] x ... x [min g_mu, max g_mu]`` of Lemma 4.

    Parameters
    ----------
    functions : mapping of str to callable
        ``g(pi)`` with ``pi`` of shape ``(N, v)`` returning shape ``(N,)`` (vectorised).
    domain : ParameterBox
        The compact set ``Pi`` (a box of ``v`` fields).
    n_grid : int
        Grid points per free field before refinement.
    refine : bool
        Refine the grid extrema by local optimisation.

    Examples
    --------
    >>> beta = parameter_box({"beta2": (-11 * np.pi / 12, -np.pi / 12)})
    >>> box = function_box({"cos_beta2": lambda b: np.cos(b[:, 0])}, beta)
    >>> np.round(box.lower, 4).tolist(), np.round(box.upper, 4).tolist()
    ([-0.9659], [0.9659])
    """
    free = np.flatnonzero(domain.free)
    per_axis = max(2, min(int(n_grid), int(round(2e5 ** (1.0 / max(len(free), 1))))))
    axes = [
        np.linspace(lo, hi, per_axis) if hi > lo else np.array([lo])
        for lo, hi in zip(domain.lower, domain.upper)
    ]
    grid = np.stack([g.reshape(-1) for g in np.meshgrid(*axes, indexing="ij")], axis=-1)
    names, lower, upper = [], [], []
    for name, fun in functions.items():
        values = np.asarray(fun(grid), dtype=float).reshape(-1)
        lo, hi = float(values.min()), float(values.max())
        if refine and len(free):
            lo = min(lo, _local_extremum(fun, grid[values.argmin()], domain, free, +1.0))
            hi = max(hi, _local_extremum(fun, grid[values.argmax()], domain, free, -1.0))
        names.append(name)
        lower.append(lo)
        upper.append(hi)
    return ParameterBox(tuple(names), np.array(lower), np.array(upper))


def _local_extremum(
    fun: Callable[[np.ndarray], np.ndarray],
    start: np.ndarray,
    domain: ParameterBox,
    free: Sequence[int],
    sign: float,
) -> float:
    """``sign * min(sign * fun)`` from ``start`` over the free fields of ``domain``."""

    def objective(z: np.ndarray) -> float:
        point = start.copy()
        point[free] = z
        return sign * float(np.asarray(fun(point[None, :])).reshape(-1)[0])

    from scipy import optimize  # here: importing it takes a second

    bounds = list(zip(domain.lower[free], domain.upper[free]))
    res = optimize.minimize(objective, start[free], method="L-BFGS-B", bounds=bounds)
    return sign * float(res.fun)
