"""A small, safe expression language for scenarios (references, disturbances, parameters).

Expressions are parsed with :mod:`ast` and only this subset is accepted: numbers, names
(``t``, ``pi`` and names the caller allows), ``+ - * / **``, unary ``+ -``, parentheses and
calls of ``sin cos tan atan exp sqrt abs min max``. Nothing is ever passed to ``eval``: the
parsed tree is turned into nested closures that evaluate with numpy, so an expression of
``t`` works on a scalar or on a whole time grid.

>>> f = parse_expression("0.5*sin(2*t) + 1")
>>> float(f(t=0.0))
1.0
>>> f.names
('t',)
"""

from __future__ import annotations

import ast
import math
import warnings
from dataclasses import dataclass
from typing import Callable

import numpy as np

from fmi_pd.errors import InputError

__all__ = ["ParsedExpression", "parse_expression", "FUNCTIONS", "CONSTANTS", "MAX_LENGTH",
           "MAX_DEPTH"]

#: The longest expression text, and the deepest nesting of its brackets and of its syntax tree
#: (each operator or call is a level): deeper expressions are refused at parse time, since
#: their evaluation would exhaust the stack during a run.
MAX_LENGTH = 10_000
MAX_DEPTH = 200


def _min(*args):
    return np.minimum.reduce(np.broadcast_arrays(*args)) if len(args) > 1 else args[0]


def _max(*args):
    return np.maximum.reduce(np.broadcast_arrays(*args)) if len(args) > 1 else args[0]


#: The functions an expression may call, with how many arguments each takes (None: 1 or more).
FUNCTIONS: dict[str, tuple[Callable, int | None]] = {
    "sin": (np.sin, 1), "cos": (np.cos, 1), "tan": (np.tan, 1), "atan": (np.arctan, 1),
    "exp": (np.exp, 1), "sqrt": (np.sqrt, 1), "abs": (np.abs, 1),
    "min": (_min, None), "max": (_max, None),
}
#: Named constants.
CONSTANTS = {"pi": math.pi}

_BINARY = {ast.Add: np.add, ast.Sub: np.subtract, ast.Mult: np.multiply,
           ast.Div: np.divide, ast.Pow: np.power}
_UNARY = {ast.UAdd: np.positive, ast.USub: np.negative}

Evaluator = Callable[[dict], object]


@dataclass(frozen=True)
class ParsedExpression:
    """A parsed expression: call it with the values of its names as keywords."""

    text: str
    names: tuple[str, ...]
    _evaluate: Evaluator

    def __call__(self, **values: object) -> object:
        missing = [n for n in self.names if n not in values]
        if missing:
            raise InputError(f"expression {self.text!r}: no value for {missing[0]!r}")
        with np.errstate(all="ignore"):
            return self._evaluate(values)


def _compile(node: ast.AST, text: str, allowed: frozenset[str], used: set[str]) -> Evaluator:
    def fail(message: str) -> InputError:
        return InputError(f"expression {_quoted(text)}: {message}")

    if isinstance(node, ast.Expression):
        return _compile(node.body, text, allowed, used)
    if isinstance(node, ast.Constant):
        if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
            raise fail(f"{_quoted(node.value)} is not a number")
        try:
            value = float(node.value)
        except OverflowError:
            raise fail("a number too large for a float") from None
        return lambda env: value
    if isinstance(node, ast.Name):
        if node.id in CONSTANTS:
            value = CONSTANTS[node.id]
            return lambda env: value
        if node.id not in allowed:
            names = ", ".join(sorted(allowed | set(CONSTANTS)))
            raise fail(f"unknown name {node.id!r} (allowed: {names})")
        used.add(node.id)
        name = node.id
        return lambda env: env[name]
    if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
        op = _BINARY[type(node.op)]
        left = _compile(node.left, text, allowed, used)
        right = _compile(node.right, text, allowed, used)
        return lambda env: op(left(env), right(env))
    if isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
        op = _UNARY[type(node.op)]
        operand = _compile(node.operand, text, allowed, used)
        return lambda env: op(operand(env))
    if isinstance(node, ast.Call):
        if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
            called = node.func.id if isinstance(node.func, ast.Name) else ast.unparse(node.func)
            raise fail(f"function {called!r} is not allowed (allowed: {', '.join(FUNCTIONS)})")
        if node.keywords:
            raise fail(f"{node.func.id}() takes no keyword arguments")
        function, arity = FUNCTIONS[node.func.id]
        if (arity is not None and len(node.args) != arity) or not node.args:
            raise fail(f"{node.func.id}() takes {arity or '1 or more'} argument(s), "
                       f"got {len(node.args)}")
        args = [_compile(a, text, allowed, used) for a in node.args]
        return lambda env: function(*(a(env) for a in args))
    raise fail(f"{ast.unparse(node)!r} is not allowed (numbers, names, + - * / **, functions)")


def _quoted(value: object) -> str:
    """`value` for an error message, cut to a readable length."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _depth(tree: ast.AST) -> int:
    """The depth of a syntax tree (without recursion, so any depth can be measured)."""
    deepest, stack = 0, [(tree, 1)]
    while stack:
        node, depth = stack.pop()
        deepest = max(deepest, depth)
        stack.extend((child, depth + 1) for child in ast.iter_child_nodes(node))
    return deepest


def _bracket_depth(text: str) -> int:
    """How deeply the brackets of `text` nest (parentheses make no level of the tree)."""
    depth = deepest = 0
    for character in text:
        if character in "([{":
            depth += 1
            deepest = max(deepest, depth)
        elif character in ")]}":
            depth -= 1
    return deepest


def parse_expression(text: str, names: tuple[str, ...] = ("t",)) -> ParsedExpression:
    """Parse `text` into a :class:`ParsedExpression` over the variables `names`.

    Raises
    ------
    InputError
        One line naming the problem: a syntax error, an unknown name or function, a text
        longer than :data:`MAX_LENGTH` or nested deeper than :data:`MAX_DEPTH`.
    """
    if not isinstance(text, str):
        raise InputError(f"expression {_quoted(text)}: must be a string")
    if len(text) > MAX_LENGTH:
        raise InputError(f"expression {_quoted(text)}: longer than {MAX_LENGTH} characters")
    if _bracket_depth(text) > MAX_DEPTH:
        raise InputError(f"expression {_quoted(text)}: nested deeper than {MAX_DEPTH} levels")
    try:
        with warnings.catch_warnings():  # "invalid decimal literal" and such: errors below
            warnings.simplefilter("ignore", SyntaxWarning)
            tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        where = f" at column {exc.offset}" if exc.offset else ""
        raise InputError(f"expression {_quoted(text)}: syntax error{where}") from None
    except ValueError:  # null bytes
        raise InputError(f"expression {_quoted(text)}: not an expression") from None
    except (RecursionError, MemoryError):  # the parser's own limits, far deeper than ours
        raise InputError(f"expression {_quoted(text)}: nested deeper than {MAX_DEPTH} "
                         f"levels") from None
    if _depth(tree) > MAX_DEPTH:
        raise InputError(f"expression {_quoted(text)}: nested deeper than {MAX_DEPTH} levels")
    used: set[str] = set()
    evaluate = _compile(tree, text, frozenset(names), used)
    return ParsedExpression(text=text, names=tuple(n for n in names if n in used), _evaluate=evaluate)
