"""Theorem 2's hypotheses held against the runs that check its bounds (issue 16).

The AGV of ``tests/helpers/scenario_files.py`` under the PD law of eq. 18, designed over a
region of ``y`` that its reference leaves (``y`` in [-0.5, 0.5], ``r = 0.4 (1 - cos 2t)``
reaching 0.8): the bound on ``|e|`` still holds, but Theorem 2 does not back it. Where the
run leaves the region is computed here from the recorded ``y`` itself, and compared with
what the verdict says; the initial error is likewise recomputed from the first row with
``||x||_P^2 = |a e|^2 + |a e + de|^2`` (eq. 37).
"""

from __future__ import annotations

import math
import re
from dataclasses import replace

import numpy as np
import pytest

from fmi_pd.errors import InputError
from fmi_pd.scenario.checks import result_rows
from fmi_pd.scenario.design_step import design_scenario
from fmi_pd.scenario.factories import build_loop
from fmi_pd.scenario.format import load_scenario
from fmi_pd.scenario.hypotheses import HypothesisMonitor, held_hypotheses
from fmi_pd.scenario.runs import Terms, run_scenario
from fmi_pd.scenario.soundness import soundness
from fmi_pd.scenario.junit import write_junit
from helpers.scenario_files import PD_CONNECT, write_scenario

AGV_T2 = """
[scenario]
stop_time = 3.0
step = 1e-3

[plant]
fmu = "AGV"
u = ["u"]
d = ["d"]
y = ["y"]
dy = ["dy"]
parameters = {{ g0 = 0.0 }}
uncertain = {{ M = [0.5, 1.5], K = [0.5, 3.5] }}

[reference]
kind = "expression"
r = ["{r}"]

[blocks.pd]
type = "PDLaw"

""" + PD_CONNECT + """
[design]
form = "identity"
a = 5.0
g = 1.5
region = {{ t = [0.0, 3.0], y = [[-0.5, 0.5]], dy = [[-2.0, 2.0]] }}
disturbance = {{ d = [-0.1, 0.1] }}
rho_max = 5.0
n_rho = 11
samples = 64

[[check]]
name = "e"
signal = "pd.e"
bound = "theorem2.e"
{extra}
"""

TIGHT = "0.4*(1 - cos(2*t))"  # starts at rest, leaves |y| <= 0.5 near t = 0.91 s
JUMP = "0.8*sin(t)"           # de(0) = 0.8: the initial error is outside rho1


def _designed(tmp_path_factory, r: str, extra: str = ""):
    folder = tmp_path_factory.mktemp("hypotheses")
    scenario = load_scenario(write_scenario(folder, AGV_T2.format(r=r, extra=extra)))
    return scenario, design_scenario(scenario)


@pytest.fixture(scope="module")
def tight(tmp_path_factory):
    return _designed(tmp_path_factory, TIGHT)


@pytest.fixture(scope="module")
def jump(tmp_path_factory):
    return _designed(tmp_path_factory, JUMP)


def _run(scenario, design, overrides=None):
    return run_scenario(scenario, overrides, bounds=design.bounds, gain=design.gain,
                        assumptions=design.assumptions)


def _not_required(scenario):
    return replace(scenario, checks=tuple(replace(c, require_hypotheses=False)
                                          for c in scenario.checks))


def test_a_too_tight_region_gives_not_guaranteed_with_the_variable_and_the_time(tight):
    scenario, design = tight
    run = _run(_not_required(scenario), design)
    (check,) = run.checks
    assert check.value <= check.bound and check.passed  # the bound itself holds
    y, t = run.result["plant.y"], run.result["time"]
    left = int(np.argmax(np.abs(y) > 0.5 * (1 + 1e-9)))
    assert left > 0 and abs(y[left]) > 0.5 and abs(y[left - 1]) <= 0.5
    text = check.describe()
    found = re.search(r"but not guaranteed: y left the design region .*at t = ([0-9.]+) "
                      r"\(y = ([0-9.-]+)", text)
    assert found, text
    assert float(found.group(1)) == pytest.approx(t[left], abs=5e-4)
    assert float(found.group(2)) == pytest.approx(y[left], rel=1e-3)
    assert 0.85 < t[left] < 0.97  # 0.4 (1 - cos 2t) = 0.5 at t = 0.9116, y tracks r closely
    assert check.applies is False and not run.hypotheses.first_broken().startswith("the init")


def test_required_hypotheses_turn_the_same_run_into_a_failure(tight):
    scenario, design = tight
    assert scenario.checks[0].require_hypotheses  # the default for theorem2.* bounds
    (check,) = _run(scenario, design).checks
    assert check.value <= check.bound and not check.passed
    assert "; not guaranteed: y left the design region" in check.describe()
    assert check.describe().endswith("(require_hypotheses)")


def test_an_initial_error_outside_rho1_is_named_with_its_norm(jump):
    scenario, design = jump
    run = _run(_not_required(scenario), design)
    (check,) = run.checks
    first = run.result[0]
    a = design.a
    x0 = math.hypot(a * first["pd.e"], a * first["pd.e"] + first["pd.de"])
    assert x0 == pytest.approx(0.8, rel=1e-9)  # e(0) = 0, de(0) = dr(0) - dy(0) = 0.8
    assert run.hypotheses.x0 == pytest.approx(x0, rel=1e-12)
    assert x0 > design.rho1
    assert f"||x0||_P = {x0:.4g} exceeds rho1 = {design.rho1:.4g}" in check.describe()


def test_a_region_that_holds_lets_theorem2_apply(tight, tmp_path):
    scenario, design = tight
    small = replace(scenario, reference=replace(scenario.reference, r=("0.1*(1 - cos(2*t))",)))
    (check,) = _run(small, design).checks
    assert check.passed and check.applies, check.describe()
    assert check.describe().endswith("; Theorem 2 applies (all hypotheses held)")


def test_the_box_counts_the_points_where_theorem2_applied(tight, tmp_path):
    scenario, design = tight
    runs = [_run(scenario, design, {"M": m, "K": 2.0}) for m in (0.5, 1.5)]
    small = replace(scenario, reference=replace(scenario.reference, r=("0.1*(1 - cos(2*t))",)))
    runs.append(_run(small, design))
    report = soundness(scenario, runs)
    assert report.theorem[:2] == [runs[0].hypotheses.first_broken(),
                                  runs[1].hypotheses.first_broken()]
    assert report.theorem[2] == "" and report.applied == 1
    assert any(line.startswith("  Theorem 2 applied at 1 of 3 points; first where it did "
                               "not: point 0: y left") for line in report.lines())
    junit = write_junit(scenario.name, runs, tmp_path / "j.xml")
    text = junit.read_text()
    assert '<property name="theorem2_applied" value="1 of 3 points"/>' in text
    assert text.count('name="theorem2" value="applies"') == 1


def test_the_online_monitor_agrees_with_the_whole_result(tight):
    scenario, design = tight
    run = _run(_not_required(scenario), design)
    loop = build_loop(scenario, design.gain)
    plan = Terms(design.bounds, design.message, design.gain, design.assumptions) \
        .plan(scenario, loop)
    whole = held_hypotheses(plan, run.result)
    monitor = HypothesisMonitor(plan, list(run.result.dtype.names), [{}])
    rows = result_rows(run.result, monitor.columns)
    for first in range(0, len(rows), 97):  # in uneven chunks, as a batched run streams them
        monitor.consume(rows[first:first + 97], first, np.array([len(rows)]))
    (online,) = monitor.results()
    assert online == whole == run.hypotheses


def test_the_design_says_what_its_guarantee_rests_on(tight):
    _, design = tight
    text = "\n".join(design.rests_on)
    assert re.search(r"eq\. 2 over \[design\.region\]: \d+ sampled points", text), text
    assert "given: t, y, dy" in text
    assert "majorant (eq. 51)" in text
    assert design.as_dict()["rests_on"] == list(design.rests_on)


@pytest.mark.parametrize("bound, line, message", [
    ("0.5", "require_hypotheses = true",
     r"\[\[check\]\] .*require_hypotheses: only for a Theorem 2 bound"),
    ('"theorem2.e"', 'require_hypotheses = "yes"', r"require_hypotheses"),
])
def test_require_hypotheses_is_validated(tmp_path, bound, line, message):
    text = AGV_T2.format(r=TIGHT, extra="").replace('bound = "theorem2.e"',
                                                    f"bound = {bound}\n{line}")
    with pytest.raises(InputError, match=message):
        load_scenario(write_scenario(tmp_path, text))


def test_the_basin_a_bound_at_all_times_and_a_final_value_need():
    # eq. 45: ||x0||_P <= rho1 bounds |e| at all times; rho1 < ||x0||_P < rho2 only as
    # t -> infinity (a final value); beyond rho2 the majorant says nothing
    from fmi_pd.scenario.hypotheses import HypothesisResult

    inside, between, outside = (HypothesisResult((), "", x0, 1.0, 3.0) for x0 in (0.5, 2, 5))
    assert inside.first_broken("max") == inside.first_broken("final") == ""
    assert "exceeds rho1 = 1" in between.first_broken("max")
    assert between.first_broken("final") == ""
    for kind in ("max", "final"):
        assert outside.first_broken(kind) == ("the initial error ||x0||_P = 5 is outside the "
                                              "majorant's basin (rho2 = 3)")
