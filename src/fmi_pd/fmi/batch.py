"""N instances of one FMU driven together: one C call per phase of a step for all of them.

A parameter sweep runs N points of a scenario in lockstep; each point has its own FMU
instance. Calling each instance from Python costs a few microseconds a call, as much as a
robot's whole step, so :class:`InstanceBatch` hands the whole batch to a small C loop
(``batch.c``, compiled on demand with the compiler of the plants) that makes the calls of a
phase (set inputs, ``doStep``, get outputs; or time, states, inputs, derivatives, outputs for
Model Exchange) for every instance, reading and writing numpy matrices with one row per
instance.

Every instance has its own status: one whose call fails, or that ends the simulation, is
marked (:attr:`InstanceBatch.status`, with the call and the FMU's last message in
:meth:`InstanceBatch.failure`) and skipped from then on; the others go on.
"""

from __future__ import annotations

import ctypes
from ctypes import Structure, c_double, c_int, c_size_t, c_uint, c_void_p
from functools import lru_cache
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from fmi_pd.compiler import compiled_library
from fmi_pd.errors import FmiPdError
from fmi_pd.fmi.binding import FMUBinaryBase, FMUInstanceBase
from fmi_pd.fmi.session import initialize, open_fmu

__all__ = ["InstanceBatch", "SET_TIME", "SET_STATES", "SET_INPUTS", "DO_STEP",
           "GET_DERIVATIVES", "GET_OUTPUTS", "COMPLETED_STEP", "RUNNING", "ENDED"]

# The flags of a call (batch.c).
SET_TIME, SET_STATES, SET_INPUTS, DO_STEP = 1, 2, 4, 8
GET_DERIVATIVES, GET_OUTPUTS, COMPLETED_STEP = 16, 32, 64
#: Status of an instance: running, or ended by the FMU (else the FMI status of the failure).
RUNNING, ENDED = 0, -1

_DISCARD = 2
#: The role of the C function each phase calls (:data:`_NAMES` names it per version).
_CALLS = {SET_TIME: "set_time", SET_STATES: "set_states", SET_INPUTS: "set_real",
          DO_STEP: "do_step", GET_DERIVATIVES: "get_derivatives", GET_OUTPUTS: "get_real",
          COMPLETED_STEP: "completed"}


class _Functions(Structure):
    _fields_ = [("version", c_int), ("set_real", c_void_p), ("get_real", c_void_p),
                ("do_step", c_void_p), ("set_time", c_void_p), ("set_states", c_void_p),
                ("get_derivatives", c_void_p), ("completed", c_void_p)]


class _Values(Structure):
    _fields_ = [("data", c_void_p), ("instance_stride", c_size_t), ("element_stride", c_size_t)]


class _Batch(Structure):
    _fields_ = [("n", c_size_t), ("instances", c_void_p), ("status", c_void_p),
                ("failed_call", c_void_p), ("events", c_void_p),
                ("vr_in", c_void_p), ("n_in", c_size_t), ("u", _Values), ("u_last", c_void_p),
                ("vr_out", c_void_p), ("n_out", c_size_t), ("y", _Values),
                ("nx", c_size_t), ("x", _Values), ("dx", _Values), ("scratch", c_void_p)]


@lru_cache(maxsize=1)
def _loop() -> Any:
    """``fmi_pd_batch`` of the compiled batch loop, bound without argument conversion."""
    library = ctypes.CDLL(str(compiled_library("fmi_pd_batch", [Path(__file__).with_name(
        "batch.c")])))
    function = library.fmi_pd_batch
    function.restype = c_int
    return library, function


#: The C functions of each version, by role.
_NAMES = {
    "2": {"set_real": "fmi2SetReal", "get_real": "fmi2GetReal", "do_step": "fmi2DoStep",
          "set_time": "fmi2SetTime", "set_states": "fmi2SetContinuousStates",
          "get_derivatives": "fmi2GetDerivatives", "completed": "fmi2CompletedIntegratorStep"},
    "3": {"set_real": "fmi3SetFloat64", "get_real": "fmi3GetFloat64", "do_step": "fmi3DoStep",
          "set_time": "fmi3SetTime", "set_states": "fmi3SetContinuousStates",
          "get_derivatives": "fmi3GetContinuousStateDerivatives",
          "completed": "fmi3CompletedIntegratorStep"},
}


def _values(matrix: np.ndarray, first: int = 0) -> _Values:
    """The instances' vectors in rows ``first ..`` of `matrix` (one row per signal, one column
    per instance: the master's layout), as the C loop addresses them."""
    if matrix.dtype != np.float64 or matrix.ndim != 2 or matrix.strides[1] != 8:
        raise ValueError("a batch matrix must be 2-D float64 with contiguous rows")
    return _Values(matrix.ctypes.data + matrix.strides[0] * first, 1, matrix.strides[0] // 8)


class InstanceBatch:
    """N instances of one FMU's `interface`, initialized, driven through :meth:`call`.

    Parameters
    ----------
    binary : FMUBinaryBase
        The FMU's loaded binary (:func:`~fmi_pd.fmi.session.load_binary`).
    interface : {"CS", "ME"}
    names : sequence of str
        The instances' names (one per point).
    start_time : float
    starts : sequence of mapping
        Each instance's start values (parameters of its point, ...), set before its
        initialization; an instance whose initialization fails is marked failed, not raised.
    logging_on : bool

    Attributes
    ----------
    instances : list of FMUInstanceBase
    status : numpy.ndarray of int32
        Per instance: :data:`RUNNING`, :data:`ENDED`, or the FMI status that stopped it.
    events : numpy.ndarray of int32
        Per instance, after an ME call: 1 when it asked for event mode.
    infos : list
        Per instance, the ME event info of its initialization (None for CS).
    """

    def __init__(self, binary: FMUBinaryBase, interface: str, names: Sequence[str],
                 start_time: float, starts: Sequence[Mapping[str, float]],
                 logging_on: bool = False) -> None:
        self.binary, self.interface, self.n = binary, interface, len(names)
        self.instances: list[FMUInstanceBase] = []
        self.status = np.zeros(self.n, dtype=np.int32)
        self.failed_call = np.zeros(self.n, dtype=np.int32)
        self.events = np.zeros(self.n, dtype=np.int32)
        self.messages: list[str] = [""] * self.n
        self.ended_at = np.full(self.n, np.nan)  # where an instance that ended says it got to
        self.infos: list[Any] = [None] * self.n
        self.stopped_by_master = False  # stop() was called since the caller last looked
        try:
            for i, name in enumerate(names):
                instance = open_fmu(binary, interface, name, logging_on=logging_on)
                self.instances.append(instance)
                try:
                    self.infos[i] = initialize(instance, start_time, starts[i])
                except FmiPdError as exc:
                    self.status[i], self.messages[i] = 3, f"initialization: {exc}"
        except BaseException:
            self.free()
            raise
        version = binary.model_description.fmiVersion.split(".")[0]
        step = binary.step_functions(interface)
        self._names = _NAMES[version]
        self._functions = _Functions(int(version), *(
            ctypes.cast(step[c_name], c_void_p).value if c_name in step else None
            for c_name in _NAMES[version].values()))
        self._handles = (c_void_p * max(self.n, 1))(*(i._c.value for i in self.instances))
        self._batch = _Batch(n=self.n, instances=ctypes.addressof(self._handles),
                             status=self.status.ctypes.data,
                             failed_call=self.failed_call.ctypes.data,
                             events=self.events.ctypes.data)
        self._keep: list[Any] = []  # the arrays the struct points into
        self._scratch = np.zeros(1)
        self._batch.scratch = self._scratch.ctypes.data
        self._function = _loop()[1]
        self._time, self._step = c_double(), c_double()
        self._args = (ctypes.byref(self._functions), ctypes.byref(self._batch))

    # -- wiring ---------------------------------------------------------------------
    # Matrices have one row per signal and one column per instance (the master's layout).
    def bind_inputs(self, names: Sequence[str], u: np.ndarray, first: int = 0) -> None:
        """The inputs `names`, whose values the master writes into rows ``first ..`` of `u`."""
        if not names:
            self._batch.n_in = 0
            return
        vr = (c_uint * max(len(names), 1))(*self.binary.value_references(names))
        last = np.full((self.n, len(names)), np.nan)  # so that the first call sets them all
        b = self._batch
        b.vr_in, b.n_in, b.u_last = ctypes.addressof(vr), len(names), last.ctypes.data
        b.u = _values(u, first)
        self._keep += [vr, last, u]
        self._grow_scratch(len(names))

    def bind_outputs(self, names: Sequence[str], y: np.ndarray, first: int = 0) -> None:
        """The outputs `names`, which the calls write into rows ``first ..`` of `y`."""
        if not names:
            self._batch.n_out = 0
            return
        vr = (c_uint * max(len(names), 1))(*self.binary.value_references(names))
        b = self._batch
        b.vr_out, b.n_out, b.y = ctypes.addressof(vr), len(names), _values(y, first)
        self._keep += [vr, y]
        self._grow_scratch(len(names))

    def bind_states(self, nx: int, x: np.ndarray, first: int) -> None:
        """ME: the instances' continuous states are rows ``first .. first + nx`` of `x`."""
        b = self._batch
        b.nx, b.x = nx, _values(x, first)
        self._keep.append(x)
        self._grow_scratch(nx)

    def bind_derivatives(self, targets: Sequence[np.ndarray], first: int) -> None:
        """ME: the calls with ``GET_DERIVATIVES`` write into rows ``first ..`` of one of the
        matrices `targets` (the first until :meth:`use_derivatives` chooses another)."""
        self._dx = [_values(dx, first) for dx in targets]
        self._batch.dx = self._dx[0]
        self._keep += list(targets)

    def use_derivatives(self, i: int) -> None:
        """ME: the next calls with ``GET_DERIVATIVES`` write into bound target `i`."""
        self._batch.dx = self._dx[i]

    def _grow_scratch(self, size: int) -> None:
        if size > len(self._scratch):
            self._scratch = np.zeros(size)
            self._batch.scratch = self._scratch.ctypes.data

    # -- calls ----------------------------------------------------------------------
    def call(self, flags: int, t: float = 0.0, h: float = 0.0) -> int:
        """One phase (the `flags`, in the order of batch.c) for every running instance;
        returns how many stopped in it (see :meth:`failure`)."""
        self._time.value, self._step.value = t, h
        stopped = self._function(*self._args, flags, self._time, self._step)  # flags: a C int
        if stopped:
            self._explain(t, h)
        return stopped

    def _explain(self, t: float, h: float) -> None:
        for i in np.flatnonzero((self.status != RUNNING) & (self.failed_call != 0)):
            if self.messages[i]:
                continue
            role = _CALLS.get(int(self.failed_call[i]))
            call = self._names[role] if role else "a call"
            if self.status[i] == _DISCARD and self.failed_call[i] == DO_STEP:
                ended, time = self.instances[i].terminated()  # FMI 2.0: Discard + Terminated
                if ended:
                    self.status[i] = ENDED
                    self.ended_at[i] = t if time is None else time
            elif self.status[i] == ENDED and self.failed_call[i] == DO_STEP:
                self.ended_at[i] = t + h  # FMI 3.0: terminateSimulation after its step
            if self.status[i] == ENDED:
                self.messages[i] = f"the FMU ended the simulation ({call})"
            else:
                instance = self.instances[i]  # worded as a call outside the loop fails
                self.messages[i] = str(instance.error_type(call, instance.name,
                                                           int(self.status[i]),
                                                           instance._problem()))

    def stop(self, i: int, message: str, status: int = 3) -> None:
        """Mark instance `i` stopped by the caller (an event it could not handle, an end it
        asked for outside the loop, its point stopped elsewhere); the loop skips it."""
        if self.status[i] == RUNNING:
            self.status[i], self.messages[i] = status, message
            self.stopped_by_master = True

    def failure(self, i: int) -> str:
        """Why instance `i` stopped ('' while it runs)."""
        return self.messages[i]

    def free(self) -> None:
        """Free every instance."""
        for instance in self.instances:
            instance.free()
