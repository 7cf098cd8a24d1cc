"""Low-level access to an FMU for the tests: fmpy's classes with a logger that records.

:func:`open_fmu` opens an FMI 2.0 or 3.0 FMU (the version is read from the FMU) with fmpy's
``FMU2Slave``/``FMU2Model`` or ``FMU3Slave``/``FMU3Model``; :class:`Opened` gives the calls
whose names differ between the versions one name (``get_real`` is ``getReal`` or
``getFloat64``, ...), so that one test can drive both.
"""

from __future__ import annotations

import ctypes
import shutil
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator, Sequence

from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Model,
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Error,
    fmi2StepFinishedTYPE,
)
from fmpy.fmi3 import FMU3Model, FMU3Slave, fmi3Error

__all__ = ["open_fmu", "Opened"]

_libc = ctypes.CDLL(None)
_libc.calloc.restype = ctypes.c_void_p
_libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
_libc.free.argtypes = [ctypes.c_void_p]


class Opened:
    """An instantiated FMU, its value references by name, and the messages it logged."""

    def __init__(self, fmu, md, messages: list[str], callbacks=None) -> None:
        self.fmu = fmu
        self.md = md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.messages = messages
        self.version = md.fmiVersion
        #: The prefix of the C functions: ``"fmi2"`` or ``"fmi3"``.
        self.prefix = "fmi2" if self.version == "2.0" else "fmi3"
        #: The status ``fmi2Error`` or ``fmi3Error``.
        self.error = fmi2Error if self.version == "2.0" else fmi3Error
        self._callbacks = callbacks  # keep the ctypes callbacks alive

    @property
    def last_message(self) -> str:
        return self.messages[-1] if self.messages else ""

    # the calls that FMI 2.0 and 3.0 name differently
    def get_real(self, vrs: Sequence[int]) -> list[float]:
        """``getReal`` / ``getFloat64``."""
        return (self.fmu.getReal if self.version == "2.0" else self.fmu.getFloat64)(vrs)

    def set_real(self, vrs: Sequence[int], values: Sequence[float]) -> None:
        """``setReal`` / ``setFloat64``."""
        (self.fmu.setReal if self.version == "2.0" else self.fmu.setFloat64)(vrs, values)

    def get_state(self) -> Any:
        return (self.fmu.getFMUstate if self.version == "2.0" else self.fmu.getFMUState)()

    def set_state(self, state: Any) -> None:
        (self.fmu.setFMUstate if self.version == "2.0" else self.fmu.setFMUState)(state)

    def free_state(self, state: Any) -> None:
        (self.fmu.freeFMUstate if self.version == "2.0" else self.fmu.freeFMUState)(state)

    def serialize_state(self, state: Any) -> bytes:
        return (self.fmu.serializeFMUstate if self.version == "2.0"
                else self.fmu.serializeFMUState)(state)

    def deserialize_state(self, data: bytes) -> Any:
        return (self.fmu.deSerializeFMUstate if self.version == "2.0"
                else self.fmu.deserializeFMUState)(data)

    def c_function(self, name: str) -> Any:
        """The FMU's C function ``fmi2<name>`` / ``fmi3<name>`` straight from its library,
        bound or not by fmpy for this interface (call it with ``self.fmu.component`` first)."""
        return getattr(self.fmu.dll, self.prefix + name)


def _or_free(fmu, instantiate) -> None:
    """Instantiate, or unload the library when that fails (the caller sees the error)."""
    try:
        instantiate()
    except BaseException:
        fmu.freeLibrary()
        raise


def _instantiate2(md, unzipped: str, kind: str, token: str | None, messages: list[str]):
    def logger(env, name, status, category, message):
        messages.append(f"{category.decode()}: {message.decode()}")

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(lambda n, size: _libc.calloc(n, size))
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(lambda p: _libc.free(p))
    callbacks.stepFinished = fmi2StepFinishedTYPE()
    callbacks.componentEnvironment = None
    cls = FMU2Slave if kind == "CS" else FMU2Model
    identifier = (md.coSimulation if kind == "CS" else md.modelExchange).modelIdentifier
    fmu = cls(guid=token or md.guid, unzipDirectory=unzipped, modelIdentifier=identifier,
              instanceName="test")
    _or_free(fmu, lambda: fmu.instantiate(callbacks=callbacks))
    return fmu, callbacks


def _instantiate3(md, unzipped: str, kind: str, token: str | None, messages: list[str],
                  event_mode: bool):
    def logger(env, status, category, message):
        messages.append(f"{category.decode()}: {message.decode()}")

    cls = FMU3Slave if kind == "CS" else FMU3Model
    identifier = (md.coSimulation if kind == "CS" else md.modelExchange).modelIdentifier
    fmu = cls(guid=token or md.guid, unzipDirectory=unzipped, modelIdentifier=identifier,
              instanceName="test")
    if kind == "CS":
        _or_free(fmu, lambda: fmu.instantiate(logMessage=logger, eventModeUsed=event_mode))
    else:
        _or_free(fmu, lambda: fmu.instantiate(logMessage=logger))
    return fmu, None


@contextmanager
def open_fmu(path: Path, kind: str = "CS", start: dict[str, float] | None = None,
             initialize: bool = True, token: str | None = None,
             event_mode: bool = False) -> Iterator[Opened]:
    """Instantiate `path` as ``"CS"`` or ``"ME"``, optionally set starts and initialize.

    `token` replaces the GUID (FMI 2.0) or instantiation token (FMI 3.0) of the FMU;
    `event_mode` asks an FMI 3.0 Co-Simulation instance for Event Mode.
    """
    md = read_model_description(str(path))
    unzipped = extract(str(path))
    messages: list[str] = []
    try:
        if md.fmiVersion == "2.0":
            fmu, callbacks = _instantiate2(md, unzipped, kind, token, messages)
        else:
            fmu, callbacks = _instantiate3(md, unzipped, kind, token, messages, event_mode)
    except BaseException:
        shutil.rmtree(unzipped, ignore_errors=True)
        raise
    opened = Opened(fmu, md, messages, callbacks)
    try:
        if initialize:
            if opened.version == "2.0":
                fmu.setupExperiment(startTime=0.0)
                fmu.enterInitializationMode()
            else:
                fmu.enterInitializationMode(startTime=0.0)
            if start:
                opened.set_real([opened.vr[k] for k in start], list(start.values()))
            fmu.exitInitializationMode()
            if kind == "ME":
                if opened.version == "3.0":
                    fmu.updateDiscreteStates()
                fmu.enterContinuousTimeMode()
        yield opened
    finally:
        fmu.freeInstance()
        fmu.freeLibrary()
        shutil.rmtree(unzipped, ignore_errors=True)
