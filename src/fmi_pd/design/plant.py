"""The plant interface of the design code: ``ddy = F(t, y, dy, p) u + f(t, y, dy, d, p)`` (eq. 1).

The design functions only ever evaluate ``F`` and ``f``. :class:`Plant` is the interface they
use; :func:`plant_from_callables` wraps plain Python functions (analytic models, tests), and an
FMU-backed plant (which probes a Model Exchange FMU for ``F`` and ``f``) implements the same
class.

Batched evaluation (``F_many``, ``f_many``) takes ``N`` points at once; the base class loops
over :meth:`Plant.F` and :meth:`Plant.f`, and :func:`plant_from_callables` passes whole arrays
to callables declared ``vectorized=True``.

Example
-------
>>> import numpy as np
>>> from fmi_pd.design.boxes import parameter_box
>>> agv = plant_from_callables(
...     F=lambda t, y, dy, p: np.array([[1.0]]),
...     f=lambda t, y, dy, d, p: np.array([-p[0] * dy[0] + d[0]]),
...     m=1, r=1,
...     box=parameter_box({"K": (0.5, 3.5)}),
...     disturbance=parameter_box({"d": (-1.0, 1.0)}),
... )
>>> agv.f(0.0, np.zeros(1), np.ones(1), np.zeros(1), np.array([2.0])).tolist()
[-2.0]
"""

from __future__ import annotations

import abc
from collections.abc import Callable

import numpy as np

from fmi_pd.design.boxes import ParameterBox, empty_box
from fmi_pd.errors import InputError

__all__ = ["Plant", "CallablePlant", "plant_from_callables"]

FFunction = Callable[[float, np.ndarray, np.ndarray, np.ndarray], np.ndarray]
fFunction = Callable[[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray]


class Plant(abc.ABC):
    """A plant of the form of eq. 1 with ``m`` outputs and ``r`` inputs.

    Subclasses set ``m``, ``r``, ``box`` (the uncertain parameters ``p``), ``disturbance``
    (the box ``D`` of ``d``; empty if there is none) and ``name``, and implement :meth:`F` and
    :meth:`f`. They may override :meth:`F_many` and :meth:`f_many` with faster batched code.

    A plant may also take further named ``variables`` that a design region samples
    (:class:`~fmi_pd.design.positivity.StateRegion`): their values follow the box
    parameters in ``p``.
    """

    m: int
    r: int
    box: ParameterBox
    disturbance: ParameterBox
    name: str
    variables: tuple[str, ...] = ()

    @abc.abstractmethod
    def F(self, t: float, y: np.ndarray, dy: np.ndarray, p: np.ndarray) -> np.ndarray:
        """The input matrix ``F(t, y, dy, p)`` of eq. 1, shape ``(m, r)``."""

    @abc.abstractmethod
    def f(
        self, t: float, y: np.ndarray, dy: np.ndarray, d: np.ndarray, p: np.ndarray
    ) -> np.ndarray:
        """The drift ``f(t, y, dy, d, p)`` of eq. 1, shape ``(m,)``."""

    def F_many(
        self, t: np.ndarray, y: np.ndarray, dy: np.ndarray, p: np.ndarray
    ) -> np.ndarray:
        """``F`` at ``N`` points: ``t (N,)``, ``y, dy (N, m)``, ``p (N, mu)`` -> ``(N, m, r)``."""
        return np.stack([self.F(t[i], y[i], dy[i], p[i]) for i in range(len(t))])

    def f_many(
        self, t: np.ndarray, y: np.ndarray, dy: np.ndarray, d: np.ndarray, p: np.ndarray
    ) -> np.ndarray:
        """``f`` at ``N`` points (``d (N, h)``) -> ``(N, m)``."""
        return np.stack([self.f(t[i], y[i], dy[i], d[i], p[i]) for i in range(len(t))])


class CallablePlant(Plant):
    """A :class:`Plant` given by two Python callables (see :func:`plant_from_callables`)."""

    def __init__(
        self,
        F: FFunction,
        f: fFunction,
        m: int,
        r: int,
        box: ParameterBox,
        disturbance: ParameterBox,
        vectorized: bool,
        name: str,
    ) -> None:
        self._F, self._f = F, f
        self.m, self.r = int(m), int(r)
        self.box, self.disturbance = box, disturbance
        self.vectorized = bool(vectorized)
        self.name = name

    def F(self, t: float, y: np.ndarray, dy: np.ndarray, p: np.ndarray) -> np.ndarray:
        if self.vectorized:
            return self.F_many(
                np.atleast_1d(float(t)), np.atleast_2d(y), np.atleast_2d(dy),
                np.reshape(p, (1, -1)),
            )[0]
        return _shaped(self._F(t, y, dy, p), (self.m, self.r), "F")

    def f(
        self, t: float, y: np.ndarray, dy: np.ndarray, d: np.ndarray, p: np.ndarray
    ) -> np.ndarray:
        if self.vectorized:
            return self.f_many(
                np.atleast_1d(float(t)), np.atleast_2d(y), np.atleast_2d(dy),
                np.reshape(d, (1, -1)), np.reshape(p, (1, -1)),
            )[0]
        return _shaped(self._f(t, y, dy, d, p), (self.m,), "f")

    def F_many(
        self, t: np.ndarray, y: np.ndarray, dy: np.ndarray, p: np.ndarray
    ) -> np.ndarray:
        if not self.vectorized:
            return super().F_many(t, y, dy, p)
        return _shaped(self._F(t, y, dy, p), (len(t), self.m, self.r), "F")

    def f_many(
        self, t: np.ndarray, y: np.ndarray, dy: np.ndarray, d: np.ndarray, p: np.ndarray
    ) -> np.ndarray:
        if not self.vectorized:
            return super().f_many(t, y, dy, d, p)
        return _shaped(self._f(t, y, dy, d, p), (len(t), self.m), "f")

    def __repr__(self) -> str:
        return f"CallablePlant({self.name!r}, m={self.m}, r={self.r}, box={self.box!r})"


def plant_from_callables(
    F: FFunction,
    f: fFunction,
    m: int,
    r: int,
    *,
    box: ParameterBox | None = None,
    disturbance: ParameterBox | None = None,
    vectorized: bool = False,
    name: str = "plant",
) -> CallablePlant:
    """Make a :class:`Plant` of eq. 1 from ``F`` and ``f`` callables.

    Parameters
    ----------
    F : callable
        ``F(t, y, dy, p)`` returning the ``(m, r)`` input matrix. With ``vectorized=True`` it
        receives ``t (N,)``, ``y, dy (N, m)``, ``p (N, mu)`` and returns ``(N, m, r)``.
    f : callable
        ``f(t, y, dy, d, p)`` returning the ``(m,)`` drift (``(N, m)`` when vectorised).
    m, r : int
        Number of outputs ``y`` and inputs ``u``.
    box : ParameterBox, optional
        Box of the uncertain parameters ``p`` (Lemma 2); empty if omitted.
    disturbance : ParameterBox, optional
        Box ``D`` of the disturbance ``d``; empty if omitted (``d`` is then ``shape (0,)``).
    vectorized : bool
        Whether ``F`` and ``f`` accept batches (much faster majorant curves).
    name : str
        A label used in reports.
    """
    if int(m) < 1 or int(r) < 1:
        raise InputError(f"plant: m and r must be >= 1, got m={m}, r={r}")
    return CallablePlant(
        F, f, m, r, box or empty_box(), disturbance or empty_box(), vectorized, name
    )


def _shaped(value: np.ndarray, shape: tuple[int, ...], field: str) -> np.ndarray:
    """``value`` as a float array of ``shape``; a one-line error naming ``field`` otherwise."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        if arr.size != int(np.prod(shape)):
            raise InputError(f"{field}: returned shape {arr.shape}, expected {shape}")
        arr = arr.reshape(shape)
    return arr

