"""Scenario files for the tests: the AGV under the PD law of eq. 18, with one tracking check, and
the same loop on the fault-injection plant (``tests/data/plant_models/Faulty``)."""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["PD_CONNECT", "AGV", "write_scenario", "agv_scenario", "settles_scenario", "FAULT_MODES",
           "faulty_scenario"]

#: The ``[connect]`` table of the PD law of eq. 18 (block ``pd``) around the plant: the
#: reference and the plant's y, dy in, the law's u to the plant (more lines may follow).
PD_CONNECT = """[connect]
"pd.r" = "ref.r"
"pd.dr" = "ref.dr"
"pd.y" = "plant.@y"
"pd.dy" = "plant.@dy"
"plant.@u" = "pd.u"
"""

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

""" + PD_CONNECT + """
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


#: The fault-injection plant's modes (its parameter ``mode``, see its model.toml).
FAULT_MODES = {"none": 0, "error": 1, "segfault": 2, "hang": 3, "nan": 4, "exit": 5}


def faulty_scenario(tmp_path: Path, fmu: Path, mode: str, t_fault: float = 0.5,
                    M_fault: float = 0.0, name: str = "faulty.toml", stop_time: float = 1.0,
                    step: float = 1e-3, head: str = "") -> Path:
    """The AGV scenario on the fault-injection plant `fmu`: from `t_fault` on, and only where
    M > `M_fault` (in the box: the vertices with M = 1.5 when it is 1.0), it fails as `mode`
    says. `head` adds lines to ``[scenario]``."""
    text = AGV.replace("{a}", "5.0").replace("{G}", "1.5").replace("{bound}", "0.1")
    text = text.replace('fmu = "AGV"', f"fmu = {json.dumps(str(fmu))}")
    text = text.replace("parameters = { g0 = 0.0 }",
                        f"parameters = {{ mode = {FAULT_MODES[mode]}, t_fault = {t_fault}, "
                        f"M_fault = {M_fault} }}")
    text = text.replace("stop_time = 3.0\nstep = 1e-3",
                        f"stop_time = {stop_time}\nstep = {step}\n{head}")
    text = text.replace("after = 1.0", "after = 0.0")
    return write_scenario(tmp_path, text, name)
