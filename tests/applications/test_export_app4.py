"""Application 4 taken elsewhere: ``fmi-pd export`` and a run of the SSP by libcosim.

``fmi-pd export scenarios/app4_a5.toml`` writes the controller FMU and the SSP; libcosim
(libcosimpy, in a child process) runs the SSP; its plant output is held against
``fmi-pd simulate`` of the same scenario

* with ``[scenario] master = "jacobi"``: the same scheme, so the same run up to rounding
  (at most 1e-6 of max|y|; measured 1.6e-15);
* with the default Gauss-Seidel master: the controller sees ``y_n`` instead of ``y_{n-1}``,
  a one-step delay whose effect is first order in the step (measured 5.06e-4 of max|y| at
  h = 1e-3, 2.53e-4 at h = 5e-4): about the change of y over one step, ``h max|dy|``.
"""

from __future__ import annotations

import shutil
from dataclasses import replace

import numpy as np
import pytest

from helpers.masters import run_libcosim
from helpers.paths import SCENARIOS

from fmi_pd.cli import main
from fmi_pd.scenario.export_step import exported_gain
from fmi_pd.scenario.factories import build_loop
from fmi_pd.scenario.format import load_scenario
from fmi_pd.sim import read_csv

SCENARIO = SCENARIOS / "app4_a5.toml"


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler: the FMUs cannot be built")
    out = tmp_path_factory.mktemp("export")
    assert main(["export", str(SCENARIO), "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["app4_a5.ssp", "app4_a5_controller.fmu"]
    return out / "app4_a5.ssp"


def test_libcosim_runs_the_exported_ssp_as_fmi_pds_jacobi_master(exported, tmp_path, capsys):
    scenario = load_scenario(SCENARIO)
    steps = round(scenario.stop_time / scenario.step)
    y_libcosim = run_libcosim(exported, steps, scenario.step, tmp_path)

    # fmi-pd simulate of the same scenario with master = "jacobi"
    jacobi_scenario = tmp_path / "app4_a5.toml"
    text = SCENARIO.read_text()
    assert "\n[scenario]\n" in text
    jacobi_scenario.write_text(text.replace("\n[scenario]\n", '\n[scenario]\nmaster = "jacobi"\n'))
    assert main(["simulate", str(jacobi_scenario), "--out", str(tmp_path / "jacobi")]) == 0
    y_jacobi = read_csv(tmp_path / "jacobi" / "app4_a5.csv")["plant.y"]
    scale = float(np.max(np.abs(y_jacobi)))
    jacobi_gap = float(np.max(np.abs(y_libcosim - y_jacobi[1:]))) / scale

    # ... and with the default master (Gauss-Seidel)
    gain = exported_gain(scenario)
    default = build_loop(scenario, gain).run(scenario.stop_time)
    delay_gap = float(np.max(np.abs(y_libcosim - default["plant.y"][1:]))) / scale
    one_step = scenario.step * float(np.max(np.abs(default["plant.dy"]))) / scale
    with capsys.disabled():
        print(f"\nApplication 4: libcosim vs fmi-pd (master = jacobi): {jacobi_gap:.3g} of "
              f"max|y|; vs the default master: {delay_gap:.3g} (h max|dy| / max|y| = "
              f"{one_step:.3g})")
    assert jacobi_gap <= 1e-6
    # the one-step delay: about the change of y over one step, far above the rounding
    assert 0.5 * one_step <= delay_gap <= 2.0 * one_step
    assert delay_gap > 1e3 * jacobi_gap


def test_the_delay_effect_is_first_order_in_the_step():
    """Halving h halves the difference between the two masters (a one-step delay)."""
    scenario = load_scenario(SCENARIO)
    gain = exported_gain(scenario)
    gaps = []
    for h in (scenario.step, scenario.step / 2):
        at = replace(scenario, step=h)
        jacobi = build_loop(replace(at, master="jacobi"), gain).run(at.stop_time)["plant.y"]
        default = build_loop(at, gain).run(at.stop_time)["plant.y"]
        gaps.append(float(np.max(np.abs(jacobi - default)) / np.max(np.abs(default))))
    assert gaps[0] / gaps[1] == pytest.approx(2.0, rel=0.05)
