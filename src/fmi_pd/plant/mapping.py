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

:func:`check_mapping` holds a mapping against the model description and names the first
variable that is missing or has the wrong causality or type; :func:`propose_mapping` drafts
one from a model description for the user to edit (``fmi-pd map``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Mapping

from fmpy.model_description import ModelDescription

from fmi_pd.errors import InputError
from fmi_pd.fmi import REAL_TYPES
from fmi_pd.tables import Table

__all__ = ["PlantMapping", "mapping_from_table", "check_mapping", "propose_mapping"]

# inputs that by their name are disturbances (d of eq. 1, an operator's force Fe of eq. 74)
_DISTURBANCE = re.compile(r"d\d*|dist\w*|disturbance\w*|Fe\d*|F_e\d*")
_KEYS = {"fmu", "ssp", "u", "d", "y", "dy", "jacobian", "gravity", "uncertain", "parameters",
         "feedthrough"}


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
                        feedthrough=feedthrough, where=table.where)


def _role(variable) -> str:
    article = "an" if variable.causality[0] in "aeiou" else "a"
    return f"{article} {variable.causality} ({variable.type})"


def check_mapping(mapping: PlantMapping, md: ModelDescription) -> None:
    """Raise an :class:`InputError` naming the first variable of `mapping` that `md` lacks
    or that has the wrong causality or type."""
    by_name = {v.name: v for v in md.modelVariables}
    where = mapping.where

    def get(key: str, name: str):
        if name not in by_name:
            raise InputError(f"{where} {key}: {md.modelName} has no variable {name!r}")
        variable = by_name[name]
        if variable.type not in REAL_TYPES:
            raise InputError(f"{where} {key}: {name!r} is {variable.type}, a Real (FMI 2.0) "
                             f"or Float64 (FMI 3.0) is needed")
        return variable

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
    both = set(mapping.u) & set(mapping.d)
    if both:
        raise InputError(f"{where}: {sorted(both)[0]!r} is both in u and in d")


# ------------------------------------------------------------------ proposal --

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


def propose_mapping(md: ModelDescription, fmu: str) -> str:
    """A draft ``[plant]`` table for `md`, as TOML text with comments for the user to edit."""
    reals = [v for v in md.modelVariables if v.type in REAL_TYPES]
    inputs = [v.name for v in reals if v.causality == "input" and v.variability == "continuous"]
    disturbances = [n for n in inputs if _DISTURBANCE.fullmatch(n)]
    inputs = [n for n in inputs if n not in disturbances]
    outputs = [v for v in reals if v.causality == "output"]
    states = [sv.derivative for sv in reals if sv.derivative is not None]
    pool = outputs or states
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
    params = [v for v in reals if v.causality == "parameter" and v.name != "solver_step"]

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
    lines.append("[plant.uncertain]  # name = [min, max]")
    for v in params:
        low, high = getattr(v, "min", None), getattr(v, "max", None)
        if low is not None and high is not None and float(low) < float(high):
            lines.append(f"{_toml_string(v.name)} = [{float(low)!r}, {float(high)!r}]")
        else:
            lines.append(f"# {_toml_string(v.name)} = [?, ?]  # start {v.start}")
    return "\n".join(lines) + "\n"
