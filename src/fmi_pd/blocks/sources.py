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

from typing import Callable, Sequence

import numpy as np

from fmi_pd.errors import InputError
from fmi_pd.sim.block import Block, Signals, vector_names

__all__ = ["Constant", "Expression", "PiecewiseLinear", "ReferenceFilter", "ReferenceSignal"]


class Constant(Block):
    """Constant outputs.

    Parameters
    ----------
    values : float or sequence of float
    names : sequence of str, optional
        Output names; ``vector_names("y", len(values))`` by default.
    """

    time_only = True

    def __init__(self, values: float | Sequence[float], names: Sequence[str] | None = None) -> None:
        self.values = np.atleast_1d(np.asarray(values, dtype=float)).reshape(-1)
        super().__init__((), names or vector_names("y", len(self.values)), feedthrough=False)
        if len(self.output_names) != len(self.values):
            raise InputError(f"Constant: {len(self.values)} values for "
                             f"{len(self.output_names)} names")

    def outputs(self, t: float, x: Signals, u: Signals) -> Signals:
        return tuple(self.values)

    def outputs_at(self, times: np.ndarray) -> np.ndarray:
        return np.repeat(self.values[:, None], len(times), axis=1)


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
    vectorized : bool
        `function` also takes an array of times and returns one array of values per output
        (a numpy expression), so a whole chunk of the time grid is one call.

    Examples
    --------
    >>> import math
    >>> Expression(lambda t: (math.sin(t), math.cos(t)), ["r", "dr"]).outputs(0.0, (), ())
    (0.0, 1.0)
    """

    time_only = True

    def __init__(self, function: Callable[[float], float | Sequence[float]],
                 names: Sequence[str] = ("y",), *, sample_time: float | None = None,
                 vectorized: bool = False) -> None:
        super().__init__((), names, sample_time=sample_time, feedthrough=False)
        self.function, self.vectorized = function, bool(vectorized)
        self._single = len(self.output_names) == 1

    def outputs(self, t: float, x: Signals, u: Signals) -> Signals:
        y = self.function(t)
        if self._single and np.ndim(y) == 0:
            return (float(y),)
        return tuple(float(v) for v in y)

    def outputs_at(self, times: np.ndarray) -> np.ndarray:
        if self.vectorized:
            y = self.function(times)
            return np.broadcast_to(np.asarray(y, dtype=float).reshape(
                len(self.output_names), -1), (len(self.output_names), len(times)))
        # One call per time, its values made floats by numpy (as float() in outputs()).
        table = np.array([self.function(t) for t in times.tolist()], dtype=float)
        return table.reshape(len(times), -1).T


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

    time_only = True

    def __init__(self, times: Sequence[float], values: Sequence, name: str = "r") -> None:
        self.times = np.asarray(times, dtype=float).reshape(-1)
        table = np.asarray(values, dtype=float)
        table = table.reshape(len(self.times), -1) if table.ndim == 1 else table
        if table.ndim != 2 or table.shape[0] != len(self.times) or len(self.times) < 1:
            raise InputError(f"PiecewiseLinear: values of shape {np.shape(values)} do not match "
                             f"{len(self.times)} times")
        if np.any(np.diff(self.times) <= 0):
            raise InputError("PiecewiseLinear: times must be strictly increasing")
        self.values = table
        super().__init__((), vector_names(name, table.shape[1]), feedthrough=False)

    def outputs(self, t: float, x: Signals, u: Signals) -> Signals:
        return tuple(self.outputs_at(np.array([float(t)]))[:, 0].tolist())

    def outputs_at(self, times: np.ndarray) -> np.ndarray:
        """``a + w (b - a)`` between the breakpoints around each time, held outside."""
        k = np.searchsorted(self.times, times, side="right")
        inner = np.clip(k, 1, len(self.times) - 1)
        t0, t1 = self.times[inner - 1], self.times[inner]
        a, b = self.values[inner - 1], self.values[inner]
        w = ((times - t0) / (t1 - t0))[:, None] if len(self.times) > 1 else \
            np.zeros((len(times), 1))
        y = a + w * (b - a)
        y[k == 0] = self.values[0]
        y[k == len(self.times)] = self.values[-1]
        return y.T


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

    def initial_state(self) -> Sequence[float]:
        return self._x0

    def outputs(self, t: float, x: Signals, u: Signals) -> Signals:
        return x

    def derivatives(self, t: float, x: Signals, u: Signals) -> Signals:
        f1, f2, f3, m = *self.coefficients, self.m
        r, dr, ddr = x[:m], x[m:2 * m], x[2 * m:]
        jerk = f1 * (np.asarray(u) - r) - f2 * dr - f3 * ddr
        return np.concatenate([dr, ddr, jerk])


class ReferenceSignal(Block):
    """A reference given by a callable ``reference(t) -> (r, dr, ddr)``.

    Parameters
    ----------
    reference : callable
        Returns three floats or three arrays of shape ``(m,)``, e.g. a
        :class:`fmi_pd.design.references.Reference`, whose ``evaluate(times)`` (arrays of
        shape ``(len(times), m)``) then serves whole chunks of the time grid at once.
    m : int
        Number of channels.

    Outputs ``r, dr, ddr`` (``r1 .. dr1 .. ddr1 ..``).

    Examples
    --------
    >>> import math
    >>> ReferenceSignal(lambda t: (math.sin(t), math.cos(t), -math.sin(t))).outputs(0.0, (), ())
    (0.0, 1.0, -0.0)
    """

    time_only = True

    def __init__(self, reference: Callable[[float], tuple], m: int = 1) -> None:
        super().__init__((), [*vector_names("r", m), *vector_names("dr", m),
                              *vector_names("ddr", m)], feedthrough=False)
        self.reference, self.m = reference, int(m)

    def outputs(self, t: float, x: Signals, u: Signals) -> Signals:
        r, dr, ddr = self.reference(t)
        return tuple(np.concatenate([np.ravel(r), np.ravel(dr), np.ravel(ddr)]).tolist())

    def outputs_at(self, times: np.ndarray) -> np.ndarray:
        evaluate = getattr(self.reference, "evaluate", None)
        if evaluate is None:
            return np.array([self.outputs(t, (), ()) for t in times.tolist()]).T
        sample = evaluate(times)
        return np.concatenate([np.asarray(sample.r).reshape(len(times), -1).T,
                               np.asarray(sample.dr).reshape(len(times), -1).T,
                               np.asarray(sample.ddr).reshape(len(times), -1).T])
