"""Scenarios through the CLI: exit codes, one-line errors naming the field, partial results."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time

import pytest

from fmi_pd.cli import main
from helpers.paths import SCENARIOS
from helpers.processes import fmi_pd, peak_rss, run_processes, session_processes
from helpers.scenario_files import agv_scenario, faulty_scenario, settles_scenario, write_scenario


def test_check_over_the_box_passes_and_exits_0(tmp_path, capsys):
    path = agv_scenario(tmp_path)
    junit = tmp_path / "junit.xml"
    assert main(["check", str(path), "--junit", str(junit), "--workers", "2"]) == 0
    out = capsys.readouterr().out
    assert "4 points" in out and "PASS tracking" in out
    assert 'failures="0"' in junit.read_text()


def test_too_tight_a_bound_exits_1(tmp_path, capsys):
    path = agv_scenario(tmp_path, bound=1e-5)
    junit = tmp_path / "junit.xml"
    assert main(["check", str(path), "--junit", str(junit), "--workers", "1"]) == 1
    assert "FAIL tracking" in capsys.readouterr().out
    assert 'failures="4"' in junit.read_text()  # one testcase per vertex and check


def test_settles_check_fails_when_the_level_is_never_kept(tmp_path, capsys):
    path = settles_scenario(tmp_path, 1e-9, 2.9)
    assert main(["check", str(path), "--workers", "1"]) == 1
    assert "FAIL settles: below 1e-09 for good not within the run" in capsys.readouterr().out


@pytest.mark.parametrize("extra, message", [
    ('kind = "settles"\nbound = 1.0', "threshold: missing"),
    ('kind = "settles"\nthreshold = 0.1\nbound = "theorem2.e"', "a time in seconds"),
    ('threshold = 0.1\nbound = 1.0', "threshold: only for checks of kind"),
])
def test_settles_check_malformed(tmp_path, capsys, extra, message):
    text = agv_scenario(tmp_path).read_text() + f'\n[[check]]\nsignal = "pd.e"\n{extra}\n'
    assert main(["check", str(write_scenario(tmp_path, text, "bad.toml"))]) == 2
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
    path = agv_scenario(tmp_path)
    text = path.read_text()
    assert edit[0] in text
    path.write_text(text.replace(edit[0], edit[1], 1))
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert re.search(message, err), err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_not_toml_exits_2(tmp_path, capsys):
    path = write_scenario(tmp_path, "[scenario\n")
    assert main(["simulate", str(path)]) == 2
    assert "not valid TOML" in capsys.readouterr().err


def test_failing_plant_keeps_the_rows_computed_so_far(tmp_path, capsys):
    # a = 400 with G = 50 and a 1 ms step: the discrete loop is unstable and the AGV's
    # states overflow; the FMU stops with an error naming the variable
    path = agv_scenario(tmp_path, a=400.0, G=50.0)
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
    path = write_scenario(tmp_path, text, "app4_weak.toml")
    assert main(["design", str(path)]) == 1
    out, err = capsys.readouterr()
    assert "positivity       FAILS" in out and "margin -0.6" in err


def test_design_with_a_non_positive_a_is_refused(tmp_path, capsys):
    text = (SCENARIOS / "app4_a5.toml").read_text().replace("a = 5.0\ng = 3.0", "a = 0.0\ng = 3.0")
    path = write_scenario(tmp_path, text, "app4_bad_a.toml")
    assert main(["design", str(path)]) == 2
    assert "[design] a: must be > 0" in capsys.readouterr().err


# ------------------------------------------------------------------- export --

def test_export_writes_the_controller_fmu_and_the_ssp(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["export", str(agv_scenario(tmp_path)), "--out", str(out),
                 "--fmi-version", "3.0"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["agv.ssp", "agv_controller.fmu"]
    printed = capsys.readouterr().out
    assert f"wrote {out / 'agv_controller.fmu'}" in printed and "FMI 3.0" in printed
    from fmi_pd.fmi import read_description

    assert read_description(out / "agv_controller.fmu").fmiVersion.startswith("3.")


@pytest.mark.parametrize("scenario, message", [
    ("exA6.toml", r"exA6.toml \[blocks.dist\]: type 'Expression' cannot be exported"),
    ("exA5.toml", r"exA5.toml \[blocks.law\]: type 'SignLaw' cannot be exported"),
])
def test_export_of_what_cannot_be_exported_exits_2_writing_nothing(tmp_path, capsys,
                                                                   scenario, message):
    out = tmp_path / "out"
    assert main(["export", str(SCENARIOS / scenario), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert re.search(message, err), err
    assert err.count("\n") == 1
    assert list(out.iterdir()) == []


def test_master_must_be_gauss_seidel_or_jacobi(tmp_path, capsys):
    path = agv_scenario(tmp_path)
    path.write_text(path.read_text().replace("[scenario]\n", '[scenario]\nmaster = "newton"\n'))
    assert main(["simulate", str(path), "--out", str(tmp_path / "out")]) == 2
    assert ("[scenario] master: must be one of gauss-seidel, jacobi, got 'newton'"
            in capsys.readouterr().err)


def test_design_in_which_no_gain_meets_eq2_prints_its_json_and_exits_1(capsys):
    """app3_a5 (G_d = g J^-1 over the paper's box of eq. 65): no g > 0 meets eq. 2."""
    assert main(["design", str(SCENARIOS / "app3_a5.toml"), "--json"]) == 1
    out, err = capsys.readouterr()
    report = json.loads(out)
    assert report["feasible"] is False and report["g_min"] is None and report["g"] == 15.516
    assert report["margin"] < -100 and report["worst_point"]["states"]
    assert report["refined"] and report["regions"][0]["name"] == "trajectory"
    assert "not certified" in err and "no g satisfies eq. 2" in err


def test_design_prints_the_appendix_thresholds(capsys):
    assert main(["design", str(SCENARIOS / "exA3_a10_below.toml"), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    names = [t["name"] for t in report["thresholds"]]
    assert names == ["R_pocket", "R*"]
    star = report["thresholds"][1]
    assert set(star) >= {"name", "value", "paper"} and star["paper"] == [0.72, 0.87]
    assert 0.72 < star["value"] < 0.87 and report["stability"]["stable"] is False
    assert report["feasible"] is None  # no gain designed, nothing failed
    assert main(["design", str(SCENARIOS / "exA1.toml")]) == 0
    assert "threshold        K* = 1 (paper: 1): stable for K > K*" in capsys.readouterr().out


@pytest.mark.parametrize("region, message", [
    ('J11 = [0.0, 1.0]', r"\[design.region\] J11: 'J11' is an output of Planar3Robot"),
    ('nothing = [0.0, 1.0]', r"\[design.region\] nothing: Planar3Robot has no variable"),
    ('beta2 = [-1.0, 1.0]\ny = [[0.0, 1.0], [0.0, 1.0], [0.0, 1.0]]',
     r"\[design.region\] y: the region names states \(beta2\)"),
])
def test_design_region_names_are_checked_against_the_fmu(tmp_path, capsys, region, message):
    text = (SCENARIOS / "app3_a4.toml").read_text()
    start = text.index("\n[design.region]\n")
    end = text.index("\n[design.regions.trajectory]")
    text = text[:start] + "\n[design.region]\n" + region + "\n" + text[end:]
    path = write_scenario(tmp_path, text, "app3_bad_region.toml")
    assert main(["design", str(path)]) == 2
    err = capsys.readouterr().err
    assert re.search(message, err) and "app3_bad_region.toml" in err, err
    assert err.count("\n") == 1


@pytest.mark.parametrize("old, new, message", [
    ("[0.01, 0.1]", "[0.01, -0.1]", r"jacobian_increment: must be a number > 0 or 2"),
    ("jacobian_increment = [0.01, 0.1]", "", r"jacobian_increment: missing"),
    ('jacobian_method = "finite-difference"', "", r"jacobian_increment: only for jacobian_method"),
    ('jacobian_method = "finite-difference"', 'jacobian_method = "secant"',
     r"jacobian_method: must be 'directional' or"),
])
def test_finite_difference_jacobian_keys_are_checked(tmp_path, capsys, old, new, message):
    text = (SCENARIOS / "app1_bjt_v0_1.toml").read_text()
    assert old in text
    path = write_scenario(tmp_path, text.replace(old, new, 1), "app1_bad.toml")
    assert main(["simulate", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert re.search(message, err) and err.count("\n") == 1, err


# ------------------------------------------- every type error: exit 2, one line naming the key --

_APP4 = SCENARIOS / "app4_a5.toml"
_REGION = "region = { t = [0.0, 20.0], y = [[-2.0, 2.0]], dy = [[-2.0, 2.0]] }"


def _region(**keys: str) -> tuple[str, str]:
    given = {"t": "[0.0, 20.0]", "y": "[[-2.0, 2.0]]", "dy": "[[-2.0, 2.0]]", **keys}
    return _REGION, f"region = {{ {', '.join(f'{k} = {v}' for k, v in given.items())} }}"


# (scenario: "agv" or "app4", edit (old, new) of its text, extra arguments, where: the table and
# key the one line must name)
TYPE_ERRORS = {
    "plant.parameters as a list": ("agv", ("parameters = { g0 = 0.0 }", "parameters = [1, 2]"),
                                   [], r"\[plant\.parameters\]: must be a table"),
    "plant.uncertain as a string": ("agv", ("uncertain = { M = [0.5, 1.5], K = [0.5, 3.5] }",
                                            'uncertain = "M"'), [], r"\[plant\.uncertain\]: must be a table"),
    "G a string": ("agv", ("G = 1.5", 'G = "three"'), [], r"\[blocks\.pd\] G"),
    "G ragged": ("agv", ("G = 1.5", "G = [[1.0, 2.0], [3.0]]"), [], r"\[blocks\.pd\] G"),
    "G nan": ("agv", ("G = 1.5", "G = nan"), [], r"\[blocks\.pd\] G"),
    "sample_time a string": ("agv", ("G = 1.5", 'G = 1.5\nsample_time = "x"'), [],
                             r"\[blocks\.pd\] sample_time"),
    "sample_time negative": ("agv", ("G = 1.5", "G = 1.5\nsample_time = -0.01"), [],
                             r"\[blocks\.pd\] sample_time: must be > 0"),
    "a nan": ("agv", ("a = 5.0", "a = nan"), [], r"\[blocks\.pd\] a"),
    "a a string": ("agv", ("a = 5.0", 'a = "5"'), [], r"\[blocks\.pd\] a"),
    "design a nan": ("app4", ("a = 5.0\ng = 3.0", "a = nan\ng = 3.0"), [], r"\[design\] a"),
    "design a a string": ("app4", ("a = 5.0\ng = 3.0", 'a = "5"\ng = 3.0'), [], r"\[design\] a"),
    "region y a string": ("app4", _region(y='"big"'), [], r"\[design\.region\] y"),
    "region t a string": ("app4", _region(t='"x"'), [], r"\[design\.region\] t"),
    "region y one bound": ("app4", _region(y="[[-2.0]]"), [], r"\[design\.region\] y"),
    "disturbance one bound": ("app4", ("rho_max = 60.0", "rho_max = 60.0\ndisturbance = { d = [1.0] }"),
                              [], r"\[design\.disturbance\] d"),
    "disturbance three bounds": ("app4", ("rho_max = 60.0",
                                          "rho_max = 60.0\ndisturbance = { d = [-1.0, 0.0, 1.0] }"),
                                 [], r"\[design\.disturbance\] d"),
    "negative samples": ("agv", None, ["--samples", "-5"], r"--samples"),
    "step longer than the run": ("agv", ("step = 1e-3", "step = 5.0"), [], r"\[scenario\] step"),
    "stop_time 1e9": ("agv", ("stop_time = 3.0", "stop_time = 1e9"), [],
                      r"\[scenario\] (step|stop_time): .*cannot be right"),
    "step 1e-12": ("agv", ("step = 1e-3", "step = 1e-12"), [],
                   r"\[scenario\] (step|stop_time): .*cannot be right"),
    "n_rho 1e8": ("app4", ("rho_max = 60.0", "rho_max = 60.0\nn_rho = 1e8"), [],
                  r"\[design\] n_rho"),
    "n_rho 10**8": ("app4", ("rho_max = 60.0", "rho_max = 60.0\nn_rho = 100000000"), [],
                    r"\[design\] n_rho: must be <="),
    "a thousand unary minuses": ("agv", ('r = ["sin(t)"]', 'r = ["' + "-" * 1000 + 't"]'), [],
                                 r"\[reference\] r: expression .*nested deeper than"),
    "samples of the design": ("app4", ("rho_max = 60.0", "rho_max = 60.0\nsamples = 1e12"), [],
                              r"\[design\] samples"),
}


@pytest.mark.parametrize("case", TYPE_ERRORS, ids=list(TYPE_ERRORS))
def test_every_type_error_exits_2_with_one_line_naming_file_table_and_key(tmp_path, capsys, case):
    kind, edit, extra, where = TYPE_ERRORS[case]
    path = agv_scenario(tmp_path) if kind == "agv" else \
        write_scenario(tmp_path, _APP4.read_text(), "app4.toml")
    if edit is not None:
        text = path.read_text()
        assert edit[0] in text
        path.write_text(text.replace(edit[0], edit[1], 1))
    assert main(["check", str(path), "--workers", "1", *extra]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    if not extra:
        assert err.startswith(f"fmi-pd: error: {path} "), err
    assert re.search(where, err), err


def test_reproduce_refuses_fewer_than_one_worker_before_any_run(tmp_path, capsys):
    assert main(["reproduce", "--workers", "0", "--out", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err == "fmi-pd: error: --workers: must be >= 1, got 0\n"
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------------ output files --

def test_two_runs_into_one_folder_leave_one_complete_csv(tmp_path):
    """Two ``simulate`` processes write the same CSV at once: it ends up equal to one of the
    two complete results (each is written to a temporary file and renamed into place)."""
    folders = {}
    for label, G in (("a", 1.5), ("b", 3.0)):  # two different runs of scenarios named "agv"
        (tmp_path / label).mkdir()
        folders[label] = agv_scenario(tmp_path / label, G=G)
        folders[label].write_text(folders[label].read_text().replace("stop_time = 3.0",
                                                                     "stop_time = 1.0"))
        assert main(["simulate", str(folders[label]), "--out", str(tmp_path / f"ref_{label}")]) \
            in (0, 1)
    references = {(tmp_path / f"ref_{k}" / "agv.csv").read_bytes() for k in folders}
    assert len(references) == 2
    shared = tmp_path / "shared"
    runs = [subprocess.Popen([sys.executable, "-m", "fmi_pd.cli", "simulate", str(path),
                              "--out", str(shared)], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE) for path in folders.values()]
    for run in runs:
        _, err = run.communicate(timeout=120)
        assert run.returncode in (0, 1), err
    assert (shared / "agv.csv").read_bytes() in references
    assert sorted(p.name for p in shared.iterdir()) == ["agv.csv", "agv.png"]  # no partial file


def test_out_an_existing_file_exits_2_before_the_run(fault_fmus, tmp_path, capsys):
    # the plant hangs: a run would last the whole --timeout
    scenario = faulty_scenario(tmp_path, fault_fmus["2.0"], "hang", t_fault=0.0)
    taken = tmp_path / "taken"
    taken.write_text("mine")
    start = time.monotonic()
    assert main(["simulate", str(scenario), "--out", str(taken), "--timeout", "60"]) == 2
    assert time.monotonic() - start < 5.0
    assert f"--out {taken}: is a file, not a folder" in capsys.readouterr().err
    assert taken.read_text() == "mine"


def test_junit_a_folder_exits_2_before_the_run(fault_fmus, tmp_path, capsys):
    scenario = faulty_scenario(tmp_path, fault_fmus["2.0"], "hang", t_fault=0.0)
    start = time.monotonic()
    assert main(["check", str(scenario), "--junit", str(tmp_path), "--timeout", "60"]) == 2
    assert time.monotonic() - start < 5.0
    assert f"--junit {tmp_path}: is a folder, not a file" in capsys.readouterr().err


# ------------------------------------------------------------------------------- memory --

def test_a_long_scenario_runs_without_allocating_its_rows_up_front(tmp_path):
    """stop_time = 50000 s at 1 ms is 5e7 rows: allocated up front, the AGV's 8 columns would
    take 3.2 GB. Interrupted a few seconds in, no process of the run has used more than a
    small part of that, and the rows so far are kept in ``agv.incomplete.csv``."""
    path = agv_scenario(tmp_path)
    path.write_text(path.read_text().replace("stop_time = 3.0", "stop_time = 50000.0"))
    with fmi_pd(["simulate", str(path), "--out", "out"], tmp_path) as run:
        deadline = time.monotonic() + 60
        while not run_processes(run.pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(3.0)  # the run is under way
        processes = [pid for pid, _, _ in session_processes(run.pid)]
        peak = max(peak_rss(pid) for pid in processes)
        (rows_file,) = (tmp_path / "tmp").glob("fmi-pd-runs-*/0.rows")  # where the child records
        size = rows_file.stat().st_size
        os.kill(run.pid, signal.SIGINT)
        _, err = run.communicate(timeout=30)
        assert run.returncode == 130, err
        assert peak < 400 * 2**20, f"a process of the run peaked at {peak / 2**20:.0f} MiB"
        assert size < 50 * 2**20, f"the rows file has {size / 2**20:.0f} MiB"  # chunk by chunk
        rows = (tmp_path / "out" / "agv.incomplete.csv").read_text().splitlines()
        assert rows[0].startswith('"time"') and len(rows) > 100  # header, the first seconds
        assert "interrupted" in err and "Traceback" not in err
