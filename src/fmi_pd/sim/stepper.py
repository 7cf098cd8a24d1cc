"""One run of a :class:`~fmi_pd.sim.loop.Loop`: buffers, runners, the step loop, integrators.

The step loop is the timing that :mod:`fmi_pd.sim.loop` documents (phases 1-6 at every
``t_n = t0 + n h``); the runners (:mod:`fmi_pd.sim.runners`) do the work of each block. A
run advances ``N`` points in lockstep (a single run is ``N = 1``): every signal is a row of
the matrix :attr:`Stepper.values` with one column per point, every continuous state a row of
:attr:`Stepper.state`, and the integrators update the whole matrix at once.

A point stops when one of its FMUs fails or ends the simulation (:meth:`Stepper.stop_points`);
the others go on. A Python block that raises stops the whole run (its code is the same for
every point).

The Jacobi master is an option of the step loop and nothing else: two lists of calls that
:meth:`Stepper.jacobi_calls` makes, the phase-2 list of the steps ``n >= 1`` and the
re-evaluation before ``k1``; with the default master they are the usual phase-2 list and an
empty one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Mapping, Sequence

import numpy as np

from fmi_pd.errors import InputError
from fmi_pd.sim.results import Recorder, RunEnd, SimulationError
from fmi_pd.sim.runners import BlockError, Runner

if TYPE_CHECKING:  # pragma: no cover
    from fmi_pd.sim.loop import Loop

__all__ = ["Stepper", "Stop", "INTEGRATORS", "MASTERS", "steps"]

#: The fixed-step integrators of continuous states.
INTEGRATORS = ("rk4", "euler")
#: The masters (:mod:`fmi_pd.sim.loop`): when the Python blocks see the FMUs' outputs.
MASTERS = ("gauss-seidel", "jacobi")


def steps(span: float, h: float, what: str, minimum: int = 1) -> int:
    """``span / h`` as an integer ``>= minimum``, or an error when it is not (close to) one."""
    k = round(span / h)
    if k < minimum or abs(k * h - span) > 1e-9 * max(abs(span), h):
        raise InputError(f"{what}: {span:g} is not a{' positive' if minimum else 'n'} integer "
                         f"multiple of the step {h:g}")
    return int(k)


@dataclass(frozen=True)
class Stop:
    """Why and when one point of a run stopped before the stop time.

    Attributes
    ----------
    block : str
        The block where it stopped.
    time : float
        The communication point of the step in which it stopped.
    rows : int
        The point's rows recorded before it stopped (its valid rows).
    message : str
    ended : bool
        The FMU ended the simulation itself (not a failure).
    """

    block: str
    time: float
    rows: int
    message: str
    ended: bool = False

    def describe(self) -> str:
        """The one-line verdict of the point's run."""
        if self.ended:
            return (f"the FMU '{self.block}' ended the simulation at t = {self.time:.17g} "
                    f"({self.message})")
        return f"run stopped at t = {self.time:.17g} in block '{self.block}': {self.message}"


class Stepper:
    """The buffers, FMU instances and per-block runners of one run of a :class:`Loop`.

    Parameters
    ----------
    loop : Loop
    n_steps : int
        Steps of the run (``N + 1`` grid points are recorded).
    record_to : path, optional
        Keep the rows of a single point in this file as they come.
    points : int
        The batch size: points run in lockstep.
    starts : mapping, optional
        ``{block: [start values of point 0, of point 1, ...]}`` for FMU blocks whose points
        differ (their parameters), on top of the block's own start values.
    columns, consumer
        Record only these columns and hand the rows to ``consumer(rows, first, limits)``
        chunk by chunk, instead of keeping every row: `first` is the index of the chunk's
        first row, ``limits[i]`` the number of rows that are point `i`'s own (fewer once it
        stopped).

    Attributes
    ----------
    values : numpy.ndarray
        ``(signals, N)``: row 0 is the time, then each block's outputs, contiguous; FMU outputs
        are written into it by the batch loop, Python blocks' by their runners.
    state, slopes : numpy.ndarray
        ``(states, N)``: the continuous states of all integrated blocks, and the RK4 stages.
    stops : dict
        Point index -> :class:`Stop`, for the points that stopped.
    """

    def __init__(self, loop: Loop, n_steps: int, record_to: str | None = None,
                 points: int = 1, starts: Mapping[str, Sequence[Mapping[str, float]]] | None = None,
                 columns: Sequence[int] | None = None,
                 consumer: Callable[[np.ndarray, int, np.ndarray], None] | None = None) -> None:
        self.loop, self.n_steps, self.n_points = loop, n_steps, int(points)
        self.t0, self.h = loop.start_time, loop.step
        self.starts = dict(starts or {})
        for name, values in self.starts.items():
            if name not in loop.blocks or len(values) != self.n_points:
                raise InputError(f"starts: {name!r} needs one set of start values per point")
        order = loop.validate()
        for block in loop.blocks.values():
            block.start(self.t0, self.h)

        self.slot: dict[tuple[str, str], int] = {}
        for name, block in loop.blocks.items():
            for port in block.output_names:
                self.slot[(name, port)] = len(self.slot) + 1
        names = loop.signal_names()
        self.values = np.zeros((len(names), self.n_points))
        handed = None if consumer is None else \
            (lambda rows, first: consumer(rows, first, self.row_limits()))
        self.recorder = Recorder(names, n_steps + 1, record_to, list(loop.blocks),
                                 points=self.n_points, columns=columns, consumer=handed)
        self._columns = None if columns is None else np.asarray(columns)
        self.active = self.recorder.active  # FMU runners set it to their block's index
        self.block_index = {name: i for i, name in enumerate(loop.blocks)}
        self.alive = np.ones(self.n_points, dtype=bool)
        self.n_alive = self.n_points
        self.ended: RunEnd | None = None  # a single run an FMU ended (simulate)
        self.stops: dict[int, Stop] = {}

        # The continuous states of every block that has some, in block order.
        layout: dict[str, tuple[int, int]] = {}
        size = 0
        for name, block in loop.blocks.items():
            n = block.continuous_states()
            if n:
                layout[name] = (size, size + n)
                size += n
        self.size = size
        self.state = np.zeros((size, self.n_points))    # x at t_n, then at each stage
        self.slopes = [np.zeros((size, self.n_points)) for _ in range(4)]  # k1 .. k4

        self.runners: dict[str, Runner] = {}
        try:
            for name, block in loop.blocks.items():
                k = None
                if block.sample_time is not None:
                    k = steps(float(block.sample_time), self.h, f"block {name!r}: sample_time")
                self.runners[name] = block.runner(self, name, k, layout.get(name))
            me = [r.name for r in self.runners.values() if r.model_exchange]
            if loop.master == "jacobi" and me:
                raise InputError(f"master 'jacobi': block {me[0]!r} is a Model Exchange FMU, "
                                 f"which the master integrates together with the other "
                                 f"blocks (there is no step to be late by); use it as "
                                 f"Co-Simulation")
        except BaseException:
            self.free()
            raise

        runners = list(self.runners.values())
        self.order = [self.runners[n] for n in order]
        self.me = [r for r in runners if r.model_exchange]
        self.cs = [r for r in runners if r.co_simulation]
        self.updating = [r for r in runners if r.updates]
        self.integrated = [r for r in runners if r.states is not None]
        self.integrated_any = bool(self.integrated)
        self.stage_order = self._stage_blocks(order)
        staged = {r.name for r in self.stage_order}
        for runner in runners:
            runner.prepare(staged)
        for runner in self.me:
            runner.inputs_change_at_stages = any(
                loop.sources[(runner.name, port)][0] in staged for port in runner.connected)
        # The calls of an integrator stage (:meth:`_stage`), made once.
        self._stage_begin = [r.begin_stage for r in self.me]
        self._stage_evaluate = [r.evaluate for r in self.stage_order]
        self._stage_derivatives = [r.derivatives for r in self.integrated]

    def _stage_blocks(self, order: list[str]) -> list[Runner]:
        """The runners re-evaluated at integrator stages, in evaluation order.

        Those continuous blocks (Python, or ME FMUs) whose outputs the derivatives depend on,
        directly or through the direct feedthrough of other such blocks.
        """
        loop = self.loop
        if not self.integrated:
            return []
        needed: set[str] = set()
        todo = [(r.name, port) for r in self.integrated for port in loop.blocks[r.name].input_names]
        while todo:
            name, port = todo.pop()
            source = loop.sources.get((name, port))
            if source is None or source[0] in needed or not loop.blocks[source[0]].continuous:
                continue
            needed.add(source[0])
            todo += [(source[0], p) for p in loop.blocks[source[0]].feedthrough_inputs()]
        return [self.runners[n] for n in order if n in needed]

    # -- points ---------------------------------------------------------------------------
    def start_values(self, name: str, i: int) -> Mapping[str, float]:
        """The start values of block `name` particular to point `i`."""
        values = self.starts.get(name)
        return values[i] if values is not None else {}

    def row_limits(self) -> np.ndarray:
        """Per point, how many of the recorded rows are its own (all, while it runs)."""
        limits = np.full(self.n_points, np.iinfo(np.int64).max)
        for i, stop in self.stops.items():
            limits[i] = stop.rows
        return limits

    def stop_points(self, points: Sequence[int], block: str, t: float,
                    messages: Sequence[str], ended: Sequence[bool] | None = None,
                    keep: Sequence[bool] | None = None) -> None:
        """Points `points` stopped in `block` during the step of `t` (a stop in one of its
        stages is dated at the step's communication point); the other runners stop driving
        them, and the run goes on with the rest. A point that ended at a communication point
        whose outputs it still gave (`keep`: its FMU's outputs are in the signal rows) keeps
        the row of the next communication point to be recorded."""
        rows = self.recorder.n
        next_time = self.t0 + rows * self.h  # the time of the next row to be recorded
        for j, i in enumerate(points):
            i = int(i)
            if not self.alive[i]:
                continue
            self.alive[i] = False
            self.n_alive -= 1
            kept = keep is not None and keep[j]
            self.stops[i] = Stop(block, float(next_time if kept else self.t_step),
                                 rows + (1 if kept else 0), messages[j],
                                 bool(ended[j]) if ended is not None else False)
            for runner in self.runners.values():
                if runner.name != block:
                    runner.stop_point(i, f"the point stopped in block '{block}'")

    def jacobi_calls(self) -> tuple[list, list]:
        """The two lists of calls by which the Jacobi master differs (:mod:`fmi_pd.sim.loop`).

        Returns
        -------
        (held, restage)
            `held`: phase 2 of the steps ``n >= 1``: the blocks that are not CS FMUs, in
            evaluation order (they read the CS FMUs' outputs of ``t_{n-1}``, still in the
            signal vector), then the CS FMUs' outputs at ``t_n`` read without setting their
            inputs. `restage`: the stage blocks, evaluated again at ``t_n`` before ``k1``,
            now with the CS outputs of ``t_n``. For the default master: the phase-2 list and
            no calls.
        """
        if self.loop.master != "jacobi":
            return [r.evaluate for r in self.order], []
        held = [r.evaluate for r in self.order if not r.co_simulation]
        held += [r.read_outputs for r in self.order if r.co_simulation]
        return held, [r.evaluate for r in self.stage_order]

    # -- the steps ------------------------------------------------------------------------
    def step_loop(self) -> None:
        """Run phases 1-6 of :mod:`fmi_pd.sim.loop` for n = 0 .. N-1, then 1-3 at t_N (until
        every point stopped)."""
        t0, h, n_steps = self.t0, self.h, self.n_steps
        values, recorder = self.values, self.recorder
        count, chunk_rows = recorder.counter, recorder.chunk_rows
        columns = self._columns
        data, base = recorder.chunk(0), 0
        begin = [r.begin_step for r in self.me]
        evaluate = [r.evaluate for r in self.order]
        held, restage = self.jacobi_calls()
        update = [r.update for r in self.updating]
        set_inputs = [r.set_inputs for r in self.cs]
        slopes = [r.derivatives for r in self.integrated]
        advance = [r.advance for r in self.cs]
        integrate = (self._rk4 if self.loop.integrator == "rk4" else self._euler) \
            if self.integrated else None
        single = self.n_points == 1
        vector = values[:, 0] if single else None
        n, t = 0, t0
        self.t_step = t0
        errors = np.seterr(divide="raise")  # 1/0 in a block stops the run, as in plain Python
        try:
            for runner in self.me:
                runner.read_initial_state()
            for n in range(n_steps + 1):
                if not self.n_alive and max(s.rows for s in self.stops.values()) <= n:
                    break  # every point stopped, its last row recorded: no row of nobody's
                t = t0 + n * h
                self.t_step = t
                values[0] = t
                for f in begin:         # 1. ME FMUs at (t_n, x_n)
                    f(n, t)
                for f in (held if n else evaluate):  # 2. outputs at t_n, in evaluation order
                    f(n, t)
                row = n - base          # 3. record (a new chunk when one is full)
                if row == chunk_rows:
                    base, row = n, 0
                    data = recorder.chunk(n // chunk_rows)
                if columns is not None:
                    data[row] = values[columns, 0] if single else values[columns]
                else:
                    data[row] = vector if single else values
                count.value = n + 1
                if n == n_steps or not self.n_alive:
                    break
                for f in update:        # 4. discrete updates at sample hits
                    f(n, t)
                for f in set_inputs:    # 5. inputs reach the CS FMUs
                    f(n)
                for f in restage:       # (Jacobi) stage blocks with the CS outputs of t_n
                    f(n, t)
                if integrate is not None:
                    for f in slopes:    # 5. inputs reach the ME FMUs; k1 at t_n
                        f(t, 0)
                    integrate(n, t)     # 6. continuous states to t_{n+1}
                for f in advance:       # 6. doStep(t_n, T)
                    f(n, t)
        except Exception as exc:
            where, cause = (exc.block, exc.cause) if isinstance(exc, BlockError) else \
                ("master", exc)
            raise SimulationError(f"run stopped at t = {t:.17g} in block '{where}': {cause}",
                                  self._partial(), t, where) from cause
        finally:
            np.seterr(**errors)
        recorder.finish()

    def _partial(self) -> np.ndarray:
        """The rows so far of point 0 (what a failed single run keeps)."""
        if self.recorder.consumer is not None:
            return np.zeros(0, self.recorder.dtype)
        return self.recorder.result(0)

    def simulate(self) -> np.ndarray:
        """A single point's run: its result (the rows up to where an FMU ended the run, then
        :attr:`ended` says so), or :class:`SimulationError` with the rows before a failure."""
        self.step_loop()
        stop = self.stops.get(0)
        if stop is None:
            return self.recorder.result(0)
        if stop.ended:
            self.ended = RunEnd(stop.block, stop.time, self.t0 + self.n_steps * self.h)
            return self.recorder.result(0, stop.rows)
        raise SimulationError(stop.describe(), self.recorder.result(0, stop.rows), stop.time,
                              stop.block)

    def _stage(self, t: float, row: int) -> None:
        """Evaluate the stage blocks at stage time `t` and write the derivatives into ``row``."""
        for f in self._stage_begin:
            f(t)
        for f in self._stage_evaluate:
            f(-1, t)
        for f in self._stage_derivatives:
            f(t, row)

    def _rk4(self, n: int, t: float) -> None:
        """Classic RK4 over [t_n, t_n + h] (k1 is already in ``slopes[0]``).

        Each new state is the last sum written straight into ``x`` (``np.add(a, b, x)``: one
        numpy call less than ``x[...] = a + b``, which counts at ``N = 1``)."""
        x, (k1, k2, k3, k4), h = self.state, self.slopes, self.h
        x0 = x.copy()
        for k, row, c in ((k1, 1, 0.5), (k2, 2, 0.5), (k3, 3, 1.0)):
            np.add(x0, (c * h) * k, x)  # x = x0 + (c h) k
            self._stage(self.t0 + (n + c) * h, row)
        w1, w2 = h / 6.0, h / 3.0
        np.add(x0 + w1 * (k1 + k4), w2 * (k2 + k3), x)  # x = x0 + w1 (k1 + k4) + w2 (k2 + k3)

    def _euler(self, n: int, t: float) -> None:
        """Explicit Euler over [t_n, t_n + h]: ``x = x + h k1``."""
        np.add(self.state, self.h * self.slopes[0], self.state)

    def free(self) -> None:
        """Free what the runners allocated (FMU instances) and the recorder's file."""
        for runner in self.runners.values():
            runner.free()
        self.recorder.close()
