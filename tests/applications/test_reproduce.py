"""fmi-pd reproduce: REPORT.md puts the paper's printed values beside the computed ones."""

from __future__ import annotations

from pathlib import Path

from fmi_pd.scenario.reproduce import reproduce, shipped_scenarios

SCENARIOS = {p.stem: p for p in shipped_scenarios()}


def test_report_of_two_scenarios(tmp_path):
    report, outcomes = reproduce(tmp_path, [SCENARIOS["app2_kinematic_inversion"], SCENARIOS["exA1_k05"]])
    text = report.read_text()
    assert [o.scenario.name for o in outcomes] == ["app2_kinematic_inversion", "exA1_k05"]
    assert all(o.run.passed for o in outcomes)
    # every check appears, its '|' escaped so the table keeps its columns
    for outcome in outcomes:
        for check in outcome.run.checks:
            assert check.name.replace("|", "\\|") in text
    for line in text.splitlines():
        if line.startswith("| exA1_k05 |"):
            assert line.replace("\\|", "").count("|") == 4
    figures = [Path(tmp_path, line.split("(")[1].rstrip(")")) for line in text.splitlines()
               if line.startswith("![")]
    assert figures and all(f.is_file() for f in figures)


def test_paper_values_sit_beside_computed_ones(tmp_path):
    report, _ = reproduce(tmp_path, [SCENARIOS["app4_a5"]])
    rows = [line for line in report.read_text().splitlines() if line.startswith("| app4_a5 | `ratio")]
    # the ratio needs app4_a10's run, which this reproduction does not have: n/a, not a guess
    assert len(rows) == 2 and all("| n/a |" in row for row in rows)
    assert "4.08" in rows[0] and "16.69" in rows[1]
