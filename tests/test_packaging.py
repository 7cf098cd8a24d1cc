"""The plant sources ship inside the wheel, so `fmi-pd build` works from a plain install."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


_GENERATED = shutil.ignore_patterns(".git", ".venv", "*.egg-info", "__pycache__", ".pytest_cache")


def _ignored(folder: str, names: list[str]) -> set[str]:
    """What not to copy: generated files anywhere, and the checkout's own output folders (only
    at its top: ``src/fmi_pd/build`` is the build package, not build output)."""
    skipped = set(_GENERATED(folder, names))
    if Path(folder) == ROOT:
        skipped |= {"fmus", "build", "results"} & set(names)
    return skipped


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    # build from a copy: setuptools writes build/ and *.egg-info into the tree it builds
    tree = tmp_path_factory.mktemp("tree") / "fmi-pd"
    shutil.copytree(ROOT, tree, ignore=_ignored)
    run = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps",
                          "-q", "-w", str(out), str(tree)], capture_output=True, text=True)
    if run.returncode != 0:
        pytest.fail(f"building the wheel failed:\n{run.stderr}")
    (path,) = out.glob("fmi_pd-*.whl")
    return path


def test_wheel_holds_the_plant_sources(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for model in ("AGV", "AGVDCMotor", "BJTBias", "Planar3Kinematics", "Planar3Robot", "ScalarTV"):
        assert f"fmi_pd/plant_models/{model}/model.toml" in names
        assert f"fmi_pd/plant_models/{model}/model.c" in names
    for source in ("framework_fmi2.c", "fmi_pd_model.h", "framework_fmi3.c"):
        assert f"fmi_pd/plant_models/framework/{source}" in names
    for loop in sorted((ROOT / "src" / "fmi_pd" / "fmi").glob("*.c")):  # compiled on demand
        assert f"fmi_pd/fmi/{loop.name}" in names
    shipped = sorted(p.name for p in (ROOT / "scenarios").glob("*.toml"))
    assert shipped and all(f"fmi_pd/scenarios/{name}" in names for name in shipped)


@pytest.mark.slow
def test_build_works_from_an_installed_wheel(wheel, tmp_path):
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    python = env_dir / "bin" / "python"
    # the dependencies come from this interpreter's site-packages (a plain path line: its own
    # .pth files, the editable install of the checkout among them, are not processed)
    site = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                          capture_output=True, text=True, check=True).stdout.strip()
    Path(site, "test-dependencies.pth").write_text(sysconfig.get_path("purelib") + "\n")
    subprocess.run([str(python), "-m", "pip", "install", "-q", "--no-deps", str(wheel)], check=True)
    workdir = tmp_path / "elsewhere"
    workdir.mkdir()
    environment = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    run = subprocess.run([str(env_dir / "bin" / "fmi-pd"), "build", "ScalarTV", "--out", "fmus"],
                         cwd=workdir, capture_output=True, text=True, env=environment)
    assert run.returncode == 0, run.stderr
    assert (workdir / "fmus" / "ScalarTV.fmu").is_file()
    # a run of a shipped scenario: the C stepping loop is compiled from the installed sources
    run = subprocess.run([str(env_dir / "bin" / "fmi-pd"), "simulate",
                          str(ROOT / "scenarios" / "exA1.toml"), "--out", "out"],
                         cwd=workdir, capture_output=True, text=True, env=environment)
    assert run.returncode == 0, run.stderr
    assert (workdir / "out" / "exA1.csv").is_file()
    where = subprocess.run([str(python), "-c", "import fmi_pd; print(fmi_pd.__file__)"],
                           cwd=workdir, capture_output=True, text=True, env=environment).stdout
    assert str(ROOT) not in where  # the installed copy was used, not the checkout
