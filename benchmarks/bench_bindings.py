"""The package's own ctypes bindings against fmpy's classes, on the two hot paths.

fmpy's ``FMU2Slave`` / ``FMU2Model`` offer the same FMI calls as :mod:`fmi_pd.fmi`'s bindings.
This measures, in one run, whether the package's own bindings matter where the time goes:

* ``step``: one co-simulation step of the master's per-step path: set the plant's input,
  ``doStep``, get its outputs (the AGV FMU, h = 1e-3). Own: prepared value buffers and
  functions bound without argument conversion; fmpy: ``setReal`` / ``doStep`` / ``getReal``.
* ``probe``: one probe of the design (:mod:`fmi_pd.plant.fmu_plant`): at a point, set time,
  inputs and states, get the derivatives, and one directional derivative per input column
  (the robot FMU, 6 states, 3 inputs). Own: prepared buffers; fmpy: ``setTime``,
  ``setReal``, ``setContinuousStates``, ``getDerivatives``, ``getDirectionalDerivative``.

Every repeat times both variants one after the other (the machine's drift hits them alike);
each figure is the median over the repeats. A figure is printed on its own line starting with
its name: ``step_fmpy_over_own`` is how many times longer fmpy's step takes.

Run: ``python benchmarks/bench_bindings.py [--repeats R]``.
"""

from __future__ import annotations

import argparse
import ctypes
import statistics
import time

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Model, FMU2Slave

from fmi_pd.build import builtin_fmu
from fmi_pd.fmi import initialize, load_binary, open_fmu

H = 1e-3


def own_step(n: int) -> float:
    with load_binary(builtin_fmu("AGV")) as binary:
        plant = open_fmu(binary, "CS", "plant")
        initialize(plant, 0.0)
        u, y = plant.real_values(["u"]), plant.real_values(["y", "dy"])
        start = time.perf_counter()
        for k in range(n):
            u.values[0] = 0.1 * (k % 7)
            u.set()
            plant.do_step(k * H, H)
            y.get()
        return (time.perf_counter() - start) / n


def fmpy_step(n: int) -> float:
    path = str(builtin_fmu("AGV"))
    md = read_model_description(path)
    unzipdir = extract(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="plant")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    vu, vy = [vr["u"]], [vr["y"], vr["dy"]]
    start = time.perf_counter()
    for k in range(n):
        fmu.setReal(vu, [0.1 * (k % 7)])
        fmu.doStep(k * H, H)
        fmu.getReal(vy)
    elapsed = (time.perf_counter() - start) / n
    fmu.terminate()
    fmu.freeInstance()
    return elapsed


def _points(n: int) -> np.ndarray:
    rng = np.random.default_rng(0)
    return rng.uniform(-1.0, 1.0, (n, 6))


def own_probe(n: int) -> float:
    points = _points(n)
    with load_binary(builtin_fmu("Planar3Robot")) as binary:
        fmu = open_fmu(binary, "ME", "probe")
        initialize(fmu, 0.0)
        states = fmu.state_names
        x = (ctypes.c_double * 6)()
        dx = (ctypes.c_double * 6)()
        u = fmu.real_values(["u1", "u2", "u3"])
        derivatives = fmu.real_values([f"der({s})" for s in states])
        knowns = [fmu.real_values([name]) for name in ("u1", "u2", "u3")]
        seed, column = (ctypes.c_double * 1)(1.0), (ctypes.c_double * 6)()
        start = time.perf_counter()
        for point in points:
            fmu.set_time(0.0)
            u.set()
            x[:] = point.tolist()
            fmu.set_continuous_states(x)
            fmu.get_derivatives(dx)
            for known in knowns:
                fmu.directional_derivative(derivatives, known, seed, column)
        return (time.perf_counter() - start) / n


def fmpy_probe(n: int) -> float:
    points = _points(n)
    path = str(builtin_fmu("Planar3Robot"))
    md = read_model_description(path)
    unzipdir = extract(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Model(guid=md.guid, unzipDirectory=unzipdir,
                    modelIdentifier=md.modelExchange.modelIdentifier, instanceName="probe")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.newDiscreteStates()
    fmu.enterContinuousTimeMode()
    vu = [vr["u1"], vr["u2"], vr["u3"]]
    vder = [d.variable.valueReference for d in md.derivatives]
    x = np.zeros(6)
    dx = np.zeros(6)
    start = time.perf_counter()
    for point in points:
        fmu.setTime(0.0)
        fmu.setReal(vu, [0.0, 0.0, 0.0])
        x[:] = point
        fmu.setContinuousStates(x.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), 6)
        fmu.getDerivatives(dx.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), 6)
        for known in vu:
            fmu.getDirectionalDerivative(vder, [known], [1.0])
    elapsed = (time.perf_counter() - start) / n
    fmu.terminate()
    fmu.freeInstance()
    return elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--probes", type=int, default=5000)
    args = parser.parse_args()
    rows: dict[str, list[float]] = {k: [] for k in ("own_step", "fmpy_step", "own_probe",
                                                    "fmpy_probe")}
    for _ in range(args.repeats):
        rows["own_step"].append(own_step(args.steps))
        rows["fmpy_step"].append(fmpy_step(args.steps))
        rows["own_probe"].append(own_probe(args.probes))
        rows["fmpy_probe"].append(fmpy_probe(args.probes))
    median = {k: statistics.median(v) for k, v in rows.items()}
    for key, value in median.items():
        print(f"{key}_us {value * 1e6:.3f}")
    for path in ("step", "probe"):
        ratio = statistics.median(f / o for f, o in zip(rows[f"fmpy_{path}"], rows[f"own_{path}"]))
        print(f"{path}_fmpy_over_own {ratio:.2f}")


if __name__ == "__main__":
    main()
