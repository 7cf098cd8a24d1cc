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
from dataclasses import dataclass, field, replace
from itertools import product
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from fmi_pd.children import Exit, Interrupted, run_in_children
from fmi_pd.design import GainForm
from fmi_pd.errors import InputError
from fmi_pd.fmi import extraction_root, read_archive, set_extraction_root
from fmi_pd.scenario.checks import CheckOutcome, evaluate_checks, failed_checks
from fmi_pd.scenario.factories import build_loop, plant_fmu_path, scenario_fmu
from fmi_pd.scenario.format import DEFAULT_TIMEOUT, Scenario, load_scenario
from fmi_pd.sim import FMUBlock, SimulationError, read_rows

__all__ = ["RunResult", "RunsInterrupted", "run_scenario", "run_points", "run_box",
           "box_points", "scenario_fmus", "check_runnable", "DEFAULT_TIMEOUT"]


@dataclass(frozen=True)
class RunResult:
    """One simulation of a scenario."""

    scenario: str
    parameters: Mapping[str, float]
    result: np.ndarray
    checks: tuple[CheckOutcome, ...]
    error: str | None = None
    bounds: Mapping[str, float] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)



class RunsInterrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM stopped runs in progress; :attr:`results` holds every point's result
    (the unfinished ones with the rows they completed and an ``interrupted`` error)."""

    def __init__(self, results: list[RunResult]) -> None:
        super().__init__("interrupted")
        self.results = results


def run_scenario(scenario: Scenario | str | Path, overrides: Mapping[str, float] | None = None,
                 bounds: Mapping[str, float] | None = None,
                 unbounded: str = "the scenario was not designed",
                 gain: GainForm | None = None, record_to: str | None = None) -> RunResult:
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
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    if overrides:
        scenario = scenario.with_parameters(overrides)
    loop = build_loop(scenario, gain)
    try:
        result = loop.run(scenario.stop_time, record_to)
        error = _non_finite_output(loop, result)
    except SimulationError as exc:
        result = exc.result
        error = _non_finite_output(loop, result, exc) or str(exc)
    finally:
        loop.close()
    checks = evaluate_checks(scenario, result, error is not None, bounds or {}, unbounded)
    return RunResult(scenario=scenario.name, parameters=dict(scenario.plant.parameters),
                     result=result, checks=checks, error=error, bounds=dict(bounds or {}))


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


_INTERFACES = {"CS": "CoSimulation", "ME": "ModelExchange"}


def scenario_fmus(scenario: Scenario) -> list[Path]:
    """Every FMU the scenario names (the plant and the FMU blocks), each through the archive
    checks (:func:`~fmi_pd.fmi.read_archive`) and with a binary for this platform of the
    interface it is run with: a refused one raises here, before any run."""
    paths, kinds = [plant_fmu_path(scenario)], [scenario.plant_kind]
    for name, table in scenario.blocks.items():
        if table.get("type") == "FMU":
            fmu = table.get("fmu")
            if not isinstance(fmu, str):
                raise InputError(f"{scenario.path} [blocks.{name}] fmu: must name an FMU file "
                                 f"or a built-in plant")
            paths.append(scenario_fmu(scenario, fmu, f"[blocks.{name}] fmu"))
            kinds.append(table.get("kind", "CS"))
    for path, kind in zip(paths, kinds):
        archive = read_archive(path)
        if isinstance(kind, str) and kind in _INTERFACES:  # other kinds: refused by the block
            archive.require_binary(_INTERFACES[kind])
    return paths


def check_runnable(scenario: Scenario, gain: GainForm | None = None) -> None:
    """Refuse, before any run, a scenario whose loop cannot be built or run: a bad FMU (the
    archive checks), a bad block or connection, an unconnected input, an algebraic loop.
    Nothing is instantiated: this reads model descriptions and builds the blocks only."""
    scenario_fmus(scenario)
    build_loop(scenario, gain).validate()


def _in_child(scenario: Scenario, overrides: Mapping[str, float], bounds: Mapping[str, float],
              unbounded: str, gain: GainForm | None, rows: str, extractions: str) -> RunResult:
    """One point, in a child process: the rows go to the file `rows`, the verdicts back."""
    set_extraction_root(extractions)
    run = run_scenario(scenario, overrides, bounds, unbounded, gain, record_to=rows)
    return replace(run, result=run.result[:0])  # the parent reads the rows from the file


def _from_exit(scenario: Scenario, overrides: Mapping[str, float], bounds: Mapping[str, float],
               unbounded: str, rows: Path, ended: Exit) -> RunResult:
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
    if len(result) and "time" in result.dtype.names and len(result.dtype.names) > 1:
        checks = evaluate_checks(scenario, result, True, bounds, unbounded)
    else:
        checks = failed_checks(scenario, error)
    return RunResult(scenario=scenario.name, parameters=dict(scenario.plant.parameters),
                     result=result, checks=checks, error=error, bounds=dict(bounds))


def run_points(scenario: Scenario, points: Sequence[Mapping[str, float]],
               bounds: Mapping[str, float] | None = None, *, workers: int = 1,
               timeout: float | None = None,
               progress: Callable[[int, int], None] | None = None,
               unbounded: str = "the scenario was not designed",
               gain: GainForm | None = None) -> list[RunResult]:
    """Run the scenario at each of `points` (parameter overrides), each in a child process.

    A point whose FMU crashes, calls ``_exit``, hangs past `timeout` or raises gets its own
    verdict (an error naming the block, the signal or exit status and the last completed
    time) with the rows it completed; the other points keep theirs.

    Raises
    ------
    RunsInterrupted
        On SIGINT or SIGTERM (every child ended), with every point's result so far.
    """
    check_runnable(scenario, gain)  # bad input is refused here (exit 2), before any child
    bounds = dict(bounds or {})
    timeout = scenario.timeout if timeout is None else timeout
    folder = Path(tempfile.mkdtemp(prefix="fmi-pd-runs-"))
    try:
        files = [folder / f"{i}.rows" for i in range(len(points))]
        jobs = [(scenario, dict(p), bounds, unbounded, gain, str(f), str(extraction_root()))
                for p, f in zip(points, files)]
        finished = [0]

        def done(index: int, ended: Exit) -> None:
            finished[0] += 1
            if progress:
                progress(finished[0], len(jobs))

        try:
            exits = run_in_children(_in_child, jobs, workers=workers, timeout=timeout,
                                    done=done)
        except Interrupted as stop:
            raise RunsInterrupted([_from_exit(scenario, p, bounds, unbounded, f, e)
                                   for p, f, e in zip(points, files, stop.exits)]) from None
        return [_from_exit(scenario, p, bounds, unbounded, f, e)
                for p, f, e in zip(points, files, exits)]
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def box_points(scenario: Scenario, samples: int = 0, seed: int = 0) -> list[dict[str, float]]:
    """Every vertex of the ``[plant] uncertain`` box, then `samples` seeded interior points
    (a single empty point when the box is empty)."""
    names = list(scenario.plant.uncertain)
    if not names:
        return [{}]
    lows = np.array([scenario.plant.uncertain[n][0] for n in names])
    highs = np.array([scenario.plant.uncertain[n][1] for n in names])
    points = [dict(zip(names, map(float, v))) for v in product(*zip(lows, highs))]
    rng = np.random.default_rng(seed)
    points += [dict(zip(names, map(float, lows + (highs - lows) * rng.random(len(names)))))
               for _ in range(samples)]
    return points


def run_box(scenario: Scenario, bounds: Mapping[str, float] | None = None, samples: int = 0,
            seed: int = 0, workers: int | None = None,
            progress: Callable[[int, int], None] | None = None,
            unbounded: str = "the scenario was not designed",
            gain: GainForm | None = None, timeout: float | None = None) -> list[RunResult]:
    """Run at every point of :func:`box_points` (:func:`run_points`: each in a child process,
    `workers` at a time, one per core by default)."""
    points = box_points(scenario, samples, seed)
    workers = workers if workers is not None else min(len(points), os.cpu_count() or 1)
    return run_points(scenario, points, bounds, workers=workers, timeout=timeout,
                      progress=progress, unbounded=unbounded, gain=gain)
