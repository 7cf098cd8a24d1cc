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
