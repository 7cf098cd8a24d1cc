"""The variable declaration of a plant model (``model.toml``): one source of truth per variable.

Everything the build generates (``modelDescription.xml``, the C struct and tables) is derived
from the :class:`ModelDeclaration` read here. Value references are the positions in
:attr:`ModelDeclaration.variables`: parameters (``solver_step`` last), inputs, each state
followed by its derivative, outputs.
"""

from __future__ import annotations

import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

from fmi_pd.errors import InputError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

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


def _number(where: str, table: dict, key: str, required: bool = False) -> float | None:
    if key not in table:
        if required:
            raise InputError(f"{where}: missing field '{key}'")
        return None
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"{where}: field '{key}' must be a finite number, got {value!r}")
    return float(value)


def _text(where: str, table: dict, key: str, required: bool = False) -> str | None:
    if key not in table:
        if required:
            raise InputError(f"{where}: missing field '{key}'")
        return None
    value = table[key]
    if not isinstance(value, str):
        raise InputError(f"{where}: field '{key}' must be a string, got {value!r}")
    return value


def _names(where: str, table: dict, key: str) -> tuple[str, ...]:
    value = table.get(key, [])
    if not isinstance(value, list) or not all(isinstance(x, str) for x in value):
        raise InputError(f"{where}: field '{key}' must be a list of variable names")
    return tuple(value)


def _check_keys(where: str, table: dict, allowed: set[str]) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise InputError(f"{where}: unknown field '{unknown[0]}' (allowed: {', '.join(sorted(allowed))})")


def _variable(where: str, table: dict, kind: str, vr: int) -> Variable:
    if not isinstance(table, dict):
        raise InputError(f"{where}: must be a table")
    _check_keys(where, table, _TABLE_KEYS[kind])
    name = _text(where, table, "name", required=True)
    if not _C_NAME.match(name):
        raise InputError(f"{where}: name {name!r} must be a C identifier")
    where = f"{where} ({name})"
    start = _number(where, table, "start", required=kind != "output")
    low, high = _number(where, table, "min"), _number(where, table, "max")
    if low is not None and high is not None and low > high:
        raise InputError(f"{where}: min {low} is greater than max {high}")
    for bound, ok in (("min", low is None or start is None or start >= low),
                      ("max", high is None or start is None or start <= high)):
        if not ok:
            raise InputError(f"{where}: start {start} is outside its {bound}")
    causality = {"parameter": "parameter", "input": "input", "output": "output"}.get(kind, "local")
    if kind == "state":
        causality = _text(where, table, "causality") or "output"
        if causality not in ("output", "local"):
            raise InputError(f"{where}: causality must be 'output' or 'local', got {causality!r}")
    return Variable(
        name=name,
        kind=kind,
        value_reference=vr,
        start=start,
        min=low,
        max=high,
        unit=_text(where, table, "unit"),
        description=_text(where, table, "description") or "",
        depends=_names(where, table, "depends") if kind == "output" else (name,) if kind == "state" else (),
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
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: {exc}") from None
    _check_keys(str(path), data, {"model", *_TABLE_KEYS})
    model = data.get("model")
    if not isinstance(model, dict):
        raise InputError(f"{path}: missing table [model]")
    where = f"{path} [model]"
    _check_keys(where, model, _MODEL_KEYS)
    name = _text(where, model, "name", required=True)
    if name != path.parent.name:
        raise InputError(f"{where}: name {name!r} must equal the folder name {path.parent.name!r}")
    solver_step = _number(where, model, "solver_step", required=True)
    if solver_step <= 0:
        raise InputError(f"{where}: solver_step must be > 0")

    tables = {kind: data.get(kind, []) for kind in _TABLE_KEYS}
    for kind, entries in tables.items():
        if not isinstance(entries, list):
            raise InputError(f"{path}: [[{kind}]] must be an array of tables")

    variables: list[Variable] = []
    add = variables.append
    for i, table in enumerate(tables["parameter"]):
        add(_variable(f"{path} [[parameter]] #{i + 1}", table, "parameter", len(variables)))
    add(Variable(SOLVER_STEP, "parameter", len(variables), start=solver_step, min=0.0, unit="s",
                 description="fixed step of the RK4 integrator used by Co-Simulation doStep",
                 causality="parameter"))
    for i, table in enumerate(tables["input"]):
        add(_variable(f"{path} [[input]] #{i + 1}", table, "input", len(variables)))
    for i, table in enumerate(tables["state"]):
        where_state = f"{path} [[state]] #{i + 1}"
        state = _variable(where_state, table, "state", len(variables))
        add(state)
        add(Variable(f"der({state.name})", "derivative", len(variables),
                     unit=_derivative_unit(state.unit),
                     description=f"derivative of {state.name}",
                     depends=_names(where_state, table, "derivative_depends"),
                     derivative_of=state.name))
    for i, table in enumerate(tables["output"]):
        add(_variable(f"{path} [[output]] #{i + 1}", table, "output", len(variables)))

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
        description=_text(where, model, "description") or name,
        paper=_text(where, model, "paper") or "",
        solver_step=solver_step,
        stop_time=_number(where, model, "stop_time") or 1.0,
        step_size=_number(where, model, "step_size") or solver_step,
        variables=tuple(variables),
        source=path,
    )
