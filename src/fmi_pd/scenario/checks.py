"""Holding a run against a scenario's checks: norms of result columns, settling times,
verdicts, and the worst case over the parameter box."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np

from fmi_pd.errors import InputError
from fmi_pd.scenario.format import Check, Scenario

if TYPE_CHECKING:  # pragma: no cover
    from fmi_pd.scenario.runs import RunResult

__all__ = ["CheckOutcome", "evaluate_checks", "failed_checks", "settling_time", "signal_norm",
           "worst_case"]


@dataclass(frozen=True)
class CheckOutcome:
    """A check held against one run."""

    name: str
    kind: str
    value: float
    bound: float
    expect: str
    passed: bool
    time: float  # where the value occurred
    threshold: float | None = None  # settles: the level
    note: str = ""  # why there is no value (a bound the design could not give)
    early: str = ""  # why the run ended before its stop time (the values are of what it ran)

    def describe(self) -> str:
        """The verdict in one line; a run that ended early says so on it."""
        return self._verdict() + (f"; the run ended early: {self.early}" if self.early else "")

    def _verdict(self) -> str:
        verdict = "PASS" if self.passed else "FAIL"
        if self.note:
            return f"{verdict} {self.name}: {self.note}"
        expected = "" if self.expect == "hold" else " (expected to be violated)"
        if self.kind == "settles":
            when = f"from t = {self.value:.4g}" if math.isfinite(self.value) else \
                "not within the run"
            return (f"{verdict} {self.name}: below {self.threshold:.4g} for good {when}; "
                    f"needs from t <= {self.bound:.4g}{expected}")
        relation = {"max": "max", "final": "final", "diverges": "max"}[self.kind]
        want = "exceeds" if self.kind == "diverges" else "<="
        return (f"{verdict} {self.name}: {relation} = {self.value:.4g} at t = {self.time:.4g}; "
                f"needs {want} {self.bound:.4g}{expected}")



# ------------------------------------------------------------------ checking --

def _columns(result: np.ndarray, scenario: Scenario, signal: Sequence[str]) -> list[str]:
    names = result.dtype.names
    columns = []
    for s in signal:
        if s in names:
            columns.append(s)
            continue
        vector = sorted((n for n in names if re.fullmatch(re.escape(s) + r"\d+", n)),
                        key=lambda n: int(n[len(s):])) or \
            [n for n in names if re.fullmatch(re.escape(s) + r"\[[0-9,]+\]", n)]  # x[1], ...
        if not vector:
            raise InputError(f"{scenario.path} [[check]]: no result column {s!r}")
        columns.extend(vector)
    return columns


def signal_norm(result: np.ndarray, scenario: Scenario, signal: Sequence[str]) -> np.ndarray:
    """The Euclidean norm over time of some result columns (``pd.e`` means ``pd.e1..``)."""
    columns = _columns(result, scenario, signal)
    with np.errstate(over="ignore", invalid="ignore"):  # a diverging run is a valid result
        return np.sqrt(sum(np.asarray(result[c], dtype=float) ** 2 for c in columns))


def settling_time(time: np.ndarray, values: np.ndarray, threshold: float) -> float:
    """The first grid time from which `values` stays below `threshold` to the end of the
    run (``inf`` if the last value is not below it; NaN counts as not below).

    >>> settling_time(np.array([0.0, 1.0, 2.0, 3.0]), np.array([5.0, 0.5, 2.0, 0.1]), 1.0)
    3.0
    """
    above = np.nonzero(~(values < threshold))[0]
    if len(above) == 0:
        return float(time[0])
    last = int(above[-1])
    return float(time[last + 1]) if last + 1 < len(time) else math.inf


def evaluate_checks(scenario: Scenario, result: np.ndarray, failed: bool,
                    bounds: Mapping[str, float],
                    unbounded: str = "the design gave no bound",
                    early: str = "") -> tuple[CheckOutcome, ...]:
    """Hold `result` against the scenario's checks (``failed``: the run stopped early).

    A check whose bound is a design quantity missing from `bounds` fails, saying
    `unbounded` (why the design gave none). `early` says why a run ended before its stop
    time (an FMU that ended the simulation, or an error): each outcome carries it.
    """
    outcomes = []
    time = result["time"]
    for check in scenario.checks:
        if isinstance(check.bound, str) and check.bound not in bounds:
            outcomes.append(CheckOutcome(check.name, check.kind, math.nan, math.nan,
                                         check.expect, False, math.nan, check.threshold,
                                         note=f"no {check.bound} bound: {unbounded}",
                                         early=early))
            continue
        norm = signal_norm(result, scenario, check.signal)
        window = time >= check.after - 1e-12
        values = norm[window] if window.any() else norm[-1:]
        times = time[window] if window.any() else time[-1:]
        bound = bounds[check.bound] if isinstance(check.bound, str) else float(check.bound)
        if check.kind == "final":
            value, at = float(values[-1]), float(times[-1])
        elif check.kind == "settles":
            value = settling_time(times, values, check.threshold)
            at = value
        else:
            finite = np.where(np.isfinite(values), values, np.inf)
            i = int(np.argmax(finite)) if len(finite) else 0
            value, at = (float(finite[i]), float(times[i])) if len(finite) else (math.inf, 0.0)
        if check.kind == "diverges":
            holds = failed or value > bound
        else:
            holds = not failed and value <= bound
        passed = holds if check.expect == "hold" else not holds
        outcomes.append(CheckOutcome(check.name, check.kind, value, bound, check.expect,
                                     passed, at, check.threshold, early=early))
    return tuple(outcomes)




def failed_checks(scenario: Scenario, why: str) -> tuple[CheckOutcome, ...]:
    """Every check of the scenario failed for the reason `why` (a run with no rows)."""
    return tuple(CheckOutcome(c.name, c.kind, math.nan, math.nan, c.expect, False, math.nan,
                              c.threshold, note=why) for c in scenario.checks)


def worst_case(index: int, check: Check, runs: Sequence[RunResult]) -> tuple[CheckOutcome, RunResult]:
    """The outcome of check number `index` that decides the verdict over `runs` (points of the
    box), with its run: the first failing one, else the worst (the largest value; the smallest
    for a ``diverges`` check)."""
    outcomes = [(r.checks[index], r) for r in runs]
    failing = [o for o in outcomes if not o[0].passed]
    if failing:
        return failing[0]
    if check.kind == "diverges":
        return min(outcomes, key=lambda o: o[0].value)
    return max(outcomes, key=lambda o: o[0].value)
