"""What ``fmi-pd info`` shows (``fmi_pd.fmi.info``): interfaces including Scheduled Execution,
variability, array dimensions (fixed or a structural parameter's), aliases, event indicators
and the default experiment."""

from __future__ import annotations

import re

from fmi_pd.cli import main
from fmi_pd.fmi import describe_fmu
from helpers.feature_fmus import (
    alias_of_beyond,
    edited,
    event_indicator,
    scheduled_only,
    structural_dimensions,
)


def _line(text: str, name: str) -> str:
    (line,) = [row for row in text.splitlines() if re.match(rf"\s+{re.escape(name)}\s", row)]
    return line


def test_info_shows_types_variability_dimensions_and_the_experiment(cart_fmus):
    fmi3 = describe_fmu(cart_fmus["3.0"])
    assert re.search(r"x\s+output\s+continuous\s+Float64\[2\] = 0.0 0.0", _line(fmi3, "x"))
    assert re.search(r"gear\s+input\s+discrete\s+Float64", _line(fmi3, "gear"))
    assert re.search(r"gear_number\s+output\s+discrete\s+Int32", _line(fmi3, "gear_number"))
    assert re.search(r"reversing\s+output\s+discrete\s+Boolean", _line(fmi3, "reversing"))
    assert "experiment  start 0.0, stop 1.0, step 0.001" in fmi3
    assert "states      x[1], x[2] (2)" in fmi3 and "no event indicators" in fmi3
    fmi2 = describe_fmu(cart_fmus["2.0"])
    assert re.search(r"x\[2\]\s+output\s+continuous\s+Real", _line(fmi2, "x[2]"))
    assert re.search(r"gear_number\s+output\s+discrete\s+Integer", _line(fmi2, "gear_number"))
    assert "runs as     ME, CS" in fmi2


def test_info_shows_structural_dimensions_aliases_and_event_indicators(cart_fmus, tmp_path):
    structural = describe_fmu(edited(cart_fmus["3.0"], tmp_path / "a.fmu", structural_dimensions))
    assert "Float64[n=2]" in _line(structural, "x") and "states      x[1], x[2] (2)" in structural
    assert re.search(r"n\s+structuralParameter", _line(structural, "n"))
    for version in ("2.0", "3.0"):
        aliased = describe_fmu(edited(cart_fmus[version], tmp_path / f"b{version}.fmu",
                                      alias_of_beyond(version)))
        assert "(alias of beyond)" in _line(aliased, "overshoot")
        events = describe_fmu(edited(cart_fmus[version], tmp_path / f"c{version}.fmu",
                                     event_indicator(version)))
        assert "1 event indicators (state events: the fixed-step master does not locate " \
               "them, Model Exchange is refused)" in events


def test_info_describes_an_fmu_that_offers_only_scheduled_execution(cart_fmus, tmp_path, capsys):
    fmu = edited(cart_fmus["3.0"], tmp_path / "Clocked.fmu", scheduled_only)
    assert main(["info", str(fmu)]) == 0
    out = capsys.readouterr().out
    assert "SE          Cart (Scheduled Execution)" in out and "not run by fmi-pd" in out
    assert "runs as     none: fmi-pd runs Model Exchange and Co-Simulation only" in out
    assert "ME " not in out and "CS " not in out
    assert main(["map", str(fmu)]) == 0
    out = capsys.readouterr().out
    assert "cannot be the plant" in out and "it cannot be a block either" in out
