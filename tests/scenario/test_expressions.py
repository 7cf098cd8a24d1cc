"""The scenario expression language: what it computes and what it refuses; for any text,
parsing raises nothing but InputError and evaluating a parsed expression raises nothing
(property-based, hypothesis)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fmi_pd.errors import InputError
from fmi_pd.scenario.expressions import FUNCTIONS, MAX_DEPTH, parse_expression


@pytest.mark.parametrize("text, t, expected", [
    ("0.3*sin(2*pi*t/10) + 0.15*sin(6*pi*t/10) + 0.50", 2.5,
     0.3 * math.sin(2 * math.pi * 0.25) + 0.15 * math.sin(6 * math.pi * 0.25) + 0.5),
    ("-pi/10*cos(pi*t/10) - pi/2", 3.0, -math.pi / 10 * math.cos(math.pi * 0.3) - math.pi / 2),
    ("atan(t/5)*sin(t/10)", 7.0, math.atan(7 / 5) * math.sin(0.7)),
    ("1/(2 + sin(t/5)**2)", 1.0, 1 / (2 + math.sin(0.2) ** 2)),
    ("min(t, 2) + max(t, 1, 3) - abs(-t) + sqrt(4) + exp(0) + tan(0)", 1.5, 1.5 + 3 - 1.5 + 2 + 1),
    ("-t**2", 3.0, -9.0),
])
def test_values(text, t, expected):
    assert float(parse_expression(text)(t=t)) == pytest.approx(expected, rel=1e-15)


def test_vectorised_over_a_time_grid():
    t = np.linspace(0, 1, 11)
    assert np.allclose(parse_expression("0.5*sin(2*t)")(t=t), 0.5 * np.sin(2 * t))
    assert np.allclose(parse_expression("max(t, 0.5)")(t=t), np.maximum(t, 0.5))


def test_other_names_when_allowed():
    f = parse_expression("K*y + 1", names=("y", "K"))
    assert f.names == ("y", "K")
    assert f(y=2.0, K=3.0) == 7.0
    with pytest.raises(InputError, match="no value for 'K'"):
        f(y=1.0)


@pytest.mark.parametrize("text, message", [
    ("__import__('os').system('echo hi')", "function .*system.* is not allowed"),
    ("t.real", "is not allowed"),
    ("__import__('os')", "function '__import__' is not allowed"),
    ("[1, 2]", "is not allowed"),
    ("x + 1", "unknown name 'x'"),
    ("'a'", "is not a number"),
    ("sin(t", "syntax error"),
    ("sin(t, 2)", "sin\\(\\) takes 1 argument"),
    ("max()", "takes 1 or more"),
    ("t if t else 1", "is not allowed"),
    ("lambda: 1", "is not allowed"),
    ("sin(x=1)", "no keyword arguments"),
    ("+".join(["t"] * 5000), "nested deeper than"),
])
def test_refused(text, message):
    with pytest.raises(InputError, match=message):
        parse_expression(text)


def test_huge_power_is_inf_not_a_hang():
    assert parse_expression("10**10**10")(t=0.0) == math.inf


# --------------------------------------------------------------------- nesting, fuzzing --

@pytest.mark.parametrize("nest", [
    lambda text, n: "-" * n + text,                       # unary minus
    lambda text, n: "(" * n + text + ")" * n,             # parentheses
    lambda text, n: "abs(" * n + text + ")" * n,          # calls
    lambda text, n: "+".join([text] * (n + 1)),           # a chain of sums
    lambda text, n: "**".join([text] * (n + 1)),          # a tower of powers
], ids=["unary", "parentheses", "calls", "sum", "power"])
def test_nesting_is_bounded_at_parse_time(nest):
    """Deeper than MAX_DEPTH is refused when parsed (never a RecursionError in a run); a
    thousand nested unary minuses are refused; a shallow nest evaluates."""
    assert float(parse_expression(nest("t", 20))(t=0.5)) == pytest.approx(
        float(eval(nest("0.5", 20), {"abs": abs})))  # noqa: S307 - the test's own text
    for depth in (MAX_DEPTH + 1, 1000, 3000):
        with pytest.raises(InputError, match=f"nested deeper than {MAX_DEPTH} levels|longer than"):
            parse_expression(nest("t", depth))


def test_the_deepest_allowed_expression_evaluates_inside_a_deep_stack():
    """At the depth limit, evaluation needs fewer frames than a run has left."""
    text = "-" * (MAX_DEPTH - 3) + "t"
    f = parse_expression(text)

    def nested(levels: int) -> float:  # evaluate from a stack already 400 frames deep
        return nested(levels - 1) if levels else float(f(t=2.0))
    assert nested(400) == (2.0 if (MAX_DEPTH - 3) % 2 == 0 else -2.0)


_NAMES = st.sampled_from(["t", "pi", "x", "sin", "__import__", "e", "T"])
_NUMBERS = st.one_of(st.integers(0, 10**30).map(str), st.sampled_from(["1" * 400, "1e400", "0.0",
                                                                       "1e-400", "0x1F", "1j"]),
                     st.floats(allow_nan=False, allow_infinity=False).map(repr))


def _expressions() -> st.SearchStrategy:
    """Expression texts from the language's pieces, well formed or not."""
    leaves = st.one_of(_NAMES, _NUMBERS)

    def extend(inner):
        function = st.sampled_from([*FUNCTIONS, "eval", "open", "t"])
        return st.one_of(
            st.tuples(inner, st.sampled_from(["+", "-", "*", "/", "**", "//", "%", "<", "and",
                                              ",", " "]), inner).map(" ".join),
            st.tuples(st.sampled_from(["-", "+", "not ", "~"]), inner).map("".join),
            st.tuples(function, st.lists(inner, max_size=3)).map(
                lambda c: f"{c[0]}({', '.join(c[1])})"),
            inner.map(lambda e: f"({e})"), inner.map(lambda e: f"[{e}]"),
            st.tuples(inner, st.sampled_from(["", ")", "(", ".real", "[0]", "=1"])).map("".join))
    return st.recursive(leaves, extend, max_leaves=12)


def _must_evaluate(f) -> None:
    """A parsed expression evaluates, raising nothing, on a scalar and on a time grid."""
    values = {name: 1.5 for name in f.names}
    f(**values)
    f(**{name: np.linspace(-2.0, 2.0, 5) for name in f.names})


@settings(max_examples=1500, deadline=None)
@given(text=st.one_of(_expressions(), st.text(alphabet="t0123456789.e+-*/(), sincoqrtpxa",
                                              max_size=40), st.text(max_size=20)))
def test_any_text_parses_or_is_refused_with_an_input_error(text):
    try:
        f = parse_expression(text, names=("t", "x"))
    except InputError as exc:
        assert "\n" not in str(exc)
        return
    _must_evaluate(f)


@settings(max_examples=200, deadline=None)
@given(depth=st.integers(0, 5000), kind=st.sampled_from(["-", "(", "sin(", "1+", "2**"]))
def test_any_nesting_parses_or_is_refused_with_an_input_error(depth, kind):
    closing = ")" * depth if kind.endswith("(") else ""
    text = kind * depth + "t" + closing
    try:
        f = parse_expression(text)
    except InputError as exc:
        assert "\n" not in str(exc)
        return
    _must_evaluate(f)
