"""The scenario format (``fmi_pd.scenario.format``): the shipped scenarios load and cite the
paper."""

from __future__ import annotations

from fmi_pd.scenario.format import load_scenario
from fmi_pd.scenario.reproduce import shipped_scenarios
from helpers.paths import SCENARIOS


def test_every_shipped_scenario_loads():
    paths = shipped_scenarios()
    assert paths and all(p.parent == SCENARIOS for p in paths)
    for path in paths:
        scenario = load_scenario(path)
        assert scenario.paper or scenario.title
        assert path.read_text().lstrip().startswith("#"), f"{path.name} must cite the paper first"


def test_the_master_is_gauss_seidel_unless_the_scenario_says_jacobi(tmp_path):
    from helpers.scenario_files import agv_scenario

    path = agv_scenario(tmp_path)
    assert load_scenario(path).master == "gauss-seidel"
    path.write_text(path.read_text().replace("[scenario]\n", '[scenario]\nmaster = "jacobi"\n'))
    assert load_scenario(path).master == "jacobi"


def test_a_plant_is_one_fmu_or_an_ssp(tmp_path):
    from helpers.scenario_files import agv_scenario

    path = agv_scenario(tmp_path)
    path.write_text(path.read_text().replace('fmu = "AGV"', 'ssp = "system.ssp"'))
    plant = load_scenario(path).plant
    assert (plant.fmu, plant.ssp) == ("", "system.ssp")
