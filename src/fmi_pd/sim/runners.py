"""What drives one block through one run: the :class:`Runner` protocol and the Python blocks'.

The stepper (:mod:`fmi_pd.sim.stepper`) calls a runner's methods at the phases of a step
(see :mod:`fmi_pd.sim.loop`); which phases a runner takes part in, it says itself
(:attr:`Runner.model_exchange`, :attr:`Runner.co_simulation`, :attr:`Runner.updates`).
A run holds ``N`` points; the signals are the rows of the stepper's matrix
:attr:`~fmi_pd.sim.stepper.Stepper.values` (one row per signal, one column per point).

A runner tags every error it catches with its block's name (:class:`BlockError`), so the
stepper knows where a run failed without looking at the traceback (libcosim does the same
with the name of the simulator where a failure was caught).
"""

from __future__ import annotations

from functools import partial
from typing import TYPE_CHECKING, Any

import numpy as np

from fmi_pd.errors import FmiPdError, InputError

if TYPE_CHECKING:  # pragma: no cover
    from fmi_pd.sim.block import Block
    from fmi_pd.sim.stepper import Stepper

__all__ = ["Runner", "PythonRunner", "TimeTableRunner", "BlockError", "rows_of"]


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


def rows_of(values: np.ndarray, slots: list[int]) -> Any:
    """A function returning rows `slots` of `values` (a view when they are consecutive, else
    a copy by ``ndarray.take``, which costs less per call than indexing by an array)."""
    if not slots:
        return lambda: ()
    if slots == list(range(slots[0], slots[0] + len(slots))):
        view = values[slots[0]:slots[0] + len(slots)]
        return lambda: view
    return partial(values.take, np.asarray(slots), 0)  # values.take(slots, axis=0)


class Runner:
    """The per-run driver of one block; the stepper calls these methods.

    Attributes
    ----------
    name : str
        The block's name (the tag of its errors).
    k : int or None
        Sample period in master steps (None: every step).
    states : (int, int) or None
        The block's rows of the stepper's state matrix.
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

    def prepare(self, staged: set[str]) -> None:
        """Told, once the run is built, which blocks are evaluated at integrator stages."""

    def failed(self, exc: BaseException) -> BlockError:
        """`exc` tagged with this block's name (an error already tagged stays as it is)."""
        return exc if isinstance(exc, BlockError) else BlockError(self.name, exc)

    # The phases of a step (each runner overrides those it takes part in).
    def read_initial_state(self) -> None:
        """Copy the block's initial continuous states into the state matrix."""

    def begin_step(self, n: int, t: float) -> None:
        """ME: the time and states of ``t_n``."""

    def begin_stage(self, t: float) -> None:
        """ME: the time and states of an integrator stage."""

    def evaluate(self, n: int, t: float) -> None:
        """The outputs at ``t`` into the signal matrix (``n = -1`` at a stage)."""

    def update(self, n: int, t: float) -> None:
        """Sampled blocks with states: the discrete update at a sample hit."""

    def read_outputs(self, n: int, t: float) -> None:
        """CS, under the Jacobi master: the outputs at ``t_n`` into the signal vector, from
        the inputs the FMU had over its last step (none are set first)."""

    def set_inputs(self, n: int) -> None:
        """CS: the inputs computed at ``t_n`` reach the FMU."""

    def derivatives(self, t: float, row: int) -> None:
        """The derivatives of the block's continuous states into slope matrix `row`."""

    def advance(self, n: int, t: float) -> None:
        """CS: the step from ``t_n``."""

    def stop_point(self, i: int, why: str) -> None:
        """Point `i` stopped elsewhere: stop driving it (FMU instances)."""

    def free(self) -> None:
        """Free what the run allocated (FMU instances)."""


class PythonRunner(Runner):
    """Evaluates one Python :class:`~fmi_pd.sim.block.Block` for all the points: gathers its
    inputs (rows of the signal matrix), calls it, writes its outputs."""

    def __init__(self, run: Stepper, name: str, block: Block, k: int | None,
                 states: tuple[int, int] | None) -> None:
        super().__init__(name, k, states)
        self.run, self.block, self.n = run, block, run.n_points
        self.values = run.values
        self.inputs = rows_of(run.values, [run.slot[run.loop.sources[(name, p)]]
                                           for p in block.input_names])
        self.lo = run.slot[(name, block.output_names[0])] if block.output_names else 0
        self.hi = self.lo + len(block.output_names)
        self.rows = run.values[self.lo:self.hi]  # a view: the block's output rows
        self.row_views = tuple(self.rows)  # one view per output row, made once
        self.n_outputs = len(block.output_names)
        x0 = np.asarray(block.initial_state(), dtype=float).reshape(-1)
        self.updates = bool(len(x0)) and k is not None
        self.x: Any = ()  # the continuous states given to the block: none, or ...
        if states is not None:
            run.state[states[0]:states[1]] = x0[:, None]
            self.x = run.state[states[0]:states[1]]  # ... a view: the stepper integrates it
            # The block's rows of each slope matrix, and each of those rows, as views.
            self.slopes = [k[states[0]:states[1]] for k in run.slopes]
            self.slope_rows = [tuple(k) for k in self.slopes]
            self.block_derivatives = block.derivatives
        self.discrete = np.repeat(x0[:, None], self.n, axis=1)
        self.outputs = block.outputs
        # The evaluation, chosen once: sampled / continuous.
        if not block.output_names:
            self.evaluate = self._nothing
        elif k is not None:
            self.evaluate = self._evaluate_sampled
        else:
            self.evaluate = self._evaluate

    def _write(self, y: Any) -> None:
        """The outputs `y` (a ``(k, N)`` array, or one value per output) into their rows."""
        if len(y) != self.n_outputs:
            raise InputError(f"{type(self.block).__name__}.outputs returned {len(y)} values, "
                             f"expected {self.n_outputs}")
        if type(y) is np.ndarray:
            self.rows[...] = y.reshape(self.n_outputs, -1)
            return
        for row, value in zip(self.row_views, y):
            row[...] = value

    def _nothing(self, n: int, t: float) -> None:
        pass

    def _evaluate(self, n: int, t: float) -> None:
        try:
            self._write(self.outputs(t, self.x, self.inputs()))
        except Exception as exc:
            raise self.failed(exc) from exc

    def _evaluate_sampled(self, n: int, t: float) -> None:
        if n % self.k == 0:  # between hits the outputs hold; sampled blocks skip stages
            try:
                self._write(self.outputs(t, self.discrete, self.inputs()))
            except Exception as exc:
                raise self.failed(exc) from exc

    def update(self, n: int, t: float) -> None:
        if n % self.k == 0:
            try:
                x = self.block.update(t, self.discrete, self.inputs())
                if x is not self.discrete:
                    rows = np.empty_like(self.discrete)
                    for row, value in zip(rows, x):
                        row[...] = value
                    self.discrete = rows
            except Exception as exc:
                raise self.failed(exc) from exc

    def derivatives(self, t: float, row: int) -> None:
        try:
            dx = self.block_derivatives(t, self.x, self.inputs())
            slope = self.slopes[row]
            if type(dx) is np.ndarray and dx.shape == slope.shape:
                slope[...] = dx
            elif len(dx) != len(slope):
                raise InputError(f"{type(self.block).__name__}.derivatives returned "
                                 f"{len(dx)} values, expected {len(slope)}")
            else:
                for target, value in zip(self.slope_rows[row], dx):
                    target[...] = value
        except Exception as exc:
            raise self.failed(exc) from exc


class TimeTableRunner(Runner):
    """Evaluates a :attr:`~fmi_pd.sim.block.Block.time_only` block on chunks of the time grid.

    Its outputs depend on time only, so they are the same for every point and every run
    state: :meth:`~fmi_pd.sim.block.Block.outputs_at` computes them for a whole chunk of the
    half-step grid ``t0 + j h / 2`` (the grid points and the integrator's stages) at once,
    and each evaluation copies one column into the signal rows. The rows are the block's
    own, so an evaluation at the grid time they already hold (RK4's second midpoint stage,
    a step's first evaluation after the stage at its time) leaves them as they are.
    """

    CHUNK = 2048  # grid points per chunk

    def __init__(self, run: Stepper, name: str, block: Block) -> None:
        super().__init__(name, None, None)
        self.run, self.block = run, block
        self.half = 2  # table entries per step: 2 when evaluated at the stages too
        self.rows = run.values[run.slot[(name, block.output_names[0])]:][
            :len(block.output_names)] if block.output_names else None
        self.t0, self.h = run.t0, run.h
        self.first = 0  # the half-step index of the chunk's first column
        self.written = -1  # the half-step index whose column the rows hold
        self.columns = np.empty((0, len(block.output_names), 1))  # the chunk, column by column
        if not block.output_names:
            self.evaluate = lambda n, t: None

    def prepare(self, staged: set[str]) -> None:
        self.half = 2 if self.name in staged else 1  # the grid only, unless stages need it

    def _chunk(self, j: int) -> None:
        self.first = j
        steps = (j + np.arange(self.half * self.CHUNK + 1)) * (1.0 / self.half)
        times = self.t0 + steps * self.h
        table = np.asarray(self.block.outputs_at(times), dtype=float)
        if table.shape != (len(self.block.output_names), len(times)):
            raise InputError(f"{type(self.block).__name__}.outputs_at returned shape "
                             f"{table.shape}, expected {(len(self.block.output_names), len(times))}")
        self.columns = np.ascontiguousarray(table.T)[:, :, None]  # columns[i]: a (k, 1) view

    def evaluate(self, n: int, t: float) -> None:
        j = int(round((t - self.t0) * self.half / self.h)) if n < 0 else n * self.half
        if j == self.written:
            return
        column = j - self.first
        if not 0 <= column < len(self.columns):
            try:
                self._chunk(j)
            except Exception as exc:
                raise self.failed(exc) from exc
            column = 0
        self.rows[...] = self.columns[column]
        self.written = j
