"""How an FMU maps onto the plant form of eq. 1, ``y'' = F u + f``: the ``[plant]`` table.

A mapping names the FMU's control inputs ``u`` (the columns of F), disturbance inputs ``d``,
controlled outputs ``y`` and their rates ``dy``, optional Jacobian outputs (for G = g J^T or
g J^-1, Remark 6) and gravity torques (for compensation), the uncertain parameters with
their ranges, and the parameter values of a run. In TOML::

    [plant]
    fmu = "edrive_mass.fmu"      # relative to the scenario file, or a built-in plant name
    u = ["M_A"]
    y = ["phiA"]
    dy = ["wA"]
    [plant.uncertain]
    "inertia.J" = [0.0015, 0.0025]

A plant made of several connected FMUs is an SSP file instead of ``fmu``
(``ssp = "system.ssp"``, see :mod:`fmi_pd.scenario.factories`); its names are then
``"component.variable"`` (``u = ["emachine.U"]``, ``"edrive.inertia.J" = [...]``).

The roles take scalar Real variables (FMI 2.0 ``Real``, FMI 3.0 ``Float64``), an element of
an FMI 3.0 array as ``x[2]``; the FMU's other variables are ignored, except those ``record``
names: variables of any numeric type the run records as well (Integers, Booleans as 0 and
1; a String is skipped with a note).

:func:`check_mapping` holds a mapping against the model description and names the first
variable that is missing or has the wrong causality or type; :func:`propose_mapping` drafts
one from a model description for the user to edit (``fmi-pd map``), or, for an FMU that
cannot be a plant (no continuous Real input, or no Real output), a block that uses it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Mapping

from fmpy.model_description import ModelDescription

from fmi_pd.errors import InputError
from fmi_pd.fmi import elements, find_element, interfaces, no_scalar
from fmi_pd.tables import Table

__all__ = ["PlantMapping", "mapping_from_table", "check_mapping", "propose_mapping"]

# inputs that by their name are disturbances (d of eq. 1, an operator's force Fe of eq. 74)
_DISTURBANCE = re.compile(r"d\d*|dist\w*|disturbance\w*|Fe\d*|F_e\d*")
_KEYS = {"fmu", "ssp", "u", "d", "y", "dy", "jacobian", "gravity", "uncertain", "parameters",
         "feedthrough", "record"}


@dataclass(frozen=True)
class PlantMapping:
    """A plant FMU (or an SSP of several) and the roles of its variables in eq. 1."""

    fmu: str
    u: tuple[str, ...]
    y: tuple[str, ...]
    dy: tuple[str, ...]
    d: tuple[str, ...] = ()
    jacobian: tuple[str, ...] = ()
    gravity: tuple[str, ...] = ()
    uncertain: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    parameters: Mapping[str, float] = field(default_factory=dict)
    feedthrough: bool | None = None
    record: tuple[str, ...] = ()
    where: str = "[plant]"
    ssp: str = ""  # instead of fmu: an SSP file; the names are "component.variable"

    @property
    def m(self) -> int:
        """Number of controlled outputs (rows of F)."""
        return len(self.y)

    @property
    def r(self) -> int:
        """Number of control inputs (columns of F)."""
        return len(self.u)


def mapping_from_table(table: Table | Mapping, where: str = "[plant]") -> PlantMapping:
    """Read a ``[plant]`` table; errors name the file, the table and the key.

    Parameters
    ----------
    table : Table or mapping
        The table (a plain mapping is read as the table `where` of no file).
    """
    if not isinstance(table, Table):
        table = Table(table, "", where.strip("[]")) if isinstance(table, Mapping) else \
            Table(table, "", "plant")
    table.allow(_KEYS)
    if "fmu" in table and "ssp" in table:
        raise table.error("ssp", "give either fmu (one FMU) or ssp (a system of FMUs), not both")
    key = "ssp" if "ssp" in table else "fmu"
    table.str(key)
    if not table.get(key):
        raise table.error(key, "missing (an .fmu path or a built-in plant name, or ssp: an "
                               ".ssp file)")
    feedthrough = table.bool("feedthrough", None)
    u, y, dy = (table.strings(k) for k in ("u", "y", "dy"))
    if not u:
        raise table.error("u", "at least one control input is needed")
    if not y:
        raise table.error("y", "at least one controlled output is needed")
    if dy and len(dy) != len(y):
        raise table.error("dy", f"{len(dy)} rates for {len(y)} outputs y")
    jacobian = table.strings("jacobian")
    if jacobian and len(jacobian) != len(y) ** 2:
        raise table.error("jacobian", f"{len(jacobian)} names, {len(y) ** 2} needed "
                                      f"(m*m, row-major)")
    return PlantMapping(fmu=table.str("fmu", ""), ssp=table.str("ssp", ""), u=u, y=y, dy=dy,
                        d=table.strings("d"),
                        jacobian=jacobian, gravity=table.strings("gravity"),
                        uncertain=table.intervals_by_name("uncertain"),
                        parameters=table.numbers_by_name("parameters"),
                        feedthrough=feedthrough, record=table.strings("record"),
                        where=table.where)


def _role(variable) -> str:
    article = "an" if variable.causality[0] in "aeiou" else "a"
    return f"{article} {variable.causality} ({variable.type})"


def _scalar(md: ModelDescription, where: str, key: str, name: str):
    """The scalar `name` of `md` (a variable, or an element ``x[i]`` of an array)."""
    element = find_element(md, name)
    if element is None:
        why = no_scalar(md, name)
        raise InputError(f"{where} {key}: {md.modelName + ' ' if why.startswith('has') else ''}"
                         f"{why}")
    return element


def check_mapping(mapping: PlantMapping, md: ModelDescription) -> None:
    """Raise an :class:`InputError` naming the first variable of `mapping` that `md` lacks
    or that has the wrong causality or type."""
    where = mapping.where

    def get(key: str, name: str):
        element = _scalar(md, where, key, name)
        if not element.is_real:
            raise InputError(f"{where} {key}: {name!r} is {element.type}, a Real (FMI 2.0) "
                             f"or Float64 (FMI 3.0) is needed")
        if element.clocked:
            raise InputError(f"{where} {key}: {name!r} is clocked (FMI 3.0 clocks): the "
                             f"fixed-step master has no clocks")
        return element.variable

    for key in ("u", "d"):
        for name in getattr(mapping, key):
            variable = get(key, name)
            if variable.causality != "input":
                raise InputError(f"{where} {key}: {name!r} is {_role(variable)}, not an input")
    for key in ("y", "dy", "jacobian", "gravity"):
        for name in getattr(mapping, key):
            variable = get(key, name)
            if variable.causality not in ("output", "local"):
                raise InputError(f"{where} {key}: {name!r} is {_role(variable)}; "
                                 f"an output (or a local state) is needed")
    for key, names in (("uncertain", mapping.uncertain), ("parameters", mapping.parameters)):
        for name in names:
            variable = get(key, name)
            if variable.causality != "parameter" or variable.variability not in ("fixed", "tunable"):
                raise InputError(f"{where} {key}: {name!r} is {_role(variable)}, not a parameter")
    for name in mapping.record:  # any type: numbers are recorded, the others noted
        _scalar(md, where, "record", name)
    both = set(mapping.u) & set(mapping.d)
    if both:
        raise InputError(f"{where}: {sorted(both)[0]!r} is both in u and in d")


# ------------------------------------------------------------------ proposal --

def runnable_interfaces(md: ModelDescription) -> list[str]:
    """The interfaces of `md` fmi-pd runs: ``"ME"``, ``"CS"``."""
    return [short for short, _, _ in interfaces(md) if short in ("ME", "CS")]


def _rate_of(name: str, unit: str | None, candidates) -> object | None:
    """The candidate that is most plausibly d(name)/dt: by name, then by unit."""
    names = {f"d{name}", f"d_{name}", f"der({name})", f"{name}_dot", f"{name}dot"}
    for c in candidates:
        if c.name in names:
            return c
    if unit:
        rate_units = {f"{unit}/s", f"{unit}.s-1", f"{unit}/s"}
        matches = [c for c in candidates if _unit(c) in rate_units]
        if matches:
            def shared(c) -> int:
                a, b = name[::-1], c.name[::-1]  # longest common suffix (phiA ~ wA)
                return next((i for i, (x, z) in enumerate(zip(a, b)) if x != z), min(len(a), len(b)))
            return max(matches, key=shared)
    return None


def _unit(variable) -> str | None:
    return getattr(variable, "unit", None) or getattr(variable.declaredType, "unit", None)


def _toml_string(name: str) -> str:
    return name if re.fullmatch(r"[A-Za-z0-9_-]+", name) else f'"{name}"'


class _Scalar:
    """What the proposal needs of a scalar: its name and its variable's unit and type."""

    def __init__(self, element) -> None:
        self.name, self.variable = element.name, element.variable
        self.declaredType = element.variable.declaredType
        self.unit = getattr(element.variable, "unit", None)
        self.causality = element.causality


def _block_proposal(md: ModelDescription, fmu: str, why: list[str]) -> str:
    """A draft ``[blocks.NAME]`` table for an FMU that cannot be the plant (see `why`)."""
    runs = [short for short, _, _ in interfaces(md) if short in ("CS", "ME")]
    lines = [f"# Proposed by fmi-pd map from {md.modelName}: edit before use.",
             f"# {md.modelName} cannot be the plant of eq. 1 (y'' = F u + f): it has "
             f"{' and '.join(why)}."]
    if not runs:
        lines.append(f"# It offers only Scheduled Execution, which fmi-pd does not run: it cannot "
                     f"be a block either ('fmi-pd info {fmu}' describes it).")
        return "\n".join(lines) + "\n"
    scalars = [e for e in elements(md).values() if e.causality == "output"]
    numbers = [e.name for e in scalars if e.is_numeric]
    reals = [e.name for e in scalars if e.is_real]
    name = re.sub(r"[^a-z0-9_]", "_", md.modelName.lower()) or "fmu"
    lines += ["# It can be a block of the loop instead: a source of disturbances or reference",
              "# signals, a sensor, an actuator. Its Real outputs connect to other blocks' inputs;",
              "# the others are recorded as numbers (Booleans as 0 and 1).",
              f"[blocks.{name}]", 'type = "FMU"', f'fmu = "{fmu}"',
              f'kind = "{runs[-1]}"  # {" or ".join(runs)}']
    if numbers:
        lines.append("outputs = [" + ", ".join(f'"{n}"' for n in numbers) + "]")
    others = [e.name for e in scalars if not e.is_numeric]
    if others:
        lines.append(f"# not recordable (not numbers): {', '.join(others)}")
    if reals:
        lines += ["# [connect]", f'# "plant.d" = "{name}.{reals[0]}"  # e.g. as a disturbance']
    return "\n".join(lines) + "\n"


def propose_mapping(md: ModelDescription, fmu: str) -> str:
    """A draft ``[plant]`` table for `md`, as TOML text with comments for the user to edit;
    for an FMU that cannot be a plant (no continuous Real input, no Real output or state),
    a ``[blocks.NAME]`` table that uses it as a block instead, saying why."""
    scalars = [e for e in elements(md).values() if e.is_real and not e.clocked]
    reals = [_Scalar(e) for e in scalars]
    inputs = [e.name for e in scalars if e.causality == "input" and e.variability == "continuous"]
    disturbances = [n for n in inputs if _DISTURBANCE.fullmatch(n)]
    inputs = [n for n in inputs if n not in disturbances]
    outputs = [v for v in reals if v.causality == "output"]
    state_scalars = set()
    for v in md.modelVariables:
        if v.derivative is not None and v.derivative.type in ("Real", "Float64"):
            state_scalars.update(e.name for e in scalars if e.variable is v.derivative)
    states = [v for v in reals if v.name in state_scalars]
    pool = outputs or states
    why = []
    if not runnable_interfaces(md):
        why.append("no Model Exchange or Co-Simulation interface")
    else:
        if not inputs:
            why.append("no continuous Real input (u)")
        if not pool:
            why.append("no Real output or state (y)")
    if why:
        return _block_proposal(md, fmu, why)
    pairs, used = [], set()
    for variable in pool:
        if variable.name in used:
            continue
        rate = _rate_of(variable.name, _unit(variable), [c for c in pool if c is not variable
                                                          and c.name not in used])
        if rate is not None:
            pairs.append((variable.name, rate.name))
            used.update((variable.name, rate.name))
    jacobian = sorted(v.name for v in outputs if re.fullmatch(r"J\d\d", v.name))
    gravity = sorted(v.name for v in outputs if re.fullmatch(r"ug\d*", v.name))
    params = [v.variable for v in reals if v.causality == "parameter" and v.name != "solver_step"
              and v.name == v.variable.name]

    def quoted(names) -> str:
        return "[" + ", ".join(f'"{n}"' for n in names) + "]"

    # the plant's own states make the best y (a robot's joints, not its workspace pose)
    state_names = {s.name for s in states}
    first = [p for p in pairs if p[0] in state_names][: len(inputs)]
    first = first or pairs[: len(inputs)]
    lines = [f"# Proposed by fmi-pd map from {md.modelName}: edit before use.",
             "[plant]", f'fmu = "{fmu}"',
             f"u = {quoted(inputs)}  # control inputs (columns of F)",
             f"d = {quoted(disturbances)}  # disturbance inputs",
             f"y = {quoted(p[0] for p in first)}  # controlled outputs",
             f"dy = {quoted(p[1] for p in first)}  # their rates"]
    others = [p for p in pairs if p not in first]
    if others:
        lines.append("# other (output, rate) pairs: " + ", ".join(f"{a}/{b}" for a, b in others))
    if not pairs:
        lines.append("# no (output, rate) pair found by name or unit: fill in y and dy")
    if jacobian:
        lines.append(f"jacobian = {quoted(jacobian)}  # J = dy/dq, row-major")
    if gravity:
        lines.append(f"gravity = {quoted(gravity)}  # torques for gravity compensation")
    others = [e for e in elements(md).values() if e.causality == "output" and not e.is_real]
    recordable = [e.name for e in others if e.is_numeric]
    if recordable:
        lines.append(f"# record = {quoted(recordable)}  # its other outputs, as numbers")
    if len(recordable) < len(others):
        lines.append("# not recordable (not numbers): "
                     + ", ".join(e.name for e in others if not e.is_numeric))
    lines.append("[plant.uncertain]  # name = [min, max]")
    for v in params:
        low, high = getattr(v, "min", None), getattr(v, "max", None)
        if low is not None and high is not None and float(low) < float(high):
            lines.append(f"{_toml_string(v.name)} = [{float(low)!r}, {float(high)!r}]")
        else:
            lines.append(f"# {_toml_string(v.name)} = [?, ?]  # start {v.start}")
    return "\n".join(lines) + "\n"
