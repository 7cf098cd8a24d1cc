"""What drives one block through one run: the :class:`Runner` protocol and the Python blocks'.

The stepper (:mod:`fmi_pd.sim.stepper`) calls a runner's methods at the phases of a step
(see :mod:`fmi_pd.sim.loop`); which phases a runner takes part in, it says itself
(:attr:`Runner.model_exchange`, :attr:`Runner.co_simulation`, :attr:`Runner.updates`).

A runner tags every error it catches with its block's name (:class:`BlockError`), so the
stepper knows where a run failed without looking at the traceback (libcosim does the same
with the name of the simulator where a failure was caught).
"""

from __future__ import annotations

from operator import itemgetter
from typing import TYPE_CHECKING, Any, Callable, Sequence

from fmi_pd.errors import FmiPdError, InputError

if TYPE_CHECKING:  # pragma: no cover
    from fmi_pd.sim.block import Block
    from fmi_pd.sim.stepper import Stepper

__all__ = ["Runner", "PythonRunner", "BlockError", "getter"]


class BlockError(FmiPdError):
    """An error caught while driving block :attr:`block`; :attr:`cause` is the original.

    Attributes
    ----------
    block : str
    cause : BaseException
    """

    def __init__(self, block: str, cause: BaseException) -> None:
        self.block, self.cause = block, cause
        super().__init__(str(cause))


def getter(slots: Sequence[int]) -> Callable[[Any], tuple]:
    """A function of the signal vector returning the values at `slots` as a tuple of floats."""
    if len(slots) == 0:
        return lambda values: ()
    if len(slots) == 1:
        slot = slots[0]
        return lambda values: (values[slot],)
    return itemgetter(*slots)


class Runner:
    """The per-run driver of one block; the stepper calls these methods.

    Attributes
    ----------
    name : str
        The block's name (the tag of its errors).
    k : int or None
        Sample period in master steps (None: every step).
    states : (int, int) or None
        The block's slice of the stepper's state vector.
    model_exchange : bool
        It takes part in :meth:`begin_step` and :meth:`begin_stage` (its time and states are
        set by the master: an ME FMU).
    co_simulation : bool
        It takes part in :meth:`set_inputs` and :meth:`advance` (it steps itself: a CS FMU).
    updates : bool
        It takes part in :meth:`update` (a sampled block with discrete states).
    """

    model_exchange = co_simulation = updates = False

    def __init__(self, name: str, k: int | None, states: tuple[int, int] | None) -> None:
        self.name, self.k, self.states = name, k, states

    def failed(self, exc: BaseException) -> BlockError:
        """`exc` tagged with this block's name (an error already tagged stays as it is)."""
        return exc if isinstance(exc, BlockError) else BlockError(self.name, exc)

    # The phases of a step (each runner overrides those it takes part in).
    def read_initial_state(self) -> None:
        """Copy the block's initial continuous states into the state vector."""

    def begin_step(self, n: int, t: float) -> None:
        """ME: the time and states of ``t_n``."""

    def begin_stage(self, t: float) -> None:
        """ME: the time and states of an integrator stage."""

    def evaluate(self, n: int, t: float) -> None:
        """The outputs at ``t`` into the signal vector (``n = -1`` at a stage)."""

    def update(self, n: int, t: float) -> None:
        """Sampled blocks with states: the discrete update at a sample hit."""

    def read_outputs(self, n: int, t: float) -> None:
        """CS, under the Jacobi master: the outputs at ``t_n`` into the signal vector, from
        the inputs the FMU had over its last step (none are set first)."""

    def set_inputs(self, n: int) -> None:
        """CS: the inputs computed at ``t_n`` reach the FMU."""

    def derivatives(self, t: float, row: int) -> None:
        """The derivatives of the block's continuous states into slope row `row`."""

    def advance(self, n: int, t: float) -> None:
        """CS: the step from ``t_n``."""

    def free(self) -> None:
        """Free what the run allocated (FMU instances)."""


class PythonRunner(Runner):
    """Evaluates one Python :class:`~fmi_pd.sim.block.Block`: gathers its inputs, calls it,
    writes its outputs."""

    def __init__(self, run: Stepper, name: str, block: Block, k: int | None,
                 states: tuple[int, int] | None) -> None:
        super().__init__(name, k, states)
        self.run, self.block = run, block
        self.values = run.values
        self.inputs = getter([run.slot[run.loop.sources[(name, p)]] for p in block.input_names])
        self.lo = run.slot[(name, block.output_names[0])] if block.output_names else 0
        self.hi = self.lo + len(block.output_names)
        x0 = tuple(float(v) for v in block.initial_state())
        self.updates = bool(x0) and k is not None
        if states is not None:
            run.state[states[0]:states[1]] = x0
            self.a, self.b = states
        self.discrete = x0
        self.outputs = block.outputs
        # The evaluation, chosen once: sampled / with states / source / other.
        if not block.output_names:
            self.evaluate = self._nothing
        elif k is not None:
            self.evaluate = self._evaluate_sampled
        elif states is not None:
            self.evaluate = self._evaluate_states
        elif not block.input_names:
            self.evaluate = self._evaluate_source
        else:
            self.evaluate = self._evaluate

    def _write(self, y) -> None:
        try:
            self.values[self.lo:self.hi] = y
        except (TypeError, ValueError):
            raise InputError(f"{type(self.block).__name__}.outputs returned {y!r}, expected "
                             f"{self.hi - self.lo} floats") from None

    def _nothing(self, n: int, t: float) -> None:
        pass

    def _evaluate(self, n: int, t: float) -> None:
        try:
            y = self.outputs(t, (), self.inputs(self.values))
            try:
                self.values[self.lo:self.hi] = y
            except (TypeError, ValueError):
                self._write(y)
        except Exception as exc:
            raise self.failed(exc) from exc

    def _evaluate_source(self, n: int, t: float) -> None:
        try:
            y = self.outputs(t, (), ())
            try:
                self.values[self.lo:self.hi] = y
            except (TypeError, ValueError):
                self._write(y)
        except Exception as exc:
            raise self.failed(exc) from exc

    def _evaluate_states(self, n: int, t: float) -> None:
        try:
            x = self.run.state[self.a:self.b]
            self._write(self.outputs(t, x, self.inputs(self.values)))
        except Exception as exc:
            raise self.failed(exc) from exc

    def _evaluate_sampled(self, n: int, t: float) -> None:
        if n % self.k == 0:  # between hits the outputs hold; sampled blocks skip stages
            try:
                y = self.outputs(t, self.discrete, self.inputs(self.values))
                try:
                    self.values[self.lo:self.hi] = y
                except (TypeError, ValueError):
                    self._write(y)
            except Exception as exc:
                raise self.failed(exc) from exc

    def update(self, n: int, t: float) -> None:
        if n % self.k == 0:
            try:
                self.discrete = self.block.update(t, self.discrete, self.inputs(self.values))
            except Exception as exc:
                raise self.failed(exc) from exc

    def derivatives(self, t: float, row: int) -> None:
        run = self.run
        try:
            dx = self.block.derivatives(t, run.state[self.a:self.b], self.inputs(self.values))
            try:
                run.slopes[row][self.a:self.b] = dx
            except (TypeError, ValueError):
                raise InputError(f"{type(self.block).__name__}.derivatives returned {dx!r}, "
                                 f"expected {self.b - self.a} floats") from None
        except Exception as exc:
            raise self.failed(exc) from exc
