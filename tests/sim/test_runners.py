"""The runners (``fmi_pd.sim.runners`` and the FMU block's): a failure stops the run, keeps the
rows computed so far and names the block where it was caught."""

from __future__ import annotations

import numpy as np
import pytest

from fmi_pd.blocks import Constant, PDLaw
from fmi_pd.build import builtin_fmu
from fmi_pd.sim import FMUBlock, FunctionBlock, Loop, SimulationError


@pytest.mark.parametrize("kind", ["CS", "ME"])
@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")  # the blow-up itself
def test_plant_failure_keeps_the_rows_computed_so_far(kind):
    """A huge gain makes the AGV blow up; the FMU's NaN/Inf error names the variable."""
    loop = Loop(step=0.01)
    start = {"solver_step": 0.01} if kind == "CS" else None
    loop.add("plant", FMUBlock(builtin_fmu("AGV"), kind, start=start))
    loop.add("ref", Constant([1.0, 0.0], ["r", "dr"]))
    loop.add("pd", PDLaw(a=1e3, G=1e3))
    loop.connect(["ref.r", "ref.dr", "plant.y", "plant.dy"], ["pd.r", "pd.dr", "pd.y", "pd.dy"])
    loop.connect("pd.u", "plant.u")
    with pytest.raises(SimulationError) as info:
        loop.run(10.0)
    error = info.value
    assert "'plant'" in str(error) and "fmi2" in str(error)
    assert any(f"'{v}' is" in str(error) for v in ("y", "dy", "der(y)", "der(dy)", "u")), error
    assert ("NaN" in str(error)) or ("infinite" in str(error))
    partial = error.result
    assert 1 <= len(partial) < 1001 and partial.dtype.names[0] == "time"
    assert np.all(np.isfinite(partial["time"]))
    np.testing.assert_array_equal(partial["time"], np.arange(len(partial)) * 0.01)
    assert error.block == "plant" and error.time >= partial["time"][-1]


@pytest.mark.parametrize("kind", ["CS", "ME"])
def test_plant_blowing_up_inside_the_fmu(kind):
    """Eq. 77 from y = -100 escapes in finite time; the FMU reports the NaN, naming it."""
    loop = Loop(step=0.01)
    loop.add("plant", FMUBlock(builtin_fmu("ScalarTV"), kind, start={"y": -100.0, "dy": 1.0}))
    with pytest.raises(SimulationError, match=r"derivative 'der\(dy\)' is (NaN|infinite)") as info:
        loop.run(10.0)
    partial = info.value.result
    assert 100 < len(partial) < 1000 and np.all(np.isfinite(partial["plant.y"]))
    assert info.value.time == pytest.approx(partial["time"][-1])


def test_python_block_failure_names_the_block():
    loop = Loop(step=0.1)
    loop.add("c", Constant(1.0))
    loop.add("bad", FunctionBlock(lambda t, u: (1.0 / (u[0] - 1.0),), ["u"], ["y"]))
    loop.connect("c.y", "bad.u")
    with pytest.raises(SimulationError, match="in block 'bad'") as info:
        loop.run(1.0)
    # 1/0 on the block's arrays raises, as it does on floats
    assert len(info.value.result) == 0 and isinstance(info.value.__cause__, ArithmeticError)
