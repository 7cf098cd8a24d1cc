"""Low-level access to an FMU for the tests: fmpy's fmi2 classes with a logger that records."""

from __future__ import annotations

import ctypes
import shutil
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Model,
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2StepFinishedTYPE,
)

__all__ = ["open_fmu", "Opened"]

_libc = ctypes.CDLL(None)
_libc.calloc.restype = ctypes.c_void_p
_libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
_libc.free.argtypes = [ctypes.c_void_p]


class Opened:
    """An instantiated FMU, its value references by name, and the messages it logged."""

    def __init__(self, fmu, md, messages: list[str], callbacks) -> None:
        self.fmu = fmu
        self.md = md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.messages = messages
        self._callbacks = callbacks  # keep the ctypes callbacks alive

    @property
    def last_message(self) -> str:
        return self.messages[-1] if self.messages else ""


@contextmanager
def open_fmu(path: Path, kind: str = "CS", start: dict[str, float] | None = None,
             initialize: bool = True) -> Iterator[Opened]:
    """Instantiate `path` as ``"CS"`` or ``"ME"``, optionally set starts and initialize."""
    md = read_model_description(str(path))
    unzipped = extract(str(path))
    messages: list[str] = []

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
    fmu = cls(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=identifier,
              instanceName="test")
    fmu.instantiate(callbacks=callbacks)
    opened = Opened(fmu, md, messages, callbacks)
    try:
        if initialize:
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
            if start:
                fmu.setReal([opened.vr[k] for k in start], list(start.values()))
            fmu.exitInitializationMode()
            if kind == "ME":
                fmu.enterContinuousTimeMode()
        yield opened
    finally:
        fmu.freeInstance()
        fmu.freeLibrary()
        shutil.rmtree(unzipped, ignore_errors=True)
