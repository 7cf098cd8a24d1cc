"""Take a designed controller elsewhere: the control blocks as a Co-Simulation FMU, the
closed loop as an SSP 1.0 archive that another co-simulation tool runs, and SSP files read
back as plain data.

* :mod:`fmi_pd.export.spec`: the controller spec (plain data) and what can be exported.
* :mod:`fmi_pd.export.codegen`: its ``model.toml`` and ``model.c``.
* :mod:`fmi_pd.export.controller`: the build into ``<name>.fmu``, and the timing convention
  of the exported FMU (Jacobi).
* :mod:`fmi_pd.export.ssp`: the SSP writer and reader.
* :mod:`fmi_pd.export.loop`: both at once, for a plant and its controller.

What a scenario exports (its blocks, wiring and designed gain) is read in the scenario layer,
:mod:`fmi_pd.scenario.export_step`.
"""

from fmi_pd.export.controller import (
    ControllerSpec,
    DCMotorExport,
    GainExport,
    PWMExport,
    ReferenceExport,
    build_controller,
    controller_sources,
    controller_spec,
    export_controller,
)
from fmi_pd.export.loop import CONTROLLER, export_loop
from fmi_pd.export.ssp import (
    Component,
    Connection,
    Connector,
    SystemStructure,
    closed_loop,
    parameter_starts,
    read_ssp,
    write_ssp,
)

__all__ = [
    "ControllerSpec",
    "DCMotorExport",
    "GainExport",
    "PWMExport",
    "ReferenceExport",
    "build_controller",
    "controller_sources",
    "controller_spec",
    "export_controller",
    "Component",
    "Connection",
    "Connector",
    "SystemStructure",
    "closed_loop",
    "parameter_starts",
    "read_ssp",
    "write_ssp",
    "CONTROLLER",
    "export_loop",
]
