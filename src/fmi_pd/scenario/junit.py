"""JUnit XML for CI: one test case per point of the box and check.

A point whose run failed (an FMU that crashed, hung or returned an error) stands as an
``<error>`` beside the other points' verdicts; a check that does not hold is a ``<failure>``.
A check of Theorem 2's bounds carries a ``theorem2`` property: ``applies``, or the first of
the theorem's hypotheses that broke (a PASS that is not guaranteed also says so in its
``system-out``); the suite's ``theorem2_applied`` property counts the points where it applied.
An interrupted check is written all the same, marked ``incomplete`` in the suite's properties.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

from lxml import etree

from fmi_pd.files import atomic_write
from fmi_pd.scenario.runs import RunResult

__all__ = ["write_junit"]


def _point(parameters: Mapping[str, float]) -> str:
    return ", ".join(f"{k} = {v:.6g}" for k, v in parameters.items()) or "nominal"


def write_junit(scenario: str, runs: Sequence[RunResult], path: str | Path,
                incomplete: str | None = None) -> Path:
    """Write `runs` (one scenario at several parameter points) as a JUnit test suite.

    Parameters
    ----------
    scenario : str
    runs : sequence of RunResult
    path : path
    incomplete : str, optional
        Why the results are incomplete (an interruption), written as a suite property.
    """
    suite = etree.Element("testsuite", name=f"fmi-pd {scenario}")
    properties = etree.SubElement(suite, "properties")
    if incomplete:
        etree.SubElement(properties, "property", name="incomplete", value=incomplete)
    judged = [[c.applies for c in run.checks if c.applies is not None] for run in runs]
    if any(judged):
        applied = sum(1 for j in judged if j and all(j))
        etree.SubElement(properties, "property", name="theorem2_applied",
                         value=f"{applied} of {len(runs)} points")
    if not len(properties):
        suite.remove(properties)
    tests = failures = errors = 0
    for run in runs:
        point = _point(run.parameters)
        for check in run.checks:
            tests += 1
            case = etree.SubElement(suite, "testcase", classname=f"fmi-pd.{scenario}",
                                    name=f"{check.name} [{point}]")
            if check.applies is not None:
                etree.SubElement(etree.SubElement(case, "properties"), "property",
                                        name="theorem2",
                                        value="applies" if check.applies else check.theorem)
            if check.passed:
                if check.applies is False:
                    etree.SubElement(case, "system-out").text = check.describe()
                continue
            if run.error:
                errors += 1
                element = etree.SubElement(case, "error", message=run.error.splitlines()[0])
                element.text = f"{run.error}\n{check.describe()}"
            else:
                failures += 1
                element = etree.SubElement(case, "failure", message=check.describe())
                element.text = f"{check.describe()} at {point}"
    suite.set("tests", str(tests))
    suite.set("failures", str(failures))
    suite.set("errors", str(errors))
    path = Path(path)
    with atomic_write(path, "wb") as stream:
        stream.write(etree.tostring(suite, pretty_print=True, xml_declaration=True,
                                    encoding="UTF-8"))
    return path
