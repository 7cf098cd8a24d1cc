"""The ``[design]`` of a scenario: gain synthesis (eq. 2, Remark 6) and Theorem 2's bounds;
the ``[stability]`` thresholds of an appendix example.

:func:`design_scenario` probes the scenario's plant FMU (Model Exchange, at the vertices of
its uncertain box), finds the smallest ``g`` of the chosen gain form over the design region
(a scan of the region, then its worst points refined by bounded local optimisation, L-BFGS-B
within the region's bounds: the report says which points were refined and how far the margin
moved), checks the gain the scenario uses (``g``, or ``g_min``), does the same over every
further region ``[design.regions.NAME]`` (reported beside the first: the paper's region and
our trajectory's, say), computes the majorant of eq. 51 along the scenario's reference and
from it ``rho1``, ``rho2``, ``a_breve``, the bounds ``rho1 / a`` and ``sqrt(2) rho1`` and the
settling times of Remark 4.

A region names ``t``, ``y``, ``dy`` and FMU variables (see :mod:`fmi_pd.scenario.format`):

* states: the plant is probed at its states (:func:`~fmi_pd.plant.fmu_plant` with
  ``at_states``): the named states range over the region, the others are held at their
  start values (``[plant] start``, else the FMU's), and ``y, dy`` at a point are the FMU's
  outputs there (reported with the worst point);
* parameters: sampled with the region (the plant's ``variables``), not enumerated at
  vertices as ``[plant.uncertain]`` is.

``[stability]`` names an appendix example (A1, A2, A3) and the block of its controller; the
thresholds of its linearised error dynamics (:mod:`fmi_pd.design.linear`, eqs. A4, A8, A16)
are computed from the plant's parameters and the block's gains, with the side of each that
the scenario's own value lies on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Mapping

import numpy as np

from fmi_pd.blocks import FeedbackLinearizationLaw, InverseDynamicsPID, PDLaw
from fmi_pd.design import (
    GainForm,
    MajorantCurve,
    OperatingPoint,
    PositivityResult,
    StateRegion,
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
from fmi_pd.design.linear import (
    closed_loop_eigenvalues,
    example_a1_matrix,
    example_a2_matrix,
    example_a3_matrix,
    spectral_abscissa,
    thresholds,
)
from fmi_pd.errors import InputError
from fmi_pd.fmi import parameter_values, read_archive, read_description
from fmi_pd.plant import FMUPlant, estimate_positivity, fmu_plant
from fmi_pd.scenario.factories import build_loop, make_reference, plant_fmu_path, spec_gain
from fmi_pd.scenario.format import DesignSpec, Scenario, load_scenario
from fmi_pd.scenario.hypotheses import Assumptions, RegionAssumption
from fmi_pd.scenario.probe_cache import ProbeCache
from fmi_pd.sim import vector_names

__all__ = ["DesignReport", "design_scenario"]

_KEYWORDS = ("t", "y", "dy")


@dataclass(frozen=True)
class DesignReport:
    """What ``fmi-pd design`` reports (``as_dict`` is its ``--json``).

    A scenario with only a ``[stability]`` table has no gain: ``form`` and ``feasible`` are
    None. ``refined`` lists the worst scan points of the (first) region that were refined,
    with the margin before and after; ``regions`` the same design over the further regions;
    ``thresholds`` the ``[stability]`` thresholds, each with the paper's value.
    """

    scenario: str
    form: str | None
    g: float | None
    g_min: float | None
    feasible: bool | None
    margin: float
    worst_point: dict[str, Any]
    guarantee: str
    n_points: int
    a: float | None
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
    refined: tuple[dict[str, Any], ...] = ()
    regions: tuple[dict[str, Any], ...] = ()
    thresholds: tuple[dict[str, Any], ...] = ()
    stability: dict[str, Any] | None = None
    assumptions: Assumptions | None = None  # what the bounds rest on (Theorem 2's hypotheses)
    rests_on: tuple[str, ...] = ()  # the same, said: sampled points, refined, given or held

    @property
    def bounds(self) -> dict[str, float]:
        """The bounds checks refer to: ``theorem2.e`` and ``theorem2.de``."""
        if self.e_bound is None or self.de_bound is None:
            return {}
        return {"theorem2.e": self.e_bound, "theorem2.de": self.de_bound}

    def as_dict(self) -> dict[str, Any]:
        keys = ("scenario", "form", "g", "g_min", "feasible", "margin", "worst_point",
                "guarantee", "n_points", "a", "rho1", "rho2", "a_breve", "e_bound", "de_bound",
                "t5", "t50", "message", "refined", "regions", "thresholds", "stability",
                "rests_on")
        out = {k: _clean(getattr(self, k)) for k in keys}
        out["assumptions"] = self.assumptions.as_dict() if self.assumptions else None
        return out

    def lines(self) -> list[str]:
        """A readable report."""
        out = [f"{self.scenario}: design"]
        if self.form is not None:
            out += self._gain_lines()
        if self.stability is not None:
            out += self._stability_lines()
        out.append(f"  {self.message}")
        return out

    def _gain_lines(self) -> list[str]:
        out = [f"  gain form        {self.form}",
               f"  g used           {_fmt(self.g)}   (smallest meeting eq. 2: {_fmt(self.g_min)})"]
        if self.n_points:
            out += [f"  positivity       {'holds' if self.feasible else 'FAILS'}: "
                    f"lambda_min(FG + G'F') - 2 = {self.margin:.4g} at {_where(self.worst_point)}",
                    f"  guarantee        {self.guarantee} ({self.n_points} points)"]
            for r in self.refined:
                out.append(f"  refined          margin {r['margin_start']:.4g} -> "
                           f"{r['margin_end']:.4g} (moved {r['moved']:+.3g}, "
                           f"{r['evaluations']} evaluations) from {_where(r['start'])}")
        else:
            out.append(f"  positivity       not checked (guarantee: {self.guarantee})")
        for r in self.regions:
            out.append(f"  region {r['name']!r}: g_min = {_fmt(r['g_min'])}, margin at g used "
                       f"{r['margin']:.4g} at {_where(r['worst_point'])} ({r['guarantee']}, "
                       f"{r['n_points']} points)")
        if self.rho1 is not None:
            out += [f"  majorant (eq. 51, a = {self.a:g}): rho1 = {_fmt(self.rho1)}, "
                    f"rho2 = {_fmt(self.rho2)}, a_breve = {_fmt(self.a_breve)}",
                    f"  bounds (Thm 2)   |e| <= rho1/a = {_fmt(self.e_bound)}, "
                    f"|de| <= sqrt(2) rho1 = {_fmt(self.de_bound)}",
                    f"  settling         t50 = {_fmt(self.t50)} s, t5 = {_fmt(self.t5)} s (Remark 4)"]
        for i, line in enumerate(self.rests_on):
            out.append(f"  {'rests on' if i == 0 else '':16} {line}")
        return out

    def _stability_lines(self) -> list[str]:
        s = self.stability
        out = [f"  stability        Example {s['example']} ({s['equation']}), in "
               f"{s['parameter']}: the run's {s['parameter']} = {s['value']:.6g} is "
               f"{'stable' if s['stable'] else 'UNSTABLE'} (spectral abscissa "
               f"{s['spectral_abscissa']:.4g})"]
        roots = ", ".join(f"{re:.4g}{im:+.4g}j" if im else f"{re:.4g}" for re, im in s["eigenvalues"])
        out.append(f"  eigenvalues      at the run's {s['parameter']}: {roots}")
        for t in self.thresholds:
            paper = "" if t["paper"] is None else f" (paper: {_fmt_paper(t['paper'])})"
            where = (f"{t['distance']:+.2%} from it" if abs(t["distance"]) < 1 else
                     f"{t['scenario_value'] / t['value']:.4g} times it")
            out.append(f"  threshold        {t['name']} = {t['value']:.10g}{paper}: stable for "
                       f"{t['stable']}; the run's value is {where}")
        return out


def _clean(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    return x


def _fmt(x) -> str:
    return "n/a" if x is None else f"{x:.6g}"


def _fmt_paper(value) -> str:
    return f"{value[0]:g} .. {value[1]:g}" if isinstance(value, (list, tuple)) else f"{value:g}"


def _where(w: Mapping[str, Any]) -> str:
    if not w:
        return "n/a"
    parts = [f"t = {w['t']:.4g}"]
    if w.get("states"):
        parts.append(", ".join(f"{k} = {v:.4g}" for k, v in w["states"].items()))
    parts.append("y = [" + ", ".join(f"{v:.4g}" for v in w["y"]) + "]")
    for key in ("p", "variables"):
        if w.get(key):
            parts.append(", ".join(f"{k} = {v:.4g}" for k, v in w[key].items()))
    return ", ".join(parts)


# ----------------------------------------------------------------- regions --

@dataclass(frozen=True)
class _Region:
    """A design region and how its points are probed."""

    name: str  # "" for [design.region]
    region: StateRegion
    at_states: bool
    variables: tuple[str, ...]  # parameters the region samples


def _region(scenario: Scenario, name: str, table: Mapping[str, Any], base: FMUPlant) -> _Region:
    """The region of a ``[design.region]`` table (``name`` ""), or of ``[design.regions.NAME]``;
    its FMU variables are checked against the model description here."""
    where = f"{scenario.path} [design.{'regions.' + name if name else 'region'}]"
    by_name = {v.name: v for v in base.md.modelVariables}
    states, parameters = {}, {}
    for key, value in table.items():
        if key in _KEYWORDS:
            continue
        variable = by_name.get(key)
        if variable is None:
            raise InputError(f"{where} {key}: {base.name} has no variable {key!r}")
        if key in base.state_names:
            states[key] = value
        elif variable.causality == "parameter":
            parameters[key] = value
        else:
            article = "an" if variable.causality[0] in "aeiou" else "a"
            raise InputError(f"{where} {key}: {key!r} is {article} {variable.causality} of "
                             f"{base.name}, not a continuous state; a region takes t, y, dy, "
                             f"continuous states and parameters")
    t = table.get("t", 0.0)
    if not states:
        region = state_region(base.m, t=t, y=table.get("y"), dy=table.get("dy"),
                              variables=parameters)
        return _Region(name, region, False, tuple(parameters))
    given = [k for k in ("y", "dy") if k in table]
    if given:
        raise InputError(f"{where} {given[0]}: the region names states ({', '.join(states)}), "
                         f"and y, dy are then the outputs at those states: give states or "
                         f"y and dy, not both")
    held = base.start_states()
    for i, state in enumerate(base.state_names):
        held[i] = scenario.plant_start.get(state, held[i])
    ranges = [states.get(state, (x, x)) for state, x in zip(base.state_names, held)]
    m = base.m
    region = state_region(m, t=t, y=ranges[:m], dy=ranges[m:], variables=parameters,
                          coordinates=base.state_names)
    return _Region(name, region, True, tuple(parameters))


class _Plants:
    """The plant FMU probed each way a design needs (at its outputs or states, with sampled
    parameters), made on first use and closed together; each keeps its probe results in
    the probe cache's entry `cache` (when given). For the ``g J^T`` and ``g J^-1`` forms,
    each reads J in its probes of F (:attr:`FMUPlant.read_along`, see :func:`_form`)."""

    def __init__(self, fmu, scenario: Scenario, disturbance, compensation,
                 probing: str, cache: ProbeCache | None) -> None:
        self.args = (fmu, scenario.plant, disturbance, compensation)
        self.probing, self.cache = probing, cache
        jacobian = scenario.design.form in ("jacobian_transpose", "jacobian_inverse")
        self.read_along = tuple(scenario.plant.jacobian) if jacobian else ()
        self.made: dict[tuple, FMUPlant] = {}

    def get(self, at_states: bool = False, variables: tuple[str, ...] = ()) -> FMUPlant:
        key = (at_states, variables)
        if key not in self.made:
            plant = self.made[key] = fmu_plant(*self.args, at_states=at_states,
                                               variables=variables, probing=self.probing)
            plant.read_along = self.read_along
            if self.cache is not None and plant.probing == "batched":
                plant.memo = self.cache.memo(f"at_states={at_states} "
                                             f"variables={','.join(variables)}")
        return self.made[key]

    def close(self) -> None:
        for plant in self.made.values():
            plant.close()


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

    def J_many(y: np.ndarray) -> np.ndarray:  # at states: y is the first half of the states
        n = len(y)
        values = plant.outputs_along(y, names)  # read in the last probe of F (_Plants)
        if values is None:  # not the points of the last F: probed at y, dy = 0, p centred
            values = plant.outputs_many(np.zeros(n), y, np.zeros((n, m)),
                                        np.tile(center, (n, 1)), names)
        return values.reshape(n, m, m)

    return (jacobian_transpose_form if spec.form == "jacobian_transpose"
            else jacobian_inverse_form)(J_many=J_many)


def _point(point: OperatingPoint, where: _Region, plant: FMUPlant) -> dict[str, Any]:
    """A point for the report: at states, the states and the outputs y, dy there."""
    out: dict[str, Any] = {"t": float(point.t)}
    if where.at_states:
        states = np.concatenate([point.y, point.dy])
        out["states"] = dict(zip(plant.state_names, states.tolist()))
        p = np.array([*(point.p[n] for n in plant.box.names),
                      *(point.variables[n] for n in plant.variables)])
        mapping = plant.mapping
        z = plant.outputs_at(point.t, point.y, point.dy, p, (*mapping.y, *mapping.dy))
        out["y"], out["dy"] = z[: plant.m].tolist(), z[plant.m:].tolist()
    else:
        out["y"], out["dy"] = point.y.tolist(), point.dy.tolist()
    out["p"] = dict(point.p)
    if point.variables:
        out["variables"] = dict(point.variables)
    return out


def _refined(check: PositivityResult, where: _Region, plant: FMUPlant) -> list[dict[str, Any]]:
    """The refined worst points of a check, with the margin of eq. 2 before and after."""
    return [{"start": _point(r.start, where, plant), "end": _point(r.end, where, plant),
             "margin_start": r.value_start - 2.0, "margin_end": r.value_end - 2.0,
             "moved": r.value_end - r.value_start, "evaluations": r.evaluations}
            for r in check.refinements]


@dataclass
class _RegionDesign:
    """The synthesis and check of one region."""

    where: _Region
    plant: FMUPlant
    synthesis: Any
    check: PositivityResult | None = None
    summary: dict[str, Any] = field(default_factory=dict)


def _design_region(where: _Region, plants: _Plants, base_form: GainForm, spec: DesignSpec,
                   scenario: Scenario) -> _RegionDesign:
    plant = plants.get(where.at_states, where.variables)
    form = base_form if base_form.kind == "constant" or plant is plants.get() else \
        _form(spec, plant, scenario)
    synthesis = synthesize_gain(plant, form, where.region, structure=spec.structure,
                                n_samples=spec.samples, seed=spec.seed)
    return _RegionDesign(where, plant, synthesis)


def _checked(design: _RegionDesign, g: float | None) -> _RegionDesign:
    check = design.synthesis.check(1.0 if g is None else g)
    design.check = check
    design.summary = {
        "name": design.where.name, "g_min": design.synthesis.g_min,
        "margin": float(check.margin), "guarantee": check.guarantee,
        "n_points": int(check.n_points),
        "worst_point": _point(check.worst_point, design.where, design.plant),
        "refined": _refined(check, design.where, design.plant)}
    return design


def _majorant(scenario: Scenario, plant: FMUPlant, gain: GainForm,
              store: ProbeCache | None) -> tuple[MajorantCurve, Any, str]:
    """The eq. 51 curve of the gain along the reference, its Theorem 2 bounds (None, and why,
    when ``chi > 0`` on the whole grid: ``a`` too small for this reference); from the probe
    cache when it holds them."""
    spec = scenario.design
    settings = {"gain": [gain.name, gain.kind, gain.scale, gain.constant], "design": spec,
                "reference": scenario.reference, "stop_time": scenario.stop_time}
    kept = store.majorant(settings) if store is not None else None
    if kept is not None:
        return kept
    reference = make_reference(scenario.reference, plant.m)
    rho = np.linspace(0.0, spec.rho_max, spec.n_rho)
    memo, plant.memo = plant.memo, None  # its points are not kept one by one: see there
    bounds, why = None, ""
    try:
        curve = majorant_curve(plant, gain, reference, spec.a, rho,
                               tf=spec.tf or scenario.stop_time,
                               velocity_noise=spec.velocity_noise, n_samples=spec.samples,
                               seed=spec.seed)
        try:
            bounds = tracking_bounds(curve)
        except InputError as exc:  # chi > 0 everywhere: a too small for this reference
            why = str(exc)
    finally:
        plant.memo = memo
    curve = replace(curve, evaluate=None)  # it probes the plant: not for the report
    if store is not None:
        store.keep_majorant(settings, curve, bounds, why)
    return curve, bounds, why


# ---------------------------------------------------------- CS-only plants --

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


# --------------------------------------------------------------- stability --

_EQUATIONS = {"A1": "eq. A4", "A2": "eq. A8 at r = 0", "A3": "eq. A16"}


def _stability(scenario: Scenario) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The thresholds of ``[stability]`` and where the scenario's own parameter lies.

    The plant's values are ``[plant.parameters]``, else the FMU's start values; the gains
    are those of the controller block as the run builds it.
    """
    spec = scenario.stability
    where = f"{scenario.path} [stability]"
    md = read_description(plant_fmu_path(scenario))
    values = parameter_values(md)
    values.update(scenario.plant.parameters)
    block = build_loop(scenario).blocks[spec.controller]
    kinds = {"A1": InverseDynamicsPID, "A2": FeedbackLinearizationLaw, "A3": PDLaw}
    if not isinstance(block, kinds[spec.example]):
        raise InputError(f"{where} controller: Example {spec.example} needs a "
                         f"{kinds[spec.example].__name__} block, {spec.controller!r} is "
                         f"{type(block).__name__}")

    def plant(*names: str) -> list[float]:
        missing = [n for n in names if n not in values]
        if missing:
            raise InputError(f"{where} example: Example {spec.example} needs the plant "
                             f"parameter {missing[0]!r}, which {md.modelName} lacks")
        return [values[n] for n in names]

    if spec.example == "A1":
        symbol, (K, M) = "K", plant("K", "M")
        b = block

        def matrix_of(k):
            return example_a1_matrix(k, b.K_hat, b.Kp, b.Kd, b.Ki, M=M)
        lo, hi = 0.0, max(10.0, 2.0 * K)
    elif spec.example == "A2":
        symbol, (M, K) = "M", plant("M", "K")
        gains = dict(M_hat=block.M_hat, Kp=block.Kp, Kd=block.Kd, g0=block.g0, K=K)

        def matrix_of(mass):
            return example_a2_matrix(mass, **gains)
        lo, hi = 0.01, max(5.0, 2.0 * M)
    else:
        symbol, (R, g, L, H, K) = "R", plant("R", "g", "L", "H", "K")
        if block.matrix is None or not np.array_equal(block.matrix, [[1.0]]):
            raise InputError(f"{where} controller: eq. A16 takes Kp = 2 a^2, Kd = 2 a: the "
                             f"PDLaw {spec.controller!r} needs G = 1")
        if g != R:
            raise InputError(f"{where} example: the threshold of eq. A16 is in R with the "
                             f"amplifier gain g = R (eq. A11); the plant has g = {g:g}, "
                             f"R = {R:g}")
        a = block.a

        def matrix_of(r):
            return example_a3_matrix(a, r, L=L, H=H, K=K)
        lo, hi = 1e-9, max(0.2 * a + 1.0, 2.0 * R)
    value = values[symbol]
    found = thresholds(matrix_of, symbol, lo, hi, n=800)
    paper = scenario.paper_values
    rows = [{"name": t.name, "value": t.value,
             "paper": _paper_number(paper.get(f"threshold:{t.name}")),
             "stable": t.stable, "parameter": symbol, "scenario_value": value,
             "distance": value / t.value - 1.0} for t in found]
    A = matrix_of(value)
    summary = {"example": spec.example, "equation": _EQUATIONS[spec.example],
               "parameter": symbol, "value": value, "stable": spectral_abscissa(A) < 0,
               "spectral_abscissa": spectral_abscissa(A), "range": [lo, hi],
               "eigenvalues": [[float(z.real), float(z.imag)] for z in closed_loop_eigenvalues(A)]}
    return rows, summary


def _paper_number(entry) -> float | list[float] | None:
    if entry is None:
        return None
    return list(entry.value) if isinstance(entry.value, tuple) else entry.value


def _stability_only(scenario: Scenario) -> DesignReport:
    rows, summary = _stability(scenario)
    side = "stable" if summary["stable"] else "unstable"
    named = ", ".join(f"{t['name']} = {t['value']:.6g}" for t in rows) or "no boundary"
    return DesignReport(
        scenario=scenario.name, form=None, g=None, g_min=None, feasible=None,
        margin=math.nan, worst_point={}, guarantee="none", n_points=0, a=None, rho1=None,
        rho2=None, a_breve=None, e_bound=None, de_bound=None, t5=None, t50=None, curve=None,
        message=(f"Example {summary['example']} ({summary['equation']}): {named} in "
                 f"{summary['parameter']} over {summary['range']}; the run's "
                 f"{summary['parameter']} = {summary['value']:g} is on the {side} side"),
        thresholds=tuple(rows), stability=summary)


# ------------------------------------------------------------------ design --

def design_scenario(scenario: Scenario | str, majorant: bool = True, *,
                    probing: str = "batched", cache: bool = True) -> DesignReport:
    """Design a scenario's gain and bounds, and its stability thresholds (see the module
    docstring).

    Parameters
    ----------
    probing : {"batched", "pointwise"}
        How the plant FMU is probed (:func:`~fmi_pd.plant.fmu_plant`): "pointwise" is the
        probing before batching, the reference of ``benchmarks/bench_design.py``.
    cache : bool
        Answer the probes from the probe cache where it holds them, and keep the new ones
        there (:mod:`fmi_pd.scenario.probe_cache`; batched probing only); False probes
        everything (and keeps the results).

    Raises
    ------
    InputError
        No ``[design]`` nor ``[stability]`` table; a design that needs a reference but has
        none; a region naming what the FMU does not have.
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    spec = scenario.design
    if spec is None:
        if scenario.stability is None:
            raise InputError(f"{scenario.path}: no [design] or [stability] table")
        return _stability_only(scenario)
    if scenario.plant.ssp:
        return _uncertified(scenario, f"{scenario.plant.ssp}: the plant is a system of FMUs "
                                      f"(an SSP): the design needs F and f of eq. 1 from one "
                                      f"Model Exchange FMU, so Theorem 2's bound cannot be "
                                      f"certified for it; simulate it and check it against a "
                                      f"stated bound in [[check]] instead")
    fmu = plant_fmu_path(scenario)
    cs_state = _cs_only(fmu)
    if cs_state == "can":
        report = _estimated_design(scenario, fmu)
    elif cs_state == "cannot":
        report = _uncertified(scenario, _cannot_certify(fmu, "cannot"))
    else:
        report = _probed_design(scenario, fmu, majorant, probing, cache)
    if scenario.stability is not None:
        rows, summary = _stability(scenario)
        report = replace(report, thresholds=tuple(rows), stability=summary)
    return report


def _probe_cache(scenario: Scenario, fmu, read: bool) -> ProbeCache:
    """The probe cache's entry of the scenario's design (`read` False: start it empty)."""
    spec = scenario.design
    probes = {k: getattr(spec, k) for k in ("region", "regions", "samples", "seed",
                                            "structure", "disturbance", "compensation")}
    return ProbeCache.for_design(fmu, scenario.plant, scenario.plant_start, probes, read=read)


def _probed_design(scenario: Scenario, fmu, majorant: bool, probing: str,
                   cache: bool) -> DesignReport:
    spec = scenario.design
    disturbance = parameter_box(dict(spec.disturbance)) if spec.disturbance else None
    compensation = scenario.plant.gravity if spec.compensation == "gravity" else ()
    store = _probe_cache(scenario, fmu, read=cache) if probing == "batched" else None
    plants = _Plants(fmu, scenario, disturbance, compensation, probing, store)
    try:
        base = plants.get()
        form = _form(spec, base, scenario)
        regions = [_region(scenario, "", spec.region, base)]
        regions += [_region(scenario, name, table, base) for name, table in spec.regions.items()]
        designs = [_design_region(r, plants, form, spec, scenario) for r in regions]
        synthesis = designs[0].synthesis
        g = spec.g if spec.g is not None else synthesis.g_min
        designs = [_checked(d, g) for d in designs]
        check = designs[0].check
        feasible = g is not None and check.satisfied
        bounds = curve = None
        message = synthesis.message
        if feasible and majorant:
            if scenario.reference is None:
                raise InputError(f"{scenario.path} [design]: the majorant needs a [reference]")
            curve, bounds, why = _majorant(scenario, base, form.scaled(g), store)
            if why:
                message = f"{message}; no bound: {why}"
        elif not feasible:
            message = (f"G = {g if g is not None else 'any g'} * {form.name} fails the positivity "
                       f"condition (eq. 2): margin {check.margin:.4g}; {synthesis.message}")
        first = designs[0].summary
        assumptions = _assumptions(scenario, designs, bounds, g, spec.tf or scenario.stop_time,
                                   base) if bounds else None
        rests_on = _rests_on(scenario, designs, curve, spec.tf or scenario.stop_time)
    finally:
        plants.close()
    if store is not None:
        store.save()
    return DesignReport(
        scenario=scenario.name, form=form.name, g=g, g_min=synthesis.g_min, feasible=feasible,
        margin=float(check.margin), worst_point=first["worst_point"], guarantee=check.guarantee,
        n_points=int(check.n_points), a=spec.a,
        rho1=bounds.rho1 if bounds else None, rho2=bounds.rho2 if bounds else None,
        a_breve=bounds.a_breve if bounds else None, e_bound=bounds.e_bound if bounds else None,
        de_bound=bounds.de_bound if bounds else None, t5=bounds.t5 if bounds else None,
        t50=bounds.t50 if bounds else None, curve=curve, message=message,
        gain=None if g is None or form.kind == "function" else form.scaled(g).portable(),
        refined=tuple(first["refined"]), regions=tuple(d.summary for d in designs[1:]),
        assumptions=assumptions, rests_on=rests_on)


# ------------------------------------------------------- what it rests on --

def _region_name(where: _Region) -> str:
    return f"[design.regions.{where.name}]" if where.name else "[design.region]"


def _region_ranges(scenario: Scenario, where: _Region) -> tuple[dict, tuple[str, ...]]:
    """A region's ranges by FMU variable (``t``, outputs or states, parameters), and the
    variables whose range the scenario gave (the others the design held at one value)."""
    spec, mapping = scenario.design, scenario.plant
    table = spec.regions[where.name] if where.name else spec.region
    box = where.region.box
    m = where.region.m
    names = list(box.names)
    if not where.at_states:  # y1..ym, dy1..dym are the mapped outputs
        names[1: 1 + 2 * m] = [*mapping.y, *mapping.dy]
    ranges = {n: (float(lo), float(hi)) for n, lo, hi in zip(names, box.lower, box.upper)}
    given = ["t"] if "t" in table else []
    if where.at_states:
        given += [n for n in names[1: 1 + 2 * m] if n in table]
    else:
        given += [*(mapping.y if "y" in table else ()), *(mapping.dy if "dy" in table else ())]
    given += list(where.variables)
    return ranges, tuple(given)


def _assumptions(scenario: Scenario, designs: list[_RegionDesign], bounds, g: float,
                 tf: float, base: FMUPlant) -> Assumptions:
    """The hypotheses of Theorem 2 as this design made them (see
    :mod:`fmi_pd.scenario.hypotheses`)."""
    spec, mapping = scenario.design, scenario.plant
    regions = []
    for d in designs:
        ranges, given = _region_ranges(scenario, d.where)
        regions.append(RegionAssumption(_region_name(d.where), ranges, given,
                                        d.where.variables, bool(d.check.satisfied)))
    m, h = mapping.m, scenario.step
    times = h * np.arange(int(math.floor(tf / h + 1e-9)) + 1)
    sample = make_reference(scenario.reference, m)(times)
    reference = {}
    for channel, values in zip(("r", "dr", "ddr"), sample):
        for name, column in zip(vector_names(channel, m), np.asarray(values).reshape(len(times), m).T):
            reference[name] = (float(column.min()), float(column.max()))
    md = base.md
    inputs = {v.name: float(scenario.plant_start.get(v.name, v.start or 0.0))
              for v in md.modelVariables
              if v.causality == "input" and v.type in ("Real", "Float64")
              and v.name not in (*mapping.u, *mapping.d)}
    return Assumptions(
        a=float(bounds.a), rho1=float(bounds.rho1), rho2=float(bounds.rho2),
        a_breve=float(bounds.a_breve), regions=tuple(regions), box=dict(mapping.uncertain),
        disturbance={k: tuple(v) for k, v in spec.disturbance.items()}, inputs=inputs,
        horizon=(0.0, float(tf)), reference=reference,
        velocity_noise=float(spec.velocity_noise))


def _rests_on(scenario: Scenario, designs: list[_RegionDesign], curve, tf: float
              ) -> tuple[str, ...]:
    """What the guarantee rests on, one line each: per region the points eq. 2 was
    evaluated at (all vertices of Lemmas 2-4, or sampled), the worst refined by L-BFGS-B,
    the variables given and those held; the majorant's samples."""
    lines = []
    for d in designs:
        check = d.check
        ranges, given = _region_ranges(scenario, d.where)
        held = [f"{n} = {lo:.4g}" for n, (lo, hi) in ranges.items() if n not in given]
        kind = ("every vertex of Lemmas 2-4" if check.guarantee == "vertex" else
                "sampled points")
        refined = len(check.refinements)
        lines.append(
            f"eq. 2 over {_region_name(d.where)}: {check.n_points} {kind}"
            f"{f', the {refined} worst refined by L-BFGS-B' if refined else ''}; given: "
            f"{', '.join(given) or 'none'}; held: {', '.join(held) or 'none'}"
            f"{'' if check.satisfied else ' (eq. 2 fails there at the g used)'}")
    if curve is not None:
        lines.append(f"majorant (eq. 51): {curve.n_samples} sampled points per rho over t in "
                     f"[0, {tf:g}], the box and the ellipsoid ||x||_P = rho, the best refined "
                     f"by L-BFGS-B")
    return tuple(lines)
