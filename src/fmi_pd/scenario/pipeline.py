"""The one pipeline behind ``simulate``, ``check``, ``reproduce`` and ``demo``.

For a scenario: design it if it has a ``[design]`` table (one rule, whatever the command),
run it (at its own parameters, or at every point of the uncertain box), hold the runs against
its checks, and write the CSV and the figures. The commands differ only in what they print
and where they write.

A design in which no gain meets eq. 2 does not stop the pipeline: the run still happens, and
every check that needs a Theorem 2 bound fails, saying why (the design's message).
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from fmi_pd.children import Interrupted, run_in_children
from fmi_pd.files import output_folder
from fmi_pd.fmi import extraction_root, set_extraction_root
from fmi_pd.plots import plot_majorant, plot_run
from fmi_pd.scenario.checks import CheckOutcome, worst_case
from fmi_pd.scenario.design_step import DesignReport, design_scenario
from fmi_pd.scenario.factories import plant_columns
from fmi_pd.scenario.format import Scenario
from fmi_pd.scenario.cluster import dask_executor
from fmi_pd.scenario.runs import (
    RunResult,
    RunsInterrupted,
    box_points,
    check_points,
    run_points,
    scenario_fmus,
)
from fmi_pd.scenario.soundness import Soundness, soundness
from fmi_pd.sim import write_csv

__all__ = ["ScenarioOutcome", "BoxOutcome", "design_if_needed", "simulate_scenario",
           "check_scenario", "write_outputs"]


@dataclass
class ScenarioOutcome:
    """One scenario through the pipeline: its design (if any), its run, the files written."""

    scenario: Scenario
    design: DesignReport | None
    run: RunResult
    files: list[Path] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        """Every check holds and the run reached its stop time."""
        return self.run.passed and self.run.error is None


@dataclass
class BoxOutcome:
    """A scenario checked over its uncertain box: one run per point.

    Attributes
    ----------
    soundness : Soundness
        The summary of the points (worst point, violations, smallest margin).
    worst : ScenarioOutcome or None
        The worst point's whole run, simulated again (rows and all), when asked for.
    """

    scenario: Scenario
    design: DesignReport | None
    runs: list[RunResult]
    soundness: Soundness | None = None
    worst: ScenarioOutcome | None = None

    @property
    def passed(self) -> bool:
        return all(r.passed and r.error is None for r in self.runs)

    def worst_cases(self) -> list[tuple[CheckOutcome, RunResult]]:
        """Per check, the outcome that decides it over the box, and its run."""
        return [worst_case(i, check, self.runs) for i, check in enumerate(self.scenario.checks)]


def _design_in_child(scenario: Scenario, extractions: str, cache: bool) -> DesignReport:
    set_extraction_root(extractions)
    return design_scenario(scenario, cache=cache)


def design_if_needed(scenario: Scenario, timeout: float | None = None,
                     cache: bool = True,
                     stop: threading.Event | None = None) -> DesignReport | None:
    """The scenario's design when it has a ``[design]`` (or a ``[stability]``) table, else
    None.

    The design probes the plant FMU, so it runs in a child process too (a crash or a hang
    there is an error naming the design, not the end of the command). `cache`: use the probe
    cache (:mod:`fmi_pd.scenario.probe_cache`; False: probe everything again); `stop`: as
    for :func:`~fmi_pd.children.run_in_children`.
    """
    if scenario.design is None and scenario.stability is None:
        return None
    scenario_fmus(scenario)  # refuse a bad FMU here, with exit 2
    try:
        (ended,) = run_in_children(_design_in_child,
                                   [(scenario, str(extraction_root()), cache)],
                                   timeout=scenario.timeout if timeout is None else timeout,
                                   stop=stop)
    except Interrupted:
        raise RunsInterrupted([]) from None
    if not ended.ok:
        raise ended.error(f"{scenario.path}: the design (probing "
                          f"{scenario.plant.fmu or scenario.plant.ssp})")
    return ended.value


def _unbounded(design: DesignReport | None) -> str:
    return design.message if design is not None else "the scenario has no [design]"


def simulate_scenario(scenario: Scenario, design: DesignReport | None = None,
                      timeout: float | None = None, cache: bool = True,
                      stop: threading.Event | None = None) -> ScenarioOutcome:
    """Design (if needed, unless `design` is given; `cache` and `stop` as for
    :func:`design_if_needed`), run at the scenario's parameters (in a child process), check."""
    if design is None:
        design = design_if_needed(scenario, timeout, cache, stop)
    (run,) = run_points(scenario, [{}], design.bounds if design else {}, timeout=timeout,
                        unbounded=_unbounded(design), gain=design.gain if design else None,
                        assumptions=design.assumptions if design else None, stop=stop)
    return ScenarioOutcome(scenario, design, run)


def default_batch_size(points: int, workers: int) -> int:
    """Points per batch: the points shared out between the workers, at most 64 a batch (so
    that progress and a crash's bisection stay fine-grained)."""
    return max(1, min(64, -(-points // max(1, workers))))


def check_scenario(scenario: Scenario, samples: int = 0, seed: int = 0,
                   workers: int | None = None,
                   progress: Callable[[int, int], None] | None = None,
                   timeout: float | None = None, sampler: str = "uniform",
                   scheduler: str | None = None, batch_size: int | None = None,
                   worst_run: bool = False, cache: bool = True) -> BoxOutcome:
    """Design once for the whole box, then run and check at every point of it: the box's
    vertices and `samples` points drawn by `sampler` with `seed`.

    The points run in batches (lockstep runs of many points, each in a child process): on
    the Dask cluster at `scheduler`, else on a local Dask cluster of `workers` processes
    (one per core by default) when there is more than one batch, else in a child of this
    process. `worst_run` simulates the worst point again, whole, for its figures. `cache`
    as for :func:`design_if_needed`.
    """
    design = design_if_needed(scenario, timeout, cache)
    points = box_points(scenario, samples, seed, sampler)
    workers = workers if workers is not None else (os.cpu_count() or 1)
    size = batch_size or default_batch_size(len(points), workers)
    options = dict(bounds=design.bounds if design else {}, workers=workers, batch_size=size,
                   timeout=timeout, progress=progress, unbounded=_unbounded(design),
                   gain=design.gain if design else None,
                   assumptions=design.assumptions if design else None)
    if scheduler is None and (workers == 1 or len(points) <= size):
        runs = check_points(scenario, points, **options)
    else:
        with dask_executor(scheduler, workers) as executor:
            runs = check_points(scenario, points, executor=executor, **options)
    box = BoxOutcome(scenario, design, runs, soundness(scenario, runs))
    if worst_run and runs:
        worst = runs[box.soundness.worst]
        overrides = {k: v for k, v in worst.parameters.items() if k in scenario.plant.uncertain}
        (run,) = run_points(scenario, [overrides], options["bounds"], timeout=timeout,
                            unbounded=options["unbounded"], gain=options["gain"],
                            assumptions=options["assumptions"])
        box.worst = ScenarioOutcome(scenario, design, run)
    return box


def write_outputs(outcome: ScenarioOutcome, out_dir: str | Path, csv: bool = True,
                  figures: bool = True, incomplete: bool = False, suffix: str = "") -> list[Path]:
    """Write the run's CSV and figures (run, and the majorant when designed) into `out_dir`;
    returns (and adds to ``outcome.files``) the files written. `incomplete` (an interrupted
    run) names them ``<scenario>.incomplete.*``; `suffix` goes after the scenario's name."""
    out = output_folder(out_dir)
    scenario, design, run = outcome.scenario, outcome.design, outcome.run
    stem = f"{scenario.name}{suffix}.incomplete" if incomplete else f"{scenario.name}{suffix}"
    files = []
    if csv:
        files.append(out / f"{stem}.csv")
        write_csv(run.result, files[-1])
    if figures:
        files.append(plot_run(run.result, scenario.title, out / f"{stem}.png",
                              design.e_bound if design else None,
                              plant_columns(scenario, scenario.plant.y)))
        if design is not None and design.curve is not None:
            files.append(plot_majorant(design, out / f"{scenario.name}{suffix}_majorant.png"))
    outcome.files += files
    return files
