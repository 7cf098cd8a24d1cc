"""A scenario's export: what is exported (the designed gain, the wiring), what is refused,
and the exported loops under libcosim against fmi-pd's Jacobi master."""

from __future__ import annotations

import shutil
from dataclasses import replace

import numpy as np
import pytest

from helpers.masters import run_libcosim
from helpers.paths import SCENARIOS, THIRD_PARTY
from helpers.scenario_files import PD_CONNECT, agv_scenario, write_scenario
from helpers.ssp_files import EDRIVE_J, edrive_ssp

from fmi_pd.errors import InputError
from fmi_pd.export import GainExport, PWMExport, DCMotorExport, read_ssp
from fmi_pd.scenario.design_step import design_scenario
from fmi_pd.scenario.export_step import export_scenario, exported_gain, scenario_export
from fmi_pd.scenario.factories import build_loop
from fmi_pd.scenario.format import load_scenario
from fmi_pd.scenario.runs import run_scenario


def _need_compiler() -> None:
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler: the FMUs cannot be built")


# ------------------------------------------------------------ what is exported --

def test_app4_exports_its_law_with_the_designed_gain_and_its_wiring():
    scenario = load_scenario(SCENARIOS / "app4_a5.toml")
    report = design_scenario(scenario, majorant=False)
    export = scenario_export(scenario)
    spec = export.spec
    assert spec.name == "app4_a5_controller"
    assert (spec.a, spec.gain) == (report.a, GainExport("identity", g=report.gain.scale))
    # the run uses the same gain: the PD law's matrix is g I
    pd = build_loop(scenario, report.gain).blocks["pd"]
    assert pd.matrix.tolist() == [[spec.gain.g]]
    assert spec.reference.kind == "bessel" and spec.reference.omega_b == scenario.reference.omega_b
    assert (spec.step, spec.stop_time) == (scenario.step, scenario.stop_time)
    assert set(export.connections) == {("plant.y", "controller.y"),
                                       ("plant.dy", "controller.dy"),
                                       ("controller.u", "plant.u")}
    assert list(export.fmus) == ["plant"]


def test_a_design_without_g_exports_the_designs_smallest_gain(tmp_path):
    """No g in [design]: the run uses the design's g_min (DesignReport.gain), so does the export."""
    text = (SCENARIOS / "app4_a5.toml").read_text()
    assert "\ng = 3.0\n" in text
    path = write_scenario(tmp_path, text.replace("\ng = 3.0\n", "\n"), "app4_gmin.toml")
    scenario = load_scenario(path)
    report = design_scenario(scenario, majorant=False)
    assert report.g == report.g_min
    assert exported_gain(scenario).scale == report.gain.scale
    spec = scenario_export(scenario).spec
    assert spec.gain == GainExport("identity", g=report.g_min)


def test_a_law_without_design_exports_its_own_gain_and_actuators(tmp_path):
    path = write_scenario(tmp_path, PWM_MOTOR, "pwm_motor.toml")
    spec = scenario_export(load_scenario(path)).spec
    assert (spec.a, spec.gain) == (10.0, GainExport("identity", g=1.5))
    assert spec.actuators == (PWMExport(0.01, 10.0, None, False, "pwm"),
                              DCMotorExport(20.0, 0.1, 1.0, None, 0.0, "motor"))


# --------------------------------------------------------------- what is refused --

def _refusal(tmp_path, text: str, match: str) -> None:
    path = write_scenario(tmp_path, text)
    with pytest.raises(InputError, match=match) as info:
        scenario_export(load_scenario(path))
    assert "\n" not in str(info.value)
    assert str(path) in str(info.value)


def _agv(tmp_path) -> str:
    return agv_scenario(tmp_path).read_text()


@pytest.mark.parametrize("edit, match", [
    # a disturbance source is not a control block
    (lambda t: t.replace('[connect]\n', '[blocks.dist]\ntype = "Expression"\n'
                         'expr = "0.5*sin(2*t)"\nnames = ["d"]\n\n[connect]\n'
                         '"plant.@d" = "dist.d"\n'),
     r"\[blocks.dist\]: type 'Expression' cannot be exported"),
    (lambda t: t.replace('kind = "expression"\nr = ["sin(t)"]',
                         'kind = "spline"\ntimes = [0, 1, 2, 3]\nvalues = [[0], [1], [0], [1]]'),
     r"block 'ref' \(reference\): kind 'spline' cannot be exported"),
    (lambda t: t.replace('[blocks.pd]\ntype = "PDLaw"', '[blocks.pd]\ntype = "PDLaw"\n'
                                                       'sample_time = 0.01'),
     r"block 'pd': 'sample_time' cannot be exported"),
    (lambda t: t.replace('"pd.r" = "ref.r"\n"pd.dr" = "ref.dr"',
                         '"pd.r" = "ref.dr"\n"pd.dr" = "ref.r"'),
     r"\[blocks.pd\]: input 'r' is fed by ref.dr; the exported controller feeds it from its "
     r"reference \(ref.r\)"),
    (lambda t: t.replace('"pd.y" = "plant.@y"', '"pd.y" = "ref.ddr"'),
     r"\[blocks.pd\]: input 'y' is fed by ref.ddr, not by an FMU"),
    (lambda t: t.replace('"plant.@u" = "pd.u"', '"plant.@u" = "ref.ddr"'),
     r"\[reference\]: output 'ddr' feeds plant.u, but the exported controller has no such "
     r"output"),
], ids=["disturbance block", "spline", "sampled law", "crossed reference", "y from the "
        "reference", "ddr to the plant"])
def test_what_cannot_be_exported_is_refused_naming_the_block(tmp_path, edit, match):
    _refusal(tmp_path, edit(_agv(tmp_path)), match)


def test_a_shipped_scenario_with_a_sum_block_is_refused():
    with pytest.raises(InputError, match=r"exA3.toml \[blocks.law\]: type 'Sum' cannot be "
                                         r"exported"):
        scenario_export(load_scenario(SCENARIOS / "exA3.toml"))


def test_a_refused_export_writes_nothing(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    with pytest.raises(InputError):
        export_scenario(load_scenario(SCENARIOS / "exA6.toml"), out)
    assert list(out.iterdir()) == []


def test_start_values_other_tools_may_ignore_are_exported_with_a_warning(tmp_path):
    """libcosim applies SSP parameter sets to parameters and inputs only: the start value of
    the plant's output dy (a state) is written, and said to be at risk."""
    path = write_scenario(tmp_path, PWM_MOTOR.replace("g0 = 0.0 }\n", "g0 = 0.0 }\n"
                                                                     "start = { dy = 1.0 }\n"))
    export = scenario_export(load_scenario(path))
    assert export.parameters["plant"] == {"M": 1.2, "K": 1.5, "g0": 0.0, "dy": 1.0}
    assert [w.split(":")[0] for w in export.warnings] == ["plant.dy"]
    assert "causality 'output'" in export.warnings[0]


# ------------------------------------------- the exported loop under libcosim --

PWM_MOTOR = """
[scenario]
title = "AGV: PD law, PWM and DC motor"
stop_time = 3.0
step = 1e-3

[plant]
fmu = "AGV"
u = ["u"]
y = ["y"]
dy = ["dy"]
parameters = { M = 1.2, K = 1.5, g0 = 0.0 }

[reference]
kind = "expression"
r = ["sin(t)"]
dr = ["cos(t)"]

[blocks.pd]
type = "PDLaw"
a = 10.0
G = 1.5

[blocks.pwm]
type = "PWM"
period = 0.01
u_max = 10.0

[blocks.motor]
type = "DCMotor"
R = 20.0

[connect]
"pd.r" = "ref.r"
"pd.dr" = "ref.dr"
"pd.y" = "plant.@y"
"pd.dy" = "plant.@dy"
"pwm.u" = "pd.u"
"motor.v" = "pwm.y"
"motor.dy" = "plant.@dy"
"plant.@u" = "motor.u"
"""


def _libcosim_vs_jacobi(scenario, tmp_path, watch: str, column: str) -> tuple[float, float]:
    """(libcosim vs fmi-pd's Jacobi run, libcosim vs the default run), of max|watch|."""
    controller, ssp = export_scenario(scenario, tmp_path / "out")
    steps = round(scenario.stop_time / scenario.step)
    got = run_libcosim(ssp, steps, scenario.step, tmp_path, watch=watch)
    jacobi = run_scenario(replace(scenario, master="jacobi")).result[column][1:]
    default = run_scenario(scenario).result[column][1:]
    scale = float(np.max(np.abs(jacobi)))
    return (float(np.max(np.abs(got - jacobi))) / scale,
            float(np.max(np.abs(got - default))) / scale)


def test_a_pwm_and_dc_motor_loop_runs_in_libcosim_as_in_fmi_pds_jacobi_master(tmp_path):
    """The law, the PWM (latched at communication points) and the DC motor (its state
    integrated with the plant outputs at the start of each step) in the exported FMU under
    libcosim; the plant's parameters come from the SSP's parameter set."""
    _need_compiler()
    scenario = load_scenario(write_scenario(tmp_path, PWM_MOTOR, "pwm_motor.toml"))
    jacobi_gap, default_gap = _libcosim_vs_jacobi(scenario, tmp_path, "plant.y", "plant.y")
    assert jacobi_gap <= 1e-6
    assert default_gap > 1e3 * jacobi_gap  # the scheme matters, and the test sees it


SSP_PLANT_PD = """
[scenario]
title = "Dymola e-drive from an SSP, PD law on the motor voltage"
stop_time = 1.5
step = 1e-3

[plant]
ssp = "edrive.ssp"
u = ["emachine.U"]
d = ["edrive.M_B"]
y = ["edrive.phiA"]
dy = ["edrive.wA"]

[reference]
kind = "bessel"
times = [0.0, 0.2, 1.2, 3.0]
values = [[0.0], [0.0], [10.0], [10.0]]
omega_b = 10.0

[blocks.pd]
type = "PDLaw"
a = 20.0
G = 0.4

""" + PD_CONNECT


def test_a_plant_from_an_ssp_exports_with_all_its_components(tmp_path):
    """Three Dymola FMUs loaded from an SSP, the controller exported beside them: libcosim
    runs the four as fmi-pd's Jacobi master runs the scenario."""
    _need_compiler()
    if not THIRD_PARTY.is_dir():
        pytest.skip("shared/third_party_fmus is not beside the clone")
    edrive_ssp(tmp_path / "edrive.ssp")
    scenario = load_scenario(write_scenario(tmp_path, SSP_PLANT_PD, "edrive_ssp.toml"))
    export = scenario_export(scenario)
    assert list(export.fmus) == ["emachine", "edrive", "stimuli"]
    assert {("controller.u", "emachine.U"), ("edrive.phiA", "controller.y"),
            ("stimuli.M_load", "edrive.M_B")} <= set(export.connections)
    jacobi_gap, _ = _libcosim_vs_jacobi(scenario, tmp_path, "edrive.phiA", "edrive.phiA")
    assert jacobi_gap <= 1e-6
    read = read_ssp(tmp_path / "out" / "edrive_ssp.ssp")
    assert read.component("edrive").parameters["inertia.J"] == EDRIVE_J
