"""Fixed-step co-simulation: the block protocol, the loop, the stepper and results.

* :mod:`~fmi_pd.sim.block`: :class:`Block`, the one protocol of every block;
* :mod:`~fmi_pd.sim.fmu_block`: :class:`FMUBlock`, an FMU as a block (CS or ME);
* :mod:`~fmi_pd.sim.loop`: :class:`Loop`, the block graph (add, connect, order) and its timing;
* :mod:`~fmi_pd.sim.stepper`: one run (runners, the step loop, RK4/Euler);
* :mod:`~fmi_pd.sim.runners`: what drives a block through a run, with errors tagged by block;
* :mod:`~fmi_pd.sim.results`: results as structured arrays, CSV, partial results.

The control blocks of the paper are in :mod:`fmi_pd.blocks`.
"""

from fmi_pd.sim.block import Block, FunctionBlock, vector_names
from fmi_pd.sim.fmu_block import FMUBlock
from fmi_pd.sim.loop import AlgebraicLoopError, Loop
from fmi_pd.sim.results import RunEnd, SimulationError, read_csv, read_rows, write_csv
from fmi_pd.sim.runners import BlockError
from fmi_pd.sim.stepper import INTEGRATORS, MASTERS

__all__ = [
    "INTEGRATORS",
    "MASTERS",
    "AlgebraicLoopError",
    "Block",
    "BlockError",
    "FMUBlock",
    "FunctionBlock",
    "Loop",
    "RunEnd",
    "SimulationError",
    "read_csv",
    "read_rows",
    "vector_names",
    "write_csv",
]
