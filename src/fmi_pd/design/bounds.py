"""Tracking-error bounds from a majorant curve (Theorems 2 and 3, Remark 4).

For the majorant system ``d rho/dt = chi(rho)`` (eq. 36 or 51) with ``chi(0) >= 0``:

* ``rho1 < rho2`` are its smallest equilibria: the first zero of ``chi`` where it turns
  negative and the next one where it turns positive again (``inf`` if ``chi`` stays negative
  up to the end of the grid; then ``rho2`` is only known to exceed the grid);
* Theorem 2 (eq. 45): for ``||x0||_P <= rho1``, ``||e(t)|| <= rho1 / a`` and
  ``||de(t)|| <= sqrt(2) rho1`` for all ``t``; for ``||x0||_P`` in ``[rho1, rho2)`` (the
  attraction interval) the same bounds hold as ``t -> infinity``;
* ``a_breve`` is the ``a`` at which the line ``a rho`` is tangent to ``psi(rho)``
  (Figure 2): ``a_breve = min_{rho > 0} psi(rho) / rho`` with ``psi = chi + a rho``. This is
  exact for the Theorem 1 form, where ``psi`` does not depend on ``a``; for an eq. 51 curve it
  is the tangency of its implied ``psi`` at the given ``a``;
* Remark 4: ``t50`` and ``t5`` integrate ``d rho/dt = chi(rho)`` from ``rho0`` (default
  ``rho2^-``, just below ``rho2``) until ``rho - rho1`` falls to 50 % and 5 % of
  ``rho0 - rho1`` (the paper's Figure 3 is not legible; this is our reading);
* Theorem 3: a velocity-measurement noise ``|n| <= n_max`` adds ``2 a ||H|| n_max`` to
  ``gamma_c`` (:func:`noisy_gamma`).

Example
-------
>>> from fmi_pd.design.majorant import theorem1_majorant
>>> curve = theorem1_majorant(4.0, lambda r: 1.0 + r**2, np.linspace(0, 5, 501))
>>> b = tracking_bounds(curve)
>>> round(b.rho1, 6), round(b.rho2, 6), round(b.a_breve, 3)   # roots of r^2 - 4 r + 1
(0.267949, 3.732051, 2.0)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fmi_pd.design.majorant import MajorantCurve, check_a
from fmi_pd.errors import InputError

__all__ = ["TrackingBounds", "tracking_bounds", "settling_times", "noisy_gamma"]


@dataclass(frozen=True)
class TrackingBounds:
    """Theorem 2 bounds and Remark 4 times for one majorant curve.

    Attributes
    ----------
    a : float
        Design parameter.
    rho1, rho2 : float
        Smallest equilibria of the majorant system (``rho2 = inf``: beyond the grid).
    a_breve : float
        Tangency value of ``a`` (see the module docstring).
    e_bound : float
        ``rho1 / a``: bound on ``||e||`` (eq. 45).
    de_bound : float
        ``sqrt(2) rho1``: bound on ``||de||`` (eq. 45).
    attraction : (float, float)
        ``[rho1, rho2)``: initial ``||x0||_P`` from which the bounds are reached.
    rho0 : float
        Initial ``rho`` used for the settling times.
    t50, t5 : float
        Times for ``rho - rho1`` to fall to 50 % and 5 % of ``rho0 - rho1`` (Remark 4).
    """

    a: float
    rho1: float
    rho2: float
    a_breve: float
    e_bound: float
    de_bound: float
    attraction: tuple[float, float]
    rho0: float
    t50: float
    t5: float

    def as_dict(self) -> dict[str, float]:
        """JSON-ready dictionary (``inf`` as ``None``)."""
        def clean(x: float) -> float | None:
            return None if not np.isfinite(x) else float(x)
        return {
            "a": self.a, "rho1": clean(self.rho1), "rho2": clean(self.rho2),
            "a_breve": clean(self.a_breve), "e_bound": clean(self.e_bound),
            "de_bound": clean(self.de_bound), "rho0": clean(self.rho0),
            "t50": clean(self.t50), "t5": clean(self.t5),
        }


#: Interior points of each bracket per refinement pass, and the most passes.
_SUBDIVISIONS, _MAX_PASSES = 8, 40


def _crossings(curve: MajorantCurve, refine: bool) -> tuple[float, float]:
    rho, chi = curve.rho, curve.chi
    brackets = []  # (i, j, rising): chi changes sign between grid points i and j
    if chi[0] <= 0:
        if rho[0] != 0.0:
            raise InputError(
                f"rho: chi({rho[0]:.6g}) = {chi[0]:.6g} <= 0 at the start of the grid; "
                "start it at 0 to locate rho1"
            )
        first = 0  # chi(0) <= 0: no forcing, rho1 = 0
    else:
        neg = np.flatnonzero(chi <= 0)
        if neg.size == 0:
            raise InputError(
                f"a: chi(rho) > 0 on the whole grid [{rho[0]:.6g}, {rho[-1]:.6g}] "
                f"(min {chi.min():.6g}): no equilibrium rho1, a = {curve.a:g} is too small "
                "or the grid too short"
            )
        first = int(neg[0])
        brackets.append((first - 1, first, False))
    pos = np.flatnonzero(chi[first:] > 0)
    if pos.size:
        k = first + int(pos[0])
        brackets.append((k - 1, k, True))
    roots = _roots(curve, brackets, refine)
    rho1 = 0.0 if chi[0] <= 0 else roots.pop(0)
    return rho1, roots[0] if roots else np.inf


def _roots(curve: MajorantCurve, brackets: list, refine: bool) -> list[float]:
    """Zeros of ``chi`` in grid brackets ``(i, j, rising)``, all refined together.

    Without refinement (or ``curve.evaluate``), the linear interpolation on the grid. With
    it, each pass evaluates ``_SUBDIVISIONS`` points inside every bracket in one call of
    ``curve.evaluate`` (one batched search), keeps the sub-interval of the sign change
    that the sampled ``chi`` (a lower bound of the maximum) proves the least (after the
    last point > 0 for ``rho1``, before the first for ``rho2``), and estimates the zero in
    it from the cubic through the points around it (:func:`_zero_near`), until two passes
    agree to ``curve.resolution`` (relative). The first pass in ``rho1``'s bracket
    ``[0, r]`` puts half its points at ``r/64 .. r/8``, where rho1 often lies; the next
    pass's points are spread around the estimate over twice its distance from the linear
    interpolation (:func:`_inside`), when that is narrower than the bracket: the bracket
    still holds the sign change, and shrinks faster.
    """
    rho, chi = curve.rho, curve.chi
    lo = [[rho[i], chi[i]] for i, _, _ in brackets]
    hi = [[rho[j], chi[j]] for _, j, _ in brackets]
    rising = [up for _, _, up in brackets]

    def guess(n: int) -> float:
        (r0, c0), (r1, c1) = lo[n], hi[n]
        return float(r0 - c0 * (r1 - r0) / (c1 - c0))

    roots = [guess(n) for n in range(len(brackets))]
    if not refine or curve.evaluate is None:
        return roots
    active, spread = list(range(len(brackets))), [np.inf] * len(brackets)
    for _ in range(_MAX_PASSES):
        if not active:
            break
        inner = [_inside(lo[n][0], hi[n][0], roots[n], 2.0 * spread[n]) for n in active]
        values = np.asarray(curve.evaluate(np.concatenate(inner)), float)
        values = np.split(values, np.cumsum([len(r) for r in inner])[:-1])
        still = []
        for n, r, c in zip(active, inner, values):
            rs = np.concatenate([[lo[n][0]], r, [hi[n][0]]])
            cs = np.concatenate([[lo[n][1]], c, [hi[n][1]]])
            # chi is a sampled maximum, at most the true one: where it is > 0, so is the
            # true chi. So rho2 lies below the first point > 0 of a rising bracket, and
            # rho1 above the last point > 0 of a falling one (a later point <= 0 of the
            # search does not show that the true chi is <= 0 there).
            positive = np.flatnonzero(cs > 0)  # the rising end or the falling start is
            k = int(positive[0]) if rising[n] else int(positive[-1]) + 1
            lo[n], hi[n] = [rs[k - 1], cs[k - 1]], [rs[k], cs[k]]
            new = _zero_near(rs, cs, k)
            spread[n] = max(abs(new - guess(n)), 4.0 * curve.resolution * abs(new))
            if abs(new - roots[n]) > curve.resolution * abs(new) and \
                    rs[k] > rs[k - 1] * (1 + 1e-15):
                still.append(n)
            roots[n] = new
        active = still
    return roots


def _zero_near(rs: np.ndarray, cs: np.ndarray, k: int) -> float:
    """The zero in ``(rs[k-1], rs[k])``, where the values ``cs`` change sign: of the cubic
    through the (at most) two points on each side, or of the line through the two ends
    where that cubic has no single zero inside."""
    r0, r1, c0, c1 = rs[k - 1], rs[k], cs[k - 1], cs[k]
    linear = float(r0 - c0 * (r1 - r0) / (c1 - c0))
    near = slice(max(0, k - 2), min(len(rs), k + 2))
    x, y = (rs[near] - r0) / (r1 - r0), cs[near]  # the bracket is [0, 1]
    if len(x) < 3:
        return linear
    zeros = np.roots(np.polyfit(x, y, len(x) - 1))
    zeros = zeros[(np.abs(zeros.imag) < 1e-12) & (zeros.real > 0) & (zeros.real < 1)].real
    return float(r0 + zeros[0] * (r1 - r0)) if zeros.size == 1 else linear


def _inside(r0: float, r1: float, guess: float, width: float) -> np.ndarray:
    """``_SUBDIVISIONS`` points strictly inside ``(r0, r1)``: evenly over it, or over
    ``guess +- width`` when that is narrower."""
    if not 2.0 * width < r1 - r0:
        if r0 == 0.0:  # rho1's bracket [0, r1]: rho1 often lies near 0, half of them there
            half = _SUBDIVISIONS // 2
            return np.concatenate([r1 * 2.0 ** -np.arange(half + 2, 2, -1),
                                   np.linspace(0.0, r1, _SUBDIVISIONS - half + 2)[1:-1]])
        return np.linspace(r0, r1, _SUBDIVISIONS + 2)[1:-1]
    points = np.linspace(guess - width, guess + width, _SUBDIVISIONS)
    points = np.unique(points[(points > r0) & (points < r1)])
    return points if points.size else np.linspace(r0, r1, _SUBDIVISIONS + 2)[1:-1]


def settling_times(
    curve: MajorantCurve, rho0: float, fractions: tuple[float, ...] = (0.5, 0.05)
) -> tuple[float, ...]:
    """Times for ``rho(t) - rho1`` to fall to ``fraction * (rho0 - rho1)`` (Remark 4).

    ``d rho/dt = chi(rho)`` is integrated from ``rho0`` with ``chi`` interpolated linearly on
    the grid; ``rho1`` here is the first zero of that interpolant, so that the targets are
    consistent with the integrated curve. ``rho0`` must lie in ``(rho1, rho2)``;
    ``rho0 <= rho1`` gives zeros.
    """
    rho1, _ = _crossings(curve, refine=False)
    if rho0 <= rho1:
        return tuple(0.0 for _ in fractions)
    if rho0 > curve.rho[-1]:
        raise InputError(f"rho0: {rho0:.6g} is beyond the rho grid (max {curve.rho[-1]:.6g})")
    if curve(rho0) >= 0:
        raise InputError(f"rho0: chi({rho0:.6g}) >= 0, rho0 is not in (rho1, rho2)")
    from scipy import integrate  # here: importing it takes a second

    times = []
    for frac in fractions:
        target = rho1 + frac * (rho0 - rho1)
        event = lambda t, y, target=target: y[0] - target  # noqa: E731
        event.terminal, event.direction = True, -1
        # rho decays roughly like exp(-a t) near rho1 (Remark 4: tau_l ~ 1/a).
        sol = integrate.solve_ivp(lambda t, y: [float(curve(y[0]))], (0.0, 200.0 / curve.a),
                                  [rho0], events=event, rtol=1e-9,
                                  atol=1e-12 * max(rho0, 1.0))
        times.append(float(sol.t_events[0][0]) if sol.t_events[0].size else np.inf)
    return tuple(times)


def tracking_bounds(
    curve: MajorantCurve, rho0: float | None = None, refine: bool = True
) -> TrackingBounds:
    """Theorem 2 bounds, ``a_breve`` and the Remark 4 settling times of a majorant curve.

    Parameters
    ----------
    curve : MajorantCurve
        From :func:`~fmi_pd.design.majorant.majorant_curve` (eq. 51) or
        :func:`~fmi_pd.design.majorant.theorem1_majorant` (eq. 36).
    rho0 : float, optional
        Initial ``||x0||_P`` for ``t50`` and ``t5``; ``rho2^-`` (``rho2`` less 0.1 % of
        ``rho2 - rho1``) by default, or the end of the grid when ``rho2`` lies beyond it.
    refine : bool
        Locate the zeros of ``chi`` on ``curve.evaluate`` (when available), on ever finer
        grids inside the grid's brackets, to ``curve.resolution``, instead of by linear
        interpolation on the grid.

    Raises
    ------
    InputError
        ``chi > 0`` on the whole grid (no ``rho1``: ``a`` too small), or bad ``rho0``.
    """
    a = check_a(curve.a)
    rho1, rho2 = _crossings(curve, refine)
    positive = curve.rho > 0
    a_breve = float(np.min(curve.psi[positive] / curve.rho[positive])) if positive.any() \
        else np.nan
    if rho0 is None:  # rho2^-, below the zero of the interpolated curve as well
        top = min(rho2, _crossings(curve, refine=False)[1])
        rho0 = top - 1e-3 * (top - rho1) if np.isfinite(top) else float(curve.rho[-1])
    t50, t5 = settling_times(curve, float(rho0))
    return TrackingBounds(
        a=a, rho1=rho1, rho2=rho2, a_breve=a_breve, e_bound=rho1 / a,
        de_bound=np.sqrt(2.0) * rho1, attraction=(rho1, rho2), rho0=float(rho0),
        t50=t50, t5=t5,
    )


def noisy_gamma(gamma_c: float, a: float, H_norm: float, noise: float) -> float:
    """``gamma_c + 2 a ||H|| n_max``: Theorem 3's velocity-noise term added to ``gamma_c``.

    Examples
    --------
    >>> noisy_gamma(1.0, 5.0, 1.5, 0.05)
    1.75
    """
    a = check_a(a)
    if noise < 0 or H_norm < 0:
        raise InputError(f"noise: bound and ||H|| must be >= 0, got {noise}, {H_norm}")
    return float(gamma_c) + 2.0 * a * float(H_norm) * float(noise)
