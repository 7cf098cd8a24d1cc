"""From a scenario to its loop: the plant FMU, the reference, the blocks and their wiring.

:func:`build_loop` is the only place that turns a :class:`~fmi_pd.scenario.format.Scenario`
into a :class:`~fmi_pd.sim.Loop`: the plant (block ``plant``) from the ``[plant]`` mapping,
the reference (block ``ref``) from ``[reference]`` (eq. 19, Remark 1), each ``[blocks.NAME]``
from its ``type`` and keys, and the ``[connect]`` table.

A plant of several FMUs: ``[plant] ssp``
----------------------------------------
``ssp = "system.ssp"`` (instead of ``fmu``; an ``.ssp`` archive, a folder with its
``SystemStructure.ssd``, or an ``.ssd`` file, relative to the scenario) loads a plant made of
connected FMUs as a tool wrote it (OMSimulator, Dymola, System Composer, fmi-pd's
``export``), read by :func:`fmi_pd.export.ssp.read_ssp`, which refuses what it does not
support naming the element (nested systems, signal dictionaries, parameter mappings, ...).

* Each ``ssd:Component`` is a block of the loop named as the component (instead of one
  block ``plant``), connected as the SSP connects them; its start values are the SSP's
  parameter values for it, then the ``[plant]`` ``parameters`` and ``start`` for it.
* The names of ``[plant]`` (``u``, ``d``, ``y``, ``dy``, ``jacobian``, ``gravity``, the keys of
  ``parameters``, ``uncertain`` and ``start``) are ``"component.variable"``, split at the
  first dot (a variable name may contain dots: ``"edrive.inertia.J"``). In ``u``, ``d``,
  ``y``, ``dy`` a connector of the SSP's system may stand for the one component connector
  it is connected to.
* ``[connect]`` reaches the plant as before through ``plant.@u``, ``plant.@y``, ... and any
  other variable as ``component.variable``; results have the columns
  ``component.variable``.
* The design cannot probe a system of FMUs (F and f of eq. 1 come from one Model Exchange
  FMU), so with a ``[design]`` it states ``g`` and the checks state their bounds.

An SSP archive is extracted once per content under the process's extraction folder
(:func:`fmi_pd.fmi.extraction_root`).

Block tables
------------
The keys of a ``[blocks.NAME]`` table are the arguments of its block's constructor, and each is
checked against the constructor's signature and type hints before the block is made (a
number is finite, a matrix has equal rows, an expression of t parses, an unknown key is named
with the allowed ones); what the constructor itself refuses is reported the same way: one
line naming the file, the table and the key, never a traceback.
"""

from __future__ import annotations

import collections.abc
import inspect
import math
import os
import re
import shutil
import tempfile
import types
import typing
import zipfile
from dataclasses import replace
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence, Union

import numpy as np

from fmi_pd.blocks import (
    BLOCK_TYPES,
    Expression,
    GainSchedule,
    JacobianInverseGain,
    JacobianTransposeGain,
    ReferenceSignal,
)
from fmi_pd.build import builtin_fmu, builtin_models
from fmi_pd.design import (
    GainForm,
    bessel_reference,
    constant_form,
    diagonal_form,
    function_reference,
    identity_form,
    jacobian_inverse_form,
    jacobian_transpose_form,
    left_extended,
    spline_reference,
    time_scaled,
)
from fmi_pd.errors import InputError
from fmi_pd.export.ssp import SystemStructure, read_ssp, safe_extract
from fmi_pd.fmi import (
    content_hash,
    distinct,
    elements,
    extraction_root,
    read_description,
    state_names,
)
from fmi_pd.plant import PlantMapping, check_mapping
from fmi_pd.scenario.expressions import parse_expression
from fmi_pd.scenario.format import DesignSpec, ReferenceSpec, Scenario
from fmi_pd.sim import FMUBlock, Loop
from fmi_pd.tables import Table

__all__ = ["build_loop", "scenario_fmu", "fmu_blocks", "plant_fmu_path", "plant_fmus",
           "plant_system", "plant_columns", "point_starts", "make_reference", "spec_gain",
           "MAX_BLOCK_SIZE"]



def scenario_fmu(scenario: Scenario, name: str, where: str) -> Path:
    """An FMU a scenario names: a built-in plant (built on demand) or a file relative to the
    scenario; `where` (e.g. ``[plant] fmu``) names the key in the error."""
    if name in builtin_models():
        return builtin_fmu(name)
    path = scenario.resolve(name)
    if not path.is_file():
        raise InputError(f"{scenario.path} {where}: {name!r} is neither a built-in plant "
                         f"nor a file ({path} does not exist)")
    return path


def fmu_blocks(scenario: Scenario) -> dict[str, Path]:
    """The FMU of every ``[blocks.X] type = "FMU"``, by block name (see :func:`scenario_fmu`)."""
    found = {}
    for name, table in scenario.blocks.items():
        if table.get("type") == "FMU":
            fmu = table.get("fmu")
            if not isinstance(fmu, str):
                raise InputError(f"{scenario.path} [blocks.{name}] fmu: must name an FMU file "
                                 f"or a built-in plant")
            found[name] = scenario_fmu(scenario, fmu, f"[blocks.{name}] fmu")
    return found


def plant_fmu_path(scenario: Scenario) -> Path:
    """The plant's FMU (see :func:`scenario_fmu`); a plant of several FMUs has none."""
    if scenario.plant.ssp:
        raise InputError(f"{scenario.path} [plant] ssp: the plant is a system of FMUs, not one "
                         f"FMU")
    return scenario_fmu(scenario, scenario.plant.fmu, "[plant] fmu")


def _extracted_ssp(path: Path) -> Path:
    """The folder of the SSP archive `path` extracted, once per content (concurrent callers
    extract into folders of their own; the first rename wins)."""
    target = extraction_root() / f"ssp-{content_hash(path)}"
    if target.is_dir():
        return target
    partial = Path(tempfile.mkdtemp(prefix=f".{target.name[:20]}-", dir=target.parent))
    try:
        with zipfile.ZipFile(path) as archive:
            safe_extract(archive, partial)
        try:
            os.rename(partial, target)
        except OSError:  # another process was first
            if not target.is_dir():
                raise
            shutil.rmtree(partial, ignore_errors=True)
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    return target


def plant_system(scenario: Scenario) -> SystemStructure:
    """The system of a ``[plant] ssp``, each component's ``fmu`` a file (extracted)."""
    path = scenario.resolve(scenario.plant.ssp)
    if not path.exists():
        raise InputError(f"{scenario.path} [plant] ssp: {scenario.plant.ssp!r}: no such file "
                         f"or folder ({path})")
    system = read_ssp(path)  # checks it all; refusals name this file and the element
    if path.is_file() and zipfile.is_zipfile(path):
        located = {c.name: c.fmu for c in read_ssp(_extracted_ssp(path)).components}
        system = replace(system, components=tuple(replace(c, fmu=located[c.name])
                                                  for c in system.components))
    if system.parameters:
        name = next(iter(system.parameters))
        raise InputError(f"{path}: parameter {name!r} of the system's own connectors: not "
                         f"supported (bind values to components)")
    for component in system.components:
        if component.implementation not in ("any", "CoSimulation", "ModelExchange"):
            raise InputError(f"{path}: component {component.name!r}: implementation "
                             f"{component.implementation!r} is not supported")
        for key, value in component.parameters.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise InputError(f"{path}: component {component.name!r} parameter {key!r}: "
                                 f"{type(value).__name__} values are not supported (fmi-pd "
                                 f"sets Real values)")
    return system


def plant_fmus(scenario: Scenario) -> dict[str, Path]:
    """The plant's FMUs by block name: ``{"plant": fmu}``, or one per SSP component."""
    if scenario.plant.ssp:
        return {c.name: c.fmu for c in plant_system(scenario).components}
    return {"plant": plant_fmu_path(scenario)}


def _system_aliases(system: SystemStructure) -> dict[str, str]:
    """``connector -> "component.variable"`` for the system's own connectors that are
    connected to exactly one component connector."""
    ends: dict[str, list[str]] = {}
    for c in system.connections:
        if c.start_element is None and c.end_element is not None:
            ends.setdefault(c.start_connector, []).append(f"{c.end_element}.{c.end_connector}")
        elif c.end_element is None and c.start_element is not None:
            ends.setdefault(c.end_connector, []).append(
                f"{c.start_element}.{c.start_connector}")
    return {name: found[0] for name, found in ends.items() if len(found) == 1}


def _component_names(scenario: Scenario, system: SystemStructure
                     ) -> tuple[PlantMapping, dict[str, float]]:
    """The ``[plant]`` mapping and start values with every name as ``component.variable``
    (system connectors replaced by the component connectors they stand for), checked
    against the components' model descriptions."""
    plant, where = scenario.plant, scenario.plant.where
    components = [c.name for c in system.components]
    aliases = _system_aliases(system)

    def resolve(key: str, name: str, alias: bool) -> str:
        component, dot, variable = name.partition(".")
        if dot and variable and component in components:
            return name
        if alias and name in aliases:
            return aliases[name]
        raise InputError(f"{where} {key}: {name!r} is not 'component.variable' of the SSP "
                         f"(components: {', '.join(components)})"
                         + (" nor a connector of its system" if alias else ""))

    lists = {key: tuple(resolve(key, n, key in ("u", "d", "y", "dy"))
                        for n in getattr(plant, key))
             for key in ("u", "d", "y", "dy", "jacobian", "gravity")}
    named = {key: {resolve(key, n, False): v for n, v in getattr(plant, key).items()}
             for key in ("parameters", "uncertain")}
    start = {resolve("start", n, False): v for n, v in scenario.plant_start.items()}
    resolved = replace(plant, **lists, **named)
    for component in system.components:
        prefix = f"{component.name}."

        def mine(names):
            return tuple(n[len(prefix):] for n in names if n.startswith(prefix))

        part = PlantMapping(
            fmu=str(component.fmu), **{key: mine(getattr(resolved, key)) for key in lists},
            **{key: {n[len(prefix):]: v for n, v in getattr(resolved, key).items()
                     if n.startswith(prefix)} for key in named},
            where=f"{where} (SSP component {component.name!r})")
        check_mapping(part, read_description(component.fmu))
    return resolved, start


def plant_columns(scenario: Scenario, names: Sequence[str]) -> list[str]:
    """The result columns of the plant variables `names` of the ``[plant]`` lists:
    ``plant.<name>``, or ``component.variable`` for a plant of several FMUs."""
    if not scenario.plant.ssp:
        return [f"plant.{n}" for n in names]
    aliases = _system_aliases(plant_system(scenario))
    return [aliases.get(n, n) for n in names]


def _derivative(f: Callable[[np.ndarray], np.ndarray], h: float) -> Callable:
    return lambda t: (f(t + h) - f(t - h)) / (2.0 * h)


def make_reference(spec: ReferenceSpec, m: int):
    """The :class:`~fmi_pd.design.references.Reference` of a ``[reference]`` table."""
    if spec.kind == "expression":
        def channels(texts: Sequence[str]) -> Callable[[np.ndarray], np.ndarray]:
            exprs = [parse_expression(text) for text in texts]
            return lambda t: np.column_stack(
                [np.broadcast_to(np.asarray(e(t=t), dtype=float), np.shape(t)) for e in exprs])
        r = channels(spec.r)
        dr = channels(spec.dr) if spec.dr else _derivative(r, 1e-5)
        ddr = channels(spec.ddr) if spec.ddr else _derivative(dr, 1e-4)
        reference = function_reference(r, dr, ddr, m=m)
    elif spec.kind == "bessel":
        reference = bessel_reference(spec.times, np.array(spec.values), spec.omega_b)
    elif spec.kind == "spline":
        reference = spline_reference(spec.times, np.array(spec.values), spec.degree)
    else:
        value = np.array(spec.value)
        reference = function_reference(lambda t: np.tile(value, (len(t), 1)),
                                       lambda t: np.zeros((len(t), m)),
                                       lambda t: np.zeros((len(t), m)), m=m)
    if spec.time_scale != 1.0:
        reference = time_scaled(reference, spec.time_scale)
    if spec.left_extension > 0:
        reference = left_extended(reference, spec.left_extension,
                                  list(spec.left_start) if spec.left_start else None)
    return reference


def _gain(table: Table, G: Any, m: int):
    """A PD law's ``G`` from the scenario: a table ``{form, g, m}`` is a Jacobian gain
    schedule (eqs. 64, 65), a list of numbers a diagonal matrix, else as given."""
    if isinstance(G, Mapping):
        kinds = {"jacobian_transpose": JacobianTransposeGain,
                 "jacobian_inverse": JacobianInverseGain}
        gain = Table(G, table.file, f"{table.name}.G")
        gain.allow({"form", "g", "m"})
        return kinds[gain.str("form", choices=kinds)](
            gain.float("g"), m=gain.int("m", m, minimum=1, maximum=MAX_JACOBIAN_SIZE))
    if isinstance(G, list) and G and not isinstance(G[0], list):
        return np.diag(np.asarray(G, dtype=float))
    return G


def spec_gain(spec: DesignSpec, m: int) -> GainForm | None:
    """The gain ``g G0`` a ``[design]`` table states without probing the plant: its form
    (identity, diagonal, constant, or a Jacobian form) scaled by its ``g``; None when it gives
    no ``g`` or its form needs the plant (nominal or pseudo inverse)."""
    forms = {"identity": lambda: identity_form(m), "diagonal": lambda: diagonal_form(spec.weights),
             "constant": lambda: constant_form(np.array(spec.G0)),
             "jacobian_transpose": jacobian_transpose_form,
             "jacobian_inverse": jacobian_inverse_form}
    if spec.g is None or spec.form not in forms:
        return None
    return forms[spec.form]().scaled(spec.g)


def _designed_pd(table: Table, kwargs: dict[str, Any], scenario: Scenario,
                 gain: GainForm | None) -> dict[str, Any]:
    """A PD law's keys in a scenario with a ``[design]``: ``G`` and ``a`` come from there."""
    for key in ("G", "a"):
        if key in kwargs:
            raise table.error(key, "comes from [design] (form, g, a); do not restate it here")
    gain = gain if gain is not None else spec_gain(scenario.design, scenario.plant.m)
    if gain is None:
        raise table.error("G", "[design] gives no g and no design was run to find one")
    return {"G": gain, "a": scenario.design.a, **({} if "m" in kwargs else {"m": scenario.plant.m})}


# --------------------------------------------------- the keys of a [blocks.NAME] table --

#: The largest vector size (``m``, ``r``) of a block: more cannot be right.
MAX_BLOCK_SIZE = 1000
#: Largest m of a Jacobian gain: its J (m x m) comes in as m^2 inputs of the block.
MAX_JACOBIAN_SIZE = math.isqrt(MAX_BLOCK_SIZE)
_EXPRESSION = Callable[[float], float]  # given in a scenario as an expression of t
_VECTOR, _MATRIX = Sequence[float], Sequence[Sequence[float]]
_ARRAY = Union[float, _VECTOR, _MATRIX]  # a bare ``Sequence`` or an ``np.ndarray``


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) \
        and math.isfinite(value)


def _is_sequence(hint: Any) -> bool:
    return hint is Sequence or typing.get_origin(hint) in (collections.abc.Sequence, list, tuple)


def _accepts(value: Any, hint: Any) -> bool:
    """Whether the TOML `value` can be given for a constructor argument of type `hint`."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is Any:
        return True
    if origin in (Union, types.UnionType):
        return any(_accepts(value, arg) for arg in args)
    if hint is bool:
        return isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint is float:
        return _number(value)
    if hint in (str, Path):
        return isinstance(value, str)
    if hint is np.ndarray or (hint is Sequence and not args):
        return _accepts(value, _ARRAY)
    if hint is GainSchedule:  # a table {form, g, m}, made a Jacobian gain by _gain
        return isinstance(value, dict)
    if origin is tuple and args and args[-1] is not Ellipsis:
        return isinstance(value, list) and len(value) == len(args) and \
            all(_accepts(v, a) for v, a in zip(value, args))
    if _is_sequence(hint):
        if not isinstance(value, list):
            return False
        rows = {len(v) for v in value if isinstance(v, list)}
        return len(rows) <= 1 and all(_accepts(v, args[0] if args else Any) for v in value)
    if origin is collections.abc.Mapping:
        return isinstance(value, dict) and all(_accepts(v, args[1]) for v in value.values())
    return hint == _EXPRESSION and isinstance(value, str)


def _phrases(hint: Any) -> list[str]:
    """What :func:`_accepts` accepts for `hint`, in words."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (Union, types.UnionType):
        return [p for arg in args for p in _phrases(arg)]
    if hint is np.ndarray or (hint is Sequence and not args):
        return _phrases(_ARRAY)
    if hint == _MATRIX:
        return ["a matrix (equally long rows of finite numbers)"]
    if origin is tuple and args and args[-1] is not Ellipsis:
        return [f"a list of {len(args)} ({', '.join(_describe(a) for a in args)})"]
    if _is_sequence(hint):
        return [f"a list of {'strings' if args[0] is str else 'finite numbers'}"]
    if origin is collections.abc.Mapping:
        return [f"a table of name = {_describe(args[1])}"]
    if origin is collections.abc.Callable:
        return ["an expression of t (a string)" if hint == _EXPRESSION else
                "a function (it cannot be given in a scenario)"]
    return {bool: ["true or false"], int: ["an integer"], float: ["a finite number"],
            str: ["a string"], GainSchedule: ["a table {form, g, m}"]}.get(hint, [])


def _describe(hint: Any) -> str:
    phrases = list(dict.fromkeys(_phrases(hint)))
    return " or ".join([", ".join(phrases[:-1]), phrases[-1]] if len(phrases) > 1 else phrases)


def _in_range(table: Table, name: str) -> None:
    """Ranges of keys that mean the same in every block (each block checks its others)."""
    if name == "sample_time":
        table.float(name, positive=True)
    elif name in ("m", "r"):
        table.int(name, minimum=1, maximum=MAX_BLOCK_SIZE)
    elif name == "seed":
        table.int(name, minimum=0)


def _arguments(table: Table, cls: type, kwargs: Mapping[str, Any],
               supplied: Mapping[str, Any] | None = None, consumed: Sequence[str] = ()
               ) -> dict[str, Any]:
    """The constructor arguments of `cls` from a block table's `kwargs`, each checked against
    the type hint of ``cls.__init__`` (expressions of t parsed), with the factory's own
    `supplied` arguments added; `consumed` are keys of the table the factory read itself.

    Raises
    ------
    InputError
        ``file [blocks.NAME] key: ...`` for an unknown key, a value of the wrong type, out of
        range, or a missing argument.
    """
    supplied = dict(supplied or {})
    hints = typing.get_type_hints(cls.__init__)
    parameters = {name: p for name, p in list(inspect.signature(cls.__init__).parameters.items())[1:]
                  if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD) and name not in supplied}
    table.allow(["type", *consumed, *parameters])
    arguments = supplied
    for name, value in kwargs.items():
        hint = hints.get(name, Any)
        if not _accepts(value, hint):
            raise table.expected(name, _describe(hint), value)
        if name in table:
            _in_range(table, name)
        if isinstance(value, str) and _EXPRESSION in (hint, *typing.get_args(hint)):
            expr = _expression(table, name, value)
            value = lambda t, expr=expr: float(expr(t=t))  # noqa: E731
        arguments[name] = value
    for name, parameter in parameters.items():
        if parameter.default is parameter.empty and name not in arguments:
            raise table.error(name, f"missing ({_describe(hints.get(name, Any)) or 'a value'})")
    return arguments


def _expression(table: Table, key: str, text: str):
    """`text` parsed (:func:`parse_expression`), its errors naming the table and key."""
    try:
        return parse_expression(text)
    except InputError as exc:
        raise table.error(key, str(exc)) from None


def _block(name: str, table: Mapping[str, Any], scenario: Scenario,
           gain: GainForm | None = None):
    """The block of the table ``[blocks.NAME]``, every key checked (:func:`_arguments`)."""
    keys = Table(table, scenario.path, f"blocks.{name}")
    kwargs = {k: v for k, v in table.items() if k != "type"}
    kind = keys.str("type")
    if kind == "FMU":
        fmu = kwargs.pop("fmu", None)
        if not isinstance(fmu, str):
            raise keys.expected("fmu", "the name of an FMU file or of a built-in plant", fmu)
        path = scenario_fmu(scenario, fmu, f"[blocks.{name}] fmu")
        arguments = _arguments(keys, FMUBlock, kwargs, {"fmu": path}, ["fmu"])
        if "jacobian" in arguments:
            arguments["jacobian"] = tuple(arguments["jacobian"])
        return _construct(keys, FMUBlock, arguments)
    if kind == "Expression":
        texts = kwargs.pop("expr", None)
        texts = [texts] if isinstance(texts, str) else texts
        if not isinstance(texts, list) or not texts or \
                not all(isinstance(t, str) for t in texts):
            raise keys.expected("expr", "an expression of t or a list of them", texts)
        exprs = [_expression(keys, "expr", text) for text in texts]
        names = ["y"] if len(exprs) == 1 else [f"y{i + 1}" for i in range(len(exprs))]

        def function(t):  # numpy expressions: t a time or an array of times
            return np.stack([np.broadcast_to(np.asarray(e(t=t), dtype=float), np.shape(t))
                             for e in exprs])

        arguments = _arguments(keys, Expression, {"names": names, **kwargs},
                               {"function": function, "vectorized": True}, ["expr"])
        return _construct(keys, Expression, arguments)
    if kind not in BLOCK_TYPES:
        raise keys.error("type", f"unknown type {kind!r} (known: FMU, "
                                 f"{', '.join(sorted(BLOCK_TYPES))})")
    cls = BLOCK_TYPES[kind]
    supplied = _designed_pd(keys, kwargs, scenario, gain) \
        if kind == "PDLaw" and scenario.design is not None else {}
    arguments = _arguments(keys, cls, kwargs, supplied)
    if "G" in kwargs:
        arguments["G"] = _gain(keys, arguments["G"], arguments.get("m", scenario.plant.m))
    return _construct(keys, cls, arguments)


def _construct(table: Table, cls: type, kwargs: Mapping[str, Any]):
    """``cls(**kwargs)``; what the constructor refuses is one line naming the table."""
    try:
        return cls(**kwargs)
    except InputError as exc:
        raise table.error(None, str(exc)) from None
    except (ValueError, TypeError, ArithmeticError, LookupError) as exc:
        # the keys passed the type checks; the values do not fit together (shapes, sizes)
        message = re.sub(r"^.*__init__\(\) ", "", str(exc)) or type(exc).__name__
        raise table.error(None, f"{cls.__name__}: {' '.join(message.split())}") from None


_ROLES = ("u", "d", "y", "dy", "jacobian", "gravity")


def _expand(loop: Loop, scenario: Scenario, port: str, inputs: bool,
            roles: Mapping[str, Sequence[str]]) -> list[str]:
    """``block.port`` to port names: mapping lists (``plant.@y``: `roles`, the ports of
    each list of ``[plant]``) and vectors (``pd.e``)."""
    if "." not in port:
        raise InputError(f"{scenario.path} [connect]: {port!r} is not 'block.port'")
    block_name, name = port.split(".", 1)
    if name.startswith("@"):
        role = name[1:]
        names = roles.get(role) if block_name == "plant" else None
        if not names:
            raise InputError(f"{scenario.path} [connect]: {port!r}: @{role} is not a list of [plant]")
        return list(names)
    block = loop.blocks.get(block_name)
    if block is None:
        raise InputError(f"{scenario.path} [connect]: no block {block_name!r} "
                         f"(blocks: {', '.join(loop.blocks)})")
    ports = block.input_names if inputs else block.output_names
    if name in ports:
        return [port]
    vector = [p for p in ports if re.fullmatch(re.escape(name) + r"\d+", p)]
    if vector:
        return [f"{block_name}.{p}" for p in sorted(vector, key=lambda p: int(p[len(name):]))]
    array = [p for p in ports if re.fullmatch(re.escape(name) + r"\[[0-9,]+\]", p)]
    if array:  # the elements of an FMI 3.0 array, in their order
        return [f"{block_name}.{p}" for p in array]
    raise InputError(f"{scenario.path} [connect]: block {block_name!r} has no "
                     f"{'input' if inputs else 'output'} {name!r} ({', '.join(ports)})")


def _add_system(loop: Loop, scenario: Scenario) -> dict[str, list[str]]:
    """Add the components of a ``[plant] ssp`` as blocks, connected as the SSP connects
    them; returns the ports of each list of ``[plant]`` (``component.variable``)."""
    system = plant_system(scenario)
    mapping, start = _component_names(scenario, system)
    readable = [*mapping.y, *mapping.dy, *mapping.jacobian, *mapping.gravity]
    for component in system.components:
        if component.name == "ref" or component.name in scenario.blocks:
            taken = "[reference]" if component.name == "ref" else f"[blocks.{component.name}]"
            raise InputError(f"{system.source}: component {component.name!r}: the name is "
                             f"taken by {taken} of {scenario.path}")
        prefix = f"{component.name}."

        def mine(values: Mapping[str, float]) -> dict[str, float]:
            return {k[len(prefix):]: float(v) for k, v in values.items() if k.startswith(prefix)}

        md = read_description(component.fmu)
        outputs = [v.name for v in md.modelVariables if v.causality == "output"]
        outputs += [n[len(prefix):] for n in readable
                    if n.startswith(prefix) and n[len(prefix):] not in outputs]
        kind = {"CoSimulation": "CS", "ModelExchange": "ME"}.get(component.implementation,
                                                                 scenario.plant_kind)
        values = {**{k: float(v) for k, v in component.parameters.items()},
                  **mine(mapping.parameters), **mine(start)}
        loop.add(component.name, FMUBlock(component.fmu, kind, start=values, outputs=outputs,
                                          feedthrough=mapping.feedthrough))
    for c in system.connections:
        if c.start_element is None or c.end_element is None:
            continue  # the system's own connectors: aliases of the [plant] names
        start_port, end_port = f"{c.start_element}.{c.start_connector}", \
            f"{c.end_element}.{c.end_connector}"
        try:
            loop.connect(start_port, end_port)
        except InputError as exc:
            raise InputError(f"{system.source}: connection {start_port} -> {end_port}: {exc} "
                             f"(fmi-pd connects Real variables)") from None
    return {role: list(getattr(mapping, role)) for role in _ROLES}


def point_starts(scenario: Scenario, points: Sequence[Mapping[str, float]]
                 ) -> dict[str, list[dict[str, float]]]:
    """The start values particular to each of `points` (plant parameter values), by the block
    that takes them, for a lockstep batch (:meth:`~fmi_pd.sim.Loop.run_batch`): the block
    ``plant``, or for a ``[plant] ssp`` each component, a ``component.variable`` going to
    ``component``. A value of ``[plant] start`` wins, as in a single run."""
    values = [{k: float(v) for k, v in p.items() if k not in scenario.plant_start}
              for p in points]
    if not scenario.plant.ssp:
        return {"plant": values}
    starts: dict[str, list[dict[str, float]]] = {
        c.name: [{} for _ in points] for c in plant_system(scenario).components}
    for i, point in enumerate(values):
        for key, value in point.items():
            component, _, variable = key.partition(".")
            if component not in starts or not variable:
                raise InputError(f"{scenario.plant.where} uncertain: {key!r} is not "
                                 f"'component.variable' of the SSP "
                                 f"(components: {', '.join(starts)})")
            starts[component][i][variable] = value
    return starts


def _region_states(scenario: Scenario, md: Any) -> list[str]:
    """The states the design regions name: recorded, so that a run can be held against the
    region (:mod:`fmi_pd.scenario.hypotheses`)."""
    if scenario.design is None:
        return []
    tables = [scenario.design.region, *scenario.design.regions.values()]
    names = dict.fromkeys(k for table in tables for k in table if k not in ("t", "y", "dy"))
    states = set(state_names(md))
    return [n for n in names if n in states]


def build_loop(scenario: Scenario, gain: GainForm | None = None) -> Loop:
    """The :class:`~fmi_pd.sim.Loop` of a scenario (blocks ``plant``, ``ref`` and the rest).

    Parameters
    ----------
    scenario : Scenario
    gain : GainForm, optional
        The designed gain (:attr:`DesignReport.gain`) of the PD law in a scenario with a
        ``[design]``; by default the one the ``[design]`` table states (:func:`spec_gain`).
    """
    loop = Loop(step=scenario.step, integrator=scenario.integrator, master=scenario.master)
    plant = scenario.plant
    if plant.ssp:
        roles = _add_system(loop, scenario)
    else:
        fmu = plant_fmu_path(scenario)
        md = read_description(fmu)
        check_mapping(plant, md)
        # the plant's outputs: its Real output scalars, the variables the mapping reads and
        # those it records (of any type), an alias of another once; its other variables are
        # ignored
        named = [*plant.y, *plant.dy, *plant.jacobian, *plant.gravity, *plant.record,
                 *_region_states(scenario, md)]
        reals = [e.name for e in elements(md).values() if e.causality == "output" and e.is_real]
        kept = set(distinct(md, named + reals))  # a name the mapping uses wins over its aliases
        outputs = [n for n in reals if n in kept] + \
            [n for n in dict.fromkeys(named) if n in kept and n not in reals]
        start = {**plant.parameters, **scenario.plant_start}
        loop.add("plant", FMUBlock(fmu, scenario.plant_kind, start=start, outputs=outputs,
                                   feedthrough=plant.feedthrough))
        roles = {role: [f"plant.{n}" for n in getattr(plant, role)] for role in _ROLES}
    if scenario.reference is not None:
        loop.add("ref", ReferenceSignal(make_reference(scenario.reference, plant.m), plant.m))
    for name, table in scenario.blocks.items():
        block = _block(name, table, scenario, gain)
        try:
            loop.add(name, block)
        except InputError as exc:  # its ports: names that repeat, say
            raise InputError(f"{scenario.path} [blocks.{name}]: {exc}") from None
    for target, source in scenario.connect.items():
        targets = _expand(loop, scenario, target, True, roles)
        sources = [p for s in ([source] if isinstance(source, str) else source)
                   for p in _expand(loop, scenario, s, False, roles)]
        if len(sources) != len(targets):
            raise InputError(f"{scenario.path} [connect] {target!r}: {len(targets)} inputs but "
                             f"{len(sources)} sources")
        loop.connect(sources, targets)
    return loop


