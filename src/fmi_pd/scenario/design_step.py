"""The ``[design]`` of a scenario: gain synthesis (eq. 2, Remark 6) and Theorem 2's bounds.

:func:`design_scenario` probes the scenario's plant FMU (Model Exchange, at the vertices of
its uncertain box), finds the smallest ``g`` of the chosen gain form, checks the gain the
scenario uses (``g``, or ``g_min``), computes the majorant of eq. 51 along the scenario's
reference and from it ``rho1``, ``rho2``, ``a_breve``, the bounds ``rho1 / a`` and
``sqrt(2) rho1`` and the settling times of Remark 4.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from fmi_pd.design import (
    GainForm,
    MajorantCurve,
    constant_form,
    diagonal_form,
    identity_form,
    jacobian_inverse_form,
    jacobian_transpose_form,
    majorant_curve,
    nominal_inverse_form,
    parameter_box,
    pseudo_inverse_form,
    state_region,
    synthesize_gain,
    tracking_bounds,
)
from fmi_pd.errors import InputError
from fmi_pd.fmi import read_archive
from fmi_pd.plant import FMUPlant, estimate_positivity, fmu_plant
from fmi_pd.scenario.factories import build_loop, make_reference, plant_fmu_path, spec_gain
from fmi_pd.scenario.format import DesignSpec, Scenario, load_scenario

__all__ = ["DesignReport", "design_scenario"]


@dataclass(frozen=True)
class DesignReport:
    """What ``fmi-pd design`` reports (``as_dict`` is its ``--json``)."""

    scenario: str
    form: str
    g: float | None
    g_min: float | None
    feasible: bool
    margin: float
    worst_point: dict[str, Any]
    guarantee: str
    n_points: int
    a: float
    rho1: float | None
    rho2: float | None
    a_breve: float | None
    e_bound: float | None
    de_bound: float | None
    t5: float | None
    t50: float | None
    curve: MajorantCurve | None
    message: str
    gain: GainForm | None = None  # the gain used, for the PD law (plain data)

    @property
    def bounds(self) -> dict[str, float]:
        """The bounds checks refer to: ``theorem2.e`` and ``theorem2.de``."""
        if self.e_bound is None or self.de_bound is None:
            return {}
        return {"theorem2.e": self.e_bound, "theorem2.de": self.de_bound}

    def as_dict(self) -> dict[str, Any]:
        def clean(x):
            if isinstance(x, float) and not math.isfinite(x):
                return None
            return x
        keys = ("scenario", "form", "g", "g_min", "feasible", "margin", "worst_point",
                "guarantee", "n_points", "a", "rho1", "rho2", "a_breve", "e_bound", "de_bound",
                "t5", "t50", "message")
        return {k: clean(getattr(self, k)) for k in keys}

    def lines(self) -> list[str]:
        """A readable report."""
        def fmt(x):
            return "n/a" if x is None else f"{x:.6g}"
        out = [f"{self.scenario}: design",
               f"  gain form        {self.form}",
               f"  g used           {fmt(self.g)}   (smallest meeting eq. 2: {fmt(self.g_min)})"]
        if self.n_points:
            out += [f"  positivity       {'holds' if self.feasible else 'FAILS'}: "
                    f"lambda_min(FG + G'F') - 2 = {self.margin:.4g} at {self._where()}",
                    f"  guarantee        {self.guarantee} ({self.n_points} points)"]
        else:
            out.append(f"  positivity       not checked (guarantee: {self.guarantee})")
        if self.rho1 is not None:
            out += [f"  majorant (eq. 51, a = {self.a:g}): rho1 = {fmt(self.rho1)}, rho2 = {fmt(self.rho2)}, "
                    f"a_breve = {fmt(self.a_breve)}",
                    f"  bounds (Thm 2)   |e| <= rho1/a = {fmt(self.e_bound)}, "
                    f"|de| <= sqrt(2) rho1 = {fmt(self.de_bound)}",
                    f"  settling         t50 = {fmt(self.t50)} s, t5 = {fmt(self.t5)} s (Remark 4)"]
        out.append(f"  {self.message}")
        return out

    def _where(self) -> str:
        w = self.worst_point
        parts = [f"t = {w['t']:.4g}", "y = [" + ", ".join(f"{v:.4g}" for v in w["y"]) + "]"]
        if w.get("p"):
            parts.append(", ".join(f"{k} = {v:.4g}" for k, v in w["p"].items()))
        return ", ".join(parts)


def _region(spec: DesignSpec, m: int):
    region = spec.region  # checked by the loader: t a time or (t0, t1), y and dy ranges
    return state_region(m, t=region.get("t", 0.0), y=region.get("y"), dy=region.get("dy"))


def _form(spec: DesignSpec, plant: FMUPlant, scenario: Scenario):
    m = plant.m
    if spec.form == "identity":
        return identity_form(m)
    if spec.form == "diagonal":
        return diagonal_form(spec.weights)
    if spec.form == "constant":
        return constant_form(np.array(spec.G0))
    if spec.form == "nominal_inverse":
        return nominal_inverse_form(plant)
    if spec.form == "pseudo_inverse":
        return pseudo_inverse_form(plant)
    names = scenario.plant.jacobian
    if not names:
        raise InputError(f"{scenario.path} [design] form {spec.form!r}: needs [plant] jacobian")
    center = plant.box.center

    def J(y: np.ndarray) -> np.ndarray:
        return plant.outputs_at(0.0, y, np.zeros(m), center, names).reshape(m, m)

    return jacobian_transpose_form(J) if spec.form == "jacobian_transpose" else jacobian_inverse_form(J)


def _cs_only(fmu) -> str | None:
    """None for an FMU with Model Exchange; else why F and f cannot be probed exactly."""
    archive = read_archive(fmu)
    if "ModelExchange" in archive.identifiers:
        return None
    can = archive.capability("CoSimulation", "canGetAndSetFMUstate")
    return "can" if can else "cannot"


def _cannot_certify(fmu, state: str) -> str:
    return (f"{fmu}: Co-Simulation only (it {state} save and restore its state): the design "
            f"needs F and f of eq. 1 at arbitrary states, which only a Model Exchange FMU "
            f"gives, so Theorem 2's bound cannot be certified for it; simulate it and check it "
            f"against a stated bound in [[check]] instead")


def _estimated_design(scenario: Scenario, fmu) -> DesignReport:
    """eq. 2 estimated along a nominal run of a CS-only FMU that can save its state."""
    from itertools import product

    spec, m = scenario.design, scenario.plant.m
    G0 = {"identity": lambda: np.eye(m), "diagonal": lambda: np.diag(spec.weights),
          "constant": lambda: np.array(spec.G0)}.get(spec.form)
    if G0 is None:
        raise InputError(f"{scenario.path} [design] form: estimating eq. 2 on a CS-only FMU "
                         f"needs a constant gain form (identity, diagonal, constant)")
    G0 = G0()
    loop = build_loop(scenario)
    result = loop.run(scenario.stop_time)
    columns = ["{}.{}".format(*loop.sources[("plant", u)]) for u in scenario.plant.u]
    inputs = np.column_stack([result[c] for c in columns])
    box = scenario.plant.uncertain
    points = [dict(zip(box, v)) for v in product(*box.values())] if box else [{}]
    estimate = estimate_positivity(fmu, scenario.plant, G0, result["time"], inputs, points,
                                   n_samples=min(spec.samples, 40))
    g_min = 2.0 / estimate.lambda_min if estimate.lambda_min > 0 else None
    g = spec.g if spec.g is not None else g_min
    margin = (g * estimate.lambda_min - 2.0) if g is not None else estimate.margin
    feasible = g is not None and margin >= -1e-9
    return DesignReport(
        scenario=scenario.name, form=f"g*{spec.form}", g=g, g_min=g_min, feasible=feasible,
        margin=float(margin), worst_point=estimate.worst_point, guarantee="estimated",
        n_points=estimate.n_points, a=spec.a, rho1=None, rho2=None, a_breve=None,
        e_bound=None, de_bound=None, t5=None, t50=None, curve=None,
        gain=None if g is None else GainForm(f"g*{spec.form}", constant=G0).scaled(g),
        message=(f"F estimated by short steps from saved states at {estimate.n_points} points "
                 f"of a nominal run: eq. 2 is {'met' if feasible else 'NOT met'} there, an "
                 f"estimate, not a guarantee; {_cannot_certify(fmu, 'can').split(': ', 1)[1]}"))


def _uncertified(scenario: Scenario, message: str) -> DesignReport:
    """The report of a design that cannot be made (no F and f to probe)."""
    spec = scenario.design
    return DesignReport(
        scenario=scenario.name, form=spec.form, g=spec.g, g_min=None, feasible=False,
        margin=math.nan, worst_point={}, guarantee="none", n_points=0, a=spec.a, rho1=None,
        rho2=None, a_breve=None, e_bound=None, de_bound=None, t5=None, t50=None, curve=None,
        message=message, gain=spec_gain(spec, scenario.plant.m))


def design_scenario(scenario: Scenario | str, majorant: bool = True) -> DesignReport:
    """Design a scenario's gain and bounds (see the module docstring).

    Raises
    ------
    InputError
        No ``[design]`` table; a design that needs a reference but has none.
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    spec = scenario.design
    if spec is None:
        raise InputError(f"{scenario.path}: no [design] table")
    if scenario.plant.ssp:
        return _uncertified(scenario, f"{scenario.plant.ssp}: the plant is a system of FMUs "
                                      f"(an SSP): the design needs F and f of eq. 1 from one "
                                      f"Model Exchange FMU, so Theorem 2's bound cannot be "
                                      f"certified for it; simulate it and check it against a "
                                      f"stated bound in [[check]] instead")
    fmu = plant_fmu_path(scenario)
    cs_state = _cs_only(fmu)
    if cs_state == "can":
        return _estimated_design(scenario, fmu)
    if cs_state == "cannot":
        return _uncertified(scenario, _cannot_certify(fmu, "cannot"))
    disturbance = parameter_box(dict(spec.disturbance)) if spec.disturbance else None
    compensation = scenario.plant.gravity if spec.compensation == "gravity" else ()
    plant = fmu_plant(fmu, scenario.plant, disturbance, compensation)
    try:
        form = _form(spec, plant, scenario)
        region = _region(spec, plant.m)
        synthesis = synthesize_gain(plant, form, region, structure=spec.structure,
                                    n_samples=spec.samples, seed=spec.seed)
        g = spec.g if spec.g is not None else synthesis.g_min
        if g is None:
            check = synthesis.check(1.0)
        else:
            check = synthesis.check(g)
        feasible = g is not None and check.satisfied
        worst = check.worst_point
        worst_point = {"t": float(worst.t), "y": [float(v) for v in worst.y],
                       "dy": [float(v) for v in worst.dy], "p": dict(worst.p)}
        bounds = curve = None
        message = synthesis.message
        if feasible and majorant:
            if scenario.reference is None:
                raise InputError(f"{scenario.path} [design]: the majorant needs a [reference]")
            reference = make_reference(scenario.reference, plant.m)
            rho = np.linspace(0.0, spec.rho_max, spec.n_rho)
            curve = majorant_curve(plant, form.scaled(g), reference, spec.a, rho,
                                   tf=spec.tf or scenario.stop_time,
                                   velocity_noise=spec.velocity_noise,
                                   n_samples=spec.samples, seed=spec.seed)
            try:
                bounds = tracking_bounds(curve)
            except InputError as exc:  # chi > 0 everywhere: a too small for this reference
                message = f"{message}; no bound: {exc}"
            curve = replace(curve, evaluate=None)  # it probes the plant: not for the report
        elif not feasible:
            message = (f"G = {g if g is not None else 'any g'} * {form.name} fails the positivity "
                       f"condition (eq. 2): margin {check.margin:.4g}; {synthesis.message}")
    finally:
        plant.close()
    return DesignReport(
        scenario=scenario.name, form=form.name, g=g, g_min=synthesis.g_min, feasible=feasible,
        margin=float(check.margin), worst_point=worst_point, guarantee=check.guarantee,
        n_points=int(check.n_points), a=spec.a,
        rho1=bounds.rho1 if bounds else None, rho2=bounds.rho2 if bounds else None,
        a_breve=bounds.a_breve if bounds else None, e_bound=bounds.e_bound if bounds else None,
        de_bound=bounds.de_bound if bounds else None, t5=bounds.t5 if bounds else None,
        t50=bounds.t50 if bounds else None, curve=curve, message=message,
        gain=None if g is None or form.kind == "function" else form.scaled(g).portable())
