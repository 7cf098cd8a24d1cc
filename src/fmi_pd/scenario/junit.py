"""JUnit XML for CI: one test case per scenario check, failing with the worst case."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

from lxml import etree

from fmi_pd.scenario.runs import RunResult

__all__ = ["write_junit"]


def write_junit(scenario: str, runs: Sequence[RunResult], path: str | Path) -> Path:
    """Write `runs` (one scenario at several parameter points) as a JUnit test suite."""
    suite = etree.Element("testsuite", name=f"fmi-pd {scenario}")
    names = [c.name for c in runs[0].checks] if runs else []
    failures = 0
    for index, name in enumerate(names):
        case = etree.SubElement(suite, "testcase", classname=f"fmi-pd.{scenario}", name=name)
        failed = [r for r in runs if not r.checks[index].passed]
        if failed:
            failures += 1
            lines = [f"{r.checks[index].describe()} with {r.parameters}" for r in failed]
            failure = etree.SubElement(case, "failure", message=lines[0])
            failure.text = "\n".join(lines)
    errors = [r for r in runs if r.error]
    for run in errors:
        etree.SubElement(suite, "system-err").text = f"{run.parameters}: {run.error}"
    suite.set("tests", str(len(names)))
    suite.set("failures", str(failures))
    path = Path(path)
    path.write_bytes(etree.tostring(suite, pretty_print=True, xml_declaration=True, encoding="UTF-8"))
    return path
