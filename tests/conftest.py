"""Shared fixtures: the built-in plant FMUs, built once per test session into a temp folder."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from fmi_pd.build import build_fmu, builtin_models


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with every built-in plant FMU, freshly built."""
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler on this machine: the plant FMUs cannot be built")
    out = tmp_path_factory.mktemp("fmus")
    for model in builtin_models():
        build_fmu(model, out)
    return out


@pytest.fixture(scope="session")
def plant_fmus(fmu_dir: Path) -> dict[str, Path]:
    """Model identifier -> FMU path."""
    return {p.stem: p for p in sorted(fmu_dir.glob("*.fmu"))}
