"""The variable declaration of a plant model (``model.toml``): one source of truth per variable.

Everything the build generates (``modelDescription.xml``, the C struct and tables) is derived
from the :class:`ModelDeclaration` read here. Variables come in the order: parameters
(``solver_step`` last), inputs, each state followed by its derivative, outputs. Each scalar
has a *slot* (its position in that order, counting the elements of an array state one by
one): a scalar's value reference in both FMI versions, and the C tables' index; an array
state is one FMI 3.0 array variable (value reference: its first slot) and, in FMI 2.0, one
scalar variable ``x[i]`` per element (value references: its slots).

Besides Reals, a model may declare Integer and Boolean outputs (variability discrete: they
may depend only on discrete inputs, which Model Exchange changes in event mode), discrete
inputs, array states, and a Real output whose becoming positive makes the FMU end the
simulation (``[model] terminate_when``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from fmi_pd.errors import InputError
from fmi_pd.tables import REQUIRED, Table, load_toml

__all__ = ["Variable", "ModelDeclaration", "load_declaration", "SOLVER_STEP", "TYPES"]

#: Name of the parameter every plant gets: the fixed RK4 step of Co-Simulation.
SOLVER_STEP = "solver_step"

_KINDS = ("parameter", "input", "state", "derivative", "output")
#: The types of the variables: Real (FMI 3.0 Float64), and Integer (Int32) and Boolean
#: outputs.
TYPES = ("Real", "Integer", "Boolean")
_C_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_MODEL_KEYS = {"name", "description", "paper", "solver_step", "stop_time", "step_size",
               "terminate_when"}
_TABLE_KEYS = {
    "parameter": {"name", "start", "min", "max", "unit", "description"},
    "input": {"name", "start", "min", "max", "unit", "description", "variability"},
    "state": {"name", "start", "unit", "description", "derivative_depends", "causality",
              "size"},
    "output": {"name", "unit", "description", "depends", "type"},
}


@dataclass(frozen=True)
class Variable:
    """One variable of a plant (a scalar, or an array state and its derivative).

    Attributes
    ----------
    name : str
        FMI name; a derivative is named ``der(x)``.
    kind : str
        One of ``parameter``, ``input``, ``state``, ``derivative``, ``output``.
    value_reference : int
        Its first slot (see the module): the FMI value reference and C table index.
    start : float, tuple of float, or None
        Start value (an array state: one per element; None for calculated variables).
    depends : tuple of str
        For outputs and derivatives: the states and inputs they depend on.
    derivative_of : str or None
        For a derivative, the state it is the derivative of.
    causality : str
        FMI causality: ``parameter``, ``input``, ``output`` or ``local``.
    type : str
        ``Real``, ``Integer`` or ``Boolean`` (:data:`TYPES`).
    variability : str
        ``fixed`` (parameters), ``continuous`` or ``discrete``.
    size : int
        The number of elements (1 for a scalar).
    """

    name: str
    kind: str
    value_reference: int
    start: float | tuple[float, ...] | None = None
    min: float | None = None
    max: float | None = None
    unit: str | None = None
    description: str = ""
    depends: tuple[str, ...] = ()
    derivative_of: str | None = None
    causality: str = "local"
    type: str = "Real"
    variability: str = "continuous"
    size: int = 1

    @property
    def c_name(self) -> str:
        """The field of the C struct ``Variables`` (``der(x)`` becomes ``der_x``)."""
        return f"der_{self.derivative_of}" if self.derivative_of else self.name

    @property
    def slots(self) -> range:
        """The slots of its elements."""
        return range(self.value_reference, self.value_reference + self.size)

    @property
    def element_names(self) -> list[str]:
        """The FMI 2.0 names of its elements: its name, or ``x[i]`` and ``der(x[i])``."""
        if self.size == 1:
            return [self.name]
        if self.derivative_of:
            return [f"der({self.derivative_of}[{i}])" for i in range(1, self.size + 1)]
        return [f"{self.name}[{i}]" for i in range(1, self.size + 1)]

    @property
    def starts(self) -> tuple[float, ...] | None:
        """The start value of each element (None for calculated variables)."""
        if self.start is None:
            return None
        return tuple(self.start) if isinstance(self.start, tuple) else (self.start,) * self.size


@dataclass(frozen=True)
class ModelDeclaration:
    """A plant model as declared in its ``model.toml``."""

    name: str
    description: str
    paper: str
    solver_step: float
    stop_time: float
    step_size: float
    variables: tuple[Variable, ...]
    source: Path = field(compare=False, default=Path("model.toml"))
    terminate_when: str | None = None

    @property
    def n_slots(self) -> int:
        """The number of scalars (the C side's ``N_VARIABLES``)."""
        return sum(v.size for v in self.variables)

    def by_name(self, name: str) -> Variable:
        """The variable called `name` (KeyError naming it if there is none)."""
        for variable in self.variables:
            if variable.name == name:
                return variable
        raise KeyError(f"{self.name} has no variable {name!r}")

    def of_kind(self, kind: str) -> tuple[Variable, ...]:
        """All variables of one kind, in value-reference order."""
        return tuple(v for v in self.variables if v.kind == kind)

    @property
    def states(self) -> tuple[Variable, ...]:
        return self.of_kind("state")

    @property
    def derivatives(self) -> tuple[Variable, ...]:
        return self.of_kind("derivative")


def _variable(table: Table, kind: str, vr: int) -> Variable:
    table.allow(_TABLE_KEYS[kind])
    name = table.str("name")
    if not _C_NAME.match(name):
        raise table.error("name", f"{name!r} must be a C identifier")
    table = Table(table.data, table.file, f"{table.name} ({name})")
    size = table.int("size", 1) if kind == "state" else 1
    if size < 1:
        raise table.error("size", f"must be >= 1, got {size}")
    if size > 1 and isinstance(table.get("start"), list):
        starts = table.floats("start")
        if len(starts) != size:
            raise table.error("start", f"{len(starts)} values for size {size}")
        start: float | tuple[float, ...] | None = tuple(starts)
    else:
        start = table.float("start", REQUIRED if kind != "output" else None)
    low, high = table.float("min", None), table.float("max", None)
    if low is not None and high is not None and low > high:
        raise table.error("min", f"{low} is greater than max {high}")
    values = start if isinstance(start, tuple) else (start,)
    for bound, ok in (("min", low is None or start is None or min(values) >= low),
                      ("max", high is None or start is None or max(values) <= high)):
        if not ok:
            raise table.error("start", f"{start} is outside its {bound}")
    causality = {"parameter": "parameter", "input": "input", "output": "output"}.get(kind, "local")
    if kind == "state":
        causality = table.str("causality", "output", ("output", "local"))
    kind_type = table.str("type", "Real", TYPES) if kind == "output" else "Real"
    variability = {"parameter": "fixed"}.get(kind, "continuous")
    if kind == "input":
        variability = table.str("variability", "continuous", ("continuous", "discrete"))
    if kind_type != "Real":  # FMI: only Reals are continuous
        variability = "discrete"
        for key in ("unit", "min", "max"):
            if table.get(key) is not None:
                raise table.error(key, f"a {kind_type} output has no {key}")
    return Variable(
        name=name,
        kind=kind,
        value_reference=vr,
        start=start,
        min=low,
        max=high,
        unit=table.str("unit", None),
        description=table.str("description", ""),
        depends=table.strings("depends") if kind == "output" else (name,) if kind == "state" else (),
        causality=causality,
        type=kind_type,
        variability=variability,
        size=size,
    )


def _derivative_unit(unit: str | None) -> str | None:
    """The unit of d/dt of a quantity in `unit` (``m`` -> ``m/s``, ``m/s`` -> ``m/s2``)."""
    if not unit:
        return "1/s"
    if unit.endswith("/s"):
        return unit + "2"
    return unit + "/s"


def load_declaration(path: str | Path) -> ModelDeclaration:
    """Read and check a ``model.toml``; errors name the file and the bad field.

    Parameters
    ----------
    path : str or Path
        The ``model.toml`` file, or the model folder that holds it.
    """
    path = Path(path)
    if path.is_dir():
        path = path / "model.toml"
    top = Table(load_toml(path), path)
    top.allow({"model", *_TABLE_KEYS})
    model = top.table("model", required=True)
    model.allow(_MODEL_KEYS)
    name = model.str("name")
    if name != path.parent.name:
        raise model.error("name", f"{name!r} must equal the folder name {path.parent.name!r}")
    solver_step = model.float("solver_step", positive=True)
    tables = {kind: top.tables(kind) for kind in _TABLE_KEYS}

    variables: list[Variable] = []
    add = variables.append

    def slot() -> int:  # the next free slot
        return sum(v.size for v in variables)

    for table in tables["parameter"]:
        add(_variable(table, "parameter", slot()))
    add(Variable(SOLVER_STEP, "parameter", slot(), start=solver_step, min=0.0, unit="s",
                 description="fixed step of the RK4 integrator used by Co-Simulation doStep",
                 causality="parameter", variability="fixed"))
    for table in tables["input"]:
        add(_variable(table, "input", slot()))
    for table in tables["state"]:
        state = _variable(table, "state", slot())
        add(state)
        add(Variable(f"der({state.name})", "derivative", slot(),
                     unit=_derivative_unit(state.unit),
                     description=f"derivative of {state.name}",
                     depends=table.strings("derivative_depends"),
                     derivative_of=state.name, size=state.size))
    for table in tables["output"]:
        add(_variable(table, "output", slot()))

    names = [v.name for v in variables]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise InputError(f"{path}: variable {duplicates[0]!r} is declared twice")
    knowns = {v.name for v in variables if v.kind in ("state", "input")}
    discrete = {v.name for v in variables if v.kind == "input" and v.variability == "discrete"}
    for v in variables:
        for dep in v.depends:
            if dep not in knowns:
                raise InputError(
                    f"{path}: {v.name!r} depends on {dep!r}, which is not a state or input")
        if v.type != "Real" and not set(v.depends) <= discrete:
            raise InputError(f"{path}: {v.type} output {v.name!r} depends on "
                             f"{sorted(set(v.depends) - discrete)[0]!r}: it is discrete, so it "
                             f"may depend only on discrete inputs (Model Exchange changes "
                             f"those in event mode)")
    terminate_when = model.str("terminate_when", None)
    if terminate_when is not None:
        target = next((v for v in variables if v.name == terminate_when), None)
        if target is None or target.kind != "output" or target.type != "Real":
            raise model.error("terminate_when", f"{terminate_when!r} must be a Real output "
                                                f"(the FMU ends the simulation when it is > 0)")

    return ModelDeclaration(
        name=name,
        description=model.str("description", name),
        paper=model.str("paper", ""),
        solver_step=solver_step,
        stop_time=model.float("stop_time", 1.0, positive=True),
        step_size=model.float("step_size", solver_step, positive=True),
        variables=tuple(variables),
        source=path,
        terminate_when=terminate_when,
    )
