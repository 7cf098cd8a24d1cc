"""Majorant systems ``d rho/dt = chi(rho)`` of the closed loop (Theorem 1, Remark 8).

With ``x = [e; de]`` and ``P`` of eq. 37, ``rho = ||x||_P``. Two majorants are provided:

* Theorem 1 (eq. 36): ``chi(rho) = -a rho + psi(rho)`` with ``psi`` of class ``K_gamma_c``
  bounding ``||w||`` (eq. 32) -- :func:`theorem1_majorant`, with :func:`sampled_psi` for a
  numerical ``psi``;
* the sharper eq. 51: ``chi(rho) = max x^T P (A x + B w) / rho`` over ``x`` on the ellipsoid
  ``||x||_P = rho``, ``p`` in the box, ``d`` in ``D`` and ``t`` in ``[t0, tf]``, with ``A``
  of eq. 34 built from ``H = F G`` at ``y = r - e``, ``dy = dr - de`` and ``w`` of eq. 35 --
  :func:`majorant_curve`.

Evaluation of eq. 51. Write ``u = a e`` and ``z = a e + de``. Then
``||x||_P^2 = |u|^2 + |z|^2`` (eq. 37), so the ellipsoid is the sphere ``|(u, z)| = rho``, and
``x^T P A x = a (|z|^2 - |u|^2) - 2 a z^T H z``, ``x^T P B w = z^T w``. With unit
``(u_hat, z_hat)``:

    chi(rho) = max [ a rho (|z_hat|^2 - |u_hat|^2) - 2 a rho z_hat^T H z_hat + z_hat^T w
                     + 2 a n_max |H^T z_hat| ],

where the last term is the exact maximum over a velocity-measurement noise ``|n| <= n_max``
(Theorem 3: the noise adds ``2 a H n`` to ``w``). The maximum is searched over random times,
parameter and disturbance points (box vertices and uniform samples; fixed for a given seed,
the same for every ``rho``); at each the direction is optimised: with ``H`` and ``w`` frozen the
integrand is a quadratic of the unit direction, maximised exactly (trust-region subproblem),
then ``H`` and ``w`` are re-evaluated at the new state (a few fixed-point passes). The best
points are refined by L-BFGS-B over all variables. Every reported value is the exact integrand
at a feasible point, so the sampled ``chi`` can only under-estimate the true maximum; more
samples or refinement raise it towards it.

Example
-------
>>> import numpy as np
>>> from fmi_pd.design.plant import plant_from_callables
>>> from fmi_pd.design.references import function_reference
>>> plant = plant_from_callables(lambda t, y, dy, p: np.ones((len(t), 1, 1)),
...     lambda t, y, dy, d, p: np.zeros((len(t), 1)), m=1, r=1, vectorized=True)
>>> ref = function_reference(np.sin, np.cos, lambda t: -np.sin(t))
>>> curve = majorant_curve(plant, np.eye(1), ref, a=5.0, rho=[0.0, 1.0], tf=2 * np.pi)
>>> np.round(curve.chi, 3).tolist()   # max |ddr| = 1 at rho = 0; -a rho + 1 at rho = 1
[1.0, -4.0]
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from fmi_pd.design.ascent import maximize_batched
from fmi_pd.design.plant import Plant
from fmi_pd.design.positivity import GainLike, PositivityResult, gain_many
from fmi_pd.design.references import Reference, ReferenceSample
from fmi_pd.errors import InputError

__all__ = [
    "MajorantCurve",
    "theorem1_majorant",
    "sampled_psi",
    "majorant_curve",
    "Compensation",
    "nominal_compensation",
    "lyapunov_matrix",
    "check_a",
]

#: ``u_c(t, y, dy, ref) -> (N, r)`` for ``N`` points: the compensation signal of eq. 18.
Compensation = Callable[[np.ndarray, np.ndarray, np.ndarray, ReferenceSample], np.ndarray]

#: Relative precision to which the zeros of a searched eq. 51 curve are refined. The search
#: is a sampled maximum: run again from other starts (another bracket, another batch), the
#: Application 3 equilibria moved by about 1e-3, so finer refinement only follows its noise.
SEARCH_RESOLUTION = 1e-4

#: Relative forward-difference step of the refinement's gradients. The integrand, computed
#: from the FMU's F and f, carries a noise of about 1e-6 (relative, Application 3): at one
#: point of ``app3_a3_a5`` the difference quotients along t with steps of 1e-8, 1e-7, 1e-6,
#: 1e-5 were -117, -7.8, -0.69, 0.016, and with 1e-4, 1e-3, 1e-2 were 0.142, 0.136, 0.134.
#: Steps of 1e-7 made the gradients noise and the line searches fail; with 1e-5 (or 1e-4)
#: the refinement of that design's grid found a higher chi at all its 50 rho.
_GRADIENT_STEP = 1e-5

#: Points of one batched evaluation of the samples over several ``rho`` (memory bound).
_BATCH_ROWS = 32768


def check_a(a: float) -> float:
    """``a`` as a float; a one-line :class:`~fmi_pd.errors.InputError` unless ``a > 0``."""
    try:
        value = float(a)
    except (TypeError, ValueError):
        raise InputError(f"a: must be a number > 0, got {a!r}") from None
    if not value > 0 or not np.isfinite(value):
        raise InputError(f"a: must be > 0 (eq. 18), got {a!r}")
    return value


def lyapunov_matrix(a: float, m: int) -> np.ndarray:
    """``P = [[2 a^2 I, a I], [a I, I]]`` of eq. 37, shape ``(2m, 2m)``."""
    a = check_a(a)
    eye = np.eye(m)
    return np.block([[2 * a * a * eye, a * eye], [a * eye, eye]])


@dataclass(frozen=True, eq=False)
class MajorantCurve:
    """``chi(rho)`` on a grid: the right-hand side of the majorant system (eq. 36 or 51).

    Attributes
    ----------
    a : float
        Design parameter of eq. 18.
    rho : ndarray
        Grid of ``rho = ||x||_P`` (increasing).
    chi : ndarray
        ``chi(rho)`` on the grid.
    psi : ndarray
        ``chi + a rho``: the ``psi`` of eq. 36 (Theorem 1), or the one implied by eq. 51.
    method : {"theorem1", "eq51"}
        How ``chi`` was obtained.
    n_samples : int
        Random points per ``rho`` (0 for an analytic ``psi``).
    evaluate : callable or None
        ``chi`` at an increasing array of any ``rho``, with the same samples, in one call
        (used to refine the equilibria).
    resolution : float
        Relative precision to which the equilibria are worth refining on ``evaluate``: the
        resolution of the search behind ``chi`` (see :func:`majorant_curve`).

    Notes
    -----
    An eq. 51 curve (and a :func:`sampled_psi`) is a sampled maximum: each value is attained
    at some point, so it can only fall short of the true maximum. Its bounds are therefore
    sampled estimates, like a ``"sampled"`` positivity result; increase ``n_samples`` and
    ``n_refine`` to check that they have converged.
    """

    a: float
    rho: np.ndarray
    chi: np.ndarray
    psi: np.ndarray
    method: Literal["theorem1", "eq51"]
    n_samples: int = 0
    evaluate: Callable[[np.ndarray], np.ndarray] | None = field(default=None, repr=False)
    resolution: float = 1e-10

    def __call__(self, rho: float | np.ndarray) -> np.ndarray:
        """``chi`` interpolated (linearly) on the grid."""
        return np.interp(rho, self.rho, self.chi)


def _grid(rho: Sequence[float]) -> np.ndarray:
    rho = np.asarray(rho, dtype=float).reshape(-1)
    if rho.size < 1 or np.any(rho < 0) or np.any(np.diff(rho) <= 0):
        raise InputError("rho: must be a non-empty increasing grid of values >= 0")
    return rho


def theorem1_majorant(
    a: float,
    psi: Callable[[np.ndarray], np.ndarray] | Sequence[float],
    rho: Sequence[float],
    positivity: PositivityResult | None = None,
) -> MajorantCurve:
    """The majorant ``chi(rho) = -a rho + psi(rho)`` of Theorem 1 (eq. 36).

    Theorem 1 holds when ``G`` meets eq. 2 (it gives ``max lambda(Q P^-1) = -2a``, eq. 41).

    Parameters
    ----------
    a : float
        Design parameter (> 0).
    psi : callable or array
        ``psi_gamma_c`` of Lemma 5 (class ``K_gamma_c``: continuous, non-decreasing,
        ``psi(0) = gamma_c >= 0``), as a function of ``rho`` or its values on the grid.
    rho : array
        Increasing grid of ``rho >= 0``.
    positivity : PositivityResult, optional
        The check of eq. 2 for the gain; a failed check raises
        :class:`~fmi_pd.design.positivity.PositivityError` (one line, with the margin).

    Examples
    --------
    >>> curve = theorem1_majorant(2.0, lambda r: 1.0 + r**2, [0.0, 1.0, 2.0])
    >>> curve.chi.tolist()
    [1.0, 0.0, 1.0]
    """
    a = check_a(a)
    if positivity is not None:
        positivity.require()
    rho = _grid(rho)
    values = np.asarray(psi(rho) if callable(psi) else psi, dtype=float).reshape(-1)
    if values.shape != rho.shape:
        raise InputError(f"psi: {values.size} values for {rho.size} rho points")
    if np.any(values < 0) or np.any(np.diff(values) < -1e-12 * (1 + np.abs(values[1:]))):
        raise InputError("psi: must be >= 0 and non-decreasing (class K_gamma_c, eq. 32)")
    evaluate = (lambda r: -a * _grid(r) + np.asarray(psi(_grid(r)), float).reshape(-1)) \
        if callable(psi) else None
    return MajorantCurve(a, rho, -a * rho + values, values, "theorem1", 0, evaluate)


def _each(rho: float | np.ndarray, n: int) -> np.ndarray:
    """`rho` for each of `n` points, shape ``(n,)`` (one value repeated, or `n` values)."""
    rho = np.asarray(rho, dtype=float)
    return rho if rho.shape == (n,) else np.broadcast_to(rho, (n,))


def _matvec(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Batched ``A @ x`` for ``A (N, i, j)``, ``x (N, j)``."""
    return np.matmul(A, x[:, :, None])[:, :, 0]


def _sphere_maximizer(Q: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Global maximisers of ``v^T Q v + b^T v`` on ``|v| = 1`` for a batch (``Q (N, n, n)``).

    The trust-region subproblem: ``v = (mu I - Q)^{-1} b / 2`` with ``mu >= lambda_max(Q)``
    chosen so that ``|v| = 1`` (the secular equation, solved by bisection); in the "hard case"
    (``b`` orthogonal to the top eigenvector) the top eigenvector completes ``v`` to unit norm.
    """
    lam, U = np.linalg.eigh(Q)
    c = _matvec(np.swapaxes(U, 1, 2), b) / 2.0
    top = lam[:, -1:]
    lo = top[:, 0].copy()
    hi = top[:, 0] + np.linalg.norm(c, axis=1) + 1e-300
    for _ in range(60):  # |v(mu)| is decreasing in mu > lambda_max
        mid = 0.5 * (lo + hi)
        gap = np.maximum(mid[:, None] - lam, 1e-300)
        big = np.sum((c / gap) ** 2, axis=1) > 1.0
        lo, hi = np.where(big, mid, lo), np.where(big, hi, mid)
    gap = hi[:, None] - lam
    y = np.where(gap > 1e-12 * (1.0 + np.abs(lam)), c / np.where(gap > 0, gap, 1.0), 0.0)
    short = np.sqrt(np.maximum(0.0, 1.0 - np.sum(y**2, axis=1)))
    y[:, -1] = np.where(np.abs(y[:, -1]) > 0, y[:, -1], short)  # hard case
    v = _matvec(U, y)
    return v / np.linalg.norm(v, axis=1, keepdims=True)


class _Sampler:
    """Samples of (t, p, d), the eq. 51 / eq. 32 integrands and their maximisation.

    A *point* is a row ``z = [v (2m), t, p_free, d_free]``; ``v`` is a direction of
    ``R^{2m}`` (normalised on use, so unconstrained); ``t`` and the free box fields are
    bounded.
    """

    def __init__(
        self,
        plant: Plant,
        G: GainLike | None,
        reference: Reference,
        a: float,
        t_range: tuple[float, float],
        u_c: Compensation | None,
        noise: float,
        n_samples: int,
        seed: int,
    ) -> None:
        if reference.m != plant.m:
            raise InputError(f"reference: has {reference.m} channels, the plant m = {plant.m}")
        if not noise >= 0:
            raise InputError(f"velocity_noise: must be >= 0, got {noise}")
        if int(n_samples) < 1:
            raise InputError(f"n_samples: must be >= 1, got {n_samples}")
        self.plant, self.G, self.reference, self.a = plant, G, reference, a
        self.u_c, self.noise, self.m = u_c, float(noise), plant.m
        box, dist = plant.box, plant.disturbance
        self.pfree, self.dfree = np.flatnonzero(box.free), np.flatnonzero(dist.free)
        self.p0, self.d0 = box.center, dist.center  # values of the fixed fields
        self.lower = np.concatenate([np.full(2 * self.m, -np.inf), [t_range[0]],
                                     box.lower[self.pfree], dist.lower[self.dfree]])
        self.upper = np.concatenate([np.full(2 * self.m, np.inf), [t_range[1]],
                                     box.upper[self.pfree], dist.upper[self.dfree]])
        rng = np.random.default_rng(seed)
        n = int(n_samples)
        v = rng.standard_normal((n, 2 * self.m))
        t = t_range[0] + (t_range[1] - t_range[0]) * rng.random(n)
        p = self._box_points(box, n, rng)[:, self.pfree]
        d = self._box_points(dist, n, rng)[:, self.dfree]
        self.samples = np.column_stack([v / np.linalg.norm(v, axis=1, keepdims=True), t, p, d])
        self.sample_ref = reference.evaluate(t)

    @staticmethod
    def _box_points(box, n: int, rng: np.random.Generator) -> np.ndarray:
        """Half the samples at random vertices, half uniform in the box."""
        if box.mu == 0:
            return np.zeros((n, 0))
        pts = box.sample(n, rng)
        if box.free.sum() <= 16:
            verts = box.vertices()
            pick = rng.random(n) < 0.5
            pts[pick] = verts[rng.integers(len(verts), size=int(pick.sum()))]
        return pts

    def terms(
        self, rho: np.ndarray, z: np.ndarray, ref: ReferenceSample | None = None
    ) -> tuple[np.ndarray, ...]:
        """``u_hat, z_hat, H, w`` at the points ``z (N, D)`` (eqs. 34-35)."""
        a, m = self.a, self.m
        rho = _each(rho, len(z))[:, None]
        v = z[:, : 2 * m] / np.linalg.norm(z[:, : 2 * m], axis=1, keepdims=True)
        t = z[:, 2 * m]
        p = np.repeat(self.p0[None], len(z), axis=0)
        p[:, self.pfree] = z[:, 2 * m + 1 : 2 * m + 1 + self.pfree.size]
        d = np.repeat(self.d0[None], len(z), axis=0)
        d[:, self.dfree] = z[:, 2 * m + 1 + self.pfree.size :]
        if ref is None:
            ref = self.reference.evaluate(t)
        u_hat, z_hat = v[:, :m], v[:, m:]
        y, dy = ref.r - rho * u_hat / a, ref.dr - rho * (z_hat - u_hat)
        F = self.plant.F_many(t, y, dy, p)
        w = ref.ddr - self.plant.f_many(t, y, dy, d, p)
        if self.u_c is not None:
            w = w - _matvec(F, np.asarray(self.u_c(t, y, dy, ref), float))
        H = None if self.G is None else F @ gain_many(self.G, t, y, dy)
        return u_hat, z_hat, H, w

    def values(
        self, rho: np.ndarray, z: np.ndarray, kind: str, ref: ReferenceSample | None = None
    ) -> np.ndarray:
        """Eq. 51 integrand (``kind="eq51"``) or ``||w||`` (``"w"``) at points ``z (N, D)``."""
        a = self.a
        rho = _each(rho, len(z))
        u_hat, z_hat, H, w = self.terms(rho, z, ref)
        if kind == "w":  # Theorem 3 adds 2 a n_max ||H||
            extra = 0.0 if not self.noise else 2 * a * self.noise * np.linalg.norm(H, 2, (1, 2))
            return np.linalg.norm(w, axis=1) + extra
        value = (
            a * rho * (np.sum(z_hat**2, 1) - np.sum(u_hat**2, 1))
            - 2 * a * rho * np.sum(z_hat * _matvec(H, z_hat), 1)
            + np.sum(z_hat * w, 1)
        )
        if self.noise:
            value = value + 2 * a * self.noise * np.linalg.norm(
                _matvec(np.swapaxes(H, 1, 2), z_hat), axis=1)
        return value

    def best_directions(self, rho: np.ndarray, z: np.ndarray, ref: ReferenceSample,
                        iterations: int = 3) -> tuple[np.ndarray, np.ndarray]:
        """Optimise the direction of every point ``z`` (eq. 51) at its ``rho``, ``t, p, d`` held.

        With ``H`` and ``w`` frozen at the current state, the integrand is a quadratic
        ``v^T Q v + b^T v`` of the unit direction ``v = (u_hat, z_hat)``, with
        ``Q = a rho diag(-I, I - H - H^T)`` and ``b = (0, w + 2 a H n)``, maximised exactly by
        :func:`_sphere_maximizer`; ``H``, ``w`` (and the worst noise ``n``) are then
        re-evaluated at the new state, a few times. Returns the best ``(values, points)``
        met (every value is the exact integrand at its point).
        """
        a, m = self.a, self.m
        eye = np.eye(m)
        rho = _each(rho, len(z))
        arho = (a * rho)[:, None, None]
        z = z.copy()
        z[:, : 2 * m] = 0.0
        z[:, m : 2 * m] = 1.0  # the state at the reference, any direction
        best_val = np.full(len(z), -np.inf)
        best_z = z.copy()
        for _ in range(iterations):
            u_hat, z_hat, H, w = self.terms(rho, z, ref)
            if self.noise:
                Hz = _matvec(np.swapaxes(H, 1, 2), z_hat)
                n = self.noise * Hz / np.maximum(np.linalg.norm(Hz, axis=1, keepdims=True),
                                                 1e-300)
                w = w + 2 * a * _matvec(H, n)
            Q = np.zeros((len(z), 2 * m, 2 * m))
            Q[:, :m, :m] = -arho * eye
            Q[:, m:, m:] = arho * (eye - H - np.swapaxes(H, 1, 2))
            b = np.concatenate([np.zeros_like(w), w], axis=1)
            z = z.copy()
            z[:, : 2 * m] = _sphere_maximizer(Q, b)
            val = self.values(rho, z, "eq51", ref)
            better = val > best_val
            best_val[better], best_z[better] = val[better], z[better]
        return best_val, best_z

    def sampled(self, rho: np.ndarray, kind: str, keep: int,
                extra: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The ``keep`` best of every sample (its direction optimised for eq. 51, random for
        ``||w||``) and every ``extra`` point at every ``rho``, best first: ``(values (R, keep),
        points (R, keep, D))``. The rho are stacked on the batch axis, at most
        ``_BATCH_ROWS`` points at a time, so that memory does not grow with ``R S``."""
        S, D = self.samples.shape
        per = max(1, _BATCH_ROWS // S)
        keep = min(keep, S + (0 if extra is None else len(extra)))
        vals, pts = np.empty((len(rho), keep)), np.empty((len(rho), keep, D))
        for start in range(0, len(rho), per):
            rows = rho[start : start + per]
            n = len(rows)
            z = np.tile(self.samples, (n, 1))
            ref = ReferenceSample(*(np.tile(x, (n, 1)) for x in self.sample_ref))
            if kind == "eq51":
                v, z = self.best_directions(np.repeat(rows, S), z, ref)
            else:
                v = self.values(np.repeat(rows, S), z, kind, ref)
            v, z = v.reshape(n, S), z.reshape(n, S, D)
            if extra is not None:
                more = self.values(np.repeat(rows, len(extra)), np.tile(extra, (n, 1)), kind)
                v = np.hstack([v, more.reshape(n, len(extra))])
                z = np.concatenate([z, np.broadcast_to(extra, (n, *extra.shape))], axis=1)
            order = np.argsort(v, axis=1)[:, ::-1][:, :keep]
            vals[start : start + per] = np.take_along_axis(v, order, axis=1)
            pts[start : start + per] = np.take_along_axis(z, order[:, :, None], axis=1)
        return vals, pts

    def refine(
        self, rho: np.ndarray, z0: np.ndarray, kind: str, scale: np.ndarray, maxiter: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Locally maximise from the starts ``z0 (K, D)`` at ``rho (K,)``, all at once.

        The ``K`` problems are independent: each has its own quasi-Newton step and stop
        (:func:`~fmi_pd.design.ascent.maximize_batched`), and each step evaluates the
        integrand of all the unfinished ones in one batched call (forward-difference
        gradients, ``D + 1`` points a problem). Each objective is divided by its ``scale``,
        so that the tolerances weigh them alike.
        """
        rho, scale = _each(rho, len(z0)), np.asarray(scale, float)

        def value(z: np.ndarray, rows: np.ndarray) -> np.ndarray:
            return self.values(rho[rows], z, kind) / scale[rows]

        z, _ = maximize_batched(value, z0, self.lower, self.upper, maxiter=maxiter,
                                step=_GRADIENT_STEP)
        return self.values(rho, z, kind), z

    def curve(
        self, rho: np.ndarray, kind: str, n_refine: int, maxiter: int = 200,
        extra: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The maximum of the integrand at each ``rho`` of an increasing grid.

        1. At each ``rho``, every sample (its direction optimised by
           :meth:`best_directions` for eq. 51, random for ``||w||``), all ``rho`` in one
           batched evaluation (:meth:`sampled`); each best point is then carried to the
           neighbouring ``rho`` while it improves them.
        2. The ``n_refine`` best points of every ``rho`` (the first: its best after step 1)
           refined together (:meth:`refine`).
        3. Each optimum tried at the neighbouring ``rho`` values (the maximiser moves
           continuously along the curve); improved points refined once more.

        ``extra`` points are candidates at every ``rho``. Returns the maxima and the points
        where they were found.
        """
        n = len(rho)
        vals, pts = self.sampled(rho, kind, max(1, n_refine), extra)
        best, z_best = vals[:, 0].copy(), pts[:, 0].copy()
        self._neighbours(rho, best, z_best, kind, passes=n)
        if n_refine <= 0:
            return best, z_best
        starts = pts.copy()
        starts[:, 0] = z_best
        starts = starts.reshape(-1, pts.shape[2])
        rhos = np.repeat(rho, pts.shape[1])
        for _ in range(3):
            k = np.searchsorted(rho, rhos)
            vals, z = self.refine(rhos, starts, kind, 1.0 + np.abs(best[k]), maxiter)
            for kk, value, point in zip(k, vals, z):
                if value > best[kk]:
                    best[kk], z_best[kk] = value, point
            improved = self._neighbours(rho, best, z_best, kind, passes=1)
            if not improved.any():
                break
            starts, rhos = z_best[improved], rho[improved]
        return best, z_best

    def _neighbours(self, rho: np.ndarray, best: np.ndarray, z_best: np.ndarray, kind: str,
                    passes: int) -> np.ndarray:
        """Try each ``rho``'s best point at the neighbouring ``rho`` (the maximiser moves
        continuously along the curve), in place, up to ``passes`` times or until none
        improves; which ``rho`` improved."""
        n = len(rho)
        improved = np.zeros(n, bool)
        for _ in range(passes):
            now = np.zeros(n, bool)
            for shift in (-1, 1):
                src = np.clip(np.arange(n) + shift, 0, n - 1)
                vals = self.values(rho, z_best[src], kind)
                better = vals > best + 1e-12 * (1.0 + np.abs(best))
                best[better], z_best[better] = vals[better], z_best[src][better]
                now |= better
            improved |= now
            if not now.any():
                break
        return improved


def _t_range(tf: float, t0: float) -> tuple[float, float]:
    if not (np.isfinite(tf) and np.isfinite(t0) and tf >= t0):
        raise InputError(f"tf: must be >= t0 = {t0}, got {tf}")
    return float(t0), float(tf)


def majorant_curve(
    plant: Plant,
    G: GainLike,
    reference: Reference,
    a: float,
    rho: Sequence[float],
    *,
    tf: float,
    t0: float = 0.0,
    u_c: Compensation | None = None,
    velocity_noise: float = 0.0,
    n_samples: int = 512,
    n_refine: int = 1,
    seed: int = 0,
) -> MajorantCurve:
    """The majorant of eq. 51 on a grid of ``rho``.

    Parameters
    ----------
    plant : Plant
        ``F``, ``f``, the parameter box and the disturbance box.
    G : array (r, m) or callable ``G(t, y, dy)``
        The gain of eq. 18 (evaluated at the actual ``y, dy``).
    reference : Reference
        ``r, dr, ddr`` (e.g. :func:`~fmi_pd.design.references.bessel_reference`).
    a : float
        Design parameter (> 0).
    rho : array
        Increasing grid of ``rho >= 0`` (``rho = 0`` is allowed: ``chi(0) = max ||w||``).
    tf, t0 : float
        Time interval ``[t0, tf]`` of the maximisation.
    u_c : callable, optional
        Compensation ``u_c(t, y, dy, ref) -> (N, r)`` of eq. 18 (e.g.
        :func:`nominal_compensation`); none by default.
    velocity_noise : float
        Bound ``n_max`` of a noise on the measured ``dy`` (Theorem 3).
    n_samples : int
        Random ``(t, p, d)`` points (the same for every ``rho``); at each the direction on the
        ellipsoid is optimised (see the module docstring).
    n_refine : int
        Best points per ``rho`` refined by L-BFGS-B (all ``rho`` at once); 0 disables
        refinement.
    seed : int
        Seed: the curve is deterministic for a given seed.
    """
    a = check_a(a)
    rho = _grid(rho)
    sampler = _Sampler(plant, G, reference, a, _t_range(tf, t0), u_c, velocity_noise,
                       n_samples, seed)
    chi, points = sampler.curve(rho, "eq51", n_refine)
    known_rho, known_z = rho, points  # every rho searched so far, and its optimum

    def evaluate(r: np.ndarray) -> np.ndarray:
        """``chi`` at the increasing ``r`` (one batched search), with the optima of the
        searched ``rho`` around them (of the grid and of earlier calls) as extra
        candidates: the maximiser moves continuously with ``rho``, so a search near an
        earlier one starts from its optimum, whatever else is in the batch."""
        nonlocal known_rho, known_z
        r = _grid(r)
        k = np.clip(np.searchsorted(known_rho, r), 1, len(known_rho) - 1)
        near = np.unique(np.concatenate([k - 1, k]))
        values, z = sampler.curve(r, "eq51", n_refine, extra=known_z[near])
        order = np.argsort(np.concatenate([known_rho, r]), kind="stable")
        known_rho = np.concatenate([known_rho, r])[order]
        known_z = np.concatenate([known_z, z])[order]
        return values

    return MajorantCurve(a, rho, chi, chi + a * rho, "eq51", int(n_samples), evaluate,
                         SEARCH_RESOLUTION)


def sampled_psi(
    plant: Plant,
    reference: Reference,
    a: float,
    rho: Sequence[float],
    *,
    tf: float,
    t0: float = 0.0,
    u_c: Compensation | None = None,
    G: GainLike | None = None,
    velocity_noise: float = 0.0,
    n_samples: int = 2048,
    n_refine: int = 1,
    seed: int = 0,
) -> np.ndarray:
    """A sampled ``psi_gamma_c(rho) >= max ||w||`` over the ball ``||x||_P <= rho`` (eq. 32).

    The maximum of ``||w|| = ||ddr - f - F u_c||`` (eq. 35) on each sphere of the grid is
    sampled and refined as in :func:`majorant_curve`; the running maximum over the grid makes
    it non-decreasing (class ``K_gamma_c``). With ``velocity_noise`` the term
    ``2 a n_max ||H||`` of Theorem 3 is added (needs ``G``). Use with
    :func:`theorem1_majorant`.
    """
    a = check_a(a)
    rho = _grid(rho)
    if velocity_noise and G is None:
        raise InputError("G: needed for the velocity-noise term 2 a ||H n|| (Theorem 3)")
    sampler = _Sampler(plant, G, reference, a, _t_range(tf, t0), u_c, velocity_noise,
                       n_samples, seed)
    values = sampler.curve(rho, "w", n_refine)[0]
    return np.maximum.accumulate(values)


def nominal_compensation(
    plant: Plant,
    p_hat: Sequence[float] | None = None,
    d_hat: Sequence[float] | None = None,
    use: Literal["output", "reference"] = "output",
) -> Compensation:
    """``u_c = F^dagger(t, zeta, p_hat) (ddr - f(t, zeta, d_hat, p_hat))`` (after eq. 18).

    ``zeta = (y, dy)`` (``use="output"``) or ``(r, dr)`` (``use="reference"``); ``p_hat`` and
    ``d_hat`` default to the centres of the boxes.
    """
    if use not in ("output", "reference"):
        raise InputError(f"use: must be 'output' or 'reference', got {use!r}")
    p_hat = plant.box.center if p_hat is None else np.asarray(p_hat, dtype=float)
    d_hat = plant.disturbance.center if d_hat is None else np.asarray(d_hat, dtype=float)

    def u_c(t: np.ndarray, y: np.ndarray, dy: np.ndarray, ref: ReferenceSample) -> np.ndarray:
        if use == "reference":
            y, dy = ref.r, ref.dr
        n = len(t)
        P, D = np.broadcast_to(p_hat, (n, p_hat.size)), np.broadcast_to(d_hat, (n, d_hat.size))
        F = plant.F_many(t, y, dy, P)
        rhs = ref.ddr - plant.f_many(t, y, dy, D, P)
        return _matvec(np.linalg.pinv(F), rhs)

    return u_c
