"""One checked, cached read of an FMU's ``modelDescription.xml``.

Every part of fmi-pd that needs an FMU's variables, interfaces or structure reads them here:
:func:`read_description` runs the archive checks of :func:`~fmi_pd.fmi.archive.inspect_fmu`,
then fmpy's reader with its validation (the XML schema and the consistency checks), and wraps
whatever fmpy raises into one :class:`~fmi_pd.errors.InputError` line. The result is cached
per file (by path, size and modification time), so a run reads each description once.

The helpers below answer the questions the mapping, the master and the probing ask of a
description, in one place: the scalar Real variables (FMI 2.0 ``Real``, FMI 3.0 ``Float64``),
the continuous states, and whether an interface provides directional derivatives.
"""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path
from typing import Any

from fmpy import read_model_description
from fmpy.model_description import ModelDescription

from fmi_pd.errors import InputError
from fmi_pd.fmi.archive import FMUArchive, inspect_fmu

__all__ = ["read_description", "read_archive", "REAL_TYPES", "is_real_scalar",
           "state_names", "provides_directional_derivatives"]

#: The variable types read as numbers: FMI 2.0 ``Real``, FMI 3.0 ``Float64``.
REAL_TYPES = frozenset({"Real", "Float64"})


def _key(fmu: str | Path) -> tuple[str, int, int]:
    path = Path(fmu)
    try:
        stat = path.stat()
    except OSError:
        raise InputError(f"{path}: no such FMU file") from None
    return os.path.realpath(path), stat.st_size, stat.st_mtime_ns


@lru_cache(maxsize=64)
def _archive(real_path: str, size: int, mtime: int, shown: str) -> FMUArchive:
    return inspect_fmu(shown)


@lru_cache(maxsize=64)
def _description(real_path: str, size: int, mtime: int, shown: str) -> ModelDescription:
    _archive(real_path, size, mtime, shown)  # the archive checks come first
    try:
        return read_model_description(real_path, validate=True)
    except Exception as exc:  # fmpy raises many kinds; the user needs one line
        text = " ".join(str(exc).split()) or type(exc).__name__
        raise InputError(f"{shown}: invalid modelDescription.xml: {text[:300]}") from None


def read_archive(fmu: str | Path) -> FMUArchive:
    """What the FMU's archive holds (:func:`~fmi_pd.fmi.archive.inspect_fmu`), cached."""
    return _archive(*_key(fmu), str(fmu))


def read_description(fmu: str | Path) -> ModelDescription:
    """The validated model description of `fmu`, read once per file.

    Raises
    ------
    InputError
        A file that is not an FMU, fails the archive checks, or whose description fmpy's
        validation rejects.
    """
    return _description(*_key(fmu), str(fmu))


def is_real_scalar(variable: Any) -> bool:
    """Whether `variable` is a scalar ``Real`` (FMI 2.0) or ``Float64`` (FMI 3.0)."""
    return variable.type in REAL_TYPES and not getattr(variable, "dimensions", None)


def state_names(md: ModelDescription) -> list[str]:
    """The continuous states, in the order of the state vector."""
    return [d.variable.derivative.name if d.variable.derivative is not None
            else d.variable.name for d in md.derivatives]


def provides_directional_derivatives(fmu: str | Path, interface: str) -> bool:
    """Whether `interface` (``"ModelExchange"`` or ``"CoSimulation"``) of `fmu` provides
    directional derivatives, under either version's spelling (fmpy reads only FMI 2.0's)."""
    return read_archive(fmu).capability(interface, "providesDirectionalDerivative")
