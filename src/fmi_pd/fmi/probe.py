"""One Model Exchange instance evaluated at many points by one C call.

A caller that needs an FMU's derivatives, outputs and directional derivatives at thousands
of points (the design's probes of eq. 1) pays a few microseconds per FMI call from Python,
several dozen calls per point. :class:`PointProbe` hands the whole list of points to a small
C loop (``probe.c``, compiled on demand like the batch loop of the master) that, at each
point, re-initializes the instance when the point's parameters differ from the last ones
set, sets the time, the inputs and the continuous states, and reads the derivatives, the
outputs and the directional derivatives asked for, into numpy arrays with one row per point.

It offers evaluation only: what the points mean is the caller's business.

Example
-------
>>> import numpy as np
>>> from fmi_pd.build import builtin_fmu
>>> from fmi_pd.fmi import initialize, load_binary, open_fmu
>>> with load_binary(builtin_fmu("AGV")) as binary:
...     instance = open_fmu(binary, "ME", "probe")
...     _ = initialize(instance, 0.0, {"M": 1.0})
...     probe = PointProbe(instance, parameters=("M",), parameter_values=[1.0])
...     out = probe.evaluate(states=np.array([[0.0, 1.0], [0.0, 2.0]]),
...                          parameters=np.array([[1.0], [2.0]]), derivatives=True)
...     instance.free()
>>> out.derivatives[:, 0].tolist()   # x' = (dy, ...): the states' first derivative
[1.0, 2.0]
"""

from __future__ import annotations

import ctypes
import time
from ctypes import POINTER, Structure, c_double, c_int, c_size_t, c_uint, c_void_p
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from fmi_pd.compiler import compiled_library
from fmi_pd.fmi.binding import FMUBinaryBase, FMUInstanceBase, TerminateRequested
from fmi_pd.fmi.description import find_element

__all__ = ["PointProbe", "Evaluation", "probe_supports", "loop_seconds"]

#: The FMI functions of the loop, by role, for each major version (None: not in it).
_NAMES = {
    "2": ("fmi2Reset", "fmi2SetReal", "fmi2GetReal", "fmi2SetupExperiment",
          "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2NewDiscreteStates",
          "fmi2EnterContinuousTimeMode", "fmi2SetTime", "fmi2SetContinuousStates",
          "fmi2GetDerivatives", "fmi2GetDirectionalDerivative"),
    "3": ("fmi3Reset", "fmi3SetFloat64", "fmi3GetFloat64", None,
          "fmi3EnterInitializationMode", "fmi3ExitInitializationMode",
          "fmi3UpdateDiscreteStates", "fmi3EnterContinuousTimeMode", "fmi3SetTime",
          "fmi3SetContinuousStates", "fmi3GetContinuousStateDerivatives",
          "fmi3GetDirectionalDerivative"),
}

#: Probe.failed_call of probe.c, by the index of the role in _NAMES (the parameters' set is
#: the set function's; calls 8.. follow the table from set time on).
_CALL_ROLE = {1: 0, 2: 1, 3: 3, 4: 4, 5: 5, 6: 6, 7: 7, 8: 8, 9: 1, 10: 9, 11: 10, 12: 2,
              13: 11}
_TERMINATED = -1

_loop_time = [0.0]  # seconds in the C loop, all the probes of this process


def loop_seconds() -> float:
    """Seconds this process has spent in the probing loop's C calls, every probe together:
    the FMU's own time in a design, the rest of which is the Python around it (benchmarks)."""
    return _loop_time[0]


class _Functions(Structure):
    _fields_ = [("version", c_int), *((name, c_void_p) for name in (
        "reset", "set_real", "get_real", "setup_experiment", "enter_initialization",
        "exit_initialization", "update_discrete", "enter_continuous", "set_time", "set_states",
        "get_derivatives", "directional"))]


class _Jacobian(Structure):
    _fields_ = [("n_unknown", c_size_t), ("unknown", c_void_p), ("n_known", c_size_t),
                ("known", c_void_p), ("out", c_void_p)]


class _Probe(Structure):
    _fields_ = [("instance", c_void_p), ("n", c_size_t), ("start_time", c_double),
                ("n_par", c_size_t), ("vr_par", c_void_p), ("par", c_void_p),
                ("par_last", c_void_p), ("t", c_void_p), ("n_in", c_size_t),
                ("vr_in", c_void_p), ("u", c_void_p), ("nx", c_size_t), ("x", c_void_p),
                ("dx", c_void_p), ("n_out", c_size_t), ("vr_out", c_void_p), ("y", c_void_p),
                ("n_jacobians", c_size_t), ("jacobians", c_void_p), ("column", c_void_p),
                ("failed_point", c_size_t), ("failed_call", c_int), ("status", c_int)]


@lru_cache(maxsize=1)
def _loop() -> Any:
    """``fmi_pd_probe`` of the compiled probing loop."""
    library = ctypes.CDLL(str(compiled_library("fmi_pd_probe", [Path(__file__).with_name(
        "probe.c")])))
    function = library.fmi_pd_probe
    function.restype = c_int
    function.argtypes = [POINTER(_Functions), POINTER(_Probe)]
    return library, function


def probe_supports(binary: FMUBinaryBase, names: Sequence[str]) -> bool:
    """Whether every one of `names` is a scalar variable of the binary's real type (Real,
    Float64): the loop reads and sets only those (elements of FMI 3.0 arrays and other types
    go through the instance's own calls)."""
    md = binary.model_description
    for name in names:
        element = find_element(md, name)
        if element is None or element.type != binary.value_type or element.size != 1:
            return False
    return True


@dataclass(frozen=True)
class Evaluation:
    """What :meth:`PointProbe.evaluate` read, one row per point (None: not asked).

    Attributes
    ----------
    derivatives : ndarray (n, nx) or None
    outputs : ndarray (n, n_outputs) or None
        The variables named by ``outputs``, in that order.
    jacobians : tuple of ndarray (n, n_unknowns, n_knowns)
        ``d unknowns / d knowns`` of each pair asked for, in that order.
    """

    derivatives: np.ndarray | None
    outputs: np.ndarray | None
    jacobians: tuple[np.ndarray, ...]


def _references(binary: FMUBinaryBase, names: Sequence[str]) -> ctypes.Array:
    return (c_uint * max(len(names), 1))(*binary.value_references(list(names)))


def _rows(values: np.ndarray | None, n: int, width: int, what: str) -> np.ndarray | None:
    """`values` as a C-contiguous float64 (n, width) matrix (or None)."""
    if values is None:
        return None
    array = np.ascontiguousarray(values, dtype=np.float64).reshape(n, width)
    if not np.isfinite(array).all():
        raise ValueError(f"{what}: not finite")
    return array


class PointProbe:
    """One initialized Model Exchange instance, evaluated at many points per call.

    Parameters
    ----------
    instance : FMUInstanceBase
        A Model Exchange instance in continuous-time mode (:func:`~fmi_pd.fmi.session.
        initialize`); the probe drives it (and re-initializes it) from then on.
    parameters : sequence of str
        The Real parameters the points give: the instance is reset and initialized again
        (at `start_time`) whenever a point's values differ from the last ones set.
    parameter_values : sequence of float, optional
        The values of `parameters` the instance was initialized with (by default unknown: the
        first point re-initializes it).
    inputs : sequence of str
        The Real inputs the points give.
    start_time : float
        The start time of a re-initialization.

    Notes
    -----
    Every variable must be a scalar of the FMU's real type (:func:`probe_supports`).
    """

    def __init__(self, instance: FMUInstanceBase, *, parameters: Sequence[str] = (),
                 parameter_values: Sequence[float] | None = None,
                 inputs: Sequence[str] = (), start_time: float = 0.0) -> None:
        if instance.kind != "ME":
            raise ValueError(f"{instance.name}: a probe needs a Model Exchange instance")
        self.instance, self.binary = instance, instance.binary
        version = self.binary.model_description.fmiVersion.split(".")[0]
        typed, untyped = self.binary.functions("ME"), self.binary.step_functions("ME")

        def address(name: str | None) -> int | None:
            function = None if name is None else untyped.get(name, typed.get(name))
            return None if function is None else ctypes.cast(function, c_void_p).value

        self._functions = _Functions(int(version), *map(address, _NAMES[version]))
        self._c_names = _NAMES[version]
        self.parameters, self.inputs = tuple(parameters), tuple(inputs)
        self.nx = instance.n_states
        self._vr_par = _references(self.binary, self.parameters)
        self._vr_in = _references(self.binary, self.inputs)
        self._par_last = np.full(max(len(self.parameters), 1), np.nan)
        if parameter_values is not None:
            self._par_last[: len(self.parameters)] = np.asarray(parameter_values, float)
        self._start_time = float(start_time)
        self._references: dict[tuple[str, ...], ctypes.Array] = {}
        self.calls = 0  # evaluate() calls, and the points they evaluated (for tests)
        self.points = 0

    def _vr(self, names: Sequence[str]) -> ctypes.Array:
        key = tuple(names)
        vr = self._references.get(key)
        if vr is None:
            vr = self._references[key] = _references(self.binary, key)
        return vr

    def evaluate(self, n: int | None = None, *, t: np.ndarray | None = None,
                 states: np.ndarray | None = None, parameters: np.ndarray | None = None,
                 inputs: np.ndarray | None = None, derivatives: bool = False,
                 outputs: Sequence[str] = (),
                 jacobians: Sequence[tuple[Sequence[str], Sequence[str]]] = ()) -> Evaluation:
        """Evaluate the instance at `n` points (one C call).

        Parameters
        ----------
        n : int, optional
            The number of points (by default the rows of the first array given).
        t : ndarray (n,), optional
            The time of each point (not set when omitted).
        states : ndarray (n, nx), optional
            The continuous states (not set when omitted).
        parameters : ndarray (n, n_parameters), optional
            Values of the probe's `parameters` (the instance keeps its own when omitted).
        inputs : ndarray (n, n_inputs), optional
            Values of the probe's `inputs`.
        derivatives : bool
            Read the derivatives of the continuous states.
        outputs : sequence of str
            Real variables to read.
        jacobians : sequence of (unknowns, knowns)
            ``d unknowns / d knowns`` by directional derivatives, one known at a time with
            seed 1.

        Raises
        ------
        FMIError, FMI3Error
            A call failed (the message names the point); TerminateRequested: the FMU asked
            to terminate in a re-initialization.
        """
        given = [a for a in (t, states, parameters, inputs) if a is not None]
        if n is None:
            n = len(given[0]) if given else 1
        n = int(n)
        inst = self.instance
        t = None if t is None else np.ascontiguousarray(t, dtype=np.float64).reshape(n)
        x = _rows(states, n, self.nx, "states")
        par = _rows(parameters, n, len(self.parameters), "parameters")
        u = _rows(inputs, n, len(self.inputs), "inputs")
        dx = np.empty((n, self.nx)) if derivatives else None
        y = np.empty((n, len(outputs))) if outputs else None
        blocks = [(self._vr(unknowns), len(unknowns), self._vr(knowns), len(knowns))
                  for unknowns, knowns in jacobians]
        out = [np.empty((n, nu, nk)) for _, nu, _, nk in blocks]
        table = (_Jacobian * max(len(blocks), 1))(*(
            _Jacobian(nu, ctypes.addressof(vu), nk, ctypes.addressof(vk), o.ctypes.data)
            for (vu, nu, vk, nk), o in zip(blocks, out)))
        column = np.empty(max([nu for _, nu, _, _ in blocks] + [1]))

        def pointer(array):
            return None if array is None else array.ctypes.data

        probe = _Probe(
            instance=inst._c.value, n=n, start_time=self._start_time,
            n_par=len(self.parameters), vr_par=ctypes.addressof(self._vr_par), par=pointer(par),
            par_last=self._par_last.ctypes.data, t=pointer(t), n_in=len(self.inputs),
            vr_in=ctypes.addressof(self._vr_in), u=pointer(u), nx=self.nx, x=pointer(x),
            dx=pointer(dx), n_out=len(outputs), vr_out=ctypes.addressof(self._vr(outputs)),
            y=pointer(y), n_jacobians=len(blocks), jacobians=ctypes.addressof(table),
            column=column.ctypes.data)
        start = time.perf_counter()
        call = _loop()[1](ctypes.byref(self._functions), ctypes.byref(probe))
        _loop_time[0] += time.perf_counter() - start
        self.calls += 1
        self.points += n
        if call:
            self._raise(call, probe)
        return Evaluation(dx, y, tuple(out))

    def _raise(self, call: int, probe: _Probe) -> None:
        inst, point = self.instance, int(probe.failed_point)
        if probe.status == _TERMINATED:
            raise TerminateRequested(inst.name, f"when re-initialized for point {point} of a "
                                                f"probe")
        function = self._c_names[_CALL_ROLE[call]]
        problem = inst._problem()
        raise inst.error_type(function, inst.name, int(probe.status),
                              f"at point {point} of a probe" + (f": {problem}" if problem
                                                                 else ""))
