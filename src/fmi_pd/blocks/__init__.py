"""The control blocks of the paper's loops, as :class:`~fmi_pd.sim.block.Block` s.

* :mod:`~fmi_pd.blocks.sources`: references (eq. 19), constants, functions of time;
* :mod:`~fmi_pd.blocks.pd`: the PD law (eq. 18) with the gain forms of Remark 6, the
  linearizing law (eq. 47), model compensation;
* :mod:`~fmi_pd.blocks.signals`: gains, sums, ZOH, the real derivative (Remark 12), noise;
* :mod:`~fmi_pd.blocks.actuators`: PWM, the DC motor of eq. A10;
* :mod:`~fmi_pd.blocks.baselines`: the appendix's other laws (A3, A7, A20-A23, A27);
* :mod:`~fmi_pd.blocks.impedance`: the impedance filter (75, 76);
* :mod:`~fmi_pd.blocks.schemes`: the inversion schemes of Figures 5 and 8.

:data:`BLOCK_TYPES` names them for the scenario loader.
"""

from fmi_pd.blocks.actuators import PWM, DCMotor
from fmi_pd.blocks.baselines import (
    FeedbackLinearizationLaw,
    InverseDynamicsPID,
    OneStepMPC,
    SignLaw,
)
from fmi_pd.blocks.impedance import Impedance
from fmi_pd.blocks.pd import (
    FunctionGain,
    GainSchedule,
    JacobianInverseGain,
    JacobianTransposeGain,
    LinearizingLaw,
    ModelCompensation,
    PDLaw,
    jacobian_names,
)
from fmi_pd.blocks.schemes import InversionScheme
from fmi_pd.blocks.signals import Gain, RealDerivative, Sum, UniformNoise, ZeroOrderHold
from fmi_pd.blocks.sources import (
    Constant,
    Expression,
    PiecewiseLinear,
    ReferenceFilter,
    ReferenceSignal,
)

__all__ = [
    "BLOCK_TYPES",
    "Constant",
    "DCMotor",
    "Expression",
    "FeedbackLinearizationLaw",
    "FunctionGain",
    "Gain",
    "GainSchedule",
    "Impedance",
    "InverseDynamicsPID",
    "InversionScheme",
    "JacobianInverseGain",
    "JacobianTransposeGain",
    "LinearizingLaw",
    "ModelCompensation",
    "OneStepMPC",
    "PDLaw",
    "PWM",
    "PiecewiseLinear",
    "RealDerivative",
    "ReferenceFilter",
    "ReferenceSignal",
    "SignLaw",
    "Sum",
    "UniformNoise",
    "ZeroOrderHold",
    "jacobian_names",
]

#: Block classes by name, for the scenario loader (``[blocks.X] type = "PDLaw"``).
BLOCK_TYPES: dict[str, type] = {
    cls.__name__: cls
    for cls in (Constant, Expression, PiecewiseLinear, ReferenceFilter,
                ReferenceSignal, PDLaw, ModelCompensation, LinearizingLaw, Gain, Sum,
                ZeroOrderHold, RealDerivative, UniformNoise, PWM, DCMotor, InverseDynamicsPID,
                FeedbackLinearizationLaw, OneStepMPC, SignLaw, Impedance, InversionScheme)
}
