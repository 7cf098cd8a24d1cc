"""What running a run in a child process costs, against running it in the calling process.

The commands run every run in a child process (:func:`fmi_pd.scenario.runs.run_points`, over
:func:`fmi_pd.children.run_in_children`) so that an FMU that crashes or hangs ends only its
own run. This measures the price of that against :func:`~fmi_pd.scenario.runs.run_scenario`
in the calling process, for the same scenario and the same FMU:

* ``short``: Application 4 with a = 5 (``scenarios/app4_a5.toml``) cut to 1 s (1000 steps),
  where the fixed costs of a child (the checks before it, a fork from the fork server, the
  rows file, reading it back) weigh the most;
* ``app4``: the same scenario as shipped, 20 s (20000 steps), a typical run.

Each repeat times both ways of both scenarios, one after the other, alternating which way goes
first; the figures are medians over the repeats: the overhead (child minus in-process) in
milliseconds, and the ratio (child / in-process, the median of the per-repeat ratios). The fork
server is started (and the FMU extracted) before timing; its one-time start, which every
command pays once, is printed apart (the first child's time less a later one's).

Run: ``python benchmarks/bench_isolation.py [--repeats R]``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import replace
from pathlib import Path

from fmi_pd.scenario.format import load_scenario
from fmi_pd.scenario.runs import run_points, run_scenario

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "app4_a5.toml"


def _seconds(run) -> float:
    start = time.perf_counter()
    run()
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    full = load_scenario(SCENARIO)
    scenarios = {"short": replace(full, stop_time=1.0), "app4": full}

    def in_process(scenario):
        return lambda: run_scenario(scenario)

    def in_child(scenario):
        return lambda: run_points(scenario, [{}])

    first_child = _seconds(in_child(scenarios["short"]))  # starts the fork server
    for scenario in scenarios.values():  # extract and load the FMU, warm the caches
        run_scenario(scenario)
        run_points(scenario, [{}])
    # the two ways compute the same rows
    for scenario in scenarios.values():
        (child,) = run_points(scenario, [{}])
        if (child.result != run_scenario(scenario).result).any():
            raise SystemExit(f"{scenario.name}: the child's rows differ from the in-process ones")

    times: dict[tuple[str, str], list[float]] = {(s, w): [] for s in scenarios
                                                 for w in ("in", "child")}
    for repeat in range(args.repeats):
        for name, scenario in scenarios.items():
            ways = [("in", in_process(scenario)), ("child", in_child(scenario))]
            for way, run in ways if repeat % 2 == 0 else ways[::-1]:
                times[(name, way)].append(_seconds(run))

    print(f"median of {args.repeats} interleaved repeats "
          f"(fork server start, once: {first_child * 1e3:.0f} ms for the first short run)")
    for name in scenarios:
        inside, child = times[(name, "in")], times[(name, "child")]
        print(f"  {name:5s} in-process {statistics.median(inside) * 1e3:8.1f} ms, "
              f"child {statistics.median(child) * 1e3:8.1f} ms")
    start = first_child - statistics.median(times[("short", "child")])
    print(f"isolation_forkserver_start_ms {start * 1e3:.0f}")
    for name in scenarios:
        inside, child = times[(name, "in")], times[(name, "child")]
        overhead = statistics.median(c - i for c, i in zip(child, inside))
        print(f"isolation_overhead_ms_{name} {overhead * 1e3:.1f}")
        print(f"isolation_ratio_{name} {statistics.median(c / i for c, i in zip(child, inside)):.3f}")


if __name__ == "__main__":
    main()
