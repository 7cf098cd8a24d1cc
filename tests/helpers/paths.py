"""Where the tests find their files: the checkout, its shipped scenarios, the test data, and the
third-party FMUs beside the clone."""

from __future__ import annotations

from pathlib import Path

__all__ = ["TESTS", "ROOT", "SCENARIOS", "DATA", "TEST_SCENARIOS", "PYTHONFMU_PLANTS",
           "TEST_PLANT_MODELS", "FAULT_PLANT", "SHARED", "THIRD_PARTY"]

#: The ``tests/`` folder and the checkout it belongs to.
TESTS = Path(__file__).resolve().parents[1]
ROOT = TESTS.parent

#: The scenarios that ship with the package (``scenarios/*.toml``).
SCENARIOS = ROOT / "scenarios"

#: Test data: scenarios of the tests only, the pythonfmu plant scripts, and the model folders
#: of the test plants (model.toml + model.c for the plant framework): the fault-injection
#: plant and the Cart of every FMI feature.
DATA = TESTS / "data"
TEST_SCENARIOS = DATA / "scenarios"
PYTHONFMU_PLANTS = DATA / "pythonfmu_plants"
TEST_PLANT_MODELS = DATA / "plant_models"
FAULT_PLANT = TEST_PLANT_MODELS / "Faulty"

#: ``shared/`` beside the clone; ``third_party_fmus`` there holds FMUs exported by Dymola
#: (tests that need them are skipped where it is absent).
SHARED = ROOT.parent / "shared"
THIRD_PARTY = SHARED / "third_party_fmus"
