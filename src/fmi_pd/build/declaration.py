"""The variable declaration of a plant model (``model.toml``): one source of truth per variable.

Everything the build generates (``modelDescription.xml``, the C struct and tables) is derived
from the :class:`ModelDeclaration` read here. Value references are the positions in
:attr:`ModelDeclaration.variables`: parameters (``solver_step`` last), inputs, each state
followed by its derivative, outputs.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from fmi_pd.errors import InputError
from fmi_pd.tables import REQUIRED, Table, load_toml

__all__ = ["Variable", "ModelDeclaration", "load_declaration", "SOLVER_STEP"]

#: Name of the parameter every plant gets: the fixed RK4 step of Co-Simulation.
SOLVER_STEP = "solver_step"

_KINDS = ("parameter", "input", "state", "derivative", "output")
_C_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_MODEL_KEYS = {"name", "description", "paper", "solver_step", "stop_time", "step_size"}
_TABLE_KEYS = {
    "parameter": {"name", "start", "min", "max", "unit", "description"},
    "input": {"name", "start", "min", "max", "unit", "description"},
    "state": {"name", "start", "unit", "description", "derivative_depends", "causality"},
    "output": {"name", "unit", "description", "depends"},
}


@dataclass(frozen=True)
class Variable:
    """One Real variable of a plant.

    Attributes
    ----------
    name : str
        FMI name; a derivative is named ``der(x)``.
    kind : str
        One of ``parameter``, ``input``, ``state``, ``derivative``, ``output``.
    value_reference : int
        Position in the declaration, used as FMI value reference and C table index.
    start : float or None
        Start value (None for calculated variables).
    depends : tuple of str
        For outputs and derivatives: the states and inputs they depend on.
    derivative_of : str or None
        For a derivative, the state it is the derivative of.
    causality : str
        FMI causality: ``parameter``, ``input``, ``output`` or ``local``.
    """

    name: str
    kind: str
    value_reference: int
    start: float | None = None
    min: float | None = None
    max: float | None = None
    unit: str | None = None
    description: str = ""
    depends: tuple[str, ...] = ()
    derivative_of: str | None = None
    causality: str = "local"

    @property
    def c_name(self) -> str:
        """The field of the C struct ``Variables`` (``der(x)`` becomes ``der_x``)."""
        return f"der_{self.derivative_of}" if self.derivative_of else self.name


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
    start = table.float("start", REQUIRED if kind != "output" else None)
    low, high = table.float("min", None), table.float("max", None)
    if low is not None and high is not None and low > high:
        raise table.error("min", f"{low} is greater than max {high}")
    for bound, ok in (("min", low is None or start is None or start >= low),
                      ("max", high is None or start is None or start <= high)):
        if not ok:
            raise table.error("start", f"{start} is outside its {bound}")
    causality = {"parameter": "parameter", "input": "input", "output": "output"}.get(kind, "local")
    if kind == "state":
        causality = table.str("causality", "output", ("output", "local"))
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
    for table in tables["parameter"]:
        add(_variable(table, "parameter", len(variables)))
    add(Variable(SOLVER_STEP, "parameter", len(variables), start=solver_step, min=0.0, unit="s",
                 description="fixed step of the RK4 integrator used by Co-Simulation doStep",
                 causality="parameter"))
    for table in tables["input"]:
        add(_variable(table, "input", len(variables)))
    for table in tables["state"]:
        state = _variable(table, "state", len(variables))
        add(state)
        add(Variable(f"der({state.name})", "derivative", len(variables),
                     unit=_derivative_unit(state.unit),
                     description=f"derivative of {state.name}",
                     depends=table.strings("derivative_depends"),
                     derivative_of=state.name))
    for table in tables["output"]:
        add(_variable(table, "output", len(variables)))

    names = [v.name for v in variables]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise InputError(f"{path}: variable {duplicates[0]!r} is declared twice")
    knowns = {v.name for v in variables if v.kind in ("state", "input")}
    for v in variables:
        for dep in v.depends:
            if dep not in knowns:
                raise InputError(
                    f"{path}: {v.name!r} depends on {dep!r}, which is not a state or input")

    return ModelDeclaration(
        name=name,
        description=model.str("description", name),
        paper=model.str("paper", ""),
        solver_step=solver_step,
        stop_time=model.float("stop_time", 1.0, positive=True),
        step_size=model.float("step_size", solver_step, positive=True),
        variables=tuple(variables),
        source=path,
    )
