"""Scenarios: one TOML file describes a control loop, its design and its checks.

A scenario names the plant FMU and how it maps onto eq. 1 (``[plant]``, see
:mod:`fmi_pd.plant.mapping`), the reference (``[reference]``), any further blocks of the loop
(``[blocks.NAME]``), how they connect (``[connect]``), the design of the gain and bounds
(``[design]``), the checks that gate CI (``[[check]]``) and the paper's values for the
report (``[paper]``)::

    [scenario]
    title = "Application 4, a = 5"
    paper = "eqs. 77-78, Figures 36-38"
    stop_time = 20.0
    step = 1e-3

    [plant]
    fmu = "ScalarTV"
    u = ["u"]
    y = ["y"]
    dy = ["dy"]

    [reference]
    kind = "bessel"
    times = [0, 1, 3, 6]
    values = [0, 0, 1, 1]
    omega_b = 3.0

    [blocks.pd]
    type = "PDLaw"
    a = 5.0
    G = 3.0

    [connect]
    "pd.r" = "ref.r"
    "pd.dr" = "ref.dr"
    "pd.y" = "plant.@y"      # @y, @dy, @u, @d, @jacobian, @gravity: the [plant] lists
    "pd.dy" = "plant.@dy"
    "plant.@u" = "pd.u"

    [[check]]
    signal = "pd.e"
    bound = "theorem2.e"     # or a number

Loading checks every key and type and names the first bad one (file, table, key);
:func:`load_scenario` returns a :class:`Scenario`, plain data that a worker process can
receive. Building and running the loop is :mod:`fmi_pd.scenario.runs`.
"""

from __future__ import annotations

import math
import re
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

from fmi_pd.errors import InputError
from fmi_pd.plant.mapping import PlantMapping, mapping_from_table

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["Scenario", "Check", "DesignSpec", "ReferenceSpec", "load_scenario",
           "scenario_from_dict", "CHECK_KINDS", "REFERENCE_KINDS", "DESIGN_FORMS"]

#: ``max``: max over time <= bound; ``final``: the last value <= bound; ``diverges``: the max
#: exceeds ``threshold`` (or the run stops); ``settles``: below ``threshold`` for good from a
#: time <= bound [s] (a settling time, Remark 4).
CHECK_KINDS = ("max", "final", "diverges", "settles")
REFERENCE_KINDS = ("expression", "bessel", "spline", "constant")
DESIGN_FORMS = ("identity", "diagonal", "jacobian_transpose", "jacobian_inverse", "constant",
                "nominal_inverse", "pseudo_inverse")
_TOP = {"scenario", "plant", "reference", "blocks", "connect", "design", "check", "paper"}
_SCENARIO = {"title", "paper", "stop_time", "step", "integrator", "seed", "description"}
_REFERENCE = {"kind", "r", "dr", "ddr", "times", "values", "omega_b", "degree", "value",
              "time_scale", "left_extension", "left_start"}
_DESIGN = {"form", "weights", "G0", "g", "a", "region", "samples", "seed", "rho_max", "n_rho",
           "compensation", "velocity_noise", "structure", "disturbance", "tf", "jacobian"}
# [paper] keys: the computed value each printed number is compared with in REPORT.md
_PAPER_KEY = re.compile(r"(max|final):[\w.@()]+|design:(g_min|g|rho1|rho2|e_bound|de_bound|t5|t50|"
                        r"a_breve|margin)|ratio:(max|final):[\w.@()]+/[\w-]+")
_CHECK = {"name", "signal", "kind", "bound", "after", "expect", "threshold"}


@dataclass(frozen=True)
class ReferenceSpec:
    """The ``[reference]`` table: ``r, dr, ddr`` of the loop (block ``ref``)."""

    kind: str
    r: tuple[str, ...] = ()
    dr: tuple[str, ...] = ()
    ddr: tuple[str, ...] = ()
    times: tuple[float, ...] = ()
    values: tuple = ()
    omega_b: float = 0.0
    degree: int = 3
    value: tuple[float, ...] = ()
    time_scale: float = 1.0
    left_extension: float = 0.0
    left_start: tuple[float, ...] = ()


@dataclass(frozen=True)
class DesignSpec:
    """The ``[design]`` table: the gain form of Remark 6 and the majorant of eq. 51."""

    form: str
    a: float
    weights: tuple[float, ...] = ()
    G0: tuple = ()
    g: float | None = None
    region: Mapping[str, Any] = field(default_factory=dict)
    samples: int = 512
    seed: int = 0
    rho_max: float = 100.0
    n_rho: int = 50
    compensation: str = "none"
    velocity_noise: float = 0.0
    structure: str = "vertex"
    disturbance: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    tf: float | None = None


@dataclass(frozen=True)
class Check:
    """One ``[[check]]``: a bound on the norm of some result columns."""

    name: str
    signal: tuple[str, ...]
    kind: str = "max"
    bound: float | str | None = None
    after: float = 0.0
    expect: str = "hold"
    threshold: float | None = None  # settles: the level to stay below


@dataclass(frozen=True)
class Scenario:
    """A loaded scenario: plain, picklable data (see the module docstring for the format)."""

    path: Path
    title: str
    paper: str
    stop_time: float
    step: float
    integrator: str
    seed: int
    plant: PlantMapping
    plant_kind: str
    plant_start: Mapping[str, float]
    reference: ReferenceSpec | None
    blocks: Mapping[str, Mapping[str, Any]]
    connect: Mapping[str, Any]
    design: DesignSpec | None
    checks: tuple[Check, ...]
    paper_values: Mapping[str, float]

    @property
    def name(self) -> str:
        return self.path.stem

    def with_parameters(self, values: Mapping[str, float]) -> Scenario:
        """The same scenario with some plant parameters set (a vertex of the box, say)."""
        parameters = {**self.plant.parameters, **values}
        return replace(self, plant=replace(self.plant, parameters=parameters))

    def resolve(self, relative: str) -> Path:
        """A path of the scenario, relative to the scenario file."""
        return (self.path.parent / relative).resolve()


# ------------------------------------------------------------------- helpers --

def _check_keys(where: str, table: Mapping, allowed: set[str]) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise InputError(f"{where}: unknown key '{unknown[0]}' (allowed: {', '.join(sorted(allowed))})")


def _table(where: str, data: Mapping, key: str, required: bool = False) -> Mapping:
    value = data.get(key)
    if value is None:
        if required:
            raise InputError(f"{where}: missing table [{key}]")
        return {}
    if not isinstance(value, Mapping):
        raise InputError(f"{where}: [{key}] must be a table")
    return value


def _float(where: str, table: Mapping, key: str, default: float | None = None,
           positive: bool = False) -> float:
    if key not in table:
        if default is None:
            raise InputError(f"{where}: missing key '{key}'")
        return default
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"{where}: '{key}' must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise InputError(f"{where}: '{key}' must be > 0, got {value!r}")
    return float(value)


def _int(where: str, table: Mapping, key: str, default: int) -> int:
    value = table.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int):
        raise InputError(f"{where}: '{key}' must be an integer, got {value!r}")
    return value


def _str(where: str, table: Mapping, key: str, default: str | None = None,
         choices: tuple[str, ...] | None = None) -> str:
    if key not in table:
        if default is None:
            raise InputError(f"{where}: missing key '{key}'")
        return default
    value = table[key]
    if not isinstance(value, str):
        raise InputError(f"{where}: '{key}' must be a string, got {value!r}")
    if choices and value not in choices:
        raise InputError(f"{where}: '{key}' must be one of {', '.join(choices)}, got {value!r}")
    return value


def _numbers(where: str, table: Mapping, key: str) -> tuple[float, ...]:
    value = table.get(key, [])
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = [value]
    if not isinstance(value, list) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        raise InputError(f"{where}: '{key}' must be a list of numbers")
    return tuple(float(v) for v in value)


def _strings(where: str, table: Mapping, key: str) -> tuple[str, ...]:
    value = table.get(key, [])
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise InputError(f"{where}: '{key}' must be a string or a list of strings")
    return tuple(value)


def _matrix(where: str, value: Any) -> tuple:
    if not isinstance(value, list) or not value:
        raise InputError(f"{where}: must be a non-empty list")
    rows = [row if isinstance(row, list) else [row] for row in value]
    for row in rows:
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in row):
            raise InputError(f"{where}: must hold numbers only")
    if len({len(row) for row in rows}) != 1:
        raise InputError(f"{where}: rows of different lengths")
    return tuple(tuple(float(v) for v in row) for row in rows)


# ------------------------------------------------------------------- tables --

def _reference(where: str, table: Mapping, m: int) -> ReferenceSpec:
    _check_keys(where, table, _REFERENCE)
    kind = _str(where, table, "kind", choices=REFERENCE_KINDS)
    spec: dict[str, Any] = {"kind": kind,
                            "time_scale": _float(where, table, "time_scale", 1.0, positive=True),
                            "left_extension": _float(where, table, "left_extension", 0.0)}
    if "left_start" in table:
        spec["left_start"] = _numbers(where, table, "left_start")
    if kind == "expression":
        for key in ("r", "dr", "ddr"):
            spec[key] = _strings(where, table, key)
            if spec[key] and len(spec[key]) != m:
                raise InputError(f"{where}: '{key}' has {len(spec[key])} expressions for m = {m}")
        if not spec["r"]:
            raise InputError(f"{where}: missing key 'r' (one expression of t per output)")
    elif kind in ("bessel", "spline"):
        spec["times"] = _numbers(where, table, "times")
        if len(spec["times"]) < 2 or any(b <= a for a, b in zip(spec["times"], spec["times"][1:])):
            raise InputError(f"{where}: 'times' must be at least 2 strictly increasing numbers")
        values = _matrix(f"{where} values", table.get("values"))
        if len(values) != len(spec["times"]) or len(values[0]) != m:
            raise InputError(f"{where}: 'values' must have {len(spec['times'])} rows of {m} "
                             f"(one per time, one column per output)")
        spec["values"] = values
        if kind == "bessel":
            spec["omega_b"] = _float(where, table, "omega_b", positive=True)
        else:
            spec["degree"] = _int(where, table, "degree", 3)
            if spec["degree"] not in (2, 3):
                raise InputError(f"{where}: 'degree' must be 2 or 3")
    else:
        spec["value"] = _numbers(where, table, "value")
        if len(spec["value"]) != m:
            raise InputError(f"{where}: 'value' must have {m} numbers")
    return ReferenceSpec(**spec)


def _design(where: str, table: Mapping) -> DesignSpec:
    _check_keys(where, table, _DESIGN)
    spec: dict[str, Any] = {
        "form": _str(where, table, "form", choices=DESIGN_FORMS),
        "a": _float(where, table, "a", positive=True),
        "samples": _int(where, table, "samples", 512),
        "seed": _int(where, table, "seed", 0),
        "rho_max": _float(where, table, "rho_max", 100.0, positive=True),
        "n_rho": _int(where, table, "n_rho", 50),
        "compensation": _str(where, table, "compensation", "none", ("none", "gravity")),
        "velocity_noise": _float(where, table, "velocity_noise", 0.0),
        "structure": _str(where, table, "structure", "vertex", ("vertex", "sampled")),
    }
    if "g" in table:
        spec["g"] = _float(where, table, "g")
    if "tf" in table:
        spec["tf"] = _float(where, table, "tf", positive=True)
    if spec["form"] == "diagonal":
        spec["weights"] = _numbers(where, table, "weights")
        if not spec["weights"]:
            raise InputError(f"{where}: form 'diagonal' needs 'weights'")
    if spec["form"] == "constant":
        spec["G0"] = _matrix(f"{where} G0", table.get("G0"))
    region = _table(where, table, "region")
    _check_keys(f"{where} region", region, {"t", "y", "dy"})
    spec["region"] = dict(region)
    disturbance = {}
    for name, bounds in dict(_table(where, table, "disturbance")).items():
        low, high = _numbers(f"{where} disturbance.{name}", {"b": bounds}, "b")
        disturbance[name] = (low, high)
    spec["disturbance"] = disturbance
    return DesignSpec(**spec)


def _check(where: str, table: Mapping, index: int) -> Check:
    _check_keys(where, table, _CHECK)
    bound = table.get("bound")
    if isinstance(bound, str):
        if bound not in ("theorem2.e", "theorem2.de"):
            raise InputError(f"{where}: 'bound' must be a number, 'theorem2.e' or 'theorem2.de'")
    elif bound is not None:
        bound = _float(where, table, "bound")
    kind = _str(where, table, "kind", "max", CHECK_KINDS)
    threshold = None
    if kind == "diverges":
        bound = _float(where, table, "threshold", 1e3, positive=True)
    elif bound is None:
        raise InputError(f"{where}: missing key 'bound'")
    elif kind == "settles":
        if "threshold" not in table:
            raise InputError(f"{where}: missing key 'threshold' (the level the signal must "
                             f"stay below, from a time <= 'bound' seconds)")
        threshold = _float(where, table, "threshold", positive=True)
        if isinstance(bound, str):
            raise InputError(f"{where}: 'bound' of a settles check is a time in seconds")
    elif "threshold" in table:
        raise InputError(f"{where}: 'threshold' is only for checks of kind 'diverges' or "
                         f"'settles'")
    signal = _strings(where, table, "signal")
    if not signal:
        raise InputError(f"{where}: missing key 'signal'")
    return Check(name=_str(where, table, "name", f"check {index + 1}"), signal=signal, kind=kind,
                 bound=bound, after=_float(where, table, "after", 0.0),
                 expect=_str(where, table, "expect", "hold", ("hold", "violate")),
                 threshold=threshold)


def scenario_from_dict(data: Mapping, path: Path) -> Scenario:
    """Validate parsed TOML `data` of the scenario file `path` into a :class:`Scenario`."""
    where = str(path)
    _check_keys(where, data, _TOP)
    head = _table(where, data, "scenario", required=True)
    _check_keys(f"{where} [scenario]", head, _SCENARIO)
    plant_table = dict(_table(where, data, "plant", required=True))
    kind = _str(f"{where} [plant]", plant_table, "kind", "CS", ("CS", "ME"))
    start = plant_table.pop("start", {})
    plant_table.pop("kind", None)
    if not isinstance(start, Mapping):
        raise InputError(f"{where} [plant]: 'start' must be a table of name = value")
    start = {k: _float(f"{where} [plant] start", start, k) for k in start}
    plant = mapping_from_table(plant_table, where=f"{where} [plant]")

    reference = None
    if "reference" in data:
        reference = _reference(f"{where} [reference]", _table(where, data, "reference"), plant.m)
    blocks = {}
    for name, table in dict(_table(where, data, "blocks")).items():
        if not isinstance(table, Mapping) or not isinstance(table.get("type"), str):
            raise InputError(f"{where} [blocks.{name}]: must be a table with a 'type'")
        if name in ("plant", "ref"):
            raise InputError(f"{where} [blocks.{name}]: the name is taken by [{'plant' if name == 'plant' else 'reference'}]")
        blocks[name] = dict(table)
    connect = dict(_table(where, data, "connect"))
    for target, source in connect.items():
        if not (isinstance(source, str) or (isinstance(source, list)
                                            and all(isinstance(s, str) for s in source))):
            raise InputError(f"{where} [connect] {target!r}: must be 'block.port' or a list of them")
    design = _design(f"{where} [design]", _table(where, data, "design")) if "design" in data else None
    check_tables = data.get("check", [])
    if not isinstance(check_tables, list):
        raise InputError(f"{where}: [[check]] must be an array of tables")
    checks = tuple(_check(f"{where} [[check]] #{i + 1}", t, i) for i, t in enumerate(check_tables))
    if any(isinstance(c.bound, str) for c in checks) and design is None:
        raise InputError(f"{where} [[check]]: a 'theorem2' bound needs a [design] table")
    paper = dict(_table(where, data, "paper"))
    for key in paper:
        if not _PAPER_KEY.fullmatch(key):
            raise InputError(f"{where} [paper]: key {key!r} is not 'max:COLUMN', 'final:COLUMN', "
                             f"'design:QUANTITY' or 'ratio:max:COLUMN/SCENARIO'")
    paper_values = {k: _float(f"{where} [paper]", paper, k) for k in paper}
    return Scenario(
        path=path, title=_str(f"{where} [scenario]", head, "title", path.stem),
        paper=_str(f"{where} [scenario]", head, "paper", ""),
        stop_time=_float(f"{where} [scenario]", head, "stop_time", positive=True),
        step=_float(f"{where} [scenario]", head, "step", positive=True),
        integrator=_str(f"{where} [scenario]", head, "integrator", "rk4", ("rk4", "euler")),
        seed=_int(f"{where} [scenario]", head, "seed", 0),
        plant=plant, plant_kind=kind, plant_start=start, reference=reference, blocks=blocks,
        connect=connect, design=design, checks=checks, paper_values=paper_values)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file (one-line :class:`InputError` naming the bad key)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such scenario file")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML: {exc}") from None
    return scenario_from_dict(data, path.resolve())
