"""Synthesis of the smallest gain ``g`` of a gain form ``G = g G0`` (eq. 2, Remark 6).

For ``G = g G0`` the positivity matrix scales linearly:

    lambda_min(F (g G0) + (g G0)^T F^T) = g lambda_min(S0),   g > 0,
    lambda_min(F (g G0) + (g G0)^T F^T) = g lambda_max(S0),   g < 0,

with ``S0 = F G0 + G0^T F^T``. Hence, over all points (vertices x state samples):

* if ``min lambda_min(S0) > 0``, the smallest gain is ``g_min = 2 / min lambda_min(S0)``;
* if ``max lambda_max(S0) < 0`` (inputs that enter with a minus sign), the gain of smallest
  magnitude is ``g_min = 2 / max lambda_max(S0) < 0``;
* otherwise ``S0`` is indefinite somewhere (or singular) and **no** ``g`` satisfies eq. 2;
  :class:`GainDesign` then says so with the eigenvalue range and where it was found.

Gain forms (Remark 6 and Application 3): :func:`identity_form` (``g I``, eq. 62),
:func:`diagonal_form` (``g diag(w)``, eq. 63), :func:`jacobian_transpose_form` (``g J^T(beta)``,
eq. 64), :func:`jacobian_inverse_form` (``g J^{-1}(beta)``, eq. 65), :func:`nominal_inverse_form`
(constant ``g F(nominal)^{-1}``, like ``G_e`` of eq. 66 whose ``F = J M^{-1}``),
:func:`pseudo_inverse_form` (``g F^dagger`` at the nominal parameters, Remark 6 (iii)) and
:func:`constant_form`.

Example
-------
>>> import numpy as np
>>> from fmi_pd.design.boxes import parameter_box
>>> from fmi_pd.design.plant import plant_from_callables
>>> plant = plant_from_callables(lambda t, y, dy, p: np.array([[-1.0 / p[0]]]),
...     lambda t, y, dy, d, p: np.zeros(1), m=1, r=1,
...     box=parameter_box({"M": (0.5, 1.5)}))
>>> design = synthesize_gain(plant, identity_form(1), structure="vertex")
>>> round(design.g_min, 6), design.guarantee
(-1.5, 'vertex')
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from fmi_pd.design.plant import Plant
from fmi_pd.design.positivity import (
    OperatingPoint,
    PositivityResult,
    Refinement,
    StateRegion,
    Structure,
    _Evaluator,
    check_positivity,
)
from fmi_pd.errors import InputError

__all__ = [
    "GAIN_KINDS",
    "GainForm",
    "GainDesign",
    "identity_form",
    "diagonal_form",
    "jacobian_transpose_form",
    "jacobian_inverse_form",
    "nominal_inverse_form",
    "pseudo_inverse_form",
    "constant_form",
    "synthesize_gain",
]

MatrixFunction = Callable[[float, np.ndarray, np.ndarray], np.ndarray]
#: ``G0`` at ``N`` points: ``t (N,)``, ``y, dy (N, m)`` -> ``(N, r, m)``.
BatchFunction = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


#: The kinds of gain forms: a constant matrix, ``g J^T`` and ``g J^-1`` of the Jacobian the
#: plant outputs (Remark 6 (ii), eqs. 64, 65), or another function of the state.
GAIN_KINDS = ("constant", "jacobian_transpose", "jacobian_inverse", "function")


@dataclass(frozen=True, eq=False)
class GainForm:
    """A gain shape ``G0(t, y, dy)`` (``r x m``) scaled by the synthesised ``g``.

    The one gain type of the design and of the PD law
    (:class:`~fmi_pd.blocks.pd.PDLaw` takes ``form.scaled(g)``): a constant form is its
    matrix; a Jacobian form is computed by the PD law from the Jacobian the plant outputs.

    Attributes
    ----------
    name : str
        Label of the form, e.g. ``"g*I"``.
    function : callable or None
        ``G0(t, y, dy)`` for the design's probing; ``None`` for a constant form (and for a
        Jacobian form that only a PD law evaluates, see :meth:`portable`).
    function_many : callable or None
        ``G0`` at ``N`` points at once (``t (N,)``, ``y, dy (N, m)`` -> ``(N, r, m)``), which
        :meth:`many` prefers: the design evaluates the gain on whole grids.
    constant : ndarray or None
        The constant ``G0`` of a constant form.
    square : bool
        Whether the form only exists for a square ``F`` (``m == r``).
    scale : float
        Factor applied to ``G0`` (1 for a form, ``g`` for :meth:`scaled`).
    kind : str
        One of :data:`GAIN_KINDS` (``"constant"`` when `constant` is given, else
        ``"function"`` unless said otherwise).
    """

    name: str
    function: MatrixFunction | None = None
    constant: np.ndarray | None = None
    square: bool = False
    scale: float = 1.0
    kind: str = ""
    function_many: BatchFunction | None = None

    def __post_init__(self) -> None:
        if not self.kind:
            object.__setattr__(self, "kind", "constant" if self.constant is not None
                               else "function")
        if self.function is None and self.function_many is not None:
            many = self.function_many
            object.__setattr__(self, "function", lambda t, y, dy: many(
                np.array([float(t)]), np.reshape(y, (1, -1)), np.reshape(dy, (1, -1)))[0])
        if self.kind not in GAIN_KINDS:
            raise InputError(f"gain form {self.name!r}: kind must be one of "
                             f"{', '.join(GAIN_KINDS)}, got {self.kind!r}")

    @property
    def g(self) -> float:
        """The scale ``g`` (1 for an unscaled form)."""
        return self.scale

    def portable(self) -> GainForm:
        """The same gain without the design's probing function: plain data that a worker
        process or a PD law receives (a constant or a Jacobian form).

        Raises
        ------
        InputError
            For a form that is some other function of the state (a PD law cannot compute it).
        """
        if self.kind == "function":
            raise InputError(f"gain {self.name}: a function of the plant's state, which a PD "
                             f"law cannot compute from its inputs")
        return GainForm(self.name, None, self.constant, self.square, self.scale, self.kind)

    def __call__(self, t: float, y: np.ndarray, dy: np.ndarray) -> np.ndarray:
        """``scale * G0(t, y, dy)``, shape ``(r, m)``."""
        if self.constant is not None:
            return self.scale * self.constant
        return self.scale * np.asarray(self.function(t, y, dy), dtype=float)

    def many(self, t: np.ndarray, y: np.ndarray, dy: np.ndarray) -> np.ndarray:
        """``scale * G0`` at ``N`` points, shape ``(N, r, m)``."""
        if self.constant is not None:
            return np.broadcast_to(self.scale * self.constant, (len(t), *self.constant.shape))
        if self.function_many is not None:
            return self.scale * np.asarray(self.function_many(t, y, dy), dtype=float)
        return np.stack([self(t[i], y[i], dy[i]) for i in range(len(t))])

    def scaled(self, g: float) -> GainForm:
        """The gain ``g * G0`` as a form (usable wherever a gain is expected)."""
        return GainForm(f"{g:.6g}*{self.name}", self.function, self.constant, self.square,
                        self.scale * float(g), self.kind, self.function_many)


def identity_form(m: int) -> GainForm:
    """``G0 = I`` (Remark 6 (i), eq. 62; needs a square ``F``)."""
    return GainForm("g*I", constant=np.eye(int(m)), square=True)


def diagonal_form(w: Sequence[float]) -> GainForm:
    """``G0 = diag(w)`` (eq. 63, e.g. ``w = (3, 2, 1)``; needs a square ``F``)."""
    return GainForm(f"g*diag({', '.join(f'{x:g}' for x in w)})",
                    constant=np.diag(np.asarray(w, dtype=float)), square=True)


def jacobian_transpose_form(J: Callable[[np.ndarray], np.ndarray] | None = None,
                            J_many: Callable[[np.ndarray], np.ndarray] | None = None) -> GainForm:
    """``G0 = J(y)^T`` (Remark 6 (ii), eq. 64); ``J(y)`` is ``m x r`` (None: for a PD law,
    which reads J from the plant). ``J_many(y)``, ``y (N, m)`` -> ``(N, m, r)``, gives it at
    many points at once (then `J` may be omitted)."""
    function = None if J is None else (lambda t, y, dy: np.asarray(J(y), dtype=float).T)
    many = None if J_many is None else (
        lambda t, y, dy: np.swapaxes(np.asarray(J_many(y), dtype=float), 1, 2))
    return GainForm("g*J^T", function=function, kind="jacobian_transpose", function_many=many)


def jacobian_inverse_form(J: Callable[[np.ndarray], np.ndarray] | None = None,
                          J_many: Callable[[np.ndarray], np.ndarray] | None = None) -> GainForm:
    """``G0 = J(y)^{-1}`` (eq. 65; needs a square ``F``; J and J_many as for
    :func:`jacobian_transpose_form`)."""
    function = None if J is None else (lambda t, y, dy: np.linalg.inv(J(y)))
    many = None if J_many is None else (lambda t, y, dy: np.linalg.inv(J_many(y)))
    return GainForm("g*J^-1", function=function, square=True, kind="jacobian_inverse",
                    function_many=many)


def constant_form(G0: np.ndarray, name: str = "g*G0") -> GainForm:
    """A given constant matrix ``G0`` (``r x m``), e.g. the paper's ``G_e`` of eq. 66."""
    return GainForm(name, constant=np.array(G0, dtype=float, ndmin=2))


def _nominal(plant: Plant, p, state) -> tuple[np.ndarray, tuple[float, np.ndarray, np.ndarray]]:
    p_hat = plant.box.center if p is None else np.asarray(p, dtype=float)
    if state is None:
        state = (0.0, np.zeros(plant.m), np.zeros(plant.m))
    t, y, dy = state
    return p_hat, (float(t), np.asarray(y, dtype=float), np.asarray(dy, dtype=float))


def nominal_inverse_form(
    plant: Plant,
    p: Sequence[float] | None = None,
    state: tuple[float, np.ndarray, np.ndarray] | None = None,
) -> GainForm:
    """The constant ``G0 = F(t, y, dy, p_hat)^{-1}`` at a nominal point (like ``G_e``, eq. 66).

    In Application 3(e) ``F = J M^{-1}`` (workspace control), so ``F^{-1} = M J^{-1}`` at a
    nominal configuration and payload. ``g_min`` is then a robustness factor: 1 at the
    nominal point itself, larger to cover the box and region.

    Parameters
    ----------
    plant : Plant
        Square plant (``m == r``).
    p : sequence of float, optional
        Nominal parameters ``p_hat``; the box centre if omitted.
    state : (t, y, dy), optional
        Nominal time and state; zeros if omitted.
    """
    _require_square(plant, "F(nominal)^-1")
    p_hat, (t, y, dy) = _nominal(plant, p, state)
    return GainForm("g*F(nominal)^-1", constant=np.linalg.inv(plant.F(t, y, dy, p_hat)),
                    square=True)


def pseudo_inverse_form(
    plant: Plant,
    p: Sequence[float] | None = None,
    state: tuple[float, np.ndarray, np.ndarray] | None = None,
) -> GainForm:
    """``G0 = F^dagger = F^T (F F^T)^{-1}`` at the nominal parameters (Remark 6 (iii)).

    With ``state=None`` the form is state dependent, ``G0(t, y, dy) = F(t, y, dy, p_hat)^dagger``;
    with a ``state = (t, y, dy)`` it is the constant pseudo-inverse there. ``F`` may be wide
    (``r > m``, rank ``m``).
    """
    p_hat, nominal = _nominal(plant, p, state)
    if state is not None:
        return GainForm("g*F^dagger(nominal)",
                        constant=np.linalg.pinv(plant.F(*nominal, p_hat)))
    return GainForm("g*F^dagger(p_hat)",
                    function=lambda t, y, dy: np.linalg.pinv(plant.F(t, y, dy, p_hat)),
                    function_many=lambda t, y, dy: np.linalg.pinv(
                        plant.F_many(t, y, dy, np.tile(p_hat, (len(t), 1)))))


def _require_square(plant: Plant, form_name: str) -> None:
    if plant.m != plant.r:
        raise InputError(
            f"F: form '{form_name}' needs a square F (m = r), got m = {plant.m}, r = {plant.r}"
        )


@dataclass(frozen=True, eq=False)
class GainDesign:
    """The smallest gain of a form that meets eq. 2 (:func:`synthesize_gain`).

    Attributes
    ----------
    form : GainForm
        The unscaled form ``G0``.
    g_min : float or None
        The gain of smallest magnitude with ``lambda_min(F G + G^T F^T) >= 2`` (negative when
        ``F G0`` is negative definite); ``None`` when no ``g`` works.
    feasible : bool
        Whether some ``g`` meets eq. 2.
    lambda0_min, lambda0_max : float
        The range of the eigenvalues of ``S0 = F G0 + G0^T F^T`` found (refined extrema).
    argmin_point, argmax_point : OperatingPoint
        Where ``lambda0_min`` and ``lambda0_max`` were found.
    guarantee : {"vertex", "sampled"}
        As in :class:`~fmi_pd.design.positivity.PositivityResult`.
    n_points : int
        Points of the scan.
    refinements : tuple of Refinement
        The worst scan points refined by bounded local optimisation, before and after.
    """

    form: GainForm
    g_min: float | None
    feasible: bool
    lambda0_min: float
    lambda0_max: float
    argmin_point: OperatingPoint
    argmax_point: OperatingPoint
    guarantee: Structure
    n_points: int
    refinements: tuple[Refinement, ...]
    _plant: Plant = field(repr=False)
    _region: StateRegion | None = field(repr=False)
    _settings: dict = field(repr=False)

    @property
    def worst_point(self) -> OperatingPoint:
        """The binding point: of ``lambda0_max`` for a negative gain, else of ``lambda0_min``."""
        return self.argmax_point if (self.g_min or 0.0) < 0 else self.argmin_point

    @property
    def message(self) -> str:
        """One line for a report."""
        where = f"({self.guarantee}, {self.n_points} points)"
        if self.feasible:
            return f"{self.form.name}: g_min = {self.g_min:.6g} {where}"
        return (
            f"{self.form.name}: no g satisfies eq. 2: the eigenvalues of F G0 + G0^T F^T range "
            f"over [{self.lambda0_min:.6g}, {self.lambda0_max:.6g}] (min at "
            f"{self.argmin_point}; max at {self.argmax_point}) {where}"
        )

    def gain(self, g: float | None = None) -> GainForm:
        """The gain ``g * G0`` (``g_min`` by default)."""
        if g is None:
            if not self.feasible:
                raise InputError(f"g: {self.message}")
            g = self.g_min
        return self.form.scaled(g)

    def check(self, g: float | None = None) -> PositivityResult:
        """Re-check eq. 2 for ``g * G0`` with the settings of the synthesis."""
        return check_positivity(self._plant, self.gain(g), self._region, **self._settings)


def synthesize_gain(
    plant: Plant,
    form: GainForm,
    region: StateRegion | None = None,
    *,
    structure: Structure = "sampled",
    n_samples: int = 512,
    seed: int = 0,
    refine: bool = True,
) -> GainDesign:
    """The smallest ``g`` such that ``G = g G0`` meets ``lambda_min(F G + G^T F^T) >= 2``.

    The extremal eigenvalues of ``S0 = F G0 + G0^T F^T`` are scanned over the box vertices x
    region samples exactly as :func:`~fmi_pd.design.positivity.check_positivity` does (same
    ``structure``, ``n_samples``, ``seed``), the binding extremum is refined by local
    optimisation, and ``g_min = 2 / min lambda_min(S0)`` (positive case) or
    ``2 / max lambda_max(S0)`` (negative case).

    Raises
    ------
    InputError
        A square form (``g I``, ``g diag(w)``, ``g J^-1``, ``F(nominal)^-1``) asked of a
        non-square ``F``.
    """
    if form.square:
        _require_square(plant, form.name)
    settings = dict(structure=structure, n_samples=n_samples, seed=seed, refine=refine)
    ev = _Evaluator(plant, form, region, structure)
    scan = ev.scan(n_samples, seed)
    lo, s_lo, p_lo = ev.extreme(scan, +1.0, refine and scan.lam_min.min() > 0)
    hi, s_hi, p_hi = ev.extreme(scan, -1.0, refine and lo <= 0 and scan.lam_max.max() < 0)
    if lo > 0:
        g = 2.0 / lo
    elif hi < 0:
        g = 2.0 / hi
    else:
        g = None
    return GainDesign(
        form=form,
        g_min=g,
        feasible=g is not None,
        lambda0_min=float(lo),
        lambda0_max=float(hi),
        argmin_point=ev.point(s_lo, p_lo),
        argmax_point=ev.point(s_hi, p_hi),
        guarantee=ev.guarantee,
        n_points=len(scan.s),
        refinements=tuple(scan.refinements),
        _plant=plant,
        _region=region,
        _settings=settings,
    )
