"""Signal sources and reference generators (Remark 1, eq. 19).

* :class:`Constant`, :class:`Expression` (any function of ``t``, e.g. a disturbance ``d(t)``).
* :class:`PiecewiseLinear`: the "easily generable" ``r_tilde(t)`` of Remark 1.
* :class:`ReferenceFilter`: the third-order MIMO filter of eq. 19 turning ``r_tilde`` into a
  reference ``r, dr, ddr`` with bounded ``ddr`` (Bessel coefficients for a cutoff ``omega_b``
  come from :func:`fmi_pd.design.references.bessel_filter_coefficients`).
* :class:`ReferenceSignal`: any callable returning ``(r, dr, ddr)`` at ``t`` (e.g. a
  :class:`fmi_pd.design.references.Reference`: splines, time scaling, left extension).

Vector signals are scalar ports named as the FMUs name them (:func:`vector_names`):
``r`` for one channel, ``r1 .. rm`` for ``m``.
"""

from __future__ import annotations

import bisect
from typing import Callable, Sequence

import numpy as np

from fmi_pd.sim.block import Block, Floats, vector_names
from fmi_pd.errors import InputError

__all__ = ["Constant", "Expression", "PiecewiseLinear", "ReferenceFilter", "ReferenceSignal"]


class Constant(Block):
    """Constant outputs.

    Parameters
    ----------
    values : float or sequence of float
    names : sequence of str, optional
        Output names; ``vector_names("y", len(values))`` by default.
    """

    def __init__(self, values: float | Sequence[float], names: Sequence[str] | None = None) -> None:
        self.values = tuple(float(v) for v in np.atleast_1d(values))
        super().__init__((), names or vector_names("y", len(self.values)), feedthrough=False)
        if len(self.output_names) != len(self.values):
            raise InputError(f"Constant: {len(self.values)} values for "
                             f"{len(self.output_names)} names")

    def outputs(self, t: float, x: Floats, u: Floats) -> Floats:
        return self.values


class Expression(Block):
    """Outputs given by a function of time, ``y = f(t)``.

    Parameters
    ----------
    function : callable
        ``function(t)`` returning a float (one output) or a sequence of floats.
    names : sequence of str
        Output names.
    sample_time : float, optional
        Sample (and hold) the expression with this period.

    Examples
    --------
    >>> import math
    >>> Expression(lambda t: (math.sin(t), math.cos(t)), ["r", "dr"]).outputs(0.0, (), ())
    (0.0, 1.0)
    """

    def __init__(self, function: Callable[[float], float | Sequence[float]],
                 names: Sequence[str] = ("y",), *, sample_time: float | None = None) -> None:
        super().__init__((), names, sample_time=sample_time, feedthrough=False)
        self.function = function
        self._single = len(self.output_names) == 1

    def outputs(self, t: float, x: Floats, u: Floats) -> Floats:
        y = self.function(t)
        if isinstance(y, (tuple, list)):
            return y
        return (float(y),) if self._single and not hasattr(y, "__len__") else list(y)


class PiecewiseLinear(Block):
    """The piecewise-linear signal through ``(times[k], values[k])``, held outside (Remark 1).

    Parameters
    ----------
    times : sequence of float
        Strictly increasing breakpoints.
    values : array (K,) or (K, m)
        Values at the breakpoints (one column per channel).
    name : str
        Base name of the outputs (``name`` or ``name1 .. name<m>``).

    Examples
    --------
    >>> PiecewiseLinear([0, 1, 3], [0, 1, 1]).outputs(0.5, (), ())
    (0.5,)
    """

    def __init__(self, times: Sequence[float], values: Sequence, name: str = "r") -> None:
        self.times = [float(t) for t in times]
        table = np.asarray(values, dtype=float)
        table = table.reshape(len(self.times), -1) if table.ndim == 1 else table
        if table.ndim != 2 or table.shape[0] != len(self.times) or len(self.times) < 1:
            raise InputError(f"PiecewiseLinear: values of shape {np.shape(values)} do not match "
                             f"{len(self.times)} times")
        if any(b <= a for a, b in zip(self.times, self.times[1:])):
            raise InputError("PiecewiseLinear: times must be strictly increasing")
        self.values = [tuple(row) for row in table.tolist()]
        super().__init__((), vector_names(name, table.shape[1]), feedthrough=False)

    def outputs(self, t: float, x: Floats, u: Floats) -> Floats:
        times, values = self.times, self.values
        k = bisect.bisect_right(times, t)
        if k == 0:
            return values[0]
        if k == len(times):
            return values[-1]
        w = (t - times[k - 1]) / (times[k] - times[k - 1])
        return tuple(a + w * (b - a) for a, b in zip(values[k - 1], values[k]))


class ReferenceFilter(Block):
    """The third-order filter of eq. 19: ``r_tilde -> (r, dr, ddr)`` with bounded ``ddr``.

    Per channel, ``dddr = f1 (r_tilde - r) - f2 dr - f3 ddr``, i.e. the transfer function
    ``f1 / (s^3 + f3 s^2 + f2 s + f1)``; its states are its outputs, so it has no direct
    feedthrough. With Bessel coefficients for a cutoff ``omega_b``,
    ``r(t) ~= r_tilde(t - t_r)``, ``t_r = 3 pi / (4 omega_b)`` (Remark 1).

    Parameters
    ----------
    coefficients : (f1, f2, f3)
        The coefficients of eq. 19.
    m : int
        Number of channels.
    initial : array (3, m) or (m,), optional
        Initial ``[r, dr, ddr]`` (an ``(m,)`` array: at rest at that ``r``); zero by default.
        A good choice reduces the control action in the transient (Remark 1).

    Inputs ``r_tilde`` (``r_tilde1 ..``); outputs ``r, dr, ddr`` (``r1 .. dr1 .. ddr1 ..``).
    """

    def __init__(self, coefficients: Sequence[float], m: int = 1,
                 initial: Sequence | None = None) -> None:
        f1, f2, f3 = (float(c) for c in coefficients)
        if not (f1 > 0 and f2 > 0 and f3 > 0 and f3 * f2 > f1):
            raise InputError(f"ReferenceFilter: coefficients {coefficients} do not give a "
                             f"stable filter (need f1, f2, f3 > 0 and f2 f3 > f1)")
        self.coefficients, self.m = (f1, f2, f3), int(m)
        super().__init__(vector_names("r_tilde", m),
                         [*vector_names("r", m), *vector_names("dr", m), *vector_names("ddr", m)],
                         feedthrough=False)
        x0 = np.zeros((3, self.m)) if initial is None else np.asarray(initial, dtype=float)
        if x0.shape == (self.m,):
            x0 = np.vstack([x0, np.zeros((2, self.m))])
        if x0.shape != (3, self.m):
            raise InputError(f"ReferenceFilter: initial must have shape (3, {m}) or ({m},)")
        self._x0 = tuple(x0.reshape(-1).tolist())

    def initial_state(self) -> Floats:
        return self._x0

    def outputs(self, t: float, x: Floats, u: Floats) -> Floats:
        return x

    def derivatives(self, t: float, x: Floats, u: Floats) -> Floats:
        f1, f2, f3, m = *self.coefficients, self.m
        r, dr, ddr = x[:m], x[m:2 * m], x[2 * m:]
        jerk = [f1 * (ut - ri) - f2 * dri - f3 * ddri for ut, ri, dri, ddri in zip(u, r, dr, ddr)]
        return [*dr, *ddr, *jerk]


class ReferenceSignal(Block):
    """A reference given by a callable ``reference(t) -> (r, dr, ddr)``.

    Parameters
    ----------
    reference : callable
        Returns three floats or three arrays of shape ``(m,)``, e.g. a
        :class:`fmi_pd.design.references.Reference`.
    m : int
        Number of channels.

    Outputs ``r, dr, ddr`` (``r1 .. dr1 .. ddr1 ..``).

    Examples
    --------
    >>> import math
    >>> ReferenceSignal(lambda t: (math.sin(t), math.cos(t), -math.sin(t))).outputs(0.0, (), ())
    [0.0, 1.0, -0.0]
    """

    def __init__(self, reference: Callable[[float], tuple], m: int = 1) -> None:
        super().__init__((), [*vector_names("r", m), *vector_names("dr", m),
                              *vector_names("ddr", m)], feedthrough=False)
        self.reference, self.m = reference, int(m)

    def outputs(self, t: float, x: Floats, u: Floats) -> Floats:
        r, dr, ddr = self.reference(t)
        if self.m == 1 and not hasattr(r, "__len__"):
            return [float(r), float(dr), float(ddr)]
        return np.concatenate([np.ravel(r), np.ravel(dr), np.ravel(ddr)]).tolist()
