"""Scenario files for the tests: the AGV under the PD law of eq. 18, with one tracking check."""

from __future__ import annotations

from pathlib import Path

__all__ = ["AGV", "write_scenario", "agv_scenario", "settles_scenario"]

#: ``{a}``, ``{G}`` and ``{bound}`` are the PD law's a and G and the check's bound.
AGV = """
[scenario]
title = "AGV with the PD law of eq. 18"
stop_time = 3.0
step = 1e-3

[plant]
fmu = "AGV"
u = ["u"]
d = ["d"]
y = ["y"]
dy = ["dy"]
parameters = { g0 = 0.0 }
uncertain = { M = [0.5, 1.5], K = [0.5, 3.5] }

[reference]
kind = "expression"
r = ["sin(t)"]

[blocks.pd]
type = "PDLaw"
a = {a}
G = {G}

[connect]
"pd.r" = "ref.r"
"pd.dr" = "ref.dr"
"pd.y" = "plant.@y"
"pd.dy" = "plant.@dy"
"plant.@u" = "pd.u"

[[check]]
name = "tracking"
signal = "pd.e"
bound = {bound}
after = 1.0
"""


def write_scenario(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def agv_scenario(tmp_path: Path, a: float = 5.0, G: float = 1.5, bound: float = 0.1,
                 name: str = "agv.toml") -> Path:
    return write_scenario(tmp_path, AGV.replace("{a}", str(a)).replace("{G}", str(G))
                          .replace("{bound}", str(bound)), name)


def settles_scenario(tmp_path: Path, threshold: float, bound: float) -> Path:
    """The AGV scenario with a second check: |e| below `threshold` for good by `bound` s."""
    text = agv_scenario(tmp_path).read_text() + (
        f'\n[[check]]\nname = "settles"\nsignal = "pd.e"\nkind = "settles"\n'
        f'threshold = {threshold}\nbound = {bound}\n')
    return write_scenario(tmp_path, text, "settles.toml")
