"""The scenario format (``fmi_pd.scenario.format``): the shipped scenarios load and cite the
paper."""

from __future__ import annotations

from pathlib import Path

import pytest

from fmi_pd.errors import InputError
from fmi_pd.scenario.format import load_scenario, scenario_from_dict
from fmi_pd.scenario.reproduce import shipped_scenarios
from helpers.paths import SCENARIOS


def test_every_shipped_scenario_loads():
    paths = shipped_scenarios()
    assert paths and all(p.parent == SCENARIOS for p in paths)
    for path in paths:
        scenario = load_scenario(path)
        assert scenario.paper or scenario.title
        assert path.read_text().lstrip().startswith("#"), f"{path.name} must cite the paper first"
        for key, entry in scenario.paper_values.items():  # REPORT.md's verdicts come from here
            assert entry.verdict is not None, f"{path.name} [paper] {key}: no verdict"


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


BASE = {
    "scenario": {"stop_time": 1.0, "step": 1e-3},
    "plant": {"fmu": "AGV", "u": ["u"], "y": ["y"], "dy": ["dy"],
              "uncertain": {"M": [0.5, 1.5]}},
    "reference": {"kind": "constant", "value": [0.0]},
    "blocks": {"pd": {"type": "PDLaw"}},
    "design": {"form": "identity", "a": 5.0},
}


def _load(**tables):
    data = {**BASE, **tables}
    return scenario_from_dict(data, Path("case.toml"))


def test_region_takes_fmu_variables_by_name_and_further_regions():
    s = _load(design={**BASE["design"], "region": {"t": [0.0, 2.0], "y": [-1.0, 1.0],
                                                   "K": [0.5, 3.5], "g0": 5.0},
                      "regions": {"trajectory": {"y": [[0.0, 0.5]]}}})
    assert s.design.region == {"t": (0.0, 2.0), "y": (-1.0, 1.0), "K": (0.5, 3.5),
                               "g0": (5.0, 5.0)}
    assert s.design.regions == {"trajectory": {"y": ((0.0, 0.5),)}}


@pytest.mark.parametrize("tables, message", [
    ({"design": {**BASE["design"], "region": {"M": [0.5, 1.5]}}},
     r"case.toml \[design.region\] M: is in \[plant.uncertain\]"),
    ({"design": {**BASE["design"], "regions": {"other": {"K": [2.0, 1.0]}}}},
     r"\[design.regions.other\] K: min 2 is greater than max 1"),
    ({"design": {**BASE["design"], "region": {"K": "wide"}}},
     r"\[design.region\] K: must be a finite number"),
    ({"paper": {"design:g_min": {"value": 1.0, "verdict": "agrees"}}},
     r"\[paper.'design:g_min'\] tolerance: missing"),
    ({"paper": {"design:g_min": {"value": 1.0, "verdict": "misprint"}}},
     r"explanation: missing"),
    ({"paper": {"design:g_min": {"value": 1.0, "verdict": "roughly", "explanation": "x"}}},
     r"verdict: must be one of"),
    ({"paper": {"threshold:K*": {"value": [2.0, 1.0], "verdict": "agrees"}}},
     r"value: min 2 is greater than max 1"),
    ({"stability": {"example": "A7", "controller": "pd"}}, r"\[stability\] example"),
    ({"stability": {"example": "A1", "controller": "pid"}},
     r"\[stability\] controller: no block 'pid' \(blocks: pd\)"),
])
def test_bad_regions_paper_entries_and_stability_name_file_table_key(tables, message):
    with pytest.raises(InputError, match=message) as error:
        _load(**tables)
    assert "\n" not in str(error.value)


def test_paper_entries_keep_value_verdict_tolerance_and_explanation():
    s = _load(paper={"design:g_min": 1.5,
                     "threshold:R*": {"value": [0.7, 0.9], "verdict": "agrees"},
                     "initial:plant.y": {"value": 2.0, "tolerance": 1e-3, "verdict": "agrees"},
                     "max:pd.e": {"value": 0.1, "verdict": "unprinted", "explanation": "why"}})
    v = s.paper_values
    assert (v["design:g_min"].value, v["design:g_min"].verdict) == (1.5, None)
    assert v["threshold:R*"].value == (0.7, 0.9) and v["threshold:R*"].tolerance is None
    assert v["initial:plant.y"].tolerance == 1e-3
    assert v["max:pd.e"].explanation == "why"
