"""The one interface of every block of a co-simulation loop (python-control style).

Every block, a Python block or an FMU (:class:`~fmi_pd.sim.fmu_block.FMUBlock`), is a
:class:`Block`: named scalar inputs and outputs, a sample time, its direct feedthrough, the
number of continuous states the master integrates for it, and :meth:`Block.runner`, which
makes the object that drives it through one run (:mod:`fmi_pd.sim.runners`). The master
(:mod:`fmi_pd.sim.stepper`) talks to runners only, never asks what kind a block is.

A run advances ``N`` parameter points in lockstep (a batch; a single run is ``N = 1``), so a
Python block computes on arrays with the batch axis last: every input, state and output is a
numpy array of shape ``(N,)``, one value per point. A block has at most three callbacks, all
with the signature ``(t, x, u)``: the time (a float, the same for every point), the block's
states ``x`` (a sequence of ``(N,)`` arrays, started by :meth:`Block.initial_state`) and its
inputs ``u`` (a sequence of ``(N,)`` arrays in the order of :attr:`Block.input_names`)::

    outputs(t, x, u)      -> y         every block
    derivatives(t, x, u)  -> dx/dt     continuous blocks with states (integrated by the master)
    update(t, x, u)       -> x_next    sampled blocks with states (at each sample hit)

Each returns one value per output (or state): an ``(N,)`` array, or a number for every point;
a ``(k, N)`` array is the fastest. Written with numpy's elementwise arithmetic, a block reads
like its equation and serves every batch size; it must compute each point from that point's
values only, so that a point's result does not depend on the batch it runs in.

A block is *continuous* (``sample_time=None``: evaluated at every master step, and at every
stage of the master's integrator when something integrated depends on it) or *sampled*
(``sample_time=T``, an integer multiple of the master step: evaluated at ``t0 + k T`` only,
outputs held in between). Its states are continuous states in the first case, discrete
states in the second. ``feedthrough`` says which inputs ``outputs`` reads (``True``: all,
``False``: none, or a set of input names); the master orders blocks by it. A block whose
outputs depend on time only (:attr:`Block.time_only`: no inputs, no states) is evaluated on
whole chunks of the time grid at once by :meth:`Block.outputs_at`.

Example
-------
A first-order lag ``tau dx/dt = u - x``, ``y = x``:

>>> import numpy as np
>>> class Lag(Block):
...     def __init__(self, tau):
...         super().__init__(["u"], ["y"], feedthrough=False)
...         self.tau = tau
...     def initial_state(self):
...         return (0.0,)
...     def outputs(self, t, x, u):
...         return (x[0],)
...     def derivatives(self, t, x, u):
...         return ((u[0] - x[0]) / self.tau,)
>>> Lag(0.1).derivatives(0.0, (np.array([2.0, 0.0]),), (np.array([1.0, 1.0]),))
(array([-10.,  10.]),)
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable, Iterable, Sequence

import numpy as np

from fmi_pd.errors import InputError
from fmi_pd.sim.runners import PythonRunner, TimeTableRunner

if TYPE_CHECKING:  # pragma: no cover
    from fmi_pd.sim.runners import Runner
    from fmi_pd.sim.stepper import Stepper

__all__ = ["Block", "FunctionBlock", "Signals", "vector_names", "check_name"]

#: The type of ``x``, ``u`` and the returned values of the callbacks: one ``(N,)`` array (or
#: a number) per port or state.
Signals = Sequence[Any]


def vector_names(base: str, m: int) -> list[str]:
    """Port names of an ``m``-vector: ``[base]`` for ``m == 1``, else ``base1 .. base<m>``.

    This is how the plant FMUs name their variables (``y``, ``dy``; ``beta1 .. beta3``).

    >>> vector_names("u", 1), vector_names("u", 3)
    (['u'], ['u1', 'u2', 'u3'])
    """
    if m < 1:
        raise InputError(f"{base}: vector size must be >= 1, got {m}")
    return [base] if m == 1 else [f"{base}{i}" for i in range(1, m + 1)]


def check_name(name: str, what: str) -> str:
    """`name` if it can be a block or port name: non-empty, no ``.``, ``,``, quote or newline."""
    if not isinstance(name, str) or not name or any(c in name for c in '.,"\n\r'):
        raise InputError(f"{what} {name!r}: must be a non-empty string without . , \" or newline")
    return name


class Block:
    """Base class of the blocks of a :class:`~fmi_pd.sim.loop.Loop`.

    Parameters
    ----------
    input_names, output_names : sequence of str
        Scalar ports, in the order of ``u`` and of the returned ``y``.
    sample_time : float or None
        ``None``: continuous. ``T > 0``: sampled at ``t0 + k T`` (a multiple of the master
        step), outputs held between samples (a zero-order hold on the outputs).
    feedthrough : bool or iterable of str
        The inputs that :meth:`outputs` reads directly (``True``: all).

    Notes
    -----
    Subclasses override :meth:`outputs` and, when they have states, :meth:`initial_state`
    and :meth:`derivatives` (continuous) or :meth:`update` (sampled). A block must not keep
    run-dependent data in attributes, except what :meth:`start` resets, so that a loop can
    be run again and give the same result. A block driven otherwise (an FMU) overrides
    :meth:`runner` and the structural methods instead.
    """

    #: Whether every input must be connected (an FMU's unconnected inputs keep their start).
    inputs_required: bool = True
    #: Whether the outputs depend on time only (no inputs, no states): then the master calls
    #: :meth:`outputs_at` on chunks of the time grid instead of :meth:`outputs` at each step.
    time_only: bool = False

    def __init__(self, input_names: Iterable[str] = (), output_names: Iterable[str] = (), *,
                 sample_time: float | None = None,
                 feedthrough: bool | Iterable[str] = True) -> None:
        self.input_names: tuple[str, ...] = tuple(input_names)
        self.output_names: tuple[str, ...] = tuple(output_names)
        self.sample_time = sample_time
        self.feedthrough = feedthrough if isinstance(feedthrough, bool) else frozenset(feedthrough)

    # -- structure ------------------------------------------------------------------
    def feedthrough_inputs(self) -> frozenset[str]:
        """The inputs that the outputs depend on directly (used to order the blocks)."""
        if self.feedthrough is True:
            return frozenset(self.input_names)
        if self.feedthrough is False:
            return frozenset()
        unknown = set(self.feedthrough) - set(self.input_names)
        if unknown:
            raise InputError(f"{type(self).__name__}: feedthrough names unknown inputs "
                             f"{sorted(unknown)}")
        return frozenset(self.feedthrough)

    def initial_state(self) -> Sequence[float]:
        """The initial state ``x(t0)``, the same for every point (empty: no states)."""
        return ()

    def continuous_states(self) -> int:
        """How many continuous states the master integrates for this block."""
        return len(self.initial_state()) if self.sample_time is None else 0

    @property
    def continuous(self) -> bool:
        """Whether the outputs are re-evaluated at the master's integrator stages (a
        continuous block; not a sampled one, nor an FMU that steps itself)."""
        return self.sample_time is None

    def runner(self, stepper: Stepper, name: str, k: int | None,
               states: tuple[int, int] | None) -> Runner:
        """What drives this block through one run (:class:`~fmi_pd.sim.runners.PythonRunner`,
        or :class:`~fmi_pd.sim.runners.TimeTableRunner` for a :attr:`time_only` block).

        Parameters
        ----------
        stepper : Stepper
            The run: its signal matrix, state matrix and slots.
        name : str
            The block's name in the loop.
        k : int or None
            The sample period in master steps (None: every step).
        states : (int, int) or None
            The block's rows of the state matrix (None: no continuous states).
        """
        if self.time_only and k is None:
            return TimeTableRunner(stepper, name, self)
        return PythonRunner(stepper, name, self, k, states)

    def close(self) -> None:
        """Free what the block holds between runs (nothing, for a Python block)."""

    # -- run ------------------------------------------------------------------------
    def start(self, t0: float, h: float) -> None:
        """Called at the start of every run with the master's grid ``t = t0 + n h``.

        Reset anything a run changes (a random generator, say) and check the grid.
        """

    def outputs(self, t: float, x: Signals, u: Signals) -> Signals:
        """The outputs ``y(t)`` from the states ``x`` and the inputs ``u``."""
        raise NotImplementedError(f"{type(self).__name__}.outputs")

    def outputs_at(self, times: np.ndarray) -> np.ndarray:
        """A :attr:`time_only` block's outputs at every time of `times`: ``(k, len(times))``."""
        raise NotImplementedError(f"{type(self).__name__}.outputs_at")

    def derivatives(self, t: float, x: Signals, u: Signals) -> Signals:
        """``dx/dt`` of a continuous block's states."""
        raise NotImplementedError(f"{type(self).__name__} has states but no derivatives()")

    def update(self, t: float, x: Signals, u: Signals) -> Signals:
        """A sampled block's state at its next sample hit (default: unchanged)."""
        return x

    def __repr__(self) -> str:
        kind = "continuous" if self.sample_time is None else f"sampled T={self.sample_time:g}"
        return (f"{type(self).__name__}(inputs={list(self.input_names)}, "
                f"outputs={list(self.output_names)}, {kind})")


class FunctionBlock(Block):
    """A stateless block from a function ``f(t, u) -> y``.

    Parameters
    ----------
    function : callable
        ``function(t, u)`` with ``u`` the inputs (a sequence of ``(N,)`` arrays), returning
        the outputs (a sequence of ``(N,)`` arrays or numbers; a single one is accepted for
        one output).
    input_names, output_names : sequence of str
    sample_time, feedthrough
        As for :class:`Block`.

    Examples
    --------
    >>> FunctionBlock(lambda t, u: u[0] + u[1], ["a", "b"], ["s"]).outputs(0.0, (), (1.0, 2.0))
    (3.0,)
    """

    def __init__(self, function: Callable[[float, Signals], Any],
                 input_names: Iterable[str], output_names: Iterable[str], *,
                 sample_time: float | None = None,
                 feedthrough: bool | Iterable[str] = True) -> None:
        super().__init__(input_names, output_names, sample_time=sample_time,
                         feedthrough=feedthrough)
        self.function = function

    def outputs(self, t: float, x: Signals, u: Signals) -> Signals:
        y = self.function(t, u)
        if len(self.output_names) == 1 and not isinstance(y, (tuple, list)):
            return (y,)  # one output: the function gave its value (an array or a number)
        return y
