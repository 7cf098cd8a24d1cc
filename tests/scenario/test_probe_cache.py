"""The probe cache (``fmi_pd.scenario.probe_cache``): a second design of an unchanged scenario
does not probe the plant FMU, ``--no-cache`` does, an unreadable entry is probed anew; and the
design's numbers are those of the pointwise probing before batching.

Probes are counted at the one place every batched probe goes through,
``fmi_pd.fmi.probe.PointProbe.evaluate``.
"""

from __future__ import annotations

import pytest

from fmi_pd.cli import main
from fmi_pd.fmi.probe import PointProbe
from fmi_pd.scenario import probe_cache
from fmi_pd.scenario.design_step import design_scenario
from helpers.paths import SCENARIOS

SCENARIO = SCENARIOS / "exA6.toml"  # a probed design with a majorant, a few seconds
HEADLINE = ("g", "g_min", "margin", "n_points", "rho1", "rho2", "a_breve", "e_bound",
            "de_bound", "t5", "t50")


@pytest.fixture()
def probes(monkeypatch, tmp_path):
    """The probe cache in `tmp_path`; returns a list that counts the points probed."""
    monkeypatch.setattr(probe_cache, "cache_folder", lambda: tmp_path / "probes")
    count = [0]
    evaluate = PointProbe.evaluate

    def counted(self, *args, **kwargs):
        result = evaluate(self, *args, **kwargs)
        count[0] += 1
        return result

    monkeypatch.setattr(PointProbe, "evaluate", counted)
    return count


def _headline(report) -> dict:
    return {k: getattr(report, k) for k in HEADLINE}


def test_second_design_does_not_probe(probes, tmp_path):
    first = design_scenario(SCENARIO)
    assert probes[0] > 0
    (entry,) = (tmp_path / "probes").glob("*.npz")
    probes[0] = 0
    second = design_scenario(SCENARIO)
    assert probes[0] == 0
    assert _headline(second) == _headline(first)
    assert second.lines() == first.lines()
    assert list((tmp_path / "probes").glob("*.npz")) == [entry]


def test_no_cache_probes_again(probes, tmp_path, capsys):
    assert main(["design", str(SCENARIO)]) == 0
    cached = capsys.readouterr().out
    probes[0] = 0
    assert main(["design", str(SCENARIO)]) == 0
    assert probes[0] == 0 and capsys.readouterr().out == cached
    assert main(["design", str(SCENARIO), "--no-cache"]) == 0
    assert probes[0] > 0 and capsys.readouterr().out == cached


def test_unreadable_entry_is_probed_anew_and_rewritten(probes, tmp_path):
    first = design_scenario(SCENARIO)
    (entry,) = (tmp_path / "probes").glob("*.npz")
    for damage in (b"not an archive", entry.read_bytes()[:200]):
        entry.write_bytes(damage)
        probes[0] = 0
        again = design_scenario(SCENARIO)
        assert probes[0] > 0 and _headline(again) == _headline(first)
        probes[0] = 0
        assert _headline(design_scenario(SCENARIO)) == _headline(first)
        assert probes[0] == 0  # the entry was written anew


def test_entry_depends_on_the_region(tmp_path):
    """Another grid (samples) is another entry; the same scenario the same one."""
    from dataclasses import replace

    from fmi_pd.scenario.format import load_scenario

    scenario = load_scenario(SCENARIO)
    other = replace(scenario, design=replace(scenario.design, samples=7))
    fmu = tmp_path / "plant.fmu"
    fmu.write_bytes(b"an FMU's bytes")

    def path(s):
        from fmi_pd.scenario.design_step import _probe_cache

        return _probe_cache(s, fmu, read=False).path

    assert path(scenario) == path(scenario) != path(other)


def test_design_with_a_majorant_is_that_of_pointwise_probing(probes):
    """Every headline number of the design (g_min, margin, Theorem 2's rho1, rho2, bounds,
    settling times) of the batched probing equals the pointwise one to round-off."""
    new = _headline(design_scenario(SCENARIO, cache=False))
    old = _headline(design_scenario(SCENARIO, probing="pointwise"))
    assert new.keys() == old.keys()
    for key in HEADLINE:
        assert new[key] == pytest.approx(old[key], rel=1e-9, abs=1e-12), key


def test_check_and_reproduce_take_no_cache(monkeypatch, tmp_path):
    """``check --no-cache`` and ``reproduce(cache=False)`` design in a child process: the entry
    is probed and written anew (a new file: atomic writes replace it); without, it is read
    and left alone. The cache lives in ``$FMI_PD_CACHE`` (children take the environment)."""
    from fmi_pd.scenario.reproduce import reproduce

    monkeypatch.setenv("FMI_PD_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "out"
    assert main(["check", str(SCENARIO), "--workers", "1"]) == 0
    (entry,) = (tmp_path / "cache" / "probes").glob("*.npz")
    written = entry.stat().st_ino
    assert main(["check", str(SCENARIO), "--workers", "1"]) == 0
    assert entry.stat().st_ino == written
    assert main(["check", str(SCENARIO), "--workers", "1", "--no-cache"]) == 0
    assert entry.stat().st_ino != written
    written = entry.stat().st_ino
    reproduce(out, scenarios=[SCENARIO])
    assert entry.stat().st_ino == written
    reproduce(out, scenarios=[SCENARIO], cache=False)
    assert entry.stat().st_ino != written
