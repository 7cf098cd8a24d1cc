"""One run of a :class:`~fmi_pd.sim.loop.Loop`: buffers, runners, the step loop, integrators.

The step loop is the timing that :mod:`fmi_pd.sim.loop` documents (phases 1-6 at every
``t_n = t0 + n h``); the runners (:mod:`fmi_pd.sim.runners`) do the work of each block.
"""

from __future__ import annotations

import ctypes
import math
from typing import TYPE_CHECKING

import numpy as np

from fmi_pd.errors import InputError
from fmi_pd.sim.results import Recorder, RunEnd, SimulationError
from fmi_pd.sim.runners import BlockError, Runner

if TYPE_CHECKING:  # pragma: no cover
    from fmi_pd.sim.loop import Loop

__all__ = ["Stepper", "INTEGRATORS", "steps"]

#: The fixed-step integrators of continuous states.
INTEGRATORS = ("rk4", "euler")


def steps(span: float, h: float, what: str, minimum: int = 1) -> int:
    """``span / h`` as an integer ``>= minimum``, or an error when it is not (close to) one."""
    k = round(span / h)
    if k < minimum or abs(k * h - span) > 1e-9 * max(abs(span), h):
        raise InputError(f"{what}: {span:g} is not a{' positive' if minimum else 'n'} integer "
                         f"multiple of the step {h:g}")
    return int(k)


class Stepper:
    """The buffers, FMU instances and per-block runners of one run of a :class:`Loop`.

    The signal vector :attr:`values` (a ctypes array; slot 0 is the time, then each block's
    outputs, contiguous) is where Python blocks write their outputs and the FMUs' get
    functions write theirs; a recorded row is a copy of it. The continuous states of all
    integrated blocks are one vector :attr:`state`; :attr:`slopes` holds the RK4 stages.

    Attributes
    ----------
    last : int
        The index of the last row: ``n_steps``, or where an FMU ended the run (:meth:`end`).
    ended : RunEnd or None
        Which FMU ended the run, and when.
    """

    def __init__(self, loop: Loop, n_steps: int, record_to: str | None = None) -> None:
        self.loop, self.n_steps = loop, n_steps
        self.t0, self.h = loop.start_time, loop.step
        self.last, self.ended = n_steps, None
        order = loop.validate()
        for block in loop.blocks.values():
            block.start(self.t0, self.h)

        self.slot: dict[tuple[str, str], int] = {}
        for name, block in loop.blocks.items():
            for port in block.output_names:
                self.slot[(name, port)] = len(self.slot) + 1
        names = loop.signal_names()
        self.values = (ctypes.c_double * len(names))()
        self.vector = np.ctypeslib.as_array(self.values)
        self.recorder = Recorder(names, n_steps + 1, record_to, list(loop.blocks))
        self.active = self.recorder.active  # FMU runners set it to their block's index
        self.block_index = {name: i for i, name in enumerate(loop.blocks)}

        # The continuous states of every block that has some, in block order. ctypes arrays:
        # ME FMUs read and write them through pointers, Python blocks through slices (lists
        # of floats); the state vectors are a few dozen numbers at most.
        layout: dict[str, tuple[int, int]] = {}
        size = 0
        for name, block in loop.blocks.items():
            n = block.continuous_states()
            if n:
                layout[name] = (size, size + n)
                size += n
        self.size = size
        self.state = (ctypes.c_double * max(size, 1))()  # x at t_n, then at each stage
        self.slopes = [(ctypes.c_double * max(size, 1))() for _ in range(4)]  # k1 .. k4

        self.runners: dict[str, Runner] = {}
        try:
            for name, block in loop.blocks.items():
                k = None
                if block.sample_time is not None:
                    k = steps(float(block.sample_time), self.h, f"block {name!r}: sample_time")
                self.runners[name] = block.runner(self, name, k, layout.get(name))
        except BaseException:
            self.free()
            raise

        runners = list(self.runners.values())
        self.order = [self.runners[n] for n in order]
        self.me = [r for r in runners if r.model_exchange]
        self.cs = [r for r in runners if r.co_simulation]
        self.updating = [r for r in runners if r.updates]
        self.integrated = [r for r in runners if r.states is not None]
        self.stage_order = self._stage_blocks(order)
        staged = {r.name for r in self.stage_order}
        for runner in self.me:
            runner.inputs_change_at_stages = any(
                loop.sources[(runner.name, port)][0] in staged for port in runner.connected)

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

    # -- the steps ------------------------------------------------------------------------
    def simulate(self) -> np.ndarray:
        """Run phases 1-6 of :mod:`fmi_pd.sim.loop` for n = 0 .. N-1, then 1-3 at t_N."""
        t0, h, n_steps = self.t0, self.h, self.n_steps
        values, vector, recorder = self.values, self.vector, self.recorder
        count, chunk_rows = recorder.counter, recorder.chunk_rows
        data, base = recorder.chunk(0), 0
        begin = [r.begin_step for r in self.me]
        evaluate = [r.evaluate for r in self.order]
        update = [r.update for r in self.updating]
        set_inputs = [r.set_inputs for r in self.cs]
        slopes = [r.derivatives for r in self.integrated]
        advance = [r.advance for r in self.cs]
        integrate = (self._rk4 if self.loop.integrator == "rk4" else self._euler) \
            if self.integrated else None
        n, t = 0, t0
        try:
            for runner in self.me:
                runner.read_initial_state()
            for n in range(n_steps + 1):
                t = t0 + n * h
                values[0] = t
                for f in begin:         # 1. ME FMUs at (t_n, x_n)
                    f(n, t)
                for f in evaluate:      # 2. outputs at t_n, in evaluation order
                    f(n, t)
                row = n - base          # 3. record (a new chunk when one is full)
                if row == chunk_rows:
                    base, row = n, 0
                    data = recorder.chunk(n // chunk_rows)
                data[row] = vector
                count.value = n + 1
                if n >= self.last:      # the stop time, or an FMU ended the run (end)
                    break
                for f in update:        # 4. discrete updates at sample hits
                    f(n, t)
                for f in set_inputs:    # 5. inputs reach the CS FMUs
                    f(n)
                if integrate is not None:
                    for f in slopes:    # 5. inputs reach the ME FMUs; k1 at t_n
                        f(t, 0)
                    integrate(n, t)     # 6. continuous states to t_{n+1}
                for f in advance:       # 6. doStep(t_n, T)
                    f(n, t)
                if self.last <= n:      # an FMU ended the run before t_{n+1}
                    break
        except Exception as exc:
            where, cause = (exc.block, exc.cause) if isinstance(exc, BlockError) else \
                ("master", exc)
            raise SimulationError(f"run stopped at t = {t:.17g} in block '{where}': {cause}",
                                  self.recorder.result(), t, where) from cause
        return self.recorder.result()

    def end(self, block: str, time: float) -> None:
        """Block `block` (an FMU) ended the simulation at `time`: the run's last row is the
        last grid point not after it (the earliest end, when several FMUs end it)."""
        row = max(0, math.floor((time - self.t0) / self.h + 1e-9))
        if row < self.last:
            self.last = row
            self.ended = RunEnd(block, float(time), self.t0 + self.n_steps * self.h)

    def _stage(self, t: float, row: int) -> None:
        """Evaluate the stage blocks at stage time `t` and write the derivatives into ``row``."""
        for runner in self.me:
            runner.begin_stage(t)
        for runner in self.stage_order:
            runner.evaluate(-1, t)
        for runner in self.integrated:
            runner.derivatives(t, row)

    def _rk4(self, n: int, t: float) -> None:
        """Classic RK4 over [t_n, t_n + h] (k1 is already in ``slopes[0]``)."""
        x, (k1, k2, k3, k4), h, size = self.state, self.slopes, self.h, self.size
        x0 = x[:size]
        for k, row, c in ((k1, 1, 0.5), (k2, 2, 0.5), (k3, 3, 1.0)):
            ch = c * h
            x[:size] = [a + ch * b for a, b in zip(x0, k)]
            self._stage(self.t0 + (n + c) * h, row)
        w1, w2 = h / 6.0, h / 3.0
        x[:size] = [a + w1 * (p + s) + w2 * (q + r)
                    for a, p, q, r, s in zip(x0, k1, k2, k3, k4)]

    def _euler(self, n: int, t: float) -> None:
        """Explicit Euler over [t_n, t_n + h]."""
        x, k1, h, size = self.state, self.slopes[0], self.h, self.size
        x[:size] = [a + h * b for a, b in zip(x[:size], k1)]

    def free(self) -> None:
        """Free what the runners allocated (FMU instances) and the recorder's file."""
        for runner in self.runners.values():
            runner.free()
        self.recorder.close()
