"""What the ctypes layers :mod:`.fmi2` and :mod:`.fmi3` share.

The two FMI versions differ in the names and signatures of their C functions, not in how this
package drives them, so the version-independent parts live here:

* :func:`status_name`, :func:`as_pointer` and :func:`dlclose`;
* :class:`FMUBinaryBase`: unzip the FMU, load its shared library once and bind every function
  of a version's table (the per-step ones also without argument conversion, see
  :meth:`FMUBinaryBase.step_functions`), make instances, look value references up, clean up;
* :class:`FMUInstanceBase`: the log the logger callback fills, status checks, and the calls
  whose C signatures are the same in both versions (life cycle, Model Exchange states, FMU
  states), by the names the subclass gives (``c_names``);
* :class:`ValuesBuffer`: value references and values prepared once for the per-step get/set
  (scalars straight into the caller's memory; elements of FMI 3.0 arrays through the arrays'
  values), and :class:`NumericValues`: values of any numeric type read as doubles;
* :class:`TerminateRequested`: an FMU that ends the simulation itself.

Each subclass in :mod:`.fmi2` and :mod:`.fmi3` names its functions, its status values and its
error type as class attributes, and defines the calls whose signatures differ (``do_step``,
``get``, ``set``, ...). Every per-step call is a direct ctypes call, without argument
conversion, on arguments made in advance.

Why the package's own bindings and not fmpy's ``FMU2Slave`` / ``FMU2Model`` (which offer the
same calls): every instance fmi-pd makes runs on a hot path, the master's steps, the design's
probes or the replay of the Co-Simulation estimate, and there fmpy's classes cost several times
more. ``benchmarks/bench_bindings.py`` (medians of 5 interleaved repeats, 2-core machine):

* a master step (set the input, ``doStep``, get the outputs; the AGV FMU): own 3.9 us,
  fmpy 10.4 us, 2.8 times longer;
* a design probe (time, inputs, states, derivatives and 3 directional derivatives; the
  Planar3Robot FMU): own 11.2 us, fmpy 60.1 us, 4.9 times longer.

fmpy remains what reads and validates ``modelDescription.xml`` (:mod:`.description`) and
names the platforms' binary folders.
"""

from __future__ import annotations

import ctypes
from collections import deque
from ctypes import c_double, c_size_t, c_uint, c_void_p
from pathlib import Path
from typing import Any, Callable, ClassVar, Sequence, TypeVar

import numpy as np
from fmpy.model_description import ModelDescription

from fmi_pd.errors import FMUError, InputError
from fmi_pd.fmi.archive import extract_fmu, extracted, library_path
from fmi_pd.fmi.description import (
    Element,
    find_element,
    n_states,
    no_scalar,
    read_archive,
    read_description,
    state_names,
)

__all__ = [
    "FMUBinaryBase",
    "FMUInstanceBase",
    "NumericValues",
    "TerminateRequested",
    "ValuesBuffer",
    "as_pointer",
    "dlclose",
    "status_name",
]

_OK = 0  # fmi2OK, fmi3OK
_WARNING = 1  # fmi2Warning, fmi3Warning
_DISCARD = 2  # fmi2Discard, fmi3Discard


class TerminateRequested(FMUError):
    """The FMU asked to end the simulation (FMI 2.0 ``fmi2Discard`` with ``fmi2Terminated``,
    or ``terminateSimulation`` of an event iteration, ``CompletedIntegratorStep`` or FMI 3.0
    ``fmi3DoStep``): not a failure, the end of the run.

    Attributes
    ----------
    instance : str
        The instance that asked.
    time : float or None
        Where the FMU ended (its last successful time), when it says.
    """

    def __init__(self, instance: str, when: str, time: float | None = None) -> None:
        self.instance, self.time = instance, time
        super().__init__(f"FMU '{instance}' asked to terminate the simulation {when}")

#: ``{name: (restype, argtypes)}`` of the C functions a layer binds.
FunctionTable = dict[str, tuple[Any, list]]

_Binary = TypeVar("_Binary", bound="FMUBinaryBase")


def status_name(names: Sequence[str], status: int) -> str:
    """The name of `status` in `names` (indexed by status), or the number if out of range.

    Parameters
    ----------
    names : sequence of str
        The status names of one FMI version, e.g. ``("fmi2OK", "fmi2Warning", ...)``.
    status : int
        A returned status.

    Returns
    -------
    str
    """
    return names[status] if 0 <= status < len(names) else str(status)


def as_pointer(x: Any) -> Any:
    """`x` as an argument for a pointer parameter of a function bound without ``argtypes``.

    ctypes arrays, ``c_void_p`` objects and ``byref`` results pass as they are; an address
    given as a Python int becomes a ``c_void_p`` (passed as is, ctypes would pass a C ``int``
    and cut a 64-bit address).
    """
    return c_void_p(x) if type(x) is int else x


def dlclose(library: ctypes.CDLL) -> None:
    """Unload a shared library loaded with :class:`ctypes.CDLL` (where the platform can).

    Parameters
    ----------
    library : ctypes.CDLL
        Not to be used afterwards.
    """
    import _ctypes  # the only way to unload a library loaded by ctypes

    try:
        _ctypes.dlclose(library._handle)
    except (AttributeError, OSError):  # not on this platform: leave it loaded
        pass


# ------------------------------------------------------------------ the binary --

class FMUBinaryBase:
    """The unzipped FMU and its loaded shared library, with every function of the table bound.

    Subclasses set the class attributes.

    Parameters
    ----------
    fmu : str or Path
        A ``.fmu`` file of the subclass's FMI version (a binary for this platform inside).
    unzip_dir : str or Path, optional
        Where to unzip it whole (a folder the caller owns); by default the FMU's shared
        extraction (:func:`~fmi_pd.fmi.archive.extracted`: once per content and process tree).
    """

    #: Prefix of the ``fmiVersion`` this loader takes, e.g. ``"2."``.
    fmi_version_prefix: ClassVar[str]
    #: How error messages name that version, e.g. ``"FMI 2.0"``.
    fmi_version_label: ClassVar[str]
    #: The one variable type :meth:`value_references` accepts, e.g. ``"Real"``.
    value_type: ClassVar[str]
    #: The instance class :meth:`instantiate` makes.
    instance_type: ClassVar[type[FMUInstanceBase]]
    #: The functions of both interfaces, of Co-Simulation only, of Model Exchange only.
    common_functions: ClassVar[FunctionTable]
    co_simulation_functions: ClassVar[FunctionTable]
    model_exchange_functions: ClassVar[FunctionTable]
    #: Functions a binary need not export (their methods raise if called).
    optional_functions: ClassVar[frozenset[str]]
    #: The functions called at every step (all return a status), see :meth:`step_functions`.
    per_step_functions: ClassVar[frozenset[str]]

    def __init__(self, fmu: str | Path, unzip_dir: str | Path | None = None) -> None:
        self.path = Path(fmu)
        self.archive = read_archive(self.path)  # refuses non-FMUs, zip slip, other versions
        if not self.archive.fmi_version.startswith(self.fmi_version_prefix):
            raise InputError(f"{self.path}: FMI {self.archive.fmi_version}; "
                             f"this loader is {self.fmi_version_label}")
        self.model_description: ModelDescription = read_description(self.path)
        self.variables = {v.name: v for v in self.model_description.modelVariables}
        self._instances: list[FMUInstanceBase] = []
        self._libraries: dict[str, tuple[ctypes.CDLL, dict, dict]] = {}
        if unzip_dir is None:
            self.unzip_dir = extracted(self.path)
        else:
            self.unzip_dir = extract_fmu(self.path, unzip_dir)

    # -- loading --------------------------------------------------------------------
    def interface(self, kind: str):
        """fmpy's ``CoSimulation`` (``kind="CS"``) or ``ModelExchange`` (``"ME"``) description.

        Parameters
        ----------
        kind : {"CS", "ME"}

        Raises
        ------
        InputError
            If `kind` is neither, or the FMU has no such interface.
        """
        if kind not in ("CS", "ME"):
            raise InputError(f"kind: must be 'CS' or 'ME', got {kind!r}")
        md = self.model_description
        interface = md.coSimulation if kind == "CS" else md.modelExchange
        if interface is None:
            raise InputError(f"{self.path}: the FMU has no "
                             f"{'Co-Simulation' if kind == 'CS' else 'Model Exchange'} interface")
        return interface

    def _library_path(self, kind: str) -> Path:
        """The unzipped shared library of interface `kind`, checked to lie inside the folder."""
        return library_path(self.archive, "CoSimulation" if kind == "CS" else "ModelExchange",
                            self.unzip_dir)

    def functions(self, kind: str) -> dict:
        """The bound functions of the library of interface `kind` (loaded once).

        A library shared by both interfaces is loaded once; every function of the table it
        exports is bound (``restype``/``argtypes`` set).

        Parameters
        ----------
        kind : {"CS", "ME"}

        Returns
        -------
        dict
            C function name -> bound ctypes function.

        Raises
        ------
        InputError
            If the library lacks a function `kind` requires.
        """
        identifier = self.interface(kind).modelIdentifier
        if identifier not in self._libraries:
            library = ctypes.CDLL(str(self._library_path(kind)))
            table, untyped = {}, {}
            for name, (restype, argtypes) in {**self.common_functions,
                                              **self.model_exchange_functions,
                                              **self.co_simulation_functions}.items():
                function = getattr(library, name, None)
                if function is not None:
                    function.restype, function.argtypes = restype, argtypes
                    table[name] = function
                    if name in self.per_step_functions:
                        untyped[name] = library[name]  # a second function object
                        untyped[name].restype = ctypes.c_int
            self._libraries[identifier] = (library, table, untyped)
        table = self._libraries[identifier][1]
        required = {**self.common_functions,
                    **(self.co_simulation_functions if kind == "CS"
                       else self.model_exchange_functions)}
        missing = sorted(set(required) - self.optional_functions - set(table))
        if missing:
            raise InputError(f"{self.path.name}: the {kind} binary {identifier} does not export "
                             f"{', '.join(missing)}")
        return table

    def step_functions(self, kind: str) -> dict:
        """The per-step functions of interface `kind`, bound *without* ``argtypes``.

        With ``argtypes`` set, ctypes converts every argument at every call, which costs about
        half a microsecond a call, as much as a small model's whole step. These second bindings
        convert nothing: the callers (the per-step methods of the instances and value buffers)
        pass only ctypes objects of exactly the C types (``c_double``, ``c_size_t``, ``c_int``
        or ``c_bool`` objects, arrays, pointers) made in advance.

        Parameters
        ----------
        kind : {"CS", "ME"}

        Returns
        -------
        dict
            C function name -> ctypes function returning ``int`` (the status).
        """
        identifier = self.interface(kind).modelIdentifier
        self.functions(kind)
        return self._libraries[identifier][2]

    def instantiate(self, kind: str = "CS", name: str | None = None,
                    logging_on: bool = False) -> Any:
        """A new instance of :attr:`instance_type`: Co-Simulation ``"CS"``, Model Exchange ``"ME"``.

        Parameters
        ----------
        kind : {"CS", "ME"}
        name : str, optional
            Instance name (used in error messages); the model identifier by default.
        logging_on : bool
            Also log every call (the FMU's ``logCalls`` category); errors are always logged.

        Returns
        -------
        FMUInstanceBase
            Freed by :meth:`close` at the latest.
        """
        instance = self.instance_type(self, kind, name or self.interface(kind).modelIdentifier,
                                      logging_on)
        self._instances.append(instance)
        return instance

    def elements(self, names: Sequence[str]) -> list[Element]:
        """The scalars `names` (variables, or elements ``x[i]`` of FMI 3.0 arrays).

        Raises
        ------
        InputError
            For a name that is neither.
        """
        found = []
        for name in names:
            element = find_element(self.model_description, name)
            if element is None:
                raise InputError(f"{self.path.name}: {no_scalar(self.model_description, name)}")
            found.append(element)
        return found

    def value_references(self, names: Sequence[str]) -> list[int]:
        """The value references of the scalar :attr:`value_type` variables `names`.

        Raises
        ------
        InputError
            For an unknown variable, one of another type, or an element of an array.
        """
        refs = []
        for element in self.elements(names):
            if element.type != self.value_type:
                raise InputError(f"{self.path.name}: variable {element.name!r} is "
                                 f"{element.type}, only {self.value_type} variables are supported")
            if element.size != 1:
                raise InputError(f"{self.path.name}: {element.name!r} is an element of an "
                                 f"array variable, not a scalar variable")
            refs.append(element.value_reference)
        return refs

    # -- cleanup ----------------------------------------------------------------------
    def close(self) -> None:
        """Free every instance and unload the libraries (the extraction stays: it is shared,
        and removed by the process that made it)."""
        for instance in self._instances:
            instance.free()
        self._instances.clear()
        for library, _, _ in self._libraries.values():
            dlclose(library)
        self._libraries.clear()

    def __enter__(self: _Binary) -> _Binary:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"{type(self).__name__}({str(self.path)!r})"


# ---------------------------------------------------------------- the instance --

class FMUInstanceBase:
    """What an instance of either version shares: its log, status checks, and the calls whose
    C signatures are the same in FMI 2.0 and 3.0 (only their names differ, :attr:`c_names`).

    Subclasses set :attr:`error_type` and :attr:`c_names`, make the C instance (``self._c``)
    and define the calls whose signatures differ (instantiation, initialization, ``do_step``,
    event handling, directional derivatives, value access).

    Parameters
    ----------
    binary : FMUBinaryBase
    kind : {"CS", "ME"}
    name : str
        Instance name (used in error messages).

    Attributes
    ----------
    log : collections.deque of LogRecord
        The last 1000 messages the FMU logged.
    n_states, n_event_indicators : int
    state_names : list of str
        The continuous states, in the order of the state vector.
    """

    #: Raised by :meth:`check`, with ``(function, instance, status, message)``.
    error_type: ClassVar[type[Exception]]
    #: The C names of the calls defined here, by role: ``free``, ``exit_initialization``,
    #: ``terminate``, ``reset``, ``set_time``, ``set_states``, ``get_states``,
    #: ``get_derivatives``, ``enter_event_mode``, ``enter_continuous_time_mode``,
    #: ``get_fmu_state``, ``set_fmu_state``, ``free_fmu_state``.
    c_names: ClassVar[dict[str, str]]
    #: For each numeric type other than the Real one: the C function that reads it and the
    #: C type of its values (:class:`NumericValues`).
    typed_getters: ClassVar[dict[str, tuple[str, Any]]]

    def __init__(self, binary: FMUBinaryBase, kind: str, name: str) -> None:
        self.binary, self.kind, self.name = binary, kind, name
        self.log: deque[Any] = deque(maxlen=1000)
        self._last_problem: Any = None
        self._c: c_void_p | None = None
        self._f = binary.functions(kind)
        self._step_f = binary.step_functions(kind)  # no argument conversion: see there
        md = binary.model_description
        self.n_states = n_states(md)  # counted by the dimensions of array states
        self.n_event_indicators = int(md.numberOfEventIndicators or 0)
        self.state_names = state_names(md)
        # Prepared for the per-step calls: functions without argument conversion, and their
        # arguments as ctypes objects of exactly the C types (the time and step are set in
        # place; t_n itself is computed by the caller).
        names = self.c_names
        self._setTime = self._step_f.get(names["set_time"])
        self._setStates = self._step_f.get(names["set_states"])
        self._getDerivatives = self._step_f.get(names["get_derivatives"])
        self._time, self._step = c_double(), c_double()
        self._n_states = c_size_t(self.n_states)

    # -- status -----------------------------------------------------------------------
    def _keep(self, record: Any) -> None:
        """Log `record` (a ``LogRecord`` from the logger callback); remember it if not OK."""
        self.log.append(record)
        if record.status != _OK:
            self._last_problem = record

    def _problem(self) -> str:
        record = self._last_problem or (self.log[-1] if self.log else None)
        return record.message if record is not None else ""

    def check(self, status: int, function: str) -> None:
        """Raise :attr:`error_type` unless `status` is OK or Warning.

        Parameters
        ----------
        status : int
            What `function` returned.
        function : str
            The C function, for the message.
        """
        if status != _OK and status != _WARNING:
            raise self.error_type(function, self.name, status, self._problem())

    def _call(self, function: str, *args: Any) -> None:
        self.check(self._f[function](self._c, *args), function)

    def _optional(self, function: str) -> Callable:
        if function not in self._f:
            raise InputError(f"{self.binary.path.name}: does not export {function}")
        return self._f[function]

    def terminated(self) -> tuple[bool, float | None]:
        """After a ``Discard`` status: whether the FMU ended the simulation, and where (FMI
        2.0 says so through its status functions; FMI 3.0 returns a flag instead)."""
        return False, None

    @property
    def alive(self) -> bool:
        """Whether the instance has not been freed."""
        return self._c is not None

    # -- life cycle -------------------------------------------------------------------
    def free(self) -> None:
        """``fmi*FreeInstance`` (idempotent)."""
        if self._c is not None:
            self._f[self.c_names["free"]](self._c)
            self._c = None

    def exit_initialization_mode(self) -> None:
        """``fmi*ExitInitializationMode`` (CS: step mode; ME: event mode in FMI 3.0)."""
        self._call(self.c_names["exit_initialization"])

    def terminate(self) -> None:
        """``fmi*Terminate``."""
        self._call(self.c_names["terminate"])

    def reset(self) -> None:
        """``fmi*Reset``."""
        self._call(self.c_names["reset"])

    # -- Model Exchange -----------------------------------------------------------------
    def set_time(self, t: float) -> None:
        """``fmi*SetTime``."""
        self._time.value = t
        status = self._setTime(self._c, self._time)
        if status:
            self.check(status, self.c_names["set_time"])

    def set_continuous_states(self, x: ctypes.Array | c_void_p) -> None:
        """``fmi*SetContinuousStates`` from `x` (``n_states`` doubles: ctypes array or pointer)."""
        status = self._setStates(self._c, as_pointer(x), self._n_states)
        if status:
            self.check(status, self.c_names["set_states"])

    def get_derivatives(self, dx: ctypes.Array | c_void_p) -> None:
        """The derivatives of the continuous states into `dx` (``n_states`` doubles)."""
        status = self._getDerivatives(self._c, as_pointer(dx), self._n_states)
        if status:
            self.check(status, self.c_names["get_derivatives"])

    def get_continuous_states(self) -> np.ndarray:
        """``fmi*GetContinuousStates`` as a new array (for set-up)."""
        x = (c_double * max(self.n_states, 1))()
        self._call(self.c_names["get_states"], x, self.n_states)
        return np.array(x[: self.n_states])

    def enter_event_mode(self) -> None:
        """``fmi*EnterEventMode``."""
        self._call(self.c_names["enter_event_mode"])

    def enter_continuous_time_mode(self) -> None:
        """``fmi*EnterContinuousTimeMode``."""
        self._call(self.c_names["enter_continuous_time_mode"])

    # -- optional capabilities ------------------------------------------------------------
    def get_fmu_state(self) -> c_void_p:
        """``fmi*GetFMUState``: a handle to free with :meth:`free_fmu_state`."""
        name = self.c_names["get_fmu_state"]
        state = c_void_p()
        self.check(self._optional(name)(self._c, ctypes.byref(state)), name)
        return state

    def set_fmu_state(self, state: c_void_p) -> None:
        """``fmi*SetFMUState``."""
        name = self.c_names["set_fmu_state"]
        self.check(self._optional(name)(self._c, state), name)

    def free_fmu_state(self, state: c_void_p) -> None:
        """``fmi*FreeFMUState``."""
        name = self.c_names["free_fmu_state"]
        self.check(self._optional(name)(self._c, ctypes.byref(state)), name)

    # -- values -----------------------------------------------------------------------
    def real_values(self, names: Sequence[str], buffer: ctypes.Array | None = None,
                    offset: int = 0) -> ValuesBuffer:
        """Prepared value references and values of variables `names` (a :class:`ValuesBuffer`)."""
        raise NotImplementedError

    def numeric_values(self, names: Sequence[str], buffer: ctypes.Array | None = None,
                       offset: int = 0) -> ValuesBuffer | NumericValues:
        """Prepared reads of the scalars `names` of any numeric type, as doubles.

        Only Reals: :meth:`real_values` (read straight into `buffer`); else a
        :class:`NumericValues` (Integers, Booleans as 0 and 1, ... converted after reading).
        """
        elements = self.binary.elements(names)
        if all(e.type == self.binary.value_type for e in elements):
            return self.real_values(names, buffer, offset)
        return NumericValues(self, elements, buffer, offset)

    def typed_get(self, function: str, vr: ctypes.Array, n_vr: int, values: ctypes.Array,
                  n_values: int) -> None:
        """Call the get function `function` of a numeric type (:attr:`typed_getters`)."""
        raise NotImplementedError

    def set_real(self, values: dict[str, float]) -> None:
        """Set ``{name: value}`` (for set-up; steps use :meth:`real_values`).

        Parameters
        ----------
        values : dict of str to float
        """
        port = self.real_values(list(values))
        port.array[:] = [float(v) for v in values.values()]
        port.set()

    def get_real(self, names: Sequence[str]) -> np.ndarray:
        """The values of `names` as a new array (for set-up and tests; steps use
        :meth:`real_values`).

        Parameters
        ----------
        names : sequence of str
        """
        port = self.real_values(names)
        port.get()
        return port.array.copy()


class ValuesBuffer:
    """The value references and values of some variables of one instance, prepared once.

    The base of :class:`~fmi_pd.fmi.fmi2.RealValues` and
    :class:`~fmi_pd.fmi.fmi3.Float64Values`, whose ``get`` and ``set`` call `get_function`
    and `set_function` directly with the pointers made here, so that they allocate nothing.

    Parameters
    ----------
    instance : FMUInstanceBase
    names : sequence of str
        The variables, in the order of the values.
    buffer : ctypes array of c_double, optional
        Memory to hold the values (``len(names)`` doubles from index `offset`), e.g. the
        master's signal vector, so that the get function writes straight into it. A new array
        by default.
    offset : int
        First index in `buffer`.
    get_function, set_function : ctypes function
        The instance's get and set functions of these values, bound without ``argtypes``
        (:meth:`FMUBinaryBase.step_functions`): the arguments are made here, as ctypes objects.

    Notes
    -----
    Scalar variables are read and written straight from :attr:`values`. Elements of FMI 3.0
    array variables go through the arrays' values (:attr:`full`, the variables whole): a get
    reads the arrays and copies the elements out; a set copies them in and writes the arrays
    whole, their other elements with the values last read (their start values before).

    Attributes
    ----------
    names : tuple of str
    n : int
        The number of values.
    vr : ctypes array of c_uint
        The value references (of the variables: an array's once).
    direct : bool
        Every name is a scalar variable: the values are read and written in place.
    full : ctypes array of c_double or None
        The values of the variables whole (None when :attr:`direct`).
    positions : list of int or None
        Where each name's value is in :attr:`full`.
    values : ctypes array of c_double
        The values (a view into `buffer` when given).
    array : numpy.ndarray
        The same memory as :attr:`values`, as a float array.
    """

    def __init__(self, instance: FMUInstanceBase, names: Sequence[str],
                 buffer: ctypes.Array | None, offset: int,
                 get_function: Callable[..., int], set_function: Callable[..., int]) -> None:
        self.instance, self.names, self.n = instance, tuple(names), len(names)
        binary = instance.binary
        elements = binary.elements(self.names)
        for element in elements:
            if element.type != binary.value_type:
                raise InputError(f"{binary.path.name}: variable {element.name!r} is "
                                 f"{element.type}, only {binary.value_type} variables are "
                                 f"supported here")
        self.direct = all(e.size == 1 for e in elements)
        self.full: ctypes.Array | None = None
        self.positions: list[int] | None = None
        if self.direct:
            references = [e.value_reference for e in elements]
            self.n_full = self.n
        else:  # elements of arrays: the variables whole, once each
            starts: dict[int, int] = {}
            total = 0
            for e in elements:
                if e.value_reference not in starts:
                    starts[e.value_reference] = total
                    total += e.size
            references = list(starts)
            self.n_full = total
            self.full = (c_double * max(total, 1))()
            for e in elements:  # until read, the arrays hold their start values
                self.full[starts[e.value_reference]:starts[e.value_reference] + e.size] = \
                    _start_values(e.variable, e.size)
            self.positions = [starts[e.value_reference] + e.index for e in elements]
        self.vr = (c_uint * max(len(references), 1))(*references)
        if buffer is None:
            self.values = (c_double * max(self.n, 1))()
        else:
            if offset < 0 or offset + self.n > len(buffer):
                raise ValueError(f"buffer of {len(buffer)} doubles has no room for {self.n} "
                                 f"values at {offset}")
            self.values = (c_double * max(self.n, 1)).from_buffer(
                buffer, offset * ctypes.sizeof(c_double)) if self.n else (c_double * 1)()
        self.array = np.ctypeslib.as_array(self.values)[: self.n]
        self._vr_p = ctypes.cast(self.vr, c_void_p)
        self._n = c_size_t(len(references))  # the number of value references
        self._n_values = c_size_t(self.n_full)  # ... and of the values they have
        self._values_p = ctypes.cast(self.values if self.direct else self.full, c_void_p)
        self._get = get_function
        self._set = set_function
        if not self.direct:  # through the arrays' values (the direct path stays as it is)
            self.get, self.set = self._get_elements, self._set_elements

    def get(self) -> None:
        """Read the values from the instance into :attr:`values`."""
        raise NotImplementedError

    def set(self) -> None:
        """Write :attr:`values` to the instance."""
        raise NotImplementedError

    def _get_elements(self) -> None:
        type(self).get(self)  # the variables whole, into full
        full, values = self.full, self.values
        for i, position in enumerate(self.positions):
            values[i] = full[position]

    def _set_elements(self) -> None:
        # the elements not given keep the values last read (or their start values)
        full, values = self.full, self.values
        for i, position in enumerate(self.positions):
            full[position] = values[i]
        type(self).set(self)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.instance.name!r}, {list(self.names)!r})"


def _start_values(variable: Any, size: int) -> list[float]:
    """The start values of the elements of an array variable (0 where it gives none)."""
    text = str(variable.start or "").split()
    try:
        values = [float(v) for v in text]
    except ValueError:
        values = []
    if len(values) == 1:
        values *= size
    return values if len(values) == size else [0.0] * size


class NumericValues:
    """Scalars of any numeric type of one instance, read as doubles (Booleans as 0 and 1).

    What a result records of an FMU's Integer, Boolean, Enumeration, Float32, IntN and UIntN
    variables: each type is read with its own get function (:attr:`FMUInstanceBase.
    typed_getters`) into memory of its C type, then converted into :attr:`values`. The Reals
    among them are read with a :class:`ValuesBuffer`. Read only: the master sets Reals only.

    Parameters
    ----------
    instance : FMUInstanceBase
    elements : sequence of Element
        The scalars (:meth:`FMUBinaryBase.elements`), each of a numeric type.
    buffer, offset
        As for :class:`ValuesBuffer`.
    """

    def __init__(self, instance: FMUInstanceBase, elements: Sequence[Element],
                 buffer: ctypes.Array | None = None, offset: int = 0) -> None:
        self.instance, self.n = instance, len(elements)
        self.names = tuple(e.name for e in elements)
        if buffer is None:
            self.values = (c_double * max(self.n, 1))()
        else:
            if offset < 0 or offset + self.n > len(buffer):
                raise ValueError(f"buffer of {len(buffer)} doubles has no room for {self.n} "
                                 f"values at {offset}")
            self.values = (c_double * max(self.n, 1)).from_buffer(
                buffer, offset * ctypes.sizeof(c_double))
        self.array = np.ctypeslib.as_array(self.values)[: self.n]
        by_type: dict[str, list[int]] = {}
        for i, element in enumerate(elements):
            by_type.setdefault(element.type, []).append(i)
        binary = instance.binary
        #: (read, source, positions in source, targets in values) per type
        self._groups: list[tuple[Callable[[], None], Any, list[int], list[int]]] = []
        for kind, targets in by_type.items():
            if kind == binary.value_type:
                reals = instance.real_values([elements[i].name for i in targets])
                self._groups.append((reals.get, reals.values, list(range(len(targets))),
                                     targets))
                continue
            if kind not in instance.typed_getters:
                raise InputError(f"{binary.path.name}: {elements[targets[0]].name!r} is "
                                 f"{kind}, not a number")
            function, ctype = instance.typed_getters[kind]
            starts: dict[int, int] = {}
            total = 0
            for i in targets:
                if elements[i].value_reference not in starts:
                    starts[elements[i].value_reference] = total
                    total += elements[i].size
            vr = (c_uint * max(len(starts), 1))(*starts)
            source = (ctype * max(total, 1))()
            positions = [starts[elements[i].value_reference] + elements[i].index
                         for i in targets]

            def read(function=function, vr=vr, n_vr=len(starts), source=source,
                     total=total) -> None:
                instance.typed_get(function, vr, n_vr, source, total)

            self._groups.append((read, source, positions, targets))

    def get(self) -> None:
        """Read every value, converted into :attr:`values`."""
        values = self.values
        for read, source, positions, targets in self._groups:
            read()
            for position, target in zip(positions, targets):
                values[target] = float(source[position])

    def __repr__(self) -> str:
        return f"NumericValues({self.instance.name!r}, {list(self.names)!r})"
