"""Scenarios: a TOML file describes a control loop, its design and its checks.

* :mod:`~fmi_pd.scenario.format`: the file format, loaded into a :class:`Scenario`;
* :mod:`~fmi_pd.scenario.expressions`: the small safe expression language;
* :mod:`~fmi_pd.scenario.factories`: the loop of a scenario (plant, reference, blocks, wiring);
* :mod:`~fmi_pd.scenario.design_step`: the design (eq. 2, Theorem 2) of a scenario;
* :mod:`~fmi_pd.scenario.export_step`: its controller as an FMU, its loop as an SSP;
* :mod:`~fmi_pd.scenario.checks`: verdicts of a run, the worst case over the box;
* :mod:`~fmi_pd.scenario.runs`: one run, runs over the uncertain parameter box;
* :mod:`~fmi_pd.scenario.pipeline`: design if needed, run, CSV, figures: what ``simulate``,
  ``check``, ``reproduce`` and ``demo`` share;
* :mod:`~fmi_pd.scenario.junit`, :mod:`~fmi_pd.scenario.reproduce`,
  :mod:`~fmi_pd.scenario.demo`: what the commands write.
"""

from fmi_pd.scenario.design_step import DesignReport, design_scenario
from fmi_pd.scenario.format import Scenario, load_scenario
from fmi_pd.scenario.pipeline import (
    BoxOutcome,
    ScenarioOutcome,
    check_scenario,
    simulate_scenario,
    write_outputs,
)
from fmi_pd.scenario.runs import RunResult, run_box, run_scenario

__all__ = ["BoxOutcome", "DesignReport", "RunResult", "Scenario", "ScenarioOutcome",
           "check_scenario", "design_scenario", "load_scenario", "run_box", "run_scenario",
           "simulate_scenario", "write_outputs"]
