"""Theorem 2's hypotheses, held against every run whose checks use its bounds.

Theorem 2 (eq. 45) bounds ``||e|| <= rho1 / a`` and ``||de|| <= sqrt(2) rho1`` only under the
hypotheses the design was computed for. :class:`Assumptions` (made by the design step) states
them; :class:`HypothesisMonitor` reduces a run's rows to whether each held, online and
vectorized over time and points like :class:`~fmi_pd.scenario.checks.CheckMonitor` (the
rows come in chunks, nothing is kept):

``parameters``
    the point's box parameters inside ``[plant.uncertain]`` (the vertices of Lemma 2);
``region``
    the state inside a design region over which eq. 2 holds at the gain used
    (``[design.region]`` or a ``[design.regions.NAME]``): ``t``, ``y``, ``dy`` (or the states
    the region names) and the parameters it samples. A coordinate the region does not give
    was held at one value by the design, so the run must stay at that value;
``disturbance``
    each disturbance input ``d`` inside its ``[design] disturbance`` range, every other
    plant input at the value the design probed it with;
``reference``
    ``t`` within the majorant's interval ``[t0, tf]`` (eq. 51) and the tracked reference
    ``r, dr, ddr`` within the ranges the majorant met on it;
``law``
    the loop is the one of eq. 18: the plant's ``u`` is the PD law's output (no actuator,
    PWM or saturation between, Remark 12), the law reads the plant's ``y`` and its ``dy`` to
    within the velocity noise of Theorem 3, it runs continuously (no sample time), and
    ``a >= a_breve``;
``basin``
    the initial error inside the majorant's basin: ``||x0||_P <= rho1`` for a bound at all
    times (eq. 45, first case), ``||x0||_P < rho2`` for a final value, which eq. 45 bounds
    only as ``t -> infinity``; ``||x||_P^2 = |a e|^2 + |a e + de|^2`` (eq. 37).

A value is outside a range when it is beyond it by more than ``1e-9`` of the range's scale
(round-off of the same computation on another path is not a violation); NaN is outside.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

__all__ = ["RegionAssumption", "Assumptions", "Broken", "HypothesisResult",
           "HypothesisPlan", "HypothesisMonitor", "plan_hypotheses", "held_hypotheses", "KINDS"]

#: The hypotheses, in the order they are reported.
KINDS = ("parameters", "law", "basin", "region", "disturbance", "reference")

_RELATIVE = 1e-9


@dataclass(frozen=True)
class RegionAssumption:
    """A design region as the guarantee uses it.

    Attributes
    ----------
    name : str
        ``[design.region]`` or ``[design.regions.NAME]``.
    ranges : mapping of str to (float, float)
        ``t`` and FMU variables (outputs ``y, dy``, states, parameters) to their ranges.
    given : tuple of str
        The variables whose range the scenario gave; the others were held at one value.
    parameters : tuple of str
        The variables that are FMU parameters (constant along a run).
    backs : bool
        Eq. 2 holds over the region at the gain used: a run inside it is covered.
    """

    name: str
    ranges: Mapping[str, tuple[float, float]]
    given: tuple[str, ...]
    parameters: tuple[str, ...] = ()
    backs: bool = True


@dataclass(frozen=True)
class Assumptions:
    """What a design's Theorem 2 bounds rest on (plain, picklable data).

    Attributes
    ----------
    a, rho1, rho2, a_breve : float
        The design parameter and the majorant's equilibria and tangency (eq. 45).
    regions : tuple of RegionAssumption
    box : mapping
        ``[plant.uncertain]``.
    disturbance : mapping
        The disturbance inputs ``d`` to their design ranges.
    inputs : mapping
        The plant's other Real inputs to the values the design probed them with.
    horizon : (float, float)
        ``[t0, tf]`` of the majorant's maximisation (eq. 51).
    reference : mapping
        ``r1.., dr1.., ddr1..`` (``r, dr, ddr`` for one channel) to the range of the
        reference over ``[t0, tf]`` on the scenario's time grid.
    velocity_noise : float
        Theorem 3's bound on the velocity measurement noise (0: none).
    """

    a: float
    rho1: float
    rho2: float
    a_breve: float
    regions: tuple[RegionAssumption, ...]
    box: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    disturbance: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    inputs: Mapping[str, float] = field(default_factory=dict)
    horizon: tuple[float, float] = (0.0, math.inf)
    reference: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    velocity_noise: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready (``inf`` as None)."""
        def clean(x):
            if isinstance(x, float) and not math.isfinite(x):
                return None
            if isinstance(x, dict):
                return {k: clean(v) for k, v in x.items()}
            if isinstance(x, (list, tuple)):
                return [clean(v) for v in x]
            return x
        return clean(asdict(self))


@dataclass(frozen=True)
class Broken:
    """A hypothesis that did not hold: which, when (the first time), and the line saying so."""

    kind: str
    time: float
    text: str


@dataclass(frozen=True)
class HypothesisResult:
    """Whether Theorem 2's hypotheses held along one run.

    Attributes
    ----------
    broken : tuple of Broken
        Every hypothesis that did not hold, the earliest first (the basin aside: see
        :meth:`first_broken`).
    region : str
        The region that held the whole run ('' if none did).
    x0 : float
        ``||x0||_P`` of the run's first row (NaN if it has none).
    rho1, rho2 : float
    """

    broken: tuple[Broken, ...]
    region: str
    x0: float
    rho1: float
    rho2: float

    def first_broken(self, kind: str = "max") -> str:
        """The first broken hypothesis for a check of `kind` ('' if Theorem 2 applies): a
        bound at all times (``max``) needs ``||x0||_P <= rho1``, a final value ``< rho2``."""
        basin = self._basin(kind)
        if basin:
            return basin
        return self.broken[0].text if self.broken else ""

    def _basin(self, kind: str) -> str:
        x0, rho1, rho2 = self.x0, self.rho1, self.rho2
        if not math.isfinite(x0):
            return "the run has no initial error (no first row)"
        if x0 >= rho2 * (1 - _RELATIVE):
            return (f"the initial error ||x0||_P = {x0:.4g} is outside the majorant's basin "
                    f"(rho2 = {rho2:.4g})")
        if kind == "max" and x0 > rho1 * (1 + _RELATIVE) + 1e-300:
            return (f"the initial error ||x0||_P = {x0:.4g} exceeds rho1 = {rho1:.4g}: "
                    f"Theorem 2 bounds the error only as t -> infinity (x0 is within "
                    f"rho2 = {rho2:.4g})")
        return ""

    def as_dict(self, kind: str = "max") -> dict[str, Any]:
        return {"applies": not self.first_broken(kind), "first_broken": self.first_broken(kind),
                "region": self.region, "x0_P": None if not math.isfinite(self.x0) else self.x0,
                "rho1": self.rho1, "rho2": None if not math.isfinite(self.rho2) else self.rho2,
                "broken": [asdict(b) for b in self.broken]}


# ------------------------------------------------------------------ the plan --

@dataclass(frozen=True)
class _Bound:
    """One range a run must stay in: ``column`` (minus ``minus``), or a constant per point."""

    kind: str
    label: str
    lo: float
    hi: float
    column: str = ""  # '' for a constant (``values``, one per point)
    minus: str = ""
    group: str = ""  # the region
    message: str = ""  # a format with {label}, {t}, {v}, {lo}, {hi}


@dataclass(frozen=True)
class HypothesisPlan:
    """The hypotheses of :class:`Assumptions` on the signals of one loop (plain data).

    Attributes
    ----------
    bounds : tuple
        The ranges of signals (and of constants: parameters) a run must stay in.
    constants : mapping
        For a constant bound, its value at the scenario's own parameters, and the
        parameter whose point value overrides it.
    structural : tuple of str
        Hypotheses that fail whatever the run (a sampled law, no PD law, ``a < a_breve``).
    error : (str, str)
        The columns of the PD law's ``e`` and ``de`` (for ``||x0||_P``).
    regions : tuple of (str, bool)
        Each region's name and whether it backs the bound.
    """

    assumptions: Assumptions
    bounds: tuple[_Bound, ...]
    constants: Mapping[str, float]
    structural: tuple[str, ...]
    error: tuple[tuple[str, ...], tuple[str, ...]]
    regions: tuple[tuple[str, bool], ...]

    @property
    def columns(self) -> list[str]:
        """Every column the plan reads (``time`` first)."""
        names = ["time"]
        for b in self.bounds:
            for c in (b.column, b.minus):
                if c and c not in names:
                    names.append(c)
        for c in (*self.error[0], *self.error[1]):
            if c not in names:
                names.append(c)
        return names


_REGION = ("{label} left the design region {group} at t = {t:.4g} ({label} = {v:.4g}, "
           "region [{lo:.4g}, {hi:.4g}])")
_HELD = ("{label} left the design region {group} at t = {t:.4g} ({label} = {v:.4g}; the "
         "region holds it at {lo:.4g}: give its range to cover it)")


def plan_hypotheses(scenario: Any, assumptions: Assumptions, loop: Any,
                    parameters: Mapping[str, float]) -> HypothesisPlan:
    """The hypotheses on the signals of `loop` (a scenario's :func:`build_loop`).

    Parameters
    ----------
    scenario : Scenario
    assumptions : Assumptions
    loop : Loop
        Its wiring says where the plant's inputs and the PD law's inputs come from.
    parameters : mapping
        The plant's parameter values of the scenario's own run (its ``[plant.parameters]``
        and start values over the FMU's), which a point's overrides replace.
    """
    from fmi_pd.blocks import PDLaw

    A = assumptions
    bounds: list[_Bound] = []
    structural: list[str] = []
    sources = loop.sources
    mapping = scenario.plant

    def column(block: str, port: str) -> str:
        return f"{block}.{port}"

    constants = dict(parameters)
    for name, (lo, hi) in A.box.items():
        bounds.append(_Bound("parameters", name, lo, hi, message=(
            "{label} = {v:.6g} is outside the uncertain box [{lo:.6g}, {hi:.6g}]")))
    for region in A.regions:
        for name, (lo, hi) in region.ranges.items():
            if name in region.parameters:
                col = ""
            else:
                col = "time" if name == "t" else column("plant", name)
            message = _REGION if name in region.given else _HELD
            bounds.append(_Bound("region", name, lo, hi, column=col, group=region.name,
                                 message=message))
    for name, (lo, hi) in A.disturbance.items():
        source = sources.get(("plant", name))
        if source is None:
            continue
        bounds.append(_Bound("disturbance", name, lo, hi, column=column(*source), message=(
            "the disturbance {label} left its design range at t = {t:.4g} ({label} = {v:.4g},"
            " range [{lo:.4g}, {hi:.4g}])")))
    for name, value in A.inputs.items():
        source = sources.get(("plant", name))
        if source is None:
            continue
        bounds.append(_Bound("disturbance", name, value, value, column=column(*source),
                             message=("the plant's input {label} = {v:.4g} at t = {t:.4g}; "
                                      "the design probed it at {lo:.4g}")))
    t0, tf = A.horizon
    bounds.append(_Bound("reference", "t", t0, tf, column="time", message=(
        "the run goes past the majorant's interval [{lo:.4g}, {hi:.4g}] of eq. 51 (t = "
        "{t:.4g})")))

    laws = [(name, b) for name, b in loop.blocks.items() if isinstance(b, PDLaw)]
    error: tuple[tuple[str, ...], tuple[str, ...]] = ((), ())
    if len(laws) != 1:
        structural.append(f"the loop has {len(laws)} PD laws of eq. 18 (Theorem 2 is about "
                          f"one): {', '.join(n for n, _ in laws) or 'none'}")
    else:
        name, law = laws[0]
        m = law.m
        e_names = law.output_names[law.r: law.r + m]
        de_names = law.output_names[law.r + m: law.r + 2 * m]
        error = (tuple(column(name, n) for n in e_names), tuple(column(name, n) for n in de_names))
        if law.sample_time is not None:
            structural.append(f"the PD law {name!r} is sampled every {law.sample_time:g} s: "
                              f"Theorem 2 is about the continuous law of eq. 18")
        u_names = law.output_names[: law.r]
        for plant_u, law_u in zip(mapping.u, u_names):
            source = sources.get(("plant", plant_u))
            if source is None or source == (name, law_u):
                continue
            bounds.append(_Bound("law", plant_u, 0.0, 0.0, column=column(*source),
                                 minus=column(name, law_u), message=(
                f"the plant's input {plant_u} is {source[0]}.{source[1]}, not the PD law's "
                f"{law_u}: they differ by {{v:.4g}} at t = {{t:.4g}} (Theorem 2 is about "
                f"u of eq. 18 reaching the plant)")))
        ports = law.input_names
        for i in range(m):
            for plant_port, law_port, noise in (
                    (mapping.y[i], ports[2 * m + i], 0.0),
                    (mapping.dy[i], ports[3 * m + i], A.velocity_noise)):
                source = sources.get((name, law_port))
                if source is None or source == ("plant", plant_port):
                    continue
                what = "position" if plant_port in mapping.y else "velocity"
                allowed = (f"more than the velocity noise {noise:g} of Theorem 3" if noise else
                           "while Theorem 2 assumes it exact" if what == "position" else
                           "while the design assumed no velocity noise (Theorem 3)")
                bounds.append(_Bound("law", law_port, -noise, noise, column=column(*source),
                                     minus=column("plant", plant_port), message=(
                    f"the PD law's {what} {law_port} ({source[0]}.{source[1]}) differs from "
                    f"the plant's {plant_port} by {{v:.4g}} at t = {{t:.4g}}, {allowed}")))
        for i, channel in enumerate(("r", "dr")):
            for k in range(m):
                port = ports[i * m + k]
                source = sources.get((name, port))
                if source is None or port not in A.reference:
                    continue
                lo, hi = A.reference[port]
                bounds.append(_Bound("reference", port, lo, hi, column=column(*source),
                                     message=_REFERENCE))
        reference_block = sources.get((name, ports[0]), (None,))[0]
        block = loop.blocks.get(reference_block)
        for key, (lo, hi) in A.reference.items():
            if key.startswith("ddr") and block is not None and key in block.output_names:
                bounds.append(_Bound("reference", key, lo, hi,
                                     column=column(reference_block, key), message=_REFERENCE))
    if math.isfinite(A.a_breve) and A.a < A.a_breve * (1 - _RELATIVE):
        structural.append(f"a = {A.a:g} is below a_breve = {A.a_breve:.4g}: Theorem 2 needs "
                          f"a >= a_breve")
    regions = tuple((r.name, r.backs) for r in A.regions)
    return HypothesisPlan(A, tuple(bounds), constants, tuple(structural), error, regions)


_REFERENCE = ("the reference {label} left the range the majorant met on it at t = {t:.4g} "
              "({label} = {v:.4g}, range [{lo:.4g}, {hi:.4g}])")


# --------------------------------------------------------------- the monitor --

def _outside(v: np.ndarray, lo: float, hi: float) -> np.ndarray:
    eps = _RELATIVE * max(1.0, abs(lo), abs(hi))
    with np.errstate(invalid="ignore"):
        return ~((v >= lo - eps) & (v <= hi + eps))


class HypothesisMonitor:
    """A plan's hypotheses reduced online over the rows of a run of ``N`` points.

    Parameters
    ----------
    plan : HypothesisPlan
    names : sequence of str
        The run's signal names (``time`` first).
    points : sequence of mapping
        Each point's parameter overrides (``{}``: the scenario's own values).

    Attributes
    ----------
    columns : list of int
        The columns (indices into `names`) the monitor reads: :meth:`consume` takes them in
        this order.
    """

    def __init__(self, plan: HypothesisPlan, names: Sequence[str],
                 points: Sequence[Mapping[str, float]]) -> None:
        self.plan, self.n = plan, len(points)
        index = {name: i for i, name in enumerate(names)}
        wanted = [c for c in plan.columns if c in index]
        self.columns = [index[c] for c in wanted]
        where = {c: i for i, c in enumerate(wanted)}
        self._where = where
        self.first = np.full((len(plan.bounds), self.n), -1, dtype=np.int64)
        self.time = np.full((len(plan.bounds), self.n), np.nan)
        self.value = np.full((len(plan.bounds), self.n), np.nan)
        self.x0 = np.full(self.n, np.nan)
        self._missing: list[str] = []
        for b, bound in enumerate(plan.bounds):
            if bound.column:
                if bound.column not in where or (bound.minus and bound.minus not in where):
                    self._missing.append(f"no signal {bound.column!r} to check {bound.label}")
                continue
            for i, point in enumerate(points):  # a constant: the point's parameter value
                v = float(point.get(bound.label, plan.constants.get(bound.label, math.nan)))
                if _outside(np.array(v), bound.lo, bound.hi):
                    self.first[b, i], self.time[b, i], self.value[b, i] = 0, \
                        plan.assumptions.horizon[0], v
        self._errors = all(c in where for c in (*plan.error[0], *plan.error[1])) and \
            bool(plan.error[0])

    def consume(self, rows: np.ndarray, first: int, limits: np.ndarray) -> None:
        """Rows ``first ..`` of the run (``(r, k, N)``, or ``(r, k)`` for one point, in the
        order of :attr:`columns`); a point's rows from ``limits[point]`` on are not its own."""
        if rows.ndim == 2:
            rows = rows[:, :, None]
        r = rows.shape[0]
        if r == 0:
            return
        where = self._where
        valid = (first + np.arange(r))[:, None] < np.asarray(limits)[None, :]
        times = rows[:, where["time"], :]
        cols = np.arange(self.n)
        if first == 0 and self._errors:
            a = self.plan.assumptions.a
            e = np.array([rows[0, where[c], :] for c in self.plan.error[0]])
            de = np.array([rows[0, where[c], :] for c in self.plan.error[1]])
            with np.errstate(over="ignore", invalid="ignore"):
                x0 = np.sqrt(((a * e) ** 2).sum(axis=0) + ((a * e + de) ** 2).sum(axis=0))
            self.x0 = np.where(valid[0], x0, self.x0)
        for b, bound in enumerate(self.plan.bounds):
            if not bound.column or bound.column not in where or \
                    (bound.minus and bound.minus not in where):
                continue
            open_ = self.first[b] < 0
            if not open_.any():
                continue
            v = rows[:, where[bound.column], :]
            if bound.minus:
                with np.errstate(over="ignore", invalid="ignore"):
                    scale = np.abs(rows[:, where[bound.minus], :])
                    v = v - rows[:, where[bound.minus], :]
                # a difference is compared relative to the signal's size
                eps = _RELATIVE * np.maximum(1.0, scale)
                with np.errstate(invalid="ignore"):
                    bad = ~((v >= bound.lo - eps) & (v <= bound.hi + eps))
            else:
                bad = _outside(v, bound.lo, bound.hi)
            bad &= valid
            hit = bad.any(axis=0) & open_
            if not hit.any():
                continue
            at = np.argmax(bad, axis=0)
            self.first[b] = np.where(hit, first + at, self.first[b])
            self.time[b] = np.where(hit, times[at, cols], self.time[b])
            self.value[b] = np.where(hit, v[at, cols], self.value[b])

    def results(self) -> list[HypothesisResult]:
        """Every point's :class:`HypothesisResult`."""
        A, plan = self.plan.assumptions, self.plan
        out = []
        for i in range(self.n):
            broken: list[Broken] = [Broken("law", A.horizon[0], text)
                                    for text in (*plan.structural, *self._missing)]
            region_broken: dict[str, Broken] = {}
            for b, bound in enumerate(plan.bounds):
                if self.first[b, i] < 0:
                    continue
                item = Broken(bound.kind, float(self.time[b, i]), bound.message.format(
                    label=bound.label, t=self.time[b, i], v=self.value[b, i], lo=bound.lo,
                    hi=bound.hi, group=bound.group))
                if bound.kind == "region":
                    held = region_broken.get(bound.group)
                    if held is None or item.time < held.time:
                        region_broken[bound.group] = item
                else:
                    broken.append(item)
            backing = [name for name, backs in plan.regions if backs]
            inside = [name for name in backing if name not in region_broken]
            if not inside:
                if backing:  # the region that held the run the longest
                    broken.append(max((region_broken[n] for n in backing),
                                      key=lambda item: item.time))
                else:
                    broken.append(Broken("region", A.horizon[0], "eq. 2 holds at the gain "
                                         "used over no design region"))
            broken.sort(key=lambda item: (item.time, KINDS.index(item.kind)))
            out.append(HypothesisResult(tuple(broken), inside[0] if inside else "",
                                        float(self.x0[i]), A.rho1, A.rho2))
        return out


def held_hypotheses(plan: HypothesisPlan, result: np.ndarray) -> HypothesisResult:
    """The hypotheses of `plan` along one recorded run (its whole result)."""
    from fmi_pd.scenario.checks import result_rows

    names = list(result.dtype.names)
    monitor = HypothesisMonitor(plan, names, [{}])
    monitor.consume(result_rows(result, monitor.columns), 0, np.array([len(result)]))
    return monitor.results()[0]
