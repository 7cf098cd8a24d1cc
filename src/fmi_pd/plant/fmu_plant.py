"""A :class:`~fmi_pd.design.plant.Plant` probed from a Model Exchange FMU (eq. 1).

For a point ``(t, y, dy)``, parameters ``p`` and disturbance ``d``, the FMU's continuous
states are set so that its mapped outputs equal ``(y, dy)``, the control inputs are set to
zero and ``ddy`` is read: that is ``f``. Column ``j`` of ``F`` is the directional derivative
of ``ddy`` along ``u_j`` where the FMU provides directional derivatives, else ``ddy`` at
``u = e_j`` minus ``f``. Both are exact for input-affine plants; the first probe checks that
``ddy`` is affine in ``u`` and warns when it is not.

Points at the states (``at_states=True``): the point's ``(y, dy)`` are then the FMU's
continuous states, the first and second half of the state vector in the FMU's order, set
directly; ``F`` and ``f`` are still those of the mapped outputs at those states. This is how a
design region over states is probed (the paper's joint box of eqs. 64-65 for workspace laws
whose outputs are the pose: the pose does not determine the joints, the joints determine
the pose).

Parameters are fixed in FMI 2.0: an instance is initialized again for each distinct ``p``.
``p`` holds the box parameters, then the values of the plant's ``variables``: further
parameters that a design region samples.

Two ways of probing, with the same results (to the Newton tolerance where the states are
found by Newton):

* ``probing="batched"`` (the default): all the points of a call are evaluated by one
  instance driven by the C loop of :class:`~fmi_pd.fmi.PointProbe` (re-initialized there when
  a point's parameters change); where the outputs are not states, Newton runs for all the
  points together, each from the FMU's start states (at the box centre), so that a point's
  result depends on the point alone, not on the points probed before it. Results can be
  kept in a :class:`~fmi_pd.plant.memo.ProbeMemo` (:attr:`FMUPlant.memo`) and asked again
  without probing.
* ``probing="pointwise"``: the probing before batching, point by point from Python, one
  instance per parameter vertex (a pool of instances), Newton starting where the
  instance's previous probe ended. Kept as the reference of the tests and of
  ``benchmarks/bench_design.py``.

The FMU is opened and initialized through :mod:`fmi_pd.fmi`'s session functions, one code
path for FMI 2.0 and 3.0; the binary is unzipped and loaded once per plant. Variables that
the C loop cannot address (elements of FMI 3.0 arrays) are probed pointwise.
"""

from __future__ import annotations

import ctypes
import warnings
from collections import OrderedDict
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np

from fmi_pd.design.boxes import ParameterBox, empty_box, parameter_box
from fmi_pd.design.plant import Plant
from fmi_pd.errors import InputError
from fmi_pd.fmi import (
    FMUBinaryBase,
    FMUInstanceBase,
    PointProbe,
    ValuesBuffer,
    derivative_names,
    find_element,
    initialize,
    load_binary,
    n_states,
    open_fmu,
    probe_supports,
    provides_directional_derivatives,
    read_archive,
    state_names,
)
from fmi_pd.plant.mapping import PlantMapping, check_mapping
from fmi_pd.plant.memo import ProbeMemo

__all__ = ["FMUPlant", "fmu_plant", "PROBING"]

#: The ways of probing (see the module docstring).
PROBING = ("batched", "pointwise")

_MAX_INSTANCES = 16
#: Up to this many points, :func:`_once_per_point` finds the distinct ones by a dictionary.
_FEW_POINTS = 64
#: Newton iterations from the start states before a point is declared unreachable.
_NEWTON_ITERATIONS = 50


class _ProbeKey(NamedTuple):
    """The points of a probe of F and f (their bytes) and the names read along."""

    y: bytes
    t: bytes
    dy: bytes
    p: bytes
    d: bytes
    names: tuple[str, ...]


class _LastProbe(NamedTuple):
    """The last probe of F and f (:meth:`FMUPlant._batch`): its points, and what it gave."""

    key: _ProbeKey
    F: np.ndarray
    f: np.ndarray
    along: np.ndarray  # the read-along values, (n, len(key.names))


class _Jacobian:
    """Memory that directional derivatives write a Jacobian into, one column per call.

    The matrix is column-major so that each column is contiguous: the ctypes array of column
    ``j`` is a view of it, and the FMU writes its results in place (no copy per column).
    """

    __slots__ = ("matrix", "columns")

    def __init__(self, n_unknowns: int, n_knowns: int) -> None:
        self.matrix = np.zeros((n_unknowns, n_knowns), order="F")
        self.columns = [(ctypes.c_double * n_unknowns).from_buffer(self.matrix[:, j])
                        for j in range(n_knowns)]


class _Instance:
    """One ME instance, initialised with fixed parameter values, in continuous-time mode.

    Making an instance prepares every buffer the probes pass to the FMU (states, derivatives,
    inputs, outputs, the value references of the directional derivatives); changing its
    parameters is cheap: :meth:`configure` resets it and initialises it again with new values.

    Attributes
    ----------
    fmu : FMUInstanceBase
    x, dx : ctypes arrays of c_double
        The continuous states (the start point of the next Newton iteration) and their
        derivatives; :attr:`x_array` and :attr:`dx_array` are numpy views of the same memory.
    """

    def __init__(self, plant: FMUPlant, p: tuple[float, ...], name: str) -> None:
        self.plant = plant
        fmu: FMUInstanceBase = open_fmu(plant.binary, "ME", name)
        self.fmu = fmu
        mapping, nx = plant.mapping, plant.nx
        self.x, self.dx = (ctypes.c_double * nx)(), (ctypes.c_double * nx)()
        self.x_array = np.ctypeslib.as_array(self.x)
        self.dx_array = np.ctypeslib.as_array(self.dx)
        self.u = fmu.real_values(mapping.u)
        self.d = fmu.real_values(mapping.d)
        self.z = fmu.real_values((*mapping.y, *mapping.dy))  # the outputs Newton matches
        self.compensation = fmu.real_values(plant._compensation)
        # Directional derivatives: one known at a time, seed 1 (a column of the Jacobian).
        self.states = [fmu.real_values([state]) for state in plant._state_names]
        self.inputs = [fmu.real_values([u]) for u in mapping.u]
        self.derivatives = fmu.real_values(plant._derivative_names)
        self.seed = (ctypes.c_double * 1)(1.0)
        self.jacobians = {self.z: _Jacobian(self.z.n, nx),
                          self.derivatives: _Jacobian(nx, mapping.r)}
        # d(y, dy)/dx where it was last computed: (the states as bytes, the context, the
        # matrix). The context counts the changes of time and d (and of the parameters), so
        # that a matrix is known to belong to the current one (FMUPlant._output_jacobian).
        self.map_at: tuple[bytes, int, np.ndarray] | None = None
        self.context, self.context_key = 0, None
        self.outputs: dict[tuple[str, ...], ValuesBuffer] = {}  # for FMUPlant.outputs_at
        self._initialised = False
        self.configure(p)

    def configure(self, p: tuple[float, ...]) -> None:
        """(Re-)initialise with the parameters `p` of the plant's box."""
        plant, fmu = self.plant, self.fmu
        if self._initialised:
            fmu.reset()
        values = {**plant.mapping.parameters,
                  **dict(zip((*plant.box.names, *plant.variables), p))}
        initialize(fmu, 0.0, {name: values[name] for name in plant._parameter_names
                              if name in values})
        self.x_array[:] = fmu.get_continuous_states()  # Newton starts from the start states
        self.start = self.x_array.copy()
        self.map_at, self.context_key = None, None  # new parameters: nothing computed holds
        self.context += 1
        self._initialised = True

    def output_values(self, names: tuple[str, ...]) -> ValuesBuffer:
        """The prepared buffer of the variables `names` (made on first use)."""
        buffer = self.outputs.get(names)
        if buffer is None:
            buffer = self.outputs[names] = self.fmu.real_values(names)
        return buffer

    def close(self) -> None:
        """Terminate and free the FMU instance."""
        try:
            self.fmu.terminate()
        finally:
            self.fmu.free()


class _Batched:
    """The batched probing of a plant: one instance, evaluated at all the points of a call by
    the C loop of :class:`~fmi_pd.fmi.PointProbe`.

    The instance is initialized with the run's parameters and the box centre; the loop
    re-initializes it whenever a point's parameters differ from the last ones set. Its start
    states are where every Newton iteration starts (:attr:`start`).
    """

    def __init__(self, plant: FMUPlant) -> None:
        self.plant = plant
        names = plant._parameter_names
        varying = (*plant.box.names, *plant.variables)
        nominal = {**plant.mapping.parameters, **dict(zip(plant.box.names, plant.box.center))}
        fmu: FMUInstanceBase = open_fmu(plant.binary, "ME", "probe")
        self.fmu = fmu
        try:
            initialize(fmu, 0.0, {n: nominal[n] for n in names if n in nominal})
            self.start = fmu.get_continuous_states()
        except BaseException:
            fmu.free()
            raise
        # p's columns go to the varying parameters; the others hold the run's values
        self.base = np.array([float(nominal.get(n, np.nan)) for n in names])
        self.columns = [names.index(n) for n in varying]
        mapping = plant.mapping
        self.inputs = (*mapping.d, *mapping.u)
        self.probe = PointProbe(fmu, parameters=names, parameter_values=self.base,
                                inputs=self.inputs)
        self.z = (*mapping.y, *mapping.dy)  # the outputs Newton matches

    def parameters(self, p: np.ndarray) -> np.ndarray:
        """The values of the plant's parameters at points with box and variable values `p`."""
        values = np.repeat(self.base[None], len(p), axis=0)
        values[:, self.columns] = p
        return values

    def evaluate(self, t, x, d, p, u=None, **what):
        """One call of the loop at the points (``u = 0`` unless given)."""
        n = len(t)
        if u is None:
            u = np.zeros((n, self.plant.r))
        return self.probe.evaluate(n, t=t, states=x, parameters=self.parameters(p),
                                   inputs=np.concatenate([d, u], axis=1), **what)

    def close(self) -> None:
        try:
            self.fmu.terminate()
        finally:
            self.fmu.free()


class FMUPlant(Plant):
    """eq. 1 of a Model Exchange FMU, for the design code. Use :func:`fmu_plant`.

    Attributes
    ----------
    binary : FMUBinaryBase
        The unzipped FMU and its loaded library, shared by every instance; :meth:`close`
        frees them.
    md : fmpy.model_description.ModelDescription
        The FMU's model description.
    """

    def __init__(self, fmu: str | Path, mapping: PlantMapping,
                 disturbance: ParameterBox | None = None,
                 compensation: tuple[str, ...] = (), *, at_states: bool = False,
                 variables: Sequence[str] = (), probing: str = "batched") -> None:
        if probing not in PROBING:
            raise InputError(f"probing: must be one of {', '.join(PROBING)}, got {probing!r}")
        self._instances: OrderedDict[tuple[float, ...], _Instance] = OrderedDict()
        self._batched: _Batched | None = None
        read_archive(fmu).require_binary("ModelExchange")
        self.binary: FMUBinaryBase = load_binary(fmu)  # unzipped once, for every instance
        try:
            self._describe(fmu, mapping, disturbance, tuple(compensation))
            self._take_points(bool(at_states), tuple(variables))
        except BaseException:
            self.binary.close()
            raise
        names = (*self._parameter_names, *mapping.d, *mapping.u, *mapping.y, *mapping.dy,
                 *self._compensation, *self._state_names, *self._derivative_names)
        #: How this plant probes: "batched" unless asked otherwise or a variable is one the
        #: C loop cannot address (see the module docstring).
        self.probing = probing if probe_supports(self.binary, names) else "pointwise"
        #: Probe results kept by point (None: none kept), see :class:`ProbeMemo`.
        self.memo: ProbeMemo | None = None
        #: The points evaluated on the FMU so far (not those the memo answered).
        self.probed = 0
        #: Variables read in every batched probe of F and f, at its states (the Jacobian of a
        #: ``g J^T`` gain): :meth:`outputs_along` gives them without a second probe.
        self.read_along: tuple[str, ...] = ()

    def _take_points(self, at_states: bool, variables: tuple[str, ...]) -> None:
        """How points are set: at the states or the outputs; which parameters follow ``p``."""
        self.at_states = at_states
        by_name = {v.name: v for v in self.md.modelVariables}
        for name in variables:
            variable = by_name.get(name)
            if variable is None or variable.causality != "parameter":
                raise InputError(f"{self.mapping.where}: {name!r} is not a parameter of "
                                 f"{self.name}: it cannot be a variable of the plant's points")
            if name in self.box.names:
                raise InputError(f"{self.mapping.where} uncertain: {name!r} is in the box; it "
                                 f"cannot also be a sampled variable")
        self.variables = variables
        self._parameter_names = list({**dict.fromkeys(self._parameter_names),
                                      **dict.fromkeys(variables)})

    def _describe(self, fmu: str | Path, mapping: PlantMapping,
                  disturbance: ParameterBox | None, compensation: tuple[str, ...]) -> None:
        """Check `mapping` against the model description and keep what the probes need."""
        self.md = self.binary.model_description
        check_mapping(mapping, self.md)
        self.mapping = mapping
        self.name = self.md.modelName
        self.m, self.r = mapping.m, mapping.r
        self.box = parameter_box(dict(mapping.uncertain)) if mapping.uncertain else empty_box()
        self.disturbance = disturbance or empty_box()
        if self.disturbance.mu != len(mapping.d):
            raise InputError(f"{mapping.where} d: {len(mapping.d)} disturbance inputs, but the "
                             f"disturbance box has {self.disturbance.mu}")
        for key in ("u", "d"):  # the probes set them anywhere in continuous-time mode
            for name in getattr(mapping, key):
                if find_element(self.md, name).variability == "discrete":
                    raise InputError(f"{mapping.where} {key}: {name!r} is a discrete input: the "
                                     f"design probes the plant with it changed in "
                                     f"continuous-time mode, where Model Exchange lets only "
                                     f"continuous inputs change")
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.nx = n_states(self.md)  # counted by the dimensions of array states
        if self.nx != 2 * self.m:
            raise InputError(f"{fmu}: {self.nx} continuous states, but eq. 1 with m = {self.m} "
                             f"outputs needs 2m = {2 * self.m} (y and dy): F and f cannot be probed")
        self._state_names = state_names(self.md)
        self.state_names = tuple(self._state_names)
        self._derivative_names = derivative_names(self.md)
        index = {name: i for i, name in enumerate(self._state_names)}
        # y and dy are states (our plants) or outputs of the states (e.g. phiA = phi_rel + phi0)
        self._direct = all(n in index for n in (*mapping.y, *mapping.dy))
        if self._direct:
            self._y_index = [index[n] for n in mapping.y]
            self._dy_index = [index[n] for n in mapping.dy]
            self._z_index = self._y_index + self._dy_index
            self._dy_rows = np.eye(self.nx)[self._dy_index]  # d dy / d x
        self._directional = provides_directional_derivatives(fmu, "ModelExchange")
        if compensation and len(compensation) != self.r:
            raise InputError(f"{mapping.where}: {len(compensation)} compensation outputs for "
                             f"r = {self.r} inputs")
        self._compensation = compensation
        # the parameters each instance sets: the run's values, then the box (in dict order)
        self._parameter_names = list({**mapping.parameters, **dict.fromkeys(self.box.names)})
        self._u_zero = np.zeros(self.r)
        self._u_unit = np.eye(self.r)
        self.unzipped = self.binary.unzip_dir
        self._affinity_checked = False
        self._last: _LastProbe | None = None
        self._last_outputs: tuple | None = None
        self._linear_map: np.ndarray | None = None  # d(y, dy)/dx when it is constant
        self._map_tested = False

    # -- instances -------------------------------------------------------------------
    @staticmethod
    def _key(p: np.ndarray) -> tuple[float, ...]:
        return tuple(np.asarray(p, dtype=float).ravel().tolist())

    def _instance(self, p: np.ndarray) -> _Instance:
        key = self._key(p)
        instance = self._instances.get(key)
        if instance is not None:
            self._instances.move_to_end(key)
            return instance
        if len(self._instances) >= _MAX_INSTANCES:  # reuse the least recently used one
            _, instance = self._instances.popitem(last=False)
            instance.configure(key)
        else:
            instance = _Instance(self, key, f"probe{len(self._instances)}")
        self._instances[key] = instance
        return instance

    def start_states(self, p: np.ndarray | None = None) -> np.ndarray:
        """The continuous states the FMU starts with (after initialisation with the run's
        parameters and `p`, the box centre by default), in the order of :attr:`state_names`."""
        p = self.box.center if p is None else np.asarray(p, dtype=float)

        def compute(_) -> np.ndarray:
            if self.probing == "batched" and np.array_equal(p, self.box.center):
                return self._prober().start[None, :].copy()
            return self._instance(p).start[None, :].copy()

        return self._remembered("start", p[None, :], self.nx, compute)[0]

    def close(self) -> None:
        """Free every FMU instance, unload the library and remove the extracted files.

        Idempotent; the plant cannot probe afterwards.
        """
        try:
            while self._instances:
                self._instances.popitem(last=False)[1].close()
            if self._batched is not None:
                batched, self._batched = self._batched, None
                batched.close()
        finally:
            binary = getattr(self, "binary", None)
            if binary is not None:
                binary.close()

    def __del__(self) -> None:  # pragma: no cover - best effort at interpreter exit
        try:
            self.close()
        except Exception:
            pass

    # -- probing ---------------------------------------------------------------------
    def _directional_jacobian(self, inst: _Instance, unknowns: ValuesBuffer,
                              knowns: Sequence[ValuesBuffer]) -> np.ndarray:
        """d unknowns / d knowns at the instance's point: one directional derivative per
        known (a one-variable buffer), seed 1, written straight into the instance's
        workspace for `unknowns`; returned as a new (row-major) array."""
        work = inst.jacobians[unknowns]
        directional_derivative, seed = inst.fmu.directional_derivative, inst.seed
        for known, column in zip(knowns, work.columns):
            directional_derivative(unknowns, known, seed, column)
        return np.array(work.matrix, order="C")

    def _state_jacobian(self, inst: _Instance) -> np.ndarray:
        """d(y, dy)/dx at the instance's current point: directional derivatives, else
        forward differences in the states."""
        if self._directional:
            return self._directional_jacobian(inst, inst.z, inst.states)
        fmu, z, x = inst.fmu, inst.z, inst.x_array
        z.get()
        base = z.array.copy()
        jacobian = np.empty((z.n, self.nx))
        for i in range(self.nx):
            step = 1e-7 * max(1.0, abs(float(x[i])))
            x[i] += step
            fmu.set_continuous_states(inst.x)
            z.get()
            jacobian[:, i] = (z.array - base) / step
            x[i] -= step
            fmu.set_continuous_states(inst.x)
        return jacobian

    def _output_jacobian(self, inst: _Instance, steer: bool = False) -> np.ndarray:
        """d(y, dy)/dx at the current point; computed once when the map is linear.

        Outputs of third-party FMUs are often the states up to sign and offset (phiA =
        phi_rel + phi0): then the Jacobian is the same everywhere, which the first call
        tests at a second, shifted point.

        Otherwise each instance keeps the last one it computed, with the states and the
        context (time, disturbance) it was computed at. It is reused at the same states in the
        same context (Newton's last step, ``ddy`` and ``F`` share it) and, with `steer`, at the
        same states in any context: a Newton step only needs a Jacobian to steer by, and a
        probe's Newton iteration starts where the instance's previous probe ended, whose
        Jacobian is at hand (``ddy`` and ``F`` themselves always use one of their own context).
        """
        if self._linear_map is not None:
            return self._linear_map
        point = inst.x_array.tobytes()
        known = inst.map_at
        if known is not None and known[0] == point and (steer or known[1] == inst.context):
            return known[2]
        C = self._state_jacobian(inst)
        inst.map_at = (point, inst.context, C)
        if not self._map_tested:
            self._map_tested = True
            x = inst.x_array
            saved = x.copy()
            x[:] = saved + 0.37 * np.arange(1, self.nx + 1)
            inst.fmu.set_continuous_states(inst.x)
            shifted = self._state_jacobian(inst)
            x[:] = saved
            inst.fmu.set_continuous_states(inst.x)
            if np.allclose(C, shifted, rtol=1e-10, atol=1e-12):
                self._linear_map = C
        return C

    def _set_point(self, inst: _Instance, y, dy) -> None:
        """Set the states so that the mapped outputs are (y, dy): directly, or by Newton; or,
        at states, set the states (y, dy) themselves."""
        fmu, x = inst.fmu, inst.x_array
        if self.at_states:
            x[:] = np.concatenate([y, dy])
            fmu.set_continuous_states(inst.x)
            return
        if self._direct:
            x[self._z_index] = np.concatenate([y, dy])
            fmu.set_continuous_states(inst.x)
            return
        target = np.concatenate([y, dy]).astype(float)
        tolerance = 1e-12 * (1.0 + np.abs(target).max())
        z = inst.z
        for _ in range(20):
            fmu.set_continuous_states(inst.x)
            z.get()
            residual = target - z.array
            if np.abs(residual).max() <= tolerance:
                return
            try:
                step = np.linalg.solve(self._output_jacobian(inst, steer=True), residual)
            except np.linalg.LinAlgError:
                raise InputError(f"{self.name}: the outputs y, dy do not determine the states "
                                 f"near y = {y}, dy = {dy} (singular d(y, dy)/dx)") from None
            x += step
        raise InputError(f"{self.name}: no states give y = {y}, dy = {dy} (Newton did not converge)")

    def _place(self, inst: _Instance, t: float, y, dy, d, u) -> None:
        """Put the instance at time `t`, inputs `d`, `u` and the states of outputs (y, dy)."""
        t = float(t)
        inst.fmu.set_time(t)
        if inst.d.n:
            inst.d.array[:] = d
            inst.d.set()
        context = (t, inst.d.array.tobytes())
        if context != inst.context_key:
            inst.context_key = context
            inst.context += 1
        inst.u.array[:] = u
        inst.u.set()
        self._set_point(inst, y, dy)

    def _ddy(self, inst: _Instance, t: float, y, dy, d, u) -> np.ndarray:
        self._place(inst, t, y, dy, d, u)
        inst.fmu.get_derivatives(inst.dx)
        if self._direct:
            return inst.dx_array[self._dy_index]  # a copy (index list)
        return self._output_jacobian(inst)[self.m:] @ inst.dx_array

    def _probe(self, inst: _Instance, t, y, dy, d) -> tuple[np.ndarray, np.ndarray]:
        """``(F, f)`` at a point, with the instance of its parameters (``f`` uncompensated).

        Called straight from the public methods, so that the affinity warning points at
        their caller (``stacklevel``).
        """
        zero = self._u_zero
        f = self._ddy(inst, t, y, dy, d, zero)
        F = np.empty((self.m, self.r))
        if self._directional:
            # d ddy / d u_j = (d dy / d x) (d x' / d u_j): exact for an input-affine plant
            dx_du = self._directional_jacobian(inst, inst.derivatives, inst.inputs)
            dz_dx = self._dy_rows if self._direct else self._output_jacobian(inst)[self.m:]
            F[:] = dz_dx @ dx_du
        else:
            for j in range(self.r):
                F[:, j] = self._ddy(inst, t, y, dy, d, self._u_unit[j]) - f
        if not self._affinity_checked:
            self._affinity_checked = True
            for j in range(self.r):
                twice = self._ddy(inst, t, y, dy, d, 2.0 * self._u_unit[j]) - f
                if not np.allclose(twice, 2.0 * F[:, j], rtol=1e-6, atol=1e-9):
                    warnings.warn(f"{self.name}: ddy is not affine in {self.mapping.u[j]!r} "
                                  f"(eq. 1 assumes y'' = F u + f); F is its local slope at u = 0",
                                  stacklevel=3)
            self._ddy(inst, t, y, dy, d, zero)
        return F, f

    def _compensated(self, inst: _Instance, F: np.ndarray, f: np.ndarray) -> np.ndarray:
        """f, plus F u_c when the controller adds plant outputs u_c (gravity, law 70); the
        instance is still at the probed point."""
        if not self._compensation:
            return f
        values = inst.compensation
        values.get()
        return f + F @ values.array

    # -- batched probing -----------------------------------------------------------
    def _prober(self) -> _Batched:
        if self._batched is None:
            self._batched = _Batched(self)
        return self._batched

    def _outputs_and_map(self, b: _Batched, t, x, d, p) -> tuple[np.ndarray, np.ndarray]:
        """``(y, dy)`` and ``d(y, dy)/dx`` at the states `x`: directional derivatives, else
        forward differences in the states (as the pointwise probe takes them)."""
        n, nx = len(t), self.nx
        if self._linear_map is not None:
            z = b.evaluate(t, x, d, p, outputs=b.z).outputs
            return z, np.broadcast_to(self._linear_map, (n, *self._linear_map.shape))
        if self._directional:
            ev = b.evaluate(t, x, d, p, outputs=b.z, jacobians=[(b.z, self._state_names)])
            return ev.outputs, ev.jacobians[0]
        steps = 1e-7 * np.maximum(1.0, np.abs(x))
        shifted = np.repeat(x[:, None, :], nx + 1, axis=1)  # the point, then one per state
        shifted[:, 1:, :] += steps[:, None, :] * np.eye(nx)
        z = b.evaluate(np.repeat(t, nx + 1), shifted.reshape(-1, nx), np.repeat(d, nx + 1, 0),
                       np.repeat(p, nx + 1, 0), outputs=b.z).outputs.reshape(n, nx + 1, -1)
        return z[:, 0], np.swapaxes(z[:, 1:] - z[:, :1], 1, 2) / steps[:, None, :]

    def _test_map(self, b: _Batched, t, x, d, p) -> None:
        """Once: whether ``d(y, dy)/dx`` is the same everywhere (outputs that are the states up
        to sign and offset, as in third-party FMUs: phiA = phi_rel + phi0), tested at the
        first point and at a second, shifted one; then it is computed only once."""
        if self._map_tested:
            return
        self._map_tested = True
        points = np.concatenate([x[:1], x[:1] + 0.37 * np.arange(1, self.nx + 1)])
        _, C = self._outputs_and_map(b, np.repeat(t[:1], 2), points, np.repeat(d[:1], 2, 0),
                                     np.repeat(p[:1], 2, 0))
        if np.allclose(C[0], C[1], rtol=1e-10, atol=1e-12):
            self._linear_map = np.array(C[0])

    def _newton(self, b: _Batched, t, target, d, p) -> tuple[np.ndarray, np.ndarray]:
        """The states whose outputs ``(y, dy)`` are `target`, and ``d(y, dy)/dx`` there.

        Newton for all the points together, each from the start states :attr:`_Batched.start`:
        a point's states depend on the point alone, not on the order of the points. The
        first iteration is at the start states for every point, so it is evaluated once per
        distinct ``(t, d, p)`` (the Jacobian of ``g J^T`` asks all its points at one).
        """
        n, m = len(t), self.m
        x = np.repeat(b.start[None], n, axis=0)
        self._test_map(b, t, x, d, p)
        tolerance = 1e-12 * (1.0 + np.abs(target).max(axis=1))
        C = np.empty((n, 2 * m, self.nx))
        todo = np.arange(n)

        def at_start(rows: np.ndarray) -> np.ndarray:
            z, C_start = self._outputs_and_map(b, t[rows], x[rows], d[rows], p[rows])
            return np.concatenate([z, C_start.reshape(len(rows), -1)], axis=1)

        start = _once_per_point(np.concatenate([t[:, None], d, p], axis=1), at_start)
        for iteration in range(_NEWTON_ITERATIONS):
            if iteration == 0:
                z, C_todo = start[:, : 2 * m], start[:, 2 * m:].reshape(n, 2 * m, self.nx)
            else:
                z, C_todo = self._outputs_and_map(b, t[todo], x[todo], d[todo], p[todo])
            residual = target[todo] - z
            done = np.abs(residual).max(axis=1) <= tolerance[todo]
            C[todo[done]] = C_todo[done]
            todo, C_todo, residual = todo[~done], C_todo[~done], residual[~done]
            if not todo.size:
                return x, C
            try:
                x[todo] += np.linalg.solve(C_todo, residual[:, :, None])[:, :, 0]
            except np.linalg.LinAlgError:
                singular = next(i for i, Ci in zip(todo, C_todo)
                                if np.linalg.matrix_rank(Ci) < len(Ci))
                raise InputError(f"{self.name}: the outputs y, dy do not determine the states "
                                 f"near y = {target[singular, :m]}, dy = "
                                 f"{target[singular, m:]} (singular d(y, dy)/dx)") from None
        i = todo[0]
        raise InputError(f"{self.name}: no states give y = {target[i, :m]}, dy = "
                         f"{target[i, m:]} (Newton did not converge)")

    def _probe_many(self, t, y, dy, d, p,
                    names: tuple[str, ...] = ()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(F, f, outputs)`` at `n` points: ``f`` compensated, `outputs` the variables
        `names` there (``u = 0``)."""
        b = self._prober()
        n, m, r = len(t), self.m, self.r
        self.probed += n
        C = None
        if self.at_states:
            x = np.concatenate([y, dy], axis=1)
        elif self._direct:
            x = np.zeros((n, self.nx))
            x[:, self._z_index] = np.concatenate([y, dy], axis=1)
        else:
            x, C = self._newton(b, t, np.concatenate([y, dy], axis=1), d, p)
        if not self._direct and C is None:  # at the states, outputs of the states
            self._test_map(b, t, x, d, p)
            C = self._outputs_and_map(b, t, x, d, p)[1]
        dz = self._dy_rows if self._direct else C[:, m:, :]  # d dy / d x

        def ddy(dx: np.ndarray) -> np.ndarray:
            return dx[:, self._dy_index] if self._direct else _times(dz, dx)

        jacobians = [(self._derivative_names, self.mapping.u)] if self._directional else []
        ev = b.evaluate(t, x, d, p, derivatives=True, outputs=(*self._compensation, *names),
                        jacobians=jacobians)
        f = ddy(ev.derivatives)
        if self._directional:  # d ddy / d u_j = (d dy / d x) (d x' / d u_j)
            F = dz @ ev.jacobians[0]
        else:
            F = np.empty((n, m, r))
            for j in range(r):
                unit = np.zeros((n, r))
                unit[:, j] = 1.0
                F[:, :, j] = ddy(b.evaluate(t, x, d, p, u=unit, derivatives=True).derivatives) - f
        if not self._affinity_checked:
            self._check_affinity(b, (t[:1], x[:1], d[:1], p[:1]), ddy, F[0], f[0])
        values = ev.outputs if ev.outputs is not None else np.zeros((n, 0))
        k = len(self._compensation)
        if k:  # f plus F u_c when the controller adds plant outputs u_c (gravity, law 70)
            f = f + _times(F, values[:, :k])
        return F, f, values[:, k:]

    def _check_affinity(self, b: _Batched, point, ddy, F: np.ndarray, f: np.ndarray) -> None:
        """Once: ``ddy`` at ``u = 2 e_j`` is ``f + 2 F e_j`` (eq. 1 is affine in ``u``)."""
        self._affinity_checked = True
        t, x, d, p = point
        for j in range(self.r):
            twice = np.zeros((1, self.r))
            twice[0, j] = 2.0
            value = ddy(b.evaluate(t, x, d, p, u=twice, derivatives=True).derivatives)[0] - f
            if not np.allclose(value, 2.0 * F[:, j], rtol=1e-6, atol=1e-9):
                warnings.warn(f"{self.name}: ddy is not affine in {self.mapping.u[j]!r} "
                              f"(eq. 1 assumes y'' = F u + f); F is its local slope at u = 0",
                              stacklevel=6)

    # -- what the design asks ----------------------------------------------------------
    def _remembered(self, kind: str, keys: np.ndarray, width: int, compute) -> np.ndarray:
        """``compute(rows)`` (a ``(len(rows), width)`` array) at the points `keys`, except
        the rows the memo holds; batched, once per distinct point (:func:`_once_per_point`;
        the pointwise probing is kept as it was, point after point)."""
        if self.probing != "batched":
            return compute(np.arange(len(keys)))
        if self.memo is None:
            return _once_per_point(keys, compute)
        known, values = self.memo.lookup(kind, keys, width)
        missing = np.flatnonzero(~known)
        if missing.size:
            values[missing] = _once_per_point(keys[missing], lambda rows: compute(missing[rows]))
            self.memo.store(kind, keys[missing], values[missing])
        return values

    # The design code asks F_many and f_many at the same points one after the other: one
    # probe gives both, so the last batch is kept.
    def _batch(self, t, y, dy, d, p) -> tuple[np.ndarray, np.ndarray]:
        t, y, dy, d, p = _points(len(t), t, y, dy, d, p)
        along = self.read_along if self.probing == "batched" else ()
        key = _ProbeKey(y.tobytes(), t.tobytes(), dy.tobytes(), p.tobytes(), d.tobytes(), along)
        if self._last is not None and self._last.key == key:
            return self._last.F, self._last.f
        m, r = self.m, self.r

        def compute(rows: np.ndarray) -> np.ndarray:
            if self.probing == "batched":
                F, f, out = self._probe_many(t[rows], y[rows], dy[rows], d[rows], p[rows],
                                             along)
            else:
                F, f = self._pointwise(t[rows], y[rows], dy[rows], d[rows], p[rows])
                out = np.zeros((len(rows), 0))
            return np.concatenate([F.reshape(len(rows), m * r), f, out], axis=1)

        kind = "F f" + "".join(f" {name}" for name in along)
        values = self._remembered(kind, np.concatenate([t[:, None], y, dy, d, p], axis=1),
                                  m * r + m + len(along), compute)
        self._last = _LastProbe(key, values[:, : m * r].reshape(-1, m, r),
                                values[:, m * r : m * r + m], values[:, m * r + m :])
        return self._last.F, self._last.f

    def outputs_along(self, y: np.ndarray, names: Sequence[str]) -> np.ndarray | None:
        """The :attr:`read_along` variables `names` read by the last probe of F and f, if
        its points had these `y` (else None), shape ``(n, len(names))``.

        They are read at that probe's states, parameters and disturbances: for a Jacobian
        ``J(y)`` of the configuration, the same as at any other point with these ``y``, and
        what the simulated law reads from the plant. It spares the Newton from ``y`` to the
        states that a separate :meth:`outputs_many` would run again.
        """
        names = tuple(names)
        if self._last is None or not names or names != self._last.key.names:
            return None
        if np.ascontiguousarray(y, dtype=float).tobytes() != self._last.key.y:
            return None
        return self._last.along

    def _pointwise(self, t, y, dy, d, p) -> tuple[np.ndarray, np.ndarray]:
        """``(F, f)`` point by point (the reference of the batched probing)."""
        F = np.zeros((len(t), self.m, self.r))
        f = np.zeros((len(t), self.m))
        self.probed += len(t)
        for i in range(len(t)):  # compensate right after each probe, at its point
            inst = self._instance(p[i])
            F_i, f_i = self._probe(inst, t[i], y[i], dy[i], d[i])
            F[i], f[i] = F_i, self._compensated(inst, F_i, f_i)
        return F, f

    def _default_d(self, n: int) -> np.ndarray:
        d = self.disturbance.center if self.disturbance.mu else np.zeros(0)
        return np.repeat(d[None], n, axis=0)

    def F_many(self, t, y, dy, p) -> np.ndarray:
        return self._batch(t, y, dy, self._default_d(len(t)), p)[0]

    def f_many(self, t, y, dy, d, p) -> np.ndarray:
        return self._batch(t, y, dy, d, p)[1]

    def outputs_many(self, t: np.ndarray, y: np.ndarray, dy: np.ndarray, p: np.ndarray,
                     names: Sequence[str]) -> np.ndarray:
        """The FMU's variables `names` at `n` points ``(t, y, dy)`` with parameters `p`,
        shape ``(n, len(names))``.

        The inputs are ``u = 0`` and ``d`` at the centre of its box.
        """
        names = tuple(names)
        n = len(t)
        t, y, dy, d, p = _points(n, t, y, dy, self._default_d(n), p)
        key = (names, t.tobytes(), y.tobytes(), dy.tobytes(), p.tobytes())
        if self._last_outputs is not None and self._last_outputs[0] == key:
            return self._last_outputs[1]

        def compute(rows: np.ndarray) -> np.ndarray:
            if self.probing == "batched":
                return self._outputs_many(t[rows], y[rows], dy[rows], d[rows], p[rows], names)
            self.probed += len(rows)
            return np.array([self._outputs_at(t[i], y[i], dy[i], d[i], p[i], names)
                             for i in rows]).reshape(len(rows), len(names))

        values = self._remembered("outputs " + " ".join(names),
                                  np.concatenate([t[:, None], y, dy, p], axis=1), len(names),
                                  compute)
        self._last_outputs = (key, values)
        return values

    def _outputs_many(self, t, y, dy, d, p, names: tuple[str, ...]) -> np.ndarray:
        """Batched :meth:`outputs_many`: only the outputs are read (no derivatives)."""
        b = self._prober()
        self.probed += len(t)
        if self.at_states:
            x = np.concatenate([y, dy], axis=1)
        elif self._direct:
            x = np.zeros((len(t), self.nx))
            x[:, self._z_index] = np.concatenate([y, dy], axis=1)
        else:
            x = self._newton(b, t, np.concatenate([y, dy], axis=1), d, p)[0]
        return b.evaluate(t, x, d, p, outputs=names).outputs

    def _outputs_at(self, t, y, dy, d, p, names: tuple[str, ...]) -> np.ndarray:
        """:meth:`outputs_many` at one point, pointwise: only the outputs are read, so neither
        the derivatives nor ``d(y, dy)/dx`` at the point are computed."""
        inst = self._instance(p)
        self._place(inst, t, y, dy, d, self._u_zero)
        values = inst.output_values(tuple(names))
        values.get()
        return values.array.copy()

    def outputs_at(self, t: float, y: np.ndarray, dy: np.ndarray, p: np.ndarray,
                   names: tuple[str, ...]) -> np.ndarray:
        """:meth:`outputs_many` at one point ``(t, y, dy)``, shape ``(len(names),)``."""
        return self.outputs_many(np.array([float(t)]), np.reshape(y, (1, -1)),
                                 np.reshape(dy, (1, -1)), np.reshape(p, (1, -1)), names)[0]

    def F(self, t: float, y: np.ndarray, dy: np.ndarray, p: np.ndarray) -> np.ndarray:
        return self.F_many(np.array([float(t)]), np.reshape(y, (1, -1)), np.reshape(dy, (1, -1)),
                           np.reshape(p, (1, -1)))[0]

    def f(self, t: float, y: np.ndarray, dy: np.ndarray, d: np.ndarray, p: np.ndarray) -> np.ndarray:
        return self.f_many(np.array([float(t)]), np.reshape(y, (1, -1)), np.reshape(dy, (1, -1)),
                           np.reshape(d, (1, -1)), np.reshape(p, (1, -1)))[0]


def _points(n: int, t, y, dy, d, p) -> tuple[np.ndarray, ...]:
    """The arrays of `n` points as C-contiguous float arrays: ``t (n,)``, the others
    ``(n, k)``."""
    def rows(a) -> np.ndarray:
        a = np.ascontiguousarray(a, dtype=float)
        return a.reshape(n, a.size // n if n else 0)

    return (np.ascontiguousarray(t, dtype=float).reshape(n), *map(rows, (y, dy, d, p)))


def _once_per_point(keys: np.ndarray, compute) -> np.ndarray:
    """``compute(rows)`` at the rows of `keys`, each distinct row (bit for bit) computed once.

    The design asks the same point several times in one call: a finite-difference gradient of
    the majorant (eq. 51) steps in the direction, the time and the parameters, and the
    Jacobian of a ``g J^T`` gain depends on ``y`` alone, which most of those steps leave
    unchanged. A point's result depends on the point alone, so computing it once changes
    nothing but the time.
    """
    keys = np.ascontiguousarray(keys, dtype=float)
    if len(keys) < 2:
        return compute(np.arange(len(keys)))
    if len(keys) <= _FEW_POINTS:  # a dictionary is quicker than a sort for a few rows
        seen: dict[bytes, int] = {}  # a row's bytes -> its number among the distinct rows
        first, inverse = [], []
        for i, row in enumerate(keys):
            number = seen.setdefault(row.tobytes(), len(seen))
            if number == len(first):
                first.append(i)
            inverse.append(number)
        if len(first) == len(keys):
            return compute(np.arange(len(keys)))
        return compute(np.array(first))[np.array(inverse)]
    rows = keys.view(np.dtype((np.void, keys.itemsize * keys.shape[1]))).ravel()
    _, first, inverse = np.unique(rows, return_index=True, return_inverse=True)
    if len(first) == len(keys):
        return compute(np.arange(len(keys)))
    return compute(first)[inverse.ravel()]


def _times(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Batched ``A @ x`` for ``A (n, i, j)`` (or one ``(i, j)``) and ``x (n, j)``."""
    return (A @ x[:, :, None])[:, :, 0]


def fmu_plant(fmu: str | Path, mapping: PlantMapping,
              disturbance: ParameterBox | None = None,
              compensation: tuple[str, ...] = (), *, at_states: bool = False,
              variables: Sequence[str] = (), probing: str = "batched") -> FMUPlant:
    """The plant of eq. 1 probed from a Model Exchange FMU under a :class:`PlantMapping`.

    Parameters
    ----------
    fmu : str or Path
        The FMU file (resolve built-in plant names with :func:`fmi_pd.build.resolve_fmu`).
    mapping : PlantMapping
        Which inputs are ``u`` and ``d``, which states are ``y`` and ``dy``, and the box of
        the uncertain parameters ``p`` (in the mapping's order).
    disturbance : ParameterBox, optional
        The box of ``d`` (one range per disturbance input).
    compensation : tuple of str, optional
        FMU outputs added to ``u`` by the controller (``u_c``, e.g. the robot's gravity
        torques ``ug1..3``, law 70): ``f`` then includes ``F u_c``.
    at_states : bool
        Points at the states: ``(y, dy)`` of a point are the FMU's continuous states (the two
        halves of the state vector, in the order of :attr:`FMUPlant.state_names`), set
        directly; ``F`` and ``f`` remain those of the mapped outputs (see the module docstring).
    variables : sequence of str, optional
        Parameters (not in the box) whose values follow the box parameters in ``p``: a design
        region samples them.
    probing : {"batched", "pointwise"}
        How the points are evaluated (see the module docstring): all the points of a call by
        one C loop, or one by one from Python (the reference of tests and benchmarks).

    Returns
    -------
    FMUPlant
        Call :meth:`FMUPlant.close` when done: it frees the instances, the loaded library
        and the unzipped files.
    """
    return FMUPlant(fmu, mapping, disturbance, compensation, at_states=at_states,
                    variables=variables, probing=probing)
