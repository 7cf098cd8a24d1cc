"""The fixed-step co-simulation master: a declared block graph run on the grid ``t_n = t0 + n h``.

A :class:`Loop` holds named blocks (:class:`~fmi_pd.sim.block.Block` s: Python blocks and
:class:`~fmi_pd.sim.fmu_block.FMUBlock` s alike) and connections ``"src.port" -> "dst.port"``
(one source per input; an FMU input left unconnected keeps its start value). ``run`` returns
the result as a structured array (:mod:`fmi_pd.sim.results`); the run itself is a
:class:`~fmi_pd.sim.stepper.Stepper`.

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

The Jacobi master (``master="jacobi"``)
---------------------------------------
The default above is Gauss-Seidel: the Python blocks (the controller) compute at ``t_n``
from the FMUs' outputs at ``t_n``, ``u_n = C(t_n, y_n)``, before the plant steps. Most other
masters (libcosim's fixed-step algorithm among them) are Jacobi: every FMU steps with the
inputs it had at the start of the step, then all outputs are transferred. When such a
master runs the loop exported by :mod:`fmi_pd.export` (the Python blocks as one
Co-Simulation FMU, :mod:`fmi_pd.export.controller`), the controller sees the plant one step
late: ``u_n = C(t_n, y_{n-1})``, with ``y_{-1} = y_0`` (the values propagated in
initialization). With ``master="jacobi"`` this master does the same, and only this changes:

* at ``n = 0`` phase 2 is as above (the initialization);
* at ``n >= 1`` phase 2 first evaluates the Python blocks, in evaluation order, with the
  FMU outputs still at their ``t_{n-1}`` values, then reads the CS FMUs' outputs at ``t_n``
  without setting their inputs first (an FMU's outputs at ``t_n`` come from the inputs it
  had over its step);
* after phase 5 (the CS FMUs have their inputs), the blocks evaluated at integrator stages
  are evaluated once more at ``t_n``, now with the FMU outputs at ``t_n``, so that the
  continuous states of Python blocks (a DC motor) are integrated over ``[t_n, t_{n+1}]``
  with the FMU outputs at the start of the step at every stage, as an FMU holding its
  inputs over a step integrates its own.

So the recorded Python outputs at ``t_n`` (``pd.u``, ``pd.e``, ...) are those computed from
``y_{n-1}``, as the exported FMU reports them. Model Exchange FMUs are refused: the master
integrates them stage by stage with the controller, so they have no step to be late by.

A cycle in the graph of direct-feedthrough dependencies is an algebraic loop: ``run`` and
``order`` raise :class:`AlgebraicLoopError` naming the blocks (break it with a block whose
outputs are states, e.g. a filter, or an explicit delay).

Example
-------
The AGV of Appendix A with the PD law of eq. 18 (``u = 3 (50 e + 10 de)``):

>>> import math
>>> from fmi_pd.blocks import Expression, PDLaw
>>> from fmi_pd.build import builtin_fmu
>>> from fmi_pd.sim import FMUBlock, Loop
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

import math
from collections import Counter
from dataclasses import dataclass
from typing import Callable, Iterable, Mapping, Sequence, Union

import numpy as np

from fmi_pd.errors import InputError
from fmi_pd.sim.block import Block, check_name
from fmi_pd.sim.results import RunEnd
from fmi_pd.sim.stepper import INTEGRATORS, MASTERS, Stepper, Stop, steps

__all__ = ["Loop", "AlgebraicLoopError", "BatchRun", "INTEGRATORS", "MASTERS"]

Ports = Union[str, Sequence[str]]


@dataclass(frozen=True)
class BatchRun:
    """What :meth:`Loop.run_batch` returns.

    Attributes
    ----------
    stops : dict
        Point index -> :class:`~fmi_pd.sim.stepper.Stop` for the points that stopped early.
    results : list of numpy.ndarray or None
        Each point's result (its valid rows), unless the rows went to a consumer.
    rows : int
        Rows the run recorded (the grid points reached).
    """

    stops: dict[int, Stop]
    results: list[np.ndarray] | None
    rows: int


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
    master : {"gauss-seidel", "jacobi"}
        When the Python blocks see the FMUs' outputs: at the same step (default), or one step
        late as under a Jacobi master (see the module docstring).
    blocks : mapping of str to block, optional
        Blocks to :meth:`add`, by name.
    connections : iterable of (source, destination), optional
        Pairs to :meth:`connect`.
    """

    def __init__(self, step: float, *, start_time: float = 0.0, integrator: str = "rk4",
                 master: str = "gauss-seidel", blocks: Mapping[str, Block] | None = None,
                 connections: Iterable[tuple[Ports, Ports]] = ()) -> None:
        if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
            raise InputError(f"step: must be a positive number, got {step!r}")
        if integrator not in INTEGRATORS:
            raise InputError(f"integrator: must be one of {INTEGRATORS}, got {integrator!r}")
        if master not in MASTERS:
            raise InputError(f"master: must be one of {MASTERS}, got {master!r}")
        self.step, self.start_time, self.integrator = float(step), float(start_time), integrator
        self.master = master
        #: After :meth:`run`: which FMU ended that run before its stop time, or None.
        self.ended: RunEnd | None = None
        self.blocks: dict[str, Block] = {}
        self.sources: dict[tuple[str, str], tuple[str, str]] = {}  # (dst, port) -> (src, port)
        for name, block in (blocks or {}).items():
            self.add(name, block)
        for source, destination in connections:
            self.connect(source, destination)

    # -- declaring ----------------------------------------------------------------------
    def add(self, name: str, block: Block) -> Block:
        """Add `block` under `name` (the prefix of its signals in the result); returns it."""
        check_name(name, "block name")
        if name in self.blocks:
            raise InputError(f"block {name!r} is already in the loop")
        if not isinstance(block, Block):
            raise InputError(f"block {name!r}: {type(block).__name__} is not a Block")
        for kind, ports in (("input", block.input_names), ("output", block.output_names)):
            for port in ports:
                check_name(port, f"{kind} of block {name!r}")
            if len(set(ports)) != len(ports):
                repeated = sorted(p for p, n in Counter(ports).items() if n > 1)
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
        """Inputs that no connection feeds, of blocks that need all theirs (``run`` refuses
        them; an FMU's unconnected inputs keep their start values)."""
        return [f"{name}.{port}" for name, block in self.blocks.items()
                if block.inputs_required
                for port in block.input_names if (name, port) not in self.sources]

    def validate(self) -> list[str]:
        """Check that the loop can run (every required input connected, no algebraic loop);
        returns the evaluation order.

        Raises
        ------
        InputError
            Naming the unconnected inputs, or the blocks of a cycle
            (:class:`AlgebraicLoopError`).
        """
        unconnected = self.unconnected_inputs()
        if unconnected:
            raise InputError(f"unconnected inputs: {', '.join(unconnected)}")
        return self.order()

    def signal_names(self) -> list[str]:
        """The result's columns: ``time``, then ``<block>.<output>`` in the order of the blocks."""
        return ["time"] + [f"{name}.{port}" for name, block in self.blocks.items()
                           for port in block.output_names]

    # -- running ------------------------------------------------------------------------
    def run(self, stop_time: float, record_to: str | None = None) -> np.ndarray:
        """Simulate from ``start_time`` to `stop_time` (a multiple of the step away; equal to
        ``start_time``: just the outputs at ``t0``).

        Parameters
        ----------
        stop_time : float
        record_to : path, optional
            Also keep the rows in this file as they come (read with
            :func:`~fmi_pd.sim.results.read_rows`, even if this process dies).

        Returns
        -------
        numpy.ndarray
            Structured, one row per grid point (``N + 1`` rows), fields :meth:`signal_names`;
            fewer when an FMU ended the simulation itself (then :attr:`ended` says which and
            when, and the last row is that of the last grid point it reached).

        Raises
        ------
        SimulationError
            When a block or an FMU fails mid-run; its ``result`` holds the rows computed so far.
        InputError
            For a bad loop (unconnected input, bad sample time, algebraic loop).
        """
        n_steps = steps(float(stop_time) - self.start_time, self.step, "stop_time - start_time",
                        minimum=0)
        self.ended = None
        run = Stepper(self, n_steps, record_to)
        try:
            result = run.simulate()
            self.ended = run.ended
            return result
        finally:
            run.free()

    def run_batch(self, stop_time: float, points: int,
                  starts: Mapping[str, Sequence[Mapping[str, float]]] | None = None,
                  columns: Sequence[str] | None = None,
                  consumer: Callable[[np.ndarray, int, np.ndarray], None] | None = None
                  ) -> BatchRun:
        """Simulate `points` points in lockstep (one FMU instance per point and FMU block).

        Parameters
        ----------
        stop_time : float
        points : int
            The batch size ``N``.
        starts : mapping, optional
            ``{block: [start values of each point]}``: what differs between the points (the
            parameters of an FMU block, say).
        columns : sequence of str, optional
            Record only these signals (names of :meth:`signal_names`).
        consumer : callable, optional
            ``consumer(rows, first, limits)`` with the recorded rows chunk by chunk, each
            ``(r, k, N)`` (``(r, k)`` for one point) from row `first` on, instead of keeping
            them; ``limits[i]`` is how many rows are point `i`'s own.

        Returns
        -------
        BatchRun
            The points that stopped early (and why), and, without a consumer, every point's
            result.

        Raises
        ------
        SimulationError
            When a Python block fails (its code is the same for every point); an FMU that
            fails stops only its point.
        """
        n_steps = steps(float(stop_time) - self.start_time, self.step, "stop_time - start_time",
                        minimum=0)
        names = self.signal_names()
        indices = None
        if columns is not None:
            unknown = [c for c in columns if c not in names]
            if unknown:
                raise InputError(f"columns: no signal {unknown[0]!r}")
            indices = [names.index(c) for c in columns]
        run = Stepper(self, n_steps, points=points, starts=starts, columns=indices,
                      consumer=consumer)
        try:
            run.step_loop()
            results = None
            if consumer is None:
                results = [run.recorder.result(i, run.stops[i].rows if i in run.stops else None)
                           for i in range(points)]
            return BatchRun(dict(run.stops), results, run.recorder.n)
        finally:
            run.free()

    def close(self) -> None:
        """Free what the blocks hold between runs (FMUs: their libraries and unzipped files;
        a later run loads them again)."""
        for block in self.blocks.values():
            block.close()

    def __enter__(self) -> Loop:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        master = "" if self.master == "gauss-seidel" else f", master={self.master!r}"
        return (f"Loop(step={self.step:g}{master}, blocks={list(self.blocks)}, "
                f"{len(self.sources)} connections)")
