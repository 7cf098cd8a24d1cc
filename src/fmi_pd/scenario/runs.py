"""Runs of a scenario: one run with its checks, and runs over the uncertain parameter box.

:func:`run_scenario` is a pure function of ``(scenario, overrides, bounds)``: it builds
everything it needs from the scenario, so sweeps over the parameter box can run it in worker
processes (:func:`run_box`, which sends the :class:`~fmi_pd.scenario.format.Scenario` itself).
A plant that fails mid-run does not lose the rows computed so far: they are in
:attr:`RunResult.result` with the error in :attr:`RunResult.error`.
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from itertools import product
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from fmi_pd.design import GainForm
from fmi_pd.scenario.checks import CheckOutcome, evaluate_checks
from fmi_pd.scenario.factories import build_loop
from fmi_pd.scenario.format import Scenario, load_scenario
from fmi_pd.sim import SimulationError

__all__ = ["RunResult", "run_scenario", "run_box", "box_points"]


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



def run_scenario(scenario: Scenario | str | Path, overrides: Mapping[str, float] | None = None,
                 bounds: Mapping[str, float] | None = None,
                 unbounded: str = "the scenario was not designed",
                 gain: GainForm | None = None) -> RunResult:
    """Simulate a scenario with some plant parameters overridden, and check the result.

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
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    if overrides:
        scenario = scenario.with_parameters(overrides)
    loop = build_loop(scenario, gain)
    error = None
    try:
        result = loop.run(scenario.stop_time)
    except SimulationError as exc:
        result, error = exc.result, str(exc)
    checks = evaluate_checks(scenario, result, error is not None, bounds or {}, unbounded)
    return RunResult(scenario=scenario.name, parameters=dict(scenario.plant.parameters),
                     result=result, checks=checks, error=error, bounds=dict(bounds or {}))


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


def _run_worker(args: tuple) -> RunResult:
    return run_scenario(*args)


def run_box(scenario: Scenario, bounds: Mapping[str, float] | None = None, samples: int = 0,
            seed: int = 0, workers: int | None = None,
            progress: Callable[[int, int], None] | None = None,
            unbounded: str = "the scenario was not designed",
            gain: GainForm | None = None) -> list[RunResult]:
    """Run at every point of :func:`box_points`, in worker processes (``workers=1``: in this
    process); the scenario itself (not its file) goes to the workers."""
    jobs = [(scenario, p, dict(bounds or {}), unbounded, gain)
            for p in box_points(scenario, samples, seed)]
    workers = workers if workers is not None else min(len(jobs), os.cpu_count() or 1)
    results: list[RunResult] = []
    if workers <= 1 or len(jobs) == 1:
        for i, job in enumerate(jobs):
            results.append(_run_worker(job))
            if progress:
                progress(i + 1, len(jobs))
        return results
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for i, outcome in enumerate(pool.map(_run_worker, jobs)):
            results.append(outcome)
            if progress:
                progress(i + 1, len(jobs))
    return results
