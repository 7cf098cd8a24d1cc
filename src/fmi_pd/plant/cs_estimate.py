"""Estimate F of eq. 1 for a Co-Simulation-only FMU that can save and restore its state.

A CS FMU cannot be put at an arbitrary state, so F and f cannot be probed as a Model
Exchange FMU's are. What it can do, when ``canGetAndSetFMUstate`` is true, is replay a run's
inputs and, at sampled points of that run, save its state, take a short step with the
control input nudged, read how ``dy`` responds, and restore the state:
``F[:, j] ~ (dy(h; u + e_j) - dy(h; u)) / h``. The positivity condition (eq. 2) is then
checked at those points only: the result is an *estimate* along the run, never a guarantee
for the box (and no majorant, hence no Theorem 2 bound, can be built from it).

The FMU is opened through :mod:`fmi_pd.fmi`'s session functions (FMI 2.0 or 3.0), loaded
once for every parameter point and replayed with value buffers prepared once per run.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from fmi_pd.errors import InputError
from fmi_pd.fmi import FMUBinaryBase, initialize, load_binary, open_fmu
from fmi_pd.plant.mapping import PlantMapping

__all__ = ["EstimatedPositivity", "estimate_positivity"]


@dataclass(frozen=True)
class EstimatedPositivity:
    """eq. 2 checked at points of a run of a CS-only FMU (``guarantee = "estimated"``)."""

    lambda_min: float
    margin: float
    satisfied: bool
    worst_point: dict
    n_points: int
    guarantee: str = "estimated"


def _replay(binary: FMUBinaryBase, mapping: PlantMapping,
            parameters: Mapping[str, float], times: np.ndarray, inputs: np.ndarray,
            samples: set[int], G: np.ndarray,
            h_probe: float) -> list[tuple[float, np.ndarray, np.ndarray, float]]:
    """Replay the run in a new CS instance with `parameters`; ``(t, y, dy, lambda_min)`` at
    the `samples` (indices into `times`)."""
    fmu = open_fmu(binary, "CS", "estimate")
    u, y, dy = (fmu.real_values(names) for names in (mapping.u, mapping.y, mapping.dy))
    points = []
    try:
        initialize(fmu, float(times[0]), parameters)
        for n in range(len(times) - 1):
            t, step = float(times[n]), float(times[n + 1] - times[n])
            u_n = inputs[n]
            if n in samples:
                state = fmu.get_fmu_state()
                dy.get()
                dy0 = dy.array.copy()
                y.get()
                y0 = y.array.copy()
                responses = []
                for du in [np.zeros(len(u_n)), *np.eye(len(u_n))]:
                    fmu.set_fmu_state(state)
                    u.array[:] = u_n + du
                    u.set()
                    fmu.do_step(t, h_probe)
                    dy.get()
                    responses.append(dy.array.copy())
                fmu.set_fmu_state(state)
                fmu.free_fmu_state(state)
                F = np.column_stack([(r - responses[0]) / h_probe for r in responses[1:]])
                H = F @ G
                points.append((t, y0, dy0, float(np.linalg.eigvalsh(H + H.T)[0])))
            u.array[:] = u_n
            u.set()
            fmu.do_step(t, step)
    finally:
        try:
            fmu.terminate()
        finally:
            fmu.free()
    return points


def estimate_positivity(fmu: str | Path, mapping: PlantMapping, G: np.ndarray,
                        times: np.ndarray, inputs: np.ndarray,
                        parameter_points: Sequence[Mapping[str, float]] = ({},),
                        n_samples: int = 40, h_probe: float = 1e-4) -> EstimatedPositivity:
    """Check eq. 2 for a constant gain `G` along a run of a CS-only FMU.

    Parameters
    ----------
    fmu : path
        A Co-Simulation FMU with ``canGetAndSetFMUstate``.
    mapping : PlantMapping
        Its ``u``, ``y``, ``dy``.
    G : array (r, m)
        The constant gain to check.
    times, inputs : arrays (N,), (N, r)
        The run to replay: the communication points and the control inputs held over them.
    parameter_points : sequence of mappings
        Parameter values to replay the run at (e.g. the vertices of the uncertain box).
    n_samples : int
        Points of the run where F is estimated.
    h_probe : float
        Length of the probing step.
    """
    with load_binary(fmu) as binary:  # unzipped and loaded once for every parameter point
        md = binary.model_description
        if md.coSimulation is None or not md.coSimulation.canGetAndSetFMUstate:
            raise InputError(f"{fmu}: estimating F needs a Co-Simulation FMU that can save and "
                             f"restore its state (canGetAndSetFMUstate)")
        G = np.atleast_2d(np.asarray(G, dtype=float))
        samples = set(np.linspace(0, len(times) - 2, n_samples).astype(int).tolist())
        worst, count = None, 0
        for point in parameter_points:
            values = {**mapping.parameters, **point}
            for t, y, dy, lam in _replay(binary, mapping, values, times, inputs, samples, G,
                                         h_probe):
                count += 1
                if worst is None or lam < worst[0]:
                    worst = (lam, {"t": t, "y": y.tolist(), "dy": dy.tolist(), "p": dict(point)})
    lam, where = worst
    return EstimatedPositivity(lambda_min=lam, margin=lam - 2.0, satisfied=lam >= 2.0,
                               worst_point=where, n_points=count)
