"""The soundness report of a check over the uncertain box: a table, a summary and figures.

``fmi-pd check`` claims that the bound holds over the whole parameter box. This module says
how well the claim is backed by the points that were run: one row per point (its parameters,
whether Theorem 2 applied there and if not the first hypothesis that broke, ``||x0||_P``,
then for every check the value, when it occurred, the bound, the margin and the verdict),
written as CSV and Parquet; the worst point, the number of violations, the smallest margin
and the number of points where Theorem 2 applied; and a figure of ``value / bound`` over the box (one panel per pair of uncertain
parameters, colour = the ratio) with a histogram of the ratio.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from fmi_pd.files import atomic_write
from fmi_pd.scenario.format import Scenario
from fmi_pd.scenario.runs import RunResult

__all__ = ["Soundness", "soundness", "write_table", "plot_box"]


@dataclass(frozen=True)
class Soundness:
    """What the points of a check say about the bound.

    Attributes
    ----------
    scenario : Scenario
    runs : list of RunResult
        One per point.
    ratios : numpy.ndarray
        ``(points, checks)``: each check's value over its bound (NaN where it has none; a
        ``diverges`` check, whose bound is a threshold to exceed, is left out).
    worst : int
        The point with the largest ratio (the first such).
    violations : int
        Points where a check fails or the run stopped.
    smallest_margin : float
        The smallest ``1 - value / bound`` over every point and check.
    theorem : list of str or None
        Per point, for the checks of Theorem 2's bounds: '' where the theorem applied, else
        the first hypothesis that broke; None where no check uses those bounds (or the run
        gave none, e.g. it failed).
    """

    scenario: Scenario
    runs: list[RunResult]
    ratios: np.ndarray
    worst: int
    violations: int
    smallest_margin: float
    theorem: list[str | None]

    @property
    def applied(self) -> int:
        """The points where Theorem 2 applied (all its hypotheses held)."""
        return sum(1 for t in self.theorem if t == "")

    def lines(self) -> list[str]:
        """The summary ``check`` prints."""
        run = self.runs[self.worst]
        point = ", ".join(f"{k} = {v:.6g}" for k, v in run.parameters.items()
                          if k in self.scenario.plant.uncertain) or "nominal"
        ratio = float(np.nanmax(self.ratios[self.worst])) if self.ratios.size else math.nan
        lines = [f"  worst point: {point} (value / bound = {ratio:.4g})",
                 f"  violations: {self.violations} of {len(self.runs)} points; smallest margin "
                 f"1 - value/bound = {self.smallest_margin:.4g}"]
        judged = [i for i, t in enumerate(self.theorem) if t is not None]
        if judged:
            line = f"  Theorem 2 applied at {self.applied} of {len(self.runs)} points"
            broken = [i for i in judged if self.theorem[i]]
            if broken:
                line += f"; first where it did not: point {broken[0]}: {self.theorem[broken[0]]}"
            lines.append(line)
        return lines


def soundness(scenario: Scenario, runs: Sequence[RunResult]) -> Soundness:
    """Summarize the runs of a check (one per point)."""
    runs = list(runs)
    ratios = np.full((len(runs), len(scenario.checks)), np.nan)
    for i, run in enumerate(runs):
        for c, outcome in enumerate(run.checks):
            if outcome.kind != "diverges" and outcome.bound and math.isfinite(outcome.bound):
                ratios[i, c] = outcome.value / outcome.bound
    per_point = np.where(np.isnan(ratios), -np.inf, ratios).max(axis=1) if ratios.size else \
        np.zeros(len(runs))
    worst = int(np.argmax(per_point)) if len(runs) else 0
    violations = sum(1 for r in runs if not r.passed or r.error)
    margins = 1.0 - ratios[np.isfinite(ratios)]
    return Soundness(scenario, runs, ratios, worst, violations,
                     float(margins.min()) if margins.size else math.nan,
                     [_theorem(run) for run in runs])


def _theorem(run: RunResult) -> str | None:
    """'' if Theorem 2 applied for every check of its bounds in `run`, else the first broken
    hypothesis; None if no check of the run used them."""
    judged = [o.theorem for o in run.checks if o.theorem is not None]
    if not judged:
        return None
    return next((t for t in judged if t), "")


def _rows(report: Soundness) -> tuple[list[str], list[list]]:
    names = list(report.scenario.plant.uncertain)
    header = ["point", *names, "theorem 2 applies", "first broken hypothesis", "x0_P", "rho2"]
    for check in report.scenario.checks:
        header += [f"{check.name}: {part}" for part in
                   ("value", "time", "bound", "margin", "verdict")]
    header += ["error"]
    rows = []
    for i, run in enumerate(report.runs):
        row: list = [i, *(float(run.parameters.get(n, math.nan)) for n in names)]
        theorem, held = report.theorem[i], run.hypotheses
        row += [None if theorem is None else not theorem, theorem or "",
                held.x0 if held is not None else math.nan,
                held.rho2 if held is not None else math.nan]
        for c, outcome in enumerate(run.checks):
            ratio = report.ratios[i, c]
            row += [outcome.value, outcome.time, outcome.bound,
                    1.0 - ratio if np.isfinite(ratio) else math.nan,
                    "PASS" if outcome.passed else "FAIL"]
        row.append(run.error or "")
        rows.append(row)
    return header, rows


def write_table(report: Soundness, out_dir: str | Path) -> tuple[Path, Path]:
    """The per-point table as ``<scenario>_points.csv`` and ``.parquet`` in `out_dir`."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    out = Path(out_dir)
    header, rows = _rows(report)
    csv_path = out / f"{report.scenario.name}_points.csv"
    with atomic_write(csv_path, "w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(header)
        writer.writerows(rows)
    columns = list(zip(*rows)) if rows else [[] for _ in header]
    table = pa.table({name: list(values) for name, values in zip(header, columns)})
    parquet_path = out / f"{report.scenario.name}_points.parquet"
    with atomic_write(parquet_path, "wb") as stream:
        pq.write_table(table, stream)
    return csv_path, parquet_path


def plot_box(report: Soundness, path: str | Path) -> Path:
    """``value / bound`` (the largest over the checks) over the box: one panel per pair of
    uncertain parameters (one parameter: the ratio against it), and a histogram."""
    from fmi_pd.plots import pyplot, save

    plt = pyplot()
    names = list(report.scenario.plant.uncertain)
    ratio = np.where(np.isnan(report.ratios), -np.inf, report.ratios).max(axis=1) \
        if report.ratios.size else np.zeros(len(report.runs))
    ratio = np.where(np.isfinite(ratio), ratio, np.nan)
    values = np.array([[r.parameters.get(n, np.nan) for n in names] for r in report.runs])
    pairs = [(i, j) for i in range(len(names)) for j in range(i + 1, len(names))]
    panels = max(1, len(pairs)) + 1
    fig, axes = plt.subplots(1, panels, figsize=(4.6 * panels, 4.0), constrained_layout=True)
    axes = np.atleast_1d(axes)
    if pairs:
        for ax, (i, j) in zip(axes, pairs):
            shown = ax.scatter(values[:, i], values[:, j], c=ratio, cmap="viridis",
                               vmin=np.nanmin(ratio) if np.isfinite(ratio).any() else 0,
                               vmax=max(1.0, np.nanmax(ratio)) if np.isfinite(ratio).any() else 1)
            ax.set(xlabel=names[i], ylabel=names[j])
        fig.colorbar(shown, ax=axes[:-1], label="value / bound")
    elif names:
        axes[0].plot(values[:, 0], ratio, "o")
        axes[0].axhline(1.0, color="tab:red", ls=":")
        axes[0].set(xlabel=names[0], ylabel="value / bound")
    else:
        axes[0].plot(ratio, "o")
        axes[0].set(xlabel="point", ylabel="value / bound")
    finite = ratio[np.isfinite(ratio)]
    axes[-1].hist(finite, bins=min(30, max(5, len(finite) // 4)), color="tab:blue")
    axes[-1].axvline(1.0, color="tab:red", ls=":", label="bound")
    axes[-1].set(xlabel="value / bound", ylabel="points")
    axes[-1].legend()
    applied = f", Theorem 2 applied at {report.applied}" \
        if any(t is not None for t in report.theorem) else ""
    fig.suptitle(f"{report.scenario.name}: {len(report.runs)} points, "
                 f"{report.violations} violations{applied}")
    return save(fig, plt, path)
