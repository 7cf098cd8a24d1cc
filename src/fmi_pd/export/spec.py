"""The spec of an exported controller: plain data, checked before anything is generated.

A :class:`ControllerSpec` holds the PD law of eq. 18 (``a`` and the gain form of Remark 6,
:class:`GainExport`), the reference of eq. 19 (:class:`ReferenceExport`) and the actuators
between the law and the plant (:class:`PWMExport`, :class:`DCMotorExport`).
:func:`controller_spec` makes one from scenario-style tables; :func:`check_spec` refuses,
with one line naming the block, what the generator does not cover;
:func:`expression_to_c` translates a reference expression of ``t``.
"""

from __future__ import annotations

import ast
import math
import re
from dataclasses import dataclass
from typing import Any, Mapping, Union

import numpy as np

from fmi_pd.design.synthesis import GainForm
from fmi_pd.errors import InputError

__all__ = [
    "ReferenceExport",
    "GainExport",
    "PWMExport",
    "DCMotorExport",
    "ControllerSpec",
    "EXPORTABLE_BLOCKS",
    "GAIN_FORMS",
    "REFERENCE_KINDS",
    "DR_STEP",
    "DDR_STEP",
    "controller_spec",
    "check_spec",
    "expression_to_c",
]

#: The block types of a scenario's ``[blocks]`` that :func:`controller_spec` exports.
EXPORTABLE_BLOCKS = ("PDLaw", "PWM", "DCMotor")
#: The gain forms of :class:`GainExport`.
GAIN_FORMS = ("identity", "diagonal", "matrix", "jacobian_transpose", "jacobian_inverse")
#: The reference kinds of :class:`ReferenceExport`.
REFERENCE_KINDS = ("bessel", "constant", "expression")

_C_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_C_FUNCTIONS = {"sin": ("sin", 1), "cos": ("cos", 1), "tan": ("tan", 1), "atan": ("atan", 1),
                "exp": ("exp", 1), "sqrt": ("sqrt", 1), "abs": ("fabs", 1),
                "min": ("fmin_nan", None), "max": ("fmax_nan", None)}
_C_BINARY = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/"}
#: The central-difference steps of :func:`fmi_pd.scenario.factories.make_reference` for a
#: missing ``dr``
#: and ``ddr`` (the generated C uses the same).
DR_STEP, DDR_STEP = 1e-5, 1e-4


# ----------------------------------------------------------------------- the spec --

@dataclass(frozen=True)
class ReferenceExport:
    """The reference ``r, dr`` the controller computes (Remark 1, eq. 19).

    Attributes
    ----------
    kind : {"bessel", "constant", "expression"}
    times, values : the breakpoints of ``r_tilde`` and its values there, ``(K, m)``
        (``bessel``).
    omega_b : float
        The Bessel cutoff [rad/s] (``bessel``).
    state0 : rows ``r, dr, ddr`` of the filter's initial state, ``(3, m)``
        (``bessel``; empty: at rest at ``values[0]``).
    value : the constant ``r`` (``constant``).
    r, dr, ddr : expressions of ``t`` per channel (``expression``; empty ``dr``/``ddr``:
        central differences as :func:`fmi_pd.scenario.factories.make_reference`).
    time_scale : float
        ``s`` of ``r(s t)`` (Remark 9); 1 for none.
    left_extension : float
        Duration of the left extension (Remark 10); 0 for none.
    left_start : its start value (empty: ``r`` at the start).
    block : str
        The name in messages.
    """

    kind: str
    times: tuple[float, ...] = ()
    values: tuple[tuple[float, ...], ...] = ()
    omega_b: float = 0.0
    state0: tuple[tuple[float, ...], ...] = ()
    value: tuple[float, ...] = ()
    r: tuple[str, ...] = ()
    dr: tuple[str, ...] = ()
    ddr: tuple[str, ...] = ()
    time_scale: float = 1.0
    left_extension: float = 0.0
    left_start: tuple[float, ...] = ()
    block: str = "ref"


@dataclass(frozen=True)
class GainExport:
    """The gain ``G = g G0`` of eq. 18 (Remark 6).

    Attributes
    ----------
    form : {"identity", "diagonal", "matrix", "jacobian_transpose", "jacobian_inverse"}
        ``G0`` is ``I``, ``diag(entries)`` (eq. 63), the ``(r, m)`` matrix `entries`
        (eq. 66), ``J^T`` (eq. 64) or ``J^-1`` (eq. 65) with ``J`` the inputs ``J11..Jmm``.
    g : float
        The scalar ``g`` of every form (a design's synthesised or stated ``g``).
    entries : the diagonal ``(m,)`` or the matrix rows ``(r, m)`` of ``G0``.
    """

    form: str
    g: float = 1.0
    entries: tuple = ()


@dataclass(frozen=True)
class PWMExport:
    """A PWM after the law (:class:`~fmi_pd.blocks.actuators.PWM`, Example A6)."""

    period: float
    u_max: float
    u_min: float | None = None
    quantize: bool = False
    block: str = "pwm"


@dataclass(frozen=True)
class DCMotorExport:
    """A DC motor with amplifier before the plant (eq. A10,
    :class:`~fmi_pd.blocks.actuators.DCMotor`); its force is the FMU output ``u``."""

    R: float
    L: float = 0.1
    H: float = 1.0
    g: float | None = None
    u0: float = 0.0
    block: str = "motor"


Actuator = Union[PWMExport, DCMotorExport]


@dataclass(frozen=True)
class ControllerSpec:
    """A controller to export: the PD law of eq. 18 with its reference and actuators.

    Attributes
    ----------
    name : str
        The FMU's model identifier (a C identifier); the file is ``<name>.fmu``.
    m : int
        Tracked outputs (``y``, ``dy``: ``m``-vectors).
    a : float
        The design parameter of eq. 18.
    gain : GainExport
    reference : ReferenceExport
    step : float
        The communication step ``h`` of the loop (the RK4 step of the FMU's continuous
        states, and the step the PWM's output is averaged over).
    compensation : bool
        Add the inputs ``ug`` to ``u`` (PDLaw's ``compensation``).
    actuators : PWMExport and DCMotorExport, in the order from the law to the plant.
    stop_time : float
        The DefaultExperiment's stop time.
    description : str
    pd_block : str
        The law's name in messages.
    """

    name: str
    m: int
    a: float
    gain: GainExport
    reference: ReferenceExport
    step: float
    compensation: bool = False
    actuators: tuple[Actuator, ...] = ()
    stop_time: float = 1.0
    description: str = ""
    pd_block: str = "pd"

    @property
    def r(self) -> int:
        """The number of controls (rows of ``G``)."""
        if self.gain.form == "matrix":
            return len(self.gain.entries)
        return self.m


# ------------------------------------------------------------ spec from tables --

def _number(where: str, table: Mapping, key: str, default: float | None = None) -> float:
    if key not in table or table[key] is None:
        if default is None:
            raise InputError(f"{where}: missing key '{key}'")
        return default
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"{where}: '{key}' must be a finite number, got {value!r}")
    return float(value)


def _only(where: str, table: Mapping, allowed: set[str]) -> None:
    unknown = sorted(set(table) - allowed - {"type"})
    if unknown:
        raise InputError(f"{where}: '{unknown[0]}' cannot be exported (the controller FMU "
                         f"takes {', '.join(sorted(allowed))})")


def _form_gain(where: str, form: GainForm, m: int) -> GainExport:
    """The export of a design's gain ``g G0`` (:class:`~fmi_pd.design.synthesis.GainForm`):
    ``g`` and ``G0`` as the design has them, ``G0 = I`` and diagonal ``G0`` as such."""
    g = float(form.scale)
    if form.kind in ("jacobian_transpose", "jacobian_inverse"):
        return GainExport(form.kind, g=g)
    if form.kind != "constant":
        raise InputError(f"{where}: the gain {form.name} is a function of the plant's state "
                         f"and has no C translation")
    G0 = np.atleast_2d(np.asarray(form.constant, dtype=float))
    if G0.shape == (m, m) and np.array_equal(G0, np.eye(m)):
        return GainExport("identity", g=g)
    if G0.shape == (m, m) and np.array_equal(G0, np.diag(np.diag(G0))):
        return GainExport("diagonal", g=g, entries=tuple(np.diag(G0).tolist()))
    return GainExport("matrix", g=g, entries=tuple(tuple(row) for row in G0.tolist()))


def _gain_from(where: str, G: Any, m: int) -> GainExport:
    if isinstance(G, GainExport):
        return G
    if isinstance(G, GainForm):
        return _form_gain(where, G, m)
    if isinstance(G, Mapping):
        form = G.get("form")
        if form not in ("jacobian_transpose", "jacobian_inverse"):
            raise InputError(f"{where}: G form {form!r} cannot be exported (numbers, lists, "
                             f"matrices, jacobian_transpose, jacobian_inverse)")
        if int(G.get("m", m)) != m:
            raise InputError(f"{where}: G of size {G.get('m')} for m = {m}")
        return GainExport(form, g=_number(where, G, "g"))
    if isinstance(G, bool):
        raise InputError(f"{where}: G must be a number, a list or a matrix")
    if isinstance(G, (int, float)):
        return GainExport("identity", g=_number(where, {"G": G}, "G"))
    if callable(G) or not isinstance(G, (list, tuple, np.ndarray)):
        raise InputError(f"{where}: G of type {type(G).__name__} cannot be exported (a "
                         f"function gain has no C translation)")
    array = np.asarray(G, dtype=float)
    if array.ndim == 1:
        return GainExport("diagonal", entries=tuple(array.tolist()))
    return GainExport("matrix", entries=tuple(tuple(row) for row in array.tolist()))


def _reference_from(table: Mapping, m: int, name: str) -> ReferenceExport:
    where = f"block {name!r} (reference)"
    kind = table.get("kind")
    if kind not in REFERENCE_KINDS:
        raise InputError(f"{where}: kind {kind!r} cannot be exported (the controller FMU "
                         f"covers {', '.join(REFERENCE_KINDS)})")
    keys = {"kind", "time_scale", "left_extension", "left_start"}
    keys |= {"bessel": {"times", "values", "omega_b", "state0"}, "constant": {"value"},
             "expression": {"r", "dr", "ddr"}}[kind]
    _only(where, table, keys)

    def numbers(key: str) -> tuple[float, ...]:
        value = table.get(key, ())
        value = [value] if isinstance(value, (int, float)) else value
        return tuple(_number(where, {key: v}, key) for v in value)

    def texts(key: str) -> tuple[str, ...]:
        value = table.get(key, ())
        return (value,) if isinstance(value, str) else tuple(value)

    def rows(key: str) -> tuple[tuple[float, ...], ...]:
        return tuple(tuple(_number(where, {key: v}, key) for v in
                           (row if isinstance(row, (list, tuple)) else [row]))
                     for row in table.get(key, ()))

    return ReferenceExport(
        kind=kind, times=numbers("times"), values=rows("values"),
        omega_b=_number(where, table, "omega_b", 0.0), state0=rows("state0"),
        value=numbers("value"), r=texts("r"), dr=texts("dr"), ddr=texts("ddr"),
        time_scale=_number(where, table, "time_scale", 1.0),
        left_extension=_number(where, table, "left_extension", 0.0),
        left_start=numbers("left_start"), block=name)


def controller_spec(name: str, reference: Mapping[str, Any], blocks: Mapping[str, Mapping],
                    *, m: int, step: float, stop_time: float = 1.0,
                    description: str = "", reference_name: str = "ref") -> ControllerSpec:
    """A :class:`ControllerSpec` from scenario-style tables (plain data).

    Parameters
    ----------
    name : str
        The model identifier.
    reference : mapping
        A scenario's ``[reference]`` table (``kind``, ``times``, ``values``, ``omega_b``,
        ``time_scale``, ``left_extension``, ...).
    blocks : mapping of name to table
        The ``[blocks.NAME]`` tables in signal order from the PD law to the plant input: a
        ``PDLaw`` (``a``; ``G`` a number, a list (the diagonal), a matrix, a Jacobian
        table ``{form, g}`` or a design's :class:`~fmi_pd.design.synthesis.GainForm`;
        ``compensation``), then optionally a ``PWM`` and a ``DCMotor``.
    m : int
        Tracked outputs.
    step, stop_time : float
        The loop's step and stop time.

    Raises
    ------
    InputError
        One line naming the block that cannot be exported.

    Examples
    --------
    >>> spec = controller_spec("app4_controller", {"kind": "constant", "value": [1.0]},
    ...                        {"pd": {"type": "PDLaw", "a": 5.0, "G": 3.0}}, m=1, step=1e-3)
    >>> spec.gain, spec.r
    (GainExport(form='identity', g=3.0, entries=()), 1)
    >>> controller_spec("c", {"kind": "constant", "value": [0.0]},
    ...                 {"pd": {"type": "PDLaw", "a": 5.0}, "noise": {"type": "UniformNoise"}},
    ...                 m=1, step=1e-3)
    Traceback (most recent call last):
    ...
    fmi_pd.errors.InputError: block 'noise': type 'UniformNoise' cannot be exported (the controller FMU covers PDLaw, PWM, DCMotor)
    """
    items = list(blocks.items())
    for block, table in items:
        kind = table.get("type") if isinstance(table, Mapping) else None
        if kind not in EXPORTABLE_BLOCKS:
            raise InputError(f"block {block!r}: type {kind!r} cannot be exported (the "
                             f"controller FMU covers {', '.join(EXPORTABLE_BLOCKS)})")
    if not items or items[0][1]["type"] != "PDLaw":
        raise InputError(f"{name}: the exported chain must start with a PDLaw block (got "
                         f"{', '.join(b for b, _ in items) or 'none'})")
    pd_name, pd = items[0]
    where = f"block {pd_name!r}"
    _only(where, pd, {"a", "G", "m", "compensation"})
    compensation = pd.get("compensation", False)
    if not isinstance(compensation, bool):
        raise InputError(f"{where}: 'compensation' must be true or false")
    actuators: list[Actuator] = []
    for block, table in items[1:]:
        where = f"block {block!r}"
        if table["type"] == "PDLaw":
            raise InputError(f"{where}: a second PDLaw cannot be exported")
        if table["type"] == "PWM":
            _only(where, table, {"period", "u_max", "u_min", "quantize"})
            quantize = table.get("quantize", False)
            if not isinstance(quantize, bool):
                raise InputError(f"{where}: 'quantize' must be true or false")
            actuators.append(PWMExport(_number(where, table, "period"),
                                       _number(where, table, "u_max"),
                                       None if table.get("u_min") is None else
                                       _number(where, table, "u_min"),
                                       quantize, block))
        else:
            _only(where, table, {"R", "L", "H", "g", "u0"})
            actuators.append(DCMotorExport(
                _number(where, table, "R"), _number(where, table, "L", 0.1),
                _number(where, table, "H", 1.0),
                None if table.get("g") is None else _number(where, table, "g"),
                _number(where, table, "u0", 0.0), block))
    spec = ControllerSpec(
        name=name, m=int(m), a=_number(f"block {pd_name!r}", pd, "a"),
        gain=_gain_from(f"block {pd_name!r}", pd.get("G", 1.0), int(m)),
        reference=_reference_from(reference, int(m), reference_name), step=float(step),
        compensation=compensation, actuators=tuple(actuators), stop_time=float(stop_time),
        description=description, pd_block=pd_name)
    check_spec(spec)
    return spec


# ------------------------------------------------------------------- checking --

def check_spec(spec: ControllerSpec) -> None:
    """Check that `spec` can be generated; an :class:`InputError` names the block."""
    if not isinstance(spec.name, str) or not _C_NAME.match(spec.name):
        raise InputError(f"controller name {spec.name!r}: must be a C identifier")
    m, pd = spec.m, f"block {spec.pd_block!r}"
    if not (isinstance(m, int) and m >= 1):
        raise InputError(f"{pd}: m must be an integer >= 1, got {m!r}")
    for key, value in (("a", spec.a), ("step", spec.step), ("stop_time", spec.stop_time)):
        if not (math.isfinite(value) and value > 0):
            raise InputError(f"{pd}: {key} must be > 0, got {value!r}")
    gain = spec.gain
    if gain.form not in GAIN_FORMS:
        raise InputError(f"{pd}: gain form {gain.form!r} cannot be exported (forms: "
                         f"{', '.join(GAIN_FORMS)})")
    if gain.form == "diagonal" and len(gain.entries) != m:
        raise InputError(f"{pd}: a diagonal G needs {m} entries, got {len(gain.entries)}")
    if gain.form == "matrix":
        if not gain.entries or any(len(row) != m for row in gain.entries):
            raise InputError(f"{pd}: the matrix G must have rows of {m} entries (one per "
                             f"tracked output)")
    numbers = [gain.g, *np.ravel(np.asarray(gain.entries, dtype=float)).tolist()]
    if not all(math.isfinite(x) for x in numbers):
        raise InputError(f"{pd}: G must be finite")
    _check_reference(spec.reference, m)
    kinds = [type(a) for a in spec.actuators]
    for actuator in spec.actuators:
        where = f"block {actuator.block!r}"
        if not isinstance(actuator, (PWMExport, DCMotorExport)):
            raise InputError(f"block {getattr(actuator, 'block', '?')!r}: "
                             f"{type(actuator).__name__} cannot be exported")
        if spec.r != 1 or m != 1:
            raise InputError(f"{where}: a {type(actuator).__name__[:-6]} is single-channel; "
                             f"it cannot follow a law with {spec.r} controls of {m} outputs")
        if kinds.count(type(actuator)) > 1:
            raise InputError(f"{where}: only one {type(actuator).__name__[:-6]} can be "
                             f"exported")
        if isinstance(actuator, PWMExport):
            low = -actuator.u_max if actuator.u_min is None else actuator.u_min
            if not (actuator.period > 0 and actuator.u_max > low):
                raise InputError(f"{where}: need period > 0 and u_max > u_min")
            k = round(actuator.period / spec.step)
            if k < 1 or abs(k * spec.step - actuator.period) > 1e-9 * actuator.period:
                raise InputError(f"{where}: period {actuator.period:g} is not a multiple of "
                                 f"the step {spec.step:g}")
        elif not (actuator.R > 0 and actuator.L > 0):
            raise InputError(f"{where}: R and L must be > 0")
    if kinds == [DCMotorExport, PWMExport]:
        raise InputError(f"block {spec.actuators[1].block!r}: a PWM after the DC motor cannot "
                         f"be exported (the chain is law -> PWM -> motor -> plant)")


def _check_reference(ref: ReferenceExport, m: int) -> None:
    where = f"block {ref.block!r}"
    if ref.kind not in REFERENCE_KINDS:
        raise InputError(f"{where}: reference kind {ref.kind!r} cannot be exported (the "
                         f"controller FMU covers {', '.join(REFERENCE_KINDS)})")
    if not (ref.time_scale > 0 and ref.left_extension >= 0):
        raise InputError(f"{where}: need time_scale > 0 and left_extension >= 0")
    if ref.left_start and len(ref.left_start) != m:
        raise InputError(f"{where}: left_start needs {m} values")
    if ref.kind == "bessel":
        times = ref.times
        if len(times) < 2 or any(b <= a for a, b in zip(times, times[1:])):
            raise InputError(f"{where}: times must be at least 2 strictly increasing numbers")
        if len(ref.values) != len(times) or any(len(row) != m for row in ref.values):
            raise InputError(f"{where}: values must have {len(times)} rows of {m}")
        if not ref.omega_b > 0:
            raise InputError(f"{where}: omega_b must be > 0")
        if ref.state0 and (len(ref.state0) != 3 or any(len(row) != m for row in ref.state0)):
            raise InputError(f"{where}: state0 must have 3 rows (r, dr, ddr) of {m}")
    elif ref.kind == "constant":
        if len(ref.value) != m:
            raise InputError(f"{where}: value needs {m} numbers")
    else:
        for key in ("r", "dr", "ddr"):
            texts = getattr(ref, key)
            if (texts or key == "r") and len(texts) != m:
                raise InputError(f"{where}: '{key}' needs {m} expressions of t")
            for text in texts:
                expression_to_c(text, ref.block)


# ---------------------------------------------------------------- expressions --

def expression_to_c(text: str, block: str = "ref") -> str:
    """The C expression of a scenario expression of ``t`` (the language of
    :mod:`fmi_pd.scenario.expressions`: the same functions, no others).

    Raises
    ------
    InputError
        Naming `block`, for what has no C translation here.

    Examples
    --------
    >>> expression_to_c("0.5*sin(2*t) + t**2")
    '((0.5 * sin((2.0 * t))) + pow(t, 2.0))'
    >>> expression_to_c("sign(t)", "ref")
    Traceback (most recent call last):
    ...
    fmi_pd.errors.InputError: block 'ref': expression 'sign(t)' cannot be exported: function 'sign' has no C translation (sin, cos, tan, atan, exp, sqrt, abs, min, max)
    """
    def fail(why: str) -> InputError:
        return InputError(f"block {block!r}: expression {text!r} cannot be exported: {why}")

    def c(node: ast.AST) -> str:
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
                raise fail(f"{node.value!r} is not a number")
            try:
                value = float(node.value)
            except OverflowError:
                value = math.inf
            if not math.isfinite(value):
                raise fail(f"{node.value!r} is not finite")
            return repr(value)
        if isinstance(node, ast.Name):
            if node.id == "t":
                return "t"
            if node.id == "pi":
                return "M_PI"
            raise fail(f"unknown name {node.id!r} (t, pi)")
        if isinstance(node, ast.BinOp) and type(node.op) in _C_BINARY:
            return f"({c(node.left)} {_C_BINARY[type(node.op)]} {c(node.right)})"
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow):
            return f"pow({c(node.left)}, {c(node.right)})"
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.UAdd, ast.USub)):
            return f"({'-' if isinstance(node.op, ast.USub) else '+'}{c(node.operand)})"
        if isinstance(node, ast.Call):
            called = node.func.id if isinstance(node.func, ast.Name) else ast.unparse(node.func)
            if called not in _C_FUNCTIONS:
                raise fail(f"function {called!r} has no C translation "
                           f"({', '.join(_C_FUNCTIONS)})")
            function, arity = _C_FUNCTIONS[called]
            if node.keywords or not node.args or (arity and len(node.args) != arity):
                raise fail(f"{called}() takes {arity or '1 or more'} positional argument(s)")
            args = [c(a) for a in node.args]
            if arity is None:  # min/max of several: nested pairs, NaN-propagating like numpy
                out = args[0]
                for arg in args[1:]:
                    out = f"{function}({out}, {arg})"
                return out
            return f"{function}({', '.join(args)})"
        raise fail(f"{ast.unparse(node)!r} has no C translation (numbers, t, pi, + - * / **, "
                   f"functions)")

    if not isinstance(text, str):
        raise InputError(f"block {block!r}: expression {text!r} must be a string")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise fail(f"syntax error at column {exc.offset}") from None
    try:
        return c(tree.body)
    except RecursionError:
        raise fail("nested too deeply") from None
