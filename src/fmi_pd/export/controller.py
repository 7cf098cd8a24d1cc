"""Export a designed controller as a Co-Simulation FMU (eqs. 18 and 19).

A :class:`ControllerSpec` is plain data: the PD law of eq. 18,
``u = G (2 a^2 e + 2 a de) + u_c`` with ``e = r - y``, ``de = dr - dy``, its gain form, the
reference of eq. 19 and the actuators between the law and the plant (a PWM, a DC motor).
:func:`controller_sources` turns it into a model declaration and equations in the style of
``plant_models/*/model.toml`` and ``model.c``; :func:`export_controller` builds them with the
project's C framework into ``<name>.fmu`` (FMI 2.0 or 3.0, Co-Simulation only, a GUID of its
own). :func:`controller_spec` makes a spec from scenario-style tables and refuses, naming the
block, what the generator does not cover.

What the FMU computes is what the Python blocks compute
(:class:`~fmi_pd.blocks.pd.PDLaw`, :class:`~fmi_pd.blocks.actuators.PWM`,
:class:`~fmi_pd.blocks.actuators.DCMotor`, a
:class:`~fmi_pd.blocks.sources.ReferenceSignal` of the references of
:mod:`fmi_pd.design.references`):

* the reference: a piecewise-linear ``r_tilde`` filtered by the Bessel filter of eq. 19,
  evaluated exactly as :func:`~fmi_pd.design.references.bessel_reference` does (modal
  solution per segment; before the first breakpoint the first segment continues backwards),
  a constant, or expressions of ``t`` (translated to C; a missing ``dr`` or ``ddr`` is the
  central difference of :func:`fmi_pd.scenario.factories.make_reference`), then optionally
  ``r(s t)``
  (:func:`~fmi_pd.design.references.time_scaled`) and the quintic left extension
  (:func:`~fmi_pd.design.references.left_extended`);
* the gain ``G = g G0``: ``g I``, ``g diag(G1..Gm)``, ``g`` times a full ``r x m`` matrix,
  ``g J^T`` (eq. 64) or ``g J^-1`` (eq. 65) from the inputs ``J11..Jmm``; plus the inputs
  ``ug`` (the PD law's ``uc``: the paper's ``- u_g`` is ``+ ug``, laws 70-72) when
  ``compensation`` is set;
* a PWM (period ``T``, a multiple of the step ``h``: over each step the mean of the ideal
  waveform) and a DC motor (eq. A10, integrated by the framework's RK4 with one substep per
  step, as the master integrates the Python block).

Variables: inputs ``y``, ``dy`` (``y1..ym``, ``dy1..dym``), ``J11..Jmm``, ``ug``; outputs
``u`` (what the plant gets), ``u_pd`` (the command of eq. 18, when an actuator follows it),
``e``, ``de``, ``r``, ``dr``. Every design value is a parameter with its value as start
(``a``, ``g`` and ``G..``, ``omega_b``, the breakpoints ``ref_t<k>`` and values
``ref_r<k>[_<j>]``, ``pwm_period``, ``motor_R``, ...); they are checked at the end of
initialization (the FMI call fails naming the parameter).

The Jacobi convention
---------------------
The FMU holds its inputs constant over a step. ``doStep(t_n, h)`` integrates its continuous
states (the DC motor) over ``[t_n, t_n + h]`` with the inputs set before the call, ``w_n``,
and the reference evaluated at each RK4 stage; at the new communication point
``t_{n+1}`` its outputs are computed from ``w_n`` (the inputs it had at the start of the
step) and the reference at ``t_{n+1}``; there, too, the PWM samples its input at the start
of each of its periods and latches the level it outputs over the next step (the PWM output
has no direct feedthrough). A master that steps every FMU with the inputs it had at the
start of the step and then transfers all outputs (Jacobi: libcosim's fixed-step algorithm)
therefore drives the plant over ``[t_n, t_{n+1}]`` with ``u_n = C(t_n, y_{n-1})``: the
Python blocks fed with the plant outputs one step late (``y_{-1} = y_0``, the value the
master propagates in initialization). fmi-pd's default Gauss-Seidel master uses
``C(t_n, y_n)``; its ``master = "jacobi"`` (:mod:`fmi_pd.sim.loop`) uses this convention.
Reading the outputs after setting new inputs (without a step) gives the PD law of the new
inputs, but the PWM keeps the level it latched.
"""

from __future__ import annotations

import shutil
import tempfile
import zipfile
from pathlib import Path

from lxml import etree

from fmi_pd.export.codegen import controller_sources
from fmi_pd.export.spec import (
    EXPORTABLE_BLOCKS,
    GAIN_FORMS,
    REFERENCE_KINDS,
    ControllerSpec,
    DCMotorExport,
    GainExport,
    PWMExport,
    ReferenceExport,
    check_spec,
    controller_spec,
    expression_to_c,
)

from fmi_pd.build import build_fmu
from fmi_pd.files import atomic_write

__all__ = [
    "ReferenceExport",
    "GainExport",
    "PWMExport",
    "DCMotorExport",
    "ControllerSpec",
    "EXPORTABLE_BLOCKS",
    "GAIN_FORMS",
    "REFERENCE_KINDS",
    "controller_spec",
    "check_spec",
    "expression_to_c",
    "controller_sources",
    "build_controller",
    "export_controller",
    "place",
]


# ----------------------------------------------------------------------- build --

def _co_simulation_only(built: Path, target: Path) -> None:
    """Copy the FMU `built` to `target` without its Model Exchange interface (the exported
    controller has sampled parts that only doStep advances)."""
    with zipfile.ZipFile(built) as source, \
            zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as out:
        for info in source.infolist():
            data = source.read(info)
            if info.filename == "modelDescription.xml":
                root = etree.fromstring(data)
                for element in root.findall("ModelExchange"):
                    root.remove(element)
                data = etree.tostring(root, pretty_print=True, xml_declaration=True,
                                      encoding="UTF-8")
            out.writestr(info, data)


def place(built: Path, target: Path) -> Path:
    """Copy the complete file `built` onto `target` (:func:`~fmi_pd.files.atomic_write`: a
    reader never sees a half-written file)."""
    with open(built, "rb") as source, atomic_write(target, "wb") as out:
        shutil.copyfileobj(source, out)
    return target


def build_controller(spec: ControllerSpec, work_dir: str | Path,
                     fmi_version: str = "2.0") -> Path:
    """Generate and build ``<work_dir>/<name>.fmu`` (``work_dir`` is a scratch folder: the
    sources and the intermediate build go there too)."""
    sources = controller_sources(spec)
    work = Path(work_dir)
    model_dir = work / "src" / spec.name
    model_dir.mkdir(parents=True)
    for name, text in sources.items():
        (model_dir / name).write_text(text, encoding="utf-8")
    built = build_fmu(model_dir, work / "build", force=True, fmi_version=fmi_version)
    fmu = work / f"{spec.name}.fmu"
    _co_simulation_only(built, fmu)
    return fmu


def export_controller(spec: ControllerSpec, out_dir: str | Path,
                      fmi_version: str = "2.0") -> Path:
    """Write the Co-Simulation FMU of `spec` to ``<out_dir>/<name>.fmu``.

    Everything is generated and built in a temporary folder inside `out_dir`, removed on
    every exit path; the FMU is written into place (:func:`~fmi_pd.files.atomic_write`)
    only when complete, so a refused spec or a failed build leaves `out_dir` as it was.

    Raises
    ------
    InputError
        Naming the block that cannot be exported.
    BuildError, CompilerNotFoundError
        From the build.
    """
    check_spec(spec)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(dir=out, prefix=f".{spec.name}-"))
    try:
        fmu = build_controller(spec, work, fmi_version)
        target = out / fmu.name
        place(fmu, target)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return target
