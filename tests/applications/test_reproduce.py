"""fmi-pd reproduce: REPORT.md puts the paper's printed values beside ours, with the verdicts
of the scenarios' [paper] tables, and holds the stated agreements."""

from __future__ import annotations

from pathlib import Path

from fmi_pd.scenario.format import PaperValue
from fmi_pd.scenario.reproduce import _judge, paper_comparisons, reproduce, shipped_scenarios

SCENARIOS = {p.stem: p for p in shipped_scenarios()}


def _rows(text: str, name: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith(f"| {name} |")]


def test_report_of_two_scenarios(tmp_path):
    report, outcomes = reproduce(tmp_path, [SCENARIOS["app2_kinematic_inversion"], SCENARIOS["exA1_k05"]])
    text = report.read_text()
    assert [o.scenario.name for o in outcomes] == ["app2_kinematic_inversion", "exA1_k05"]
    assert all(o.run.passed for o in outcomes)
    # every check appears, its '|' escaped so the table keeps its columns
    for outcome in outcomes:
        for check in outcome.run.checks:
            assert check.name.replace("|", "\\|") in text
    rows = _rows(text, "exA1_k05")
    paper_rows = [r for r in rows if "`threshold:K*`" in r]
    assert len(paper_rows) == 1 and paper_rows[0].replace("\\|", "").count("|") == 6
    assert "| 1.0 | 1 | agrees within 1e-09" in paper_rows[0]  # paper, ours, the verdict
    assert all(r.replace("\\|", "").count("|") == 4 for r in rows if r not in paper_rows)
    # the design section holds the stability thresholds of [stability]
    assert "threshold        K* = 1 (paper: 1)" in text
    figures = [Path(tmp_path, line.split("(")[1].rstrip(")")) for line in text.splitlines()
               if line.startswith("![")]
    assert figures and all(f.is_file() for f in figures)


def test_paper_values_sit_beside_computed_ones(tmp_path):
    report, outcomes = reproduce(tmp_path, [SCENARIOS["app4_a5"]])
    rows = [line for line in report.read_text().splitlines() if line.startswith("| app4_a5 | `ratio")]
    # the ratio needs app4_a10's run, which this reproduction does not have: n/a, not a guess,
    # and a stated agreement that cannot be held is a disagreement
    assert len(rows) == 2 and all("| n/a | DISAGREES: not computed" in row for row in rows)
    assert "4.08" in rows[0] and "16.69" in rows[1]
    assert [c.holds for c in paper_comparisons(outcomes)] == [False, False]


def test_a_stated_agreement_is_held_against_its_tolerance_or_band():
    agrees = PaperValue(4.0, "agrees", tolerance=0.05, explanation="why")
    assert _judge(agrees, 4.1) == (True, "agrees within 0.05 (relative; off by 0.025): why")
    holds, verdict = _judge(agrees, 4.5)
    assert not holds and verdict.startswith("DISAGREES: off by 0.125, more than the stated")
    band = PaperValue((0.72, 0.87), "agrees")
    assert _judge(band, 0.84)[0] and not _judge(band, 0.9)[0]
    assert _judge(PaperValue(1.0, "misprint", explanation="x"), 99.0) == (True, "paper misprint: x")
    assert _judge(PaperValue(1.0, "unprinted", explanation="y"), None)[0]
    assert _judge(PaperValue(1.0), 2.0) == (True, "(no verdict stated)")


def test_a_disagreement_fails_the_reproduction(tmp_path, capsys, monkeypatch):
    """A [paper] entry stating an agreement that the computed value does not meet: REPORT.md
    says DISAGREES and `fmi-pd reproduce` exits 1."""
    from fmi_pd.cli import main
    import fmi_pd.scenario.reproduce as module

    text = SCENARIOS["exA1_k05"].read_text().replace(
        'value = 1.0, tolerance = 1e-9', 'value = 1.2, tolerance = 1e-3')
    wrong = tmp_path / "exA1_wrong.toml"
    wrong.write_text(text)
    monkeypatch.setattr(module, "shipped_scenarios", lambda: [wrong])
    assert main(["reproduce", "--out", str(tmp_path / "out")]) == 1
    out = capsys.readouterr().out
    assert "stated agreements with the paper that do not hold: exA1_wrong threshold:K*" in out
    row = _rows((tmp_path / "out" / "REPORT.md").read_text(), "exA1_wrong")[0]
    assert "| 1.2 | 1 | DISAGREES: off by 0.167" in row


def test_scenarios_run_side_by_side_give_the_report_of_one_at_a_time(tmp_path):
    """Two workers (the default on 2 cores) and one: the same outcomes, in the same order."""
    names = ["exA1_k05", "exA2", "app2_kinematic_inversion"]
    reports = {}
    for workers in (1, 2):
        report, outcomes = reproduce(tmp_path / str(workers), [SCENARIOS[n] for n in names],
                                     workers=workers)
        assert [o.scenario.name for o in outcomes] == names
        reports[workers] = [(c.name, c.describe()) for o in outcomes for c in o.run.checks]
    assert reports[1] == reports[2] and reports[1]
