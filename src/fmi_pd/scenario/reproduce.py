"""``fmi-pd reproduce``: run every shipped scenario, write REPORT.md (paper vs computed).

Each scenario's ``[paper]`` table names the printed numbers, what they are compared with and
the verdict (:class:`~fmi_pd.scenario.format.PaperValue`): ``max:COLUMN`` / ``final:COLUMN``
/ ``initial:COLUMN`` (the norm of result columns, its maximum over time, its final or its
first value; the signed value of a single column), ``design:X`` (a quantity of the design:
``rho1``, ``g_min``, ...), ``threshold:NAME`` (a ``[stability]`` threshold) and
``ratio:max:COLUMN/OTHER`` (this scenario's maximum over another scenario's).

REPORT.md opens with one table of every such number: the paper's value, ours, and the
verdict the scenario states, with its explanation. A stated agreement is held here: a value
outside its tolerance (or band) is reported as a disagreement, which fails the reproduction
(:func:`paper_comparisons`).
"""

from __future__ import annotations

import math
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Callable

from fmi_pd.children import prepare
from fmi_pd.files import atomic_write
from fmi_pd.fmi import extraction_root
from fmi_pd.scenario.checks import signal_norm
from fmi_pd.scenario.format import PaperValue, load_scenario
from fmi_pd.scenario.pipeline import ScenarioOutcome, simulate_scenario, write_outputs
from fmi_pd.scenario.runs import scenario_fmus

__all__ = ["Comparison", "shipped_scenarios", "paper_comparisons", "reproduce", "write_report"]


def shipped_scenarios() -> list[Path]:
    """The scenarios that ship with fmi-pd (one per application and appendix example)."""
    root = Path(str(resources.files("fmi_pd.scenarios")))
    return sorted(root.glob("*.toml"))


def _computed(key: str, outcome: ScenarioOutcome, others: dict[str, ScenarioOutcome]) -> float | None:
    kind, _, rest = key.partition(":")
    design = outcome.design
    if kind == "design":
        return None if design is None else getattr(design, rest, None)
    if kind == "threshold":
        found = [t["value"] for t in (design.thresholds if design else ()) if t["name"] == rest]
        return found[0] if found else None
    result = outcome.run.result
    if len(result) == 0:
        return None
    if kind in ("final", "initial") and rest in result.dtype.names:
        return float(result[rest][-1 if kind == "final" else 0])  # one column: its signed value
    if kind in ("max", "final", "initial"):
        norm = signal_norm(result, outcome.scenario, [rest])
        return float({"max": norm.max(), "final": norm[-1], "initial": norm[0]}[kind])
    if kind == "ratio":
        measure, _, rest = rest.partition(":")
        column, _, other = rest.partition("/")
        if other not in others:
            return None
        mine = _computed(f"{measure}:{column}", outcome, others)
        theirs = _computed(f"{measure}:{column}", others[other], others)
        return None if mine is None or not theirs else mine / theirs
    return None


@dataclass(frozen=True)
class Comparison:
    """A printed number beside ours (one row of REPORT.md's first table).

    ``holds`` is False only for a stated agreement that does not hold (ours outside the
    tolerance or band, or not computed).
    """

    scenario: str
    key: str
    paper: PaperValue
    ours: float | None
    holds: bool
    verdict: str


def _digits(x: float) -> int:
    """Significant digits of a printed number (as TOML read it)."""
    mantissa = repr(abs(x)).lower().split("e")[0].replace(".", "").lstrip("0")
    return max(1, len(mantissa))


def _judge(paper: PaperValue, ours: float | None) -> tuple[bool, str]:
    """The verdict of one comparison: the stated one, held when it is an agreement."""
    if paper.verdict is None:
        return True, "(no verdict stated)"
    note = f": {paper.explanation}" if paper.explanation else ""
    if paper.verdict != "agrees":
        title = {"misprint": "paper misprint",
                 "unprinted": "depends on what the paper does not print"}[paper.verdict]
        return True, f"{title}{note}"
    if ours is None or not math.isfinite(ours):
        return False, f"DISAGREES: not computed (stated: agrees){note}"
    if isinstance(paper.value, tuple):
        low, high = paper.value
        if low <= ours <= high:
            return True, f"agrees: inside the printed band{note}"
        return False, f"DISAGREES: outside the printed band [{low:g}, {high:g}]{note}"
    off = abs(ours - paper.value) / abs(paper.value) if paper.value else abs(ours)
    if off <= paper.tolerance:
        return True, f"agrees within {paper.tolerance:g} (relative; off by {off:.2g}){note}"
    return False, (f"DISAGREES: off by {off:.3g}, more than the stated tolerance "
                   f"{paper.tolerance:g}{note}")


def paper_comparisons(outcomes: list[ScenarioOutcome]) -> list[Comparison]:
    """Every ``[paper]`` entry of the scenarios beside ours, with its verdict."""
    by_name = {o.scenario.name: o for o in outcomes}
    rows = []
    for o in outcomes:
        for key, paper in o.scenario.paper_values.items():
            ours = _computed(key, o, by_name)
            holds, verdict = _judge(paper, ours)
            rows.append(Comparison(o.scenario.name, key, paper, ours, holds, verdict))
    return rows


def _fmt_paper(value: float | tuple[float, float]) -> str:
    if isinstance(value, tuple):
        return f"{value[0]!r} .. {value[1]!r}"
    return repr(value)


def _fmt_ours(row: Comparison) -> str:
    if row.ours is None or not math.isfinite(row.ours):
        if row.key == "design:g_min":
            return "none (no g > 0 meets eq. 2)"
        return "n/a"
    value = row.paper.value
    printed = max(_digits(v) for v in value) if isinstance(value, tuple) else _digits(value)
    return f"{row.ours:.{min(17, max(6, printed + 2))}g}"


def _cell(text: str) -> str:
    """Text for a Markdown table cell (a '|' in it would end the cell)."""
    return text.replace("|", "\\|")


def write_report(outcomes: list[ScenarioOutcome], path: Path) -> Path:
    """REPORT.md: the paper's numbers beside ours with verdicts, check verdicts, designs,
    figures."""
    lines = ["# fmi-pd: reproduction of the paper's applications and appendix examples", "",
             "## The paper's numbers", "",
             "Every number the paper prints that a shipped scenario computes. *Ours* comes "
             "from this run (simulation of the plant FMUs, or the design of the scenario's "
             "`[design]` or `[stability]` table); the verdict and its explanation are the "
             "scenario's `[paper]` table, a stated agreement held against its tolerance here.",
             "", "| scenario | quantity | paper | ours | verdict |", "|---|---|---|---|---|"]
    for row in paper_comparisons(outcomes):
        lines.append(f"| {row.scenario} | `{row.key}` | {_fmt_paper(row.paper.value)} | "
                     f"{_fmt_ours(row)} | {_cell(row.verdict)} |")
    lines += ["", "## Checks", "", "| scenario | check | verdict |", "|---|---|---|"]
    for o in outcomes:
        if o.run.error:
            lines.append(f"| {o.scenario.name} | run | stopped: {_cell(o.run.error.splitlines()[0])} |")
        for c in o.run.checks:
            lines.append(f"| {o.scenario.name} | {_cell(c.name)} | {_cell(c.describe())} |")
    lines += ["", "## Designs and stability thresholds", ""]
    for o in outcomes:
        if o.design is not None:
            lines += [f"### {o.scenario.name}", "", "```", *o.design.lines(), "```", ""]
    lines += ["## Figures", ""]
    for o in outcomes:
        for figure in o.files:
            lines.append(f"![{o.scenario.name}]({figure.relative_to(path.parent)})")
    with atomic_write(path) as stream:
        stream.write("\n".join(lines) + "\n")
    return path


def reproduce(out_dir: str | Path = "results/reproduce", scenarios: list[Path] | None = None,
              progress: Callable[[int, int], None] | None = None,
              cache: bool = True, workers: int | None = None) -> tuple[Path, list[ScenarioOutcome]]:
    """Run (and design) every scenario, write figures and REPORT.md into `out_dir`.

    The scenarios are independent: `workers` of them (default: one per core) are designed and
    run at a time, each in child processes of its own as a single ``simulate`` runs it; this
    process draws the figures in the scenarios' order as they finish. `cache`: use the probe
    cache (:mod:`fmi_pd.scenario.probe_cache`). SIGINT stops every scenario in progress.
    """
    out = Path(out_dir)
    figures_dir = out / "figures"
    figures_dir.mkdir(parents=True, exist_ok=True)
    loaded = [load_scenario(path) for path in (scenarios or shipped_scenarios())]
    for scenario in loaded:  # every FMU built and checked once, before the workers share them
        scenario_fmus(scenario)
    extraction_root()  # the extraction folder and the fork server made here once, not by
    prepare()  # two workers at the same time
    workers = max(1, min(len(loaded), workers or os.cpu_count() or 1))
    stop = threading.Event()
    outcomes = []
    with ThreadPoolExecutor(workers, thread_name_prefix="fmi-pd reproduce") as pool:
        futures = [pool.submit(simulate_scenario, scenario, cache=cache, stop=stop)
                   for scenario in loaded]
        try:
            for future in futures:
                outcome = future.result()
                write_outputs(outcome, figures_dir, csv=False)
                outcomes.append(outcome)
                if progress:
                    progress(len(outcomes), len(loaded))
        except BaseException:  # an error or SIGINT: end the other scenarios' children too
            stop.set()
            for future in futures:
                future.cancel()
            raise
    return write_report(outcomes, out / "REPORT.md"), outcomes
