"""Runs of a scenario (``fmi_pd.scenario.runs``): over the vertices of the parameter box, and with
the plant FMU as an FMI 3.0 build against the FMI 2.0 build."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from fmi_pd.scenario.format import load_scenario
from fmi_pd.scenario.runs import run_box, run_scenario
from helpers.scenario_files import agv_scenario


def test_check_runs_every_vertex_and_reports_the_worst(tmp_path):
    scenario = load_scenario(agv_scenario(tmp_path))
    runs = run_box(scenario, samples=2, seed=1, workers=1)
    assert len(runs) == 6
    vertices = [r.parameters for r in runs[:4]]
    assert {(v["M"], v["K"]) for v in vertices} == {(0.5, 0.5), (0.5, 3.5), (1.5, 0.5), (1.5, 3.5)}
    # heavier and less damped is worse for this law: the worst vertex has M = 1.5
    worst = max(runs, key=lambda r: r.checks[0].value)
    assert worst.parameters["M"] == 1.5


# ---------------------------------------------------- the FMI 3.0 build against FMI 2.0 --

SCENARIO = """
[scenario]
title = "Example A1 with the plant as an FMI {version} FMU ({kind})"
stop_time = 10.0
step = 5e-3

[plant]
fmu = "{fmu}"
kind = "{kind}"
u = ["u"]
d = ["d"]
y = ["y"]
dy = ["dy"]
start = {{ dy = 1.0 }}

[plant.parameters]
M = 1.0
K = 2.0
g0 = 0.0

[reference]
kind = "expression"
r = ["sin(t)"]
dr = ["cos(t)"]
ddr = ["-sin(t)"]

[blocks.pid]
type = "InverseDynamicsPID"
K_hat = 2.0
Kp = 2.0
Ki = 2.0
Kd = 2.0
M_hat = 1.0

[blocks.dist]
type = "Expression"
expr = "0.5*sin(2*t)"
names = ["d"]

[connect]
"pid.r" = "ref.r"
"pid.dr" = "ref.dr"
"pid.ddr" = "ref.ddr"
"pid.y" = "plant.@y"
"pid.dy" = "plant.@dy"
"plant.@u" = "pid.u"
"plant.@d" = "dist.d"

[[check]]
name = "|e| stays small"
signal = "pid.e"
bound = 1.0
"""


@pytest.mark.parametrize("kind", ["CS", "ME"])
def test_scenario_runs_with_an_fmi3_plant_file(plant_fmus_by_version, tmp_path, kind):
    results = {}
    for version in ("2.0", "3.0"):
        folder = tmp_path / version
        (folder / "fmus").mkdir(parents=True)
        shutil.copy(plant_fmus_by_version[version]["AGV"], folder / "fmus" / "agv.fmu")
        scenario = folder / "exA1_file.toml"
        scenario.write_text(SCENARIO.format(version=version, kind=kind, fmu="fmus/agv.fmu"))
        results[version] = run_scenario(scenario)
    run2, run3 = results["2.0"], results["3.0"]
    assert run3.error is None and run3.passed, [c.describe() for c in run3.checks]
    assert len(run3.result) == 2001 and np.ptp(run3.result["plant.y"]) > 1.0
    for name in run2.result.dtype.names:
        np.testing.assert_allclose(run3.result[name], run2.result[name], rtol=0, atol=1e-10,
                                   err_msg=name)
