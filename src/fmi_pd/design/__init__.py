"""Design core: positivity, gain synthesis, majorant systems and error bounds (paper §2-3).

Independent of the co-simulation code. A plant is anything implementing
:class:`~fmi_pd.design.plant.Plant` (``F`` and ``f`` of eq. 1); plain Python callables are
wrapped by :func:`plant_from_callables`.

Typical use::

    plant = plant_from_callables(F, f, m, r, box=parameter_box({...}))
    design = synthesize_gain(plant, identity_form(m), region)      # eq. 2, Remark 6
    curve = majorant_curve(plant, design.gain(), ref, a, rho, tf=tf)  # eq. 51
    bounds = tracking_bounds(curve)                                # Theorem 2, Remark 4

Modules: :mod:`~fmi_pd.design.boxes` (Lemmas 2-4), :mod:`~fmi_pd.design.plant` (eq. 1),
:mod:`~fmi_pd.design.positivity` (eq. 2), :mod:`~fmi_pd.design.synthesis` (Remark 6),
:mod:`~fmi_pd.design.majorant` (Theorem 1, eq. 51), :mod:`~fmi_pd.design.bounds` (Theorems 2-3,
Remark 4), :mod:`~fmi_pd.design.linearizing` (Remark 5), :mod:`~fmi_pd.design.references`
(Remarks 1, 9, 10), :mod:`~fmi_pd.design.linear` (Appendix A).
"""

from fmi_pd.design.boxes import (
    ParameterBox,
    empty_box,
    function_box,
    parameter_box,
    product_box,
    quadratic_substitution,
)
from fmi_pd.design.bounds import TrackingBounds, noisy_gamma, settling_times, tracking_bounds
from fmi_pd.design.majorant import (
    MajorantCurve,
    lyapunov_matrix,
    majorant_curve,
    nominal_compensation,
    sampled_psi,
    theorem1_majorant,
)
from fmi_pd.design.plant import CallablePlant, Plant, plant_from_callables
from fmi_pd.design.positivity import (
    OperatingPoint,
    PositivityError,
    PositivityResult,
    Refinement,
    StateRegion,
    check_positivity,
    state_region,
)
from fmi_pd.design.references import (
    Reference,
    ReferenceSample,
    bessel_delay,
    bessel_filter_coefficients,
    bessel_reference,
    function_reference,
    left_extended,
    spline_reference,
    time_scaled,
)
from fmi_pd.design.synthesis import (
    GainDesign,
    GainForm,
    constant_form,
    diagonal_form,
    identity_form,
    jacobian_inverse_form,
    jacobian_transpose_form,
    nominal_inverse_form,
    pseudo_inverse_form,
    synthesize_gain,
)

__all__ = [
    # boxes (Lemmas 2-4)
    "ParameterBox", "parameter_box", "empty_box", "product_box", "quadratic_substitution",
    "function_box",
    # plant (eq. 1)
    "Plant", "CallablePlant", "plant_from_callables",
    # positivity (eq. 2)
    "StateRegion", "state_region", "OperatingPoint", "Refinement", "PositivityResult",
    "PositivityError", "check_positivity",
    # synthesis (Remark 6)
    "GainForm", "GainDesign", "identity_form", "diagonal_form", "jacobian_transpose_form",
    "jacobian_inverse_form", "nominal_inverse_form", "pseudo_inverse_form", "constant_form",
    "synthesize_gain",
    # majorant (Theorem 1, eq. 51)
    "MajorantCurve", "theorem1_majorant", "sampled_psi", "majorant_curve",
    "nominal_compensation", "lyapunov_matrix",
    # bounds (Theorems 2-3, Remark 4)
    "TrackingBounds", "tracking_bounds", "settling_times", "noisy_gamma",
    # references (Remarks 1, 9, 10)
    "Reference", "ReferenceSample", "bessel_filter_coefficients", "bessel_delay",
    "bessel_reference", "spline_reference", "time_scaled", "left_extended",
    "function_reference",
]
