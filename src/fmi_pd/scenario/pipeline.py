"""The one pipeline behind ``simulate``, ``check``, ``reproduce`` and ``demo``.

For a scenario: design it if it has a ``[design]`` table (one rule, whatever the command),
run it (at its own parameters, or at every point of the uncertain box), hold the runs against
its checks, and write the CSV and the figures. The commands differ only in what they print
and where they write.

A design in which no gain meets eq. 2 does not stop the pipeline: the run still happens, and
every check that needs a Theorem 2 bound fails, saying why (the design's message).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from fmi_pd.children import Interrupted, run_in_children
from fmi_pd.files import output_folder
from fmi_pd.fmi import extraction_root, set_extraction_root
from fmi_pd.plots import plot_majorant, plot_run
from fmi_pd.scenario.checks import CheckOutcome, worst_case
from fmi_pd.scenario.design_step import DesignReport, design_scenario
from fmi_pd.scenario.format import Scenario
from fmi_pd.scenario.runs import RunResult, RunsInterrupted, run_box, run_points, scenario_fmus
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
    """A scenario checked over its uncertain box: one run per point."""

    scenario: Scenario
    design: DesignReport | None
    runs: list[RunResult]

    @property
    def passed(self) -> bool:
        return all(r.passed and r.error is None for r in self.runs)

    def worst(self) -> list[tuple[CheckOutcome, RunResult]]:
        """Per check, the outcome that decides it over the box, and its run."""
        return [worst_case(i, check, self.runs) for i, check in enumerate(self.scenario.checks)]


def _design_in_child(scenario: Scenario, extractions: str) -> DesignReport:
    set_extraction_root(extractions)
    return design_scenario(scenario)


def design_if_needed(scenario: Scenario, timeout: float | None = None) -> DesignReport | None:
    """The scenario's design when it has a ``[design]`` (or a ``[stability]``) table, else
    None.

    The design probes the plant FMU, so it runs in a child process too (a crash or a hang
    there is an error naming the design, not the end of the command).
    """
    if scenario.design is None and scenario.stability is None:
        return None
    scenario_fmus(scenario)  # refuse a bad FMU here, with exit 2
    try:
        (ended,) = run_in_children(_design_in_child, [(scenario, str(extraction_root()))],
                                   timeout=scenario.timeout if timeout is None else timeout)
    except Interrupted:
        raise RunsInterrupted([]) from None
    if not ended.ok:
        raise ended.error(f"{scenario.path}: the design (probing {scenario.plant.fmu})")
    return ended.value


def _unbounded(design: DesignReport | None) -> str:
    return design.message if design is not None else "the scenario has no [design]"


def simulate_scenario(scenario: Scenario, design: DesignReport | None = None,
                      timeout: float | None = None) -> ScenarioOutcome:
    """Design (if needed, unless `design` is given), run at the scenario's parameters (in a
    child process), check."""
    if design is None:
        design = design_if_needed(scenario, timeout)
    (run,) = run_points(scenario, [{}], design.bounds if design else {}, timeout=timeout,
                        unbounded=_unbounded(design), gain=design.gain if design else None)
    return ScenarioOutcome(scenario, design, run)


def check_scenario(scenario: Scenario, samples: int = 0, seed: int = 0,
                   workers: int | None = None,
                   progress: Callable[[int, int], None] | None = None,
                   timeout: float | None = None) -> BoxOutcome:
    """Design once for the whole box, then run and check at every point of it."""
    design = design_if_needed(scenario, timeout)
    runs = run_box(scenario, design.bounds if design else {}, samples=samples, seed=seed,
                   workers=workers, progress=progress, unbounded=_unbounded(design),
                   gain=design.gain if design else None, timeout=timeout)
    return BoxOutcome(scenario, design, runs)


def write_outputs(outcome: ScenarioOutcome, out_dir: str | Path, csv: bool = True,
                  figures: bool = True, incomplete: bool = False) -> list[Path]:
    """Write the run's CSV and figures (run, and the majorant when designed) into `out_dir`;
    returns (and adds to ``outcome.files``) the files written. `incomplete` (an interrupted
    run) names them ``<scenario>.incomplete.*``."""
    out = output_folder(out_dir)
    scenario, design, run = outcome.scenario, outcome.design, outcome.run
    stem = f"{scenario.name}.incomplete" if incomplete else scenario.name
    files = []
    if csv:
        files.append(out / f"{stem}.csv")
        write_csv(run.result, files[-1])
    if figures:
        files.append(plot_run(run.result, scenario.title, out / f"{stem}.png",
                              design.e_bound if design else None,
                              [f"plant.{n}" for n in scenario.plant.y]))
        if design is not None and design.curve is not None:
            files.append(plot_majorant(design, out / f"{scenario.name}_majorant.png"))
    outcome.files += files
    return files
