"""Positivity (eq. 2) and gain synthesis (Remark 6): Application 4, signs, shapes, errors."""

from __future__ import annotations

import numpy as np
import pytest

from fmi_pd.design import (
    PositivityError,
    check_positivity,
    constant_form,
    diagonal_form,
    function_box,
    identity_form,
    nominal_inverse_form,
    parameter_box,
    plant_from_callables,
    pseudo_inverse_form,
    state_region,
    synthesize_gain,
)
from fmi_pd.errors import InputError

TF = 20.0


def zero_f(t, y, dy, d, p):
    return np.zeros((len(t), y.shape[1]))


def app4_plant():
    """eq. 77: F = 1 / (2 + sin(t/5)^2), in [1/3, 1/2]."""
    return plant_from_callables(lambda t, y, dy, p: (1 / (2 + np.sin(t / 5) ** 2))[:, None, None],
                                zero_f, 1, 1, vectorized=True)


def test_application_4_G_3_meets_eq2_with_zero_margin():
    """2 F G >= 2 F_min G = 2 (1/3) 3 = 2: the condition holds with equality at sin^2 = 1."""
    region = state_region(1, t=(0.0, TF))
    res = check_positivity(app4_plant(), np.array([[3.0]]), region, n_samples=200)
    assert res.satisfied and res.guarantee == "sampled" and res.n_points > 200
    assert res.lambda_min == pytest.approx(2.0, abs=1e-9) and abs(res.margin) < 1e-9
    assert np.sin(res.worst_point.t / 5) ** 2 == pytest.approx(1.0, abs=1e-9)
    design = synthesize_gain(app4_plant(), identity_form(1), region, n_samples=200)
    assert design.g_min == pytest.approx(3.0, rel=1e-8)
    assert not check_positivity(app4_plant(), np.array([[2.99]]), region).satisfied


def test_application_4_by_lemma_4_is_a_vertex_guarantee():
    """With s = sin(t/5)^2 in its Lemma-4 box, F = 1 / (2 + s) is a ratio of affine functions."""
    box = function_box({"s": lambda t: np.sin(t[:, 0] / 5) ** 2}, parameter_box({"t": (0, TF)}))
    assert box.lower[0] == pytest.approx(0.0, abs=1e-12) and box.upper[0] == pytest.approx(1.0)
    plant = plant_from_callables(lambda t, y, dy, p: (1 / (2 + p[:, 0]))[:, None, None], zero_f,
                                 1, 1, box=box, vectorized=True)
    design = synthesize_gain(plant, identity_form(1), structure="vertex")
    assert design.guarantee == "vertex" and design.n_points == 2
    assert design.g_min == pytest.approx(3.0, rel=1e-9)


def test_negative_definite_F_gives_a_negative_gain():
    """Inputs entering with a minus sign: F = -M^-1 (a robot-like SPD M(p))."""
    rng = np.random.default_rng(0)
    A, B = rng.normal(size=(2, 3, 3))
    M0, M1 = A @ A.T + 3 * np.eye(3), B @ B.T

    def F(t, y, dy, p):
        return -np.linalg.inv(M0 + p[:, 0, None, None] * M1)

    plant = plant_from_callables(F, zero_f, 3, 3, box=parameter_box({"p": (0.0, 1.0)}),
                                 vectorized=True)
    design = synthesize_gain(plant, diagonal_form([3, 2, 1]))
    assert design.feasible and design.g_min < 0
    assert design.check().satisfied and not design.check(0.999 * design.g_min).satisfied
    assert not design.check(-design.g_min).satisfied  # the positive gain fails
    # Independent: for g < 0, lambda_min(g S0) = g lambda_max(S0), maximised over p.
    S = lambda p: -(np.linalg.inv(M0 + p * M1) @ np.diag([3, 2, 1]))  # noqa: E731
    lam_max = max(np.linalg.eigvalsh(S(p) + S(p).T)[-1] for p in np.linspace(0, 1, 2001))
    assert design.g_min == pytest.approx(2 / lam_max, rel=1e-6)


def test_indefinite_F_has_no_gain_and_says_why():
    plant = plant_from_callables(lambda t, y, dy, p: np.diag([1.0, -1.0]),
                                 lambda t, y, dy, d, p: np.zeros(2), 2, 2)
    design = synthesize_gain(plant, identity_form(2))
    assert not design.feasible and design.g_min is None
    assert design.lambda0_min == pytest.approx(-2) and design.lambda0_max == pytest.approx(2)
    assert "no g satisfies eq. 2" in design.message and "\n" not in design.message
    with pytest.raises(InputError, match=r"^g: "):
        design.gain()


def test_failing_G_is_a_one_line_error_with_the_margin():
    res = check_positivity(app4_plant(), np.array([[2.4]]), state_region(1, t=(0.0, TF)))
    assert res.margin == pytest.approx(2 * 2.4 / 3 - 2, abs=1e-9)
    with pytest.raises(PositivityError) as info:
        res.require()
    message = str(info.value)
    assert "\n" not in message and message.startswith("G: positivity condition (eq. 2) fails")
    assert f"margin {res.margin:.6g}" in message


def wide_plant():
    """m = 2 outputs, r = 3 inputs, F of rank 2 independent of p."""
    F = np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 2.0]])
    return plant_from_callables(lambda t, y, dy, p: F, lambda t, y, dy, d, p: np.zeros(2), 2, 3)


@pytest.mark.parametrize("form", [identity_form(2), diagonal_form([1, 2])])
def test_square_form_of_a_non_square_F_is_a_one_line_error(form):
    with pytest.raises(InputError, match=r"^F: form '.*' needs a square F \(m = r\), "
                                         r"got m = 2, r = 3$"):
        synthesize_gain(wide_plant(), form)
    with pytest.raises(InputError, match=r"^F: "):
        nominal_inverse_form(wide_plant())


def test_pseudo_inverse_of_a_wide_F():
    """Remark 6 (iii): F F^dagger = I, so S0 = 2 I and g_min = 1."""
    design = synthesize_gain(wide_plant(), pseudo_inverse_form(wide_plant(), state=(0, [0, 0],
                                                                                   [0, 0])))
    assert design.g_min == pytest.approx(1.0)


def test_nominal_inverse_form_like_G_e():
    """G0 = F(nominal)^-1: g_min = 1 at the nominal point alone, more over the box."""
    def F(t, y, dy, p):
        return np.array([[2.0 + p[0], 0.3], [0.1 * np.cos(y[0]), 1.0 + p[0]]])

    box = parameter_box({"p": (-0.2, 0.2)})
    plant = plant_from_callables(F, lambda t, y, dy, d, p: np.zeros(2), 2, 2, box=box)
    at_nominal = plant_from_callables(F, lambda t, y, dy, d, p: np.zeros(2), 2, 2,
                                      box=parameter_box({"p": 0.0}))
    form = nominal_inverse_form(plant)
    assert synthesize_gain(at_nominal, form).g_min == pytest.approx(1.0)
    region = state_region(2, y=[(-0.5, 0.5), (0, 0)])
    design = synthesize_gain(plant, form, region, n_samples=300)
    assert design.g_min > 1.0 and design.check().satisfied
    assert synthesize_gain(plant, constant_form(form.constant), region, n_samples=300).g_min \
        == pytest.approx(design.g_min)


def test_bad_structure_and_gain_shape_name_the_field():
    with pytest.raises(InputError, match=r"^structure: "):
        check_positivity(app4_plant(), np.eye(1), structure="exact")
    with pytest.raises(InputError, match=r"^G: shape \(2, 2\)"):
        check_positivity(app4_plant(), np.eye(2))


def test_region_variables_are_sampled_and_refined_within_their_bounds():
    """A region variable (here the mass M of F = 1 / M, not in the vertex box) is passed to
    the plant after the box parameters; the scan's worst points are refined by L-BFGS-B
    within the bounds, and each refinement is reported with the eigenvalue before and after."""
    def F(t, y, dy, p):
        return (1.0 / p[:, 1])[:, None, None] * (1.0 + 0.1 * np.cos(y[:, 0]))[:, None, None]

    plant = plant_from_callables(F, zero_f, 1, 1, box=parameter_box({"K": (0.5, 3.5)}),
                                 vectorized=True)
    plant.variables = ("M",)
    region = state_region(1, y=(-3.0, 3.0), variables={"M": (0.5, 1.5)})
    assert region.variables == ("M",) and region.coordinates == ("y1", "dy1")
    design = synthesize_gain(plant, identity_form(1), region, n_samples=64)
    # min of 2 (1 + 0.1 cos y) / M: M = 1.5 and y = +-3 (cos 3 = -0.99), g_min = 1.5 / 0.901
    assert design.g_min == pytest.approx(1.5 / (1.0 + 0.1 * np.cos(3.0)), rel=1e-9)
    assert design.worst_point.variables == {"M": 1.5}
    check = design.check()
    assert check.refinements and all(r.kind == "min" for r in check.refinements)
    for r in check.refinements:
        assert r.value_end <= r.value_start + 1e-12  # the optimiser only improves
        assert 0.5 <= r.end.variables["M"] <= 1.5 and -3.0 <= r.end.y[0] <= 3.0
        assert r.evaluations > 0
    assert min(r.value_end for r in check.refinements) == pytest.approx(check.lambda_min)
    # a region variable the plant does not take is refused, naming it
    plant.variables = ()
    with pytest.raises(InputError, match=r"region: variables \['M'\].*takes none"):
        synthesize_gain(plant, identity_form(1), region)


def test_region_coordinates_are_named():
    region = state_region(1, y=[(0.0, 1.0)], dy=[(2.0, 2.0)], coordinates=("q", "dq"))
    assert region.box.names == ("t", "q", "dq")
    with pytest.raises(InputError, match="a variable repeats a coordinate"):
        state_region(1, variables={"y1": (0.0, 1.0)})
