"""Checks over many points: batched runs give the verdicts of single runs, whatever the batch
size or the number of workers; the sampled points are reproducible."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fmi_pd.scenario.checks import CheckMonitor
from fmi_pd.scenario.format import load_scenario
from fmi_pd.scenario.runs import box_points, check_points, run_batch, run_scenario
from helpers.paths import SCENARIOS


@pytest.fixture(scope="module")
def robot():
    """Application 3 (A1), shortened to 0.5 s (its checks, its design's stated bounds)."""
    scenario = load_scenario(SCENARIOS / "app3_a1.toml")
    return dataclasses.replace(scenario, stop_time=0.5)


BOUNDS = {"theorem2.e": 0.004204, "theorem2.de": 0.1487}


def test_batched_verdicts_equal_single_runs(robot):
    points = box_points(robot, samples=3, seed=1)
    batched = run_batch(robot, points, BOUNDS)
    for point, run in zip(points, batched):
        alone = run_scenario(robot, point, BOUNDS)
        assert run.parameters == alone.parameters and run.error is None
        for a, b in zip(run.checks, alone.checks):
            assert a.passed == b.passed and a.time == b.time
            assert a.value == pytest.approx(b.value, rel=1e-12, abs=0.0)


def test_verdicts_do_not_depend_on_the_batch_size(robot):
    points = box_points(robot, samples=4, seed=3, sampler="lhs")
    runs = {size: check_points(robot, points, BOUNDS, batch_size=size, workers=2)
            for size in (1, 3, 8)}
    values = {size: [[c.value for c in r.checks] for r in rs] for size, rs in runs.items()}
    assert values[1] == values[3] == values[8]  # bit for bit


@pytest.mark.parametrize("sampler", ["uniform", "lhs", "sobol"])
def test_samplers_are_reproducible_and_inside_the_box(robot, sampler):
    a = box_points(robot, samples=8, seed=7, sampler=sampler)
    b = box_points(robot, samples=8, seed=7, sampler=sampler)
    c = box_points(robot, samples=8, seed=8, sampler=sampler)
    assert a == b and a != c and len(a) == 4 + 8
    for point in a:
        for name, (low, high) in robot.plant.uncertain.items():
            assert low <= point[name] <= high


def _whole_array(check, time, norm, failed, bound):
    """The verdict of one check on one point's whole arrays, computed directly: the window
    t >= after (or the last row), the first maximum (NaN counts as infinite), the last value,
    the settling time."""
    window = time >= check.after - 1e-12
    values = norm[window] if window.any() else norm[-1:]
    times = time[window] if window.any() else time[-1:]
    if check.kind == "final":
        value, at = values[-1], times[-1]
    elif check.kind == "settles":
        above = np.flatnonzero(~(values < check.threshold))
        value = times[0] if not len(above) else (
            times[above[-1] + 1] if above[-1] + 1 < len(times) else np.inf)
        at = value
    else:
        finite = np.where(np.isfinite(values), values, np.inf)
        i = int(np.argmax(finite))
        value, at = finite[i], times[i]
    holds = (failed or value > bound) if check.kind == "diverges" else \
        (not failed and value <= bound)
    return float(value), float(at), holds if check.expect == "hold" else not holds


def test_the_monitor_reduces_as_a_whole_array_does(robot):
    """Chunks of rows of several points, one of which stopped early and one with a NaN: the
    monitor's verdicts equal a direct computation on each point's own whole arrays."""
    rng = np.random.default_rng(0)
    names = ["time", "pd.e1", "pd.e2", "pd.e3", "pd.de1", "pd.de2", "pd.de3"]
    rows = 501
    time = np.arange(rows) * robot.step
    data = rng.normal(0.0, 1e-3, (rows, len(names), 3))
    data[:, 0, :] = time[:, None]
    data[200, 1, 2] = np.nan
    limits = np.array([rows, 123, rows])  # point 1 stopped after 123 rows
    settle = dataclasses.replace(robot.checks[0], kind="settles", bound=0.05, threshold=2e-3)
    final = dataclasses.replace(robot.checks[1], kind="final", after=0.3)
    late = dataclasses.replace(robot.checks[2], after=0.09)  # no row of point 1 in its window
    scenario = dataclasses.replace(robot, checks=(settle, final, late))
    monitor = CheckMonitor(scenario, names, 3, BOUNDS)
    block = data[:, monitor.columns, :]
    for first in range(0, rows, 64):
        monitor.consume(block[first:first + 64], first, limits)
    outcomes = monitor.outcomes([False, True, False], list(limits))
    for i in range(3):
        own = data[:limits[i], :, i]
        for c, check in enumerate(scenario.checks):
            columns = [names.index(n) for n in names if n.startswith(check.signal[0])
                       and n[len(check.signal[0]):].isdigit()]
            norm = np.sqrt(sum(own[:, j] ** 2 for j in columns))
            bound = BOUNDS[check.bound] if isinstance(check.bound, str) else check.bound
            value, at, passed = _whole_array(check, own[:, 0], norm, i == 1, bound)
            got = outcomes[i][c]
            np.testing.assert_equal((got.value, got.time, got.passed), (value, at, passed))


def test_a_point_whose_batches_raised_runs_on_its_own_and_says_why(tmp_path):
    """A batch that raises (here every one, from a stand-in executor) is split until its
    points run on their own: each still gets the verdicts of its single run, and a note that
    says why it ran alone, which ``fmi-pd check`` prints."""
    from fmi_pd.children import Exit

    class Raising:
        batches: list[int] = []

        def run(self, scenario, batches, terms, timeout, done):
            for k, batch in enumerate(batches):
                self.batches.append(len(batch))
                done(k, Exit("raised", "starts: 'plant' needs one set of start values per "
                                       "point"))

    from helpers.scenario_files import agv_scenario

    short = dataclasses.replace(load_scenario(agv_scenario(tmp_path)), stop_time=0.5)
    points = box_points(short, samples=0)[:2]
    executor = Raising()
    runs = check_points(short, points, batch_size=2, executor=executor)
    assert executor.batches == [2, 1, 1]  # split down to single points
    for point, run in zip(points, runs):
        alone = run_scenario(short, point)
        assert [c.value for c in run.checks] == [c.value for c in alone.checks] != []
        assert run.notes[-1] == ("ran on its own: its lockstep batch raised: starts: 'plant' "
                                 "needs one set of start values per point")
    good = check_points(short, points, batch_size=2, workers=1)
    assert all(not any("ran on its own" in n for n in r.notes) for r in good)
