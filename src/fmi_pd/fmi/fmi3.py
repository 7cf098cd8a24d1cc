"""A thin typed layer over the C API of an FMI 3.0 binary, with the interface of :mod:`.fmi2`.

:class:`FMU3Binary` and :class:`FMU3Instance` offer the methods and attributes of
:class:`~fmi_pd.fmi.fmi2.FMU2Binary` and :class:`~fmi_pd.fmi.fmi2.FMU2Instance` that the
master and :class:`~fmi_pd.sim.fmu_block.FMUBlock` use, so either drives a loop. As there,
the shared library is loaded with :mod:`ctypes`, every ``fmi3*`` function is bound once, the
per-step calls take pointers prepared in advance (:class:`Float64Values`, the out-arguments of
``fmi3DoStep`` and ``fmi3CompletedIntegratorStep``), and every call checks its status
(``fmi3OK`` and ``fmi3Warning`` go on; anything else raises :class:`FMI3Error`, an
:class:`~fmi_pd.fmi.fmi2.FMIError` naming the function, the instance and the last message).

Where FMI 3.0 differs, the FMI 2.0 names are kept:

* :meth:`FMU3Instance.setup_experiment` only stores the start and stop time and tolerance:
  FMI 3.0 passes them to ``fmi3EnterInitializationMode``.
* :meth:`FMU3Instance.new_discrete_states` is ``fmi3UpdateDiscreteStates``; it fills an
  :class:`EventInfo` with the field names of ``fmi2EventInfo``.
* :meth:`FMU3Instance.real_values` and :meth:`~FMU3Instance.set_real` are ``fmi3GetFloat64``
  and ``fmi3SetFloat64`` of Float64 variables: scalars, and elements ``x[i]`` of arrays
  (read and written through the arrays' values).
* A Co-Simulation instance is made without event mode and without early return
  (``eventModeUsed = earlyReturnAllowed = false``): the FMU handles its events inside
  ``fmi3DoStep``; one that asks to terminate ends the simulation
  (:class:`~fmi_pd.fmi.binding.TerminateRequested`), one that returns early is an error.

Example
-------
>>> from fmi_pd.build import build_fmu
>>> import tempfile
>>> fmu = build_fmu("AGV", tempfile.mkdtemp(), fmi_version="3.0")
>>> with FMU3Binary(fmu) as binary:
...     plant = binary.instantiate("CS", "plant")
...     plant.setup_experiment(0.0)
...     plant.enter_initialization_mode()
...     plant.exit_initialization_mode()
...     plant.set_real({"u": 1.0})
...     y = plant.real_values(["y", "dy"])      # prepared once
...     for n in range(100):
...         plant.do_step(n * 0.01, 0.01)
...     y.get()                                 # fmi3GetFloat64 into y.values
...     print(y.array.round(4))
[0.2469 0.2304]
"""

from __future__ import annotations

import ctypes
import os
from ctypes import (
    CFUNCTYPE,
    Structure,
    c_bool,
    c_char_p,
    c_double,
    c_float,
    c_int,
    c_int8,
    c_int16,
    c_int32,
    c_int64,
    c_size_t,
    c_uint8,
    c_uint16,
    c_uint32,
    c_uint64,
    c_void_p,
)
from typing import Sequence

from fmi_pd.fmi.fmi2 import FMIError, LogRecord
from fmi_pd.fmi.binding import (
    FMUBinaryBase,
    FMUInstanceBase,
    TerminateRequested,
    ValuesBuffer,
    as_pointer,
)

__all__ = [
    "FMI3Error",
    "LogRecord3",
    "EventInfo",
    "FMU3Binary",
    "FMU3Instance",
    "Float64Values",
    "STATUS_NAMES",
]

#: Names of the ``fmi3Status`` values, indexed by status.
STATUS_NAMES = ("fmi3OK", "fmi3Warning", "fmi3Discard", "fmi3Error", "fmi3Fatal")
_ERROR = 3

# --------------------------------------------------------------------- C types --

_Logger = CFUNCTYPE(None, c_void_p, c_int, c_char_p, c_char_p)  # fmi3LogMessageCallback


class EventInfo(Structure):
    """What ``fmi3UpdateDiscreteStates`` returns through its six pointers.

    The fields carry the names of ``fmi2EventInfo`` (``newDiscreteStatesNeeded`` is FMI 3.0's
    ``discreteStatesNeedUpdate``), so that the master reads either.
    """

    _fields_ = [
        ("newDiscreteStatesNeeded", c_bool),
        ("terminateSimulation", c_bool),
        ("nominalsOfContinuousStatesChanged", c_bool),
        ("valuesOfContinuousStatesChanged", c_bool),
        ("nextEventTimeDefined", c_bool),
        ("nextEventTime", c_double),
    ]

    @property
    def discreteStatesNeedUpdate(self) -> bool:  # noqa: N802 - the FMI 3.0 name
        return self.newDiscreteStatesNeeded


_P = c_void_p  # every pointer argument: callers pass ctypes arrays, byref()s or c_void_p's
#: The numeric types other than Float64, by the name of their get function and C type
#: (enumerations are read as Int64).
_TYPED = {"Float32": ("Float32", c_float), "Int8": ("Int8", c_int8), "UInt8": ("UInt8", c_uint8),
          "Int16": ("Int16", c_int16), "UInt16": ("UInt16", c_uint16),
          "Int32": ("Int32", c_int32), "UInt32": ("UInt32", c_uint32),
          "Int64": ("Int64", c_int64), "UInt64": ("UInt64", c_uint64),
          "Boolean": ("Boolean", c_bool), "Enumeration": ("Int64", c_int64)}
# name: (restype, argtypes) of the functions this layer binds (FMI 3.0, fmi3FunctionTypes.h),
# grouped by the interface that needs them.
_COMMON = {
    "fmi3FreeInstance": (None, [c_void_p]),
    "fmi3EnterInitializationMode": (c_int, [c_void_p, c_bool, c_double, c_double, c_bool,
                                            c_double]),
    "fmi3ExitInitializationMode": (c_int, [c_void_p]),
    "fmi3Terminate": (c_int, [c_void_p]),
    "fmi3Reset": (c_int, [c_void_p]),
    "fmi3GetFloat64": (c_int, [c_void_p, _P, c_size_t, _P, c_size_t]),
    "fmi3SetFloat64": (c_int, [c_void_p, _P, c_size_t, _P, c_size_t]),
    **{f"fmi3Get{name}": (c_int, [c_void_p, _P, c_size_t, _P, c_size_t])
       for name, _ in set(_TYPED.values())},
    "fmi3GetFMUState": (c_int, [c_void_p, _P]),
    "fmi3SetFMUState": (c_int, [c_void_p, c_void_p]),
    "fmi3FreeFMUState": (c_int, [c_void_p, _P]),
    "fmi3GetDirectionalDerivative": (c_int, [c_void_p, _P, c_size_t, _P, c_size_t, _P, c_size_t,
                                             _P, c_size_t]),
}
_MODEL_EXCHANGE = {
    "fmi3InstantiateModelExchange": (c_void_p, [c_char_p, c_char_p, c_char_p, c_bool, c_bool,
                                                c_void_p, _Logger]),
    "fmi3EnterEventMode": (c_int, [c_void_p]),
    "fmi3UpdateDiscreteStates": (c_int, [c_void_p, _P, _P, _P, _P, _P, _P]),
    "fmi3EnterContinuousTimeMode": (c_int, [c_void_p]),
    "fmi3CompletedIntegratorStep": (c_int, [c_void_p, c_bool, _P, _P]),
    "fmi3SetTime": (c_int, [c_void_p, c_double]),
    "fmi3SetContinuousStates": (c_int, [c_void_p, _P, c_size_t]),
    "fmi3GetContinuousStateDerivatives": (c_int, [c_void_p, _P, c_size_t]),
    "fmi3GetContinuousStates": (c_int, [c_void_p, _P, c_size_t]),
}
_CO_SIMULATION = {
    "fmi3InstantiateCoSimulation": (c_void_p, [c_char_p, c_char_p, c_char_p, c_bool, c_bool,
                                               c_bool, c_bool, _P, c_size_t, c_void_p, _Logger,
                                               c_void_p]),
    "fmi3DoStep": (c_int, [c_void_p, c_double, c_double, c_bool, _P, _P, _P, _P]),
}
_OPTIONAL = frozenset({"fmi3GetFMUState", "fmi3SetFMUState", "fmi3FreeFMUState",
                       "fmi3GetDirectionalDerivative",
                       *(f"fmi3Get{name}" for name, _ in _TYPED.values())})
_PER_STEP = frozenset({"fmi3GetFloat64", "fmi3SetFloat64", "fmi3DoStep", "fmi3SetTime",
                       "fmi3SetContinuousStates", "fmi3GetContinuousStateDerivatives",
                       "fmi3CompletedIntegratorStep", "fmi3GetDirectionalDerivative"})


# ---------------------------------------------------------------------- errors --

class LogRecord3(LogRecord):
    """One message an FMI 3.0 instance passed to the logger callback."""

    __slots__ = ()
    status_names = STATUS_NAMES


class FMI3Error(FMIError):
    """An ``fmi3*`` call returned ``fmi3Discard``, ``fmi3Error`` or ``fmi3Fatal`` (or
    ``fmi3DoStep`` asked to terminate, or returned early).

    An :class:`~fmi_pd.fmi.fmi2.FMIError` (same attributes), with the status named as in
    FMI 3.0.
    """

    status_names = STATUS_NAMES


# ------------------------------------------------------------------ the binary --

class FMU3Binary(FMUBinaryBase):
    """The unzipped FMU and its loaded shared library, with every ``fmi3*`` function bound once.

    Parameters
    ----------
    fmu : str or Path
        An FMI 3.0 ``.fmu`` file (a binary for this platform inside).
    unzip_dir : str or Path, optional
        Where to unzip it; a temporary folder (removed by :meth:`close`) by default.

    Attributes
    ----------
    path : Path
        The FMU file.
    archive : FMUArchive
        What :func:`~fmi_pd.fmi.archive.inspect_fmu` read.
    model_description : fmpy.model_description.ModelDescription
        As read by fmpy.
    variables : dict
        Variable name -> fmpy ``ModelVariable``.
    """

    fmi_version_prefix = "3."
    fmi_version_label = "FMI 3.0"
    value_type = "Float64"
    common_functions = _COMMON
    co_simulation_functions = _CO_SIMULATION
    model_exchange_functions = _MODEL_EXCHANGE
    optional_functions = _OPTIONAL
    per_step_functions = _PER_STEP

    def instantiate(self, kind: str = "CS", name: str | None = None,
                    logging_on: bool = False) -> FMU3Instance:
        """A new instance: ``fmi3InstantiateCoSimulation`` (``"CS"``) or
        ``fmi3InstantiateModelExchange`` (``"ME"``); see :meth:`FMU2Binary.instantiate`."""
        return super().instantiate(kind, name, logging_on)


# ---------------------------------------------------------------- the instance --

class FMU3Instance(FMUInstanceBase):
    """One ``fmi3Instance``: the FMI 3.0 calls, each checked, for CS or ME.

    Build with :meth:`FMU3Binary.instantiate`. Methods are those of
    :class:`~fmi_pd.fmi.fmi2.FMU2Instance`. The messages the FMU logs are kept in
    :attr:`log` (the last 1000).
    """

    error_type = FMI3Error
    c_names = {
        "free": "fmi3FreeInstance", "exit_initialization": "fmi3ExitInitializationMode",
        "terminate": "fmi3Terminate", "reset": "fmi3Reset", "set_time": "fmi3SetTime",
        "set_states": "fmi3SetContinuousStates", "get_states": "fmi3GetContinuousStates",
        "get_derivatives": "fmi3GetContinuousStateDerivatives",
        "enter_event_mode": "fmi3EnterEventMode",
        "enter_continuous_time_mode": "fmi3EnterContinuousTimeMode",
        "get_fmu_state": "fmi3GetFMUState", "set_fmu_state": "fmi3SetFMUState",
        "free_fmu_state": "fmi3FreeFMUState",
    }
    typed_getters = {kind: (f"fmi3Get{name}", ctype) for kind, (name, ctype) in _TYPED.items()}

    def __init__(self, binary: FMU3Binary, kind: str, name: str, logging_on: bool) -> None:
        super().__init__(binary, kind, name)
        md = binary.model_description
        self._experiment = (0.0, None, None)  # start time, stop time, tolerance

        def logger(env, status, category, message):
            self._keep(LogRecord3(int(status), (category or b"").decode(errors="replace"),
                                  (message or b"").decode(errors="replace")))

        self._logger = _Logger(logger)  # keep the callback alive as long as the instance
        resources = str((binary.unzip_dir / "resources").resolve()) + os.sep
        token, resources = md.guid.encode(), resources.encode()
        if kind == "CS":
            function = "fmi3InstantiateCoSimulation"
            c = self._f[function](name.encode(), token, resources, False, logging_on,
                                  False, False, None, 0, None, self._logger, None)
        else:
            function = "fmi3InstantiateModelExchange"
            c = self._f[function](name.encode(), token, resources, False, logging_on,
                                  None, self._logger)
        if not c:
            raise FMI3Error(function, name, _ERROR, self._problem())
        self._c = c_void_p(c)
        # Prepared for the per-step calls of this version (the base prepares the others).
        self._doStep = self._step_f.get("fmi3DoStep")
        self._completed = self._step_f.get("fmi3CompletedIntegratorStep")
        self._directional = self._step_f.get("fmi3GetDirectionalDerivative")
        self._true = c_bool(True)
        self._flags = (c_bool * 3)()  # enterEventMode / eventHandlingNeeded, terminate, early
        self._last_time = c_double()
        self._flag_ptrs = tuple(ctypes.byref(self._flags, i * ctypes.sizeof(c_bool))
                                for i in range(3))
        self._last_time_ptr = ctypes.byref(self._last_time)

    # -- life cycle -------------------------------------------------------------------
    def setup_experiment(self, start_time: float, stop_time: float | None = None,
                         tolerance: float | None = None) -> None:
        """Keep the experiment for :meth:`enter_initialization_mode` (FMI 3.0 has no
        ``fmi3SetupExperiment``)."""
        self._experiment = (float(start_time), stop_time, tolerance)

    def enter_initialization_mode(self) -> None:
        """``fmi3EnterInitializationMode`` with the experiment of :meth:`setup_experiment`."""
        start_time, stop_time, tolerance = self._experiment
        self._call("fmi3EnterInitializationMode", tolerance is not None, tolerance or 0.0,
                   start_time, stop_time is not None, stop_time or 0.0)

    # -- values -----------------------------------------------------------------------
    def real_values(self, names: Sequence[str], buffer: ctypes.Array | None = None,
                    offset: int = 0) -> Float64Values:
        """Prepared value references and values of Float64 variables `names`."""
        return Float64Values(self, names, buffer, offset)

    def typed_get(self, function: str, vr: ctypes.Array, n_vr: int, values: ctypes.Array,
                  n_values: int) -> None:
        """``fmi3Get<Type>`` of `n_vr` variables (`n_values` values) into `values`."""
        self._call(function, vr, n_vr, values, n_values)

    # -- Co-Simulation ------------------------------------------------------------------
    def do_step(self, t: float, h: float) -> None:
        """``fmi3DoStep(t, h, noSetFMUStatePriorToCurrentPoint=true, ...)``.

        Raises
        ------
        TerminateRequested
            The FMU asks to terminate (``terminateSimulation``): it ends the simulation at its
            ``lastSuccessfulTime``.
        FMI3Error
            A failed step, or an early return (not allowed at instantiation).
        """
        flags = self._flags
        self._time.value, self._step.value = t, h
        status = self._doStep(self._c, self._time, self._step, self._true, *self._flag_ptrs,
                              self._last_time_ptr)
        if status:
            self.check(status, "fmi3DoStep")
        if flags[1]:
            raise TerminateRequested(self.name, f"in fmi3DoStep from t = {t:.17g}",
                                     self._last_time.value)
        if flags[2]:
            problem = self._problem()
            raise FMI3Error("fmi3DoStep", self.name, status,
                            f"the FMU returned early at t = {self._last_time.value:.17g}"
                            + (f" ({problem})" if problem else ""))

    # -- Model Exchange -----------------------------------------------------------------
    def completed_integrator_step(self) -> tuple[bool, bool]:
        """``fmi3CompletedIntegratorStep``: ``(enterEventMode, terminateSimulation)``."""
        status = self._completed(self._c, self._true, *self._flag_ptrs[:2])
        if status:
            self.check(status, "fmi3CompletedIntegratorStep")
        return bool(self._flags[0]), bool(self._flags[1])

    def new_discrete_states(self) -> EventInfo:
        """``fmi3UpdateDiscreteStates``, into an :class:`EventInfo`."""
        info = EventInfo()
        self._call("fmi3UpdateDiscreteStates",
                   *(ctypes.byref(info, getattr(EventInfo, field).offset)
                     for field, _ in EventInfo._fields_))
        return info

    # -- optional capabilities ------------------------------------------------------------
    def directional_derivative(self, unknowns: Float64Values, knowns: Float64Values,
                               seed: ctypes.Array, result: ctypes.Array) -> None:
        """``fmi3GetDirectionalDerivative``: ``result = (d unknowns / d knowns) seed``.

        `unknowns` and `knowns` give the value references; `seed` (``len(knowns)`` doubles)
        and `result` (``len(unknowns)`` doubles) are prepared ctypes arrays.
        """
        if self._directional is None:
            self._optional("fmi3GetDirectionalDerivative")  # raises: not exported
        if not (unknowns.direct and knowns.direct):
            seed, result, out = self._whole_arrays(unknowns, knowns, seed, result)
        status = self._directional(self._c, unknowns.vr, unknowns._n, knowns.vr, knowns._n,
                                   as_pointer(seed), knowns._n_values, as_pointer(result),
                                   unknowns._n_values)
        if status:
            self.check(status, "fmi3GetDirectionalDerivative")
        if not (unknowns.direct and knowns.direct):
            for i, position in enumerate(unknowns.positions or range(unknowns.n)):
                out[i] = result[position]

    @staticmethod
    def _whole_arrays(unknowns: Float64Values, knowns: Float64Values, seed: ctypes.Array,
                      result: ctypes.Array) -> tuple[ctypes.Array, ctypes.Array, ctypes.Array]:
        """The seed and result of a directional derivative over whole array variables (FMI
        3.0 seeds and returns every element of the variables it is given)."""
        full_seed = (c_double * max(knowns.n_full, 1))()
        for i, position in enumerate(knowns.positions or range(knowns.n)):
            full_seed[position] += seed[i]
        return full_seed, (c_double * max(unknowns.n_full, 1))(), result

    def __repr__(self) -> str:
        return f"FMU3Instance({self.binary.path.name!r}, kind={self.kind!r}, name={self.name!r})"


FMU3Binary.instance_type = FMU3Instance


class Float64Values(ValuesBuffer):
    """The value references and values of some Float64 scalars of one instance.

    :class:`~fmi_pd.fmi.fmi2.RealValues` for FMI 3.0: :meth:`get` is ``fmi3GetFloat64`` into
    :attr:`values`, :meth:`set` is ``fmi3SetFloat64`` from it; both pass pointers made at
    construction, so they allocate nothing. Elements ``x[i]`` of array variables go through
    the arrays' values (see :class:`~fmi_pd.fmi.binding.ValuesBuffer`). `buffer` and
    `offset` as for ``RealValues``.
    """

    def __init__(self, instance: FMU3Instance, names: Sequence[str],
                 buffer: ctypes.Array | None = None, offset: int = 0) -> None:
        super().__init__(instance, names, buffer, offset,
                         instance._step_f["fmi3GetFloat64"], instance._step_f["fmi3SetFloat64"])

    def get(self) -> None:
        """``fmi3GetFloat64`` into :attr:`values`."""
        status = self._get(self.instance._c, self._vr_p, self._n, self._values_p,
                           self._n_values)
        if status:
            self.instance.check(status, "fmi3GetFloat64")

    def set(self) -> None:
        """``fmi3SetFloat64`` from :attr:`values`."""
        status = self._set(self.instance._c, self._vr_p, self._n, self._values_p,
                           self._n_values)
        if status:
            self.instance.check(status, "fmi3SetFloat64")
