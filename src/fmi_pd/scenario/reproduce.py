"""``fmi-pd reproduce``: run every shipped scenario, write REPORT.md (paper vs computed).

Each scenario's ``[paper]`` table names the printed numbers and what they are compared
with: ``max:COLUMN`` / ``final:COLUMN`` (the norm of result columns, its maximum over time or
its final value; the signed final value of a single column), ``design:X`` (a
quantity of the design: ``rho1``, ``g_min``, ...) and ``ratio:max:COLUMN/OTHER`` (this
scenario's maximum over another scenario's).
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import Callable

from fmi_pd.files import atomic_write
from fmi_pd.scenario.checks import signal_norm
from fmi_pd.scenario.format import load_scenario
from fmi_pd.scenario.pipeline import ScenarioOutcome, simulate_scenario, write_outputs

__all__ = ["shipped_scenarios", "reproduce", "write_report"]


def shipped_scenarios() -> list[Path]:
    """The scenarios that ship with fmi-pd (one per application and appendix example)."""
    root = Path(str(resources.files("fmi_pd.scenarios")))
    return sorted(root.glob("*.toml"))


def _computed(key: str, outcome: ScenarioOutcome, others: dict[str, ScenarioOutcome]) -> float | None:
    kind, _, rest = key.partition(":")
    if kind == "design":
        return None if outcome.design is None else getattr(outcome.design, rest, None)
    if kind == "final" and rest in outcome.run.result.dtype.names:
        return float(outcome.run.result[rest][-1])  # one column: its signed value
    if kind in ("max", "final"):
        norm = signal_norm(outcome.run.result, outcome.scenario, [rest])
        return float(norm.max() if kind == "max" else norm[-1])
    if kind == "ratio":
        measure, _, rest = rest.partition(":")
        column, _, other = rest.partition("/")
        if other not in others:
            return None
        mine = _computed(f"{measure}:{column}", outcome, others)
        theirs = _computed(f"{measure}:{column}", others[other], others)
        return None if not theirs else mine / theirs
    return None


def _fmt(x: float | None) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:.4g}"


def _cell(text: str) -> str:
    """Text for a Markdown table cell (a '|' in it would end the cell)."""
    return text.replace("|", "\\|")


def write_report(outcomes: list[ScenarioOutcome], path: Path) -> Path:
    """REPORT.md: paper vs computed values, check verdicts, figures."""
    by_name = {o.scenario.name: o for o in outcomes}
    lines = ["# fmi-pd: reproduction of the paper's applications and appendix examples", "",
             "Every number in the *computed* column comes from this run (simulation of the "
             "plant FMUs, or the design of its `[design]` table); the *paper* column is the "
             "printed value. Where they differ, the scenario's comment says why.", "",
             "| scenario | quantity | paper | computed | ratio |", "|---|---|---|---|---|"]
    for o in outcomes:
        for key, printed in o.scenario.paper_values.items():
            value = _computed(key, o, by_name)
            ratio = _fmt(value / printed) if value is not None and printed else "n/a"
            lines.append(f"| {o.scenario.name} | `{key}` | {printed:.6g} | {_fmt(value)} | {ratio} |")
    lines += ["", "## Checks", "", "| scenario | check | verdict |", "|---|---|---|"]
    for o in outcomes:
        if o.run.error:
            lines.append(f"| {o.scenario.name} | run | stopped: {_cell(o.run.error.splitlines()[0])} |")
        for c in o.run.checks:
            lines.append(f"| {o.scenario.name} | {_cell(c.name)} | {_cell(c.describe())} |")
    lines += ["", "## Designs", ""]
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
              progress: Callable[[int, int], None] | None = None) -> tuple[Path, list[ScenarioOutcome]]:
    """Run (and design) every scenario, write figures and REPORT.md into `out_dir`."""
    out = Path(out_dir)
    figures_dir = out / "figures"
    figures_dir.mkdir(parents=True, exist_ok=True)
    paths = scenarios or shipped_scenarios()
    outcomes = []
    for i, path in enumerate(paths):
        outcome = simulate_scenario(load_scenario(path))
        write_outputs(outcome, figures_dir, csv=False)
        outcomes.append(outcome)
        if progress:
            progress(i + 1, len(paths))
    return write_report(outcomes, out / "REPORT.md"), outcomes
