"""The loop (``fmi_pd.sim.loop``): blocks and connections, the order of evaluation, algebraic
loops, connection errors, a loop built from data."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmi_pd.blocks import Constant, Expression, PDLaw
from fmi_pd.build import builtin_fmu
from fmi_pd.errors import InputError
from fmi_pd.sim import AlgebraicLoopError, FMUBlock, FunctionBlock, Loop


# ------------------------------------------------------------------------ ordering --

def _passthrough(name: str) -> FunctionBlock:
    return FunctionBlock(lambda t, u: (u[0] + 1.0,), ["u"], ["y"])


def test_order_follows_direct_feedthrough_not_declaration():
    loop = Loop(step=0.1)
    for name in ("c", "b", "a"):
        loop.add(name, _passthrough(name))
    loop.add("src", Constant(0.0))
    loop.connect("src.y", "a.u")
    loop.connect("a.y", "b.u")
    loop.connect("b.y", "c.u")
    assert loop.order() == ["src", "a", "b", "c"]
    result = loop.run(0.2)
    assert np.all(result["c.y"] == 3.0)  # every block sees its input at the same t_n


def test_algebraic_loop_is_an_error_naming_the_blocks():
    loop = Loop(step=0.1)
    loop.add("x", Constant(0.0))
    for name in ("p", "q", "s"):
        loop.add(name, FunctionBlock(lambda t, u: (u[0] + u[1],), ["u", "v"], ["y"]))
    loop.connect(["x.y", "x.y", "x.y"], ["p.v", "q.v", "s.v"])
    loop.connect(["p.y", "q.y", "s.y"], ["q.u", "s.u", "p.u"])
    with pytest.raises(AlgebraicLoopError) as info:
        loop.run(0.1)
    assert sorted(info.value.blocks) == ["p", "q", "s"]
    assert "p -> q -> s -> p" in str(info.value)


def test_algebraic_loop_through_an_fmu_with_direct_feedthrough():
    """BJTBias's outputs depend on its inputs (model structure): a loop through it is one."""
    loop = Loop(step=0.1)
    loop.add("bjt", FMUBlock(builtin_fmu("BJTBias"), "CS"))
    loop.add("law", FunctionBlock(lambda t, u: (0.0, 0.0), ["c1", "c2"], ["v1", "v2"]))
    loop.connect(["bjt.c1", "bjt.c2"], ["law.c1", "law.c2"])
    loop.connect(["law.v1", "law.v2"], ["bjt.v1", "bjt.v2"])
    with pytest.raises(AlgebraicLoopError, match="bjt -> law -> bjt|law -> bjt -> law"):
        loop.order()


def test_a_state_breaks_the_loop():
    """The PD law feeds through; the plant (outputs = states) does not: no algebraic loop."""
    loop = Loop(step=0.01)
    loop.add("plant", FMUBlock(builtin_fmu("AGV"), "CS"))
    loop.add("ref", Expression(lambda t: (math.sin(t), math.cos(t)), ["r", "dr"]))
    loop.add("pd", PDLaw(a=5.0, G=3.0))
    loop.connect(["ref.r", "ref.dr", "plant.y", "plant.dy"], ["pd.r", "pd.dr", "pd.y", "pd.dy"])
    loop.connect("pd.u", "plant.u")
    assert loop.order() == ["plant", "ref", "pd"]


def test_connection_errors_name_the_port():
    loop = Loop(step=0.1)
    loop.add("pd", PDLaw(a=1.0))
    loop.add("plant", FMUBlock(builtin_fmu("AGV")))
    with pytest.raises(InputError, match="block 'plant' has no output 'q'"):
        loop.connect("plant.q", "pd.y")
    with pytest.raises(InputError, match="no block named 'nope'"):
        loop.connect("nope.y", "pd.y")
    loop.connect("plant.y", "pd.y")
    with pytest.raises(InputError, match="already connected"):
        loop.connect("plant.dy", "pd.y")
    with pytest.raises(InputError, match="unconnected inputs: pd.r, pd.dr, pd.dy"):
        loop.run(0.1)


# ------------------------------------------------------------ built from data, pickled --

def test_loop_from_a_dict_pickles_for_worker_processes():
    """What a scenario loader does: blocks and connections as data; runs in another process."""
    import pickle

    spec = {
        "step": 1e-3,
        "blocks": {
            "plant": FMUBlock(builtin_fmu("AGV"), "CS", start={"M": 1.2}),
            "ref": Constant([0.5, 0.0], ["r", "dr"]),
            "pd": PDLaw(a=5.0, G=3.0),
        },
        "connections": [(["ref.r", "ref.dr", "plant.y", "plant.dy"],
                         ["pd.r", "pd.dr", "pd.y", "pd.dy"]),
                        ("pd.u", "plant.u")],
    }
    loop = Loop(spec["step"], blocks=spec["blocks"], connections=spec["connections"])
    first = loop.run(1.0)
    copy = pickle.loads(pickle.dumps(loop))
    assert np.array_equal(copy.run(1.0), first)
    assert abs(first["pd.e"][-1]) < 0.02
