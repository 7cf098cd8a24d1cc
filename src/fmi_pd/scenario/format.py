"""Scenarios: one TOML file describes a control loop, its design and its checks.

A scenario names the plant FMU and how it maps onto eq. 1 (``[plant]``, see
:mod:`fmi_pd.plant.mapping`), the reference (``[reference]``), any further blocks of the loop
(``[blocks.NAME]``), how they connect (``[connect]``), the design of the gain and bounds
(``[design]``), the stability thresholds of an appendix example (``[stability]``), the
checks that gate CI (``[[check]]``) and the paper's values for the report (``[paper]``)::

    [scenario]
    title = "Application 4, a = 5"
    paper = "eqs. 77-78, Figures 36-38"
    stop_time = 20.0
    step = 1e-3
    # master = "jacobi"      # the controller sees y one step late, as libcosim's master

    [plant]
    fmu = "ScalarTV"         # or ssp = "system.ssp": several FMUs, names "component.variable"
    u = ["u"]
    y = ["y"]
    dy = ["dy"]

    [reference]
    kind = "bessel"
    times = [0, 1, 3, 6]
    values = [0, 0, 1, 1]
    omega_b = 3.0

    [blocks.pd]
    type = "PDLaw"
    a = 5.0
    G = 3.0

    [connect]
    "pd.r" = "ref.r"
    "pd.dr" = "ref.dr"
    "pd.y" = "plant.@y"      # @y, @dy, @u, @d, @jacobian, @gravity: the [plant] lists
    "pd.dy" = "plant.@dy"
    "plant.@u" = "pd.u"

    [[check]]
    signal = "pd.e"
    bound = "theorem2.e"     # or a number
    # require_hypotheses = false   # a broken hypothesis of Theorem 2 only noted, not a FAIL

    [stability]   # an appendix example: `fmi-pd design` computes its thresholds
    example = "A3"
    controller = "pd"

    [paper]   # a printed value, what it is compared with, and the verdict (see PaperValue)
    "ratio:max:pd.e/app4_a10" = { value = 4.08, verdict = "unprinted", explanation = "..." }

The design region ``[design.region]`` (and any further ``[design.regions.NAME]``, reported
beside it) ranges over ``t``, the mapped outputs ``y`` and ``dy``, and any variable of the
FMU by name, each a ``[min, max]`` or a number:

* continuous states (``beta1 = [-3.14, 3.14]``): the design then sets the states directly,
  the states the region does not name held at their start values (``[plant] start``, else
  the FMU's), and ``y, dy`` are the outputs at those states; a region names states or
  ``y``/``dy``, not both. This is how a workspace law (outputs: the pose) is designed over
  the paper's joint box (eqs. 64-65): the pose does not determine the joints.
* parameters not in ``[plant.uncertain]``: sampled over their range (the uncertain box is
  enumerated at its vertices, Lemma 2; a region samples and refines).

The names are checked against the FMU when the design runs.

A check of a Theorem 2 bound (``theorem2.e``, ``theorem2.de``) also holds the run against
the theorem's hypotheses (the state inside a design region, the disturbance and the
reference inside what the design assumed, the loop that of eq. 18, the initial error inside
the basin; :mod:`fmi_pd.scenario.hypotheses`): its verdict says whether the theorem applied,
and a broken hypothesis fails it unless ``require_hypotheses = false``.

Loading checks every key and type and names the first bad one (file, table, key);
:func:`load_scenario` returns a :class:`Scenario`, plain data that a worker process can
receive. Building and running the loop is :mod:`fmi_pd.scenario.runs`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

from fmi_pd.design.references import MAX_OMEGA_B
from fmi_pd.errors import InputError
from fmi_pd.plant.mapping import PlantMapping, mapping_from_table
from fmi_pd.scenario.expressions import parse_expression
from fmi_pd.tables import REQUIRED, Table, load_toml

__all__ = ["Scenario", "Check", "DesignSpec", "StabilitySpec", "PaperValue", "ReferenceSpec",
           "load_scenario", "scenario_from_dict", "CHECK_KINDS", "REFERENCE_KINDS",
           "DESIGN_FORMS", "STABILITY_EXAMPLES", "VERDICTS", "MAX_STEPS", "MAX_SAMPLES",
           "MAX_RHO_POINTS", "DEFAULT_TIMEOUT"]

#: ``max``: max over time <= bound; ``final``: the last value <= bound; ``diverges``: the max
#: exceeds ``threshold`` (or the run stops); ``settles``: below ``threshold`` for good from a
#: time <= bound [s] (a settling time, Remark 4).
CHECK_KINDS = ("max", "final", "diverges", "settles")
#: The wall-clock limit of one run when the scenario gives none (``[scenario] timeout``) [s].
DEFAULT_TIMEOUT = 600.0
REFERENCE_KINDS = ("expression", "bessel", "spline", "constant")
DESIGN_FORMS = ("identity", "diagonal", "jacobian_transpose", "jacobian_inverse", "constant",
                "nominal_inverse", "pseudo_inverse")
#: The appendix examples whose stability threshold ``[stability]`` computes (eqs. A4, A8, A16).
STABILITY_EXAMPLES = ("A1", "A2", "A3")
#: Verdicts of a ``[paper]`` entry: the computed value agrees within the stated tolerance;
#: the printed value is a misprint (explained); it depends on a signal the paper does not
#: print (explained, ours stated).
VERDICTS = ("agrees", "misprint", "unprinted")
_TOP = {"scenario", "plant", "reference", "blocks", "connect", "design", "stability", "check",
        "paper"}
_SCENARIO = {"title", "paper", "stop_time", "step", "integrator", "master", "seed",
             "description", "timeout"}
_REFERENCE = {"kind", "r", "dr", "ddr", "times", "values", "omega_b", "degree", "value",
              "time_scale", "left_extension", "left_start"}
_DESIGN = {"form", "weights", "G0", "g", "a", "region", "regions", "samples", "seed", "rho_max",
           "n_rho", "compensation", "velocity_noise", "structure", "disturbance", "tf"}
_REGION_KEYWORDS = ("t", "y", "dy")
# [paper] keys: the computed value each printed number is compared with in REPORT.md
_PAPER_KEY = re.compile(r"(max|final|initial):[\w.@()]+|design:(g_min|g|rho1|rho2|e_bound|"
                        r"de_bound|t5|t50|a_breve|margin)|ratio:(max|final):[\w.@()]+/[\w-]+|"
                        r"threshold:[\w*]+")
_PAPER_ENTRY = {"value", "tolerance", "verdict", "explanation"}
_CHECK = {"name", "signal", "kind", "bound", "after", "expect", "threshold",
          "require_hypotheses"}


@dataclass(frozen=True)
class ReferenceSpec:
    """The ``[reference]`` table: ``r, dr, ddr`` of the loop (block ``ref``)."""

    kind: str
    r: tuple[str, ...] = ()
    dr: tuple[str, ...] = ()
    ddr: tuple[str, ...] = ()
    times: tuple[float, ...] = ()
    values: tuple = ()
    omega_b: float = 0.0
    degree: int = 3
    value: tuple[float, ...] = ()
    time_scale: float = 1.0
    left_extension: float = 0.0
    left_start: tuple[float, ...] = ()


@dataclass(frozen=True)
class DesignSpec:
    """The ``[design]`` table: the gain form of Remark 6 and the majorant of eq. 51."""

    form: str
    a: float
    weights: tuple[float, ...] = ()
    G0: tuple = ()
    g: float | None = None
    # t: float or (t0, t1); y, dy: ranges; any other key: an FMU variable's (min, max)
    region: Mapping[str, Any] = field(default_factory=dict)
    regions: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)  # reported beside
    samples: int = 512
    seed: int = 0
    rho_max: float = 100.0
    n_rho: int = 50
    compensation: str = "none"
    velocity_noise: float = 0.0
    structure: str = "vertex"
    disturbance: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    tf: float | None = None


@dataclass(frozen=True)
class StabilitySpec:
    """The ``[stability]`` table: which appendix analysis gives the scenario's thresholds.

    ``example`` is one of :data:`STABILITY_EXAMPLES`; the analysis takes the plant's
    parameters from ``[plant.parameters]`` (else the FMU's start values) and the controller's
    gains from the block ``controller``.
    """

    example: str
    controller: str


@dataclass(frozen=True)
class PaperValue:
    """A ``[paper]`` entry: a printed number, and the verdict of the comparison with ours.

    Written ``key = number`` (no verdict stated) or ``key = { value = ..., verdict = ...,
    tolerance = ..., explanation = ... }``; ``value`` is a number or a printed band
    ``[low, high]``. ``verdict = "agrees"`` needs a relative ``tolerance`` (a band: inside
    it); ``"misprint"`` and ``"unprinted"`` need an ``explanation``.
    """

    value: float | tuple[float, float]
    verdict: str | None = None
    tolerance: float | None = None
    explanation: str = ""


@dataclass(frozen=True)
class Check:
    """One ``[[check]]``: a bound on the norm of some result columns."""

    name: str
    signal: tuple[str, ...]
    kind: str = "max"
    bound: float | str | None = None
    after: float = 0.0
    expect: str = "hold"
    threshold: float | None = None  # settles: the level to stay below
    #: a Theorem 2 bound fails when one of the theorem's hypotheses broke (the default for
    #: ``theorem2.*`` bounds; see :mod:`fmi_pd.scenario.hypotheses`)
    require_hypotheses: bool = False

    @property
    def of_theorem2(self) -> bool:
        """Whether the bound is one of Theorem 2's (``theorem2.e``, ``theorem2.de``)."""
        return isinstance(self.bound, str) and self.bound.startswith("theorem2.")


@dataclass(frozen=True)
class Scenario:
    """A loaded scenario: plain, picklable data (see the module docstring for the format)."""

    path: Path
    title: str
    paper: str
    stop_time: float
    step: float
    integrator: str
    seed: int
    plant: PlantMapping
    plant_kind: str
    plant_start: Mapping[str, float]
    reference: ReferenceSpec | None
    blocks: Mapping[str, Mapping[str, Any]]
    connect: Mapping[str, Any]
    design: DesignSpec | None
    checks: tuple[Check, ...]
    paper_values: Mapping[str, PaperValue]
    stability: StabilitySpec | None = None
    timeout: float = DEFAULT_TIMEOUT  # wall-clock limit of one run [s]
    master: str = "gauss-seidel"  # or "jacobi": the controller sees y one step late

    @property
    def name(self) -> str:
        return self.path.stem

    def with_parameters(self, values: Mapping[str, float]) -> Scenario:
        """The same scenario with some plant parameters set (a vertex of the box, say)."""
        parameters = {**self.plant.parameters, **values}
        return replace(self, plant=replace(self.plant, parameters=parameters))

    def resolve(self, relative: str) -> Path:
        """A path of the scenario, relative to the scenario file."""
        return (self.path.parent / relative).resolve()


# ------------------------------------------------------------------- tables --

#: Sizes beyond which a scenario cannot be right (they would take days or terabytes).
MAX_STEPS = 100_000_000
MAX_SAMPLES = 1_000_000
MAX_RHO_POINTS = 100_000


def _reference(table: Table, m: int) -> ReferenceSpec:
    table.allow(_REFERENCE)
    kind = table.str("kind", choices=REFERENCE_KINDS)
    spec: dict[str, Any] = {"kind": kind,
                            "time_scale": table.float("time_scale", 1.0, positive=True),
                            "left_extension": table.float("left_extension", 0.0, minimum=0.0)}
    if "left_start" in table:
        spec["left_start"] = table.floats("left_start", length=m)
    if kind == "expression":
        for key in ("r", "dr", "ddr"):
            spec[key] = table.strings(key)
            if spec[key] and len(spec[key]) != m:
                raise table.error(key, f"{len(spec[key])} expressions for m = {m}")
            for text in spec[key]:  # refused here, not during a run
                try:
                    parse_expression(text)
                except InputError as exc:
                    raise table.error(key, str(exc)) from None
        if not spec["r"]:
            raise table.error("r", "missing (one expression of t per output)")
    elif kind in ("bessel", "spline"):
        spec["times"] = table.floats("times", REQUIRED)
        if len(spec["times"]) < 2 or any(b <= a for a, b in zip(spec["times"], spec["times"][1:])):
            raise table.error("times", "must be at least 2 strictly increasing numbers")
        values = table.matrix("values")
        if len(values) != len(spec["times"]) or len(values[0]) != m:
            raise table.error("values", f"must have {len(spec['times'])} rows of {m} (one per "
                                        f"time, one column per output)")
        spec["values"] = values
        if kind == "bessel":
            spec["omega_b"] = table.float("omega_b", positive=True, maximum=MAX_OMEGA_B)
        else:
            spec["degree"] = table.int("degree", 3, minimum=2, maximum=3)
    else:
        spec["value"] = table.floats("value", REQUIRED, length=m)
    return ReferenceSpec(**spec)


def _ranges(table: Table, key: str, m: int) -> Any:
    """A region's ``y`` or ``dy``: one ``[min, max]`` for all, or one per output."""
    value = table.get(key)
    if value is None:
        return None
    if isinstance(value, list) and value and all(isinstance(v, list) for v in value):
        if len(value) != m:
            raise table.error(key, f"{len(value)} ranges for m = {m} outputs")
        return tuple(table.interval(key, v) for v in value)
    return table.interval(key, value)


def _region(table: Table, m: int, uncertain: Mapping[str, Any]) -> dict[str, Any]:
    """A design region: ``t``, ``y``, ``dy`` and FMU variables by name (see the module
    docstring; the names are checked against the FMU when the design runs)."""
    region: dict[str, Any] = {}
    for key in table.keys():
        value = table.get(key)
        if key in ("y", "dy"):
            region[key] = _ranges(table, key, m)
        elif key in uncertain:
            raise table.error(key, "is in [plant.uncertain], whose vertices the design "
                                   "enumerates; a region samples its variables: name it in "
                                   "one of them")
        elif isinstance(value, list):
            region[key] = table.interval(key, value)
        else:
            number = table.float(key)
            region[key] = number if key == "t" else (number, number)
    return region


def _design(table: Table, m: int, uncertain: Mapping[str, Any]) -> DesignSpec:
    table.allow(_DESIGN)
    spec: dict[str, Any] = {
        "form": table.str("form", choices=DESIGN_FORMS),
        "a": table.float("a", positive=True),
        "samples": table.int("samples", 512, minimum=1, maximum=MAX_SAMPLES),
        "seed": table.int("seed", 0, minimum=0),
        "rho_max": table.float("rho_max", 100.0, positive=True),
        "n_rho": table.int("n_rho", 50, minimum=3, maximum=MAX_RHO_POINTS),
        "compensation": table.str("compensation", "none", ("none", "gravity")),
        "velocity_noise": table.float("velocity_noise", 0.0, minimum=0.0),
        "structure": table.str("structure", "vertex", ("vertex", "sampled")),
    }
    if "g" in table:
        spec["g"] = table.float("g")
        if spec["g"] == 0:
            raise table.error("g", "must not be 0")
    if "tf" in table:
        spec["tf"] = table.float("tf", positive=True)
    if spec["form"] == "diagonal":
        spec["weights"] = table.floats("weights", REQUIRED, length=m)
    if spec["form"] == "constant":
        spec["G0"] = table.matrix("G0")
    spec["region"] = _region(table.table("region"), m, uncertain)
    regions = table.table("regions")
    spec["regions"] = {name: _region(regions.table(name), m, uncertain)
                       for name in regions.keys()}
    disturbance = table.table("disturbance")
    spec["disturbance"] = {name: disturbance.interval(name) for name in disturbance.keys()}
    return DesignSpec(**spec)


def _check(table: Table, index: int) -> Check:
    table.allow(_CHECK)
    bound = table.get("bound")
    if isinstance(bound, str):
        if bound not in ("theorem2.e", "theorem2.de"):
            raise table.error("bound", "must be a number, 'theorem2.e' or 'theorem2.de'")
    elif bound is not None:
        bound = table.float("bound")
    kind = table.str("kind", "max", CHECK_KINDS)
    threshold = None
    if kind == "diverges":
        bound = table.float("threshold", 1e3, positive=True)
    elif bound is None:
        raise table.error("bound", "missing")
    elif kind == "settles":
        if "threshold" not in table:
            raise table.error("threshold", "missing (the level the signal must stay below, "
                                           "from a time <= 'bound' seconds)")
        threshold = table.float("threshold", positive=True)
        if isinstance(bound, str):
            raise table.error("bound", "of a settles check is a time in seconds")
    elif "threshold" in table:
        raise table.error("threshold", "only for checks of kind 'diverges' or 'settles'")
    signal = table.strings("signal")
    if not signal:
        raise table.error("signal", "missing")
    theorem = isinstance(bound, str)
    if "require_hypotheses" in table and not theorem:
        raise table.error("require_hypotheses", "only for a Theorem 2 bound ('theorem2.e', "
                                                "'theorem2.de'): a stated bound has none")
    return Check(name=table.str("name", f"check {index + 1}"), signal=signal, kind=kind,
                 bound=bound, after=table.float("after", 0.0),
                 expect=table.str("expect", "hold", ("hold", "violate")),
                 threshold=threshold,
                 require_hypotheses=table.bool("require_hypotheses", True) if theorem else False)


def _stability(table: Table, blocks: Mapping[str, Any]) -> StabilitySpec:
    table.allow({"example", "controller"})
    controller = table.str("controller")
    if controller not in blocks:
        raise table.error("controller", f"no block {controller!r} (blocks: "
                                        f"{', '.join(blocks) or 'none'})")
    return StabilitySpec(example=table.str("example", choices=STABILITY_EXAMPLES),
                         controller=controller)


def _paper_value(table: Table, key: str) -> PaperValue:
    """One ``[paper]`` entry (see :class:`PaperValue`)."""
    entry = table.get(key)
    if not isinstance(entry, dict):
        return PaperValue(table.float(key))
    where = Table(entry, table.file, f"{table.name}.{key!r}")
    where.allow(_PAPER_ENTRY)
    value = where.get("value")
    value = where.interval("value") if isinstance(value, list) else where.float("value")
    verdict = where.str("verdict", choices=VERDICTS)
    tolerance = where.float("tolerance", None, positive=True) if "tolerance" in where else None
    explanation = where.str("explanation", "")
    if verdict == "agrees" and tolerance is None and not isinstance(value, tuple):
        raise where.error("tolerance", "missing (the relative tolerance of the agreement)")
    if verdict != "agrees" and not explanation:
        raise where.error("explanation", f"missing (why the verdict is {verdict!r})")
    return PaperValue(value, verdict, tolerance, explanation)


def _blocks(top: Table) -> dict[str, dict[str, Any]]:
    blocks = {}
    table = top.table("blocks")
    for name in table.keys():
        block = table.table(name)
        block.str("type")
        if name in ("plant", "ref"):
            taken = "plant" if name == "plant" else "reference"
            raise block.error(None, f"the name is taken by [{taken}]")
        blocks[name] = dict(block.data)
    return blocks


def scenario_from_dict(data: Mapping, path: Path) -> Scenario:
    """Validate parsed TOML `data` of the scenario file `path` into a :class:`Scenario`."""
    top = Table(data, path)
    top.allow(_TOP)
    head = top.table("scenario", required=True)
    head.allow(_SCENARIO)
    plant_table = top.table("plant", required=True)
    kind = plant_table.str("kind", "CS", ("CS", "ME"))
    start = plant_table.numbers_by_name("start")
    plant = mapping_from_table(Table({k: v for k, v in plant_table.data.items()
                                      if k not in ("kind", "start")}, path, "plant"))

    head.str("description", "")
    stop_time = head.float("stop_time", positive=True)
    step = head.float("step", positive=True)
    if step > stop_time:
        raise head.error("step", f"{step:g} is longer than the run (stop_time = {stop_time:g})")
    if stop_time / step > MAX_STEPS:
        raise head.error("step", f"stop_time / step = {stop_time / step:.3g} steps; more than "
                                 f"{MAX_STEPS:.0e} cannot be right")
    reference = _reference(top.table("reference"), plant.m) if "reference" in top else None
    connect_table = top.table("connect")
    for target in connect_table.keys():
        source = connect_table.get(target)
        if not (isinstance(source, str) or (isinstance(source, list)
                                            and all(isinstance(s, str) for s in source))):
            raise connect_table.error(f"{target!r}", "must be 'block.port' or a list of them")
    design = _design(top.table("design"), plant.m, plant.uncertain) if "design" in top else None
    checks = tuple(_check(t, i) for i, t in enumerate(top.tables("check")))
    if any(isinstance(c.bound, str) for c in checks) and design is None:
        raise InputError(f"{path} [[check]]: a 'theorem2' bound needs a [design] table")
    paper = top.table("paper")
    for key in paper.keys():
        if not _PAPER_KEY.fullmatch(key):
            raise paper.error(f"{key!r}", "is not 'max:COLUMN', 'final:COLUMN', "
                                          "'initial:COLUMN', 'design:QUANTITY', "
                                          "'threshold:NAME' or 'ratio:max:COLUMN/SCENARIO'")
    paper_values = {k: _paper_value(paper, k) for k in paper.keys()}
    blocks = _blocks(top)
    stability = _stability(top.table("stability"), blocks) if "stability" in top else None
    return Scenario(
        path=path, title=head.str("title", path.stem), paper=head.str("paper", ""),
        stop_time=stop_time, step=step,
        integrator=head.str("integrator", "rk4", ("rk4", "euler")),
        master=head.str("master", "gauss-seidel", ("gauss-seidel", "jacobi")),
        seed=head.int("seed", 0, minimum=0),
        plant=plant, plant_kind=kind, plant_start=start, reference=reference,
        blocks=blocks, connect=dict(connect_table.data), design=design, checks=checks,
        paper_values=paper_values, stability=stability,
        timeout=head.float("timeout", DEFAULT_TIMEOUT, positive=True))


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file (one-line :class:`InputError` naming the bad key)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such scenario file")
    return scenario_from_dict(load_toml(path), path.resolve())
