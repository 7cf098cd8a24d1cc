"""A readable summary of an FMU: interfaces, capabilities, platforms and variables."""

from __future__ import annotations

from pathlib import Path

from fmi_pd.fmi.description import read_archive, read_description

__all__ = ["describe_fmu"]


def describe_fmu(fmu: str | Path) -> str:
    """A multi-line text describing the FMU file `fmu` (what ``fmi-pd info`` prints)."""
    path = Path(fmu)
    archive = read_archive(path)
    md = read_description(path)
    lines = [f"{path}", f"  model      {md.modelName}  (FMI {md.fmiVersion}, {md.generationTool or 'unknown tool'})"]
    if md.description:
        lines.append(f"  about      {md.description}")
    for label, tag, interface in (("ME", "ModelExchange", md.modelExchange),
                                  ("CS", "CoSimulation", md.coSimulation)):
        if interface is None:
            continue
        caps = [name for name in ("canGetAndSetFMUstate", "canSerializeFMUstate",
                                  "providesDirectionalDerivative")
                if archive.capability(tag, name)]
        lines.append(f"  {label}         {interface.modelIdentifier}: {', '.join(caps) or 'no optional capabilities'}")
    lines.append(f"  platforms  {', '.join(archive.platforms) or 'none (no binaries)'}")
    states = {sv.derivative.name for sv in md.modelVariables if sv.derivative is not None}
    lines.append(f"  states     {', '.join(sorted(states)) or 'none'}")
    lines.append("  variables")
    width = max((len(v.name) for v in md.modelVariables), default=4)
    for v in md.modelVariables:
        unit = getattr(v, "unit", None) or getattr(v.declaredType, "unit", None)
        unit = f" [{unit}]" if unit else ""
        start = f" = {v.start}" if v.start is not None else ""
        bounds = ""
        if getattr(v, "min", None) is not None or getattr(v, "max", None) is not None:
            bounds = f" in [{v.min if v.min is not None else '-inf'}, {v.max if v.max is not None else 'inf'}]"
        lines.append(f"    {v.name:<{width}}  {v.causality:<10} {v.type:<7}{start}{bounds}{unit}"
                     f"  {v.description or ''}".rstrip())
    return "\n".join(lines)
