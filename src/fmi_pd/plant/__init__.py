"""Plants of eq. 1 from FMUs: the ``[plant]`` mapping and the adapters the design probes.

* :mod:`~fmi_pd.plant.mapping`: :class:`PlantMapping`, how an FMU's variables map onto
  ``y'' = F u + f`` (the ``[plant]`` table), its checks and drafts (``fmi-pd map``);
* :mod:`~fmi_pd.plant.fmu_plant`: :class:`FMUPlant`, a :class:`~fmi_pd.design.plant.Plant`
  whose ``F`` and ``f`` are probed from a Model Exchange FMU;
* :mod:`~fmi_pd.plant.cs_estimate`: eq. 2 estimated along a run of a Co-Simulation-only FMU.
"""

from fmi_pd.plant.cs_estimate import EstimatedPositivity, estimate_positivity
from fmi_pd.plant.fmu_plant import FMUPlant, fmu_plant
from fmi_pd.plant.mapping import PlantMapping, check_mapping, mapping_from_table, propose_mapping

__all__ = ["EstimatedPositivity", "FMUPlant", "PlantMapping", "check_mapping",
           "estimate_positivity", "fmu_plant", "mapping_from_table", "propose_mapping"]
