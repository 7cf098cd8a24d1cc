"""Checks on Dask: a real cluster (a scheduler and two workers on 127.0.0.1, started and
stopped here) gives the verdicts of the local cluster and of this process for the same seed."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fmi_pd.scenario.cluster import dask_executor
from fmi_pd.scenario.format import load_scenario
from fmi_pd.scenario.runs import box_points, check_points
from helpers.paths import SCENARIOS

DASK = Path(sys.executable).parent / "dask"
BOUNDS = {"theorem2.e": 0.004204, "theorem2.de": 0.1487}


@pytest.fixture(scope="module")
def robot():
    scenario = load_scenario(SCENARIOS / "app3_a1.toml")
    return dataclasses.replace(scenario, stop_time=0.3)


def _stop(processes: list[subprocess.Popen]) -> None:
    for process in processes:
        if process.poll() is None:
            process.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + 20
    for process in processes:
        try:
            process.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


@pytest.fixture()
def cluster(tmp_path):
    """`dask scheduler` and two `dask worker` processes on 127.0.0.1, no dashboards; their
    address; every process stopped by its pid at the end, whatever happens."""
    if not DASK.exists():
        pytest.skip("the dask command is not installed")
    file = tmp_path / "scheduler.json"
    # every scratch folder of theirs (the scheduler's too) inside tmp_path, removed with it
    env = {**os.environ, "DASK_TEMPORARY_DIRECTORY": str(tmp_path)}
    common = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tmp_path, env=env)
    processes = [subprocess.Popen([str(DASK), "scheduler", "--host", "127.0.0.1", "--port", "0",
                                   "--dashboard-address", "127.0.0.1:0", "--scheduler-file",
                                   str(file)], **common)]
    try:
        deadline = time.monotonic() + 60
        while not file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert file.exists(), "the scheduler did not start within 60 s"
        time.sleep(0.2)
        address = json.loads(file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for i in range(2):
            processes.append(subprocess.Popen(
                [str(DASK), "worker", address, "--host", "127.0.0.1", "--nworkers", "1",
                 "--nthreads", "1", "--dashboard-address", "127.0.0.1:0", "--local-directory",
                 str(tmp_path / f"worker{i}")], **common))
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:  # the workers first: a worker whose scheduler is gone waits to reconnect
        _stop(processes[1:])
        _stop(processes[:1])
        assert all(p.poll() is not None for p in processes)


def _values(runs):
    return [(r.parameters, [(c.value, c.time, c.passed) for c in r.checks], r.error)
            for r in runs]


def test_a_real_cluster_gives_the_local_verdicts(robot, cluster):
    points = box_points(robot, samples=4, seed=11, sampler="sobol")
    here = check_points(robot, points, BOUNDS, batch_size=3, workers=2)
    with dask_executor(cluster, 2) as executor:
        remote = check_points(robot, points, BOUNDS, batch_size=2, executor=executor)
    with dask_executor(None, 2) as executor:
        local = check_points(robot, points, BOUNDS, batch_size=4, executor=executor)
    assert _values(here) == _values(remote) == _values(local)
    assert len(here) == 8 and all(r.error is None for r in here)
