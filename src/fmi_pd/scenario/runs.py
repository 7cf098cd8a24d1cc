"""Runs of a scenario: one run with its checks, and runs over the uncertain parameter box.

:func:`run_scenario` is a pure function of ``(scenario, overrides, bounds)``: it builds
everything it needs from the scenario, so sweeps over the parameter box can run it in worker
processes (:func:`run_box`, which sends the :class:`~fmi_pd.scenario.format.Scenario` itself).
A plant that fails mid-run does not lose the rows computed so far: they are in
:attr:`RunResult.result` with the error in :attr:`RunResult.error`. :func:`run_points` (and
:func:`run_box`) run each point in a child process (:mod:`fmi_pd.children`), so that an FMU
that crashes or hangs ends only its own point's run, with a verdict and its completed rows.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import threading
import warnings
from dataclasses import dataclass, field, replace
from itertools import product
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from fmi_pd.children import Exit, Interrupted, run_in_children
from fmi_pd.design import GainForm
from fmi_pd.errors import InputError
from fmi_pd.fmi import (
    INTERFACES,
    extraction_root,
    parameter_values,
    read_archive,
    read_description,
    set_extraction_root,
)
from fmi_pd.scenario.checks import (
    CheckMonitor,
    CheckOutcome,
    evaluate_checks,
    failed_checks,
    with_hypotheses,
)
from fmi_pd.scenario.factories import (
    build_loop,
    fmu_blocks,
    plant_fmu_path,
    plant_fmus,
    plant_system,
    point_starts,
)
from fmi_pd.scenario.format import DEFAULT_TIMEOUT, Scenario, load_scenario
from fmi_pd.scenario.hypotheses import (
    Assumptions,
    HypothesisMonitor,
    HypothesisPlan,
    HypothesisResult,
    held_hypotheses,
    plan_hypotheses,
)
from fmi_pd.sim import FMUBlock, SimulationError, read_rows
from fmi_pd.sim.results import RunEnd, result_dtype

__all__ = ["RunResult", "Terms", "RunsInterrupted", "run_scenario", "run_points", "run_batch",
           "check_points", "run_box", "box_points", "batches", "scenario_fmus",
           "check_runnable", "DEFAULT_TIMEOUT", "SAMPLERS"]


@dataclass(frozen=True)
class RunResult:
    """One simulation of a scenario."""

    scenario: str
    parameters: Mapping[str, float]
    result: np.ndarray
    checks: tuple[CheckOutcome, ...]
    error: str | None = None
    bounds: Mapping[str, float] = field(default_factory=dict)
    ended: str | None = None  # an FMU ended the run before its stop time (not an error)
    notes: tuple[str, ...] = ()  # what the FMU blocks skipped (String outputs)
    hypotheses: HypothesisResult | None = None  # Theorem 2's, when a check uses its bounds

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)


@dataclass(frozen=True)
class Terms:
    """What the runs of a scenario take from its design: the PD law's gain, the bounds of
    the checks (``theorem2.e``, ``theorem2.de``), why there are none, and the hypotheses
    the bounds rest on (held against every run whose checks use them)."""

    bounds: Mapping[str, float] = field(default_factory=dict)
    unbounded: str = "the scenario was not designed"
    gain: GainForm | None = None
    assumptions: Assumptions | None = None

    def plan(self, scenario: Scenario, loop: Any) -> HypothesisPlan | None:
        """The hypotheses on `loop`'s signals (None when no check uses Theorem 2's bounds
        or the design gave none)."""
        if self.assumptions is None or scenario.plant.ssp or not any(
                c.of_theorem2 for c in scenario.checks):
            return None
        values = parameter_values(read_description(plant_fmu_path(scenario)))
        values.update(scenario.plant.parameters)
        values.update(scenario.plant_start)
        return plan_hypotheses(scenario, self.assumptions, loop, values)



class RunsInterrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM stopped runs in progress; :attr:`results` holds every point's result
    (the unfinished ones with the rows they completed and an ``interrupted`` error)."""

    def __init__(self, results: list[RunResult]) -> None:
        super().__init__("interrupted")
        self.results = results


def run_scenario(scenario: Scenario | str | Path, overrides: Mapping[str, float] | None = None,
                 bounds: Mapping[str, float] | None = None,
                 unbounded: str = "the scenario was not designed",
                 gain: GainForm | None = None, record_to: str | None = None,
                 assumptions: Assumptions | None = None) -> RunResult:
    """Simulate a scenario with some plant parameters overridden, and check the result.

    This runs in the calling process; :func:`run_points` runs each point in a child process
    of its own (what the commands do with FMUs that may crash or hang).

    Parameters
    ----------
    scenario : Scenario or path
        The scenario (a path is loaded).
    overrides : mapping, optional
        Plant parameter values for this run (a vertex of the uncertain box, say).
    bounds : mapping, optional
        ``{"theorem2.e": ..., "theorem2.de": ...}`` for checks that use the design's
        bounds (computed by :func:`fmi_pd.scenario.design_step.design_scenario`); a check
        whose bound is missing fails, saying `unbounded`.
    unbounded : str
        Why the bounds are missing, for those checks' verdicts.
    gain : GainForm, optional
        The designed gain of the PD law (see :func:`~fmi_pd.scenario.factories.build_loop`).
    record_to : path, optional
        Keep the rows in this file as they come (:func:`~fmi_pd.sim.results.read_rows`).
    assumptions : Assumptions, optional
        The hypotheses of Theorem 2 the design's bounds rest on
        (:attr:`DesignReport.assumptions`): each check of a ``theorem2.*`` bound says
        whether they held (:mod:`fmi_pd.scenario.hypotheses`).
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    if overrides:
        scenario = scenario.with_parameters(overrides)
    terms = Terms(dict(bounds or {}), unbounded, gain, assumptions)
    loop = build_loop(scenario, gain)
    error = early = None
    try:
        result = loop.run(scenario.stop_time, record_to)
        early = str(loop.ended) if loop.ended is not None else None
        error = _non_finite_output(loop, result)
    except SimulationError as exc:
        result = exc.result
        error = _non_finite_output(loop, result, exc) or str(exc)
    finally:
        loop.close()
    why = early or (f"it stopped at t = {result['time'][-1]:.6g} on an error (below)"
                    if error is not None and len(result) else "")
    checks, held = _judged(scenario, terms, loop, result, error is not None, why)
    notes = tuple(n for block in loop.blocks.values() for n in getattr(block, "notes", ()))
    return RunResult(scenario=scenario.name, parameters=dict(scenario.plant.parameters),
                     result=result, checks=checks, error=error, bounds=dict(terms.bounds),
                     ended=early, notes=notes, hypotheses=held)


def _judged(scenario: Scenario, terms: Terms, loop: Any, result: np.ndarray, failed: bool,
            early: str) -> tuple[tuple[CheckOutcome, ...], HypothesisResult | None]:
    """A whole recorded run held against the checks and Theorem 2's hypotheses."""
    checks = evaluate_checks(scenario, result, failed, terms.bounds, terms.unbounded,
                             early=early)
    plan = terms.plan(scenario, loop)
    held = held_hypotheses(plan, result) if plan is not None and len(result) else None
    return with_hypotheses(scenario, checks, held), held


def _non_finite_output(loop: Any, result: np.ndarray,
                       error: SimulationError | None = None) -> str | None:
    """The first FMU output that became NaN or infinite, named (None if there is none): an
    FMU that returns such a value with an OK status fails there, and a failure further down
    the loop (`error`) is only its consequence."""
    fmu_columns = [f"{name}.{port}" for name, block in loop.blocks.items()
                   if isinstance(block, FMUBlock) for port in block.variable_outputs]
    first = None
    for column in fmu_columns:
        bad = np.flatnonzero(~np.isfinite(result[column]))
        if len(bad) and (first is None or bad[0] < first[0]):
            first = (int(bad[0]), column)
    if first is None:
        return None
    row, column = first
    block, variable = column.split(".", 1)
    became = (f"FMU '{block}' output '{variable}' became {result[column][row]} at "
              f"t = {result['time'][row]:.17g}")
    if error is None:
        return f"{became} (with an OK status; the run went on to its stop time)"
    return f"run stopped at t = {error.time:.17g}: {became} (then: {error})"


def scenario_fmus(scenario: Scenario) -> list[Path]:
    """Every FMU the scenario names (the plant, or the components of its SSP, and the FMU
    blocks), each through the archive checks (:func:`~fmi_pd.fmi.read_archive`) and with a
    binary for this platform of the interface it is run with: a refused one raises here,
    before any run."""
    paths = list(plant_fmus(scenario).values())
    kinds = [scenario.plant_kind] * len(paths)
    if scenario.plant.ssp:  # each component as the SSP says it is run
        short = {interface: kind for kind, interface in INTERFACES.items()}
        kinds = [short.get(c.implementation, scenario.plant_kind)
                 for c in plant_system(scenario).components]
    for name, path in fmu_blocks(scenario).items():
        paths.append(path)
        kinds.append(scenario.blocks[name].get("kind", "CS"))
    for path, kind in zip(paths, kinds):
        archive = read_archive(path)
        if isinstance(kind, str) and kind in INTERFACES:  # other kinds: refused by the block
            archive.require_binary(INTERFACES[kind])
    return paths


def check_runnable(scenario: Scenario, gain: GainForm | None = None) -> None:
    """Refuse, before any run, a scenario whose loop cannot be built or run: a bad FMU (the
    archive checks), a bad block or connection, an unconnected input, an algebraic loop.
    Nothing is instantiated: this reads model descriptions and builds the blocks only."""
    scenario_fmus(scenario)
    build_loop(scenario, gain).validate()


def _in_child(scenario: Scenario, overrides: Mapping[str, float], terms: Terms, rows: str,
              extractions: str) -> RunResult:
    """One point, in a child process: the rows go to the file `rows`, the verdicts back."""
    set_extraction_root(extractions)
    run = run_scenario(scenario, overrides, terms.bounds, terms.unbounded, terms.gain,
                       record_to=rows, assumptions=terms.assumptions)
    return replace(run, result=run.result[:0])  # the parent reads the rows from the file


def _from_exit(scenario: Scenario, overrides: Mapping[str, float], terms: Terms, rows: Path,
               ended: Exit) -> RunResult:
    """The result of one point from how its child ended and the rows it completed."""
    result, active = read_rows(rows) if rows.exists() else (np.zeros(0, [("time", float)]), None)
    if ended.ok:
        return replace(ended.value, result=result)
    scenario = scenario.with_parameters(overrides) if overrides else scenario
    last = f"t = {result['time'][-1]:.6g}" if len(result) else "the start"
    where = f" in block '{active}'" if active else ""
    error = {"died": f"the run's process died ({ended.status}){where}; last completed "
                     f"time {last}",
             "timed out": f"timed out {ended.status} (wall clock){where}; last completed time "
                          f"{last}",
             "interrupted": f"interrupted; last completed time {last}",
             "raised": str(ended.value)}[ended.kind]
    held = None
    if len(result) and "time" in result.dtype.names and len(result.dtype.names) > 1:
        checks, held = _judged(scenario, terms, build_loop(scenario, terms.gain), result, True,
                               f"it stopped at t = {result['time'][-1]:.6g} ({ended.kind})")
    else:
        checks = failed_checks(scenario, error)
    return RunResult(scenario=scenario.name, parameters=dict(scenario.plant.parameters),
                     result=result, checks=checks, error=error, bounds=dict(terms.bounds),
                     hypotheses=held)


def run_points(scenario: Scenario, points: Sequence[Mapping[str, float]],
               bounds: Mapping[str, float] | None = None, *, workers: int = 1,
               timeout: float | None = None,
               progress: Callable[[int, int], None] | None = None,
               unbounded: str = "the scenario was not designed",
               gain: GainForm | None = None,
               assumptions: Assumptions | None = None,
               stop: threading.Event | None = None) -> list[RunResult]:
    """Run the scenario at each of `points` (parameter overrides), each in a child process.

    A point whose FMU crashes, calls ``_exit``, hangs past `timeout` or raises gets its own
    verdict (an error naming the block, the signal or exit status and the last completed
    time) with the rows it completed; the other points keep theirs.

    Raises
    ------
    RunsInterrupted
        On SIGINT or SIGTERM, or when `stop` is set (every child ended), with every point's
        result so far.
    """
    check_runnable(scenario, gain)  # bad input is refused here (exit 2), before any child
    terms = Terms(dict(bounds or {}), unbounded, gain, assumptions)
    timeout = scenario.timeout if timeout is None else timeout
    folder = Path(tempfile.mkdtemp(prefix="fmi-pd-runs-"))
    try:
        files = [folder / f"{i}.rows" for i in range(len(points))]
        jobs = [(scenario, dict(p), terms, str(f), str(extraction_root()))
                for p, f in zip(points, files)]
        finished = [0]

        def done(index: int, ended: Exit) -> None:
            finished[0] += 1
            if progress:
                progress(finished[0], len(jobs))

        try:
            exits = run_in_children(_in_child, jobs, workers=workers, timeout=timeout,
                                    done=done, stop=stop)
        except Interrupted as stop:
            raise RunsInterrupted([_from_exit(scenario, p, terms, f, e)
                                   for p, f, e in zip(points, files, stop.exits)]) from None
        return [_from_exit(scenario, p, terms, f, e)
                for p, f, e in zip(points, files, exits)]
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def run_batch(scenario: Scenario, points: Sequence[Mapping[str, float]],
              bounds: Mapping[str, float] | None = None,
              unbounded: str = "the scenario was not designed",
              gain: GainForm | None = None,
              assumptions: Assumptions | None = None) -> list[RunResult]:
    """Run the scenario at `points` in lockstep, in this process: one FMU instance per point,
    all stepped together (:meth:`~fmi_pd.sim.Loop.run_batch`); each point's verdicts come from
    the checks reduced online (:class:`~fmi_pd.scenario.checks.CheckMonitor`), so no rows
    are kept (:attr:`RunResult.result` is empty). A point whose FMU fails or ends the run
    gets its own verdict; the others go on. Theorem 2's hypotheses are reduced online too
    (:class:`~fmi_pd.scenario.hypotheses.HypothesisMonitor`).
    """
    bounds = dict(bounds or {})
    terms = Terms(bounds, unbounded, gain, assumptions)
    loop = build_loop(scenario, gain)
    try:
        names = loop.signal_names()
        monitor = CheckMonitor(scenario, names, len(points), bounds, unbounded)
        plan = terms.plan(scenario, loop)
        held = HypothesisMonitor(plan, names, points) if plan is not None else None
        columns, consume = _consumers([monitor] if held is None else [monitor, held])
        run = loop.run_batch(scenario.stop_time, len(points), point_starts(scenario, points),
                             columns=[names[i] for i in columns], consumer=consume)
    finally:
        loop.close()
    stops = run.stops
    rows = [stops[i].rows if i in stops else run.rows for i in range(len(points))]
    failed = [i in stops and not stops[i].ended for i in range(len(points))]
    early = [_early(stops[i], scenario.stop_time) if i in stops else ""
             for i in range(len(points))]
    outcomes = monitor.outcomes(failed, rows, early)
    hypotheses = held.results() if held is not None else [None] * len(points)
    outcomes = [with_hypotheses(scenario, o, h) for o, h in zip(outcomes, hypotheses)]
    empty = np.zeros(0, result_dtype(names))
    notes = tuple(n for block in loop.blocks.values() for n in getattr(block, "notes", ()))
    return [RunResult(scenario=scenario.name,
                      parameters={**scenario.plant.parameters, **dict(p)}, result=empty,
                      checks=outcomes[i],
                      error=stops[i].describe() if i in stops and not stops[i].ended else None,
                      bounds=bounds, notes=notes,
                      ended=early[i] if i in stops and stops[i].ended else None,
                      hypotheses=hypotheses[i])
            for i, p in enumerate(points)]


def _consumers(monitors: Sequence[Any]) -> tuple[list[int], Callable]:
    """The columns several online reductions read (in one order, ``time`` first) and one
    consumer that hands each its own columns of every chunk."""
    columns: list[int] = []
    for monitor in monitors:
        columns += [c for c in monitor.columns if c not in columns]
    where = {c: i for i, c in enumerate(columns)}
    picks = [np.array([where[c] for c in monitor.columns], dtype=np.intp) for monitor in monitors]

    def consume(rows: np.ndarray, first: int, limits: np.ndarray) -> None:
        for monitor, pick in zip(monitors, picks):
            monitor.consume(rows[:, pick], first, limits)
    return columns, consume


def _early(stop: Any, stop_time: float) -> str:
    """Why a point's run ended before its stop time, for its checks' lines."""
    if stop.ended:
        return str(RunEnd(stop.block, stop.time, stop_time))
    return f"it stopped at t = {stop.time:.6g} on an error (below)"


def _batch_in_child(scenario: Scenario, points: list[dict[str, float]], terms: Terms,
                    extractions: str) -> list[RunResult]:
    set_extraction_root(extractions)
    return run_batch(scenario, points, terms.bounds, terms.unbounded, terms.gain,
                     terms.assumptions)


def batches(count: int, size: int) -> list[list[int]]:
    """Point indices ``0 .. count-1`` in consecutive batches of at most `size`."""
    return [list(range(i, min(i + size, count))) for i in range(0, count, max(1, size))]


def check_points(scenario: Scenario, points: Sequence[Mapping[str, float]],
                 bounds: Mapping[str, float] | None = None, *, workers: int = 1,
                 batch_size: int = 64, timeout: float | None = None,
                 progress: Callable[[int, int], None] | None = None,
                 unbounded: str = "the scenario was not designed",
                 gain: GainForm | None = None, executor: Any = None,
                 assumptions: Assumptions | None = None) -> list[RunResult]:
    """Verdicts at many points: batches of up to `batch_size` points run in lockstep
    (:func:`run_batch`), each batch in a child process.

    A batch whose process dies or hangs is split in two and the halves run again, until the
    point that kills it is alone; that point is then run on its own, recording its rows to a
    file (:func:`run_points`), so its verdict names the block, the signal or exit status and
    the last completed time, and keeps its rows. Every other point keeps its own verdict.
    A batch that raises is split the same way; a point that then runs on its own says why in
    its notes (a batch that raises for every point would otherwise only be slow).

    Parameters
    ----------
    executor : object, optional
        Runs the batches (:class:`~fmi_pd.scenario.cluster.LocalChildren` by default, with
        `workers` children at a time; :class:`~fmi_pd.scenario.cluster.DaskExecutor` on a
        Dask cluster).
    """
    from fmi_pd.scenario.cluster import LocalChildren

    check_runnable(scenario, gain)
    bounds = dict(bounds or {})
    terms = Terms(bounds, unbounded, gain, assumptions)
    timeout = scenario.timeout if timeout is None else timeout
    executor = executor or LocalChildren(workers)
    results: list[RunResult | None] = [None] * len(points)
    done = [0]
    queue = batches(len(points), batch_size)
    alone: list[int] = []
    raised: dict[int, str] = {}  # point -> the error of the last batch of it that raised

    def finished(indices: list[int], ended: Exit) -> None:
        if ended.kind == "raised":
            raised.update(dict.fromkeys(indices, str(ended.value).partition("\n")[0]))
        if ended.ok:
            for i, run in zip(indices, ended.value):
                results[i] = run
            done[0] += len(indices)
            if progress:
                progress(done[0], len(points))
        elif len(indices) > 1:  # split it until the point that kills it is alone
            half = len(indices) // 2
            queue.extend([indices[:half], indices[half:]])
        else:
            alone.append(indices[0])

    try:
        while queue:
            round_, queue[:] = list(queue), []
            executor.run(scenario, [[dict(points[i]) for i in b] for b in round_], terms,
                         timeout, lambda k, ended: finished(round_[k], ended))
        if alone:
            single = run_points(scenario, [points[i] for i in alone], bounds,
                                workers=workers, timeout=timeout, unbounded=unbounded,
                                gain=gain, assumptions=assumptions)
            for i, run in zip(alone, single):
                if i in raised:
                    run = replace(run, notes=(*run.notes, f"ran on its own: its lockstep batch "
                                                          f"raised: {raised[i]}"))
                results[i] = run
                done[0] += 1
                if progress:
                    progress(done[0], len(points))
    except (Interrupted, RunsInterrupted):
        raise RunsInterrupted([r if r is not None else _interrupted(scenario, p, bounds)
                               for r, p in zip(results, points)]) from None
    return [r for r in results if r is not None]


def _interrupted(scenario: Scenario, point: Mapping[str, float],
                 bounds: Mapping[str, float]) -> RunResult:
    """The result of a point that an interruption kept from running."""
    return RunResult(scenario=scenario.name,
                     parameters={**scenario.plant.parameters, **dict(point)},
                     result=np.zeros(0, [("time", float)]),
                     checks=failed_checks(scenario, _UNFINISHED),
                     error=_UNFINISHED, bounds=dict(bounds))


#: A point whose batch an interruption stopped (running, or not yet started).
_UNFINISHED = "interrupted before its batch finished"


#: How interior points of the box are drawn (``--sampler``).
SAMPLERS = ("uniform", "lhs", "sobol")


def box_points(scenario: Scenario, samples: int = 0, seed: int = 0,
               sampler: str = "uniform") -> list[dict[str, float]]:
    """Every vertex of the ``[plant] uncertain`` box, then `samples` interior points drawn by
    `sampler` (uniform, Latin hypercube or scrambled Sobol', :mod:`scipy.stats.qmc`) with
    `seed`: the same seed gives the same points (a single empty point when the box is empty).
    """
    if sampler not in SAMPLERS:
        raise InputError(f"--sampler: must be one of {', '.join(SAMPLERS)}, got {sampler!r}")
    names = list(scenario.plant.uncertain)
    if not names:
        return [{}]
    lows = np.array([scenario.plant.uncertain[n][0] for n in names])
    highs = np.array([scenario.plant.uncertain[n][1] for n in names])
    points = [dict(zip(names, map(float, v))) for v in product(*zip(lows, highs))]
    if samples:
        from scipy.stats import qmc  # here: importing scipy.stats takes a second

        if sampler == "uniform":
            unit = np.random.default_rng(seed).random((samples, len(names)))
        elif sampler == "lhs":
            unit = qmc.LatinHypercube(d=len(names), seed=seed).random(samples)
        else:  # the sequence's first points: its balance is exact only for a power of 2,
            with warnings.catch_warnings():  # which scipy warns of; any count is still fine
                warnings.simplefilter("ignore", UserWarning)
                unit = qmc.Sobol(d=len(names), scramble=True, seed=seed).random(samples)
        points += [dict(zip(names, map(float, lows + (highs - lows) * u))) for u in unit]
    return points


def run_box(scenario: Scenario, bounds: Mapping[str, float] | None = None, samples: int = 0,
            seed: int = 0, workers: int | None = None,
            progress: Callable[[int, int], None] | None = None,
            unbounded: str = "the scenario was not designed",
            gain: GainForm | None = None, timeout: float | None = None,
            assumptions: Assumptions | None = None) -> list[RunResult]:
    """Run at every point of :func:`box_points` (:func:`run_points`: each in a child process,
    `workers` at a time, one per core by default)."""
    points = box_points(scenario, samples, seed)
    workers = workers if workers is not None else min(len(points), os.cpu_count() or 1)
    return run_points(scenario, points, bounds, workers=workers, timeout=timeout,
                      progress=progress, unbounded=unbounded, gain=gain,
                      assumptions=assumptions)
