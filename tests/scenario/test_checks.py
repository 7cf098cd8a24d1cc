"""Holding runs against a scenario's checks (``fmi_pd.scenario.checks``): expected violations,
settling times."""

from __future__ import annotations

import numpy as np

from fmi_pd.scenario.format import load_scenario
from fmi_pd.scenario.runs import run_scenario
from helpers.scenario_files import agv_scenario, settles_scenario, write_scenario


def test_expected_violation_passes(tmp_path):
    path = agv_scenario(tmp_path, bound=1e-5)
    text = path.read_text().replace('after = 1.0', 'after = 1.0\nexpect = "violate"')
    scenario = load_scenario(write_scenario(tmp_path, text))
    assert run_scenario(scenario).passed


def test_settles_check_reports_the_settling_time(tmp_path):
    """The settling time against one computed from the result's columns by hand."""
    run = run_scenario(load_scenario(settles_scenario(tmp_path, 0.05, 2.0)))
    outcome = run.checks[1]
    time, e = np.asarray(run.result["time"]), np.abs(np.asarray(run.result["pd.e"]))
    late = [i for i in range(len(e)) if all(e[i:] < 0.05)][0]
    assert outcome.value == time[late] and outcome.kind == "settles"
    assert outcome.passed == (time[late] <= 2.0)
    assert f"for good from t = {time[late]:.4g}" in outcome.describe()


def test_a_check_of_a_run_that_ended_early_says_so_on_its_line(tmp_path):
    """The FMU's end (or an error) is on the check's own line, after its verdict."""
    scenario = load_scenario(agv_scenario(tmp_path, bound=1.0))
    run = run_scenario(scenario)
    rows = run.result[: len(run.result) // 2]  # to t = 1.5
    from fmi_pd.scenario.checks import evaluate_checks

    (outcome,) = evaluate_checks(scenario, rows, False, {},
                                 early="the FMU ended the simulation at t = 1")
    line = outcome.describe()
    assert "\n" not in line and line.startswith("PASS ")
    assert line.endswith("; the run ended early: the FMU ended the simulation at t = 1")
    assert outcome.value == np.abs(np.asarray(rows["pd.e"])[rows["time"] >= 1.0 - 1e-12]).max()
