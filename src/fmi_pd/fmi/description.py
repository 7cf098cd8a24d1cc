"""One checked, cached read of an FMU's ``modelDescription.xml``.

Every part of fmi-pd that needs an FMU's variables, interfaces or structure reads them here:
:func:`read_description` runs the archive checks of :func:`~fmi_pd.fmi.archive.inspect_fmu`,
then fmpy's reader with its validation (the XML schema and the consistency checks), and wraps
whatever fmpy raises into one :class:`~fmi_pd.errors.InputError` line. The result is cached
per file (by path, size and modification time), so a run reads each description once.

The helpers below answer, in one place, what the variables of an FMU are, as the mapping,
the master, the probing and ``fmi-pd info`` ask it:

* :func:`elements`: every scalar the FMU has, by name: its scalar variables, and each element
  of an FMI 3.0 array variable as ``name[i]`` (``name[i,j]`` for a matrix; 1-based, row-major,
  as the structured naming convention of FMI writes them). An array's dimensions are fixed
  (``<Dimension start>``) or given by a structural parameter (its start value);
* :class:`Element`: one of them, with its variable, its position in the variable's values and
  its type (:data:`REAL_TYPES`, the other :data:`NUMERIC_TYPES`, or neither: String, Binary,
  Clock);
* :func:`state_names`, :func:`derivative_names`, :func:`n_states`: the continuous states,
  counted by their dimensions; :func:`n_event_indicators` likewise;
* :func:`aliases`: the names that are other names of one variable (FMI 2.0: the same value
  reference and type; FMI 3.0: ``<Alias>``), so that a result holds one column for them;
* :func:`interfaces` and :func:`provides_directional_derivatives`.
"""

from __future__ import annotations

import itertools
import math
import os
import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from fmpy import read_model_description
from fmpy.model_description import ModelDescription

from fmi_pd.errors import InputError
from fmi_pd.fmi.archive import FMUArchive, inspect_fmu

__all__ = ["read_description", "read_archive", "REAL_TYPES", "NUMERIC_TYPES", "Element",
           "is_real_scalar", "shape", "element_names", "elements", "find_element", "no_scalar",
           "state_names", "derivative_names", "n_states", "n_event_indicators", "aliases",
           "distinct", "interfaces", "provides_directional_derivatives", "parameter_values"]

#: The variable types the master computes with: FMI 2.0 ``Real``, FMI 3.0 ``Float64``.
REAL_TYPES = frozenset({"Real", "Float64"})

#: The variable types a result can record as numbers (Booleans as 0 and 1).
NUMERIC_TYPES = REAL_TYPES | frozenset({
    "Float32", "Integer", "Enumeration", "Boolean", "Int8", "UInt8", "Int16", "UInt16",
    "Int32", "UInt32", "Int64", "UInt64"})

#: The interfaces an FMU may declare: short name, element of the model description, and the
#: attribute fmpy reads it into.
INTERFACE_KINDS = (("ME", "ModelExchange", "modelExchange"),
                   ("CS", "CoSimulation", "coSimulation"),
                   ("SE", "ScheduledExecution", "scheduledExecution"))

_ELEMENT = re.compile(r"(.+)\[([0-9 ,]+)\]")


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


def parameter_values(md: ModelDescription) -> dict[str, float]:
    """The start values of the FMU's scalar numeric parameters, by name (Booleans, Strings
    and arrays aside): a plant's parameter values where a scenario sets none."""
    return {v.name: float(v.start) for v in md.modelVariables
            if v.causality == "parameter" and v.start is not None
            and v.type in NUMERIC_TYPES and v.type != "Boolean"
            and not getattr(v, "dimensions", None)}


@dataclass(frozen=True)
class Element:
    """One scalar of an FMU: a scalar variable, or one element of an FMI 3.0 array variable.

    Attributes
    ----------
    name : str
        ``x`` for a scalar, ``x[2]`` (``A[1,2]``) for an element of an array.
    variable : fmpy ModelVariable
        The variable it belongs to.
    index : int
        Its position in the variable's values (row-major; 0 for a scalar).
    size : int
        The number of values of the variable (1 for a scalar).
    """

    name: str
    variable: Any
    index: int = 0
    size: int = 1

    @property
    def type(self) -> str:
        return self.variable.type

    @property
    def causality(self) -> str:
        return self.variable.causality

    @property
    def variability(self) -> str:
        return self.variable.variability

    @property
    def value_reference(self) -> int:
        return self.variable.valueReference

    @property
    def is_real(self) -> bool:
        """A Real (FMI 2.0) or Float64 (FMI 3.0): what the master computes with."""
        return self.variable.type in REAL_TYPES

    @property
    def is_numeric(self) -> bool:
        """Of a type a result records as a number (:data:`NUMERIC_TYPES`)."""
        return self.variable.type in NUMERIC_TYPES

    @property
    def clocked(self) -> bool:
        """Whether it changes only at ticks of clocks (FMI 3.0), which the master has not."""
        return bool(getattr(self.variable, "clocks", None)) or self.variable.type == "Clock"


def shape(variable: Any) -> tuple[int, ...]:
    """The dimensions of `variable` (``()`` for a scalar): fixed ones, and those a structural
    parameter gives (its start value; fmi-pd does not change structural parameters)."""
    return tuple(int(d) for d in (getattr(variable, "shape", None) or ()))


def element_names(variable: Any) -> list[str]:
    """The names of the scalars of `variable`: its name, or ``name[i]`` for each element."""
    dims = shape(variable)
    if not dims:
        return [variable.name]
    return [f"{variable.name}[{','.join(map(str, index))}]"
            for index in itertools.product(*(range(1, d + 1) for d in dims))]


@lru_cache(maxsize=64)  # fmpy's descriptions compare and hash by identity
def _elements(md: ModelDescription) -> dict[str, Element]:
    found: dict[str, Element] = {}
    for variable in md.modelVariables:
        names = element_names(variable)
        for index, name in enumerate(names):
            found.setdefault(name, Element(name, variable, index, len(names)))
    return found


def elements(md: ModelDescription) -> dict[str, Element]:
    """Every scalar of the FMU by name, in the order of the model variables (array variables
    expanded into their elements, aliases included)."""
    return _elements(md)


def find_element(md: ModelDescription, name: str) -> Element | None:
    """The scalar called `name` (``x``, ``x[2]``, ``x[1, 2]``), or None if there is none."""
    table = _elements(md)
    found = table.get(name)
    if found is None:
        match = _ELEMENT.fullmatch(name)
        if match:
            found = table.get(f"{match[1]}[{','.join(match[2].replace(' ', '').split(','))}]")
    return found


def no_scalar(md: ModelDescription, name: str) -> str:
    """Why `name` is not a scalar of the FMU (:func:`find_element` found none), in words:
    ``has no variable 'x'``, or, for a whole array, ``'x' is an array of 2 elements: name
    them, x[1] .. x[2]``."""
    for variable in md.modelVariables:
        if variable.name == name and shape(variable):
            names = element_names(variable)
            return (f"{name!r} is an array of {len(names)} elements: name them, "
                    f"{names[0]} .. {names[-1]}")
    return f"has no variable {name!r}"


def _state_variable(unknown: Any) -> Any:
    return unknown.variable.derivative if unknown.variable.derivative is not None \
        else unknown.variable


def state_names(md: ModelDescription) -> list[str]:
    """The continuous states, in the order of the state vector (arrays element by element)."""
    return [name for d in md.derivatives for name in element_names(_state_variable(d))]


def derivative_names(md: ModelDescription) -> list[str]:
    """The derivatives of :func:`state_names`, in the same order."""
    return [name for d in md.derivatives for name in element_names(d.variable)]


def n_states(md: ModelDescription) -> int:
    """The number of continuous states, counted by their dimensions."""
    return sum(math.prod(shape(d.variable)) for d in md.derivatives)


def n_event_indicators(md: ModelDescription) -> int:
    """The number of event indicators (FMI 2.0 ``numberOfEventIndicators``; FMI 3.0 the
    ``<EventIndicator>`` elements, counted by their dimensions)."""
    if md.fmiVersion.startswith("2"):
        return int(md.numberOfEventIndicators or 0)
    return sum(math.prod(shape(u.variable)) for u in md.eventIndicators)


def _value_kind(variable: Any) -> str:
    # FMI 2.0 enumerations are read and written as Integers: one value-reference space
    return "Integer" if variable.type == "Enumeration" else variable.type


@lru_cache(maxsize=64)
def _aliases(md: ModelDescription) -> dict[str, str]:
    found: dict[str, str] = {}
    if md.fmiVersion.startswith("3"):
        for variable in md.modelVariables:
            if getattr(variable, "alias", None) is not None:
                found[variable.name] = variable.alias.name
        return found
    first: dict[tuple[str, int], str] = {}
    for variable in md.modelVariables:
        key = (_value_kind(variable), variable.valueReference)
        if key in first:
            found[variable.name] = first[key]
        else:
            first[key] = variable.name
    return found


def aliases(md: ModelDescription) -> dict[str, str]:
    """``{alias: name}``: each name that is another name of an earlier-declared variable
    (FMI 2.0: the same value reference and type; FMI 3.0: an ``<Alias>``)."""
    return _aliases(md)


def distinct(md: ModelDescription, names: list[str] | tuple[str, ...]) -> list[str]:
    """`names` without those that are aliases of an earlier one (one column per variable)."""
    alias_of = _aliases(md)
    seen, kept = set(), []
    for name in names:
        element = find_element(md, name)
        key = name
        if element is not None:
            base = alias_of.get(element.variable.name, element.variable.name)
            key = base + element.name[len(element.variable.name):]
        if key not in seen:
            seen.add(key)
            kept.append(name)
    return kept


def interfaces(md: ModelDescription) -> list[tuple[str, str, Any]]:
    """The interfaces `md` declares, as ``(short name, element name, fmpy's description)``:
    ``ME`` (Model Exchange), ``CS`` (Co-Simulation), ``SE`` (Scheduled Execution)."""
    return [(short, tag, getattr(md, attribute)) for short, tag, attribute in INTERFACE_KINDS
            if getattr(md, attribute, None) is not None]


def provides_directional_derivatives(fmu: str | Path, interface: str) -> bool:
    """Whether `interface` (``"ModelExchange"`` or ``"CoSimulation"``) of `fmu` provides
    directional derivatives, under either version's spelling (fmpy reads only FMI 2.0's)."""
    return read_archive(fmu).capability(interface, "providesDirectionalDerivative")
