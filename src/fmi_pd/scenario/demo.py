"""The README's demo: build the plant FMUs, design a PD law, co-simulate, check the bound.

It runs Application 4 of the paper end to end: the time-varying plant of eq. 77 as an FMU,
the gain G = 3 checked against the positivity condition (eq. 2), the majorant of eq. 51 and
Theorem 2's bound ``|e| <= rho1 / a``, a fixed-step co-simulation of the PD law 78 around
the FMU, and the check of the simulated error against that bound.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from fmi_pd.build import build_fmu, builtin_models
from fmi_pd.scenario.design_step import DesignReport
from fmi_pd.scenario.format import load_scenario
from fmi_pd.scenario.pipeline import simulate_scenario, write_outputs
from fmi_pd.scenario.reproduce import shipped_scenarios
from fmi_pd.scenario.runs import RunResult

__all__ = ["DemoResult", "run_demo", "DEMO_SCENARIO"]

#: The shipped scenario the demo runs.
DEMO_SCENARIO = "app4_a5"


@dataclass(frozen=True)
class DemoResult:
    """What the demo produced."""

    fmus: tuple[Path, ...]
    design: DesignReport
    run: RunResult
    files: tuple[Path, ...]

    def summary(self) -> list[str]:
        """Lines for the terminal."""
        return [f"built {len(self.fmus)} plant FMUs into {self.fmus[0].parent}/",
                *self.design.lines(),
                f"co-simulated {self.run.scenario} for {self.run.result['time'][-1]:g} s",
                *(c.describe() for c in self.run.checks),
                *(f"wrote {p}" for p in self.files)]


def run_demo(out_dir: str | Path = "results/demo", fmu_dir: str | Path = "fmus") -> DemoResult:
    """Build every plant FMU into `fmu_dir` and run :data:`DEMO_SCENARIO` into `out_dir`."""
    fmus = tuple(build_fmu(model, fmu_dir) for model in builtin_models())
    (path,) = [p for p in shipped_scenarios() if p.stem == DEMO_SCENARIO]
    outcome = simulate_scenario(load_scenario(path))
    files = tuple(write_outputs(outcome, out_dir))
    return DemoResult(fmus=fmus, design=outcome.design, run=outcome.run, files=files)
