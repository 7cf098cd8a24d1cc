"""The exported controller FMU computes what the Python blocks compute (eqs. 18, 19).

Each generated FMU is driven open-loop with fmpy over a recorded input sequence, following
the Jacobi convention of :mod:`fmi_pd.export.controller` (inputs ``w_n`` set, ``doStep(t_n,
h)``, outputs read at ``t_{n+1}``), and its outputs are held against the Python blocks
(:class:`~fmi_pd.blocks.pd.PDLaw` with the design's gain forms,
:class:`~fmi_pd.blocks.actuators.PWM`, :class:`~fmi_pd.blocks.actuators.DCMotor`) and
references (:func:`fmi_pd.scenario.factories.make_reference`,
:func:`fmi_pd.design.references.bessel_reference`) evaluated on the same inputs; the DC
motor's state is integrated by an RK4 written here, as the master integrates the block.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from helpers.fmi_harness import open_fmu  # fmpy with a recording logger

from fmi_pd.blocks.actuators import PWM, DCMotor
from fmi_pd.blocks.pd import PDLaw
from fmi_pd.build import load_declaration
from fmi_pd.design import (
    constant_form,
    diagonal_form,
    identity_form,
    jacobian_inverse_form,
    jacobian_transpose_form,
)
from fmi_pd.design.references import bessel_reference
from fmi_pd.errors import CompilerNotFoundError, InputError
from fmi_pd.export.controller import (
    ControllerSpec,
    DCMotorExport,
    GainExport,
    PWMExport,
    ReferenceExport,
    controller_sources,
    controller_spec,
    export_controller,
)
from fmi_pd.scenario.factories import make_reference
from fmi_pd.scenario.format import ReferenceSpec

H = 1e-3
APP4_TIMES = (0.0, 1.0, 3.0, 6.0, 9.0, 12.0, 14.0, 20.0)
APP4_VALUES = ((0.0,), (0.0,), (1.0,), (1.0,), (-0.5,), (-0.5,), (0.0,), (0.0,))
ROBOT_TIMES = (0.0, 0.25, 1.25, 1.75, 2.75, 3.5)
_Q0, _Q1 = (1.1021647664, 0.2847413050, -1.3089969390), (0.9297551861, 0.4037981936, -1.0471975512)
ROBOT_VALUES = (_Q0, _Q0, _Q1, _Q1, _Q0, _Q0)
M6 = ((-15.032989, 26.887604, 7.966507), (11.232312, 11.962618, 3.512669),
      (1.018314, 0.956598, 5.143))


def app4_reference(**changes) -> ReferenceExport:
    return replace(ReferenceExport("bessel", times=APP4_TIMES, values=APP4_VALUES, omega_b=3.0),
                   **changes)


SPECS = {
    # Application 4 (scenarios/app4_a5.toml): g I with the Bessel reference of eq. 19
    "app4": ControllerSpec("app4_ctl", 1, 5.0, GainExport("identity", 3.0), app4_reference(),
                           H, stop_time=20.0),
    # g times a full matrix (eq. 66), the reference time-scaled and left-extended (Remarks 9, 10)
    "matrix": ControllerSpec(
        "matrix_ctl", 3, 5.0, GainExport("matrix", g=1.3, entries=M6),
        ReferenceExport("bessel", times=ROBOT_TIMES, values=ROBOT_VALUES, omega_b=10.0,
                        time_scale=0.5, left_extension=0.7, left_start=(1.0, 0.3, -1.2)), H),
    # g J^T (eq. 64) with gravity compensation (law 71), filter started off rest
    "jt": ControllerSpec(
        "jt_ctl", 3, 5.0, GainExport("jacobian_transpose", 43.994),
        ReferenceExport("bessel", times=ROBOT_TIMES, values=ROBOT_VALUES, omega_b=10.0,
                        state0=(_Q1, (0.1, -0.2, 0.05), (0.0, 0.3, -0.1))), H,
        compensation=True),
    # g J^-1 (eq. 65)
    "ji": ControllerSpec(
        "ji_ctl", 3, 5.0, GainExport("jacobian_inverse", 15.516),
        ReferenceExport("bessel", times=ROBOT_TIMES, values=ROBOT_VALUES, omega_b=10.0), H),
    # g diag (eq. 63) with a reference given by expressions (dr, ddr given), left-extended
    "diag": ControllerSpec(
        "diag_ctl", 2, 4.0, GainExport("diagonal", g=1.5, entries=(2.0, 0.5)),
        ReferenceExport("expression", r=("0.5*sin(2*t)", "exp(-t)*cos(pi*t)"),
                        dr=("cos(2*t)", "-exp(-t)*(cos(pi*t) + pi*sin(pi*t))"),
                        ddr=("-2*sin(2*t)", "exp(-t)*((1 - pi**2)*cos(pi*t) + 2*pi*sin(pi*t))"),
                        left_extension=0.5), H),
    # a constant reference, time-scaled (does nothing) and left-extended from a start value
    "const": ControllerSpec(
        "const_ctl", 1, 2.0, GainExport("identity", 1.0),
        ReferenceExport("constant", value=(0.4,), left_extension=1.5, left_start=(-0.2,)), H),
    # Example A6: PD + PWM (T = 10 h), r = sin(t) (exA6.toml)
    "pwm": ControllerSpec(
        "pwm_ctl", 1, 10.0, GainExport("identity", 1.5),
        ReferenceExport("expression", r=("sin(t)",), dr=("cos(t)",), ddr=("-sin(t)",)), H,
        actuators=(PWMExport(period=0.01, u_max=10.0),)),
    # PD + quantized PWM + DC motor (eq. A10)
    "pwm_motor": ControllerSpec(
        "pwm_motor_ctl", 1, 5.0, GainExport("identity", 3.0), app4_reference(time_scale=2.0),
        H, actuators=(PWMExport(0.005, 6.0, -2.0, quantize=True),
                      DCMotorExport(R=20.0, L=0.1, H=1.0, u0=0.3))),
    # PD + DC motor (the law re-evaluated at every RK4 stage)
    "motor": ControllerSpec(
        "motor_ctl", 1, 5.0, GainExport("identity", 3.0), app4_reference(), H,
        actuators=(DCMotorExport(R=10.0, L=0.2, H=0.8, g=12.0),)),
}


FMI3 = ("app4", "jt", "pwm_motor")  # also built as FMI 3.0


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[tuple[str, str], Path]:
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler: the controller FMUs cannot be built")
    out = tmp_path_factory.mktemp("controllers")
    built = {(key, "2.0"): export_controller(spec, out / "fmi2") for key, spec in SPECS.items()}
    for key in FMI3:
        built[key, "3.0"] = export_controller(SPECS[key], out / "fmi3", fmi_version="3.0")
    return built


# ------------------------------------------------------------ driving an FMU --

class Driven:
    """An instance of a controller FMU, stepped the Jacobi way."""

    def __init__(self, fmu: Path, start: dict[str, float] | None = None,
                 inputs: dict[str, float] | None = None) -> None:
        md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.names = [v.name for v in md.modelVariables]
        self.fmi3 = md.fmiVersion.startswith("3")
        self.dir = extract(str(fmu))
        cls = FMU3Slave if self.fmi3 else FMU2Slave
        self.slave = cls(guid=md.guid, unzipDirectory=self.dir,
                         modelIdentifier=md.coSimulation.modelIdentifier, instanceName="c")
        s = self.slave
        if self.fmi3:
            s.instantiate()
            s.enterInitializationMode(startTime=0.0)
        else:
            s.instantiate()
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
        if start:
            self.set(start)
        if inputs:
            self.set(inputs)
        s.exitInitializationMode()
        self.time = 0.0

    def set(self, values: dict[str, float]) -> None:
        vrs = [self.vr[k] for k in values]
        (self.slave.setFloat64 if self.fmi3 else self.slave.setReal)(vrs, list(values.values()))

    def get(self, names: list[str]) -> list[float]:
        vrs = [self.vr[k] for k in names]
        return list((self.slave.getFloat64 if self.fmi3 else self.slave.getReal)(vrs))

    def step(self, n: int, h: float = H) -> None:
        self.slave.doStep(n * h, h)

    def close(self) -> None:
        self.slave.terminate()
        self.slave.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


def input_names(spec: ControllerSpec) -> list[str]:
    m = spec.m
    vec = (lambda b, n: [b] if n == 1 else [f"{b}{i}" for i in range(1, n + 1)])
    names = vec("y", m) + vec("dy", m)
    if spec.gain.form.startswith("jacobian"):
        names += [f"J{i}{j}" for i in range(1, m + 1) for j in range(1, m + 1)]
    if spec.compensation:
        names += vec("ug", spec.r)
    return names


def recorded_inputs(spec: ControllerSpec, n: int, seed: int = 7) -> np.ndarray:
    """A deterministic input sequence (n + 1, inputs): smooth signals plus seeded noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n + 1) * H
    m = spec.m
    columns = []
    for j in range(m):  # y, dy around the reference's range
        columns.append(0.4 * np.sin(0.9 * t + j) + 0.01 * rng.standard_normal(n + 1))
    for j in range(m):
        columns.append(0.36 * np.cos(0.9 * t + j) + 0.05 * rng.standard_normal(n + 1))
    if spec.gain.form.startswith("jacobian"):  # a well-conditioned J(t)
        for i in range(m):
            for j in range(m):
                base = 1.5 if i == j else 0.2 * (i - j)
                columns.append(base + 0.3 * np.sin(0.5 * t + i + 2 * j))
    if spec.compensation:
        for i in range(spec.r):
            columns.append(2.0 + np.sin(t + i))
    return np.column_stack(columns)


def python_reference(spec: ControllerSpec):
    """The Reference the scenario path builds for the same data."""
    ref, m = spec.reference, spec.m
    if ref.state0:  # not in a [reference] table: the design function directly
        return bessel_reference(ref.times, np.array(ref.values), ref.omega_b,
                                np.array(ref.state0))
    table = ReferenceSpec(kind=ref.kind, r=ref.r, dr=ref.dr, ddr=ref.ddr, times=ref.times,
                          values=ref.values, omega_b=ref.omega_b, value=ref.value,
                          time_scale=ref.time_scale, left_extension=ref.left_extension,
                          left_start=ref.left_start)
    return make_reference(table, m)


def python_law(spec: ControllerSpec) -> PDLaw:
    """The PD law as a scenario builds it: with the design's gain form ``g G0``."""
    gain = spec.gain
    G0 = {"identity": lambda: identity_form(spec.m), "diagonal": lambda: diagonal_form(gain.entries),
          "matrix": lambda: constant_form(np.array(gain.entries)),
          "jacobian_transpose": jacobian_transpose_form,
          "jacobian_inverse": jacobian_inverse_form}[gain.form]()
    return PDLaw(spec.a, G0.scaled(gain.g), m=spec.m, compensation=spec.compensation)


def expected_outputs(spec: ControllerSpec, w: np.ndarray, n_steps: int) -> dict[str, np.ndarray]:
    """The Python blocks at t_1 .. t_N, the inputs w_n held over step n (and at t_0, w_0 as
    the inputs of initialization), the motor integrated by classic RK4 with step h."""
    reference = python_reference(spec)
    law = python_law(spec)
    m, r = spec.m, spec.r
    pwm = next((a for a in spec.actuators if isinstance(a, PWMExport)), None)
    motor = next((a for a in spec.actuators if isinstance(a, DCMotorExport)), None)
    pwm_block = PWM(pwm.period, pwm.u_max, pwm.u_min, quantize=pwm.quantize) if pwm else None
    motor_block = DCMotor(motor.R, motor.L, motor.H, motor.g, motor.u0) if motor else None
    if pwm_block:
        pwm_block.start(0.0, H)
    x_pwm = pwm_block.initial_state() if pwm_block else ()
    x_motor = motor_block.initial_state() if motor_block else ()

    def law_at(t: float, inputs: np.ndarray) -> tuple:
        rr, drr, _ = reference(t)
        return law.outputs(t, (), [*np.ravel(rr), *np.ravel(drr), *inputs]), rr, drr

    rows: dict[str, list] = {k: [] for k in ("u", "u_pd", "e", "de", "r", "dr")}
    level = None
    for n in range(n_steps + 1):
        t = n * H
        held = w[max(n - 1, 0)]  # the inputs over the step that ends at t
        if n > 0 and motor_block is not None:  # integrate [t_{n-1}, t_n] with w_{n-1}
            def f(tau: float, x) -> tuple:
                drive = level if pwm_block else law_at(tau, held)[0][0]
                return motor_block.derivatives(tau, x, (drive, held[m]))
            t0, x0 = t - H, np.array(x_motor)
            k1 = np.array(f(t0, x0))
            k2 = np.array(f(t0 + H / 2, x0 + H / 2 * k1))
            k3 = np.array(f(t0 + H / 2, x0 + H / 2 * k2))
            k4 = np.array(f(t0 + H, x0 + H * k3))
            x_motor = tuple(x0 + H / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
        out, rr, drr = law_at(t, held)
        u_pd = np.array(out[:r])
        if pwm_block is not None:
            level = pwm_block.outputs(t, x_pwm, (u_pd[0],))[0]
            x_pwm = pwm_block.update(t, x_pwm, (u_pd[0],))
        u = (np.array(motor_block.outputs(t, x_motor, ())) if motor_block is not None else
             np.array([level]) if pwm_block is not None else u_pd)
        rows["u"].append(u)
        rows["u_pd"].append(u_pd)
        rows["e"].append(out[r:r + m])
        rows["de"].append(out[r + m:])
        rows["r"].append(np.ravel(rr))
        rows["dr"].append(np.ravel(drr))
    return {k: np.array(v, dtype=float) for k, v in rows.items()}


def fmu_outputs(fmu: Path, spec: ControllerSpec, w: np.ndarray, n_steps: int
                ) -> dict[str, np.ndarray]:
    names = input_names(spec)
    m, r = spec.m, spec.r
    vec = (lambda b, n: [b] if n == 1 else [f"{b}{i}" for i in range(1, n + 1)])
    groups = {"u": vec("u", r), "e": vec("e", m), "de": vec("de", m), "r": vec("r", m),
              "dr": vec("dr", m)}
    if spec.actuators:
        groups["u_pd"] = ["u_pd"]
    driven = Driven(fmu, inputs=dict(zip(names, w[0])))
    flat = [n for g in groups.values() for n in g]
    rows = [driven.get(flat)]
    try:
        for n in range(n_steps):
            driven.set(dict(zip(names, w[n])))
            driven.step(n)
            rows.append(driven.get(flat))
    finally:
        driven.close()
    table = np.array(rows)
    out, k = {}, 0
    for key, group in groups.items():
        out[key] = table[:, k:k + len(group)]
        k += len(group)
    return out


# ------------------------------------------------------------------ the tests --

STEPS = {"app4": 20000, "matrix": 4000, "jt": 3500, "ji": 3500, "diag": 3000, "const": 2500,
         "pwm": 3000, "pwm_motor": 3000, "motor": 4000}


@pytest.mark.parametrize("key", list(SPECS))
def test_fmu_outputs_equal_the_python_blocks(fmus, key):
    spec = SPECS[key]
    n = STEPS[key]
    w = recorded_inputs(spec, n)
    got = fmu_outputs(fmus[key, "2.0"], spec, w, n)
    want = expected_outputs(spec, w, n)
    for name, values in got.items():
        scale = max(1.0, float(np.max(np.abs(want[name]))))
        error = float(np.max(np.abs(values - want[name]))) / scale
        # Both sides evaluate the same formulas (the reference's modal solution, the
        # quintic, the law, one RK4 step per step for the motor) in a different order
        # of rounding: agreement to ~1e-13 of the signal's size.
        assert error < 1e-10, f"{key}: {name} differs by {error:.3g} of max |{name}|"


@pytest.mark.parametrize("key", FMI3)
def test_fmi3_build_computes_what_the_fmi2_build_does(fmus, key):
    spec = SPECS[key]
    n = 2000
    w = recorded_inputs(spec, n, seed=3)
    two = fmu_outputs(fmus[key, "2.0"], spec, w, n)
    three = fmu_outputs(fmus[key, "3.0"], spec, w, n)
    for name in two:
        np.testing.assert_array_equal(two[name], three[name])


def test_central_difference_dr_matches_to_its_rounding(tmp_path):
    """dr from r by the central difference of make_reference (step 1e-5): the rounding of
    sin in libm and numpy (a few 1e-17) is divided by 2e-5, so the two agree to a few 1e-11,
    not 1e-15; the other outputs agree as in the other tests."""
    spec = ControllerSpec("cd_ctl", 1, 3.0, GainExport("identity", 2.0),
                          ReferenceExport("expression",
                                          r=("max(min(sin(3*t), 0.8), -0.9) + t**2/7",)), H)
    fmu = export_controller(spec, tmp_path)
    n = 2000
    w = recorded_inputs(spec, n)
    got, want = fmu_outputs(fmu, spec, w, n), expected_outputs(spec, w, n)
    assert np.max(np.abs(got["r"] - want["r"])) < 1e-14
    assert np.max(np.abs(got["dr"] - want["dr"])) < 1e-9
    assert np.max(np.abs(got["dr"] - want["dr"])) > 0.0  # really a difference quotient


@pytest.mark.parametrize("key, version", [*((k, "2.0") for k in SPECS),
                                          *((k, "3.0") for k in FMI3)])
def test_model_description_passes_validation_and_fmutool(fmus, key, version, tmp_path):
    fmu = fmus[key, version]
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    assert md.coSimulation is not None and md.modelExchange is None
    fmutool = shutil.which("fmutool") or str(Path(sys.executable).parent / "fmutool")
    if not Path(fmutool).exists():
        pytest.skip("fmu-manipulation-toolbox is not installed (pip install '.[test]')")
    copy = tmp_path / fmu.name
    shutil.copy(fmu, copy)
    run = subprocess.run([fmutool, "-input", str(copy), "-check"], capture_output=True,
                         text=True, timeout=120)
    output = run.stdout + run.stderr
    assert "ERROR" not in output, output
    assert "No semantic error" in output


def test_every_controller_has_a_guid_of_its_own(fmus):
    guids = {read_model_description(str(path)).guid for path in fmus.values()}
    assert len(guids) == len(fmus)
    # ... and the same spec with another design value is another FMU
    other = controller_sources(replace(SPECS["app4"], a=6.0))
    assert other["model.toml"] != controller_sources(SPECS["app4"])["model.toml"]


def test_design_values_are_parameters_with_their_values_as_start(fmus):
    md = read_model_description(str(fmus["app4", "2.0"]))
    params = {v.name: float(v.start) for v in md.modelVariables if v.causality == "parameter"}
    assert params["a"] == 5.0 and params["g"] == 3.0 and params["omega_b"] == 3.0
    assert [params[f"ref_t{k}"] for k in range(1, 9)] == list(APP4_TIMES)
    assert [params[f"ref_r{k}"] for k in range(1, 9)] == [v[0] for v in APP4_VALUES]
    md = read_model_description(str(fmus["matrix", "2.0"]))
    params = {v.name: float(v.start) for v in md.modelVariables if v.causality == "parameter"}
    assert [[params[f"G{i}{j}"] for j in (1, 2, 3)] for i in (1, 2, 3)] == [list(r) for r in M6]
    assert params["g"] == 1.3
    assert params["time_scale"] == 0.5 and params["left_extension"] == 0.7
    md = read_model_description(str(fmus["pwm_motor", "2.0"]))
    params = {v.name: float(v.start) for v in md.modelVariables if v.causality == "parameter"}
    assert (params["pwm_period"], params["pwm_u_max"], params["pwm_u_min"]) == (0.005, 6.0, -2.0)
    assert (params["motor_R"], params["motor_g"], params["solver_step"]) == (20.0, 20.0, H)


def test_a_changed_parameter_changes_the_law(fmus):
    """u = g (2 a^2 e + 2 a de): g = 6 doubles u, a = 10 changes its weights."""
    spec = SPECS["app4"]
    inputs = {"y": 0.2, "dy": -0.1}
    base = Driven(fmus["app4", "2.0"], inputs=inputs)
    double = Driven(fmus["app4", "2.0"], start={"g": 6.0}, inputs=inputs)
    faster = Driven(fmus["app4", "2.0"], start={"a": 10.0}, inputs=inputs)
    try:
        for driven in (base, double, faster):
            driven.step(0)
        (u, e, de), (u2,), (u3,) = (base.get(["u", "e", "de"]), double.get(["u"]),
                                    faster.get(["u"]))
    finally:
        for driven in (base, double, faster):
            driven.close()
    assert u2 == pytest.approx(2.0 * u, rel=1e-15)
    assert u3 == pytest.approx(spec.gain.g * (2 * 100 * e + 2 * 10 * de), rel=1e-14)


@pytest.mark.parametrize("key", ["app4", "jt", "ji", "matrix", "pwm", "pwm_motor", "motor"])
def test_model_structure_is_what_perturbing_the_inputs_shows(fmus, key):
    """Every output's declared dependencies are exactly the inputs that change it."""
    spec = SPECS[key]
    md = read_model_description(str(fmus[key, "2.0"]))
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    declared = {u.variable.name: {d.name for d in u.dependencies if d.causality == "input"}
                for u in md.outputs}
    assert set(declared) == {v.name for v in md.modelVariables if v.causality == "output"}
    w = recorded_inputs(spec, 10)[5]
    driven = Driven(fmus[key, "2.0"], inputs=dict(zip(input_names(spec), w)))
    try:
        driven.set(dict(zip(input_names(spec), w)))
        driven.step(0)
        outputs = list(declared)
        base = driven.get(outputs)
        for name in inputs:
            value = driven.get([name])[0]
            driven.set({name: value + 0.37})
            moved = driven.get(outputs)
            driven.set({name: value})
            changed = {o for o, a, b in zip(outputs, base, moved) if a != b}
            wants = {o for o in outputs if name in declared[o]}
            assert changed == wants, f"{key}: input {name} changes {changed}, declared {wants}"
    finally:
        driven.close()


@pytest.mark.parametrize("key, start, message", [
    ("app4", {"a": -1.0}, "parameter 'a' must be > 0"),
    ("app4", {"ref_t3": 0.5}, "breakpoints 'ref_t2' < 'ref_t3' must increase"),
    ("pwm", {"pwm_period": 0.0105}, "parameter 'pwm_period' must be a positive multiple of 'pwm_step'"),
    ("motor", {"motor_L": 0.0}, "parameter 'motor_L' must be > 0"),
])
def test_initialization_refuses_bad_parameters_naming_them(fmus, key, start, message):
    with open_fmu(fmus[key, "2.0"], initialize=False) as opened:
        fmu = opened.fmu
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setReal([opened.vr[k] for k in start], list(start.values()))
        with pytest.raises(Exception):
            fmu.exitInitializationMode()
        assert f"fmi2ExitInitializationMode: {message} at t = 0" in opened.last_message


def test_the_pwm_refuses_a_communication_step_it_was_not_made_for(fmus):
    with open_fmu(fmus["pwm", "2.0"]) as opened:
        opened.fmu.doStep(0.0, H)
        with pytest.raises(Exception):
            opened.fmu.doStep(H, 2 * H)
        assert "differs from parameter 'pwm_step'" in opened.last_message


def test_refused_export_leaves_nothing_behind(tmp_path):
    bad = replace(SPECS["app4"], reference=ReferenceExport("spline", times=(0, 1), values=((0,), (1,))))
    with pytest.raises(InputError, match="block 'ref'.*spline"):
        export_controller(bad, tmp_path / "out")
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_failed_build_leaves_nothing_behind(tmp_path, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("a user's file")
    monkeypatch.setenv("CC", "no-such-compiler-here")
    with pytest.raises(CompilerNotFoundError):
        export_controller(SPECS["app4"], out)
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]


# ------------------------------------------------------------ spec from tables --

BESSEL = {"kind": "bessel", "times": list(APP4_TIMES), "values": [list(v) for v in APP4_VALUES],
          "omega_b": 3.0}


def test_spec_from_scenario_tables():
    spec = controller_spec("exA6", {"kind": "expression", "r": ["sin(t)"], "dr": ["cos(t)"]},
                           {"pd": {"type": "PDLaw", "a": 10.0, "G": 1.5},
                            "pwm": {"type": "PWM", "period": 0.01, "u_max": 10.0}},
                           m=1, step=1e-3, stop_time=10.0)
    assert spec.actuators == (PWMExport(0.01, 10.0, None, False, "pwm"),)
    assert spec.gain == GainExport("identity", 1.5)
    robot = controller_spec("a4", {**BESSEL, "values": [[0, 0, 0]] * 8},
                            {"pd": {"type": "PDLaw", "a": 5.0, "compensation": True,
                                    "G": {"form": "jacobian_transpose", "g": 43.994}}},
                            m=3, step=2e-4)
    assert robot.gain == GainExport("jacobian_transpose", 43.994) and robot.compensation
    diag = controller_spec("a2", {**BESSEL, "values": [[0, 0, 0]] * 8},
                           {"pd": {"type": "PDLaw", "a": 5.0, "G": [13.545, 9.03, 4.515]}},
                           m=3, step=2e-4)
    assert diag.gain == GainExport("diagonal", entries=(13.545, 9.03, 4.515))


@pytest.mark.parametrize("blocks, reference, match", [
    ({"pd": {"type": "PDLaw", "a": 5.0}, "noise": {"type": "UniformNoise", "amplitude": 0.05}},
     BESSEL, r"^block 'noise': type 'UniformNoise' cannot be exported"),
    ({"law": {"type": "SignLaw", "amplitude": 10.0}}, BESSEL,
     r"^block 'law': type 'SignLaw' cannot be exported"),
    ({"pd": {"type": "PDLaw", "a": 5.0, "sample_time": 0.01}}, BESSEL,
     r"^block 'pd': 'sample_time' cannot be exported"),
    ({"pd": {"type": "PDLaw", "a": 5.0}}, {"kind": "expression", "r": ["sign(t)"]},
     r"^block 'ref': expression 'sign\(t\)' cannot be exported: function 'sign'"),
    ({"pd": {"type": "PDLaw", "a": 5.0}}, {"kind": "expression", "r": ["t > 1"]},
     r"^block 'ref': expression 't > 1' cannot be exported"),
    ({"pd": {"type": "PDLaw", "a": 5.0}}, {"kind": "expression", "r": ["x * t"]},
     r"^block 'ref': expression 'x \* t' cannot be exported: unknown name 'x'"),
    ({"pd": {"type": "PDLaw", "a": 5.0}}, {"kind": "spline", "times": [0, 1, 2, 3],
                                          "values": [[0], [1], [0], [1]]},
     r"^block 'ref' \(reference\): kind 'spline' cannot be exported"),
    ({"pd": {"type": "PDLaw", "a": 5.0, "G": {"form": "pseudo_inverse", "g": 1.0}}}, BESSEL,
     r"^block 'pd': G form 'pseudo_inverse' cannot be exported"),
    ({"pd": {"type": "PDLaw", "a": 5.0}, "pwm": {"type": "PWM", "period": 0.0105,
                                                 "u_max": 1.0}}, BESSEL,
     r"^block 'pwm': period 0.0105 is not a multiple of the step 0.001"),
    ({"pd": {"type": "PDLaw", "a": 5.0}, "motor": {"type": "DCMotor", "R": 1.0},
      "pwm": {"type": "PWM", "period": 0.01, "u_max": 1.0}}, BESSEL,
     r"^block 'pwm': a PWM after the DC motor cannot be exported"),
    ({"pwm": {"type": "PWM", "period": 0.01, "u_max": 1.0}}, BESSEL,
     r"must start with a PDLaw"),
])
def test_blocks_that_cannot_be_exported_are_refused_in_one_line(blocks, reference, match):
    with pytest.raises(InputError, match=match) as info:
        controller_spec("c", reference, blocks, m=1, step=1e-3)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("form, want", [
    (identity_form(1).scaled(3.0), GainExport("identity", g=3.0)),
    (diagonal_form([13.545, 9.03, 4.515]).scaled(2.0),
     GainExport("diagonal", g=2.0, entries=(13.545, 9.03, 4.515))),
    (constant_form(np.array(M6)).scaled(0.5), GainExport("matrix", g=0.5, entries=M6)),
    (jacobian_transpose_form().scaled(43.994), GainExport("jacobian_transpose", g=43.994)),
    (jacobian_inverse_form().scaled(15.516), GainExport("jacobian_inverse", g=15.516)),
], ids=["g I", "g diag", "g G0", "g J^T", "g J^-1"])
def test_a_designs_gain_form_is_exported_as_g_and_G0(form, want):
    """The design's g and G0 (Remark 6) become the FMU's parameters as the design has them."""
    m = 1 if want.form == "identity" else 3
    values = [[0.0] * m] * 8
    spec = controller_spec("c", {**BESSEL, "values": values},
                           {"pd": {"type": "PDLaw", "a": 5.0, "G": form}}, m=m, step=1e-3)
    assert spec.gain == want


def test_a_gain_that_is_a_function_of_the_state_is_refused():
    from fmi_pd.design import GainForm

    form = GainForm("g*F(y)^+", function=lambda t, y, dy: np.eye(1)).scaled(2.0)
    with pytest.raises(InputError, match=r"^block 'pd': the gain 2\*g\*F\(y\)\^\+ is a "
                                         r"function of the plant's state"):
        controller_spec("c", BESSEL, {"pd": {"type": "PDLaw", "a": 5.0, "G": form}}, m=1,
                        step=1e-3)


def test_a_pwm_cannot_follow_a_multichannel_law():
    with pytest.raises(InputError, match="^block 'pwm': a PWM is single-channel"):
        controller_spec("c", {**BESSEL, "values": [[0, 0]] * 8},
                        {"pd": {"type": "PDLaw", "a": 5.0},
                         "pwm": {"type": "PWM", "period": 0.01, "u_max": 1.0}}, m=2, step=1e-3)


def test_generated_sources_are_what_the_builder_reads(tmp_path):
    """The generated folder is a model folder like plant_models/<model>/."""
    folder = tmp_path / SPECS["pwm_motor"].name
    folder.mkdir()
    for name, text in controller_sources(SPECS["pwm_motor"]).items():
        (folder / name).write_text(text)
    decl = load_declaration(folder)
    kinds = {v.name: (v.kind, v.causality) for v in decl.variables}
    assert kinds["u"] == ("state", "output")  # the motor force is the control
    assert kinds["pwm_duty"] == ("state", "local")  # a latched discrete state
    assert kinds["u_pd"] == ("output", "output")
    with zipfile.ZipFile(export_controller(SPECS["pwm_motor"], tmp_path / "fmu")) as archive:
        assert "sources/model.c" in archive.namelist()
