"""Where the batches of a check run: child processes of this process, or a Dask cluster.

:func:`~fmi_pd.scenario.runs.check_points` hands its batches (lists of parameter points) to an
executor, which calls ``done(k, exit)`` as batch ``k`` ends (an
:class:`~fmi_pd.children.Exit`: its results, or why its process died):

* :class:`LocalChildren`: each batch in a child process of this process, ``workers`` at a time;
* :class:`DaskExecutor`: each batch a task on a ``dask.distributed`` cluster, a
  ``LocalCluster`` of worker processes on this machine (:func:`dask_executor`) or an existing
  cluster (``--scheduler tcp://HOST:PORT`` or ``DASK_SCHEDULER_ADDRESS``). Workers share no
  filesystem: the FMU files (and a ``[plant] ssp``, as one ``.ssp`` archive: a folder is
  packed) travel as bytes (sent once to every worker) and are written and extracted once per
  worker, named by their content hash. On the worker, each batch still
  runs in a child process, so an FMU that crashes ends that batch, not the worker.

The points, their results and verdicts do not depend on where they run: the same seed gives
the same verdicts on one core, on two workers or on a cluster.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import logging
import multiprocessing
import os
import signal
import tempfile
import threading
import zipfile
from dataclasses import replace
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

from fmi_pd.children import Exit, Interrupted, kill_tree, run_in_children
from fmi_pd.errors import InputError
from fmi_pd.files import atomic_write
from fmi_pd.fmi import extraction_root, set_extraction_root
from fmi_pd.export.ssp import read_ssp
from fmi_pd.scenario.factories import fmu_blocks, plant_fmu_path
from fmi_pd.scenario.format import Scenario

__all__ = ["LocalChildren", "DaskExecutor", "dask_executor", "scheduler_address"]

Done = Callable[[int, Exit], None]


def _batch_job(scenario: Scenario, points: list, terms: Any, extractions: str) -> list:
    from fmi_pd.scenario.runs import _batch_in_child

    return _batch_in_child(scenario, points, terms, extractions)


class LocalChildren:
    """Batches in child processes of this process, `workers` at a time."""

    def __init__(self, workers: int = 1) -> None:
        self.workers = max(1, int(workers))

    def run(self, scenario: Scenario, batches: Sequence[list], terms: Any, timeout: float,
            done: Done) -> None:
        """Run `batches` (lists of points) with the design's `terms`
        (:class:`~fmi_pd.scenario.runs.Terms`), calling ``done(k, exit)`` as each ends."""
        jobs = [(scenario, b, terms, str(extraction_root())) for b in batches]
        run_in_children(_batch_job, jobs, workers=self.workers, timeout=timeout, done=done)


# ----------------------------------------------------------------------------- Dask --

def scheduler_address(option: str | None) -> str | None:
    """The scheduler to use: the ``--scheduler`` option, else ``DASK_SCHEDULER_ADDRESS``,
    else None (a local cluster)."""
    address = option or os.environ.get("DASK_SCHEDULER_ADDRESS") or None
    if address is not None and "://" not in address:
        raise InputError(f"--scheduler {address}: expected an address like tcp://HOST:PORT")
    return address


def _plant_file(scenario: Scenario) -> tuple[str, Path]:
    """The plant's name in the scenario and the file it names: its FMU, or its SSP (an
    archive, a folder or an ``.ssd`` file)."""
    if scenario.plant.ssp:
        return scenario.plant.ssp, scenario.resolve(scenario.plant.ssp)
    return scenario.plant.fmu, plant_fmu_path(scenario)


def _packed_ssp(path: Path) -> bytes:
    """An SSP folder (or an ``.ssd`` file) as the bytes of an ``.ssp`` archive: the ``.ssd``
    as ``SystemStructure.ssd`` and the files it uses (:attr:`SystemStructure.files`).

    A worker shares no filesystem with us, so the system travels as one archive; a file
    outside the ``.ssd``'s folder cannot travel in it and is refused here, naming the SSP
    (the archive's own reader would refuse it on every worker)."""
    system = read_ssp(path)
    outside = [name for name in system.files if name == ".." or name.startswith("../")]
    if outside:
        raise InputError(f"{path}: cannot be sent to the Dask workers as one archive "
                         f"({outside[0]!r} leaves the archive); give the plant as an .ssp "
                         f"archive")
    ssd = path / "SystemStructure.ssd" if path.is_dir() else path
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.write(ssd, "SystemStructure.ssd")
        for name in system.files:
            archive.write(ssd.parent / name, name)
    return buffer.getvalue()


def _shipped(scenario: Scenario) -> dict[str, tuple[str, Path]]:
    """Every file a worker needs, by the name the scenario uses for it: ``(suffix, file)``
    of the plant (FMU or SSP) and of each FMU block."""
    name, path = _plant_file(scenario)
    files = {name: (".ssp" if scenario.plant.ssp else ".fmu", path)}
    files.update({scenario.blocks[block]["fmu"]: (".fmu", path)
                  for block, path in fmu_blocks(scenario).items()})
    return files


def _contents(suffix: str, path: Path) -> bytes:
    """The bytes sent for a file of :func:`_shipped` (an SSP folder or ``.ssd`` packed)."""
    if suffix == ".ssp" and (path.is_dir() or not zipfile.is_zipfile(path)):
        return _packed_ssp(path)
    return path.read_bytes()


def _pointed(scenario: Scenario, paths: Mapping[str, str]) -> Scenario:
    """`scenario` with every FMU (and the SSP) it names replaced by the file `paths` gives
    for it."""
    blocks = {name: ({**table, "fmu": paths[table["fmu"]]} if table.get("type") == "FMU"
                     else table) for name, table in scenario.blocks.items()}
    plant = replace(scenario.plant, ssp=paths[scenario.plant.ssp]) if scenario.plant.ssp \
        else replace(scenario.plant, fmu=paths[scenario.plant.fmu])
    return replace(scenario, plant=plant, blocks=blocks)


def _on_worker(files: Mapping[str, tuple[str, bytes]], scenario: Scenario, points: list,
               terms: Any, timeout: float) -> Exit:
    """A Dask task: write the FMUs (and the SSP) into the worker's folder (once per
    content), then run the batch in a child process of the worker."""
    from distributed import get_worker

    folder = Path(get_worker().local_directory) / "fmi-pd"
    folder.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name, (suffix, data) in files.items():
        path = folder / f"{hashlib.sha256(data).hexdigest()}{suffix}"
        if not path.is_file():
            with atomic_write(path, "wb") as stream:
                stream.write(data)
        paths[name] = str(path)
    extractions = folder / "extracted"
    extractions.mkdir(exist_ok=True)
    set_extraction_root(extractions)  # the worker's folder: Dask removes it with the worker
    # A worker started by a nanny is a daemonic process, which multiprocessing would not let
    # have children; the batch's child is ended by run_in_children on every path, so it
    # cannot outlive the worker.
    multiprocessing.current_process()._config["daemon"] = False
    (ended,) = run_in_children(_batch_job, [(_pointed(scenario, paths), points, terms,
                                             str(extractions))], timeout=timeout)
    return ended


class DaskExecutor:
    """Batches as tasks of a ``dask.distributed`` client; results stream back as they finish.

    Parameters
    ----------
    client : distributed.Client
    """

    def __init__(self, client: Any) -> None:
        self.client = client
        self._files: dict[tuple, Any] = {}

    def _scattered(self, scenario: Scenario) -> Any:
        files = _shipped(scenario)
        key = tuple(sorted((k, str(path), path.stat().st_mtime_ns)
                           for k, (_, path) in files.items()))
        if key not in self._files:
            data = {name: (suffix, _contents(suffix, path))
                    for name, (suffix, path) in files.items()}
            self._files[key] = self.client.scatter(data, broadcast=True)
        return self._files[key]

    def run(self, scenario: Scenario, batches: Sequence[list], terms: Any, timeout: float,
            done: Done) -> None:
        """As :meth:`LocalChildren.run`, each batch a task of the cluster."""
        from distributed import as_completed

        files = self._scattered(scenario)
        futures = {self.client.submit(_on_worker, files, scenario, b, terms, timeout,
                                      pure=False): k
                   for k, b in enumerate(batches)}
        try:
            for future in as_completed(list(futures)):
                k = futures[future]
                try:
                    ended = future.result()
                except Exception as exc:  # the worker itself died (killed, out of memory)
                    ended = Exit("died", None, f"the Dask task failed: {exc}")
                done(k, ended)
        except KeyboardInterrupt:
            self.client.cancel(list(futures))
            raise Interrupted([]) from None


@contextlib.contextmanager
def dask_executor(scheduler: str | None, workers: int) -> Iterator[DaskExecutor]:
    """A :class:`DaskExecutor` on the cluster at `scheduler`, or on a ``LocalCluster`` of
    `workers` worker processes on 127.0.0.1 (its HTTP server on a free port of 127.0.0.1,
    its scratch space in a temporary folder), closed and removed on every exit path."""
    import dask
    from distributed import Client, LocalCluster

    with dask.config.set({"distributed.worker.daemon": False,
                          "distributed.scheduler.work-stealing": True}):
        if scheduler is not None:
            try:
                client = Client(scheduler, timeout="20s")
            except OSError as exc:
                raise InputError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
            with client:
                yield DaskExecutor(client)
            return
        with tempfile.TemporaryDirectory(prefix="fmi-pd-dask-") as scratch, \
                dask.config.set({"temporary-directory": scratch}):  # scheduler's, workers'
            # Only critical logs of the scheduler and its workers: a point's failure is ours to
            # report (its verdict says it), and at a Ctrl-C on a loaded machine a worker's last
            # heartbeat to the closing scheduler fails and logged an ERROR traceback
            with _sigint_ignored():  # inherited by the worker processes: Ctrl-C is ours
                cluster = LocalCluster(n_workers=max(1, workers), threads_per_worker=1,
                                       processes=True, host="127.0.0.1",
                                       dashboard_address="127.0.0.1:0",
                                       silence_logs=logging.CRITICAL)
            with cluster, Client(cluster) as client:
                try:
                    yield DaskExecutor(client)
                except KeyboardInterrupt:
                    _kill_batches()
                    raise


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored while the local cluster starts its worker processes, which keep it so:
    a Ctrl-C to the terminal's process group then reaches this process only, which ends the
    batches (:func:`_kill_batches`) instead of each printing its own traceback."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _kill_batches() -> None:
    """Kill the processes below the local cluster's workers (their fork servers and the
    batches they run; the workers are this process's children), at once: a batch busy in an
    FMU call cannot be cancelled, so an interruption would otherwise wait for the batch's
    time limit. The workers are left to the cluster's close, quick for a live, idle one."""
    kill_tree(os.getpid(), from_level=2)
