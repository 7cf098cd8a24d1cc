"""Closed-loop properties of the linearizing law (Remark 5, eqs. 47-50).

With ``u = F^dagger (h 2 a^2 e + h 2 a de + ddr - f_bar)`` (eq. 47) the error obeys eq. 48:

    e'' + 2 h a e' + 2 h a^2 e = -d,

a second-order system with ``omega_n = a sqrt(2 h)`` and damping ratio ``zeta = sqrt(h / 2)``.
Everything here is computed from that system: the bounds ``||e|| <= ||g||_1 max||d||`` and
``||de|| <= ||g'||_1 max||d||`` use the L1 norms of its impulse response ``g`` and of ``g'``
(integrated piecewise between their zero crossings with ``scipy.integrate.quad``); the cutoff
is the -3 dB frequency of the normalised ``2 h a^2 / (s^2 + 2 h a s + 2 h a^2)``; the overshoot is
that of its step response.

Findings against the printed remark (see :func:`remark5_constants`): at ``h = 1``,
``||g||_1 = 0.5452 / a^2`` and ``||g'||_1 = 0.6739 / a``, as printed in eq. 49; but the printed
integrals ``int |e^{-at} sin(at)| dt = 0.5452 / a`` and ``int |d/dt(e^{-at} sin(at))| dt = 0.6739``
each miss the factor ``1 / a`` of the impulse response ``g(t) = e^{-at} sin(at) / a``. For
``h > 1`` the damping ratio is ``sqrt(h / 2) >= sqrt(2) / 2`` (the remark prints ``<=``), and the
denominator of the first bound of eq. 50 is ``h a^2``.

Example
-------
>>> resp = linearizing_response(a=1.0, h=1.0)
>>> round(resp.e_constant, 4), round(resp.de_constant, 4), round(resp.overshoot, 4)
(0.5452, 0.6739, 0.0432)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fmi_pd.design.majorant import check_a
from fmi_pd.errors import InputError

__all__ = [
    "LinearizingResponse",
    "linearizing_response",
    "Remark5Constants",
    "remark5_constants",
    "Remark5Ranges",
    "remark5_ranges",
]


def _system(a: float, h: float) -> np.ndarray:
    """State matrix of eq. 48 for one channel, ``x = [e, de]``."""
    return np.array([[0.0, 1.0], [-2.0 * h * a * a, -2.0 * h * a]])


def _expm(A: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """``e^{A t}`` of a stable real 2x2 ``A`` (closed form, vectorised over ``t``), ``(..., 2, 2)``.

    With ``sigma = tr(A) / 2`` and ``mu = sqrt(sigma^2 - det(A))`` (complex when
    underdamped): ``e^{A t} = e^{sigma t} (cosh(mu t) I + sinh(mu t) / mu (A - sigma I))``,
    written with ``e^{(sigma +- mu) t}`` so that it cannot overflow.
    """
    t = np.asarray(t, dtype=float)
    sigma = 0.5 * np.trace(A)
    mu = np.sqrt(complex(sigma * sigma - np.linalg.det(A)))
    x = mu * t
    e1, e2 = np.exp((sigma + mu) * t), np.exp((sigma - mu) * t)  # no overflow: Re <= 0
    small = np.abs(x) < 1e-4
    c = np.real(0.5 * (e1 + e2))
    s = np.real(np.where(small, np.exp(sigma * t) * t * (1.0 + x * x / 6.0 + x**4 / 120.0),
                         (e1 - e2) / (2.0 * (mu if mu != 0 else 1.0))))
    eye = np.eye(2)
    return c[..., None, None] * eye + s[..., None, None] * (A - sigma * eye)


def _l1_norm(fun, t_end: float, n_grid: int = 4000) -> float:
    """``int_0^t_end |fun(t)| dt`` of a vectorised ``fun``, split at its sign changes."""
    from scipy import integrate, optimize  # here: importing it takes a second

    grid = np.linspace(0.0, t_end, n_grid)
    values = fun(grid)
    cuts = [0.0]
    for i in np.flatnonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0):
        cuts.append(optimize.brentq(lambda t: float(fun(t)), grid[i], grid[i + 1], xtol=1e-14))
    cuts.append(t_end)
    return float(sum(abs(integrate.quad(lambda t: float(fun(t)), lo, hi, epsabs=1e-14, epsrel=1e-12, limit=200)[0])
                     for lo, hi in zip(cuts[:-1], cuts[1:]) if hi > lo))


@dataclass(frozen=True)
class LinearizingResponse:
    """Properties of the closed loop of eq. 48 for given ``a`` and ``h``.

    Attributes
    ----------
    a, h : float
        Design parameter and the gain factor of eq. 47.
    natural_frequency : float
        ``omega_n = a sqrt(2 h)``.
    damping_ratio : float
        ``zeta = sqrt(h / 2)`` (from the characteristic polynomial).
    cutoff_frequency : float
        -3 dB angular frequency of ``2 h a^2 / (s^2 + 2 h a s + 2 h a^2)``.
    time_constant : float
        Largest time constant ``1 / min |Re(lambda)|`` of eq. 48.
    overshoot : float
        Relative overshoot of the normalised step response (0.0432 = 4.32 %).
    e_gain, de_gain : float
        ``||g||_1`` and ``||g'||_1``: ``||e|| <= e_gain max||d||``, ``||de|| <= de_gain max||d||``.
    e_constant, de_constant : float
        ``h a^2 e_gain`` and ``h a de_gain``: the numerators of eqs. 49 and 50.
    """

    a: float
    h: float
    natural_frequency: float
    damping_ratio: float
    cutoff_frequency: float
    time_constant: float
    overshoot: float
    e_gain: float
    de_gain: float
    e_constant: float
    de_constant: float


def linearizing_response(a: float, h: float = 1.0) -> LinearizingResponse:
    """Compute the properties of Remark 5 for the linearizing law 47.

    Parameters
    ----------
    a : float
        Design parameter (> 0).
    h : float
        Gain factor of eq. 47 (``h >= 1`` in the remark; any ``h > 0`` is computed).
    """
    a = check_a(a)
    if not h > 0:
        raise InputError(f"h: must be > 0, got {h}")
    A = _system(a, h)
    lam = np.linalg.eigvals(A)
    wn2, two_zeta_wn = 2.0 * h * a * a, 2.0 * h * a
    wn = np.sqrt(wn2)
    zeta = two_zeta_wn / (2.0 * wn)
    slow = float(np.min(np.abs(lam.real)))
    t_end = 60.0 / slow

    def g(t):  # impulse response of 1 / (s^2 + 2 h a s + 2 h a^2): e^{At} B, B = [0, 1]
        return _expm(A, t)[..., 0, 1]

    def dg(t):
        return _expm(A, t)[..., 1, 1]

    def step(t: float) -> float:  # step response of the normalised transfer function
        x = np.linalg.solve(A, (_expm(A, t) - np.eye(2)) @ np.array([0.0, 1.0])) * wn2
        return float(x[0])

    def gain_db(w: float) -> float:
        return float(np.log(wn2 / abs(complex(wn2 - w * w, two_zeta_wn * w))) + 0.5 * np.log(2))

    from scipy import optimize  # here: importing it takes a second

    cutoff = optimize.brentq(gain_db, 1e-9 * wn, 10.0 * wn, xtol=1e-14 * wn)
    # Overshoot: the first maximum of the step response is where g changes sign (dy = wn2 g).
    peak_t = optimize.minimize_scalar(lambda t: -step(t), bounds=(0.0, t_end / 6),
                                      method="bounded", options={"xatol": 1e-12}).x
    overshoot = max(0.0, step(peak_t) - 1.0)
    e_gain, de_gain = _l1_norm(g, t_end), _l1_norm(dg, t_end)
    return LinearizingResponse(
        a=a, h=float(h), natural_frequency=float(wn), damping_ratio=float(zeta),
        cutoff_frequency=float(cutoff), time_constant=1.0 / slow, overshoot=float(overshoot),
        e_gain=e_gain, de_gain=de_gain, e_constant=h * a * a * e_gain,
        de_constant=h * a * de_gain,
    )


@dataclass(frozen=True)
class Remark5Constants:
    """The constants of eq. 49 computed two ways.

    Attributes
    ----------
    a : float
        The ``a`` of the printed integrals.
    printed_e_integral : float
        ``int_0^inf |e^{-at} sin(at)| dt`` as printed in eq. 49 (``= 0.5452 / a``).
    printed_de_integral : float
        ``int_0^inf |d/dt(e^{-at} sin(at))| dt`` as printed (``= 0.6739``, independent of ``a``).
    e_constant : float
        ``a^2 ||g||_1`` from the impulse response of eq. 48 at ``h = 1`` (``0.5452``).
    de_constant : float
        ``a ||g'||_1`` (``0.6739``).
    """

    a: float
    printed_e_integral: float
    printed_de_integral: float
    e_constant: float
    de_constant: float


def remark5_constants(a: float = 1.0) -> Remark5Constants:
    """Compute the 0.545 and 0.674 of eq. 49 (see the module docstring for the factor ``1/a``).

    Examples
    --------
    >>> c = remark5_constants(a=2.0)
    >>> round(c.printed_e_integral * 2.0, 4), round(c.e_constant, 4)
    (0.5452, 0.5452)
    """
    a = check_a(a)
    t_end = 60.0 / a
    printed_e = _l1_norm(lambda t: np.exp(-a * t) * np.sin(a * t), t_end)
    printed_de = _l1_norm(lambda t: a * np.exp(-a * t) * (np.cos(a * t) - np.sin(a * t)), t_end)
    resp = linearizing_response(a, 1.0)
    return Remark5Constants(a, printed_e, printed_de, resp.e_constant, resp.de_constant)


@dataclass(frozen=True)
class Remark5Ranges:
    """Ranges over ``h`` in ``[1, h_max]`` of the properties of Remark 5 (b), eq. 50.

    Each attribute is ``(min, max)`` over the ``h`` grid; frequencies are divided by ``a`` and
    the time constant multiplied by ``a``, so the ranges do not depend on ``a``.
    """

    h: np.ndarray
    cutoff_over_a: tuple[float, float]
    time_constant_times_a: tuple[float, float]
    overshoot: tuple[float, float]
    damping_ratio: tuple[float, float]
    e_constant: tuple[float, float]
    de_constant: tuple[float, float]


def remark5_ranges(h_max: float = 1e4, n: int = 60) -> Remark5Ranges:
    """Compute the ``h > 1`` ranges of Remark 5 (b) on a log grid of ``h`` in ``[1, h_max]``.

    As ``h -> inf`` the values tend to their limits (cutoff ``-> a``, ``e_constant -> 0.5``,
    ``de_constant -> 1``); ``h_max`` sets how closely the grid approaches them.
    """
    if not h_max > 1:
        raise InputError(f"h_max: must be > 1, got {h_max}")
    hs = np.unique(np.concatenate([np.geomspace(1.0, h_max, n), [2.0]]))
    rs = [linearizing_response(1.0, float(h)) for h in hs]

    def rng(attr: str) -> tuple[float, float]:
        v = np.array([getattr(r, attr) for r in rs])
        return float(v.min()), float(v.max())

    return Remark5Ranges(
        h=hs, cutoff_over_a=rng("cutoff_frequency"), time_constant_times_a=rng("time_constant"),
        overshoot=rng("overshoot"), damping_ratio=rng("damping_ratio"),
        e_constant=rng("e_constant"), de_constant=rng("de_constant"),
    )
