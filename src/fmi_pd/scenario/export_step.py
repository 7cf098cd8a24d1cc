"""Export a scenario: its control blocks as a Co-Simulation FMU, its loop as an SSP 1.0 archive.

:func:`export_scenario` is ``fmi-pd export``: it builds the scenario's loop (as ``simulate``
would, with the same designed gain), maps it onto a
:class:`~fmi_pd.export.spec.ControllerSpec` and the connections of the SSP
(:func:`scenario_export`), and writes ``<out>/<scenario>_controller.fmu`` and
``<out>/<scenario>.ssp`` (:func:`fmi_pd.export.loop.export_loop`: both or nothing).

What is exported
----------------
Every FMU block of the loop (the plant, or each component of a ``[plant] ssp``, and any
``[blocks.NAME] type = "FMU"``) is a component of the SSP under its block name, with its
start values as its parameter set. Every other block must be one the controller FMU
computes, wired as it computes them:

* the reference ``ref`` (eq. 19; ``bessel``, ``constant`` or ``expression``) feeding the
  PD law's ``r`` and ``dr``;
* one ``PDLaw`` (eq. 18) whose ``y``, ``dy`` (and ``J11..``, ``uc``) come from FMUs; its gain
  is the one the scenario's run uses: with a ``[design]``, ``a`` and ``G = g G0`` from there
  (the stated ``g``, or the design's ``g_min`` when it states none: ``DesignReport.gain``);
* optionally a ``PWM`` fed by the law's ``u`` and a ``DCMotor`` fed by the PWM (or the law)
  and by the same ``dy`` as the law.

Any other block (a disturbance source, a sign law, a Sum), a reference or expression the
C generator does not cover, or other wiring is refused with one line naming the block.

The exported loop runs under another tool's master, which is Jacobi (libcosim's is): run the
scenario with ``[scenario] master = "jacobi"`` to reproduce it in fmi-pd
(:mod:`fmi_pd.sim.loop`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

from fmi_pd.blocks import DCMotor, PDLaw, PWM, ReferenceSignal
from fmi_pd.design import GainForm
from fmi_pd.errors import InputError
from fmi_pd.export import ControllerSpec, controller_spec, export_loop
from fmi_pd.export.loop import CONTROLLER
from fmi_pd.fmi import read_description
from fmi_pd.scenario.factories import build_loop, spec_gain
from fmi_pd.scenario.format import ReferenceSpec, Scenario
from fmi_pd.scenario.pipeline import design_if_needed
from fmi_pd.sim import FMUBlock, Loop, vector_names

__all__ = ["LoopExport", "scenario_export", "exported_gain", "export_scenario"]

#: The keys of a ``[reference]`` table that each exportable kind uses.
_REFERENCE_KEYS = {"bessel": ("times", "values", "omega_b"), "constant": ("value",),
                   "expression": ("r", "dr", "ddr")}


@dataclass(frozen=True)
class LoopExport:
    """What :func:`export_scenario` writes, as plain data.

    Attributes
    ----------
    spec : ControllerSpec
        The controller FMU.
    fmus : mapping of str to Path
        The SSP's other components (the FMU blocks) and their files.
    parameters : mapping of str to mapping
        Their start values (the SSP's parameter sets).
    connections : tuple of (str, str)
        ``("plant.y", "controller.y")``-style, from outputs to inputs.
    warnings : tuple of str
        What another tool may not take from the SSP: start values of variables that are
        neither parameters nor inputs (libcosim applies parameter sets to those only).
    """

    spec: ControllerSpec
    fmus: Mapping[str, Path]
    parameters: Mapping[str, Mapping[str, float]]
    connections: tuple[tuple[str, str], ...]
    warnings: tuple[str, ...] = ()


def exported_gain(scenario: Scenario) -> GainForm | None:
    """The PD law's gain ``g G0`` of a scenario with a ``[design]`` (None without one): the
    one its run uses, the stated ``g`` times its form, or, when the design states no ``g``
    (or its form needs the plant), the design's (it is run, in a child process)."""
    if scenario.design is None:
        return None
    gain = spec_gain(scenario.design, scenario.plant.m)
    if gain is not None:
        return gain
    report = design_if_needed(scenario)
    if report.gain is None:
        raise InputError(f"{scenario.path} [design]: the design gives no gain to export: "
                         f"{report.message}")
    return report.gain


def _reference_table(reference: ReferenceSpec) -> dict[str, Any]:
    """The ``[reference]`` table of `reference` with the keys its kind uses."""
    table: dict[str, Any] = {"kind": reference.kind, "time_scale": reference.time_scale,
                             "left_extension": reference.left_extension}
    if reference.left_start:
        table["left_start"] = list(reference.left_start)
    for key in _REFERENCE_KEYS.get(reference.kind, ()):
        table[key] = getattr(reference, key)
    return table


def _c_name(name: str) -> str:
    """`name` as a C identifier (the controller FMU's model identifier)."""
    text = re.sub(r"\W", "_", name, flags=re.ASCII)
    return text if re.match(r"[A-Za-z_]", text) else f"c_{text}"


class _Wiring:
    """Checks the loop's Python blocks against the controller FMU's wiring and collects the
    SSP connections; every refusal names the block and its input."""

    def __init__(self, scenario: Scenario, loop: Loop) -> None:
        self.scenario, self.loop = scenario, loop
        self.fmus = {n for n, b in loop.blocks.items() if isinstance(b, FMUBlock)}
        self.connections: list[tuple[str, str]] = []

    def where(self, block: str) -> str:
        table = "[reference]" if block == "ref" else f"[blocks.{block}]"
        return f"{self.scenario.path} {table}"

    def source(self, block: str, port: str) -> tuple[str, str]:
        return self.loop.sources[(block, port)]  # every Python input is connected (validated)

    def expect(self, block: str, port: str, wanted: tuple[str, str], why: str) -> None:
        got = self.source(block, port)
        if got != wanted:
            raise InputError(f"{self.where(block)}: input {port!r} is fed by "
                             f"{'.'.join(got)}; the exported controller feeds it {why} "
                             f"({'.'.join(wanted)})")

    def fmu_output(self, src: tuple[str, str], fed: str) -> str:
        """``"fmu.variable"`` of the FMU output `src` that feeds `fed` (refused if the variable
        is not an output: an SSP connects outputs to inputs only)."""
        fmu = self.loop.blocks[src[0]].fmu
        causality = {v.name: v.causality for v in read_description(fmu).modelVariables}
        if causality.get(src[1]) != "output":
            raise InputError(f"{self.scenario.path} [connect]: {fed} is fed by "
                             f"{'.'.join(src)}, a variable of causality "
                             f"{causality.get(src[1])!r}; an SSP connects outputs to inputs "
                             f"only")
        return ".".join(src)

    def from_fmu(self, block: str, port: str, controller_input: str) -> tuple[str, str]:
        """`block.port` must come from an FMU's output; it becomes `controller_input`."""
        src = self.source(block, port)
        if src[0] not in self.fmus:
            raise InputError(f"{self.where(block)}: input {port!r} is fed by "
                             f"{'.'.join(src)}, not by an FMU: the exported controller "
                             f"reads it as its input {controller_input!r}")
        start = self.fmu_output(src, f"{block}.{port}")
        self.connections.append((start, f"{CONTROLLER}.{controller_input}"))
        return src


def _controller_blocks(scenario: Scenario, loop: Loop) -> tuple[str, str | None, str | None]:
    """The names of the PD law, the PWM and the DC motor (None: absent); anything else that
    is not an FMU nor the reference is refused."""
    found: dict[type, list[str]] = {PDLaw: [], PWM: [], DCMotor: []}
    for name, block in loop.blocks.items():
        if isinstance(block, FMUBlock) or (name == "ref" and isinstance(block, ReferenceSignal)):
            continue
        kind = next((k for k in found if type(block) is k), None)
        if kind is None:
            table = scenario.blocks.get(name, {})
            raise InputError(f"{scenario.path} [blocks.{name}]: type {table.get('type')!r} "
                             f"cannot be exported (the controller FMU computes the reference, "
                             f"a PDLaw, a PWM and a DCMotor)")
        found[kind].append(name)
    for kind, names in found.items():
        if len(names) > 1:
            raise InputError(f"{scenario.path} [blocks.{names[1]}]: a second {kind.__name__} "
                             f"cannot be exported (the controller FMU has one)")
    if not found[PDLaw]:
        raise InputError(f"{scenario.path}: no PDLaw block to export")
    return found[PDLaw][0], (found[PWM] or [None])[0], (found[DCMotor] or [None])[0]


def scenario_export(scenario: Scenario, gain: GainForm | None = None) -> LoopExport:
    """The controller spec, the other components and the connections of a scenario's loop.

    Parameters
    ----------
    scenario : Scenario
    gain : GainForm, optional
        The PD law's designed gain (:func:`exported_gain`, which runs the design if needed).

    Raises
    ------
    InputError
        One line naming the block (or the key) that cannot be exported.
    """
    if scenario.design is not None and gain is None:
        gain = exported_gain(scenario)
    loop = build_loop(scenario, gain)
    loop.validate()
    if scenario.reference is None:
        raise InputError(f"{scenario.path}: no [reference]: the exported controller computes "
                         f"its reference (eq. 19)")
    pd_name, pwm_name, motor_name = _controller_blocks(scenario, loop)
    pd: PDLaw = loop.blocks[pd_name]
    wiring = _Wiring(scenario, loop)
    m, r = pd.m, pd.r

    # the law's inputs: r, dr from the reference; y, dy, J.., uc from FMUs
    for base in ("r", "dr"):
        for port in vector_names(base, m):
            wiring.expect(pd_name, port, ("ref", port), "from its reference")
    for port in vector_names("y", m):
        wiring.from_fmu(pd_name, port, port)
    dy = {p: wiring.from_fmu(pd_name, p, p) for p in vector_names("dy", m)}
    if pd.schedule is not None:
        for port in pd.schedule.input_names:
            wiring.from_fmu(pd_name, port, port)
    if pd.compensation:
        for port, fmu_input in zip(vector_names("uc", r), vector_names("ug", r)):
            wiring.from_fmu(pd_name, port, fmu_input)

    # the actuators: law -> PWM -> motor
    chain = [pd_name]
    if pwm_name is not None:
        wiring.expect(pwm_name, "u", (pd_name, "u"), "from the PD law")
        chain.append(pwm_name)
    if motor_name is not None:
        wiring.expect(motor_name, "v", (chain[-1], "y" if pwm_name else "u"),
                      "from the " + ("PWM" if pwm_name else "PD law"))
        if m == 1:  # (a multichannel law with actuators is refused by the spec)
            wiring.expect(motor_name, "dy", dy["dy"], "from the PD law's dy")
        chain.append(motor_name)

    # which Python outputs the controller FMU has, under which names
    outputs = {("ref", p): p for p in (*vector_names("r", m), *vector_names("dr", m))}
    outputs.update({(pd_name, p): p for p in (*vector_names("e", m), *vector_names("de", m))})
    if len(chain) == 1:
        outputs.update({(pd_name, p): p for p in vector_names("u", r)})
    else:
        outputs[(pd_name, "u")] = "u_pd"
        outputs[(chain[-1], "u" if motor_name else "y")] = "u"
    for (dst, port), src in loop.sources.items():
        if dst not in wiring.fmus:
            continue
        if src[0] in wiring.fmus:
            wiring.connections.append((wiring.fmu_output(src, f"{dst}.{port}"),
                                       f"{dst}.{port}"))
        elif src in outputs:
            wiring.connections.append((f"{CONTROLLER}.{outputs[src]}", f"{dst}.{port}"))
        else:
            raise InputError(f"{wiring.where(src[0])}: output {src[1]!r} feeds {dst}.{port}, "
                             f"but the exported controller has no such output (it outputs "
                             f"{', '.join(sorted(set(outputs.values())))})")

    for name in wiring.fmus:
        block: FMUBlock = loop.blocks[name]
        if block.jacobian is not None:
            raise InputError(f"{scenario.path} [blocks.{name}] jacobian: directional "
                             f"derivatives, which an SSP connection cannot carry")
        if block.sample_time is not None and block.sample_time != scenario.step:
            raise InputError(f"{scenario.path} [blocks.{name}] sample_time: an SSP has one "
                             f"step for all its components ({scenario.step:g})")

    tables = {name: dict(scenario.blocks[name]) for name in chain}
    if scenario.design is not None:
        tables[pd_name].update(a=scenario.design.a, G=gain)
    try:
        spec = controller_spec(_c_name(f"{scenario.name}_controller"),
                               _reference_table(scenario.reference), tables, m=m,
                               step=scenario.step, stop_time=scenario.stop_time,
                               description=f"The controller of scenario {scenario.name} "
                                           f"({scenario.title}), exported by fmi-pd")
    except InputError as exc:
        raise InputError(f"{scenario.path}: {exc}") from None
    fmus = {name: loop.blocks[name].fmu for name in loop.blocks if name in wiring.fmus}
    parameters = {name: dict(loop.blocks[name].start_values) for name in fmus}
    warnings = []
    for name, values in parameters.items():
        causality = {v.name: v.causality for v in read_description(fmus[name]).modelVariables}
        for key in values:
            if causality.get(key) not in ("parameter", "input"):
                warnings.append(f"{name}.{key}: the start value of a variable of causality "
                                f"{causality.get(key)!r} is in the SSP's parameter set, which "
                                f"some tools apply to parameters and inputs only (libcosim "
                                f"ignores it)")
    return LoopExport(spec, fmus, parameters, tuple(dict.fromkeys(wiring.connections)),
                      tuple(warnings))


def export_scenario(scenario: Scenario, out_dir: str | Path, fmi_version: str = "2.0",
                    gain: GainForm | None = None,
                    warn: Callable[[str], None] | None = None) -> tuple[Path, Path]:
    """Write ``<out_dir>/<scenario>_controller.fmu`` and ``<out_dir>/<scenario>.ssp``.

    Both are complete or neither is written (a refusal happens before anything is built);
    `warn` receives :attr:`LoopExport.warnings`.

    Returns
    -------
    (Path, Path)
        The controller FMU and the SSP.
    """
    export = scenario_export(scenario, gain)
    for warning in export.warnings if warn is not None else ():
        warn(warning)
    return export_loop(export.spec, export.fmus, out_dir, name=scenario.name,
                       connections=export.connections, parameters=export.parameters,
                       fmi_version=fmi_version)
