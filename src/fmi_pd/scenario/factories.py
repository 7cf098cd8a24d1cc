"""From a scenario to its loop: the plant FMU, the reference, the blocks and their wiring.

:func:`build_loop` is the only place that turns a :class:`~fmi_pd.scenario.format.Scenario`
into a :class:`~fmi_pd.sim.Loop`: the plant (block ``plant``) from the ``[plant]`` mapping,
the reference (block ``ref``) from ``[reference]`` (eq. 19, Remark 1), each ``[blocks.NAME]``
from its ``type`` and keys, and the ``[connect]`` table.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from fmi_pd.blocks import (
    BLOCK_TYPES,
    Expression,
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
from fmi_pd.fmi import distinct, elements, read_description
from fmi_pd.plant import check_mapping
from fmi_pd.scenario.expressions import parse_expression
from fmi_pd.scenario.format import DesignSpec, ReferenceSpec, Scenario
from fmi_pd.sim import FMUBlock, Loop

__all__ = ["build_loop", "scenario_fmu", "plant_fmu_path", "make_reference", "spec_gain"]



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


def plant_fmu_path(scenario: Scenario) -> Path:
    """The plant's FMU (see :func:`scenario_fmu`)."""
    return scenario_fmu(scenario, scenario.plant.fmu, "[plant] fmu")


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


def _gain(where: str, G: Any, m: int):
    if isinstance(G, Mapping):
        form, g = G.get("form"), G.get("g")
        if not isinstance(g, (int, float)):
            raise InputError(f"{where} G: 'g' must be a number")
        kinds = {"jacobian_transpose": JacobianTransposeGain, "jacobian_inverse": JacobianInverseGain}
        if form not in kinds:
            raise InputError(f"{where} G: 'form' must be one of {', '.join(kinds)}")
        return kinds[form](float(g), m=int(G.get("m", m)))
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


def _designed_pd(where: str, kwargs: dict[str, Any], scenario: Scenario,
                 gain: GainForm | None) -> dict[str, Any]:
    """A PD law's keys in a scenario with a ``[design]``: ``G`` and ``a`` come from there."""
    for key in ("G", "a"):
        if key in kwargs:
            raise InputError(f"{where} {key}: comes from [design] (form, g, a); do not restate "
                             f"it here")
    gain = gain if gain is not None else spec_gain(scenario.design, scenario.plant.m)
    if gain is None:
        raise InputError(f"{where} G: [design] gives no g and no design was run to find one")
    return {**kwargs, "G": gain, "a": scenario.design.a, "m": kwargs.get("m", scenario.plant.m)}


def _block(name: str, table: Mapping[str, Any], scenario: Scenario,
           gain: GainForm | None = None):
    where = f"{scenario.path} [blocks.{name}]"
    kwargs = {k: v for k, v in table.items() if k != "type"}
    kind = table["type"]
    if kind == "PDLaw" and scenario.design is not None:
        kwargs = _designed_pd(where, kwargs, scenario, gain)
    if kind == "FMU":
        fmu = kwargs.pop("fmu", None)
        if not isinstance(fmu, str):
            raise InputError(f"{where}: 'fmu' must name an FMU file or a built-in plant")
        path = scenario_fmu(scenario, fmu, f"[blocks.{name}] fmu")
        if "jacobian" in kwargs:
            kwargs["jacobian"] = tuple(kwargs["jacobian"])
        return _construct(where, FMUBlock, {"fmu": path, **kwargs})
    if kind == "Expression":
        texts = kwargs.pop("expr", None)
        texts = [texts] if isinstance(texts, str) else texts
        if not isinstance(texts, list) or not texts:
            raise InputError(f"{where}: 'expr' must be an expression of t or a list of them")
        exprs = [parse_expression(text) for text in texts]
        names = kwargs.pop("names", ["y"] if len(exprs) == 1 else [f"y{i + 1}" for i in range(len(exprs))])
        single = len(exprs) == 1
        function = (lambda t: float(exprs[0](t=t))) if single else \
            (lambda t: [float(e(t=t)) for e in exprs])
        return _construct(where, Expression, {"function": function, "names": names, **kwargs})
    if kind not in BLOCK_TYPES:
        raise InputError(f"{where}: unknown type {kind!r} (known: FMU, "
                         f"{', '.join(sorted(BLOCK_TYPES))})")
    if "G" in kwargs and not isinstance(kwargs["G"], GainForm):
        kwargs["G"] = _gain(where, kwargs["G"], scenario.plant.m)
    if isinstance(kwargs.get("reference"), str):
        expr = parse_expression(kwargs["reference"])
        kwargs["reference"] = lambda t: float(expr(t=t))
    return _construct(where, BLOCK_TYPES[kind], kwargs)


def _construct(where: str, cls, kwargs: Mapping[str, Any]):
    try:
        return cls(**kwargs)
    except TypeError as exc:  # a key the block does not take
        message = re.sub(r"^.*__init__\(\) ", "", str(exc))
        raise InputError(f"{where}: {message}") from None


def _expand(loop: Loop, scenario: Scenario, port: str, inputs: bool) -> list[str]:
    """``block.port`` to port names: mapping lists (``plant.@y``) and vectors (``pd.e``)."""
    if "." not in port:
        raise InputError(f"{scenario.path} [connect]: {port!r} is not 'block.port'")
    block_name, name = port.split(".", 1)
    block = loop.blocks.get(block_name)
    if block is None:
        raise InputError(f"{scenario.path} [connect]: no block {block_name!r} "
                         f"(blocks: {', '.join(loop.blocks)})")
    if name.startswith("@"):
        role = name[1:]
        names = getattr(scenario.plant, role, None) if block_name == "plant" else None
        if not names:
            raise InputError(f"{scenario.path} [connect]: {port!r}: @{role} is not a list of [plant]")
        return [f"{block_name}.{n}" for n in names]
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


def build_loop(scenario: Scenario, gain: GainForm | None = None) -> Loop:
    """The :class:`~fmi_pd.sim.Loop` of a scenario (blocks ``plant``, ``ref`` and the rest).

    Parameters
    ----------
    scenario : Scenario
    gain : GainForm, optional
        The designed gain (:attr:`DesignReport.gain`) of the PD law in a scenario with a
        ``[design]``; by default the one the ``[design]`` table states (:func:`spec_gain`).
    """
    loop = Loop(step=scenario.step, integrator=scenario.integrator)
    plant = scenario.plant
    fmu = plant_fmu_path(scenario)
    md = read_description(fmu)
    check_mapping(plant, md)
    # the plant's outputs: its Real output scalars, the variables the mapping reads and those
    # it records (of any type), an alias of another once; its other variables are ignored
    named = [*plant.y, *plant.dy, *plant.jacobian, *plant.gravity, *plant.record]
    reals = [e.name for e in elements(md).values() if e.causality == "output" and e.is_real]
    kept = set(distinct(md, named + reals))  # a name the mapping uses wins over its aliases
    outputs = [n for n in reals if n in kept] + \
        [n for n in dict.fromkeys(named) if n in kept and n not in reals]
    start = {**plant.parameters, **scenario.plant_start}
    loop.add("plant", FMUBlock(fmu, scenario.plant_kind, start=start, outputs=outputs,
                               feedthrough=plant.feedthrough))
    if scenario.reference is not None:
        loop.add("ref", ReferenceSignal(make_reference(scenario.reference, plant.m), plant.m))
    for name, table in scenario.blocks.items():
        loop.add(name, _block(name, table, scenario, gain))
    for target, source in scenario.connect.items():
        targets = _expand(loop, scenario, target, inputs=True)
        sources = [p for s in ([source] if isinstance(source, str) else source)
                   for p in _expand(loop, scenario, s, inputs=False)]
        if len(sources) != len(targets):
            raise InputError(f"{scenario.path} [connect] {target!r}: {len(targets)} inputs but "
                             f"{len(sources)} sources")
        loop.connect(sources, targets)
    return loop


