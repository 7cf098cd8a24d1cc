"""Co-simulation masters other than fmi-pd's, for the tests of the exported loops.

* :func:`run_libcosim`: libcosim (libcosimpy) runs an SSP in a child process with a timeout
  (it can crash on bad input), returning one component's output at ``t_1 .. t_N``;
* :func:`jacobi`: an independent Jacobi master written here with fmpy: every FMU does
  ``doStep(t_n, h)`` with the inputs it has, and only then are all outputs transferred.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Sequence

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

__all__ = ["run_libcosim", "jacobi"]

# Runs in a child process: argv = ssp, component, variable, number of steps, output file
# (JSON: the variable at t_1..t_N and the final time in ns).
_LIBCOSIM = r"""
import json, sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver

log_output_level(CosimLogLevel.ERROR)
ssp, component, variable, out = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[5]
steps = int(sys.argv[4])
execution = CosimExecution.from_ssp_file(ssp)
index = execution.slave_index_from_instance_name(component)
reference = {v.name.decode(): v.reference for v in execution.slave_variables(index)}[variable]
observer = CosimObserver.create_last_value()
execution.add_observer(observer)
values = []
for _ in range(steps):
    assert execution.step(1)
    values.append(observer.last_real_values(index, [reference])[0])
with open(out, "w") as f:
    json.dump({"values": values, "time_ns": execution.status().current_time}, f)
"""


def run_libcosim(ssp: Path, steps: int, step: float, folder: Path,
                 watch: str = "plant.y") -> np.ndarray:
    """libcosim's `watch` (``component.variable``) at t_1 .. t_N, run in a child process."""
    pytest.importorskip("libcosimpy", reason="libcosimpy is not installed (pip install '.[test]')")
    component, variable = watch.split(".", 1)
    result = folder / "libcosim.json"
    # libcosim unpacks the SSP into $TMPDIR: keep that inside the test's folder
    run = subprocess.run([sys.executable, "-c", _LIBCOSIM, str(ssp), component, variable,
                          str(steps), str(result)], capture_output=True, text=True, timeout=600,
                         env={**os.environ, "TMPDIR": str(folder)})
    assert run.returncode == 0, f"libcosim failed ({run.returncode}):\n{run.stderr[-3000:]}"
    data = json.loads(result.read_text())
    assert data["time_ns"] == round(steps * step * 1e9)
    return np.array(data["values"])


class _Slave:
    def __init__(self, fmu: Path, name: str) -> None:
        md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.dir = extract(str(fmu))
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.dir,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)

    def close(self) -> None:
        try:
            self.fmu.terminate()
        finally:
            self.fmu.freeInstance()
            shutil.rmtree(self.dir, ignore_errors=True)


def jacobi(fmus: dict[str, Path], links: Sequence[tuple[str, str]], h: float, steps: int,
           watch: str, starts: dict[str, dict[str, float]] | None = None) -> np.ndarray:
    """An independent Jacobi master of FMI 2.0 CS FMUs: `watch` (``"plant.y"``) at t_0 .. t_N.

    Initialization propagates the start values through the connections as many times as
    there are FMUs (as libcosim does), so the controller's inputs at t_0 are the plant's
    outputs at t_0. Then at each step: every FMU does doStep(t_n, h) with the inputs it has,
    and only then are all outputs transferred.
    """
    slaves: dict[str, _Slave] = {}
    try:
        for name, path in fmus.items():
            slaves[name] = _Slave(path, name)
        pairs = []
        for start, end in links:
            (a, x), (b, y) = start.split(".", 1), end.split(".", 1)
            pairs.append((slaves[a], slaves[a].vr[x], slaves[b], slaves[b].vr[y]))

        def transfer() -> None:
            values = [src.fmu.getReal([vr])[0] for src, vr, _, _ in pairs]
            for (_, _, dst, vr), value in zip(pairs, values):
                dst.fmu.setReal([vr], [value])

        element, name = watch.split(".", 1)
        for s in slaves.values():
            s.fmu.instantiate()
            s.fmu.setupExperiment(startTime=0.0)
            s.fmu.enterInitializationMode()
        for element_name, values in (starts or {}).items():
            target = slaves[element_name]
            target.fmu.setReal([target.vr[k] for k in values], list(values.values()))
        for _ in slaves:
            transfer()
        for s in slaves.values():
            s.fmu.exitInitializationMode()
        transfer()
        watched = slaves[element]
        out = [watched.fmu.getReal([watched.vr[name]])[0]]
        for n in range(steps):
            for s in slaves.values():
                s.fmu.doStep(n * h, h)
            transfer()
            out.append(watched.fmu.getReal([watched.vr[name]])[0])
        return np.array(out)
    finally:
        for s in slaves.values():
            s.close()
