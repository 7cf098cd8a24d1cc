"""Reference signals with bounded second derivative (Remarks 1, 9 and 10).

Every reference returns ``r, dr, ddr`` at time ``t``: for a scalar ``t`` each has shape
``(m,)``, for an array of ``N`` times shape ``(N, m)``.

* :func:`bessel_reference`: a piecewise-linear signal filtered by the third-order MIMO filter
  of eq. 19 with Bessel coefficients for a cutoff ``omega_b``; then
  ``r(t) ~= r_tilde(t - t_r)``, ``t_r = 3 pi / (4 omega_b)`` (Remark 1). The filter is
  evaluated exactly (matrix exponential of the companion matrix, affine input per segment).
* :func:`spline_reference`: quadratic or cubic interpolating splines through points (Remark 1).
* :func:`time_scaled`: ``r(s t)`` (Remark 9; ``s < 1`` slows the reference down).
* :func:`left_extended`: the reference preceded by a smooth connection from a start value at
  rest (Remark 10, Figure 13).
* :func:`function_reference`: analytic ``r, dr, ddr`` callables.

Example
-------
>>> ref = bessel_reference([0.0, 1.0, 3.0], [[0.0], [0.0], [1.0]], omega_b=3.0)
>>> r, dr, ddr = ref(20.0)
>>> round(float(r[0]), 6), abs(round(float(dr[0]), 6))
(1.0, 0.0)
"""

from __future__ import annotations

import abc
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

from fmi_pd.errors import InputError

__all__ = [
    "MAX_OMEGA_B",
    "ReferenceSample",
    "Reference",
    "bessel_filter_coefficients",
    "bessel_delay",
    "BesselFilteredReference",
    "bessel_reference",
    "SplineReference",
    "spline_reference",
    "TimeScaledReference",
    "time_scaled",
    "LeftExtendedReference",
    "left_extended",
    "FunctionReference",
    "function_reference",
    "piecewise_linear",
]


class ReferenceSample(NamedTuple):
    """``r``, ``dr`` and ``ddr`` at one time ``(m,)`` or at ``N`` times ``(N, m)``."""

    r: np.ndarray
    dr: np.ndarray
    ddr: np.ndarray


class Reference(abc.ABC):
    """A reference ``r(t)`` with bounded ``ddr`` (Remark 1). Subclasses implement ``evaluate``.

    Attributes
    ----------
    m : int
        Number of channels.
    t_start : float
        Time at which the reference starts (its filter state or first point).
    """

    m: int
    t_start: float

    @abc.abstractmethod
    def evaluate(self, t: np.ndarray) -> ReferenceSample:
        """``r, dr, ddr`` at the times ``t`` of shape ``(N,)``, each ``(N, m)``."""

    def __call__(self, t: float | np.ndarray) -> ReferenceSample:
        """``r, dr, ddr`` at ``t`` (scalar: shapes ``(m,)``; array ``(N,)``: ``(N, m)``)."""
        tt = np.asarray(t, dtype=float)
        out = self.evaluate(np.atleast_1d(tt).reshape(-1))
        if tt.ndim == 0:
            return ReferenceSample(out.r[0], out.dr[0], out.ddr[0])
        return out


#: The largest Bessel cutoff taken [rad/s]: a filter a million times faster than a second
#: is no reference filter, and near 1e103 its coefficient omega_b^3 overflows.
MAX_OMEGA_B = 1e6


def bessel_filter_coefficients(omega_b: float) -> tuple[float, float, float]:
    """Coefficients ``f1, f2, f3`` of the filter of eq. 19 for a Bessel cutoff ``omega_b``.

    The transfer function of each channel is ``f1 / (s^3 + f3 s^2 + f2 s + f1)``, the
    third-order Bessel filter of ``scipy.signal.bessel(3, omega_b, analog=True,
    norm="phase")``: the normalisation of MATLAB's ``besself`` (its phase at ``omega_b`` is
    close to ``-3 pi / 4``, so the delay of Remark 1 is ``t_r ~= 3 pi / (4 omega_b)``).

    Examples
    --------
    >>> [round(c, 4) for c in bessel_filter_coefficients(1.0)]
    [1.0, 2.4662, 2.4329]
    """
    if not omega_b > 0:
        raise InputError(f"omega_b: must be > 0, got {omega_b}")
    if not omega_b <= MAX_OMEGA_B:
        raise InputError(f"omega_b: must be at most {MAX_OMEGA_B:g} rad/s, got {omega_b}")
    from scipy import signal  # here: importing scipy.signal takes a second

    _, den = signal.bessel(3, float(omega_b), btype="low", analog=True, norm="phase")
    den = np.asarray(den, dtype=float) / den[0]
    return float(den[3]), float(den[2]), float(den[1])


def bessel_delay(omega_b: float) -> float:
    """The delay ``t_r = 3 pi / (4 omega_b)`` of Remark 1."""
    return 3.0 * np.pi / (4.0 * float(omega_b))


def piecewise_linear(times: Sequence[float], values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The piecewise-linear signal ``r_tilde`` through ``(times, values)`` at ``t``, ``(N, m)``.

    It is held constant before the first and after the last point.
    """
    times = np.asarray(times, dtype=float)
    values = np.asarray(values, dtype=float).reshape(len(times), -1)
    t = np.atleast_1d(np.asarray(t, dtype=float))
    return np.stack([np.interp(t, times, values[:, j]) for j in range(values.shape[1])], -1)


def _points(times: Sequence[float], values: Sequence) -> tuple[np.ndarray, np.ndarray]:
    """Validated ``times (K,)`` and ``values (K, m)``."""
    times = np.asarray(times, dtype=float).reshape(-1)
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        values = values[:, None]
    if values.ndim != 2 or values.shape[0] != len(times):
        raise InputError(f"values: shape {values.shape} does not match {len(times)} times")
    if len(times) < 2 or np.any(np.diff(times) <= 0):
        raise InputError("times: need at least 2 strictly increasing times")
    return times, values


class BesselFilteredReference(Reference):
    """A piecewise-linear ``r_tilde`` filtered by eq. 19 (build with :func:`bessel_reference`).

    On each segment ``[t_k, t_{k+1})`` the input is affine, ``u_k + s_k tau``, so the filter
    state ``zeta = [r, dr, ddr]`` is exactly
    ``zeta(tau) = e^{A tau} (zeta_k - alpha_k) + alpha_k + beta_k tau`` with the particular
    solution ``alpha_k = [u_k - (f2/f1) s_k, s_k, 0]``, ``beta_k = [s_k, 0, 0]``.
    """

    def __init__(
        self, times: np.ndarray, values: np.ndarray, omega_b: float, state0: np.ndarray
    ) -> None:
        self.times, self.values, self.omega_b = times, values, float(omega_b)
        self.m, self.t_start = values.shape[1], float(times[0])
        f1, f2, f3 = self.coefficients = bessel_filter_coefficients(omega_b)
        self.A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-f1, -f2, -f3]])
        self._lam, self._V = np.linalg.eig(self.A)
        self._Vinv = np.linalg.inv(self._V)
        # Slopes of the input on each segment; the last segment holds the last value.
        slopes = np.vstack(
            [np.diff(values, axis=0) / np.diff(times)[:, None], np.zeros((1, self.m))]
        )
        f2_f1 = self.coefficients[1] / self.coefficients[0]
        zero = np.zeros(self.m)
        # alpha_k, beta_k of each segment (the particular solution), (K, 3, m)
        self._alpha = np.stack([np.stack([u - f2_f1 * s, s, zero])
                                for u, s in zip(values, slopes)])
        self._beta = np.stack([np.stack([s, zero, zero]) for s in slopes])
        # zeta_k - alpha_k at each breakpoint, (K, 3, m): zeta_k the filter state there
        free = [np.asarray(state0, dtype=float) - self._alpha[0]]
        for k in range(len(times) - 1):
            tau = np.array([times[k + 1] - times[k]])
            free.append(self._segment(k, free[k], tau)[0] - self._alpha[k + 1])
        self._free = np.stack(free)

    def _segment(self, k: int, free: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Filter state ``(N, 3, m)`` at ``tau`` after breakpoint ``k``, where the state less
        ``alpha_k`` is `free`."""
        expm = np.real((self._V[None] * np.exp(tau[:, None] * self._lam[None, :])[:, None, :])
                       @ self._Vinv[None])
        return expm @ free[None] + self._alpha[k][None] + tau[:, None, None] * self._beta[k][None]

    def evaluate(self, t: np.ndarray) -> ReferenceSample:
        # Times before the first breakpoint continue the first segment backwards.
        k = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 1)
        if len(k) and k.min() == k.max():  # one segment (the design's many small calls)
            seg = int(k[0])
            out = self._segment(seg, self._free[seg], t - self.times[seg])
        else:
            out = np.empty((len(t), 3, self.m))
            for seg in np.unique(k):
                sel = k == seg
                out[sel] = self._segment(int(seg), self._free[seg], t[sel] - self.times[seg])
        return ReferenceSample(out[:, 0], out[:, 1], out[:, 2])


def bessel_reference(
    times: Sequence[float],
    values: Sequence,
    omega_b: float,
    state0: np.ndarray | None = None,
) -> BesselFilteredReference:
    """A piecewise-linear signal filtered by the Bessel filter of eq. 19 (Remark 1).

    Parameters
    ----------
    times : sequence of float
        Breakpoints of ``r_tilde`` (strictly increasing); the filter starts at ``times[0]``.
    values : array (K, m) or (K,)
        ``r_tilde`` at the breakpoints; held constant after the last one.
    omega_b : float
        Cutoff angular frequency of the Bessel filter [rad/s].
    state0 : array (3, m), optional
        Initial ``[r, dr, ddr]`` of the filter; at rest at ``values[0]`` by default (a choice
        of initial conditions reduces the control action in the transient, Remark 1).
    """
    times, values = _points(times, values)
    m = values.shape[1]
    if state0 is None:
        state0 = np.stack([values[0], np.zeros(m), np.zeros(m)])
    state0 = np.asarray(state0, dtype=float).reshape(3, m)
    return BesselFilteredReference(times, values, omega_b, state0)


class SplineReference(Reference):
    """An interpolating spline through points (build with :func:`spline_reference`)."""

    def __init__(self, times: np.ndarray, values: np.ndarray, degree: int) -> None:
        self.m, self.t_start, self.degree = values.shape[1], float(times[0]), degree
        from scipy import interpolate  # here: importing scipy.interpolate takes a second

        self.spline = interpolate.make_interp_spline(times, values, k=degree)
        self._d1, self._d2 = self.spline.derivative(1), self.spline.derivative(2)

    def evaluate(self, t: np.ndarray) -> ReferenceSample:
        return ReferenceSample(self.spline(t), self._d1(t), self._d2(t))


def spline_reference(
    times: Sequence[float], values: Sequence, degree: int = 3
) -> SplineReference:
    """A quadratic (``degree=2``) or cubic (``degree=3``) spline through ``(t_k, r_k)`` (Remark 1).

    Its second derivative is piecewise constant (quadratic) or piecewise linear (cubic), hence
    bounded. Outside ``[t_0, t_n]`` the end polynomials are extrapolated.

    Examples
    --------
    >>> ref = spline_reference([0, 1, 2, 3], [0, 1, 0, 1], degree=3)
    >>> [round(float(v[0]), 6) for v in ref(1.0)][0]
    1.0
    """
    if degree not in (2, 3):
        raise InputError(f"degree: must be 2 (quadratic) or 3 (cubic), got {degree}")
    times, values = _points(times, values)
    if len(times) <= degree:
        raise InputError(f"times: a degree-{degree} spline needs at least {degree + 1} points")
    return SplineReference(times, values, degree)


class TimeScaledReference(Reference):
    """``r(s t)``, with ``dr = s r'(s t)`` and ``ddr = s^2 r''(s t)`` (see :func:`time_scaled`)."""

    def __init__(self, reference: Reference, s: float) -> None:
        self.reference, self.s = reference, float(s)
        self.m, self.t_start = reference.m, reference.t_start / self.s

    def evaluate(self, t: np.ndarray) -> ReferenceSample:
        r, dr, ddr = self.reference.evaluate(self.s * t)
        return ReferenceSample(r, self.s * dr, self.s**2 * ddr)


def time_scaled(reference: Reference, s: float) -> TimeScaledReference:
    """Replace ``r(t)`` by ``r(s t)`` (Remark 9, item 4; ``s < 1`` slows it down).

    ``ddr`` scales by ``s^2``, hence so does the error for large ``a`` (Application 2).
    """
    if not s > 0:
        raise InputError(f"s: the time scale must be > 0, got {s}")
    return TimeScaledReference(reference, s)


class LeftExtendedReference(Reference):
    """A reference delayed by ``duration`` and preceded by a quintic connection."""

    def __init__(self, reference: Reference, duration: float, start: np.ndarray) -> None:
        self.reference, self.duration = reference, float(duration)
        self.m, self.t_start = reference.m, reference.t_start
        r0, dr0, ddr0 = reference(reference.t_start)
        # Quintic per channel: (start, 0, 0) at tau = 0 -> (r0, dr0, ddr0) at tau = T.
        T = self.duration
        rows = []
        for tau in (0.0, T):
            rows.append([tau**k for k in range(6)])
            rows.append([k * tau ** (k - 1) if k >= 1 else 0.0 for k in range(6)])
            rows.append([k * (k - 1) * tau ** (k - 2) if k >= 2 else 0.0 for k in range(6)])
        rhs = np.stack([start, np.zeros(self.m), np.zeros(self.m), r0, dr0, ddr0])
        self._coeffs = np.linalg.solve(np.array(rows), rhs)  # (6, m)

    def evaluate(self, t: np.ndarray) -> ReferenceSample:
        tau = t - self.t_start
        inside = tau < self.duration
        r, dr, ddr = (np.empty((len(t), self.m)) for _ in range(3))
        if np.any(~inside):
            out = self.reference.evaluate(t[~inside] - self.duration)
            r[~inside], dr[~inside], ddr[~inside] = out
        if np.any(inside):
            x = tau[inside][:, None]
            c = self._coeffs
            r[inside] = sum(c[k] * x**k for k in range(6))
            dr[inside] = sum(k * c[k] * x ** (k - 1) for k in range(1, 6))
            ddr[inside] = sum(k * (k - 1) * c[k] * x ** (k - 2) for k in range(2, 6))
        return ReferenceSample(r, dr, ddr)


def left_extended(
    reference: Reference, duration: float, start: Sequence[float] | None = None
) -> LeftExtendedReference:
    """Extend a reference to the left (Remark 10, Figure 13).

    The returned reference starts at ``reference.t_start`` at rest at ``start`` (the initial
    output of the plant, say, which may be far from ``r(t_start)``), joins the original with
    matching ``r, dr, ddr`` by a quintic polynomial over ``duration``, and then follows the
    original delayed by ``duration``. The controller converges during the extension, so it
    needs no "exact" initial conditions.

    Parameters
    ----------
    reference : Reference
        The original reference.
    duration : float
        Length of the extension (> 0).
    start : sequence of float, optional
        Start value; ``r(t_start)`` by default.
    """
    if not duration > 0:
        raise InputError(f"duration: must be > 0, got {duration}")
    r0 = reference(reference.t_start).r
    start = r0 if start is None else np.asarray(start, dtype=float).reshape(reference.m)
    return LeftExtendedReference(reference, duration, start)


class FunctionReference(Reference):
    """A reference from analytic callables (see :func:`function_reference`)."""

    def __init__(self, r: Callable, dr: Callable, ddr: Callable, m: int, t_start: float):
        self._funs, self.m, self.t_start = (r, dr, ddr), int(m), float(t_start)

    def evaluate(self, t: np.ndarray) -> ReferenceSample:
        return ReferenceSample(
            *(np.asarray(f(t), dtype=float).reshape(len(t), self.m) for f in self._funs)
        )


def function_reference(
    r: Callable[[np.ndarray], np.ndarray],
    dr: Callable[[np.ndarray], np.ndarray],
    ddr: Callable[[np.ndarray], np.ndarray],
    m: int = 1,
    t_start: float = 0.0,
) -> FunctionReference:
    """A reference given by vectorised callables of ``t (N,)`` returning ``(N, m)`` or ``(N,)``.

    Examples
    --------
    >>> ref = function_reference(np.sin, np.cos, lambda t: -np.sin(t))
    >>> float(ref(0.0).dr[0])
    1.0
    """
    return FunctionReference(r, dr, ddr, m, t_start)
