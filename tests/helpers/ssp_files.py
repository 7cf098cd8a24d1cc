"""SSP files for the tests: the Dymola e-drive (``shared/third_party_fmus``) as a system of
three FMUs, as fmi-pd writes it and as another tool might."""

from __future__ import annotations

import shutil
from pathlib import Path

from helpers.paths import THIRD_PARTY

from fmi_pd.export.ssp import closed_loop, write_ssp

__all__ = ["EDRIVE_FMUS", "EDRIVE_LINKS", "EDRIVE_J", "edrive_ssp", "edrive_ssd_folder"]

#: The components and their FMUs: the motor electrics drive the mechanics, the stimuli load it.
EDRIVE_FMUS = {"emachine": "emachine_model.fmu", "edrive": "edrive_mass.fmu",
               "stimuli": "stimuli_model.fmu"}
#: How they connect (THIRD_PARTY/README.md): M -> M_A, wA -> w, phiA -> phi; the load on M_B.
EDRIVE_LINKS = [("emachine.M", "edrive.M_A"), ("edrive.wA", "emachine.w"),
                ("edrive.phiA", "emachine.phi"), ("stimuli.M_load", "edrive.M_B")]
#: The rotor inertia the SSP's parameter set gives (Dymola's start is 0.002).
EDRIVE_J = 0.0021


def edrive_ssp(path: Path, parameter_files: bool = True) -> Path:
    """The e-drive as an ``.ssp`` written by fmi-pd (inertia.J in a ``.ssv`` file)."""
    structure = closed_loop("edrive", {k: THIRD_PARTY / v for k, v in EDRIVE_FMUS.items()},
                            EDRIVE_LINKS, step=1e-3, stop_time=3.0,
                            parameters={"edrive": {"inertia.J": EDRIVE_J}})
    return write_ssp(structure, path, parameter_files=parameter_files)


_SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="edrive"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">
  <ssd:System name="root">
    <ssd:Connectors>
      <ssd:Connector name="U" kind="input"><ssc:Real/></ssd:Connector>
      <ssd:Connector name="angle" kind="output"><ssc:Real/></ssd:Connector>
      <ssd:Connector name="speed" kind="output"><ssc:Real/></ssd:Connector>
    </ssd:Connectors>
    <ssd:Elements>
      <ssd:Component name="emachine" type="application/x-fmu-sharedlibrary"
          source="resources/emachine_model.fmu">
        <ssd:Connectors>
          <ssd:Connector name="U" kind="input"><ssc:Real unit="V"/></ssd:Connector>
          <ssd:Connector name="w" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="phi" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="M" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
      </ssd:Component>
      <ssd:Component name="edrive" type="application/x-fmu-sharedlibrary"
          source="resources/edrive_mass.fmu">
        <ssd:Connectors>
          <ssd:Connector name="M_A" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="M_B" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="phiA" kind="output"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="wA" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding source="resources/edrive.ssv"/>
        </ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="stimuli" type="application/x-fmu-sharedlibrary"
          source="resources/stimuli_model.fmu"/>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startConnector="U" endElement="emachine" endConnector="U"/>
      <ssd:Connection startElement="edrive" startConnector="phiA" endConnector="angle"/>
      <ssd:Connection startElement="edrive" startConnector="wA" endConnector="speed"/>
      <ssd:Connection startElement="emachine" startConnector="M" endElement="edrive" endConnector="M_A"/>
      <ssd:Connection startElement="edrive" startConnector="wA" endElement="emachine" endConnector="w"/>
      <ssd:Connection startElement="edrive" startConnector="phiA" endElement="emachine" endConnector="phi"/>
      <ssd:Connection startElement="stimuli" startConnector="M_load" endElement="edrive" endConnector="M_B"/>
    </ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0" stopTime="3"/>
</ssd:SystemStructureDescription>
"""

_SSV = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet version="1.0" name="edrive"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">
  <ssv:Parameters>
    <ssv:Parameter name="inertia.J"><ssv:Real value="{J}" unit="kg.m2"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>
"""


def edrive_ssd_folder(folder: Path) -> Path:
    """The e-drive as a folder with ``SystemStructure.ssd`` in the style of other tools: the
    system's own connectors (``U`` in, ``angle`` and ``speed`` out) connected to the
    components, unit attributes, the parameter set in ``resources/edrive.ssv``."""
    (folder / "resources").mkdir(parents=True)
    for name in EDRIVE_FMUS.values():
        shutil.copy(THIRD_PARTY / name, folder / "resources" / name)
    (folder / "resources" / "edrive.ssv").write_text(_SSV.replace("{J}", repr(EDRIVE_J)))
    (folder / "SystemStructure.ssd").write_text(_SSD)
    return folder
