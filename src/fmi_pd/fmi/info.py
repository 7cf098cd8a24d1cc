"""A readable summary of an FMU: what ``fmi-pd info`` prints.

Besides the interfaces (Model Exchange, Co-Simulation and Scheduled Execution), their
capabilities and the platforms, it shows what explains a later refusal: the event indicators
(which the fixed-step master does not locate), each variable's causality, variability, type
and array dimensions (a dimension a structural parameter gives is shown by its name), the
aliases (which a result holds as one column), and the default experiment.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from fmi_pd.fmi.description import (
    aliases,
    interfaces,
    n_event_indicators,
    read_archive,
    read_description,
    shape,
    state_names,
)

__all__ = ["describe_fmu"]

_CAPABILITIES = ("canGetAndSetFMUstate", "canSerializeFMUstate", "providesDirectionalDerivative")
_NAMES = {"ME": "Model Exchange", "CS": "Co-Simulation", "SE": "Scheduled Execution"}


def _dimensions(variable: Any, by_reference: dict[int, str]) -> str:
    """``[3]``, ``[n=3]`` (a structural parameter's dimension), or "" for a scalar."""
    dims = getattr(variable, "dimensions", None) or []
    if not dims:
        return ""
    sizes = shape(variable)
    parts = [str(size) if d.start is not None else f"{by_reference.get(d.valueReference, '?')}={size}"
             for d, size in zip(dims, sizes)]
    return f"[{','.join(parts)}]"


def _experiment(md: Any) -> str:
    experiment = md.defaultExperiment
    if experiment is None:
        return "none"
    parts = [f"{label} {getattr(experiment, key)}" for label, key in
             (("start", "startTime"), ("stop", "stopTime"), ("step", "stepSize"),
              ("tolerance", "tolerance")) if getattr(experiment, key, None) is not None]
    return ", ".join(parts) or "none"


def describe_fmu(fmu: str | Path) -> str:
    """A multi-line text describing the FMU file `fmu` (what ``fmi-pd info`` prints)."""
    path = Path(fmu)
    archive = read_archive(path)
    md = read_description(path)
    lines = [f"{path}", f"  model       {md.modelName}  (FMI {md.fmiVersion}, "
                        f"{md.generationTool or 'unknown tool'})"]
    if md.description:
        lines.append(f"  about       {md.description}")
    offered = interfaces(md)
    for short, tag, interface in offered:
        caps = [name for name in _CAPABILITIES if archive.capability(tag, name)]
        if short == "SE":
            caps.append("not run by fmi-pd")
        lines.append(f"  {short:<11} {interface.modelIdentifier} ({_NAMES[short]}): "
                     f"{', '.join(caps) or 'no optional capabilities'}")
    runnable = [short for short, _, _ in offered if short in ("ME", "CS")]
    lines.append("  runs as     " + (", ".join(runnable) if runnable else
                                     "none: fmi-pd runs Model Exchange and Co-Simulation only"))
    lines.append(f"  platforms   {', '.join(archive.platforms) or 'none (no binaries)'}")
    lines.append(f"  experiment  {_experiment(md)}")
    states = state_names(md)
    lines.append(f"  states      {', '.join(states) + f' ({len(states)})' if states else 'none'}")
    events = n_event_indicators(md)
    lines.append("  events      " + (f"{events} event indicators (state events: the fixed-step "
                                      f"master does not locate them, Model Exchange is refused)"
                                      if events else "no event indicators"))
    alias_of = aliases(md)
    by_reference = {v.valueReference: v.name for v in md.modelVariables
                    if v.name not in alias_of}
    lines.append("  variables   name  causality  variability  type[dimensions] = start ...")
    width = max((len(v.name) for v in md.modelVariables), default=4)
    for v in md.modelVariables:
        unit = getattr(v, "unit", None) or getattr(v.declaredType, "unit", None)
        unit = f" [{unit}]" if unit else ""
        start = f" = {v.start}" if v.start is not None else ""
        bounds = ""
        if getattr(v, "min", None) is not None or getattr(v, "max", None) is not None:
            bounds = f" in [{v.min if v.min is not None else '-inf'}, " \
                     f"{v.max if v.max is not None else 'inf'}]"
        kind = f"{v.type}{_dimensions(v, by_reference)}"
        notes = []
        if v.name in alias_of:
            notes.append(f"alias of {alias_of[v.name]}")
        clocks = getattr(v, "clocks", None)
        if clocks:
            notes.append("clocked by " + " ".join(getattr(c, "name", str(c)) for c in clocks))
        note = f"  ({'; '.join(notes)})" if notes else ""
        lines.append(f"    {v.name:<{width}}  {v.causality or '':<10} {v.variability or '':<10} "
                     f"{kind:<9}{start}{bounds}{unit}{note}  {v.description or ''}".rstrip())
    return "\n".join(lines)
