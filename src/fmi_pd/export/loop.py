"""Export a closed loop: the controller FMU and the SSP of the plant's FMUs and the controller.

:func:`export_loop` writes ``<out>/<spec.name>.fmu`` and ``<out>/<name>.ssp`` (the SSP holds
every FMU under ``resources/``). Both are built in one temporary folder inside ``out``, and
written into place (:func:`~fmi_pd.files.atomic_write`) only when both are complete, so a
refusal or a failure leaves ``out`` as it was.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path
from typing import Mapping, Sequence

from fmi_pd.errors import InputError
from fmi_pd.export.controller import ControllerSpec, build_controller, check_spec, place
from fmi_pd.export.ssp import ParameterValue, closed_loop, parameter_starts, write_ssp

__all__ = ["export_loop", "CONTROLLER"]

#: The controller's component name in the SSP.
CONTROLLER = "controller"


def export_loop(spec: ControllerSpec, fmus: Mapping[str, str | Path], out_dir: str | Path, *,
                name: str, connections: Sequence[tuple[str, str]],
                parameters: Mapping[str, Mapping[str, ParameterValue]] | None = None,
                fmi_version: str = "2.0", parameter_files: bool = False) -> tuple[Path, Path]:
    """Write the controller FMU of `spec` and the SSP of the loop it closes.

    Parameters
    ----------
    spec : ControllerSpec
        The controller (its step and stop time are the SSP's).
    fmus : mapping of str to path
        The plant's components and their FMU files (``{"plant": ...}`` for one FMU); the
        controller is the component :data:`CONTROLLER`.
    out_dir : str or Path
        Where ``<spec.name>.fmu`` and ``<name>.ssp`` go.
    name : str
        The system's name (a scenario's name).
    connections : sequence of (start, end)
        ``("plant.y", "controller.y")``-style pairs, from outputs to inputs.
    parameters : mapping of component to values, optional
        The plant components' parameter (and start) values for the SSP's parameter sets;
        the controller's are its FMU's parameters with their start values (the design).
    fmi_version : str
        Of the controller FMU.
    parameter_files : bool
        Parameter sets as ``.ssv`` files beside the ``.ssd`` instead of inline.

    Returns
    -------
    (Path, Path)
        The controller FMU and the SSP.
    """
    check_spec(spec)
    if CONTROLLER in fmus:
        raise InputError(f"{name}: a plant component is called {CONTROLLER!r}, the name of "
                         f"the exported controller's component")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(dir=out, prefix=f".{name}-"))
    try:
        controller = build_controller(spec, work / "controller", fmi_version)
        values = {**(parameters or {}), CONTROLLER: parameter_starts(controller)}
        structure = closed_loop(name, {**fmus, CONTROLLER: controller}, connections,
                                step=spec.step, stop_time=spec.stop_time, parameters=values)
        ssp = write_ssp(structure, work / f"{name}.ssp", parameter_files=parameter_files)
        targets = place(controller, out / controller.name), place(ssp, out / ssp.name)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return targets
