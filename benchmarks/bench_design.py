"""Design time of every shipped scenario: batched probing against the pointwise probing before
it, the probe cache, and ``fmi-pd reproduce``.

Figures, each on its own line starting with its name (medians of interleaved repeats, all
measured in this run; in-process design times, the plant FMU already built):

* ``design_<scenario>_seconds``: ``design_scenario`` with batched probing and no probe cache
  (everything probed). Target: at most 2 s.
* ``design_<scenario>_pointwise_seconds`` and ``design_<scenario>_speedup``: the same design
  probed point by point (``probing="pointwise"``, the probing before batching), and its ratio
  to the batched one.
* ``design_<scenario>_fmu_share``: the part of that design spent inside the probing loop's C
  calls (:func:`fmi_pd.fmi.probe.loop_seconds`: the FMU's own calls); the rest is the Python
  and numpy around them.
* ``machine_loop_seconds``: a fixed pure-Python loop (10^7 additions), first and last:
  this machine's speed, by which figures of runs on different days compare (the machines
  behind "2 cores" have differed by a factor of 3).
* ``design_<scenario>_cached_seconds``: the design again with the probe cache holding its
  probes (a second ``fmi-pd design`` of an unchanged scenario).
* ``design_<scenario>_same``: 1 when the two probings give the same headline numbers (g_min,
  margin, rho1, rho2, bounds, settling times) to a relative 1e-7, else 0.
* with ``--reproduce``: ``reproduce_seconds``, the wall time of ``fmi-pd reproduce
  --no-cache`` (every design probed, as with an empty probe cache; FMUs already built; one
  scenario per core at a time). Target: at most 60 s on 2 cores.
  ``reproduce_one_worker_seconds``: the same one scenario at a time (``--workers 1``), and
  ``reproduce_speedup`` the ratio of the two. ``reproduce_cached_seconds``: the default
  again, the probe cache holding every design's probes.

Both probings run as ``fmi-pd`` runs them, with one BLAS thread per process (set here as
``fmi_pd.cli`` sets it, before numpy loads).

Run: ``python benchmarks/bench_design.py [--repeats R] [--scenarios a,b] [--skip-pointwise]
[--reproduce]``.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

for _name in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # as fmi_pd.cli.main, before numpy
    os.environ.setdefault(_name, "1")

from fmi_pd.fmi.probe import loop_seconds  # noqa: E402
from fmi_pd.scenario import probe_cache  # noqa: E402
from fmi_pd.scenario.design_step import design_scenario  # noqa: E402
from fmi_pd.scenario.factories import plant_fmu_path  # noqa: E402
from fmi_pd.scenario.format import load_scenario  # noqa: E402
from fmi_pd.scenario.reproduce import shipped_scenarios  # noqa: E402

HEADLINE = ("g_min", "margin", "rho1", "rho2", "a_breve", "e_bound", "de_bound", "t5", "t50")


def probed_scenarios() -> list[Path]:
    """The shipped scenarios whose design probes the plant FMU (a ``[design]`` table)."""
    return [p for p in shipped_scenarios() if load_scenario(p).design is not None]


def machine_loop_seconds() -> float:
    """The median of 3 runs of a fixed pure-Python loop: the speed of this machine."""
    def loop() -> int:
        total = 0
        for i in range(10_000_000):
            total += i
        return total

    return statistics.median(timed(loop)[0] for _ in range(3))


def timed(function):
    start = time.perf_counter()
    result = function()
    return time.perf_counter() - start, result


def same(a, b, rtol: float = 1e-7) -> bool:
    for key in HEADLINE:
        x, y = getattr(a, key), getattr(b, key)
        if x is None or y is None:
            if x is not y:
                return False
        elif not (x == y or math.isclose(x, y, rel_tol=rtol, abs_tol=1e-12)):
            return False
    return True


def bench_scenario(path: Path, repeats: int, pointwise: bool, cache: Path) -> None:
    name = path.stem
    scenario = load_scenario(path)
    plant_fmu_path(scenario)  # built before timing
    design_scenario(scenario, cache=False)  # compiles the probing loop once, warms imports
    new, old, cached, share = [], [], [], []
    reports = {}
    for _ in range(repeats):  # interleaved
        in_fmu = loop_seconds()
        seconds, reports["batched"] = timed(lambda: design_scenario(scenario, cache=False))
        new.append(seconds)
        share.append((loop_seconds() - in_fmu) / seconds)
        if pointwise:
            seconds, reports["pointwise"] = timed(
                lambda: design_scenario(scenario, probing="pointwise"))
            old.append(seconds)
        seconds, _ = timed(lambda: design_scenario(scenario))  # the cache holds the probes
        cached.append(seconds)
    print(f"design_{name}_seconds {statistics.median(new):.3f}")
    print(f"design_{name}_fmu_share {statistics.median(share):.2f}")
    if pointwise:
        print(f"design_{name}_pointwise_seconds {statistics.median(old):.3f}")
        print(f"design_{name}_speedup {statistics.median(old) / statistics.median(new):.2f}")
        print(f"design_{name}_same {int(same(reports['batched'], reports['pointwise']))}")
    print(f"design_{name}_cached_seconds {statistics.median(cached):.3f}", flush=True)


def bench_reproduce() -> None:
    """``fmi-pd reproduce --no-cache`` (every design probed), then again with the probe cache
    it filled."""
    seconds = {}
    for name, options in (("reproduce_seconds", ["--no-cache"]),
                          ("reproduce_one_worker_seconds", ["--no-cache", "--workers", "1"]),
                          ("reproduce_cached_seconds", [])):
        with tempfile.TemporaryDirectory() as out:
            start = time.perf_counter()
            done = subprocess.run([sys.executable, "-m", "fmi_pd.cli", "reproduce", *options,
                                   "--out", out], capture_output=True, text=True)
            seconds[name] = time.perf_counter() - start
        if done.returncode not in (0, 1):  # 1: a check failed, still a full run
            print(done.stderr, file=sys.stderr)
        print(f"{name} {seconds[name]:.1f}", flush=True)
        if name == "reproduce_one_worker_seconds":
            print(f"reproduce_speedup "
                  f"{seconds[name] / seconds['reproduce_seconds']:.2f}", flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="repeats per figure (median)")
    parser.add_argument("--scenarios", default="", help="comma-separated names (default: all "
                        "shipped scenarios with a [design])")
    parser.add_argument("--skip-pointwise", action="store_true",
                        help="no pointwise designs (minutes for the workspace robot)")
    parser.add_argument("--reproduce", action="store_true", help="time fmi-pd reproduce too")
    args = parser.parse_args(argv)
    paths = probed_scenarios()
    if args.scenarios:
        wanted = set(args.scenarios.split(","))
        paths = [p for p in paths if p.stem in wanted]
    print(f"cores {os.cpu_count()}, repeats {args.repeats}", flush=True)
    print(f"machine_loop_seconds {machine_loop_seconds():.2f}", flush=True)
    with tempfile.TemporaryDirectory() as folder:  # a probe cache of this run only
        probe_cache.cache_folder = lambda: Path(folder)
        for path in paths:
            bench_scenario(path, args.repeats, not args.skip_pointwise, Path(folder))
    if args.reproduce:
        bench_reproduce()
    print(f"machine_loop_seconds {machine_loop_seconds():.2f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
