"""Run a scenario: build its loop, simulate, hold the result against its checks.

:func:`run_scenario` is a pure function of ``(scenario, overrides)``: it builds everything it
needs from the scenario file, so sweeps over the parameter box can run it in worker
processes (:func:`run_box`). A plant that fails mid-run does not lose the rows computed so
far: they are in :attr:`RunResult.result` with the error in :attr:`RunResult.error`.
"""

from __future__ import annotations

import math
import os
import re
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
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
from fmi_pd.sim import FMUBlock, Loop, SimulationError
from fmi_pd.design import (
    bessel_reference,
    function_reference,
    left_extended,
    spline_reference,
    time_scaled,
)
from fmi_pd.errors import FmiPdError, InputError
from fmi_pd.scenario.expressions import parse_expression
from fmi_pd.build import builtin_fmu, builtin_models
from fmi_pd.scenario.format import Check, ReferenceSpec, Scenario, load_scenario

__all__ = ["RunResult", "CheckOutcome", "run_scenario", "run_box", "build_loop",
           "plant_fmu_path", "scenario_fmu", "make_reference", "evaluate_checks", "settling_time",
           "signal_norm"]


@dataclass(frozen=True)
class CheckOutcome:
    """A check held against one run."""

    name: str
    kind: str
    value: float
    bound: float
    expect: str
    passed: bool
    time: float  # where the value occurred
    threshold: float | None = None  # settles: the level

    def describe(self) -> str:
        verdict = "PASS" if self.passed else "FAIL"
        expected = "" if self.expect == "hold" else " (expected to be violated)"
        if self.kind == "settles":
            when = f"from t = {self.value:.4g}" if math.isfinite(self.value) else \
                "not within the run"
            return (f"{verdict} {self.name}: below {self.threshold:.4g} for good {when}; "
                    f"needs from t <= {self.bound:.4g}{expected}")
        relation = {"max": "max", "final": "final", "diverges": "max"}[self.kind]
        want = "exceeds" if self.kind == "diverges" else "<="
        return (f"{verdict} {self.name}: {relation} = {self.value:.4g} at t = {self.time:.4g}; "
                f"needs {want} {self.bound:.4g}{expected}")


@dataclass(frozen=True)
class RunResult:
    """One simulation of a scenario."""

    scenario: str
    parameters: Mapping[str, float]
    result: np.ndarray
    checks: tuple[CheckOutcome, ...]
    error: str | None = None
    bounds: Mapping[str, float] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)


# ------------------------------------------------------------------ building --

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


def _block(name: str, table: Mapping[str, Any], scenario: Scenario):
    where = f"{scenario.path} [blocks.{name}]"
    kwargs = {k: v for k, v in table.items() if k != "type"}
    kind = table["type"]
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
    if "G" in kwargs:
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
    raise InputError(f"{scenario.path} [connect]: block {block_name!r} has no "
                     f"{'input' if inputs else 'output'} {name!r} ({', '.join(ports)})")


def build_loop(scenario: Scenario) -> Loop:
    """The :class:`~fmi_pd.sim.Loop` of a scenario (blocks ``plant``, ``ref`` and the rest)."""
    loop = Loop(step=scenario.step, integrator=scenario.integrator)
    plant = scenario.plant
    readable = [*plant.y, *plant.dy, *plant.jacobian, *plant.gravity]
    fmu = plant_fmu_path(scenario)
    from fmi_pd.fmi import read_description
    from fmi_pd.plant.mapping import check_mapping

    md = read_description(fmu)
    check_mapping(plant, md)
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    outputs += [n for n in readable if n not in outputs]
    start = {**plant.parameters, **scenario.plant_start}
    loop.add("plant", FMUBlock(fmu, scenario.plant_kind, start=start, outputs=outputs,
                               feedthrough=plant.feedthrough))
    if scenario.reference is not None:
        loop.add("ref", ReferenceSignal(make_reference(scenario.reference, plant.m), plant.m))
    for name, table in scenario.blocks.items():
        loop.add(name, _block(name, table, scenario))
    for target, source in scenario.connect.items():
        targets = _expand(loop, scenario, target, inputs=True)
        sources = [p for s in ([source] if isinstance(source, str) else source)
                   for p in _expand(loop, scenario, s, inputs=False)]
        if len(sources) != len(targets):
            raise InputError(f"{scenario.path} [connect] {target!r}: {len(targets)} inputs but "
                             f"{len(sources)} sources")
        loop.connect(sources, targets)
    return loop


# ------------------------------------------------------------------ checking --

def _columns(result: np.ndarray, scenario: Scenario, signal: Sequence[str]) -> list[str]:
    names = result.dtype.names
    columns = []
    for s in signal:
        if s in names:
            columns.append(s)
            continue
        vector = sorted((n for n in names if re.fullmatch(re.escape(s) + r"\d+", n)),
                        key=lambda n: int(n[len(s):]))
        if not vector:
            raise InputError(f"{scenario.path} [[check]]: no result column {s!r}")
        columns.extend(vector)
    return columns


def signal_norm(result: np.ndarray, scenario: Scenario, signal: Sequence[str]) -> np.ndarray:
    """The Euclidean norm over time of some result columns (``pd.e`` means ``pd.e1..``)."""
    columns = _columns(result, scenario, signal)
    with np.errstate(over="ignore", invalid="ignore"):  # a diverging run is a valid result
        return np.sqrt(sum(np.asarray(result[c], dtype=float) ** 2 for c in columns))


def settling_time(time: np.ndarray, values: np.ndarray, threshold: float) -> float:
    """The first grid time from which `values` stays below `threshold` to the end of the
    run (``inf`` if the last value is not below it; NaN counts as not below).

    >>> settling_time(np.array([0.0, 1.0, 2.0, 3.0]), np.array([5.0, 0.5, 2.0, 0.1]), 1.0)
    3.0
    """
    above = np.nonzero(~(values < threshold))[0]
    if len(above) == 0:
        return float(time[0])
    last = int(above[-1])
    return float(time[last + 1]) if last + 1 < len(time) else math.inf


def evaluate_checks(scenario: Scenario, result: np.ndarray, failed: bool,
                    bounds: Mapping[str, float]) -> tuple[CheckOutcome, ...]:
    """Hold `result` against the scenario's checks (``failed``: the run stopped early)."""
    outcomes = []
    time = result["time"]
    for check in scenario.checks:
        norm = signal_norm(result, scenario, check.signal)
        window = time >= check.after - 1e-12
        values = norm[window] if window.any() else norm[-1:]
        times = time[window] if window.any() else time[-1:]
        bound = bounds[check.bound] if isinstance(check.bound, str) else float(check.bound)
        if check.kind == "final":
            value, at = float(values[-1]), float(times[-1])
        elif check.kind == "settles":
            value = settling_time(times, values, check.threshold)
            at = value
        else:
            finite = np.where(np.isfinite(values), values, np.inf)
            i = int(np.argmax(finite)) if len(finite) else 0
            value, at = (float(finite[i]), float(times[i])) if len(finite) else (math.inf, 0.0)
        if check.kind == "diverges":
            holds = failed or value > bound
        else:
            holds = not failed and value <= bound
        passed = holds if check.expect == "hold" else not holds
        outcomes.append(CheckOutcome(check.name, check.kind, value, bound, check.expect,
                                     passed, at, check.threshold))
    return tuple(outcomes)


def run_scenario(scenario: Scenario | str | Path, overrides: Mapping[str, float] | None = None,
                 bounds: Mapping[str, float] | None = None) -> RunResult:
    """Simulate a scenario with some plant parameters overridden, and check the result.

    Parameters
    ----------
    scenario : Scenario or path
        The scenario (a path is loaded).
    overrides : mapping, optional
        Plant parameter values for this run (a vertex of the uncertain box, say).
    bounds : mapping, optional
        ``{"theorem2.e": ..., "theorem2.de": ...}`` for checks that use the design's
        bounds (computed by :func:`fmi_pd.scenario.design_step.design_scenario`).
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    if overrides:
        scenario = scenario.with_parameters(overrides)
    needed = {c.bound for c in scenario.checks if isinstance(c.bound, str)}
    missing = needed - set(bounds or {})
    if missing:
        raise InputError(f"{scenario.path}: checks use {sorted(missing)[0]!r}; compute the "
                         f"design first (fmi_pd.scenario.design_step.design_scenario)")
    loop = build_loop(scenario)
    error = None
    try:
        result = loop.run(scenario.stop_time)
    except SimulationError as exc:
        result, error = exc.result, str(exc)
    checks = evaluate_checks(scenario, result, error is not None, bounds or {})
    return RunResult(scenario=scenario.name, parameters=dict(scenario.plant.parameters),
                     result=result, checks=checks, error=error, bounds=dict(bounds or {}))


def _run_worker(args: tuple) -> RunResult:
    path, overrides, bounds = args
    return run_scenario(path, overrides, bounds)


def run_box(scenario: Scenario, bounds: Mapping[str, float] | None = None, samples: int = 0,
            seed: int = 0, workers: int | None = None,
            progress: Callable[[int, int], None] | None = None) -> list[RunResult]:
    """Run at every vertex of the ``[plant] uncertain`` box plus `samples` random interior
    points (seeded), in worker processes (``workers=1``: in this process)."""
    names = list(scenario.plant.uncertain)
    lows = np.array([scenario.plant.uncertain[n][0] for n in names])
    highs = np.array([scenario.plant.uncertain[n][1] for n in names])
    points: list[dict[str, float]] = [{}]
    if names:
        from itertools import product

        points = [dict(zip(names, map(float, v))) for v in product(*zip(lows, highs))]
        rng = np.random.default_rng(seed)
        points += [dict(zip(names, map(float, lows + (highs - lows) * rng.random(len(names)))))
                   for _ in range(samples)]
    jobs = [(scenario.path, p, dict(bounds or {})) for p in points]
    workers = workers if workers is not None else min(len(jobs), os.cpu_count() or 1)
    results: list[RunResult] = []
    if workers <= 1 or len(jobs) == 1:
        for i, job in enumerate(jobs):
            results.append(_run_worker(job))
            if progress:
                progress(i + 1, len(jobs))
        return results
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for i, outcome in enumerate(pool.map(_run_worker, jobs)):
            results.append(outcome)
            if progress:
                progress(i + 1, len(jobs))
    return results
