"""Third-party plant FMUs: Dymola FMUs in a three-FMU loop, and pythonfmu-built plants.

The Dymola FMUs are read from shared/third_party_fmus beside the clone (skipped where it is
absent); the pythonfmu plants are built at test time from tests/data/pythonfmu_plants/.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from fmi_pd.cli import main
from fmi_pd.scenario.design_step import design_scenario
from helpers.feature_fmus import build_pythonfmu
from helpers.paths import TEST_SCENARIOS, THIRD_PARTY
from helpers.scenario_files import PD_CONNECT

needs_shared = pytest.mark.skipif(not THIRD_PARTY.is_dir(),
                                  reason="shared/third_party_fmus is not beside the clone")


@needs_shared
def test_dymola_edrive_loop_designs_simulates_and_checks(capsys):
    """emachine (actuator) -> edrive (plant) <- stimuli (load): PD on phiA through U."""
    scenario = TEST_SCENARIOS / "edrive_pd.toml"
    assert main(["check", str(scenario), "--workers", "2"]) == 0
    out = capsys.readouterr().out
    assert "2 points" in out and out.count("PASS") == 2


@needs_shared
def test_dymola_edrive_design_finds_the_sign_and_the_smallest_gain():
    report = design_scenario(TEST_SCENARIOS / "edrive_pd.toml")
    # F = 1/J > 0 (probed): lambda = 2 g / J >= 2 for J in [0.0015, 0.0025] -> g >= 0.0025
    assert report.g_min == pytest.approx(0.0025, rel=1e-6)
    assert report.feasible and report.worst_point["p"]["inertia.J"] == 0.0025
    assert report.e_bound is not None and report.e_bound > 0


LOOP = """
# PD law of eq. 18 on a pythonfmu plant (Co-Simulation only)
[scenario]
title = "pythonfmu plant under the PD law"
stop_time = 6.0
step = 1e-3

[plant]
fmu = "{fmu}"
feedthrough = false  # pythonfmu writes no dependencies; its outputs are its states
u = ["{u}"]
y = ["{y}"]
dy = ["{dy}"]

[reference]
kind = "expression"
r = ["0.5*sin(t)"]

[blocks.pd]
type = "PDLaw"  # a and G = g I come from [design]

""" + PD_CONNECT + """
[design]
form = "identity"
a = {a}
g = {G}

[[check]]
name = "tracking error"
signal = "pd.e"
bound = {bound}
after = 1.0
"""


@pytest.mark.parametrize("script, names, a, G", [
    ("mass_spring_damper.py", ("F", "x", "v"), 5.0, 1.0),     # F = 1/m = 1
    ("pendulum.py", ("torque", "theta", "omega"), 10.0, 0.2),  # F = 1/(m l^2) = 12.5
])
def test_pythonfmu_plant_simulates_and_checks_a_stated_bound(tmp_path, capsys, script, names, a,
                                                              G):
    fmu = build_pythonfmu(script, tmp_path / "fmu")
    u, y, dy = names

    def scenario(bound: float) -> Path:
        path = tmp_path / f"loop_{bound}.toml"
        path.write_text(LOOP.format(fmu=fmu, u=u, y=y, dy=dy, a=a, G=G, bound=bound))
        return path

    assert main(["check", str(scenario(0.05)), "--workers", "1"]) == 0
    assert main(["check", str(scenario(1e-6)), "--workers", "1"]) == 1
    capsys.readouterr()
    # CS only, no state save/restore: the design's report says why it cannot certify
    # Theorem 2's bound, and the command exits 1 (not certified), not 2 (bad input)
    assert main(["design", str(scenario(0.05))]) == 1
    err = capsys.readouterr().err
    assert "Co-Simulation only (it cannot save and restore its state)" in err
    assert "cannot be certified" in err and err.count("\n") == 1


def test_cs_only_fmu_with_saved_states_gets_an_estimated_positivity(plant_fmus, tmp_path, capsys):
    """The AGV FMU with its Model Exchange interface removed: F = 1/M is estimated by short
    steps from saved states along a run; eq. 2 for G = g I needs g >= M_max = 1.5."""
    import zipfile

    source = plant_fmus["AGV"]
    cs_only = tmp_path / "agv_cs.fmu"
    with zipfile.ZipFile(source) as src, zipfile.ZipFile(cs_only, "w") as dst:
        for info in src.infolist():
            data = src.read(info.filename)
            if info.filename == "modelDescription.xml":
                text = data.decode()
                start = text.index("<ModelExchange")
                end = text.index("</ModelExchange>") + len("</ModelExchange>")
                data = (text[:start] + text[end:]).encode()
            dst.writestr(info, data)
    path = tmp_path / "agv_cs.toml"
    path.write_text(LOOP.format(fmu=cs_only, u="u", y="y", dy="dy", a=5.0, G=2.0, bound=0.05)
                    .replace('feedthrough = false  # pythonfmu writes no dependencies; its '
                             'outputs are its states\n', 'uncertain = { M = [0.5, 1.5] }\n'
                             'parameters = { g0 = 0.0 }\n'))
    assert main(["design", str(path), "--json"]) == 0
    import json

    report = json.loads(capsys.readouterr().out)
    assert report["guarantee"] == "estimated" and report["rho1"] is None
    assert report["g_min"] == pytest.approx(1.5, rel=1e-3)
    assert report["worst_point"]["p"]["M"] == 1.5
    assert "not a guarantee" in report["message"] and "cannot be certified" in report["message"]
