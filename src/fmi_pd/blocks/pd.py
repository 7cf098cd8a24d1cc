"""The paper's control laws: the PD law of eq. 18 and the linearizing law of eq. 47.

``u = G (2 a^2 e + 2 a de) + u_c``, ``e = r - y``, ``de = dr - dy`` (eq. 18), where ``G`` is

* a constant: a number (``g I``, Remark 6 (i)) or a matrix (eqs. 62, 63, 66);
* a function of plant outputs, a :class:`GainSchedule`: :class:`JacobianTransposeGain`
  ``g J^T(beta)`` (eq. 64) and :class:`JacobianInverseGain` ``g J^{-1}(beta)`` (eq. 65),
  reading the Jacobian entries ``J11 .. Jmm`` that the robot FMUs output (eq. 61).

``u_c`` is an optional compensation input, e.g. the gravity torques the robot FMU outputs
(laws 70-72) or a nominal-model term.
"""

from __future__ import annotations

from typing import Any, Callable, Protocol, Sequence, Union

import numpy as np

from fmi_pd.blocks.arrays import matmul, solve
from fmi_pd.design.synthesis import GainForm
from fmi_pd.errors import InputError
from fmi_pd.sim.block import Block, Signals, vector_names

__all__ = [
    "GainSchedule",
    "jacobian_names",
    "JacobianTransposeGain",
    "JacobianInverseGain",
    "FunctionGain",
    "PDLaw",
    "ModelCompensation",
    "LinearizingLaw",
]


class GainSchedule(Protocol):
    """A gain ``G(t, z)`` computed from some signals ``z`` at each evaluation.

    Attributes
    ----------
    input_names : tuple of str
        The signals ``z`` it reads (they become inputs of the control block).
    shape : (int, int)
        ``(r, m)``: ``r`` controls from ``m`` errors.
    """

    input_names: tuple[str, ...]
    shape: tuple[int, int]

    def __call__(self, t: float, z: np.ndarray) -> np.ndarray:
        """``G`` at time `t` from the values `z` of :attr:`input_names` (one point)."""

    def apply(self, t: float, z: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``G v`` of every point: `z` the rows of :attr:`input_names` ``(k, N)``, `v` ``(m, N)``;
        returns ``(r, N)``."""


def jacobian_names(m: int, name: str = "J") -> list[str]:
    """``J11, J12, .., Jmm`` (row-major), the names of the FMUs' Jacobian outputs; from
    ``m = 10`` on ``J1_1, .., Jm_m`` (``J1`` + ``11`` and ``J11`` + ``1`` would both be
    ``J111``)."""
    sep = "_" if m >= 10 else ""
    return [f"{name}{i}{sep}{j}" for i in range(1, m + 1) for j in range(1, m + 1)]


class JacobianTransposeGain:
    """``G = g J^T(beta)`` of Remark 6 (ii) and eq. 64, from the inputs ``J11 .. Jmm``."""

    def __init__(self, g: float, m: int = 3, name: str = "J") -> None:
        self.g, self.m = float(g), int(m)
        self.input_names, self.shape = tuple(jacobian_names(m, name)), (self.m, self.m)

    def __call__(self, t: float, z: np.ndarray) -> np.ndarray:
        return self.g * z.reshape(self.m, self.m).T

    def apply(self, t: float, z: np.ndarray, v: np.ndarray) -> np.ndarray:
        J = z.reshape(self.m, self.m, -1)  # J[i, j] of every point
        return self.g * sum(J[i] * v[i] for i in range(self.m))  # g J^T v


class JacobianInverseGain:
    """``G = g J^{-1}(beta)`` of eq. 65, from the inputs ``J11 .. Jmm``."""

    def __init__(self, g: float, m: int = 3, name: str = "J") -> None:
        self.g, self.m = float(g), int(m)
        self.input_names, self.shape = tuple(jacobian_names(m, name)), (self.m, self.m)

    def __call__(self, t: float, z: np.ndarray) -> np.ndarray:
        return self.g * np.linalg.inv(z.reshape(self.m, self.m))

    def apply(self, t: float, z: np.ndarray, v: np.ndarray) -> np.ndarray:
        return self.g * solve(z.reshape(self.m, self.m, -1), v)  # g J^-1 v


class FunctionGain:
    """A :class:`GainSchedule` from a function ``G(t, z) -> (r, m)`` of named signals ``z``.

    Parameters
    ----------
    function : callable
        ``function(t, z)`` with ``z`` the values of `input_names` as an array.
    input_names : sequence of str
        The signals it reads (e.g. plant outputs).
    shape : (int, int)
        The shape of ``G``.
    """

    def __init__(self, function: Callable[[float, np.ndarray], np.ndarray],
                 input_names: Sequence[str], shape: tuple[int, int]) -> None:
        self.function, self.input_names = function, tuple(input_names)
        self.shape = (int(shape[0]), int(shape[1]))

    def __call__(self, t: float, z: np.ndarray) -> np.ndarray:
        return np.asarray(self.function(t, z), dtype=float).reshape(self.shape)

    def apply(self, t: float, z: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.stack([self(t, z[:, i]) @ v[:, i] for i in range(v.shape[1])], axis=1)


Gain = Union[float, Sequence[Sequence[float]], np.ndarray, GainSchedule, GainForm]


def _from_form(form: GainForm, m: int) -> np.ndarray | GainSchedule:
    """The PD law's gain of a design's gain form: its matrix, or the schedule that computes
    ``g J^T`` / ``g J^-1`` from the plant's Jacobian outputs."""
    if form.kind == "constant":
        return form.scale * np.asarray(form.constant, dtype=float)
    if form.kind == "jacobian_transpose":
        return JacobianTransposeGain(form.scale, m=m)
    if form.kind == "jacobian_inverse":
        return JacobianInverseGain(form.scale, m=m)
    raise InputError(f"PDLaw: the gain {form.name} is a function of the plant's state, which "
                     f"the PD law cannot compute from its inputs")


class PDLaw(Block):
    """The robust PD law of eq. 18: ``u = G (2 a^2 e + 2 a de) + u_c``.

    Parameters
    ----------
    a : float
        The design parameter (Theorems 1, 2: ``||e|| <= rho_1 / a``).
    G : float, matrix (r, m), GainSchedule or GainForm
        The gain satisfying the positivity condition (2). A number means ``G I``; a design's
        :class:`~fmi_pd.design.synthesis.GainForm` (``form.scaled(g)``) is its matrix, or
        ``g J^T`` / ``g J^-1`` of the inputs ``J11 .. Jmm``.
    m : int
        Number of tracked outputs (ignored when `G` is a matrix or schedule).
    compensation : bool
        Add the inputs ``uc`` (``uc1 .. ucr``) to ``u``. For the robot's gravity torques
        connect its ``ug`` outputs here: the paper's ``- u_g`` (laws 70-72) is ``+ ug``.
    sample_time : float, optional
        Run the law as a sampled controller (outputs held between samples).

    Notes
    -----
    Inputs, in order: ``r, dr, y, dy`` (each an m-vector), then the schedule's inputs (e.g.
    ``J11 .. J33``), then ``uc``. Outputs: ``u`` (r-vector), ``e``, ``de`` (m-vectors).
    A real derivative (Remark 12) is a :class:`~fmi_pd.blocks.signals.RealDerivative` on ``y``
    feeding ``dy``.

    Examples
    --------
    >>> pd = PDLaw(a=5.0, G=3.0)                   # Application 4, eq. 78
    >>> pd.input_names, pd.output_names
    (('r', 'dr', 'y', 'dy'), ('u', 'e', 'de'))
    >>> pd.outputs(0.0, (), (1.0, 0.0, 0.0, 0.0))  # u = 3 * 2 * 25 * 1
    (150.0, 1.0, 0.0)
    >>> import numpy as np                         # two points at once
    >>> pd.outputs(0.0, (), np.array([[1.0, 2.0], [0.0, 0.0], [0.0, 1.0], [0.0, 0.0]]))[0]
    array([150., 150.])
    """

    def __init__(self, a: float, G: Gain = 1.0, m: int = 1, *, compensation: bool = False,
                 sample_time: float | None = None) -> None:
        if not a > 0:
            raise InputError(f"PDLaw: a must be > 0, got {a}")
        self.a, self.compensation = float(a), bool(compensation)
        if isinstance(G, GainForm):
            G = _from_form(G, m)
        self.schedule: GainSchedule | None = None
        self.matrix: np.ndarray | None = None
        if hasattr(G, "input_names") and callable(G):
            self.schedule = G
            r, m = G.shape
            extra = tuple(G.input_names)
        elif callable(G):
            raise InputError("PDLaw: a gain function must say what it reads: wrap it as "
                             "FunctionGain(function, input_names, shape)")
        elif np.ndim(G) == 0:
            r, extra = int(m), ()
            self.matrix = float(G) * np.eye(r)
        else:
            self.matrix = np.atleast_2d(np.asarray(G, dtype=float))
            (r, m), extra = self.matrix.shape, ()
        self.m, self.r = int(m), int(r)
        self.scalar = self.m == 1 and self.r == 1 and self.schedule is None
        self._g = float(self.matrix[0, 0]) if self.scalar else 0.0
        self._k1, self._k2 = 2.0 * self.a, 2.0 * self.a * self.a
        names = [*vector_names("r", self.m), *vector_names("dr", self.m),
                 *vector_names("y", self.m), *vector_names("dy", self.m), *extra]
        if self.compensation:
            names += vector_names("uc", self.r)
        super().__init__(names, [*vector_names("u", self.r), *vector_names("e", self.m),
                                 *vector_names("de", self.m)], sample_time=sample_time)
        m4 = 4 * self.m
        self._z = slice(m4, m4 + len(extra))
        self._uc = slice(m4 + len(extra), m4 + len(extra) + self.r)

    def gain(self, t: float, z: np.ndarray) -> np.ndarray:
        """``G`` at time `t` given the schedule inputs `z`."""
        return self.schedule(t, z) if self.schedule is not None else self.matrix

    def outputs(self, t: float, x: Signals, u: Signals) -> Signals:
        if self.scalar:  # one channel, the common case of the appendix
            e, de = u[0] - u[2], u[1] - u[3]
            v = self._k2 * e + self._k1 * de
            if self._g != 1.0:  # G = 1: 1 * v is v exactly
                v = self._g * v
            return (v + u[4] if self.compensation else v, e, de)
        w, m = np.asarray(u, dtype=float), self.m
        one = w.ndim == 1  # a single point given as floats (a direct call)
        if one:
            w = w[:, None]
        e, de = w[:m] - w[2 * m:3 * m], w[m:2 * m] - w[3 * m:4 * m]
        v = self._k2 * e + self._k1 * de
        v = matmul(self.matrix, v) if self.schedule is None else \
            self.schedule.apply(t, w[self._z], v)
        if self.compensation:
            v = v + w[self._uc]
        y = np.concatenate([v, e, de])
        return y[:, 0].tolist() if one else y


class ModelCompensation(Block):
    """Nominal-model compensation (after eq. 18): ``u_c = F^+ (ddr - f)``, ``F^+ = F^T (F F^T)^-1``.

    ``F`` and ``f`` are evaluated at ``zeta = [y, dy]`` (the measured outputs) with the
    nominal parameters; connect ``uc`` to a :class:`PDLaw` with ``compensation=True``. With
    ``zeta = [r, dr]`` instead, connect the reference to the ``y``, ``dy`` inputs.

    Parameters
    ----------
    F : matrix (m, r) or callable
        The nominal input matrix, or ``F(t, y, dy) -> (m, r)``.
    f : callable
        The nominal ``f(t, y, dy) -> (m,)`` (with the nominal disturbance).
    m : int
        Number of outputs.
    r : int, optional
        Number of controls (the columns of `F`; needed when `F` is a callable).

    Inputs ``ddr, y, dy``; outputs ``uc``.
    """

    def __init__(self, F: np.ndarray | Callable, f: Callable, m: int = 1,
                 r: int | None = None) -> None:
        self.F, self.f, self.m = F, f, int(m)
        if not callable(F):
            F = np.atleast_2d(np.asarray(F, dtype=float))
            self._pinv, r = np.linalg.pinv(F), F.shape[1]
        self.r = int(r if r is not None else m)
        super().__init__([*vector_names("ddr", m), *vector_names("y", m), *vector_names("dy", m)],
                         vector_names("uc", self.r))

    def outputs(self, t: float, x: Signals, u: Signals) -> Signals:
        w, m = np.asarray(u, dtype=float), self.m
        ddr, y, dy = w[:m], w[m:2 * m], w[2 * m:]
        return _pseudo_inverse_times(self, t, y, dy, ddr - _nominal_f(self.f, t, y, dy))


def _nominal_f(f: Callable, t: float, y: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """The nominal ``f(t, y, dy)`` (a function of one point's vectors) of every point."""
    return np.stack([np.ravel(f(t, y[:, i], dy[:, i])) for i in range(y.shape[1])], axis=1)


def _pseudo_inverse_times(law: Any, t: float, y: np.ndarray, dy: np.ndarray,
                          w: np.ndarray) -> np.ndarray:
    """``F^+ w`` of every point: the law's constant pseudo-inverse, or ``F(t, y, dy)``'s."""
    if not callable(law.F):
        return matmul(law._pinv, w)
    return np.stack([np.linalg.pinv(np.atleast_2d(law.F(t, y[:, i], dy[:, i]))) @ w[:, i]
                     for i in range(w.shape[1])], axis=1)


class LinearizingLaw(Block):
    """The linearizing law of eq. 47 (Remark 5): ``u = F^+ (h 2 a^2 e + h 2 a de + ddr - f)``.

    With exact ``F`` and ``f = f(t, y, dy)`` the error obeys eq. 48: a Butterworth-like
    second-order system driven only by ``-d``.

    Parameters
    ----------
    a : float
        Design parameter.
    F : matrix (m, r) or callable
        The nominal input matrix, or ``F(t, y, dy) -> (m, r)``; its pseudo-inverse
        ``F^T (F F^T)^{-1}`` is used.
    f : callable
        The nominal ``f(t, y, dy) -> (m,)`` (without the disturbance).
    h : float
        The gain ``h >= 1`` of eq. 47.
    m : int
        Number of tracked outputs.

    Inputs ``r, dr, ddr, y, dy``; outputs ``u, e, de``.
    """

    def __init__(self, a: float, F: np.ndarray | Callable, f: Callable, *, h: float = 1.0,
                 m: int = 1, r: int | None = None, sample_time: float | None = None) -> None:
        self.a, self.h, self.m, self.F, self.f = float(a), float(h), int(m), F, f
        if not callable(F):
            F = np.atleast_2d(np.asarray(F, dtype=float))
            self._pinv = np.linalg.pinv(F)
            r = F.shape[1]
        self.r = int(r if r is not None else m)
        super().__init__([*vector_names("r", m), *vector_names("dr", m), *vector_names("ddr", m),
                          *vector_names("y", m), *vector_names("dy", m)],
                         [*vector_names("u", self.r), *vector_names("e", m),
                          *vector_names("de", m)], sample_time=sample_time)

    def outputs(self, t: float, x: Signals, u: Signals) -> Signals:
        w, m = np.asarray(u, dtype=float), self.m
        r, dr, ddr, y, dy = (w[i * m:(i + 1) * m] for i in range(5))
        e, de = r - y, dr - dy
        w = (self.h * 2.0 * self.a ** 2 * e + self.h * 2.0 * self.a * de + ddr
             - _nominal_f(self.f, t, y, dy))
        return np.concatenate([_pseudo_inverse_times(self, t, y, dy, w), e, de])
