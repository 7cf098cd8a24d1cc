"""An FMU as a block of the loop: Co-Simulation (``doStep``) or Model Exchange (master-integrated).

The block's ports are the FMU's Real scalars, named as in ``modelDescription.xml`` (an
element of an FMI 3.0 array variable as ``x[2]``): its inputs (causality ``input``) and, by
default, its outputs (causality ``output``; aliases of one variable once). Any other variable
can be read as an output too, and so can variables of other numeric types (Integer, Boolean,
Enumeration, ...: recorded as numbers, Booleans as 0 and 1); a String or Binary variable is
skipped, with a note (:attr:`FMUBlock.notes`). Variables of other types the block does not
name are ignored. Which outputs depend directly on which inputs comes from the
``ModelStructure`` (``<Outputs>`` dependencies), so the master orders an FMU before the blocks
that read it whenever its outputs are states (a plant), and after its inputs' sources when
they feed through (a static map such as ``BJTBias``).

A Model Exchange FMU's discrete inputs (variability ``discrete``) are set in event mode, at
the communication points only, as FMI requires; a Co-Simulation FMU takes them with the
others. An FMU that ends the simulation itself (``fmi2Discard`` with ``fmi2Terminated``,
``terminateSimulation``) ends the run at that time, with its last row
(:meth:`~fmi_pd.sim.stepper.Stepper.end`).

Optionally the block also outputs a Jacobian of some of its variables with respect to others,
from ``fmi2GetDirectionalDerivative``, or by central differences in inputs with stated
increments (eq. 56, the ``J`` of the scheme of Figure 5 as the paper computes it).

The block is driven by its :class:`FMURunner`: one instance per point of the run, all of them
driven by one call per phase into the batch loop (:mod:`fmi_pd.fmi.batch`) when the block's
ports are scalar Reals (the per-step path of plants); an FMU with other ports (elements of
arrays, values of other types, discrete inputs) is driven instance by instance.
"""

from __future__ import annotations

import ctypes
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np

from fmi_pd.errors import InputError
from fmi_pd.fmi import (
    FMUBinaryBase,
    FMUInstanceBase,
    TerminateRequested,
    distinct,
    elements,
    find_element,
    handle_event,
    initialize,
    load_binary,
    n_event_indicators,
    no_scalar,
    open_fmu,
    read_description,
    state_names,
)
from fmi_pd.fmi.batch import (
    COMPLETED_STEP,
    DO_STEP,
    ENDED,
    GET_DERIVATIVES,
    GET_OUTPUTS,
    RUNNING,
    SET_INPUTS,
    SET_STATES,
    SET_TIME,
    InstanceBatch,
)
from fmi_pd.sim.block import Block
from fmi_pd.sim.runners import Runner

if TYPE_CHECKING:  # pragma: no cover
    from fmi_pd.sim.stepper import Stepper

__all__ = ["FMUBlock", "FMURunner"]


class FMUBlock(Block):
    """An FMU in a :class:`~fmi_pd.sim.loop.Loop`.

    Parameters
    ----------
    fmu : str or Path
        The ``.fmu`` file (FMI 2.0 or 3.0).
    kind : {"CS", "ME"}
        ``"CS"``: the FMU integrates itself, ``fmi2DoStep(t_n, h)`` at every step (or every
        sample of `sample_time`). ``"ME"``: the master integrates the FMU's continuous states
        together with those of the other blocks (fixed-step RK4 or Euler).
    start : mapping of str to float, optional
        Values set after instantiation, before initialization: parameters, start values of
        states, initial inputs.
    outputs : sequence of str, optional
        The variables the block outputs (and the run records): Reals, and other numeric types
        (recorded as numbers); String and Binary ones are skipped with a note. By default
        every Real causality ``output`` scalar (an alias of another once).
    sample_time : float, optional
        CS only: communication step of this FMU, a multiple of the master step (default: the
        master step). Its outputs are held between its steps.
    jacobian : (sequence of str, sequence of str), optional
        ``(of, wrt)``: also output ``J_ij = d of_i / d wrt_j`` (row-major), named
        ``<jacobian_name><i><j>`` (1-based), computed at every evaluation.
    jacobian_name : str
        Prefix of the Jacobian outputs.
    jacobian_method : {"directional", "finite-difference"}
        ``"directional"``: ``fmi2GetDirectionalDerivative`` (exact); ``"finite-difference"``:
        the central differences of eq. 56, ``(of(w + h_j e_j) - of(w - h_j e_j)) / (2 h_j)``,
        in inputs `wrt` (the inputs are restored afterwards).
    jacobian_increment : float or sequence of float, optional
        The increments ``h_j`` of the finite differences, one for all or one per `wrt`
        (eq. 56: 0.01 for v1, 0.1 for v2).
    logging_on : bool
        Ask the FMU to log every call (kept in the instance's log; slow).
    feedthrough : bool, optional
        Override the direct feedthrough read from the model description: ``False`` for an
        FMU whose outputs do not depend directly on its inputs but that does not say so
        (e.g. pythonfmu's, which have no dependencies: every output then counts as fed
        through, and a feedback loop looks algebraic).

    Attributes
    ----------
    input_names, output_names : tuple of str
        The ports.
    discrete_inputs : frozenset of str
        The inputs of variability ``discrete`` (ME: set in event mode).
    state_names : tuple of str
        The continuous states (ME), in the order of ``fmi2GetContinuousStates``.
    notes : tuple of str
        What the block skipped of what it was asked (String outputs), one sentence each.
    """

    def __init__(self, fmu: str | Path, kind: str = "CS", *,
                 start: Mapping[str, float] | None = None,
                 outputs: Sequence[str] | None = None,
                 sample_time: float | None = None,
                 jacobian: tuple[Sequence[str], Sequence[str]] | None = None,
                 jacobian_name: str = "J",
                 jacobian_method: str = "directional",
                 jacobian_increment: float | Sequence[float] | None = None,
                 logging_on: bool = False,
                 feedthrough: bool | None = None) -> None:
        self.fmu = Path(fmu)
        if not self.fmu.is_file():
            raise InputError(f"{self.fmu}: no such FMU file")
        if kind not in ("CS", "ME"):
            raise InputError(f"kind: must be 'CS' or 'ME', got {kind!r}")
        if kind == "ME" and sample_time is not None:
            raise InputError("sample_time: only a Co-Simulation FMU has its own step")
        self.kind, self.sample_time, self.logging_on = kind, sample_time, logging_on
        md = read_description(self.fmu)
        self.fmi_version = md.fmiVersion
        if (md.coSimulation if kind == "CS" else md.modelExchange) is None:
            raise InputError(f"{self.fmu.name}: has no "
                             f"{'Co-Simulation' if kind == 'CS' else 'Model Exchange'} interface")
        scalars = elements(md)

        def element(name: str, what: str):
            found = find_element(md, name)
            if found is None:
                raise InputError(f"{self.fmu.name}: {what}: {no_scalar(md, name)}")
            return found

        def real(name: str, what: str) -> str:
            found = element(name, what)
            if not found.is_real:
                raise InputError(f"{self.fmu.name}: {what}: {name!r} is {found.type}, not a Real "
                                 f"variable (a Real or Float64)")
            return found.name

        self.start_values = {real(k, "start"): float(v) for k, v in (start or {}).items()}
        inputs = [e for e in scalars.values()
                  if e.causality == "input" and e.is_real and not e.clocked]
        self.input_names = tuple(e.name for e in inputs)
        self.discrete_inputs = frozenset(e.name for e in inputs if e.variability == "discrete")
        notes: list[str] = []
        if outputs is None:
            selected = tuple(distinct(md, [e.name for e in scalars.values()
                                           if e.causality == "output" and e.is_real]))
        else:
            chosen = []
            for name in outputs:
                found = element(name, "outputs")
                if found.is_numeric:
                    chosen.append(found.name)
                else:
                    notes.append(f"{self.fmu.name}: {found.name!r} is a {found.type} variable: "
                                 f"not recorded (a result holds numbers)")
            selected = tuple(chosen)
        self.notes = tuple(notes)
        self.variable_outputs = selected
        self.state_names = tuple(state_names(md))

        self.jacobian: tuple[tuple[str, ...], tuple[str, ...]] | None = None
        self.jacobian_increment: tuple[float, ...] | None = None  # None: directional
        if jacobian is None and (jacobian_method != "directional" or jacobian_increment):
            raise InputError(f"{self.fmu.name}: jacobian_method, jacobian_increment: need "
                             f"a jacobian (of, wrt)")
        jacobian_outputs: list[str] = []
        if jacobian is not None:
            of, wrt = (tuple(real(n, "jacobian") for n in names) for names in jacobian)
            if not of or not wrt:
                raise InputError(f"{self.fmu.name}: jacobian: needs variables 'of' and 'wrt'")
            self.jacobian = (of, wrt)
            self.jacobian_increment = _increments(self.fmu.name, jacobian_method,
                                                  jacobian_increment, wrt, scalars)
            wide = len(of) > 9 or len(wrt) > 9
            jacobian_outputs = [f"{jacobian_name}{i}_{j}" if wide else f"{jacobian_name}{i}{j}"
                                for i in range(1, len(of) + 1) for j in range(1, len(wrt) + 1)]
        self.output_names = selected + tuple(jacobian_outputs)
        if len(set(self.output_names)) != len(self.output_names):
            raise InputError(f"{self.fmu.name}: output names repeat: {list(self.output_names)}")

        # Direct feedthrough, from <ModelStructure><Outputs> (no entry: depends on all inputs;
        # an array variable's dependencies are those of each of its elements).
        inputs = set(self.input_names)
        structure = {u.variable.name: u.dependencies for u in md.outputs}
        feeds: set[str] = set()
        for name in selected:
            deps = structure.get(scalars[name].variable.name)
            if deps is None:  # not listed, or listed without dependencies: all inputs
                feeds |= inputs
            else:
                feeds |= {e for d in deps for e in _element_names(scalars, d)} & inputs
        if self.jacobian is not None:
            feeds |= inputs
        if feedthrough is not None:  # the user's word, for FMUs with no ModelStructure info
            feeds = set(inputs) if feedthrough else set()
        self.feedthrough = frozenset(feeds)
        self.n_event_indicators = n_event_indicators(md)
        self._binary: FMUBinaryBase | None = None

    # -- the Block protocol -------------------------------------------------------------
    inputs_required = False  # an unconnected input keeps its start value

    def feedthrough_inputs(self) -> frozenset[str]:
        """The inputs that some output depends on directly (from the model structure)."""
        return self.feedthrough

    def continuous_states(self) -> int:
        """ME: the FMU's continuous states (the master integrates them); CS: none."""
        return len(self.state_names) if self.kind == "ME" else 0

    @property
    def continuous(self) -> bool:
        """ME FMUs are evaluated at the master's integrator stages; CS FMUs step themselves."""
        return self.kind == "ME"

    def runner(self, stepper: Stepper, name: str, k: int | None,
               states: tuple[int, int] | None) -> FMURunner:
        """An :class:`FMURunner` with a new instance of the FMU, initialized."""
        return FMURunner(stepper, name, self, k, states)

    def close(self) -> None:
        """Unload the FMU's library and remove its unzipped files (a later run loads it again)."""
        if self._binary is not None:
            self._binary.close()
            self._binary = None

    # -- instances ----------------------------------------------------------------------
    @property
    def binary(self) -> FMUBinaryBase:
        """The unzipped FMU with its library loaded (once per process)."""
        if self._binary is None:
            self._binary = load_binary(self.fmu)
        return self._binary

    def instantiate(self, name: str, start_time: float) -> FMUInstanceBase:
        """A new instance named `name`, initialized at `start_time` and ready to step.

        Start values are set before initialization; a Model Exchange instance has done its
        event iteration and is in continuous-time mode.
        """
        if self.kind == "ME" and self.n_event_indicators:
            raise InputError(f"{self.fmu.name}: has state events (event indicators); "
                             f"the fixed-step master does not locate events")
        instance = open_fmu(self.binary, self.kind, name, logging_on=self.logging_on)
        try:
            info = initialize(instance, start_time, self.start_values)
            if info is not None and info.nextEventTimeDefined:
                raise InputError(f"{self.fmu.name}: has time events; the fixed-step master "
                                 f"does not handle them")
        except BaseException:
            instance.free()
            raise
        return instance

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_binary"] = None  # a loaded library does not cross processes
        return state

    def __repr__(self) -> str:
        return f"FMUBlock({str(self.fmu)!r}, kind={self.kind!r})"


def _element_names(scalars: Mapping[str, Any], variable: Any) -> list[str]:
    """The names of the scalars of `variable` (itself, or the elements of an array)."""
    return [name for name, e in scalars.items() if e.variable is variable] \
        if getattr(variable, "dimensions", None) else [variable.name]


def _increments(fmu: str, method: str, increment, wrt: tuple[str, ...],
                variables: Mapping[str, Any]) -> tuple[float, ...] | None:
    """The increments of the finite-difference Jacobian (None: directional derivatives)."""
    if method == "directional":
        if increment is not None:
            raise InputError(f"{fmu}: jacobian_increment: only for jacobian_method = "
                             f"'finite-difference'")
        return None
    if method != "finite-difference":
        raise InputError(f"{fmu}: jacobian_method: must be 'directional' or "
                         f"'finite-difference', got {method!r}")
    if increment is None:
        raise InputError(f"{fmu}: jacobian_increment: missing (the increments h of eq. 56, "
                         f"one for all or one per wrt)")
    steps = [increment] * len(wrt) if np.ndim(increment) == 0 else list(increment)
    if len(steps) != len(wrt) or not all(isinstance(h, (int, float)) and not isinstance(h, bool) and h > 0
                                              for h in steps):
        raise InputError(f"{fmu}: jacobian_increment: must be a number > 0 or {len(wrt)} of "
                         f"them, got {increment!r}")
    for name in wrt:
        if variables[name].causality != "input":
            raise InputError(f"{fmu}: jacobian: finite differences are in inputs; {name!r} "
                             f"is a {variables[name].causality}")
    return tuple(float(h) for h in steps)



def _central_difference(of: Any, wrt: Any, j: int, h: float, column: np.ndarray) -> None:
    """Column `j` of eq. 56's Jacobian, ``(of(w + h e_j) - of(w - h e_j)) / (2 h)``, into
    `column`, in the inputs `w` of one instance (restored afterwards)."""
    wrt.get()
    w = float(wrt.array[j])
    wrt.array[j] = w + h
    wrt.set()
    of.get()
    plus = of.array.copy()
    wrt.array[j] = w - h
    wrt.set()
    of.get()
    column[:] = (plus - of.array) / (2.0 * h)
    wrt.array[j] = w
    wrt.set()


class FMURunner(Runner):
    """Drives the FMU's instances, one per point, through the batch loop.

    Each phase of a step is one call into :class:`~fmi_pd.fmi.batch.InstanceBatch` for all
    the points: it reads the inputs from the stepper's signal rows, writes the outputs into
    them and, for Model Exchange, reads the states from and writes the derivatives into the
    stepper's state and slope matrices. A point whose instance fails (or ends the
    simulation) is reported to the stepper, which stops it everywhere; every error of the
    block is tagged with its name.
    """

    def __init__(self, run: Stepper, name: str, block: FMUBlock, k: int | None,
                 states: tuple[int, int] | None) -> None:
        super().__init__(name, k, states)
        self.run, self.block = run, block
        self.me = block.kind == "ME"
        self.model_exchange, self.co_simulation = self.me, not self.me
        loop = run.loop
        if self.me and block.n_event_indicators:
            raise self.failed(InputError(f"{block.fmu.name}: has state events (event "
                                         f"indicators); the fixed-step master does not locate "
                                         f"events"))
        n = run.n_points
        names = [name] if n == 1 else [f"{name}[{i}]" for i in range(n)]
        starts = [{**block.start_values, **run.start_values(name, i)} for i in range(n)]
        try:
            self.batch = InstanceBatch(block.binary, block.kind, names, run.t0, starts,
                                       block.logging_on)
        except Exception as exc:
            raise self.failed(exc) from exc
        if self.me:
            for i, info in enumerate(self.batch.infos):
                if info is not None and info.nextEventTimeDefined:
                    self.batch.stop(i, f"{block.fmu.name}: has time events; the fixed-step "
                                       f"master does not handle them")
        self.instances = self.batch.instances
        lo = run.slot[(name, block.output_names[0])] if block.output_names else 1
        self._wire_outputs(block, lo)
        self.connected = [p for p in block.input_names if (name, p) in loop.sources]
        self._wire_inputs(block, loop)
        # Inputs are set before reading outputs when some feed through, and always for an ME
        # FMU without states (a function block: nothing else would set them).
        self.feeds_through = bool(block.feedthrough_inputs() & set(self.connected)) or (
            self.me and states is None)
        self.inputs_change_at_stages = False
        self.step = (k or 1) * run.h
        self.jacobian: tuple[Any, ...] | None = None
        if block.jacobian is not None:
            of, wrt = block.jacobian
            self.jacobian = [(inst.real_values(of), inst.real_values(wrt),
                              (ctypes.c_double * len(wrt))(), (ctypes.c_double * len(of))())
                             for inst in self.instances]
            self.jacobian_rows = lo + len(block.variable_outputs)
        if states is not None:
            self.batch.bind_states(states[1] - states[0], run.state, states[0])
            self.batch.bind_derivatives(run.slopes, states[0])
        # The flags of each phase's call.
        read = GET_OUTPUTS | (SET_INPUTS if self.feeds_through else 0)
        self._evaluate_flags = read
        self._stage_flags = SET_TIME | (SET_STATES if states is not None else 0)
        self._begin_stage_flags = self._stage_flags
        self._outputs_at_stage_begin = False
        self._step_flags = DO_STEP
        self._fused = False
        # Which block is in the FMU's code right now, for a reader of the run's file when
        # this process dies in it (one store per call).
        self.active, self.index = run.active, run.block_index[name]

    # -- wiring: the batch loop for scalar Reals, each instance for the rest ----------------
    def _wire_outputs(self, block: FMUBlock, lo: int) -> None:
        """Scalar Real outputs go through the batch loop, straight into their signal rows
        when they are all such; the others (elements of arrays, other numeric types) are read
        instance by instance (:meth:`_read_slow`)."""
        run, names = self.run, list(block.variable_outputs)
        kinds = block.binary.elements(names)
        fast = [j for j, e in enumerate(kinds) if e.is_real and e.size == 1]
        self.slow_outputs = None
        if len(fast) == len(names):
            self.fast_rows = None
            self.batch.bind_outputs(names, run.values, lo)
            return
        self.fast_rows = np.asarray([lo + j for j in fast], dtype=np.intp)
        self.y_fast = np.zeros((len(fast), run.n_points))
        self.batch.bind_outputs([names[j] for j in fast], self.y_fast)
        slow = [j for j in range(len(names)) if j not in fast]
        self.slow_rows = np.asarray([lo + j for j in slow], dtype=np.intp)
        self.slow_outputs = [inst.numeric_values([names[j] for j in slow])
                             for inst in self.instances]

    def _wire_inputs(self, block: FMUBlock, loop: Any) -> None:
        """Scalar Real inputs go through the batch loop (read straight from their source
        rows when those are consecutive); elements of arrays are set instance by instance,
        and so are a Model Exchange FMU's discrete inputs, in event mode
        (:meth:`_set_discrete_inputs`)."""
        run, name, n = self.run, self.name, self.run.n_points
        kinds = dict(zip(self.connected, block.binary.elements(self.connected)))
        discrete = [p for p in self.connected if self.me and p in block.discrete_inputs]
        slow = [p for p in self.connected if p not in discrete and kinds[p].size != 1]
        fast = [p for p in self.connected if p not in discrete and p not in slow]
        slots = [run.slot[loop.sources[(name, p)]] for p in fast]
        if slots and slots == list(range(slots[0], slots[0] + len(slots))):
            self.gather = None  # the sources are consecutive rows: the loop reads them there
            self.batch.bind_inputs(fast, run.values, slots[0])
        else:
            self.gather = np.asarray(slots, dtype=np.intp)
            self.u = np.zeros((len(slots), n))
            self.batch.bind_inputs(fast, self.u)
        self.slow_inputs = self._per_instance(slow, loop)
        self.discrete = self._per_instance(discrete, loop)

    def _per_instance(self, ports: list[str], loop: Any) -> Any:
        """Per instance, prepared buffers of `ports` and their source rows (None: no ports)."""
        if not ports:
            return None
        rows = np.asarray([self.run.slot[loop.sources[(self.name, p)]] for p in ports],
                          dtype=np.intp)
        buffers = [inst.real_values(ports) for inst in self.instances]
        for buffer in buffers:
            buffer.array[:] = np.nan  # so that the first call sets them all
        return rows, buffers

    def _read_slow(self) -> None:
        """The outputs the batch loop does not read, instance by instance, into their rows."""
        self.run.values[self.fast_rows] = self.y_fast
        for i, buffer in enumerate(self.slow_outputs):
            if self.batch.status[i] == RUNNING:
                try:
                    buffer.get()
                except TerminateRequested as end:
                    self._end(i, end)
                    continue
                except Exception as exc:
                    self.batch.stop(i, str(exc))
                    continue
                self.run.values[self.slow_rows, i] = buffer.array

    def _set_slow(self) -> None:
        """The inputs the batch loop does not set (elements of arrays), where they changed."""
        rows, buffers = self.slow_inputs
        values = self.run.values
        for i, buffer in enumerate(buffers):
            if self.batch.status[i] == RUNNING:
                new = values[rows, i]
                if not np.array_equal(new, buffer.array):
                    buffer.array[:] = new
                    try:
                        buffer.set()
                    except Exception as exc:
                        self.batch.stop(i, str(exc))

    def _set_discrete_inputs(self, t: float) -> None:
        """ME, at t_n: the connected discrete inputs, where one changed, set in event mode with
        the event iteration (FMI lets Model Exchange change them there only)."""
        rows, buffers = self.discrete
        values = self.run.values
        for i, buffer in enumerate(buffers):
            if self.batch.status[i] != RUNNING:
                continue
            new = values[rows, i]
            if np.array_equal(new, buffer.array):
                continue
            buffer.array[:] = new
            try:
                if handle_event(self.instances[i], buffer) and self.states is not None:
                    a, b = self.states
                    self.run.state[a:b, i] = self.instances[i].get_continuous_states()
            except TerminateRequested as end:
                self._end(i, end)
            except Exception as exc:
                self.batch.stop(i, str(exc))

    def _end(self, i: int, end: TerminateRequested) -> None:
        """Instance `i` asked to end the simulation: its point ends (a clean end)."""
        self.batch.stop(i, str(end), ENDED)

    def prepare(self, staged: set[str]) -> None:
        """A CS plant stepped at every step, whose outputs do not feed through and that has
        no Jacobian outputs, needs one call per step when it is the loop's only CS FMU and
        nothing is integrated between its inputs and its step: set the inputs, ``doStep``, get
        the outputs (those of the next communication point, which is when the master reads
        them). With other CS FMUs, all inputs must be set before any step, as phase 5 does.

        An ME FMU evaluated at the integrator's stages, whose outputs do not feed through and
        that has no Jacobian outputs, gives its stage outputs in the call that sets the
        stage's time and states (:meth:`begin_stage`): nothing the stage blocks compute
        before its evaluation could change them."""
        if (self.me and self.name in staged and not self.feeds_through
                and self.jacobian is None):
            self._outputs_at_stage_begin = True
            self._begin_stage_flags = self._stage_flags | GET_OUTPUTS
        if (not self.me and self.k is None and not self.feeds_through and self.jacobian is None
                and not self.run.integrated_any and len(self.run.cs) == 1
                and self.run.loop.master != "jacobi" and self.slow_outputs is None
                and self.slow_inputs is None):
            self._fused = True
            self._step_flags = SET_INPUTS | DO_STEP | GET_OUTPUTS

    def _call(self, flags: int, t: float, h: float = 0.0) -> None:
        """One batch call; the points whose instance stopped in it stop in the stepper."""
        self.active.value = self.index
        if flags & SET_INPUTS:
            if self.gather is not None:
                self.run.values.take(self.gather, axis=0, out=self.u)
            if self.slow_inputs is not None:
                self._set_slow()
        stopped = self.batch.call(flags, t, h)
        if flags & GET_OUTPUTS and self.slow_outputs is not None:
            self._read_slow()
        if stopped or self.batch.stopped_by_master:
            self._report(t)

    def _report(self, t: float) -> None:
        batch = self.batch
        batch.stopped_by_master = False
        stopped = [i for i in np.flatnonzero(batch.status != RUNNING) if self.run.alive[i]]
        if not stopped:
            return
        # An FMU that ended the simulation at a communication point (the end of its CS step,
        # or an ME FMU's completed integrator step) still gives the outputs there: they are
        # the point's last row.
        keep = [bool(batch.status[i] == ENDED and (
            batch.failed_call[i] == COMPLETED_STEP  # ME: at t_n, its states integrated
            or batch.ended_at[i] >= t + self.step - 1e-9 * self.step))  # CS: its whole step
            for i in stopped]
        for i, kept in zip(stopped, keep):
            if kept:
                self._read_one(i)
        self.run.stop_points(stopped, self.name, t, [batch.failure(i) for i in stopped],
                             [batch.status[i] == ENDED for i in stopped], keep)

    def _read_one(self, i: int) -> None:
        """The outputs of instance `i` alone, into its column of the signal rows."""
        names = self.block.variable_outputs
        if not names:
            return
        lo = self.run.slot[(self.name, self.block.output_names[0])]
        try:
            buffer = self.instances[i].numeric_values(names)
            buffer.get()
            self.run.values[lo:lo + len(names), i] = buffer.array
        except Exception:  # an FMU that ended may refuse: its last row keeps what it had
            return
        if self.fast_rows is not None:  # the batch's copy of the loop's outputs, too
            self.y_fast[:, i] = self.run.values[self.fast_rows, i]

    def stop_point(self, i: int, why: str) -> None:
        self.batch.stop(i, why, ENDED)

    def read_initial_state(self) -> None:
        """Copy the FMU's continuous states into the master's state matrix."""
        if self.states is None:
            return
        a, b = self.states
        for i, instance in enumerate(self.instances):
            if self.batch.status[i] == RUNNING:
                try:
                    self.run.state[a:b, i] = instance.get_continuous_states()
                except Exception as exc:
                    self.batch.stop(i, str(exc))
        self._report(self.run.t0)

    # -- the steps ------------------------------------------------------------------------
    def begin_step(self, n: int, t: float) -> None:
        """ME: time and states at t_n; after an accepted step, completedIntegratorStep."""
        try:
            self._call(self._stage_flags | (COMPLETED_STEP if n > 0 else 0), t)
            if n > 0 and np.count_nonzero(self.batch.events):  # (cheaper than .any())
                self._events(t)
        except Exception as exc:
            raise self.failed(exc) from exc

    def _events(self, t: float) -> None:
        """The instances that asked for event mode: their event iteration, in Python."""
        for i in np.flatnonzero(self.batch.events):
            instance = self.instances[i]
            try:
                if handle_event(instance) and self.states is not None:
                    a, b = self.states
                    self.run.state[a:b, i] = instance.get_continuous_states()
            except Exception as exc:
                self.batch.stop(i, str(exc), ENDED if isinstance(exc, TerminateRequested)
                                else 3)
        self._report(t)

    def begin_stage(self, t: float) -> None:
        """ME: time and states of an integrator stage (and the outputs, see :meth:`prepare`)."""
        try:
            self._call(self._begin_stage_flags, t)
        except Exception as exc:
            raise self.failed(exc) from exc

    def evaluate(self, n: int, t: float) -> None:
        """Outputs into the signal rows (after the inputs, if some feed through)."""
        if (self.k is not None and n % self.k) or (self._fused and n > 0) or (
                n < 0 and self._outputs_at_stage_begin):
            return  # held, or already read by the last step's call or by the stage's first
        try:
            if self.discrete is not None and self.feeds_through and n >= 0:
                self._set_discrete_inputs(t)
            self._call(self._evaluate_flags, t)
            if self.jacobian is not None:
                self._jacobian()
        except Exception as exc:
            raise self.failed(exc) from exc

    def read_outputs(self, n: int, t: float) -> None:
        """CS, Jacobi master: the outputs without setting the inputs first."""
        if self.k is not None and n % self.k:
            return
        try:
            self._call(GET_OUTPUTS, t)
            if self.jacobian is not None:
                self._jacobian()
        except Exception as exc:
            raise self.failed(exc) from exc

    def derivatives(self, t: float, row: int) -> None:
        """ME: the inputs (at t_n, or at a stage when stage blocks feed them), derivatives."""
        try:
            if row == 0 and self.discrete is not None:
                self._set_discrete_inputs(t)
            self.batch.use_derivatives(row)
            inputs = SET_INPUTS if row == 0 or self.inputs_change_at_stages else 0
            self._call(inputs | GET_DERIVATIVES, t)
        except Exception as exc:
            raise self.failed(exc) from exc

    def set_inputs(self, n: int) -> None:
        """CS, at its sample hits: the inputs computed at t_n (before the integrator's stages
        overwrite the stage blocks' rows)."""
        if self._fused:
            return  # set by the step's one call
        if self.k is None or n % self.k == 0:
            try:
                self._call(SET_INPUTS, self.run.t0 + n * self.run.h)
            except Exception as exc:
                raise self.failed(exc) from exc

    def advance(self, n: int, t: float) -> None:
        """CS, at its sample hits: ``doStep(t_n, T)``."""
        if self.k is None or n % self.k == 0:
            try:
                self._call(self._step_flags, t, self.step)
            except Exception as exc:
                raise self.failed(exc) from exc

    def _jacobian(self) -> None:
        """The Jacobian outputs of every running point: directional derivatives, or the
        central differences of eq. 56."""
        values, lo = self.run.values, self.jacobian_rows
        steps = self.block.jacobian_increment
        for i, (of, wrt, seed, column) in enumerate(self.jacobian):
            if self.batch.status[i] != RUNNING:
                continue
            m = wrt.n
            for j in range(m):
                if steps is None:
                    seed[j] = 1.0
                    self.instances[i].directional_derivative(of, wrt, seed, column)
                    seed[j] = 0.0
                else:
                    _central_difference(of, wrt, j, steps[j], column)
                for r in range(of.n):
                    values[lo + r * m + j, i] = column[r]

    def free(self) -> None:
        """Free the FMU instances."""
        self.batch.free()
