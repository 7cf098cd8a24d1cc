"""Shared fixtures: the built-in plant FMUs, built once per test session into temp folders.

* ``fmu_dir`` / ``plant_fmus``: every built-in plant as an FMI 2.0 FMU (the default build);
* ``fmu3_dir``: the plants of :data:`helpers.versions.FMI3_MODELS` as FMI 3.0 FMUs;
* ``plant_fmus_by_version``: FMI version (``"2.0"``, ``"3.0"``) -> model -> FMU;
* ``fmi_version``: a test that takes it runs once per FMI version (ids ``fmi2``, ``fmi3``);
  ``fmus`` is then that version's model -> FMU;
* ``cart_fmus``: FMI version -> the test plant ``Cart`` (:mod:`helpers.feature_fmus`);
  ``cart`` is that of the version under test.
* ``fault_fmus``: FMI version -> the fault-injection plant ``Faulty`` built from
  ``tests/data/plant_models/Faulty`` (it crashes, hangs, fails or outputs NaN on request).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from fmi_pd.build import build_fmu, builtin_models
from helpers.feature_fmus import CART
from helpers.paths import FAULT_PLANT
from helpers.versions import FMI3_MODELS, FMI_VERSIONS


def _need_compiler() -> None:
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler on this machine: the plant FMUs cannot be built")


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with every built-in plant FMU (FMI 2.0), freshly built."""
    _need_compiler()
    out = tmp_path_factory.mktemp("fmus")
    for model in builtin_models():
        build_fmu(model, out)
    return out


@pytest.fixture(scope="session")
def plant_fmus(fmu_dir: Path) -> dict[str, Path]:
    """Model identifier -> FMI 2.0 FMU path."""
    return {p.stem: p for p in sorted(fmu_dir.glob("*.fmu"))}


@pytest.fixture(scope="session")
def fmu3_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with the FMI 3.0 builds of ``FMI3_MODELS`` (and nothing else)."""
    _need_compiler()
    out = tmp_path_factory.mktemp("fmus3")
    for model in FMI3_MODELS:
        build_fmu(model, out, fmi_version="3.0")
    return out


@pytest.fixture(scope="session")
def plant_fmus_by_version(plant_fmus: dict[str, Path], fmu3_dir: Path
                          ) -> dict[str, dict[str, Path]]:
    """FMI version -> model identifier -> FMU path, each version in its own folder."""
    return {"2.0": plant_fmus, "3.0": {p.stem: p for p in sorted(fmu3_dir.glob("*.fmu"))}}


@pytest.fixture(params=FMI_VERSIONS)
def fmi_version(request: pytest.FixtureRequest) -> str:
    """``"2.0"`` or ``"3.0"``: the test runs once for each."""
    return request.param


@pytest.fixture()
def fmus(plant_fmus_by_version: dict[str, dict[str, Path]], fmi_version: str
         ) -> dict[str, Path]:
    """Model identifier -> FMU of the FMI version under test."""
    return plant_fmus_by_version[fmi_version]


@pytest.fixture(scope="session")
def cart_fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """FMI version -> the Cart test plant (array state, discrete input, Integer and Boolean
    outputs, an output that ends the simulation), built for that version."""
    _need_compiler()
    out = tmp_path_factory.mktemp("cart")
    return {version: build_fmu(CART, out / version, fmi_version=version)
            for version in ("2.0", "3.0")}


@pytest.fixture()
def cart(cart_fmus: dict[str, Path], fmi_version: str) -> Path:
    """The Cart test plant of the FMI version under test."""
    return cart_fmus[fmi_version]


@pytest.fixture(scope="session")
def fault_fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """FMI version -> the fault-injection plant FMU (``Faulty``), built once per session."""
    _need_compiler()
    return {version: build_fmu(FAULT_PLANT, tmp_path_factory.mktemp(f"faulty{version[0]}"),
                               fmi_version=version) for version in ("2.0", "3.0")}
