"""A thin typed layer over the C API of an FMI 2.0 binary, for the co-simulation master.

fmpy is used only to read ``modelDescription.xml`` and to unzip the FMU; the shared library is
loaded here with :mod:`ctypes`, every ``fmi2*`` function is bound once with its
``argtypes``/``restype``, and the calls that run at every step go through a second binding
without ``argtypes`` and take ctypes arguments prepared in advance (:class:`RealValues`, the
instance's time and step), so that a step converts and allocates nothing for FMU I/O.

Every call checks its status: ``fmi2OK`` and ``fmi2Warning`` go on (warnings stay in the log),
anything else raises :class:`FMIError`, which names the function, the instance and the last
message the FMU logged (the plant FMUs log, e.g., which variable became NaN).

Example
-------
>>> from fmi_pd.build import builtin_fmu
>>> with FMU2Binary(builtin_fmu("AGV")) as binary:
...     plant = binary.instantiate("CS", "plant")
...     plant.setup_experiment(0.0)
...     plant.enter_initialization_mode()
...     plant.exit_initialization_mode()
...     plant.set_real({"u": 1.0})
...     y = plant.real_values(["y", "dy"])      # prepared once
...     for n in range(100):
...         plant.do_step(n * 0.01, 0.01)
...     y.get()                                 # fmi2GetReal into y.values
...     print(y.array.round(4))
[0.2469 0.2304]
"""

from __future__ import annotations

import ctypes
from ctypes import (
    CFUNCTYPE,
    POINTER,
    Structure,
    c_char_p,
    c_double,
    c_int,
    c_size_t,
    c_void_p,
)
from typing import ClassVar, NamedTuple, Sequence


from fmi_pd.fmi.binding import (
    FMUBinaryBase,
    FMUInstanceBase,
    TerminateRequested,
    ValuesBuffer,
    as_pointer,
    status_name,
)
from fmi_pd.errors import FMUError

__all__ = [
    "FMIError",
    "LogRecord",
    "EventInfo",
    "FMU2Binary",
    "FMU2Instance",
    "RealValues",
    "STATUS_NAMES",
]

#: Names of the ``fmi2Status`` values, indexed by status.
STATUS_NAMES = ("fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending")
_ME, _CS = 0, 1  # fmi2Type
_TRUE = 1
_DISCARD = 2  # fmi2Discard
_LAST_SUCCESSFUL_TIME, _TERMINATED = 2, 3  # fmi2StatusKind

# --------------------------------------------------------------------- C types --

_Logger = CFUNCTYPE(None, c_void_p, c_char_p, c_int, c_char_p, c_char_p)
_Allocate = CFUNCTYPE(c_void_p, c_size_t, c_size_t)
_Free = CFUNCTYPE(None, c_void_p)
_StepFinished = CFUNCTYPE(None, c_void_p, c_int)


class _CallbackFunctions(Structure):
    """``fmi2CallbackFunctions`` (FMI 2.0, section 2.1.5)."""

    _fields_ = [
        ("logger", _Logger),
        ("allocateMemory", _Allocate),
        ("freeMemory", _Free),
        ("stepFinished", _StepFinished),
        ("componentEnvironment", c_void_p),
    ]


class EventInfo(Structure):
    """``fmi2EventInfo``, filled by ``fmi2NewDiscreteStates``."""

    _fields_ = [
        ("newDiscreteStatesNeeded", c_int),
        ("terminateSimulation", c_int),
        ("nominalsOfContinuousStatesChanged", c_int),
        ("valuesOfContinuousStatesChanged", c_int),
        ("nextEventTimeDefined", c_int),
        ("nextEventTime", c_double),
    ]


# The C library's calloc/free serve as the FMU's memory callbacks (no Python in the way).
_libc = ctypes.CDLL(None)
_CALLOC = ctypes.cast(_libc.calloc, _Allocate)
_FREE = ctypes.cast(_libc.free, _Free)

_P = c_void_p  # every pointer argument: callers pass ctypes arrays or prepared c_void_p's
# name: (restype, argtypes) of the functions this layer binds (FMI 2.0, fmi2FunctionTypes.h).
_COMMON = {
    "fmi2Instantiate": (c_void_p, [c_char_p, c_int, c_char_p, c_char_p,
                                   POINTER(_CallbackFunctions), c_int, c_int]),
    "fmi2FreeInstance": (None, [c_void_p]),
    "fmi2SetDebugLogging": (c_int, [c_void_p, c_int, c_size_t, _P]),
    "fmi2SetupExperiment": (c_int, [c_void_p, c_int, c_double, c_double, c_int, c_double]),
    "fmi2EnterInitializationMode": (c_int, [c_void_p]),
    "fmi2ExitInitializationMode": (c_int, [c_void_p]),
    "fmi2Terminate": (c_int, [c_void_p]),
    "fmi2Reset": (c_int, [c_void_p]),
    "fmi2GetReal": (c_int, [c_void_p, _P, c_size_t, _P]),
    "fmi2SetReal": (c_int, [c_void_p, _P, c_size_t, _P]),
    "fmi2GetInteger": (c_int, [c_void_p, _P, c_size_t, _P]),
    "fmi2GetBoolean": (c_int, [c_void_p, _P, c_size_t, _P]),
    "fmi2GetFMUstate": (c_int, [c_void_p, _P]),
    "fmi2SetFMUstate": (c_int, [c_void_p, c_void_p]),
    "fmi2FreeFMUstate": (c_int, [c_void_p, _P]),
    "fmi2GetDirectionalDerivative": (c_int, [c_void_p, _P, c_size_t, _P, c_size_t, _P, _P]),
}
_MODEL_EXCHANGE = {
    "fmi2EnterEventMode": (c_int, [c_void_p]),
    "fmi2NewDiscreteStates": (c_int, [c_void_p, POINTER(EventInfo)]),
    "fmi2EnterContinuousTimeMode": (c_int, [c_void_p]),
    "fmi2CompletedIntegratorStep": (c_int, [c_void_p, c_int, _P, _P]),
    "fmi2SetTime": (c_int, [c_void_p, c_double]),
    "fmi2SetContinuousStates": (c_int, [c_void_p, _P, c_size_t]),
    "fmi2GetDerivatives": (c_int, [c_void_p, _P, c_size_t]),
    "fmi2GetContinuousStates": (c_int, [c_void_p, _P, c_size_t]),
}
_CO_SIMULATION = {
    "fmi2DoStep": (c_int, [c_void_p, c_double, c_double, c_int]),
    "fmi2GetBooleanStatus": (c_int, [c_void_p, c_int, _P]),
    "fmi2GetRealStatus": (c_int, [c_void_p, c_int, _P]),
}
_OPTIONAL = frozenset({"fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate",
                       "fmi2GetDirectionalDerivative", "fmi2GetInteger", "fmi2GetBoolean",
                       "fmi2GetBooleanStatus", "fmi2GetRealStatus"})
_PER_STEP = frozenset({"fmi2GetReal", "fmi2SetReal", "fmi2DoStep", "fmi2SetTime",
                       "fmi2SetContinuousStates", "fmi2GetDerivatives",
                       "fmi2CompletedIntegratorStep", "fmi2GetDirectionalDerivative"})


# ---------------------------------------------------------------------- errors --

class LogRecord(NamedTuple):
    """One message an FMU instance passed to the logger callback."""

    status: int
    category: str
    message: str

    # Not annotated, so not a field: the names of the statuses, indexed by status.
    status_names = STATUS_NAMES

    def __str__(self) -> str:
        return f"[{status_name(self.status_names, self.status)}] {self.category}: {self.message}"


class FMIError(FMUError):
    """An ``fmi2*`` call returned ``fmi2Discard``, ``fmi2Error``, ``fmi2Fatal`` or ``fmi2Pending``.

    Attributes
    ----------
    function : str
        The C function, e.g. ``"fmi2DoStep"``.
    instance : str
        The instance name.
    status : int
        The returned ``fmi2Status``.
    message : str
        The last message the FMU logged with a status other than OK ("" if none).
    """

    #: The names of the statuses, indexed by status (FMI 3.0's in :class:`~.fmi3.FMI3Error`).
    status_names: ClassVar[tuple[str, ...]] = STATUS_NAMES

    def __init__(self, function: str, instance: str, status: int, message: str) -> None:
        self.function, self.instance = function, instance
        self.status, self.message = status, message
        text = f"{function} returned {status_name(self.status_names, status)} " \
               f"in instance '{instance}'"
        super().__init__(f"{text}: {message}" if message else f"{text} (the FMU logged no message)")


# ------------------------------------------------------------------ the binary --

class FMU2Binary(FMUBinaryBase):
    """The unzipped FMU and its loaded shared library, with every ``fmi2*`` function bound once.

    Parameters
    ----------
    fmu : str or Path
        An FMI 2.0 ``.fmu`` file (a binary for this platform inside).
    unzip_dir : str or Path, optional
        Where to unzip it; a temporary folder (removed by :meth:`close`) by default.

    Attributes
    ----------
    path : Path
        The FMU file.
    model_description : fmpy.model_description.ModelDescription
        As read by fmpy.
    variables : dict
        Variable name -> fmpy ``ScalarVariable``.
    """

    fmi_version_prefix = "2."
    fmi_version_label = "FMI 2.0"
    value_type = "Real"
    common_functions = _COMMON
    co_simulation_functions = _CO_SIMULATION
    model_exchange_functions = _MODEL_EXCHANGE
    optional_functions = _OPTIONAL
    per_step_functions = _PER_STEP

    def interface(self, kind: str):
        """fmpy's ``CoSimulation`` (``kind="CS"``) or ``ModelExchange`` (``"ME"``) description.

        Also checks that the FMU has the binary of that interface for this platform.
        """
        interface = super().interface(kind)
        self.archive.require_binary("CoSimulation" if kind == "CS" else "ModelExchange")
        return interface

    def instantiate(self, kind: str = "CS", name: str | None = None,
                    logging_on: bool = False) -> FMU2Instance:
        """A new instance (``fmi2Instantiate``): Co-Simulation ``"CS"``, Model Exchange ``"ME"``.

        Parameters as for :meth:`~fmi_pd.fmi.binding.FMUBinaryBase.instantiate`.
        """
        return super().instantiate(kind, name, logging_on)


# ---------------------------------------------------------------- the instance --

class FMU2Instance(FMUInstanceBase):
    """One ``fmi2Component``: the FMI 2.0 calls, each checked, for CS or ME.

    Build with :meth:`FMU2Binary.instantiate`. Methods are named after the C functions
    (``fmi2DoStep`` -> :meth:`do_step`). The messages the FMU logs are kept in
    :attr:`log` (the last 1000).
    """

    error_type = FMIError
    c_names = {
        "free": "fmi2FreeInstance", "exit_initialization": "fmi2ExitInitializationMode",
        "terminate": "fmi2Terminate", "reset": "fmi2Reset", "set_time": "fmi2SetTime",
        "set_states": "fmi2SetContinuousStates", "get_states": "fmi2GetContinuousStates",
        "get_derivatives": "fmi2GetDerivatives", "enter_event_mode": "fmi2EnterEventMode",
        "enter_continuous_time_mode": "fmi2EnterContinuousTimeMode",
        "get_fmu_state": "fmi2GetFMUstate", "set_fmu_state": "fmi2SetFMUstate",
        "free_fmu_state": "fmi2FreeFMUstate",
    }
    # fmi2Integer and fmi2Boolean are C ints; enumerations are read as Integers
    typed_getters = {"Integer": ("fmi2GetInteger", c_int), "Enumeration": ("fmi2GetInteger", c_int),
                     "Boolean": ("fmi2GetBoolean", c_int)}

    def __init__(self, binary: FMU2Binary, kind: str, name: str, logging_on: bool) -> None:
        super().__init__(binary, kind, name)

        def logger(env, instance_name, status, category, message):
            self._keep(LogRecord(int(status), (category or b"").decode(errors="replace"),
                                 (message or b"").decode(errors="replace").replace("%%", "%")))

        self._logger = _Logger(logger)  # keep the callback alive as long as the instance
        self._callbacks = _CallbackFunctions(self._logger, _CALLOC, _FREE, _StepFinished(), None)
        resources = (binary.unzip_dir / "resources").resolve().as_uri()
        c = self._f["fmi2Instantiate"](
            name.encode(), _CS if kind == "CS" else _ME, binary.model_description.guid.encode(),
            resources.encode(), ctypes.byref(self._callbacks), 0, _TRUE if logging_on else 0)
        if not c:
            raise FMIError("fmi2Instantiate", name, 3, self._problem())
        self._c = c_void_p(c)
        # Prepared for the per-step calls of this version (the base prepares the others).
        self._doStep = self._step_f.get("fmi2DoStep")
        self._completed = self._step_f.get("fmi2CompletedIntegratorStep")
        self._directional = self._step_f.get("fmi2GetDirectionalDerivative")
        self._true = c_int(_TRUE)
        self._flags = (c_int * 2)()
        self._flag_ptrs = (ctypes.cast(self._flags, c_void_p),
                           c_void_p(ctypes.addressof(self._flags) + ctypes.sizeof(c_int)))

    # -- life cycle -------------------------------------------------------------------
    def setup_experiment(self, start_time: float, stop_time: float | None = None,
                         tolerance: float | None = None) -> None:
        """``fmi2SetupExperiment``."""
        self._call("fmi2SetupExperiment", int(tolerance is not None), tolerance or 0.0,
                   float(start_time), int(stop_time is not None), stop_time or 0.0)

    def enter_initialization_mode(self) -> None:
        """``fmi2EnterInitializationMode``."""
        self._call("fmi2EnterInitializationMode")

    # -- values -----------------------------------------------------------------------
    def real_values(self, names: Sequence[str], buffer: ctypes.Array | None = None,
                    offset: int = 0) -> RealValues:
        """Prepared value references and values of Real variables `names` (:class:`RealValues`)."""
        return RealValues(self, names, buffer, offset)

    def typed_get(self, function: str, vr: ctypes.Array, n_vr: int, values: ctypes.Array,
                  n_values: int) -> None:
        """``fmi2GetInteger`` or ``fmi2GetBoolean`` of `n_vr` scalars into `values`."""
        self._call(function, vr, n_vr, values)

    # -- Co-Simulation ------------------------------------------------------------------
    def do_step(self, t: float, h: float) -> None:
        """``fmi2DoStep(t, h, noSetFMUStatePriorToCurrentPoint=true)``.

        Raises
        ------
        TerminateRequested
            ``fmi2Discard`` and ``fmi2GetBooleanStatus(fmi2Terminated)`` true: the FMU ends
            the simulation (at ``fmi2LastSuccessfulTime``, where it says).
        """
        self._time.value, self._step.value = t, h
        status = self._doStep(self._c, self._time, self._step, self._true)
        if status:
            if status == _DISCARD and self._status("fmi2GetBooleanStatus", _TERMINATED,
                                                   c_int()):
                end = self._status("fmi2GetRealStatus", _LAST_SUCCESSFUL_TIME, c_double())
                raise TerminateRequested(self.name, f"in fmi2DoStep from t = {t:.17g}",
                                         None if end is None else float(end))
            self.check(status, "fmi2DoStep")

    def terminated(self) -> tuple[bool, float | None]:
        """After a ``fmi2Discard``: whether the FMU ended the simulation
        (``fmi2Terminated``) and where (``fmi2LastSuccessfulTime``, None if it does not say)."""
        if not self._status("fmi2GetBooleanStatus", _TERMINATED, c_int()):
            return False, None
        end = self._status("fmi2GetRealStatus", _LAST_SUCCESSFUL_TIME, c_double())
        return True, None if end is None else float(end)

    def _status(self, function: str, kind: int, value: c_int | c_double) -> float | None:
        """A status the FMU reports (``fmi2Get*Status``), or None when it does not."""
        f = self._f.get(function)
        if f is None or f(self._c, kind, ctypes.byref(value)) not in (0, 1):
            return None
        return value.value

    # -- Model Exchange -----------------------------------------------------------------
    def completed_integrator_step(self) -> tuple[bool, bool]:
        """``fmi2CompletedIntegratorStep``: ``(enterEventMode, terminateSimulation)``."""
        status = self._completed(self._c, self._true, *self._flag_ptrs)
        if status:
            self.check(status, "fmi2CompletedIntegratorStep")
        return bool(self._flags[0]), bool(self._flags[1])

    def new_discrete_states(self) -> EventInfo:
        """``fmi2NewDiscreteStates``."""
        info = EventInfo()
        self._call("fmi2NewDiscreteStates", ctypes.byref(info))
        return info

    # -- optional capabilities ------------------------------------------------------------
    def directional_derivative(self, unknowns: RealValues, knowns: RealValues,
                               seed: ctypes.Array, result: ctypes.Array) -> None:
        """``fmi2GetDirectionalDerivative``: ``result = (d unknowns / d knowns) seed``.

        `unknowns` and `knowns` give the value references; `seed` (``len(knowns)`` doubles)
        and `result` (``len(unknowns)`` doubles) are prepared ctypes arrays.
        """
        if self._directional is None:
            self._optional("fmi2GetDirectionalDerivative")  # raises: not exported
        status = self._directional(self._c, unknowns.vr, unknowns._n, knowns.vr, knowns._n,
                                   as_pointer(seed), as_pointer(result))
        if status:
            self.check(status, "fmi2GetDirectionalDerivative")

    def __repr__(self) -> str:
        return f"FMU2Instance({self.binary.path.name!r}, kind={self.kind!r}, name={self.name!r})"


FMU2Binary.instance_type = FMU2Instance


class RealValues(ValuesBuffer):
    """The value references and values of some Real variables of one instance, prepared once.

    :meth:`get` is ``fmi2GetReal`` into :attr:`values`, :meth:`set` is ``fmi2SetReal`` from it;
    both pass pointers made at construction, so they allocate nothing.

    Parameters
    ----------
    instance : FMU2Instance
    names : sequence of str
        Real variables, in the order of the values.
    buffer : ctypes array of c_double, optional
        Memory for the values, so that ``fmi2GetReal`` writes straight into it (see
        :class:`~fmi_pd.fmi.binding.ValuesBuffer`, which also lists the attributes).
    offset : int
        First index in `buffer`.
    """

    def __init__(self, instance: FMU2Instance, names: Sequence[str],
                 buffer: ctypes.Array | None = None, offset: int = 0) -> None:
        super().__init__(instance, names, buffer, offset,
                         instance._step_f["fmi2GetReal"], instance._step_f["fmi2SetReal"])

    def get(self) -> None:
        """``fmi2GetReal`` into :attr:`values`."""
        status = self._get(self.instance._c, self._vr_p, self._n, self._values_p)
        if status:
            self.instance.check(status, "fmi2GetReal")

    def set(self) -> None:
        """``fmi2SetReal`` from :attr:`values`."""
        status = self._set(self.instance._c, self._vr_p, self._n, self._values_p)
        if status:
            self.instance.check(status, "fmi2SetReal")
