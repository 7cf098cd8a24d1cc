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
