"""Plants as they come (issue 15): the Cart test plant (an FMI 3.0 array state, a discrete
input, Integer and Boolean outputs, an FMU that ends its run) and pythonfmu FMUs (every FMI
2.0 type, a source without inputs) through the commands, as a user would run them."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from fmi_pd.cli import main
from fmi_pd.scenario.design_step import design_scenario
from fmi_pd.sim import read_csv
from helpers.feature_fmus import build_pythonfmu
from helpers.scenario_files import PD_CONNECT

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

CART = """
[scenario]
title = "Cart (an array state) under the PD law of eq. 18"
stop_time = 4.0
step = 1e-3

[plant]
fmu = "{fmu}"
u = ["u"]
y = ["x[1]"]
dy = ["x[2]"]
record = ["gear_number", "reversing"]
uncertain = {{ m = [1.0, 4.0] }}
parameters = {{ stop_position = {stop} }}

[reference]
kind = "expression"
r = ["0.5*sin(t)"]

[blocks.pd]
type = "PDLaw"

""" + PD_CONNECT + """
[design]
form = "identity"
a = 5.0
region = {{ t = [0.0, 4.0], y = [[-1.0, 1.0]], dy = [[-1.0, 1.0]] }}
rho_max = 2.0
n_rho = 11
samples = 32

[[check]]
name = "tracking error"
signal = "pd.e"
bound = 0.05

[[check]]
name = "the cart stays near"  # plant.x: the norm of the elements x[1], x[2]
signal = "plant.x"
bound = 2.0
"""


def test_an_array_state_plant_is_designed_and_simulated(cart, tmp_path, capsys):
    """F = 1/m from the probes of the elements x[1], x[2]: eq. 2 for G = g I needs
    2 g / m >= 2, so g >= max m = 4; the run tracks, its columns are the elements and the
    recorded Integer and Boolean outputs."""
    path = tmp_path / "cart.toml"
    path.write_text(CART.format(fmu=cart, stop=1e6))
    assert design_scenario(path).g_min == pytest.approx(4.0, rel=1e-6)
    assert main(["simulate", str(path), "--out", str(tmp_path / "out")]) == 0
    result = read_csv(tmp_path / "out" / "cart.csv")
    assert {"plant.x[1]", "plant.x[2]", "plant.gear_number", "plant.reversing"} <= \
        set(result.dtype.names)
    assert len(result) == 4001 and set(result["plant.gear_number"]) == {1.0}
    out = capsys.readouterr().out
    norm = np.hypot(result["plant.x[1]"], result["plant.x[2]"])
    i = int(np.argmax(norm))
    assert f"PASS the cart stays near: max = {norm[i]:.4g} at t = {result['time'][i]:.4g}" in out


def test_an_fmu_that_ends_its_run_ends_the_scenario_cleanly(cart, tmp_path, capsys):
    """stop_position = 0.3: the cart passes it when the reference 0.5 sin(t) does; the run
    ends there with its last row, the checks say so on their line, the command does not fail
    on it."""
    path = tmp_path / "cart.toml"
    path.write_text(CART.format(fmu=cart, stop=0.3))
    assert main(["simulate", str(path), "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    (check,) = [line for line in out.splitlines() if "tracking error" in line]
    assert "the cart stays near" in out
    result = read_csv(tmp_path / "out" / "cart.csv")
    end = result["time"][-1]
    assert result["plant.x[1]"][-1] > 0.3 > result["plant.x[1]"][-2]
    assert 0.5 * np.sin(end) == pytest.approx(0.3, abs=0.02)  # where the reference passes it
    assert check.startswith("PASS tracking error: max = ")
    assert check.endswith(f"; the run ended early: the FMU ended the simulation at t = "
                          f"{end:.6g} (block 'plant'; the stop time is 4)")
    assert main(["check", str(path), "--workers", "1"]) == 0
    out = capsys.readouterr().out
    assert "run at {'stop_position': 0.3, 'm': 4.0} ended early: the FMU ended the " \
           "simulation at t = " in out


MIXED = """
[scenario]
title = "a plant with outputs of every FMI 2.0 type"
stop_time = 3.0
step = 1e-3

[plant]
fmu = "{fmu}"
feedthrough = false  # pythonfmu writes no dependencies; its outputs are its states
u = ["F"]
y = ["x"]
dy = ["v"]
record = {record}

[reference]
kind = "expression"
r = ["0.5*sin(t)"]

[blocks.pd]
type = "PDLaw"
a = 5.0
G = 1.0

""" + PD_CONNECT + """
[[check]]
name = "tracking error"
signal = "pd.e"
bound = 0.05
after = 1.0
"""


def test_a_plant_with_outputs_of_every_type_runs_and_records_them(tmp_path, capsys):
    """Integer, Boolean and String outputs (and an Integer input) do not stop the plant; the
    ones the scenario records are columns, the String one a note."""
    fmu = build_pythonfmu("mixed_types.py", tmp_path / "fmu")
    path = tmp_path / "mixed.toml"
    path.write_text(MIXED.format(fmu=fmu, record="[]"))
    assert main(["check", str(path), "--workers", "1"]) == 0
    capsys.readouterr()
    path.write_text(MIXED.format(fmu=fmu, record='["steps", "right", "direction"]'))
    assert main(["simulate", str(path), "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert f"note: {fmu.name}: 'direction' is a String variable: not recorded" in out
    result = read_csv(tmp_path / "out" / "mixed.csv")
    assert result["plant.steps"][-1] == 3000 and {"plant.right"} <= set(result.dtype.names)
    assert "plant.direction" not in result.dtype.names


AGV_WITH_SOURCE = """
[scenario]
title = "AGV with a disturbance from an FMU block"
stop_time = 3.0
step = 1e-3

[plant]
fmu = "AGV"
u = ["u"]
d = ["d"]
y = ["y"]
dy = ["dy"]
parameters = {{ g0 = 0.0 }}

[reference]
kind = "expression"
r = ["sin(t)"]

[blocks.pd]
type = "PDLaw"
a = 5.0
G = 3.0

{block}
""" + PD_CONNECT + """"plant.d" = "sensor.d"

[[check]]
name = "tracking error"
signal = "pd.e"
bound = 0.1
"""


def test_an_fmu_without_inputs_is_proposed_as_a_block_and_runs_as_one(tmp_path, capsys):
    fmu = build_pythonfmu("sensor.py", tmp_path / "fmu")
    assert main(["map", str(fmu)]) == 0
    proposal = capsys.readouterr().out
    assert "Sensor cannot be the plant of eq. 1 (y'' = F u + f): it has no continuous " \
           "Real input (u)." in proposal
    table = tomllib.loads(proposal)["blocks"]["sensor"]
    assert table == {"type": "FMU", "fmu": str(fmu), "kind": "CS", "outputs": ["d", "ticks"]}
    block = "\n".join(line for line in proposal.splitlines() if not line.startswith("#"))
    path = tmp_path / "agv.toml"
    path.write_text(AGV_WITH_SOURCE.format(block=block))
    assert main(["simulate", str(path), "--out", str(tmp_path / "out")]) == 0
    result = read_csv(tmp_path / "out" / "agv.csv")
    # the block's d = 0.5 sin(t) at the end of each of its steps, held over the next
    assert result["sensor.d"][1:] == pytest.approx(0.5 * np.sin(result["time"][1:]), abs=1e-12)
    assert result["sensor.ticks"][-1] == 3000
