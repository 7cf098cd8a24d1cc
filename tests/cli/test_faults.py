"""Plants that crash, hang, fail or output NaN, through the command line: every run gets a
verdict, keeps its completed rows, and leaves no process and no temporary folder behind.

The plant is the fault-injection FMU built from ``tests/data/plant_models/Faulty`` (fixture
``fault_fmus``): from ``t_fault = 0.5`` s on, and only where ``M > M_fault``, it segfaults,
calls ``_Exit(3)``, returns an error status, hangs or makes an output NaN. Signals and process
trees are tested on ``fmi-pd`` in a subprocess of its own session, with ``TMPDIR`` pointing at
a folder of the test so that every temporary folder it made can be seen to be gone
(:mod:`helpers.processes`).
"""

from __future__ import annotations

import os
import re
import signal
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

from fmi_pd.cli import main
from fmi_pd.sim import read_csv
from helpers.processes import (fmi_pd, no_process_left, run_processes, session_processes,
                               with_thread_named)
from helpers.feature_fmus import build_pythonfmu
from helpers.scenario_files import PD_CONNECT, faulty_scenario, write_scenario

STEP, T_FAULT = 1e-3, 0.5
#: The rows a run that fails at T_FAULT completes: t = 0, 1 ms, ..., 499 ms.
ROWS_BEFORE = np.arange(0.0, T_FAULT - STEP / 2, STEP)


def _csv_times(path: Path) -> np.ndarray:
    return read_csv(path)["time"]


# ------------------------------------------- a run whose process dies or whose FMU fails --

@pytest.mark.parametrize("version, mode, status", [
    ("2.0", "segfault", r"process died \(SIGSEGV\) in block 'plant'"),
    ("3.0", "segfault", r"process died \(SIGSEGV\) in block 'plant'"),
    ("2.0", "exit", r"process died \(exit code 3\) in block 'plant'"),
    ("3.0", "exit", r"process died \(exit code 3\) in block 'plant'"),
    ("2.0", "error", r"in block 'plant': fmi2DoStep returned fmi2Error .*derivative 'der\(dy\)' "
                     r"is NaN at t = 0\.5"),
    ("3.0", "error", r"in block 'plant': fmi3DoStep returned fmi3Error .*derivative 'der\(dy\)' "
                     r"is NaN at t = 0\.5"),
], ids=["fmi2-segfault", "fmi3-segfault", "fmi2-exit", "fmi3-exit", "fmi2-error", "fmi3-error"])
def test_simulate_a_failing_plant_names_it_and_keeps_the_rows_before(
        fault_fmus, tmp_path, capsys, monkeypatch, version, mode, status):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # where the runs' folder goes
    scenario = faulty_scenario(tmp_path, fault_fmus[version], mode)
    assert main(["simulate", str(scenario), "--out", str(tmp_path / "out")]) == 1
    out, err = capsys.readouterr()
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert re.search(status, err), err
    times = _csv_times(tmp_path / "out" / "faulty.csv")
    np.testing.assert_allclose(times, ROWS_BEFORE, rtol=0, atol=1e-12)  # every row before it
    assert f"t = {times[-1]:.6g}" in err  # the last completed time
    assert "FAIL tracking" in out
    assert not list(tmp_path.glob("fmi-pd-runs-*"))


def test_simulate_in_a_process_of_its_own_leaves_no_temp_folder(fault_fmus, tmp_path):
    """The same as a command: exit 1, the line on stderr, and every temporary folder it made
    (the runs' rows ``fmi-pd-runs-*``, the extracted FMUs ``fmi-pd-fmus-*``) removed."""
    scenario = faulty_scenario(tmp_path, fault_fmus["2.0"], "segfault")
    with fmi_pd(["simulate", str(scenario), "--out", "out"], tmp_path) as run:
        out, err = run.communicate(timeout=120)
        assert run.returncode == 1, err
        assert err.count("\n") == 1 and "process died (SIGSEGV) in block 'plant'" in err, err
        assert len(_csv_times(tmp_path / "out" / "faulty.csv")) == len(ROWS_BEFORE)
        assert list((tmp_path / "tmp").iterdir()) == []
        assert no_process_left(run.pid, 2.0) == []


def test_a_healthy_run_of_the_fault_plant_completes(fault_fmus, tmp_path, capsys):
    """The control of the tests above: with mode 0 the same loop runs to its stop time."""
    scenario = faulty_scenario(tmp_path, fault_fmus["2.0"], "none")
    assert main(["simulate", str(scenario), "--out", str(tmp_path / "out")]) == 0
    assert len(_csv_times(tmp_path / "out" / "faulty.csv")) == 1001
    assert "PASS tracking" in capsys.readouterr().out


def test_a_nan_output_is_named_by_the_fmu(fault_fmus, tmp_path, capsys):
    scenario = faulty_scenario(tmp_path, fault_fmus["2.0"], "nan")
    assert main(["simulate", str(scenario), "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err
    assert re.search(r"in block 'plant': .*output 'speed' is NaN at t = 0\.5", err), err
    assert "'pd'" not in err


NAN_LOOP = """
[scenario]
stop_time = 1.0
step = 1e-3

[plant]
fmu = "{fmu}"
feedthrough = false  # pythonfmu declares no dependencies; its outputs are its states
u = ["F"]
y = ["x"]
dy = ["v"]

[reference]
kind = "expression"
r = ["0.5*sin(t)"]

[blocks.pd]
type = "PDLaw"
a = 5.0
G = 1.0

""" + PD_CONNECT + """
[[check]]
name = "tracking"
signal = "pd.e"
bound = 1.0
"""


def test_a_nan_output_with_an_ok_status_is_blamed_on_that_output_by_name(tmp_path, capsys):
    """A third-party-like FMU (pythonfmu) whose output ``v`` turns NaN at 0.5 s while every
    call returns OK: the verdict names that output, not the PD law that reads it next."""
    fmu = build_pythonfmu("nan_velocity.py", tmp_path / "fmu")
    scenario = write_scenario(tmp_path, NAN_LOOP.replace("{fmu}", str(fmu)), "nan.toml")
    assert main(["simulate", str(scenario), "--out", str(tmp_path / "out")]) == 1
    out, err = capsys.readouterr()
    assert re.search(r"FMU 'plant' output 'v' became nan at t = 0\.5\b", err), err
    assert "FAIL tracking" in out and "'pd'" not in err


# ------------------------------------------------- check over a box with crashing vertices --

def _cases(junit: Path) -> dict[str, etree._Element]:
    return {case.get("name"): case for case in etree.parse(str(junit)).getroot()
            if case.tag == "testcase"}


@pytest.mark.parametrize("version, mode, status", [("2.0", "segfault", "SIGSEGV"),
                                                   ("3.0", "exit", "exit code 3")],
                         ids=["fmi2-segfault", "fmi3-exit"])
def test_check_keeps_the_verdicts_of_the_vertices_that_did_not_crash(
        fault_fmus, tmp_path, capsys, monkeypatch, version, mode, status):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # where the runs' folder goes
    scenario = faulty_scenario(tmp_path, fault_fmus[version], mode, M_fault=1.0)
    junit = tmp_path / "junit.xml"
    assert main(["check", str(scenario), "--workers", "2", "--junit", str(junit)]) == 1
    out = capsys.readouterr().out
    cases = _cases(junit)
    assert len(cases) == 4  # one per vertex (and check)
    for name, case in cases.items():
        if "M = 1.5" in name:  # above M_fault: crashed, an <error> naming status and time
            (error,) = case
            assert error.tag == "error" and status in error.get("message"), error.get("message")
            assert "last completed time t = 0.499" in error.get("message")
        else:  # the others keep their verdicts: passed (their values: the test below)
            assert len(case) == 0
    root = etree.parse(str(junit)).getroot()
    assert (root.get("tests"), root.get("errors"), root.get("failures")) == ("4", "2", "0")
    assert out.count(f"stopped: the run's process died ({status})") == 2
    assert not list(tmp_path.glob("fmi-pd-runs-*"))


def test_check_verdict_values_of_healthy_vertices_are_those_of_a_healthy_box(fault_fmus, tmp_path):
    """The vertices below M_fault give the same check values whether or not others crash."""
    from fmi_pd.scenario.format import load_scenario
    from fmi_pd.scenario.runs import run_box

    healthy = run_box(load_scenario(faulty_scenario(tmp_path, fault_fmus["2.0"], "none",
                                                    name="a.toml")), workers=2)
    crashing = run_box(load_scenario(faulty_scenario(tmp_path, fault_fmus["2.0"], "segfault",
                                                     M_fault=1.0, name="b.toml")), workers=2)
    for good, run in zip(healthy, crashing):
        if run.parameters["M"] < 1.0:
            assert run.error is None and run.checks == good.checks
            np.testing.assert_array_equal(run.result["plant.y"], good.result["plant.y"])
        else:
            assert "SIGSEGV" in run.error and len(run.result) == len(ROWS_BEFORE)
            np.testing.assert_array_equal(run.result["plant.y"],
                                          good.result["plant.y"][:len(ROWS_BEFORE)])


# ------------------------------------------------------------------------- time limits --

def test_a_hanging_plant_times_out_and_its_process_is_gone(fault_fmus, tmp_path):
    scenario = faulty_scenario(tmp_path, fault_fmus["2.0"], "hang")
    start = time.monotonic()
    with fmi_pd(["simulate", str(scenario), "--out", "out", "--timeout", "2"], tmp_path) as run:
        out, err = run.communicate(timeout=60)
        elapsed = time.monotonic() - start
        assert run.returncode == 1, err
        assert re.search(r"timed out after 2 s \(wall clock\) in block 'plant'; last completed "
                         r"time t = 0\.499", err), err
        assert 2.0 < elapsed < 20.0
        assert no_process_left(run.pid, 2.0) == []  # the hung child was killed, nothing is left
        np.testing.assert_allclose(_csv_times(tmp_path / "out" / "faulty.csv"), ROWS_BEFORE,
                                   rtol=0, atol=1e-12)
        assert list((tmp_path / "tmp").iterdir()) == []


def test_the_scenario_timeout_key_limits_a_run(fault_fmus, tmp_path, capsys):
    scenario = faulty_scenario(tmp_path, fault_fmus["2.0"], "hang", head="timeout = 1.5")
    assert main(["simulate", str(scenario), "--out", str(tmp_path / "out")]) == 1
    assert "timed out after 1.5 s" in capsys.readouterr().err


# ------------------------------------------------------------------------------ signals --

@pytest.mark.parametrize("number, group", [(signal.SIGINT, True), (signal.SIGINT, False),
                                           (signal.SIGTERM, False)],
                         ids=["SIGINT-to-the-group", "SIGINT", "SIGTERM"])
def test_a_signal_stops_check_within_2_s_with_no_orphan_and_incomplete_outputs(
        fault_fmus, tmp_path, number, group):
    # the vertices with M = 1.5 hang at t = 0.5 s; the two with M = 0.5 complete: the four
    # vertices run as two lockstep batches of two (M = 0.5 and M = 1.5), each in a child
    # process, on the local Dask cluster
    scenario = faulty_scenario(tmp_path, fault_fmus["2.0"], "hang", M_fault=1.0)
    command = ["check", str(scenario), "--workers", "2", "--junit", "junit.xml"]
    with fmi_pd(command, tmp_path) as run:
        # the signal comes when the hanging batch is alone: the plant names its hanging thread
        # (model.c), and the other batch's process has been seen and has ended a second ago,
        # time for its results to reach fmi-pd (on a loaded machine either batch may start
        # first, or the other late)
        seen: set[int] = set()
        hanging: set[int] = set()
        alone_since = None
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and run.poll() is None:
            now, alive = time.monotonic(), set(run_processes(run.pid))
            seen |= alive
            hanging |= with_thread_named(alive - hanging, "fmi-pd-hanging")
            if hanging and seen - hanging and alive <= hanging:
                alone_since = alone_since or now
                if now - alone_since > 1.0:
                    break
            time.sleep(0.01)
        assert hanging, "the hanging batch did not start"
        assert seen - hanging, "the batch of M = 0.5 was never seen"
        assert alone_since is not None, "the batch of M = 0.5 did not end"
        assert run.poll() is None
        children = set(run_processes(run.pid)) | hanging
        start = time.monotonic()
        os.killpg(run.pid, number) if group else os.kill(run.pid, number)
        while children & {pid for pid, _, _ in session_processes(run.pid)} and \
                time.monotonic() - start < 10:
            time.sleep(0.01)
        assert time.monotonic() - start < 2.0  # every run process is gone within two seconds
        out, err = run.communicate(timeout=10)  # and fmi-pd exits, its outputs written
        assert time.monotonic() - start < 8.0
        assert run.returncode == 130, err
        assert "Traceback" not in err and "interrupted" in err, err
        assert no_process_left(run.pid, 2.0) == []
        assert list((tmp_path / "tmp").iterdir()) == []
        root = etree.parse(str(tmp_path / "junit.xml")).getroot()
        assert root.find("properties/property").attrib == {"name": "incomplete",
                                                           "value": "interrupted"}
        for name, case in _cases(tmp_path / "junit.xml").items():
            if "M = 1.5" in name:
                (error,) = case
                assert error.get("message") == "interrupted before its batch finished"
            else:
                assert len(case) == 0


def test_sigint_stops_reproduce_and_every_scenario_in_progress(tmp_path):
    """``reproduce`` designs and runs two scenarios at a time (a worker thread each): SIGINT,
    which only the main thread receives, still ends both scenarios' processes."""
    with fmi_pd(["reproduce", "--out", "out"], tmp_path) as run:
        deadline = time.monotonic() + 120
        while len(run_processes(run.pid)) < 2 and time.monotonic() < deadline \
                and run.poll() is None:
            time.sleep(0.05)
        assert len(run_processes(run.pid)) >= 2, "two scenarios did not run side by side"
        start = time.monotonic()
        os.kill(run.pid, signal.SIGINT)
        out, err = run.communicate(timeout=20)
        assert time.monotonic() - start < 5.0
        assert run.returncode == 130, err
        assert "Traceback" not in err and "interrupted" in err, err
        assert no_process_left(run.pid, 2.0) == []
        assert list((tmp_path / "tmp").iterdir()) == []
