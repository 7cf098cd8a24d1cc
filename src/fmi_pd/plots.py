"""Figures like the paper's: errors, controls and outputs of a run; the majorant chi(rho)."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Sequence

import numpy as np

from fmi_pd.files import atomic_write

__all__ = ["plot_run", "plot_majorant", "pyplot", "save"]


def pyplot():
    """matplotlib's pyplot on the Agg backend (no screen needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _group(names, prefix: str) -> list[str]:
    return [n for n in names if re.fullmatch(re.escape(prefix) + r"\d*", n)]


def save(fig, plt, path: str | Path) -> Path:
    """Write `fig` as PNG to `path` through a temporary file (never a half-written figure)."""
    path = Path(path)
    try:
        with atomic_write(path, "wb") as stream:
            fig.savefig(stream, dpi=110, format="png")
    finally:
        plt.close(fig)
    return path


def plot_run(result: np.ndarray, title: str, path: str | Path, error_bound: float | None = None,
             outputs: Sequence[str] = ()) -> Path:
    """Three panels over time: the tracked `outputs` (result columns) and the references,
    the errors (with the bound) and the control signals; written to `path` (PNG)."""
    plt = pyplot()
    names = result.dtype.names
    t = result["time"]
    controllers = sorted({n.split(".")[0] for n in names if re.fullmatch(r"[\w]+\.e\d*", n)})
    fig, axes = plt.subplots(3, 1, figsize=(10, 8.5), sharex=True, constrained_layout=True)
    refs = _group(names, "ref.r")
    for name in refs:
        axes[0].plot(t, result[name], "--", lw=1, label=name)
    for name in outputs:
        if name in names:
            axes[0].plot(t, result[name], lw=1.2, label=name)
    if not axes[0].lines:  # no PD block: show the plant's outputs
        for name in [n for n in names if n.startswith("plant.")][:6]:
            axes[0].plot(t, result[name], lw=1.2, label=name)
    axes[0].set(ylabel="outputs", title=title)
    for c in controllers:
        for name in _group(names, f"{c}.e"):
            axes[1].plot(t, result[name], lw=1, label=name)
        if len(_group(names, f"{c}.e")) > 1:
            norm = np.sqrt(sum(result[n] ** 2 for n in _group(names, f"{c}.e")))
            axes[1].plot(t, norm, "k", lw=1.2, label=f"||{c}.e||")
    if error_bound is not None:
        axes[1].axhline(error_bound, color="tab:red", ls=":", label=f"bound {error_bound:.3g}")
        axes[1].axhline(-error_bound, color="tab:red", ls=":")
    axes[1].set(ylabel="tracking error")
    for c in controllers:
        for name in _group(names, f"{c}.u"):
            axes[2].plot(t, result[name], lw=1, label=name)
    axes[2].set(xlabel="time [s]", ylabel="control")
    for ax in axes:
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(loc="upper right", fontsize=8, ncol=3)
    return save(fig, plt, path)


def plot_majorant(report, path: str | Path) -> Path:
    """chi(rho) of eq. 51 with rho1, rho2 marked (like Figures 19 and 37)."""
    plt = pyplot()
    curve = report.curve
    fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    ax.plot(curve.rho, curve.chi, color="tab:blue", label=r"$\dot\rho = \chi(\rho)$ (eq. 51)")
    ax.axhline(0.0, color="k", lw=0.8)
    for value, name in ((report.rho1, r"$\rho_1$"), (report.rho2, r"$\rho_2$")):
        if value is not None and np.isfinite(value) and value <= curve.rho[-1]:
            ax.plot([value], [0.0], "o", color="tab:red")
            ax.annotate(f"{name} = {value:.4g}", (value, 0.0), textcoords="offset points",
                        xytext=(6, 8))
    low = float(np.min(curve.chi))
    if low < 0 and float(np.max(curve.chi)) > -2 * low:  # keep the dip between rho1, rho2 visible
        ax.set_ylim(1.3 * low, -1.3 * low)
    ax.set(xlabel=r"$\rho = \|x\|_P$", ylabel=r"$\dot\rho$",
           title=f"{report.scenario}: majorant system, a = {report.a:g}")
    ax.grid(alpha=0.3)
    ax.legend()
    return save(fig, plt, path)
