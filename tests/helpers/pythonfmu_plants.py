"""Building the pythonfmu plants of ``tests/data/pythonfmu_plants`` (third-party-like FMUs)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from helpers.paths import PYTHONFMU_PLANTS

__all__ = ["build_pythonfmu"]


def build_pythonfmu(script: str, folder: Path) -> Path:
    """The FMU of ``PYTHONFMU_PLANTS / script``, built into `folder` (skips without pythonfmu)."""
    pythonfmu = shutil.which("pythonfmu") or str(Path(sys.executable).parent / "pythonfmu")
    if not Path(pythonfmu).exists():
        pytest.skip("pythonfmu is not installed (pip install '.[test]')")
    run = subprocess.run([pythonfmu, "build", "-f", str(PYTHONFMU_PLANTS / script),
                          "-d", str(folder)], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    (fmu,) = folder.glob("*.fmu")
    return fmu
