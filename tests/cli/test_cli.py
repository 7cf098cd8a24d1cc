"""Scenarios through the CLI: exit codes, one-line errors naming the field, partial results."""

from __future__ import annotations

import json
import re
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from fmi_pd.cli import main
from fmi_pd.build import build_fmu
from fmi_pd.scenario.reproduce import shipped_scenarios
from fmi_pd.scenario.runs import run_box, run_scenario
from fmi_pd.scenario.format import load_scenario
from helpers.paths import SCENARIOS

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

AGV = """
[scenario]
title = "AGV with the PD law of eq. 18"
stop_time = 3.0
step = 1e-3

[plant]
fmu = "AGV"
u = ["u"]
d = ["d"]
y = ["y"]
dy = ["dy"]
parameters = { g0 = 0.0 }
uncertain = { M = [0.5, 1.5], K = [0.5, 3.5] }

[reference]
kind = "expression"
r = ["sin(t)"]

[blocks.pd]
type = "PDLaw"
a = {a}
G = {G}

[connect]
"pd.r" = "ref.r"
"pd.dr" = "ref.dr"
"pd.y" = "plant.@y"
"pd.dy" = "plant.@dy"
"plant.@u" = "pd.u"

[[check]]
name = "tracking"
signal = "pd.e"
bound = {bound}
after = 1.0
"""


def _write(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _agv(tmp_path, a=5.0, G=1.5, bound=0.1, name="agv.toml"):
    return _write(tmp_path, AGV.replace("{a}", str(a)).replace("{G}", str(G))
                  .replace("{bound}", str(bound)), name)


def test_every_shipped_scenario_loads():
    paths = shipped_scenarios()
    assert paths and all(p.parent == SCENARIOS for p in paths)
    for path in paths:
        scenario = load_scenario(path)
        assert scenario.paper or scenario.title
        assert path.read_text().lstrip().startswith("#"), f"{path.name} must cite the paper first"


def test_check_over_the_box_passes_and_exits_0(tmp_path, capsys):
    path = _agv(tmp_path)
    junit = tmp_path / "junit.xml"
    assert main(["check", str(path), "--junit", str(junit), "--workers", "2"]) == 0
    out = capsys.readouterr().out
    assert "4 runs" in out and "PASS tracking" in out
    assert 'failures="0"' in junit.read_text()


def test_check_runs_every_vertex_and_reports_the_worst(tmp_path):
    scenario = load_scenario(_agv(tmp_path))
    runs = run_box(scenario, samples=2, seed=1, workers=1)
    assert len(runs) == 6
    vertices = [r.parameters for r in runs[:4]]
    assert {(v["M"], v["K"]) for v in vertices} == {(0.5, 0.5), (0.5, 3.5), (1.5, 0.5), (1.5, 3.5)}
    # heavier and less damped is worse for this law: the worst vertex has M = 1.5
    worst = max(runs, key=lambda r: r.checks[0].value)
    assert worst.parameters["M"] == 1.5


def test_too_tight_a_bound_exits_1(tmp_path, capsys):
    path = _agv(tmp_path, bound=1e-5)
    junit = tmp_path / "junit.xml"
    assert main(["check", str(path), "--junit", str(junit), "--workers", "1"]) == 1
    assert "FAIL tracking" in capsys.readouterr().out
    assert 'failures="1"' in junit.read_text()


def test_expected_violation_passes(tmp_path):
    path = _agv(tmp_path, bound=1e-5)
    text = path.read_text().replace('after = 1.0', 'after = 1.0\nexpect = "violate"')
    scenario = load_scenario(_write(tmp_path, text))
    assert run_scenario(scenario).passed


def _settles(tmp_path, threshold: float, bound: float) -> Path:
    """The AGV scenario with a second check: |e| below `threshold` for good by `bound` s."""
    text = _agv(tmp_path).read_text() + (
        f'\n[[check]]\nname = "settles"\nsignal = "pd.e"\nkind = "settles"\n'
        f'threshold = {threshold}\nbound = {bound}\n')
    return _write(tmp_path, text, "settles.toml")


def test_settles_check_reports_the_settling_time(tmp_path):
    """The settling time against one computed from the result's columns by hand."""
    run = run_scenario(load_scenario(_settles(tmp_path, 0.05, 2.0)))
    outcome = run.checks[1]
    time, e = np.asarray(run.result["time"]), np.abs(np.asarray(run.result["pd.e"]))
    late = [i for i in range(len(e)) if all(e[i:] < 0.05)][0]
    assert outcome.value == time[late] and outcome.kind == "settles"
    assert outcome.passed == (time[late] <= 2.0)
    assert f"for good from t = {time[late]:.4g}" in outcome.describe()


def test_settles_check_fails_when_the_level_is_never_kept(tmp_path, capsys):
    path = _settles(tmp_path, 1e-9, 2.9)
    assert main(["check", str(path), "--workers", "1"]) == 1
    assert "FAIL settles: below 1e-09 for good not within the run" in capsys.readouterr().out


@pytest.mark.parametrize("extra, message", [
    ('kind = "settles"\nbound = 1.0', "threshold: missing"),
    ('kind = "settles"\nthreshold = 0.1\nbound = "theorem2.e"', "a time in seconds"),
    ('threshold = 0.1\nbound = 1.0', "threshold: only for checks of kind"),
])
def test_settles_check_malformed(tmp_path, capsys, extra, message):
    text = _agv(tmp_path).read_text() + f'\n[[check]]\nsignal = "pd.e"\n{extra}\n'
    assert main(["check", str(_write(tmp_path, text, "bad.toml"))]) == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("edit, message", [
    (("[blocks.pd]", "[blocks.pd]\ncolour = 1"), "unknown key|does not take|unexpected keyword"),
    (('stop_time = 3.0', 'stop_time = "long"'), r"\[scenario\] stop_time: must be a finite number"),
    (('fmu = "AGV"', 'fmu = "missing.fmu"'), r"\[plant\] fmu: 'missing.fmu' is neither"),
    (('y = ["y"]', 'y = ["position"]'), r"y: AGV has no variable 'position'"),
    (('"pd.r" = "ref.r"', '"pd.r" = "ref.nothing"'), r"block 'ref' has no output 'nothing'"),
    (('[scenario]', '[scenaro]\n[scenario]'), "scenaro: unknown key"),
    (('type = "PDLaw"', 'type = "PIDLaw"'), "unknown type 'PIDLaw'"),
])
def test_malformed_scenario_exits_2_naming_the_field(tmp_path, capsys, edit, message):
    path = _agv(tmp_path)
    text = path.read_text()
    assert edit[0] in text
    path.write_text(text.replace(edit[0], edit[1], 1))
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert re.search(message, err), err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_not_toml_exits_2(tmp_path, capsys):
    path = _write(tmp_path, "[scenario\n")
    assert main(["simulate", str(path)]) == 2
    assert "not valid TOML" in capsys.readouterr().err


def test_failing_plant_keeps_the_rows_computed_so_far(tmp_path, capsys):
    # a = 400 with G = 50 and a 1 ms step: the discrete loop is unstable and the AGV's
    # states overflow; the FMU stops with an error naming the variable
    path = _agv(tmp_path, a=400.0, G=50.0)
    out = tmp_path / "out"
    assert main(["simulate", str(path), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "stopped at t =" in err and re.search(r"'(der\()?d?[yu]\)?' is (NaN|infinite)", err), err
    rows = (out / "agv.csv").read_text().strip().splitlines()
    assert 10 < len(rows) < 3001  # header + the rows before the failure, not the whole run
    assert (out / "agv.png").is_file()


def test_design_json_has_the_documented_keys(tmp_path, capsys):
    assert main(["design", str(SCENARIOS / "app4_a5.toml"), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    for key in ("form", "g", "g_min", "feasible", "margin", "worst_point", "rho1", "rho2",
                "a_breve", "e_bound", "de_bound", "t5", "guarantee"):
        assert key in report
    assert report["feasible"] and report["guarantee"] in ("vertex", "sampled")
    assert report["e_bound"] == pytest.approx(report["rho1"] / report["a"])
    assert report["de_bound"] == pytest.approx(2 ** 0.5 * report["rho1"])


def test_design_with_a_gain_that_fails_positivity_prints_its_report_and_exits_1(tmp_path, capsys):
    text = (SCENARIOS / "app4_a5.toml").read_text().replace("g = 3.0", "g = 2.0")
    path = _write(tmp_path, text, "app4_weak.toml")
    assert main(["design", str(path)]) == 1
    out, err = capsys.readouterr()
    assert "positivity       FAILS" in out and "margin -0.6" in err


def test_design_with_a_non_positive_a_is_refused(tmp_path, capsys):
    text = (SCENARIOS / "app4_a5.toml").read_text().replace("a = 5.0\ng = 3.0", "a = 0.0\ng = 3.0")
    path = _write(tmp_path, text, "app4_bad_a.toml")
    assert main(["design", str(path)]) == 2
    assert "[design] a: must be > 0" in capsys.readouterr().err
