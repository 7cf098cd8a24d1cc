"""The fixed-step co-simulation master: a declared block graph run on the grid ``t_n = t0 + n h``.

A :class:`Loop` holds named blocks (Python :class:`~fmi_pd.cosim.block.Block` s and
:class:`~fmi_pd.cosim.fmu_block.FMUBlock` s) and connections ``"src.port" -> "dst.port"``
(one source per input; an FMU input left unconnected keeps its start value). ``run`` returns
the result as a structured array (:mod:`fmi_pd.cosim.results`).

What happens at step n, exactly
-------------------------------
``t_n = t0 + n h`` is computed from ``n`` (never a running sum). Then:

1. Model Exchange FMUs get ``fmi2SetTime(t_n)`` and their states ``x_n``
   (and, for ``n > 0``, ``fmi2CompletedIntegratorStep``).
2. **Outputs at t_n**, block by block in the evaluation order (:meth:`Loop.order`: a
   topological order of the graph in which an edge ``A -> B`` exists when A feeds an input
   that B's outputs depend on directly). A sampled block (period ``T = k h``) computes its
   outputs only when ``n % k == 0`` and holds them otherwise; a CS FMU's outputs are those
   at the end of its last ``doStep`` (read with ``fmi2GetReal``; an FMU with direct
   feedthrough first gets its inputs set). Python blocks see the inputs as they are at this
   moment, i.e. the outputs at ``t_n`` of the blocks before them.
3. The row of ``t_n`` is recorded: every block output at ``t_n``.
4. Sampled blocks with states ``update(t_n, x, u)`` at their sample hits.
5. **Inputs reach the FMUs**: every FMU gets the inputs computed in 2 (``fmi2SetReal``,
   skipped when no value changed). So a new input computed at ``t_n`` acts on the plant
   over ``[t_n, t_n + h]``: a CS FMU holds it constant over the step (zero-order hold); an ME
   FMU sees it at the first integrator stage.
6. **Advance to t_{n+1}**: the continuous states of all ME FMUs and continuous Python blocks
   are integrated together by fixed-step RK4 (or Euler) over ``[t_n, t_n + h]``, as the
   paper's ``ode4``: at each stage the master sets the ME FMUs' time and states and
   re-evaluates the continuous blocks that the derivatives depend on (sources, continuous
   Python blocks, ME FMUs' outputs), while sampled blocks and CS FMUs keep their ``t_n``
   outputs. Then each CS FMU does ``fmi2DoStep(t_n, T)`` at its sample hits (``T = h`` by
   default).

After the last step, 1-3 run once more at the stop time, so the result has ``N + 1`` rows.

A cycle in the graph of direct-feedthrough dependencies is an algebraic loop: ``run`` and
``order`` raise :class:`AlgebraicLoopError` naming the blocks (break it with a block whose
outputs are states, e.g. a filter, or an explicit delay).

Example
-------
The AGV of Appendix A with the PD law of eq. 18 (``u = 3 (50 e + 10 de)``):

>>> import math
>>> from fmi_pd.cosim import Expression, FMUBlock, Loop, PDLaw
>>> from fmi_pd.fmubuild import builtin_fmu
>>> loop = Loop(step=1e-3)
>>> plant = loop.add("plant", FMUBlock(builtin_fmu("AGV"), "CS"))
>>> ref = loop.add("ref", Expression(lambda t: (math.sin(t), math.cos(t)), ["r", "dr"]))
>>> pd = loop.add("pd", PDLaw(a=5.0, G=3.0))
>>> loop.connect(["ref.r", "ref.dr", "plant.y", "plant.dy"], ["pd.r", "pd.dr", "pd.y", "pd.dy"])
>>> loop.connect("pd.u", "plant.u")
>>> loop.order()
['plant', 'ref', 'pd']
>>> result = loop.run(10.0)
>>> len(result), result.dtype.names[:3]
(10001, ('time', 'plant.y', 'plant.dy'))
>>> round(float(abs(result["pd.e"]).max()), 4)
0.0268
"""

from __future__ import annotations

import ctypes
import math
from operator import itemgetter
from typing import Iterable, Mapping, Sequence, Union

import numpy as np

from fmi_pd.cosim.block import Block, check_name
from fmi_pd.cosim.fmi2 import FMU2Instance
from fmi_pd.cosim.fmu_block import FMUBlock
from fmi_pd.cosim.results import Recorder, SimulationError
from fmi_pd.errors import InputError

__all__ = ["Loop", "AlgebraicLoopError", "INTEGRATORS"]

AnyBlock = Union[Block, FMUBlock]
Ports = Union[str, Sequence[str]]

#: The fixed-step integrators of continuous states.
INTEGRATORS = ("rk4", "euler")
_DOUBLE = ctypes.sizeof(ctypes.c_double)


class AlgebraicLoopError(InputError):
    """The blocks' direct-feedthrough dependencies form a cycle.

    Attributes
    ----------
    blocks : list of str
        The blocks of one cycle, in data-flow order.
    """

    def __init__(self, blocks: list[str]) -> None:
        self.blocks = blocks
        cycle = " -> ".join(blocks + blocks[:1])
        super().__init__(f"algebraic loop: {cycle} (each feeds an input that the next one's "
                         f"outputs depend on directly); break it with a block whose outputs "
                         f"are states or held samples, or declare feedthrough = false for an "
                         f"FMU whose outputs do not depend on its inputs but that does not say so")


def _split(port: str) -> tuple[str, str]:
    block, sep, name = port.partition(".")
    if not sep or not block or not name:
        raise InputError(f"connection end {port!r}: expected 'block.port'")
    return block, name


def _steps(span: float, h: float, what: str, minimum: int = 1) -> int:
    """``span / h`` as an integer ``>= minimum``, or an error when it is not (close to) one."""
    k = round(span / h)
    if k < minimum or abs(k * h - span) > 1e-9 * max(abs(span), h):
        raise InputError(f"{what}: {span:g} is not a{' positive' if minimum else 'n'} integer "
                         f"multiple of the step {h:g}")
    return int(k)


class Loop:
    """A block graph and its fixed-step master (see the module docstring for the timing).

    Parameters
    ----------
    step : float
        The communication step ``h`` (also the step of the master's integrator).
    start_time : float
        ``t0``.
    integrator : {"rk4", "euler"}
        The fixed-step method for the continuous states of ME FMUs and Python blocks.
    blocks : mapping of str to block, optional
        Blocks to :meth:`add`, by name.
    connections : iterable of (source, destination), optional
        Pairs to :meth:`connect`.
    """

    def __init__(self, step: float, *, start_time: float = 0.0, integrator: str = "rk4",
                 blocks: Mapping[str, AnyBlock] | None = None,
                 connections: Iterable[tuple[Ports, Ports]] = ()) -> None:
        if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
            raise InputError(f"step: must be a positive number, got {step!r}")
        if integrator not in INTEGRATORS:
            raise InputError(f"integrator: must be one of {INTEGRATORS}, got {integrator!r}")
        self.step, self.start_time, self.integrator = float(step), float(start_time), integrator
        self.blocks: dict[str, AnyBlock] = {}
        self.sources: dict[tuple[str, str], tuple[str, str]] = {}  # (dst, port) -> (src, port)
        for name, block in (blocks or {}).items():
            self.add(name, block)
        for source, destination in connections:
            self.connect(source, destination)

    # -- declaring ----------------------------------------------------------------------
    def add(self, name: str, block: AnyBlock) -> AnyBlock:
        """Add `block` under `name` (the prefix of its signals in the result); returns it."""
        check_name(name, "block name")
        if name in self.blocks:
            raise InputError(f"block {name!r} is already in the loop")
        if not isinstance(block, (Block, FMUBlock)):
            raise InputError(f"block {name!r}: {type(block).__name__} is neither a Block nor "
                             f"an FMUBlock")
        for kind, ports in (("input", block.input_names), ("output", block.output_names)):
            for port in ports:
                check_name(port, f"{kind} of block {name!r}")
            if len(set(ports)) != len(ports):
                repeated = sorted({p for p in ports if list(ports).count(p) > 1})
                raise InputError(f"block {name!r}: {kind} names repeat: {', '.join(repeated)}")
        self.blocks[name] = block
        return block

    def connect(self, source: Ports, destination: Ports) -> None:
        """Connect output ``"block.port"`` to input ``"block.port"`` (or equal-length lists)."""
        sources = [source] if isinstance(source, str) else list(source)
        destinations = [destination] if isinstance(destination, str) else list(destination)
        if len(sources) != len(destinations):
            raise InputError(f"connect: {len(sources)} sources for {len(destinations)} "
                             f"destinations")
        for src, dst in zip(sources, destinations):
            (sb, sp), (db, dp) = _split(src), _split(dst)
            for block, port, kind in ((sb, sp, "output"), (db, dp, "input")):
                if block not in self.blocks:
                    raise InputError(f"connect {src} -> {dst}: no block named {block!r}")
                names = getattr(self.blocks[block], f"{kind}_names")
                if port not in names:
                    raise InputError(f"connect {src} -> {dst}: block {block!r} has no {kind} "
                                     f"{port!r} (its {kind}s: {', '.join(names) or 'none'})")
            if (db, dp) in self.sources:
                old = ".".join(self.sources[(db, dp)])
                raise InputError(f"connect {src} -> {dst}: {dst} is already connected to {old}")
            self.sources[(db, dp)] = (sb, sp)

    # -- structure ----------------------------------------------------------------------
    def order(self) -> list[str]:
        """The evaluation order of the blocks (raises :class:`AlgebraicLoopError` on a cycle).

        Blocks with no dependency between them keep the order in which they were added.
        """
        names = list(self.blocks)
        after: dict[str, set[str]] = {n: set() for n in names}  # src -> dsts depending on it
        needs: dict[str, set[str]] = {n: set() for n in names}
        for (db, dp), (sb, _) in self.sources.items():
            if dp in self.blocks[db].feedthrough_inputs():
                after[sb].add(db)
                needs[db].add(sb)
        order: list[str] = []
        remaining = {n: len(needs[n]) for n in names}
        ready = [n for n in names if remaining[n] == 0]
        while ready:
            name = ready.pop(0)
            order.append(name)
            for dst in sorted(after[name], key=names.index):
                remaining[dst] -= 1
                if remaining[dst] == 0:
                    ready.append(dst)
            ready.sort(key=names.index)
        if len(order) < len(names):
            raise AlgebraicLoopError(
                self._cycle({n for n in names if n not in order}, needs, names))
        return order

    @staticmethod
    def _cycle(nodes: set[str], needs: dict[str, set[str]], names: list[str]) -> list[str]:
        """One cycle among `nodes` (each lies on or after a cycle), in data-flow order,
        starting at its first-declared block."""
        first = names.index
        path = [min(nodes, key=first)]
        while True:  # walk backwards along dependencies until a node repeats
            node = min(needs[path[-1]] & nodes, key=first)
            if node in path:
                cycle = path[path.index(node):][::-1]
                start = cycle.index(min(cycle, key=first))
                return cycle[start:] + cycle[:start]
            path.append(node)

    def unconnected_inputs(self) -> list[str]:
        """Inputs of Python blocks that no connection feeds (``run`` refuses them)."""
        return [f"{name}.{port}" for name, block in self.blocks.items()
                if isinstance(block, Block)
                for port in block.input_names if (name, port) not in self.sources]

    def signal_names(self) -> list[str]:
        """The result's columns: ``time``, then ``<block>.<output>`` in the order of the blocks."""
        return ["time"] + [f"{name}.{port}" for name, block in self.blocks.items()
                           for port in block.output_names]

    # -- running ------------------------------------------------------------------------
    def run(self, stop_time: float) -> np.ndarray:
        """Simulate from ``start_time`` to `stop_time` (a multiple of the step away; equal to
        ``start_time``: just the outputs at ``t0``).

        Returns
        -------
        numpy.ndarray
            Structured, one row per grid point (``N + 1`` rows), fields :meth:`signal_names`.

        Raises
        ------
        SimulationError
            When a block or an FMU fails mid-run; its ``result`` holds the rows computed so far.
        InputError
            For a bad loop (unconnected input, bad sample time, algebraic loop).
        """
        n_steps = _steps(float(stop_time) - self.start_time, self.step, "stop_time - start_time",
                         minimum=0)
        run = _Run(self, n_steps)
        try:
            return run.simulate()
        finally:
            run.free()

    def close(self) -> None:
        """Unload the FMUs' libraries (they are loaded again by a later run)."""
        for block in self.blocks.values():
            if isinstance(block, FMUBlock):
                block.close()

    def __enter__(self) -> Loop:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"Loop(step={self.step:g}, blocks={list(self.blocks)}, "
                f"{len(self.sources)} connections)")


# ============================================================ one run, compiled ==

def _getter(slots: Sequence[int]):
    """A function of the signal vector returning the values at `slots` as a tuple of floats."""
    if len(slots) == 0:
        return lambda values: ()
    if len(slots) == 1:
        slot = slots[0]
        return lambda values: (values[slot],)
    return itemgetter(*slots)


def _failing_block(traceback) -> str:
    """The name of the innermost block runner in `traceback` ("integrator" if none)."""
    name = "integrator"
    while traceback is not None:
        runner = traceback.tb_frame.f_locals.get("self")
        if isinstance(runner, (_PythonRunner, _FMURunner)):
            name = runner.name
        traceback = traceback.tb_next
    return name


class _Run:
    """The buffers, FMU instances and per-block runners of one run of a :class:`Loop`.

    The signal vector :attr:`values` (a ctypes array; slot 0 is the time, then each block's
    outputs, contiguous) is where Python blocks write their outputs and ``fmi2GetReal``
    writes the FMUs' outputs; a recorded row is a copy of it. The continuous states of all
    integrated blocks are one vector :attr:`state`; :attr:`slopes` holds the RK4 stages.
    """

    def __init__(self, loop: Loop, n_steps: int) -> None:
        self.loop, self.n_steps = loop, n_steps
        self.t0, self.h = loop.start_time, loop.step
        unconnected = loop.unconnected_inputs()
        if unconnected:
            raise InputError(f"unconnected inputs: {', '.join(unconnected)}")
        for block in loop.blocks.values():
            if isinstance(block, Block):
                block.start(self.t0, self.h)
        order = loop.order()

        self.slot: dict[tuple[str, str], int] = {}
        for name, block in loop.blocks.items():
            for port in block.output_names:
                self.slot[(name, port)] = len(self.slot) + 1
        names = loop.signal_names()
        self.values = (ctypes.c_double * len(names))()
        self.vector = np.ctypeslib.as_array(self.values)
        self.recorder = Recorder(names, n_steps + 1)

        # The continuous states: ME FMUs' and continuous Python blocks', in block order.
        layout: dict[str, tuple[int, int]] = {}
        size = 0
        for name, block in loop.blocks.items():
            if isinstance(block, FMUBlock) and block.kind == "ME":
                n = len(block.state_names)
            elif isinstance(block, Block) and block.sample_time is None:
                n = len(block.initial_state())
            else:
                continue
            if n:
                layout[name] = (size, size + n)
                size += n
        # ctypes arrays: ME FMUs read and write them through pointers, Python blocks through
        # slices (lists of floats); the state vectors are a few dozen numbers at most.
        self.size = size
        self.state = (ctypes.c_double * max(size, 1))()  # x at t_n, then at each stage
        self.slopes = [(ctypes.c_double * max(size, 1))() for _ in range(4)]  # k1 .. k4

        self.runners: dict[str, _PythonRunner | _FMURunner] = {}
        try:
            for name, block in loop.blocks.items():
                k = None
                if block.sample_time is not None:
                    k = _steps(float(block.sample_time), self.h, f"block {name!r}: sample_time")
                runner_type = _FMURunner if isinstance(block, FMUBlock) else _PythonRunner
                self.runners[name] = runner_type(self, name, block, k, layout.get(name))
        except BaseException:
            self.free()
            raise

        runners = list(self.runners.values())
        self.order = [self.runners[n] for n in order]
        self.me = [r for r in runners if isinstance(r, _FMURunner) and r.me]
        self.cs = [r for r in runners if isinstance(r, _FMURunner) and not r.me]
        self.updating = [r for r in runners
                         if isinstance(r, _PythonRunner) and r.k is not None and r.has_state]
        self.integrated = [r for r in runners if r.states is not None]
        self.stage_order = self._stage_blocks(order)
        staged = {r.name for r in self.stage_order}
        for runner in self.me:
            runner.inputs_change_at_stages = any(
                loop.sources[(runner.name, port)][0] in staged for port in runner.connected)

    def _stage_blocks(self, order: list[str]) -> list:
        """The runners re-evaluated at integrator stages, in evaluation order.

        Those continuous blocks (Python, or ME FMUs) whose outputs the derivatives depend on,
        directly or through the direct feedthrough of other such blocks.
        """
        loop = self.loop
        if not self.integrated:
            return []

        def at_stages(name: str) -> bool:
            block = loop.blocks[name]
            return block.sample_time is None and not (isinstance(block, FMUBlock)
                                                      and block.kind == "CS")

        needed: set[str] = set()
        todo = [(r.name, port) for r in self.integrated for port in loop.blocks[r.name].input_names]
        while todo:
            name, port = todo.pop()
            source = loop.sources.get((name, port))
            if source is None or source[0] in needed or not at_stages(source[0]):
                continue
            needed.add(source[0])
            todo += [(source[0], p) for p in loop.blocks[source[0]].feedthrough_inputs()]
        return [self.runners[n] for n in order if n in needed]

    # -- the steps ------------------------------------------------------------------------
    def simulate(self) -> np.ndarray:
        """Run steps 1-6 of the module docstring for n = 0 .. N-1, then 1-3 at t_N."""
        t0, h, n_steps = self.t0, self.h, self.n_steps
        values, vector, data = self.values, self.vector, self.recorder.data
        begin = [r.begin_step for r in self.me]
        evaluate = [r.evaluate for r in self.order]
        update = [r.update for r in self.updating]
        set_inputs = [r.set_inputs for r in self.cs]
        slopes = [r.derivatives for r in self.integrated]
        advance = [r.advance for r in self.cs]
        integrate = (self._rk4 if self.loop.integrator == "rk4" else self._euler) \
            if self.integrated else None
        n, t, recorded = 0, t0, 0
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
                data[n] = vector        # 3. record
                recorded = n + 1
                if n == n_steps:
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
        except Exception as exc:
            self.recorder.n = recorded
            where = _failing_block(exc.__traceback__)
            raise SimulationError(f"run stopped at t = {t:.17g} in block '{where}': {exc}",
                                  self.recorder.result(), t, where) from exc
        self.recorder.n = recorded
        return self.recorder.result()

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
        """Free the FMU instances."""
        for runner in self.runners.values():
            if isinstance(runner, _FMURunner):
                runner.instance.free()


class _PythonRunner:
    """Evaluates one Python block: gathers its inputs, calls it, writes its outputs."""

    def __init__(self, run: _Run, name: str, block: Block, k: int | None,
                 states: tuple[int, int] | None) -> None:
        self.run, self.name, self.block, self.k, self.states = run, name, block, k, states
        self.values = run.values
        self.inputs = _getter([run.slot[run.loop.sources[(name, p)]] for p in block.input_names])
        self.lo = run.slot[(name, block.output_names[0])] if block.output_names else 0
        self.hi = self.lo + len(block.output_names)
        x0 = tuple(float(v) for v in block.initial_state())
        self.has_state = bool(x0)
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
        y = self.outputs(t, (), self.inputs(self.values))
        try:
            self.values[self.lo:self.hi] = y
        except (TypeError, ValueError):
            self._write(y)

    def _evaluate_source(self, n: int, t: float) -> None:
        y = self.outputs(t, (), ())
        try:
            self.values[self.lo:self.hi] = y
        except (TypeError, ValueError):
            self._write(y)

    def _evaluate_states(self, n: int, t: float) -> None:
        x = self.run.state[self.a:self.b]
        self._write(self.outputs(t, x, self.inputs(self.values)))

    def _evaluate_sampled(self, n: int, t: float) -> None:
        if n % self.k == 0:  # between hits the outputs hold; sampled blocks skip stages
            y = self.outputs(t, self.discrete, self.inputs(self.values))
            try:
                self.values[self.lo:self.hi] = y
            except (TypeError, ValueError):
                self._write(y)

    def update(self, n: int, t: float) -> None:
        if n % self.k == 0:
            self.discrete = self.block.update(t, self.discrete, self.inputs(self.values))

    def derivatives(self, t: float, row: int) -> None:
        run = self.run
        dx = self.block.derivatives(t, run.state[self.a:self.b], self.inputs(self.values))
        try:
            run.slopes[row][self.a:self.b] = dx
        except (TypeError, ValueError):
            raise InputError(f"{type(self.block).__name__}.derivatives returned {dx!r}, expected "
                             f"{self.b - self.a} floats") from None


class _FMURunner:
    """Drives one FMU instance: outputs into the signal vector, inputs from it, steps."""

    def __init__(self, run: _Run, name: str, block: FMUBlock, k: int | None,
                 states: tuple[int, int] | None) -> None:
        self.run, self.name, self.block, self.k, self.states = run, name, block, k, states
        self.me = block.kind == "ME"
        self.instance: FMU2Instance = block.instantiate(name, run.t0)
        loop = run.loop
        lo = run.slot[(name, block.output_names[0])] if block.output_names else 1
        self.outputs = self.instance.real_values(block.variable_outputs, run.values, lo)
        self.connected = [p for p in block.input_names if (name, p) in loop.sources]
        self.inputs = self.instance.real_values(self.connected)
        self.inputs.array[:] = np.nan  # so that the first _set_inputs sets every value
        self.pairs = [(j, run.slot[loop.sources[(name, p)]]) for j, p in enumerate(self.connected)]
        # Inputs are set before reading outputs when some feed through, and always for an ME
        # FMU without states (a function block: nothing else would set them).
        self.feeds_through = bool(block.feedthrough_inputs() & set(self.connected)) or (
            self.me and states is None)
        self.inputs_change_at_stages = False
        self.step = (k or 1) * run.h
        self.jacobian = None
        if block.jacobian is not None:
            of, wrt = block.jacobian
            self.jacobian = (self.instance.real_values(of), self.instance.real_values(wrt),
                             (ctypes.c_double * len(wrt))(), (ctypes.c_double * len(of))(),
                             lo + len(block.variable_outputs))
        # The per-step methods, chosen once (the common case, a plant stepped at every step
        # whose outputs do not feed through, needs no checks).
        self.get_outputs = self.outputs.get
        if self.k is None and not self.feeds_through and self.jacobian is None:
            self.evaluate = self._evaluate_plain
        if self.k is None:
            self.set_inputs = self._set_inputs
            self.advance = self._advance_every_step
        if states is not None:
            offset = _DOUBLE * states[0]
            self.state_ptr = ctypes.c_void_p(ctypes.addressof(run.state) + offset)
            self.slope_ptrs = [ctypes.c_void_p(ctypes.addressof(k) + offset)
                               for k in run.slopes]

    def read_initial_state(self) -> None:
        """Copy the FMU's continuous states into the master's state vector."""
        if self.states is not None:
            self.run.state[self.states[0]:self.states[1]] = \
                self.instance.get_continuous_states().tolist()

    # -- the steps ------------------------------------------------------------------------
    def begin_step(self, n: int, t: float) -> None:
        """ME: time and states at t_n; after an accepted step, fmi2CompletedIntegratorStep."""
        instance = self.instance
        instance.set_time(t)
        if self.states is not None:
            instance.set_continuous_states(self.state_ptr)
        if n > 0:
            enter_event_mode, terminate = instance.completed_integrator_step()
            if terminate:
                raise InputError(f"FMU '{self.name}' asked to terminate the simulation")
            if enter_event_mode:
                self._event_iteration()

    def _event_iteration(self) -> None:
        instance = self.instance
        instance.enter_event_mode()
        changed = False
        while True:
            info = instance.new_discrete_states()
            changed |= bool(info.valuesOfContinuousStatesChanged)
            if info.terminateSimulation:
                raise InputError(f"FMU '{self.name}' asked to terminate the simulation")
            if not info.newDiscreteStatesNeeded:
                break
        instance.enter_continuous_time_mode()
        if changed:
            self.read_initial_state()

    def begin_stage(self, t: float) -> None:
        """ME: time and states of an integrator stage."""
        self.instance.set_time(t)
        if self.states is not None:
            self.instance.set_continuous_states(self.state_ptr)

    def evaluate(self, n: int, t: float) -> None:
        """Outputs into the signal vector (after the inputs, if some feed through)."""
        if self.k is not None and n % self.k:
            return
        if self.feeds_through:
            self._set_inputs()
        self.outputs.get()
        if self.jacobian is not None:
            self._jacobian()

    def _evaluate_plain(self, n: int, t: float) -> None:
        self.get_outputs()

    def _set_inputs(self, n: int = 0) -> None:
        """``fmi2SetReal`` of the connected inputs, when one of them changed (`n` unused: the
        signature of :meth:`set_inputs`)."""
        values, current, changed = self.run.values, self.inputs.values, False
        for j, slot in self.pairs:
            value = values[slot]
            if current[j] != value:
                current[j] = value
                changed = True
        if changed:
            self.inputs.set()

    def derivatives(self, t: float, row: int) -> None:
        """ME: the inputs (at t_n, or at a stage when stage blocks feed them), derivatives."""
        if row == 0 or self.inputs_change_at_stages:
            self._set_inputs()
        self.instance.get_derivatives(self.slope_ptrs[row])

    def set_inputs(self, n: int) -> None:
        """CS, at its sample hits: the inputs computed at t_n."""
        if self.k is None or n % self.k == 0:
            self._set_inputs()

    def advance(self, n: int, t: float) -> None:
        """CS, at its sample hits: ``fmi2DoStep(t_n, T)``."""
        if self.k is None or n % self.k == 0:
            self.instance.do_step(t, self.step)

    def _advance_every_step(self, n: int, t: float) -> None:
        self.instance.do_step(t, self.step)

    def _jacobian(self) -> None:
        of, wrt, seed, column, lo = self.jacobian
        values, m = self.run.values, wrt.n
        for j in range(m):
            seed[j] = 1.0
            self.instance.directional_derivative(of, wrt, seed, column)
            seed[j] = 0.0
            for i in range(of.n):
                values[lo + i * m + j] = column[i]
