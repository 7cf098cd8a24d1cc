"""FMUs with the features of issue 15, made at test time (nothing is downloaded or shipped).

* :data:`CART`: the plant model ``tests/data/plant_models/Cart`` (an array state, a discrete
  input, Integer and Boolean outputs, an output that ends the simulation), built by the
  fixture ``cart_fmus`` for FMI 2.0 and 3.0;
* :func:`build_pythonfmu`: a script of ``tests/data/pythonfmu_plants`` built with pythonfmu
  (FMI 2.0 Co-Simulation);
* :func:`edited`: a copy of an FMU whose ``modelDescription.xml`` an edit rewrote (an alias,
  a structural parameter, an event indicator, an interface removed), binaries unchanged.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Callable

import pytest

from helpers.paths import PYTHONFMU_PLANTS, TEST_PLANT_MODELS

__all__ = ["CART", "build_pythonfmu", "edited", "structural_dimensions", "alias_of_beyond",
           "event_indicator", "scheduled_only"]

#: The model folder of the test plant with every feature.
CART = TEST_PLANT_MODELS / "Cart"


def build_pythonfmu(script: str, out: Path) -> Path:
    """The FMU pythonfmu builds from ``tests/data/pythonfmu_plants/<script>`` into `out`."""
    pythonfmu = shutil.which("pythonfmu") or str(Path(sys.executable).parent / "pythonfmu")
    if not Path(pythonfmu).exists():
        pytest.skip("pythonfmu is not installed (pip install '.[test]')")
    out.mkdir(parents=True, exist_ok=True)
    run = subprocess.run([pythonfmu, "build", "-f", str(PYTHONFMU_PLANTS / script),
                          "-d", str(out)], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    (fmu,) = out.glob("*.fmu")
    return fmu


def edited(source: Path, target: Path, edit: Callable[[str], str]) -> Path:
    """A copy of the FMU `source` at `target` with ``edit(modelDescription.xml text)``."""
    with zipfile.ZipFile(source) as src, zipfile.ZipFile(target, "w") as dst:
        for info in src.infolist():
            data = src.read(info.filename)
            if info.filename == "modelDescription.xml":
                changed = edit(data.decode())
                assert changed != data.decode(), "the edit changed nothing"
                data = changed.encode()
            dst.writestr(info, data)
    return target


# The edits of Cart's model description the tests make (value references: Cart's).

def structural_dimensions(text: str) -> str:
    """Cart's array dimensions from a structural parameter n = 2 instead of a fixed 2."""
    text = text.replace('<Dimension start="2"/>', '<Dimension valueReference="99"/>')
    return re.sub(r'(<Float64 name="time"[^>]*/>)', r'\1\n    <UInt64 name="n" '
                  r'valueReference="99" causality="structuralParameter" variability="fixed" '
                  r'start="2"/>', text)


def alias_of_beyond(fmi_version: str):
    """An output `overshoot` that is another name of the output `beyond`."""
    def edit(text: str) -> str:
        if fmi_version == "3.0":
            return re.sub(r'(<Float64 name="beyond"[^>]*)/>',
                          r'\1>\n      <Alias name="overshoot"/>\n    </Float64>', text)
        index = text.count("<ScalarVariable") + 1
        text = text.replace("</ModelVariables>", '  <ScalarVariable name="overshoot" '
                            'valueReference="12" causality="output" variability="continuous" '
                            'initial="calculated"><Real/></ScalarVariable>\n'
                            '  </ModelVariables>')
        return text.replace("</Outputs>", '  <Unknown index="%d" dependencies="7"/>\n'
                                          '    </Outputs>' % index)
    return edit


def event_indicator(fmi_version: str):
    def edit(text: str) -> str:
        if fmi_version == "3.0":
            return text.replace("</ModelStructure>", '  <EventIndicator valueReference="12"/>\n'
                                                     '  </ModelStructure>')
        return text.replace('numberOfEventIndicators="0"', 'numberOfEventIndicators="1"')
    return edit


def scheduled_only(text: str) -> str:
    """An FMI 3.0 description offering Scheduled Execution only."""
    text = re.sub(r"<ModelExchange [^>]*/>", "", text)
    return re.sub(r"<CoSimulation [^>]*/>", '<ScheduledExecution modelIdentifier="Cart"/>', text)
