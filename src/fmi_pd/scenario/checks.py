"""Holding a run against a scenario's checks: norms of result columns, settling times,
verdicts, and the worst case over the parameter box."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np

from fmi_pd.errors import InputError
from fmi_pd.scenario.format import Check, Scenario

if TYPE_CHECKING:  # pragma: no cover
    from fmi_pd.scenario.hypotheses import HypothesisResult
    from fmi_pd.scenario.runs import RunResult

__all__ = ["CheckOutcome", "CheckMonitor", "evaluate_checks", "failed_checks", "settling_time",
           "signal_norm", "worst_case", "with_hypotheses", "result_rows"]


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
    #: a Theorem 2 bound: '' if all its hypotheses held, else the first that broke; None for
    #: other checks (or no hypotheses known)
    theorem: str | None = None
    required: bool = False  # the hypotheses are required: a broken one fails the check

    @property
    def applies(self) -> bool | None:
        """Theorem 2 applied to the run (None: not a Theorem 2 bound)."""
        return None if self.theorem is None else not self.theorem

    def describe(self) -> str:
        """The verdict in one line: for a Theorem 2 bound, whether the theorem applied (the
        first broken hypothesis named); a run that ended early says so."""
        return self._verdict() + self._theorem() + \
            (f"; the run ended early: {self.early}" if self.early else "")

    def _theorem(self) -> str:
        if self.theorem is None or self.note:
            return ""
        if not self.theorem:
            return "; Theorem 2 applies (all hypotheses held)"
        if self.expect != "hold":
            return f"; Theorem 2 does not apply: {self.theorem}"
        bound_held = self.value <= self.bound
        if not bound_held:
            return f"; Theorem 2 did not apply: {self.theorem}"
        if self.required:
            return f"; not guaranteed: {self.theorem} (require_hypotheses)"
        return f"; but not guaranteed: {self.theorem}"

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
    return _column_names(list(result.dtype.names), scenario, signal)


def _column_names(names: list[str], scenario: Scenario, signal: Sequence[str]) -> list[str]:
    """The columns a check's `signal` names: a column, or a vector (``pd.e`` is ``pd.e1..``)."""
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
    time (an FMU that ended the simulation, or an error): each outcome carries it. This is
    :class:`CheckMonitor` on one point's whole result: a batch's points are judged by the
    very same reduction. Theorem 2's hypotheses are added by :func:`with_hypotheses`.
    """
    names = list(result.dtype.names)
    monitor = CheckMonitor(scenario, names, 1, bounds, unbounded, times=result["time"])
    monitor.consume(result_rows(result, monitor.columns), 0, np.array([len(result)]))
    return monitor.outcomes([failed], [len(result)], [early])[0]


def result_rows(result: np.ndarray, columns: Sequence[int]) -> np.ndarray:
    """Columns `columns` (indices) of a recorded result as a ``(rows, k)`` float array."""
    names = result.dtype.names
    if not len(result):
        return np.empty((0, len(columns)))
    return np.column_stack([np.asarray(result[names[c]], dtype=float) for c in columns])


class CheckMonitor:
    """The scenario's checks, reduced online over the rows of a run of ``N`` points.

    The rows come chunk by chunk (:meth:`consume`; a batch keeps no rows): for every check
    and point, the running maximum of the norm of the check's columns (and where it was
    first reached), the last value, and the last time the norm was not below a settling
    threshold, all within the check's window ``t >= after``. :meth:`outcomes` turns them into
    the verdicts :func:`evaluate_checks` gives for a whole result.

    Parameters
    ----------
    scenario : Scenario
    names : sequence of str
        The run's signal names (``time`` first).
    points : int
    bounds : mapping
        The design's bounds (``theorem2.e``, ...).
    unbounded : str
        Why the design gave no bound, for checks that need one.
    times : array, optional
        The time of every row (default: ``t0 + j h`` of the scenario's grid, ``t0 = 0``).

    Attributes
    ----------
    columns : list of int
        The columns (indices into `names`) the monitor needs: record only these.
    """

    def __init__(self, scenario: Scenario, names: Sequence[str], points: int,
                 bounds: Mapping[str, float], unbounded: str = "the design gave no bound",
                 times: np.ndarray | None = None) -> None:
        self.scenario, self.bounds, self.unbounded = scenario, dict(bounds), unbounded
        self.n = int(points)
        self._times = times
        self._h = scenario.step
        index = {name: i for i, name in enumerate(names)}
        wanted = [0]
        self.groups: list[list[int]] = []
        for check in scenario.checks:
            group = [index[c] for c in _column_names(list(names), scenario, check.signal)]
            self.groups.append([_position(wanted, c) for c in group])
        self.columns = wanted
        shape = (len(scenario.checks), self.n)
        self.peak = np.full(shape, -np.inf)       # max of the finite-or-inf norm in the window
        self.peak_time = np.full(shape, np.nan)
        self.last = np.full(shape, np.nan)        # last value in the window
        self.last_time = np.full(shape, np.nan)
        self.seen = np.zeros(shape, dtype=bool)   # any row in the window
        self.first_row = np.full(shape, -1)       # first row in the window
        self.above_row = np.full(shape, -1)       # last row in the window not below threshold
        self.tail = np.full(shape, np.nan)        # the value of the last row at all
        self.tail_time = np.full(self.n, np.nan)
        self.rows = np.zeros(self.n, dtype=np.int64)  # rows seen per point

    def time_of(self, row: np.ndarray) -> np.ndarray:
        """The times of global rows `row`."""
        if self._times is not None:
            return self._times[row]
        return 0.0 + row * self._h

    def consume(self, rows: np.ndarray, first: int, limits: np.ndarray) -> None:
        """Rows ``first ..`` of the run (``(r, k, N)``, or ``(r, k)`` for one point, in the
        order of :attr:`columns`); a point's rows from ``limits[point]`` on are not its own
        (it stopped) and are left out."""
        if rows.ndim == 2:
            rows = rows[:, :, None]
        r = rows.shape[0]
        if r == 0:
            return
        index = first + np.arange(r)
        valid = index[:, None] < np.asarray(limits)[None, :]            # (r, N)
        times = rows[:, 0, 0] if self._times is None else self._times[index]
        count = valid.sum(axis=0)
        has = count > 0
        last_valid = np.where(has, count - 1, 0)                         # rows are a prefix
        self.tail_time = np.where(has, times[last_valid], self.tail_time)
        self.rows += count
        with np.errstate(over="ignore", invalid="ignore"):
            for c, (check, group) in enumerate(zip(self.scenario.checks, self.groups)):
                norm = np.sqrt(sum(rows[:, j, :] ** 2 for j in group))   # (r, N)
                self.tail[c] = np.where(has, norm[last_valid, np.arange(self.n)], self.tail[c])
                window = (times >= check.after - 1e-12)[:, None] & valid
                inside = window.any(axis=0)
                if not inside.any():
                    continue
                first_in = np.argmax(window, axis=0)
                last_in = r - 1 - np.argmax(window[::-1], axis=0)
                self.first_row[c] = np.where(inside & (self.first_row[c] < 0),
                                             first + first_in, self.first_row[c])
                self.seen[c] |= inside
                cols = np.arange(self.n)
                self.last[c] = np.where(inside, norm[last_in, cols], self.last[c])
                self.last_time[c] = np.where(inside, times[last_in], self.last_time[c])
                finite = np.where(np.isfinite(norm), norm, np.inf)
                masked = np.where(window, finite, -np.inf)
                at = np.argmax(masked, axis=0)
                value = masked[at, cols]
                better = inside & (value > self.peak[c])
                self.peak[c] = np.where(better, value, self.peak[c])
                self.peak_time[c] = np.where(better, times[at], self.peak_time[c])
                if check.kind == "settles":
                    above = window & ~(norm < check.threshold)
                    any_above = above.any(axis=0)
                    last_above = r - 1 - np.argmax(above[::-1], axis=0)
                    self.above_row[c] = np.where(any_above, first + last_above,
                                                 self.above_row[c])

    def outcomes(self, failed: Sequence[bool], rows: Sequence[int],
                 early: Sequence[str] | None = None) -> list[tuple[CheckOutcome, ...]]:
        """Every point's verdicts: `failed` says which points' runs failed, `rows` how many
        rows each recorded, `early` why a run ended before its stop time ('' if it did not)."""
        result = []
        for i in range(self.n):
            outcomes = []
            for c, check in enumerate(self.scenario.checks):
                outcome = self._outcome(c, check, i, bool(failed[i]), int(rows[i]))
                if early is not None and early[i]:
                    outcome = replace(outcome, early=early[i])
                outcomes.append(outcome)
            result.append(tuple(outcomes))
        return result

    def _outcome(self, c: int, check: Check, i: int, failed: bool, rows: int) -> CheckOutcome:
        if isinstance(check.bound, str) and check.bound not in self.bounds:
            return CheckOutcome(check.name, check.kind, math.nan, math.nan, check.expect, False,
                                math.nan, check.threshold,
                                note=f"no {check.bound} bound: {self.unbounded}")
        bound = self.bounds[check.bound] if isinstance(check.bound, str) else float(check.bound)
        if self.seen[c, i]:
            peak, peak_time = self.peak[c, i], self.peak_time[c, i]
            last, last_time = self.last[c, i], self.last_time[c, i]
            first_row, above = self.first_row[c, i], self.above_row[c, i]
        else:  # no row in the window: the last row stands for it
            tail = self.tail[c, i]
            peak = tail if np.isfinite(tail) else np.inf
            peak_time = last_time = self.tail_time[i]
            last = tail
            first_row = rows - 1
            settled = check.threshold is not None and tail < check.threshold
            above = -1 if settled else rows - 1
        if check.kind == "final":
            value, at = float(last), float(last_time)
        elif check.kind == "settles":
            if above < 0:
                value = float(self.time_of(np.array([first_row]))[0])
            elif above + 1 < rows:
                value = float(self.time_of(np.array([above + 1]))[0])
            else:
                value = math.inf
            at = value
        else:
            value, at = float(peak), float(peak_time)
        if check.kind == "diverges":
            holds = failed or value > bound
        else:
            holds = not failed and value <= bound
        passed = holds if check.expect == "hold" else not holds
        return CheckOutcome(check.name, check.kind, value, bound, check.expect, passed, at,
                            check.threshold)


def with_hypotheses(scenario: Scenario, outcomes: Sequence[CheckOutcome],
                    result: HypothesisResult | None) -> tuple[CheckOutcome, ...]:
    """`outcomes` with Theorem 2's hypotheses on every check of a ``theorem2.*`` bound: the
    first broken one (or '' if all held) in :attr:`CheckOutcome.theorem`; a check that
    requires them fails when one broke."""
    if result is None:
        return tuple(outcomes)
    out = []
    for check, outcome in zip(scenario.checks, outcomes):
        if not check.of_theorem2 or outcome.note:
            out.append(outcome)
            continue
        broken = result.first_broken(check.kind)
        passed = outcome.passed
        if broken and check.require_hypotheses and check.expect == "hold":
            passed = False
        out.append(replace(outcome, theorem=broken, required=check.require_hypotheses,
                           passed=passed))
    return tuple(out)


def _position(wanted: list[int], column: int) -> int:
    """The index of `column` in `wanted`, appending it if new."""
    if column not in wanted:
        wanted.append(column)
    return wanted.index(column)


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
