"""A closed loop exported (controller FMU + SSP) and run by masters other than fmi-pd's.

* libcosim (``helpers.masters.run_libcosim``: libcosimpy in a child process with a timeout)
  runs the SSP; an independent Jacobi co-simulation of the same FMUs written with fmpy
  (``helpers.masters.jacobi``) must give the same plant output to 1e-6 of max|y|.
* The exported controller FMU in fmi-pd's own master reproduces the run of the Python blocks,
  under the default master (Gauss-Seidel: its inputs set before its outputs are read) and
  under ``master="jacobi"`` (its outputs read from the inputs of its last step).

The controller here is made from plain tables (the scenario's ``[reference]`` and the PD law
of its ``[design]``), as the export layer sees it; the scenario's own export is tested in
``tests/scenario/test_export_step.py`` and ``tests/applications/test_export_app4.py``.
"""

from __future__ import annotations

import shutil
import sys
from dataclasses import replace

import numpy as np
import pytest

from helpers.masters import jacobi, run_libcosim
from helpers.paths import SCENARIOS

from fmi_pd.build import builtin_fmu
from fmi_pd.errors import InputError
from fmi_pd.export.controller import controller_spec
from fmi_pd.export.loop import export_loop
from fmi_pd.export.ssp import Connection, read_ssp
from fmi_pd.scenario.export_step import exported_gain
from fmi_pd.scenario.factories import build_loop
from fmi_pd.scenario.format import load_scenario
from fmi_pd.sim import FMUBlock, Loop

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

SCENARIO = SCENARIOS / "app4_a5.toml"
LINKS = [("plant.y", "controller.y"), ("plant.dy", "controller.dy"), ("controller.u", "plant.u")]


def _need_compiler() -> None:
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler: the FMUs cannot be built")


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """Application 4's plant FMU, the controller FMU and the SSP (from plain tables)."""
    _need_compiler()
    scenario = load_scenario(SCENARIO)
    tables = tomllib.loads(SCENARIO.read_text())
    design = tables["design"]  # a and g of the law (the form is g I)
    spec = controller_spec(f"{scenario.name}_controller", tables["reference"],
                           {"pd": {"type": "PDLaw", "a": design["a"], "G": design["g"]}},
                           m=scenario.plant.m, step=scenario.step, stop_time=scenario.stop_time)
    out = tmp_path_factory.mktemp("export")
    plant = builtin_fmu(scenario.plant.fmu)
    controller, ssp = export_loop(spec, {"plant": plant}, out, name=scenario.name,
                                  connections=LINKS)
    assert sorted(p.name for p in out.iterdir()) == ["app4_a5.ssp", "app4_a5_controller.fmu"]
    return scenario, plant, controller, ssp


def test_libcosim_runs_the_ssp_as_an_independent_jacobi_master_does(exported, tmp_path, capsys):
    scenario, plant, controller, ssp = exported
    steps = round(scenario.stop_time / scenario.step)
    y_libcosim = run_libcosim(ssp, steps, scenario.step, tmp_path)
    y_jacobi = jacobi({"plant": plant, "controller": controller}, LINKS, scenario.step, steps,
                      "plant.y")
    scale = float(np.max(np.abs(y_jacobi)))
    gap = float(np.max(np.abs(y_libcosim - y_jacobi[1:]))) / scale
    with capsys.disabled():
        print(f"\nApplication 4: libcosim vs an independent Jacobi master: {gap:.3g} of max|y|")
    assert gap <= 1e-6


def test_libcosim_runs_a_pwm_loop_as_the_jacobi_master_does(tmp_path):
    """Example A6's law and PWM on the AGV (without its disturbance input): the PWM latches
    at the communication points the same way under libcosim's calls and under fmpy's."""
    _need_compiler()
    spec = controller_spec("pwm_loop_controller", {"kind": "expression", "r": ["sin(t)"],
                                                   "dr": ["cos(t)"]},
                           {"pd": {"type": "PDLaw", "a": 10.0, "G": 1.5},
                            "pwm": {"type": "PWM", "period": 0.01, "u_max": 10.0}},
                           m=1, step=1e-3, stop_time=3.0)
    plant = builtin_fmu("AGV")
    parameters = {"M": 1.3, "K": 1.7, "g0": 5.0}  # not the FMU's starts: the SSP sets them
    controller, ssp = export_loop(spec, {"plant": plant}, tmp_path / "out", name="pwm_loop",
                                  connections=LINKS, parameters={"plant": parameters})
    steps = 3000
    y_libcosim = run_libcosim(ssp, steps, 1e-3, tmp_path)
    y_jacobi = jacobi({"plant": plant, "controller": controller}, LINKS, 1e-3, steps,
                      "plant.y", starts={"plant": parameters})
    scale = float(np.max(np.abs(y_jacobi)))
    assert np.max(np.abs(y_libcosim - y_jacobi[1:])) <= 1e-6 * scale


@pytest.mark.parametrize("master", ["gauss-seidel", "jacobi"])
def test_the_exported_controller_in_fmi_pds_master_reproduces_the_blocks(exported, master):
    """Under either master, the controller FMU in place of the Python blocks gives their run:
    Gauss-Seidel sets its inputs at t_n before reading its outputs (it feeds through),
    Jacobi reads the outputs its last step left (the inputs of t_{n-1})."""
    scenario, plant, controller, _ = exported
    loop = Loop(step=scenario.step, master=master)
    loop.add("plant", FMUBlock(plant, "CS"))
    loop.add("controller", FMUBlock(controller, "CS"))
    for start, end in LINKS:
        loop.connect(start, end)
    with_fmu = loop.run(scenario.stop_time)
    blocks = build_loop(replace(scenario, master=master), exported_gain(scenario))
    with_blocks = blocks.run(scenario.stop_time)
    scale = float(np.max(np.abs(with_blocks["plant.y"])))
    assert np.max(np.abs(with_fmu["plant.y"] - with_blocks["plant.y"])) <= 1e-12 * scale
    for name in ("u", "e", "de"):
        got, want = with_fmu[f"controller.{name}"], with_blocks[f"pd.{name}"]
        assert np.max(np.abs(got - want)) <= 1e-12 * np.max(np.abs(want))
    np.testing.assert_allclose(with_fmu["controller.r"], with_blocks["ref.r"], rtol=0,
                               atol=1e-13)


def test_the_ssp_holds_both_fmus_and_the_design(exported):
    scenario, plant, controller, ssp = exported
    read = read_ssp(ssp)
    assert [(c.name, c.source) for c in read.components] == [
        ("plant", "resources/ScalarTV.fmu"), ("controller", "resources/app4_a5_controller.fmu")]
    values = read.component("controller").parameters
    assert (values["a"], values["g"], values["omega_b"]) == (5.0, 3.0, 3.0)
    assert (read.step, read.stop_time) == (scenario.step, scenario.stop_time)
    assert read.connections == tuple(Connection.of(a, b) for a, b in LINKS)


def test_a_failed_loop_export_leaves_nothing(tmp_path):
    spec = controller_spec("c", {"kind": "constant", "value": [1.0]},
                           {"pd": {"type": "PDLaw", "a": 5.0}}, m=1, step=1e-3)
    out = tmp_path / "out"
    with pytest.raises(InputError, match="the FMU .*missing.fmu of component 'plant' is not a file"):
        export_loop(spec, {"plant": tmp_path / "missing.fmu"}, out, name="loop",
                    connections=LINKS)
    assert list(out.iterdir()) == []
    with pytest.raises(InputError, match="a plant component is called 'controller'"):
        export_loop(spec, {"controller": tmp_path / "x.fmu"}, out, name="loop", connections=())
    assert list(out.iterdir()) == []
