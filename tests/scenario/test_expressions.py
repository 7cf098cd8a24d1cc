"""The scenario expression language: what it computes and what it refuses."""

import math

import numpy as np
import pytest

from fmi_pd.errors import InputError
from fmi_pd.scenario.expressions import parse_expression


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
    ("+".join(["t"] * 5000), "nested too deeply|syntax error"),
])
def test_refused(text, message):
    with pytest.raises(InputError, match=message):
        parse_expression(text)


def test_huge_power_is_inf_not_a_hang():
    assert parse_expression("10**10**10")(t=0.0) == math.inf
