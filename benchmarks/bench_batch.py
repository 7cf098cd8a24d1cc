"""Monte Carlo checks at the plant's own speed: batched lockstep runs against a C floor, Dask
workers, and what 252 samples add to a check.

Figures, each a ratio measured in this run and printed on its own line starting with its name
(medians of interleaved repeats):

* ``batch_over_floor_N16``, ``batch_over_floor_N256`` (and ``_N1``): the cost per point and
  step of the batched closed loop of ``scenarios/app3_a1.toml`` (reference, PD law, the
  Planar3Robot FMU, the checks reduced online), over the floor: a hand-written C loop that
  only sets the robot FMU's inputs, calls ``doStep`` and gets its outputs, for the same
  instances and step (``floor_loop.c``). Targets: at most 3 at N = 16, 1.5 at N = 256. Each
  cost is the slope between runs of T and 2 T (set-up left out).
* ``dask_speedup_2_over_1``: a check of 256 points (2 s of the robot each, 8 batches) on a
  local Dask cluster of 1 worker over the same on 2 workers: wall time of the runs, the design
  and each worker's one-time start left out (a warm-up check first). Target: at least 1.8
  (on a 2-core machine with nothing else running).
* ``cli_samples_252_over_0``: ``fmi-pd check scenarios/app3_a1.toml`` with ``--samples 252``
  (256 points) over ``--samples 0`` (4 points), wall time with the design included.

Run: ``python benchmarks/bench_batch.py [--repeats R] [--skip-dask] [--skip-cli]``.
"""

from __future__ import annotations

import argparse
import ctypes
import dataclasses
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from fmi_pd.compiler import compiled_library
from fmi_pd.fmi import initialize, load_binary, open_fmu
from fmi_pd.scenario.cluster import dask_executor
from fmi_pd.scenario.format import load_scenario
from fmi_pd.scenario.runs import box_points, check_points, run_batch
from fmi_pd.scenario.factories import plant_fmu_path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "app3_a1.toml"
BOUNDS = {"theorem2.e": 0.004204, "theorem2.de": 0.1487}


def _scenario(stop_time: float):
    return dataclasses.replace(load_scenario(SCENARIO), stop_time=stop_time)


def batched(n: int, stop_time: float) -> float:
    """Wall time of a batched run of `n` points of app3_a1 for `stop_time` seconds."""
    scenario = _scenario(stop_time)
    points = (box_points(scenario, samples=max(0, n - 4), seed=0) * n)[:n]
    start = time.perf_counter()
    run_batch(scenario, points, BOUNDS)
    return time.perf_counter() - start


def floor(n: int, stop_time: float) -> float:
    """Wall time of the C floor for `n` instances of the robot FMU for `stop_time` seconds."""
    scenario = _scenario(stop_time)
    library = ctypes.CDLL(str(compiled_library("fmi_pd_floor", [Path(__file__).with_name(
        "floor_loop.c")])))
    loop = library.floor_loop
    loop.restype = ctypes.c_int
    with load_binary(plant_fmu_path(scenario)) as binary:
        instances = []
        for i in range(n):
            instance = open_fmu(binary, "CS", f"p{i}")
            initialize(instance, 0.0, dict(scenario.plant.parameters))
            instances.append(instance)
        functions = binary.step_functions("CS")
        address = {name: ctypes.cast(functions[name], ctypes.c_void_p)
                   for name in ("fmi2SetReal", "fmi2GetReal", "fmi2DoStep")}
        handles = (ctypes.c_void_p * n)(*(i._c.value for i in instances))
        inputs, outputs = list(scenario.plant.u), [*scenario.plant.y, *scenario.plant.dy]
        vr_in = (ctypes.c_uint * len(inputs))(*binary.value_references(inputs))
        vr_out = (ctypes.c_uint * len(outputs))(*binary.value_references(outputs))
        u = np.full((n, len(inputs)), 0.1)
        y = np.zeros((n, len(outputs)))
        steps = round(stop_time / scenario.step)
        start = time.perf_counter()
        status = loop(address["fmi2SetReal"], address["fmi2GetReal"], address["fmi2DoStep"],
                      handles, ctypes.c_size_t(n), vr_in, ctypes.c_size_t(len(inputs)),
                      u.ctypes.data_as(ctypes.c_void_p), vr_out, ctypes.c_size_t(len(outputs)),
                      y.ctypes.data_as(ctypes.c_void_p), ctypes.c_double(0.0),
                      ctypes.c_double(scenario.step), ctypes.c_size_t(steps))
        elapsed = time.perf_counter() - start
        assert status == 0, f"the floor loop stopped ({status})"
    return elapsed


def per_point_step(function, n: int, stop_time: float) -> float:
    """The cost per point and step: the slope between `stop_time` and twice it."""
    steps = round(stop_time / _scenario(stop_time).step)
    return (function(n, 2 * stop_time) - function(n, stop_time)) / (n * steps)


def dask_check(workers: int, points: int) -> float:
    """Wall time of a check of `points` points of app3_a1 (2 s each, 8 batches) on a local
    cluster of `workers` workers, once the workers are warm: each has run a small check, so
    that its one-time costs (its fork server, the FMU's extraction, the C loop's load) are
    left out, as they are over a long check."""
    scenario = _scenario(2.0)
    sample = box_points(scenario, samples=points - 4, seed=0)
    with dask_executor(None, workers) as executor:
        warm = _scenario(0.01)
        check_points(warm, box_points(warm, samples=4 * workers, seed=1), BOUNDS,
                     batch_size=1, executor=executor)
        start = time.perf_counter()
        check_points(scenario, sample, BOUNDS, batch_size=max(1, points // 8),
                     executor=executor)
        return time.perf_counter() - start


def cli(samples: int) -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "fmi_pd.cli", "check", str(SCENARIO), "--samples",
                    str(samples)], check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--skip-dask", action="store_true")
    parser.add_argument("--skip-cli", action="store_true")
    args = parser.parse_args()
    stop = {1: 0.4, 16: 0.4, 256: 0.2}
    ratios: dict[str, list[float]] = {f"batch_over_floor_N{n}": [] for n in stop}
    costs: dict[str, list[float]] = {}
    for _ in range(args.repeats):
        for n, t in stop.items():
            b, f = per_point_step(batched, n, t), per_point_step(floor, n, t)
            ratios[f"batch_over_floor_N{n}"].append(b / f)
            costs.setdefault(f"batch_us_per_point_step_N{n}", []).append(b * 1e6)
            costs.setdefault(f"floor_us_per_point_step_N{n}", []).append(f * 1e6)
    for name, values in {**costs, **ratios}.items():
        print(f"{name} {statistics.median(values):.3f}")
    if not args.skip_dask:
        speedups = []
        for _ in range(args.repeats):
            one, two = dask_check(1, 256), dask_check(2, 256)
            speedups.append(one / two)
        print(f"dask_speedup_2_over_1 {statistics.median(speedups):.2f}")
    if not args.skip_cli:
        ratio = []
        for _ in range(max(1, args.repeats - 1)):
            ratio.append(cli(252) / cli(0))
        print(f"cli_samples_252_over_0 {statistics.median(ratio):.2f}")


if __name__ == "__main__":
    main()
