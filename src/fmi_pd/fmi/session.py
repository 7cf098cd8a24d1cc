"""Opening and initializing FMU instances: the one place that dispatches on FMI version and
interface, and the one initialization (with its event iteration) of both interfaces.

Everything above the FMI layer (the FMU block of the master, the probing of the design, the
estimate for Co-Simulation-only FMUs) drives an FMU through these functions and the instance
they return, whatever its version:

>>> from fmi_pd.build import builtin_fmu
>>> with load_binary(builtin_fmu("AGV")) as binary:
...     plant = open_fmu(binary, "CS", "plant")
...     initialize(plant, 0.0, {"u": 1.0})
...     y = plant.real_values(["y", "dy"])       # prepared once, read without allocating
...     for n in range(100):
...         plant.do_step(n * 0.01, 0.01)
...     y.get()
...     print(y.array.round(4))
[0.2469 0.2304]

The instance offers the same methods in FMI 2.0 and 3.0 (:class:`~fmi_pd.fmi.binding.FMUInstanceBase`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from fmi_pd.errors import InputError
from fmi_pd.fmi.binding import FMUBinaryBase, FMUInstanceBase, TerminateRequested, ValuesBuffer
from fmi_pd.fmi.description import read_archive
from fmi_pd.fmi.fmi2 import FMU2Binary
from fmi_pd.fmi.fmi3 import FMU3Binary

__all__ = ["INTERFACES", "load_binary", "open_fmu", "initialize", "handle_event",
           "TerminateRequested"]

#: The interfaces, by their short names: Co-Simulation and Model Exchange.
INTERFACES = {"CS": "CoSimulation", "ME": "ModelExchange"}

#: The ctypes layer of each FMI major version.
_BINARIES: dict[str, type[FMUBinaryBase]] = {"2": FMU2Binary, "3": FMU3Binary}


def load_binary(fmu: str | Path) -> FMUBinaryBase:
    """The FMU unzipped, with its shared library loaded by the ctypes layer of its version.

    Parameters
    ----------
    fmu : str or Path
        An FMI 2.0 or 3.0 ``.fmu`` file.

    Returns
    -------
    FMUBinaryBase
        :class:`~fmi_pd.fmi.fmi2.FMU2Binary` or :class:`~fmi_pd.fmi.fmi3.FMU3Binary`; close
        it (or use it as a context manager) to free its instances and files.
    """
    archive = read_archive(fmu)
    version = archive.fmi_version
    loader = _BINARIES.get(version.split(".")[0])
    if loader is None:
        raise InputError(f"{fmu}: FMI {version} is not supported (fmi-pd imports FMI 2.0 and 3.0)")
    if not set(archive.identifiers) & set(INTERFACES.values()):
        raise InputError(f"{fmu}: offers only {', '.join(archive.identifiers)}; fmi-pd runs "
                         f"FMUs through Model Exchange or Co-Simulation ('fmi-pd info' "
                         f"describes it)")
    return loader(fmu)


def open_fmu(binary: FMUBinaryBase, interface: str, name: str | None = None, *,
             logging_on: bool = False) -> Any:
    """A new instance of `binary`'s `interface` (``"CS"`` or ``"ME"``), not yet initialized.

    Raises
    ------
    InputError
        An interface the FMU does not have, or a binary that is missing for this platform.
    """
    if interface not in INTERFACES:
        raise InputError(f"interface: must be 'CS' or 'ME', got {interface!r}")
    return binary.instantiate(interface, name, logging_on)


def initialize(instance: FMUInstanceBase, start_time: float = 0.0,
               start: Mapping[str, float] | None = None) -> Any:
    """Initialize `instance` at `start_time`: ready to step (CS) or to integrate (ME).

    The `start` values (parameters, start values of states, initial inputs) are set before
    initialization. A Model Exchange instance then iterates its discrete states to a fixed
    point (the event iteration of the standard) and enters continuous-time mode.

    Returns
    -------
    EventInfo or None
        ME: the last event iteration's info (``nextEventTimeDefined``, ...); CS: None.

    Raises
    ------
    TerminateRequested
        An ME FMU that asks to terminate during its initial event iteration.
    """
    if start:
        instance.set_real(dict(start))
    instance.setup_experiment(start_time)
    instance.enter_initialization_mode()
    instance.exit_initialization_mode()
    if instance.kind != "ME":
        return None
    info, _ = _iterate(instance, "at initialization")
    instance.enter_continuous_time_mode()
    return info


def handle_event(instance: FMUInstanceBase, inputs: ValuesBuffer | None = None) -> bool:
    """An ME instance's event at the current time: event mode, the event iteration, back to
    continuous-time mode.

    Parameters
    ----------
    inputs : ValuesBuffer, optional
        Discrete inputs to set in event mode, the only mode in which Model Exchange lets them
        change (their new values are in the buffer).

    Returns
    -------
    bool
        Whether the continuous states changed (the caller reads them again).

    Raises
    ------
    TerminateRequested
        The FMU asks to end the simulation in the event iteration.
    """
    instance.enter_event_mode()
    if inputs is not None:
        inputs.set()
    _, changed = _iterate(instance, "at an event")
    instance.enter_continuous_time_mode()
    return changed


def _iterate(instance: FMUInstanceBase, when: str) -> tuple[Any, bool]:
    """Update the discrete states until the FMU needs no more; refuse a termination.

    Returns the last info and whether the continuous states' values changed on the way.
    """
    changed = False
    while True:
        info = instance.new_discrete_states()
        changed |= bool(info.valuesOfContinuousStatesChanged)
        if info.terminateSimulation:
            raise TerminateRequested(instance.name, when)
        if not info.newDiscreteStatesNeeded:
            return info, changed
