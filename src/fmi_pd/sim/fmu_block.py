"""An FMU as a block of the loop: Co-Simulation (``doStep``) or Model Exchange (master-integrated).

The block's ports are the FMU's Real variables, named as in ``modelDescription.xml``: its
inputs (causality ``input``) and, by default, its outputs (causality ``output``); any other
variable can be read as an output too. Which outputs depend directly on which inputs comes
from the ``ModelStructure`` (``<Outputs>`` dependencies), so the master orders an FMU before
the blocks that read it whenever its outputs are states (a plant), and after its inputs'
sources when they feed through (a static map such as ``BJTBias``).

Optionally the block also outputs a Jacobian of some of its variables with respect to others,
from ``fmi2GetDirectionalDerivative``, or by central differences in inputs with stated
increments (eq. 56, the ``J`` of the scheme of Figure 5 as the paper computes it).

The block is driven by its :class:`FMURunner`, which calls the FMU's C functions directly on
buffers prepared once (the master's per-step path).
"""

from __future__ import annotations

import ctypes
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np

from fmi_pd.errors import FMUError, InputError
from fmi_pd.fmi import (
    FMUBinaryBase,
    FMUInstanceBase,
    handle_event,
    initialize,
    is_real_scalar,
    load_binary,
    open_fmu,
    read_description,
    state_names,
)
from fmi_pd.sim.block import Block
from fmi_pd.sim.runners import Runner

if TYPE_CHECKING:  # pragma: no cover
    from fmi_pd.sim.stepper import Stepper

__all__ = ["FMUBlock", "FMURunner"]

_DOUBLE = ctypes.sizeof(ctypes.c_double)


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
        The variables the block outputs (and the run records); all causality ``output``
        variables by default.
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
    state_names : tuple of str
        The continuous states (ME), in the order of ``fmi2GetContinuousStates``.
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
        variables = {v.name: v for v in md.modelVariables}

        def real(name: str, what: str) -> str:
            if name not in variables:
                raise InputError(f"{self.fmu.name}: {what}: no variable named {name!r}")
            variable = variables[name]
            if not is_real_scalar(variable):
                raise InputError(f"{self.fmu.name}: {what}: {name!r} is not a Real variable "
                                 f"(a scalar Real or Float64)")
            return name

        self.start_values = {real(k, "start"): float(v) for k, v in (start or {}).items()}
        self.input_names = tuple(v.name for v in md.modelVariables
                                 if v.causality == "input" and is_real_scalar(v))
        selected = tuple(real(n, "outputs") for n in outputs) if outputs is not None else \
            tuple(v.name for v in md.modelVariables
                  if v.causality == "output" and is_real_scalar(v))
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
                                                  jacobian_increment, wrt, variables)
            wide = len(of) > 9 or len(wrt) > 9
            jacobian_outputs = [f"{jacobian_name}{i}_{j}" if wide else f"{jacobian_name}{i}{j}"
                                for i in range(1, len(of) + 1) for j in range(1, len(wrt) + 1)]
        self.output_names = selected + tuple(jacobian_outputs)
        if len(set(self.output_names)) != len(self.output_names):
            raise InputError(f"{self.fmu.name}: output names repeat: {list(self.output_names)}")

        # Direct feedthrough, from <ModelStructure><Outputs> (no entry: depends on all inputs).
        inputs = set(self.input_names)
        structure = {u.variable.name: u.dependencies for u in md.outputs}
        feeds: set[str] = set()
        for name in selected:
            deps = structure.get(name)
            if deps is None:  # not listed, or listed without dependencies: all inputs
                feeds |= inputs
            else:
                feeds |= {d.name for d in deps} & inputs
        if self.jacobian is not None:
            feeds |= inputs
        if feedthrough is not None:  # the user's word, for FMUs with no ModelStructure info
            feeds = set(inputs) if feedthrough else set()
        self.feedthrough = frozenset(feeds)
        self.n_event_indicators = int(md.numberOfEventIndicators or 0)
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


class FMURunner(Runner):
    """Drives one FMU instance: outputs into the signal vector, inputs from it, steps.

    Every call goes straight to the FMU's C function on buffers prepared here (the value
    buffers write into the master's signal and state vectors), and every error is tagged
    with the block's name.
    """

    def __init__(self, run: Stepper, name: str, block: FMUBlock, k: int | None,
                 states: tuple[int, int] | None) -> None:
        super().__init__(name, k, states)
        self.run, self.block = run, block
        self.me = block.kind == "ME"
        self.model_exchange, self.co_simulation = self.me, not self.me
        try:
            self.instance: FMUInstanceBase = block.instantiate(name, run.t0)
        except Exception as exc:
            raise self.failed(exc) from exc
        loop = run.loop
        lo = run.slot[(name, block.output_names[0])] if block.output_names else 1
        self.outputs = self.instance.real_values(block.variable_outputs, run.values, lo)
        self.connected = [p for p in block.input_names if (name, p) in loop.sources]
        self.inputs = self.instance.real_values(self.connected)
        self.inputs.array[:] = np.nan  # so that the first _set_inputs sets every value
        self.pairs = [(j, run.slot[loop.sources[(name, p)]]) for j, p in enumerate(self.connected)]
        # Inputs are set before reading outputs when some feed through, and always for an ME
        # FMU without states (a function block: nothing else would set them).
        self.feeds_through = bool(block.feedthrough_inputs() & set(self.connected)) or (
            self.me and states is None)
        self.inputs_change_at_stages = False
        self.step = (k or 1) * run.h
        # Which block is in the FMU's code right now, for a reader of the run's file when
        # this process dies in it (one store per call).
        self.active, self.index = run.active, run.block_index[name]
        self.jacobian: tuple[Any, ...] | None = None
        if block.jacobian is not None:
            of, wrt = block.jacobian
            self.jacobian = (self.instance.real_values(of), self.instance.real_values(wrt),
                             (ctypes.c_double * len(wrt))(), (ctypes.c_double * len(of))(),
                             lo + len(block.variable_outputs))
        # The per-step methods, chosen once (the common case, a plant stepped at every step
        # whose outputs do not feed through, needs no checks).
        self.get_outputs = self.outputs.get
        if self.k is None and not self.feeds_through and self.jacobian is None:
            self.evaluate = self._evaluate_plain
        if self.k is None:
            self.set_inputs = self._set_inputs_every_step
            self.advance = self._advance_every_step
        if states is not None:
            offset = _DOUBLE * states[0]
            self.state_ptr = ctypes.c_void_p(ctypes.addressof(run.state) + offset)
            self.slope_ptrs = [ctypes.c_void_p(ctypes.addressof(k) + offset)
                               for k in run.slopes]

    def read_initial_state(self) -> None:
        """Copy the FMU's continuous states into the master's state vector."""
        if self.states is not None:
            try:
                self.run.state[self.states[0]:self.states[1]] = \
                    self.instance.get_continuous_states().tolist()
            except Exception as exc:
                raise self.failed(exc) from exc

    # -- the steps ------------------------------------------------------------------------
    def begin_step(self, n: int, t: float) -> None:
        """ME: time and states at t_n; after an accepted step, completedIntegratorStep."""
        instance = self.instance
        self.active.value = self.index
        try:
            instance.set_time(t)
            if self.states is not None:
                instance.set_continuous_states(self.state_ptr)
            if n > 0:
                enter_event_mode, terminate = instance.completed_integrator_step()
                if terminate:
                    raise FMUError(f"FMU '{self.name}' asked to terminate the simulation")
                if enter_event_mode and handle_event(instance):
                    self.read_initial_state()
        except Exception as exc:
            raise self.failed(exc) from exc

    def begin_stage(self, t: float) -> None:
        """ME: time and states of an integrator stage."""
        self.active.value = self.index
        try:
            self.instance.set_time(t)
            if self.states is not None:
                self.instance.set_continuous_states(self.state_ptr)
        except Exception as exc:
            raise self.failed(exc) from exc

    def evaluate(self, n: int, t: float) -> None:
        """Outputs into the signal vector (after the inputs, if some feed through)."""
        if self.k is not None and n % self.k:
            return
        self.active.value = self.index
        try:
            if self.feeds_through:
                self._set_inputs()
            self.outputs.get()
            if self.jacobian is not None:
                self._jacobian()
        except Exception as exc:
            raise self.failed(exc) from exc

    def _evaluate_plain(self, n: int, t: float) -> None:
        self.active.value = self.index
        try:
            self.get_outputs()
        except Exception as exc:
            raise self.failed(exc) from exc

    def _set_inputs(self) -> None:
        """Set the connected inputs, when one of them changed."""
        values, current, changed = self.run.values, self.inputs.values, False
        for j, slot in self.pairs:
            value = values[slot]
            if current[j] != value:
                current[j] = value
                changed = True
        if changed:
            self.inputs.set()

    def _set_inputs_every_step(self, n: int) -> None:
        # the body of _set_inputs, inline: this is called at every step
        self.active.value = self.index
        values, current, changed = self.run.values, self.inputs.values, False
        for j, slot in self.pairs:
            value = values[slot]
            if current[j] != value:
                current[j] = value
                changed = True
        if changed:
            try:
                self.inputs.set()
            except Exception as exc:
                raise self.failed(exc) from exc

    def derivatives(self, t: float, row: int) -> None:
        """ME: the inputs (at t_n, or at a stage when stage blocks feed them), derivatives."""
        self.active.value = self.index
        try:
            if row == 0 or self.inputs_change_at_stages:
                self._set_inputs()
            self.instance.get_derivatives(self.slope_ptrs[row])
        except Exception as exc:
            raise self.failed(exc) from exc

    def set_inputs(self, n: int) -> None:
        """CS, at its sample hits: the inputs computed at t_n."""
        if self.k is None or n % self.k == 0:
            self._set_inputs_every_step(n)

    def advance(self, n: int, t: float) -> None:
        """CS, at its sample hits: ``doStep(t_n, T)``."""
        if self.k is None or n % self.k == 0:
            self._advance_every_step(n, t)

    def _advance_every_step(self, n: int, t: float) -> None:
        self.active.value = self.index
        try:
            self.instance.do_step(t, self.step)
        except Exception as exc:
            raise self.failed(exc) from exc

    def _jacobian(self) -> None:
        if self.block.jacobian_increment is not None:
            self._central_differences()
            return
        of, wrt, seed, column, lo = self.jacobian
        values, m = self.run.values, wrt.n
        for j in range(m):
            seed[j] = 1.0
            self.instance.directional_derivative(of, wrt, seed, column)
            seed[j] = 0.0
            for i in range(of.n):
                values[lo + i * m + j] = column[i]

    def _central_differences(self) -> None:
        """``J_ij = (of_i(w + h_j e_j) - of_i(w - h_j e_j)) / (2 h_j)`` in the inputs `w`
        (eq. 56); the inputs are restored."""
        of, wrt, _, _, lo = self.jacobian
        values, m, steps = self.run.values, wrt.n, self.block.jacobian_increment
        wrt.get()
        w = wrt.array.copy()
        for j, h in enumerate(steps):
            wrt.array[j] = w[j] + h
            wrt.set()
            of.get()
            plus = of.array.copy()
            wrt.array[j] = w[j] - h
            wrt.set()
            of.get()
            wrt.array[j] = w[j]
            for i in range(of.n):
                values[lo + i * m + j] = (plus[i] - of.array[i]) / (2.0 * h)
        wrt.set()

    def free(self) -> None:
        """Free the FMU instance."""
        self.instance.free()
