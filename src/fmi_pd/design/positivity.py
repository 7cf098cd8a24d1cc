"""The positivity condition ``lambda_min(F G + G^T F^T) >= 2`` (eq. 2).

:func:`check_positivity` evaluates ``lambda_min(F G + G^T F^T)`` over the vertices of the
parameter box (Lemmas 2-4) times samples of a state region, refines the worst sample by local
optimisation (scipy.optimize, L-BFGS-B, within the bounds of the region and box) and returns a
:class:`PositivityResult`:

* ``lambda_min``: the smallest ``lambda_min(F G + G^T F^T)`` found (the raw eigenvalue);
* ``margin = lambda_min - 2``: eq. 2 holds iff ``margin >= 0``;
* ``worst_point``: where the smallest eigenvalue was found;
* ``refinements``: the worst scan points that were refined, and how far the refinement moved
  the eigenvalue (:class:`Refinement`);
* ``guarantee``: ``"vertex"`` when the caller declares the structure of Lemmas 2-4
  (``structure="vertex"``: ``F G`` is a ratio of multi-affine functions of the box variables,
  possibly after the substitutions of Lemma 3 or 4) and ``F G`` depends on nothing else, so the
  vertices are exhaustive; ``"sampled"`` otherwise (a black-box FMU, state-dependent ``F`` or
  ``G``), with the number of points.

Example
-------
>>> import numpy as np
>>> from fmi_pd.design.boxes import parameter_box
>>> from fmi_pd.design.plant import plant_from_callables
>>> plant = plant_from_callables(lambda t, y, dy, p: np.array([[1.0 / p[0]]]),
...     lambda t, y, dy, d, p: np.zeros(1), m=1, r=1,
...     box=parameter_box({"M": (0.5, 1.5)}))
>>> res = check_positivity(plant, np.array([[1.5]]), structure="vertex")
>>> res.guarantee, round(res.lambda_min, 6), res.satisfied
('vertex', 2.0, True)
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal, Union

import numpy as np
import scipy

from fmi_pd.design.boxes import ParameterBox, parameter_box
from fmi_pd.design.plant import Plant
from fmi_pd.errors import InputError

__all__ = [
    "StateRegion",
    "state_region",
    "OperatingPoint",
    "Refinement",
    "PositivityResult",
    "PositivityError",
    "check_positivity",
    "GainLike",
    "gain_many",
    "POSITIVITY_RTOL",
]

#: Relative tolerance of the test ``lambda_min >= 2`` (rounding of ``g_min = 2 / lambda0``).
POSITIVITY_RTOL = 1e-9

#: Whether L-BFGS-B takes ``workers`` (scipy >= 1.16): a map-like that evaluates the points
#: of a finite-difference gradient, here all of them in one batch.
_GRADIENT_WORKERS = tuple(int(v) for v in scipy.__version__.split(".")[:2]) >= (1, 16)

#: A gain: a constant ``(r, m)`` array or a callable ``G(t, y, dy) -> (r, m)``; a callable
#: with a ``many(t, y, dy) -> (N, r, m)`` method is evaluated in batches.
GainLike = Union[np.ndarray, Callable[[float, np.ndarray, np.ndarray], np.ndarray]]

Structure = Literal["vertex", "sampled"]


class PositivityError(InputError):
    """A gain ``G`` fails the positivity condition (eq. 2); the message gives the margin."""


@dataclass(frozen=True, eq=False)
class StateRegion:
    """Where the points of the positivity check range (use :func:`state_region`).

    A point is ``t``, the ``2 m`` coordinates the plant takes as ``(y, dy)`` (the outputs of
    eq. 1; a plant may define its points otherwise, e.g. an FMU probed at its states), and
    optionally further named variables (:attr:`variables`) that the plant receives after the
    box parameters, in ``p`` (e.g. parameters of an FMU that the region samples instead of
    the vertex enumeration of Lemma 2).

    Attributes
    ----------
    box : ParameterBox
        Fields ``t``, the ``2 m`` coordinates, then the variables; a field with
        ``min == max`` is held fixed.
    m : int
        Number of outputs.
    """

    box: ParameterBox
    m: int

    def __post_init__(self) -> None:
        if self.box.mu < 1 + 2 * self.m or self.box.names[0] != "t":
            raise InputError(f"region: fields {list(self.box.names)} are not t and 2 m = "
                             f"{2 * self.m} coordinates")

    @property
    def coordinates(self) -> tuple[str, ...]:
        """The names of the ``2 m`` coordinates (``y1..ym, dy1..dym`` by default)."""
        return self.box.names[1 : 1 + 2 * self.m]

    @property
    def variables(self) -> tuple[str, ...]:
        """The further named variables, passed to the plant after the box parameters."""
        return self.box.names[1 + 2 * self.m :]

    def split(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Split points ``s (N, 1 + 2m + k)`` into ``t (N,)``, ``y (N, m)``, ``dy (N, m)``."""
        m = self.m
        return s[:, 0], s[:, 1 : 1 + m], s[:, 1 + m : 1 + 2 * m]

    def with_variables(self, p: np.ndarray, s: np.ndarray) -> np.ndarray:
        """The plant's ``p`` at points ``s``: the box parameters, then the variables."""
        if not self.variables:
            return p
        return np.concatenate([p, s[:, 1 + 2 * self.m :]], axis=1)


def state_region(
    m: int,
    t: tuple[float, float] | float = 0.0,
    y: Sequence[tuple[float, float]] | tuple[float, float] | None = None,
    dy: Sequence[tuple[float, float]] | tuple[float, float] | None = None,
    variables: Mapping[str, tuple[float, float] | float] | None = None,
    coordinates: Sequence[str] | None = None,
) -> StateRegion:
    """A :class:`StateRegion` of time and state ranges.

    Parameters
    ----------
    m : int
        Number of outputs.
    t : float or (float, float)
        Time, or the interval ``[0, t_f]`` of eq. 1.
    y, dy : sequence of (min, max), or one (min, max) for every component, optional
        Ranges of ``y`` and ``dy``; ``None`` holds them at 0.
    variables : mapping of str to (min, max) or float, optional
        Further variables of the point, given to the plant after the box parameters.
    coordinates : sequence of str, optional
        Names of the ``2 m`` coordinates (default ``y1..ym, dy1..dym``), for reports.

    Examples
    --------
    >>> region = state_region(3, y=[(-np.pi, np.pi), (-2.88, -0.26), (-2.88, -0.26)])
    >>> region.box.names[:3]
    ('t', 'y1', 'y2')
    """

    def ranges(spec) -> list[tuple[float, float]]:
        if spec is None:
            spec = [(0.0, 0.0)] * m
        elif np.ndim(spec) == 1:
            spec = [tuple(spec)] * m
        return [tuple(rng) for rng in spec]

    y_ranges, dy_ranges = ranges(y), ranges(dy)
    for spec, prefix in ((y_ranges, "y"), (dy_ranges, "dy")):
        if len(spec) != m:
            raise InputError(f"{prefix}: {len(spec)} ranges given for m = {m} outputs")
    names = list(coordinates) if coordinates is not None else (
        [f"y{i + 1}" for i in range(m)] + [f"dy{i + 1}" for i in range(m)])
    if len(names) != 2 * m:
        raise InputError(f"coordinates: {len(names)} names for 2 m = {2 * m} coordinates")
    t_range = (float(t), float(t)) if np.isscalar(t) else tuple(t)
    fields = {"t": t_range, **dict(zip(names, y_ranges + dy_ranges)), **dict(variables or {})}
    if len(fields) != 1 + 2 * m + len(variables or {}):
        raise InputError(f"region: a variable repeats a coordinate: {sorted(variables or {})}")
    return StateRegion(parameter_box(fields), int(m))


@dataclass(frozen=True)
class OperatingPoint:
    """A point ``(t, y, dy, p)`` where a condition was evaluated (``variables``: the
    region's further variables there, see :class:`StateRegion`)."""

    t: float
    y: np.ndarray
    dy: np.ndarray
    p: dict[str, float]
    variables: dict[str, float] = field(default_factory=dict)
    coordinates: tuple[str, ...] = ()  # names of (y, dy) when they are not the outputs

    def as_dict(self) -> dict[str, object]:
        """JSON-ready dictionary."""
        out = {"t": self.t, "y": self.y.tolist(), "dy": self.dy.tolist(), "p": dict(self.p)}
        if self.variables:
            out["variables"] = dict(self.variables)
        return out

    def __str__(self) -> str:
        fmt = lambda v: "[" + ", ".join(f"{x:.6g}" for x in v) + "]"  # noqa: E731
        p = ", ".join(f"{k}={v:.6g}" for k, v in {**self.p, **self.variables}.items())
        if self.coordinates:
            at = ", ".join(f"{k}={v:.6g}" for k, v in zip(self.coordinates,
                                                          [*self.y, *self.dy]))
            return f"t={self.t:.6g}, {at}, p={{{p}}}"
        return f"t={self.t:.6g}, y={fmt(self.y)}, dy={fmt(self.dy)}, p={{{p}}}"


@dataclass(frozen=True)
class Refinement:
    """A worst point of the scan refined by bounded local optimisation (L-BFGS-B).

    Attributes
    ----------
    kind : {"min", "max"}
        Whether ``lambda_min`` was minimised or ``lambda_max`` maximised.
    start, end : OperatingPoint
        The scan point and where the optimiser ended (within the region's and box's bounds).
    value_start, value_end : float
        The eigenvalue at both: ``value_end - value_start`` is how far the refinement moved
        the margin of eq. 2.
    evaluations : int
        Function evaluations of the optimiser.
    """

    kind: str
    start: OperatingPoint
    end: OperatingPoint
    value_start: float
    value_end: float
    evaluations: int


@dataclass(frozen=True)
class PositivityResult:
    """The outcome of :func:`check_positivity` (eq. 2).

    Attributes
    ----------
    lambda_min : float
        Smallest ``lambda_min(F G + G^T F^T)`` found.
    margin : float
        ``lambda_min - 2``; the condition holds iff ``margin >= 0`` (up to
        :data:`POSITIVITY_RTOL`).
    satisfied : bool
        Whether eq. 2 holds at every point evaluated.
    worst_point : OperatingPoint
        Where ``lambda_min`` was found.
    guarantee : {"vertex", "sampled"}
        ``"vertex"``: exhaustive by Lemmas 2-4 (structure declared, no state dependence);
        ``"sampled"``: a sampled estimate of the minimum.
    n_points : int
        Number of points in the scan (local optimisation adds ``n_refine_evaluations``).
    n_refine_evaluations : int
        Function evaluations spent by the local refinement (0 when not refined).
    refinements : tuple of Refinement
        The worst scan points that were refined, each with the eigenvalue before and after.
    """

    lambda_min: float
    margin: float
    satisfied: bool
    worst_point: OperatingPoint
    guarantee: Structure
    n_points: int
    n_refine_evaluations: int = 0
    refinements: tuple[Refinement, ...] = ()

    def require(self) -> PositivityResult:
        """Return ``self``, or raise :class:`PositivityError` if eq. 2 fails."""
        if not self.satisfied:
            raise PositivityError(
                "G: positivity condition (eq. 2) fails: min lambda_min(F G + G^T F^T) = "
                f"{self.lambda_min:.6g} < 2 (margin {self.margin:.6g}) at {self.worst_point} "
                f"({self.guarantee}, {self.n_points} points)"
            )
        return self


def gain_many(G: GainLike, t: np.ndarray, y: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """Evaluate a gain at ``N`` points, shape ``(N, r, m)``."""
    n = len(t)
    if callable(G):
        many = getattr(G, "many", None)
        if many is not None:
            return np.asarray(many(t, y, dy), dtype=float)
        return np.stack([np.asarray(G(t[i], y[i], dy[i]), dtype=float) for i in range(n)])
    G = np.asarray(G, dtype=float)
    return np.broadcast_to(G, (n, *G.shape))


@dataclass
class _Scan:
    """Points of a scan and the extreme eigenvalues of ``S = F G + G^T F^T`` there."""

    s: np.ndarray  # (N, 1 + 2m + k) region points [t, y, dy, variables]
    p: np.ndarray  # (N, mu)
    lam_min: np.ndarray
    lam_max: np.ndarray
    n_refine_evaluations: int = field(default=0)
    refinements: list[Refinement] = field(default_factory=list)


class _Evaluator:
    """Evaluates ``eig(F G + G^T F^T)`` for one plant, gain, region and structure."""

    def __init__(
        self, plant: Plant, G: GainLike, region: StateRegion | None, structure: str
    ) -> None:
        if structure not in ("vertex", "sampled"):
            raise InputError(f"structure: must be 'vertex' or 'sampled', got {structure!r}")
        self.plant, self.G, self.structure = plant, G, structure
        self.region = region if region is not None else state_region(plant.m)
        if self.region.m != plant.m:
            raise InputError(
                f"region: has {self.region.m} outputs but the plant has m = {plant.m}"
            )
        accepted = tuple(getattr(plant, "variables", ()))
        if self.region.variables != accepted:
            raise InputError(
                f"region: variables {list(self.region.variables)}, but the plant "
                f"{plant.name!r} takes {list(accepted) or 'none'} after its box parameters"
            )
        self.sfree = np.flatnonzero(self.region.box.free)
        self.pfree = (
            np.flatnonzero(plant.box.free) if structure == "sampled" else np.zeros(0, int)
        )

    @property
    def guarantee(self) -> Structure:
        return "vertex" if self.structure == "vertex" and self.sfree.size == 0 else "sampled"

    def eigs(self, s: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Eigenvalues (ascending) of ``F G + G^T F^T`` at ``N`` points, shape ``(N, m)``."""
        t, y, dy = self.region.split(s)
        F = self.plant.F_many(t, y, dy, self.region.with_variables(p, s))
        G = gain_many(self.G, t, y, dy)
        if G.shape[1:] != (self.plant.r, self.plant.m):
            raise InputError(
                f"G: shape {G.shape[1:]} but the plant needs (r, m) = "
                f"({self.plant.r}, {self.plant.m})"
            )
        H = F @ G
        return np.linalg.eigvalsh(H + np.swapaxes(H, 1, 2))

    def scan(self, n_samples: int, seed: int) -> _Scan:
        """Vertices x state samples (``"vertex"``), plus joint random samples (``"sampled"``)."""
        rng = np.random.default_rng(seed)
        sbox, pbox = self.region.box, self.plant.box
        pv = pbox.vertices()
        states = [sbox.vertices() if self.sfree.size <= 10 else sbox.center[None, :]]
        if self.sfree.size:
            states.append(sbox.sample(int(n_samples), rng))
        if self.structure == "vertex":
            sv = np.concatenate(states)
        else:
            sv = states[0]
        s = np.repeat(sv, len(pv), axis=0)
        p = np.tile(pv, (len(sv), 1))
        if self.structure == "sampled" and (self.sfree.size or self.pfree.size):
            s = np.concatenate([s, sbox.sample(int(n_samples), rng)])
            p = np.concatenate([p, pbox.sample(int(n_samples), rng)])
        lam = np.concatenate(
            [self.eigs(s[i : i + 4096], p[i : i + 4096]) for i in range(0, len(s), 4096)]
        )
        return _Scan(s, p, lam[:, 0], lam[:, -1])

    def refine(self, s0: np.ndarray, p0: np.ndarray, sign: float) -> tuple:
        """Locally minimise ``sign * lambda`` (``lambda_min`` for +1, ``lambda_max`` for -1)."""
        from scipy import optimize  # here: importing it takes a second

        nfree_s = self.sfree.size
        if nfree_s + self.pfree.size == 0:
            return s0, p0, None, 0
        col = 0 if sign > 0 else -1
        sbox, pbox = self.region.box, self.plant.box

        def unpack(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            s, p = s0.copy(), p0.copy()
            s[self.sfree] = z[:nfree_s]
            p[self.pfree] = z[nfree_s:]
            return s, p

        def values(zs: np.ndarray) -> np.ndarray:
            s = np.repeat(s0[None, :], len(zs), axis=0)
            p = np.repeat(p0[None, :], len(zs), axis=0)
            s[:, self.sfree] = zs[:, :nfree_s]
            p[:, self.pfree] = zs[:, nfree_s:]
            return self.eigs(s, p)[:, col]

        z0 = np.concatenate([s0[self.sfree], p0[self.pfree]])
        # Scale-free objective: g G and G give the same path, so that the check of
        # g_min * G0 finds the point the synthesis found.
        scale = abs(float(values(z0[None, :])[0])) or 1.0

        def objective(z: np.ndarray) -> float:
            return sign * float(values(z[None, :])[0]) / scale

        def all_at_once(function, points) -> list[np.ndarray]:
            """The finite-difference points of a gradient in one evaluation (scipy's
            ``workers``): the same values as `function` at each, one probe of the plant."""
            zs = np.array(list(points))
            return [np.atleast_1d(sign * float(v) / scale) for v in values(zs)]

        bounds = list(zip(sbox.lower[self.sfree], sbox.upper[self.sfree])) + list(
            zip(pbox.lower[self.pfree], pbox.upper[self.pfree])
        )
        options = {"eps": 1e-6}  # FMU-probed F carries ~1e-11 noise
        if _GRADIENT_WORKERS:
            options["workers"] = all_at_once
        res = optimize.minimize(objective, z0, method="L-BFGS-B", bounds=bounds,
                                options=options)
        s, p = unpack(np.clip(res.x, [b[0] for b in bounds], [b[1] for b in bounds]))
        return s, p, sign * scale * float(res.fun), int(res.nfev)

    def extreme(self, scan: _Scan, sign: float, refine: bool, n_starts: int = 3) -> tuple:
        """The refined extremum ``(value, s, p)``: min of ``lambda_min`` (+1), max of ``lambda_max`` (-1)."""
        values = scan.lam_min if sign > 0 else scan.lam_max
        order = np.argsort(sign * values)
        best = (float(values[order[0]]), scan.s[order[0]], scan.p[order[0]])
        if not refine:
            return best
        for i in order[: max(1, n_starts)]:
            s, p, value, nfev = self.refine(scan.s[i], scan.p[i], sign)
            scan.n_refine_evaluations += nfev
            if value is None:
                continue
            scan.refinements.append(Refinement(
                "min" if sign > 0 else "max", self.point(scan.s[i], scan.p[i]),
                self.point(s, p), float(values[i]), float(value), nfev))
            if sign * value < sign * best[0]:
                best = (value, s, p)
        return best

    def point(self, s: np.ndarray, p: np.ndarray) -> OperatingPoint:
        t, y, dy = self.region.split(s[None, :])
        region = self.region
        variables = {n: float(v) for n, v in zip(region.variables, s[1 + 2 * region.m :])}
        m = region.m
        default = tuple([f"y{i + 1}" for i in range(m)] + [f"dy{i + 1}" for i in range(m)])
        names = () if region.coordinates == default else region.coordinates
        return OperatingPoint(float(t[0]), y[0].copy(), dy[0].copy(),
                              self.plant.box.as_dict(p), variables, names)


def check_positivity(
    plant: Plant,
    G: GainLike,
    region: StateRegion | None = None,
    *,
    structure: Structure = "sampled",
    n_samples: int = 512,
    seed: int = 0,
    refine: bool = True,
) -> PositivityResult:
    """Check ``lambda_min(F G + G^T F^T) >= 2`` (eq. 2) over the box and a state region.

    Parameters
    ----------
    plant : Plant
        Supplies ``F(t, y, dy, p)`` and the parameter box.
    G : array (r, m) or callable ``G(t, y, dy)``
        The gain of the control law (eq. 18).
    region : StateRegion, optional
        Ranges of ``t, y, dy`` (:func:`state_region`); ``None`` evaluates at
        ``t = 0, y = dy = 0`` only.
    structure : {"sampled", "vertex"}
        ``"vertex"`` declares that ``F G`` has the structure of Lemma 2, 3 or 4 in the box
        variables (the caller's responsibility: e.g. the box holds the values of the bounded
        functions of Lemma 4): only the vertices of the box are evaluated. ``"sampled"`` adds
        random points inside the box.
    n_samples : int
        Random points of the region (and of the box, when sampled).
    seed : int
        Seed of the sampling (the result is deterministic for a given seed).
    refine : bool
        Refine the worst samples by L-BFGS-B over the free region fields (and the box fields,
        when sampled).

    Returns
    -------
    PositivityResult
        Call :meth:`PositivityResult.require` to turn a failure into a one-line error.
    """
    ev = _Evaluator(plant, G, region, structure)
    scan = ev.scan(n_samples, seed)
    lam, s, p = ev.extreme(scan, +1.0, refine)
    return PositivityResult(
        lambda_min=lam,
        margin=lam - 2.0,
        satisfied=bool(lam >= 2.0 * (1.0 - POSITIVITY_RTOL)),
        worst_point=ev.point(s, p),
        guarantee=ev.guarantee,
        n_points=len(scan.s),
        n_refine_evaluations=scan.n_refine_evaluations,
        refinements=tuple(scan.refinements),
    )
