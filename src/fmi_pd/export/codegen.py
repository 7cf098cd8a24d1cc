"""Generate the model folder of an exported controller: ``model.toml`` and ``model.c``.

The declaration and the equations are in the style of ``plant_models/<model>/``, so the
project's builder (:func:`fmi_pd.build.build_fmu`) compiles them with the shared
framework. The C code evaluates what the Python blocks evaluate (see
:mod:`fmi_pd.export.controller`); its ``model_communication_point`` (the framework's hook at
communication points, ``fmi_pd_model.h``) checks the parameters at the end of
initialization and latches the PWM's discrete states.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from fmi_pd.design.references import bessel_filter_coefficients
from fmi_pd.export.spec import (
    DDR_STEP,
    DR_STEP,
    ControllerSpec,
    DCMotorExport,
    PWMExport,
    ReferenceExport,
    check_spec,
    expression_to_c,
)

__all__ = ["controller_sources"]

# ---------------------------------------------------------- the declaration --

def _names(base: str, n: int) -> list[str]:
    """``[base]`` for one, else ``base1 .. base<n>`` (how the FMUs name vectors)."""
    return [base] if n == 1 else [f"{base}{i}" for i in range(1, n + 1)]


def _matrix_names(base: str, rows: int, cols: int) -> list[list[str]]:
    sep = "_" if max(rows, cols) > 9 else ""
    return [[f"{base}{i}{sep}{j}" for j in range(1, cols + 1)] for i in range(1, rows + 1)]


@dataclass(frozen=True)
class _Var:
    """One variable of the generated model.toml."""

    table: str  # parameter, input, state, output
    name: str
    description: str
    start: float | None = None
    depends: tuple[str, ...] = ()
    causality: str | None = None  # states: output or local


@dataclass(frozen=True)
class _Layout:
    """The generated variables and the names the C code uses."""

    variables: tuple[_Var, ...]
    y: list[str]
    dy: list[str]
    jacobian: list[list[str]]
    ug: list[str]
    gain: list[list[str]]  # the entries of G0 (matrix rows, or [[G1], ..] for a diagonal)
    ref_times: list[str]
    ref_values: list[list[str]]  # (K, m)
    ref_state0: list[list[str]]  # (3, m), empty: at rest at values[0]
    ref_value: list[str]
    left_start: list[str]
    pwm: PWMExport | None
    motor: DCMotorExport | None


def _layout(spec: ControllerSpec) -> _Layout:
    m, r, ref, gain = spec.m, spec.r, spec.reference, spec.gain
    pwm = next((a for a in spec.actuators if isinstance(a, PWMExport)), None)
    motor = next((a for a in spec.actuators if isinstance(a, DCMotorExport)), None)
    P: list[_Var] = [_Var("parameter", "a", "design parameter a of the PD law (eq. 18)", spec.a)]
    what = {"identity": "G = g I (Remark 6)", "diagonal": "G = g diag(G1..Gm) (eq. 63)",
            "matrix": "G = g G0 (eq. 66)", "jacobian_transpose": "G = g J^T (eq. 64)",
            "jacobian_inverse": "G = g J^-1 (eq. 65)"}[gain.form]
    P.append(_Var("parameter", "g", f"gain scalar g of {what}", gain.g))
    gain_names: list[list[str]] = []
    if gain.form == "diagonal":
        gain_names = [[n] for n in _names("G", m)]
        P += [_Var("parameter", n[0], f"diagonal entry {i + 1} of G0 (eq. 63)", gain.entries[i])
              for i, n in enumerate(gain_names)]
    elif gain.form == "matrix":
        gain_names = _matrix_names("G", r, m)
        P += [_Var("parameter", gain_names[i][j], f"entry ({i + 1}, {j + 1}) of G0 (eq. 66)",
                   gain.entries[i][j]) for i in range(r) for j in range(m)]

    ref_times: list[str] = []
    ref_values: list[list[str]] = []
    ref_state0: list[list[str]] = []
    ref_value: list[str] = []
    left_start: list[str] = []
    if ref.kind == "bessel":
        P.append(_Var("parameter", "omega_b", "cutoff of the Bessel filter of eq. 19 [rad/s]",
                      ref.omega_b))
        K = len(ref.times)
        ref_times = [f"ref_t{k}" for k in range(1, K + 1)]
        P += [_Var("parameter", n, f"breakpoint {k + 1} of r_tilde (Remark 1) [s]", ref.times[k])
              for k, n in enumerate(ref_times)]
        ref_values = [[f"ref_r{k}"] if m == 1 else [f"ref_r{k}_{j}" for j in range(1, m + 1)]
                      for k in range(1, K + 1)]
        P += [_Var("parameter", ref_values[k][j], f"r_tilde{'' if m == 1 else j + 1} at "
                   f"breakpoint {k + 1}", ref.values[k][j]) for k in range(K) for j in range(m)]
        if ref.state0:
            ref_state0 = [_names(f"ref_init_{q}", m) for q in ("r", "dr", "ddr")]
            P += [_Var("parameter", ref_state0[q][j], f"initial {('r', 'dr', 'ddr')[q]} of "
                       f"the filter of eq. 19", ref.state0[q][j])
                  for q in range(3) for j in range(m)]
    elif ref.kind == "constant":
        ref_value = _names("ref_value", m)
        P += [_Var("parameter", n, "the constant reference r", ref.value[j])
              for j, n in enumerate(ref_value)]
    if ref.time_scale != 1.0:
        P.append(_Var("parameter", "time_scale", "time scale s of r(s t) (Remark 9)",
                      ref.time_scale))
    if ref.left_extension > 0:
        P.append(_Var("parameter", "left_extension",
                      "duration of the left extension of r (Remark 10) [s]", ref.left_extension))
        if ref.left_start:
            left_start = _names("left_start", m)
            P += [_Var("parameter", n, "start value of the left extension (Remark 10)",
                       ref.left_start[j]) for j, n in enumerate(left_start)]
    if pwm is not None:
        low = -pwm.u_max if pwm.u_min is None else pwm.u_min
        P += [_Var("parameter", "pwm_period", "PWM period T (Example A6) [s]", pwm.period),
              _Var("parameter", "pwm_u_max", "PWM high level", pwm.u_max),
              _Var("parameter", "pwm_u_min", "PWM low level", low),
              _Var("parameter", "pwm_step", "the communication step h: the PWM outputs the "
                   "mean of its waveform over each step [s]", spec.step)]
    if motor is not None:
        P += [_Var("parameter", "motor_R", "DC motor resistance R (eq. A10)", motor.R),
              _Var("parameter", "motor_L", "DC motor inductance L (eq. A10)", motor.L),
              _Var("parameter", "motor_H", "DC motor constant H (eq. A10)", motor.H),
              _Var("parameter", "motor_g", "amplifier gain g (eq. A10)",
                   motor.R if motor.g is None else motor.g)]

    y, dy = _names("y", m), _names("dy", m)
    jacobian = _matrix_names("J", m, m) if gain.form.startswith("jacobian") else []
    ug = _names("ug", r) if spec.compensation else []
    inputs = [_Var("input", n, f"measured output {n} (eq. 18: e = r - y)", 0.0) for n in y]
    inputs += [_Var("input", n, f"measured derivative {n} (eq. 18: de = dr - dy)", 0.0)
               for n in dy]
    inputs += [_Var("input", n, "Jacobian entry of the gain (eq. 61)", float(i == j))
               for i, row in enumerate(jacobian) for j, n in enumerate(row)]
    inputs += [_Var("input", n, "compensation added to u (laws 70-72: + ug)", 0.0) for n in ug]

    # What u_pd (the law's command) reads, per control.
    def law_inputs(i: int) -> list[str]:
        if gain.form in ("identity", "diagonal"):
            reads = [y[i], dy[i]]
        elif gain.form == "jacobian_transpose":  # u_i = g sum_j J_ji w_j: column i of J
            reads = [*y, *dy, *(row[i] for row in jacobian)]
        else:  # a full matrix, or J^-1 (every entry of J)
            reads = [*y, *dy, *(n for row in jacobian for n in row)]
        return reads + ([ug[i]] if ug else [])

    u = _names("u", r)
    states: list[_Var] = []
    outputs: list[_Var] = []
    if pwm is not None:
        states += [_Var("state", "pwm_duty", "PWM duty cycle of the current period", 0.0,
                        causality="local"),
                   _Var("state", "pwm_y", "PWM output over the current step", 0.0,
                        causality="local"),
                   _Var("state", "pwm_t0", "start of the PWM's grid [s]", 0.0,
                        causality="local"),
                   _Var("state", "pwm_t", "the last communication point [s]", 0.0,
                        causality="local")]
    if motor is not None:
        drive = ["pwm_y"] if pwm is not None else law_inputs(0)
        states.append(_Var("state", "u", "force of the DC motor (eq. A10), the control",
                           motor.u0, depends=("u", dy[0], *drive), causality="output"))
    elif pwm is not None:
        outputs.append(_Var("output", "u", "the PWM output, the control", depends=("pwm_y",)))
    else:
        outputs += [_Var("output", n, "the control u of eq. 18", depends=tuple(law_inputs(i)))
                    for i, n in enumerate(u)]
    if spec.actuators:
        outputs += [_Var("output", "u_pd", "the command of the PD law (eq. 18)",
                         depends=tuple(law_inputs(0)))]
    outputs += [_Var("output", n, "tracking error e = r - y (eq. 18)", depends=(y[j],))
                for j, n in enumerate(_names("e", m))]
    outputs += [_Var("output", n, "error derivative de = dr - dy (eq. 18)", depends=(dy[j],))
                for j, n in enumerate(_names("de", m))]
    outputs += [_Var("output", n, "reference r (eq. 19)") for n in _names("r", m)]
    outputs += [_Var("output", n, "reference derivative dr (eq. 19)") for n in _names("dr", m)]
    return _Layout(tuple(P + inputs + states + outputs), y, dy, jacobian, ug, gain_names,
                   ref_times, ref_values, ref_state0, ref_value, left_start, pwm, motor)


def _toml_value(value: Any) -> str:
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(float(value))


def _model_toml(spec: ControllerSpec, layout: _Layout) -> str:
    head = {"name": spec.name,
            "description": spec.description or f"PD controller of eq. 18 exported by fmi-pd "
                                                f"({spec.name})",
            "paper": "eqs. 18-19 (PD law, reference filter)",
            "solver_step": spec.step, "stop_time": spec.stop_time, "step_size": spec.step}
    lines = ["# Generated by fmi-pd (fmi_pd.export.controller): the declaration of an exported "
             "controller.", "[model]"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in head.items()]
    for var in layout.variables:
        lines += ["", f"[[{var.table}]]", f"name = {_toml_value(var.name)}",
                  f"description = {_toml_value(var.description)}"]
        if var.start is not None:
            lines.append(f"start = {_toml_value(var.start)}")
        if var.table == "state":
            lines.append(f"causality = {_toml_value(var.causality)}")
            lines.append(f"derivative_depends = {_toml_value(list(var.depends))}")
        elif var.table == "output":
            lines.append(f"depends = {_toml_value(list(var.depends))}")
    return "\n".join(lines) + "\n"


# -------------------------------------------------------------------- the C code --

_C_HEAD = """\
/* Generated by fmi-pd (fmi_pd.export.controller) from the controller spec {name}:
   do not edit. The PD law of eq. 18, u = G (2 a^2 e + 2 a de) + u_c, e = r - y,
   de = dr - dy, with the reference of eq. 19, as the Python blocks compute them. */
#include <complex.h>
#include <math.h>
#include <stddef.h>

#include "fmi_pd_model.h"

#define NY {m} /* tracked outputs */
#define NU {r} /* controls */
"""

_C_BESSEL = """\
#define NK {K} /* breakpoints of r_tilde */

/* The poles of the third-order Bessel filter of eq. 19 at omega_b = 1 (the phase
   normalization of fmi_pd.design.references.bessel_filter_coefficients); at omega_b they
   scale by omega_b, and f2 / f1 = F21 / omega_b. */
static const double POLE_RE[3] = {{{pole_re}}};
static const double POLE_IM[3] = {{{pole_im}}};
#define F21 {f21}

/* The filter state x = [r, dr, ddr] of one channel after tau on a segment where the input is
   u + s tau, from x0: x(tau) = e^(A tau) (x0 - alpha) + alpha + tau beta with
   alpha = [u - (f2/f1) s, s, 0], beta = [s, 0, 0], and e^(A tau) by the modes of the
   companion matrix A (eigenvectors [1, p, p^2]). */
static void bessel_segment(const double complex p[3], double f21, double u, double s,
                           const double x0[3], double tau, double x[3])
{{
    const double alpha[3] = {{u - f21 * s, s, 0.0}};
    double complex q[3], sum[3] = {{0.0, 0.0, 0.0}};
    int i, k;
    for (i = 0; i < 3; i++) {{
        /* row i of the inverse Vandermonde matrix: the Lagrange polynomial of pole i */
        const double complex pa = p[(i + 1) % 3], pb = p[(i + 2) % 3];
        const double complex d = (p[i] - pa) * (p[i] - pb);
        q[i] = (pa * pb * (x0[0] - alpha[0]) - (pa + pb) * (x0[1] - alpha[1]) +
                (x0[2] - alpha[2])) / d * cexp(p[i] * tau);
    }}
    for (i = 0; i < 3; i++) {{
        sum[0] += q[i];
        sum[1] += p[i] * q[i];
        sum[2] += p[i] * p[i] * q[i];
    }}
    for (k = 0; k < 3; k++) x[k] = creal(sum[k]) + alpha[k];
    x[0] += tau * s;
}}

/* The Bessel-filtered piecewise-linear reference (Remark 1) at t, exactly as
   bessel_reference: the filter state is propagated from the first breakpoint segment by
   segment; before it, the first segment continues backwards; after the last breakpoint the
   input holds its last value. */
static void base_reference(double t, const Variables *v, double r[NY], double dr[NY],
                           double ddr[NY])
{{
    const double times[NK] = {{{times}}};
    const double values[NK][NY] = {{{values}}};{init}
    const double omega = v->omega_b, f21 = F21 / omega;
    double complex p[3];
    int i, j, k, seg = 0;
    for (i = 0; i < 3; i++) p[i] = omega * (POLE_RE[i] + POLE_IM[i] * I);
    for (k = 0; k < NK; k++)
        if (times[k] <= t) seg = k;
    for (j = 0; j < NY; j++) {{
        double x[3] = {{{state0}}};
        for (k = 0; k <= seg; k++) {{
            const double slope =
                k + 1 < NK ? (values[k + 1][j] - values[k][j]) / (times[k + 1] - times[k]) : 0.0;
            const double tau = k < seg ? times[k + 1] - times[k] : t - times[k];
            double next[3];
            bessel_segment(p, f21, values[k][j], slope, x, tau, next);
            x[0] = next[0];
            x[1] = next[1];
            x[2] = next[2];
        }}
        r[j] = x[0];
        dr[j] = x[1];
        ddr[j] = x[2];
    }}
}}
#define BASE_START(v) ((v)->ref_t1)
"""

_C_CONSTANT = """\
/* The constant reference. */
static void base_reference(double t, const Variables *v, double r[NY], double dr[NY],
                           double ddr[NY])
{{
    const double value[NY] = {{{value}}};
    int j;
    (void)t;
    for (j = 0; j < NY; j++) {{
        r[j] = value[j];
        dr[j] = 0.0;
        ddr[j] = 0.0;
    }}
}}
#define BASE_START(v) 0.0
"""

_C_SCALED = """\
/* r(s t), dr = s r'(s t), ddr = s^2 r''(s t) (Remark 9). */
static void scaled_reference(double t, const Variables *v, double r[NY], double dr[NY],
                             double ddr[NY])
{
    const double s = v->time_scale;
    int j;
    base_reference(s * t, v, r, dr, ddr);
    for (j = 0; j < NY; j++) {
        dr[j] = s * dr[j];
        ddr[j] = s * s * ddr[j];
    }
}
#define SCALED_START(v) (BASE_START(v) / (v)->time_scale)
"""

_C_LEFT = """\
/* The left extension (Remark 10): from `start` at rest at the start time t0 a quintic joins
   the reference's r, dr, ddr at t0 + T; then the reference delayed by T. */
static void reference(double t, const Variables *v, double r[NY], double dr[NY],
                      double ddr[NY])
{{
    const double t0 = SCALED_START(v), T = v->left_extension, tau = t - t0;
    double r0[NY], dr0[NY], ddr0[NY];
    int j;{start_decl}
    if (!(tau < T)) {{
        scaled_reference(t - T, v, r, dr, ddr);
        return;
    }}
    scaled_reference(t0, v, r0, dr0, ddr0);
    for (j = 0; j < NY; j++) {{
        const double start = {start}, d = r0[j] - start, T2 = T * T;
        const double c3 = (20.0 * d - 8.0 * dr0[j] * T + ddr0[j] * T2) / (2.0 * T2 * T);
        const double c4 = (-30.0 * d + 14.0 * dr0[j] * T - 2.0 * ddr0[j] * T2) / (2.0 * T2 * T2);
        const double c5 = (12.0 * d - 6.0 * dr0[j] * T + ddr0[j] * T2) / (2.0 * T2 * T2 * T);
        const double x = tau, x2 = x * x;
        r[j] = start + x2 * x * (c3 + x * (c4 + x * c5));
        dr[j] = x2 * (3.0 * c3 + x * (4.0 * c4 + x * 5.0 * c5));
        ddr[j] = x * (6.0 * c3 + x * (12.0 * c4 + x * 20.0 * c5));
    }}
}}
"""


def _c_list(names: Sequence[str], prefix: str = "v->") -> str:
    return ", ".join(f"{prefix}{n}" for n in names)


def _expression_reference_c(ref: ReferenceExport, m: int) -> str:
    parts = ["/* The reference given by expressions of t (a missing dr or ddr is the central "
             "difference\n   of fmi_pd.scenario.factories.make_reference). */"]
    used = {f for f in ("fmin_nan", "fmax_nan")
            if any(f in expression_to_c(text, ref.block) for text in (*ref.r, *ref.dr, *ref.ddr))}
    if used:
        parts.append("/* min and max that propagate NaN, as numpy's minimum and maximum */")
    if "fmin_nan" in used:
        parts.append("static double fmin_nan(double a, double b) "
                     "{ return (a < b || a != a) ? a : b; }")
    if "fmax_nan" in used:
        parts.append("static double fmax_nan(double a, double b) "
                     "{ return (a > b || a != a) ? a : b; }")
    for j in range(m):
        parts.append(f"static double ref_r_{j}(double t) {{ return "
                     f"{expression_to_c(ref.r[j], ref.block)}; }}")
        if ref.dr:
            parts.append(f"static double ref_dr_{j}(double t) {{ return "
                         f"{expression_to_c(ref.dr[j], ref.block)}; }}")
        else:
            parts.append(f"static double ref_dr_{j}(double t) {{ return (ref_r_{j}(t + "
                         f"{DR_STEP!r}) - ref_r_{j}(t - {DR_STEP!r})) / (2.0 * {DR_STEP!r}); }}")
        if ref.ddr:
            parts.append(f"static double ref_ddr_{j}(double t) {{ return "
                         f"{expression_to_c(ref.ddr[j], ref.block)}; }}")
        else:
            parts.append(f"static double ref_ddr_{j}(double t) {{ return (ref_dr_{j}(t + "
                         f"{DDR_STEP!r}) - ref_dr_{j}(t - {DDR_STEP!r})) / "
                         f"(2.0 * {DDR_STEP!r}); }}")
    body = "\n".join(f"    r[{j}] = ref_r_{j}(t);\n    dr[{j}] = ref_dr_{j}(t);\n"
                     f"    ddr[{j}] = ref_ddr_{j}(t);" for j in range(m))
    parts.append("static void base_reference(double t, const Variables *v, double r[NY], "
                 "double dr[NY],\n                           double ddr[NY])\n{\n"
                 f"    (void)v;\n{body}\n}}\n#define BASE_START(v) 0.0\n")
    return "\n".join(parts)


def _reference_c(spec: ControllerSpec, layout: _Layout) -> str:
    ref, m = spec.reference, spec.m
    if ref.kind == "bessel":
        f1, f2, f3 = bessel_filter_coefficients(1.0)
        poles = np.roots([1.0, f3, f2, f1])
        if layout.ref_state0:
            rows = ", ".join(f"{{{_c_list(layout.ref_state0[q])}}}" for q in range(3))
            init = f"\n    const double init[3][NY] = {{{rows}}};"
            state0 = "init[0][j], init[1][j], init[2][j]"
        else:  # at rest at the first value, as bessel_reference
            init, state0 = "", "values[0][j], 0.0, 0.0"
        text = _C_BESSEL.format(
            K=len(ref.times), pole_re=", ".join(repr(float(p.real)) for p in poles),
            pole_im=", ".join(repr(float(p.imag)) for p in poles), f21=repr(f2 / f1),
            times=_c_list(layout.ref_times),
            values=", ".join(f"{{{_c_list(row)}}}" for row in layout.ref_values),
            init=init, state0=state0)
    elif ref.kind == "constant":
        text = _C_CONSTANT.format(value=_c_list(layout.ref_value))
    else:
        text = _expression_reference_c(ref, m)
    if ref.time_scale != 1.0:
        text += "\n" + _C_SCALED
    else:
        text += ("\n#define scaled_reference base_reference\n"
                 "#define SCALED_START(v) BASE_START(v)\n")
    if ref.left_extension > 0:
        if layout.left_start:
            decl = f"\n    const double starts[NY] = {{{_c_list(layout.left_start)}}};"
            text += "\n" + _C_LEFT.format(start_decl=decl, start="starts[j]")
        else:  # from r at the start, as left_extended
            text += "\n" + _C_LEFT.format(start_decl="", start="r0[j]")
    else:
        text += "\n#define reference scaled_reference\n"
    return text


def _law_c(spec: ControllerSpec, layout: _Layout) -> str:
    form = spec.gain.form
    lines = [
        "/* The PD law of eq. 18: e = r - y, de = dr - dy, u = G (2 a^2 e + 2 a de) + ug,",
        "   G = g G0 (the gain entries g G0_ij are formed first, as the Python law does). */",
        "static void pd_law(const Variables *v, const double r[NY], const double dr[NY],",
        "                   double e[NY], double de[NY], double u[NU])",
        "{",
        f"    const double y[NY] = {{{_c_list(layout.y)}}};",
        f"    const double dy[NY] = {{{_c_list(layout.dy)}}};",
        "    const double k1 = 2.0 * v->a, k2 = 2.0 * v->a * v->a;",
        "    double w[NY];",
        "    int i, j;",
    ]
    if form == "diagonal":
        lines.append(f"    const double G[NY] = {{{_c_list(n for row in layout.gain for n in row)}}};")
    elif form == "matrix":
        rows = ", ".join(f"{{{_c_list(row)}}}" for row in layout.gain)
        lines.append(f"    const double G[NU][NY] = {{{rows}}};")
    elif form.startswith("jacobian"):
        rows = ", ".join(f"{{{_c_list(row)}}}" for row in layout.jacobian)
        lines.append(f"    double J[NY][NY] = {{{rows}}};")
    if form == "jacobian_inverse":
        lines.append("    double Jinv[NY][NY];")
    if spec.compensation:
        lines.append(f"    const double ug[NU] = {{{_c_list(layout.ug)}}};")
    lines += [
        "    for (j = 0; j < NY; j++) {",
        "        e[j] = r[j] - y[j];",
        "        de[j] = dr[j] - dy[j];",
        "        w[j] = k2 * e[j] + k1 * de[j];",
        "    }",
    ]
    if form == "identity":
        lines.append("    for (i = 0; i < NU; i++) u[i] = v->g * w[i];")
    elif form == "diagonal":
        lines.append("    for (i = 0; i < NU; i++) u[i] = (v->g * G[i]) * w[i];")
    elif form == "matrix":
        lines += ["    for (i = 0; i < NU; i++) {", "        u[i] = 0.0;",
                  "        for (j = 0; j < NY; j++) u[i] += (v->g * G[i][j]) * w[j];", "    }"]
    elif form == "jacobian_transpose":
        lines += ["    /* G = g J^T (eq. 64) */", "    for (i = 0; i < NU; i++) {",
                  "        u[i] = 0.0;",
                  "        for (j = 0; j < NY; j++) u[i] += (v->g * J[j][i]) * w[j];", "    }"]
    else:
        lines += ["    /* G = g J^-1 (eq. 65); a singular J gives NaN or Inf, which the framework"
                  " reports */", "    invert(J, Jinv);", "    for (i = 0; i < NU; i++) {",
                  "        u[i] = 0.0;",
                  "        for (j = 0; j < NY; j++) u[i] += (v->g * Jinv[i][j]) * w[j];", "    }"]
    if spec.compensation:
        lines.append("    for (i = 0; i < NU; i++) u[i] = u[i] + ug[i];")
    lines.append("}")
    text = "\n".join(lines) + "\n"
    if form == "jacobian_inverse":
        text = _C_INVERT + "\n" + text
    return text


_C_INVERT = """\
/* inv = J^-1 by Gauss-Jordan elimination with partial pivoting (J is overwritten). */
static void invert(double J[NY][NY], double inv[NY][NY])
{
    int i, j, k;
    for (i = 0; i < NY; i++)
        for (j = 0; j < NY; j++) inv[i][j] = i == j ? 1.0 : 0.0;
    for (k = 0; k < NY; k++) {
        int p = k;
        double pivot;
        for (i = k + 1; i < NY; i++)
            if (fabs(J[i][k]) > fabs(J[p][k])) p = i;
        for (j = 0; j < NY; j++) {
            double t = J[k][j];
            J[k][j] = J[p][j];
            J[p][j] = t;
            t = inv[k][j];
            inv[k][j] = inv[p][j];
            inv[p][j] = t;
        }
        pivot = J[k][k];
        for (j = 0; j < NY; j++) {
            J[k][j] /= pivot;
            inv[k][j] /= pivot;
        }
        for (i = 0; i < NY; i++) {
            const double f = J[i][k];
            if (i == k) continue;
            for (j = 0; j < NY; j++) {
                J[i][j] -= f * J[k][j];
                inv[i][j] -= f * inv[k][j];
            }
        }
    }
}
"""


def _checks_c(spec: ControllerSpec, layout: _Layout) -> list[tuple[str, str]]:
    """(C condition that must hold, message) for the parameters, at initialization."""
    checks = [("v->a > 0.0", "parameter 'a' must be > 0")]
    ref = spec.reference
    if ref.kind == "bessel":
        checks.append(("v->omega_b > 0.0", "parameter 'omega_b' must be > 0"))
        checks += [(f"v->{a} < v->{b}", f"breakpoints '{a}' < '{b}' must increase")
                   for a, b in zip(layout.ref_times, layout.ref_times[1:])]
    if ref.time_scale != 1.0:
        checks.append(("v->time_scale > 0.0", "parameter 'time_scale' must be > 0"))
    if ref.left_extension > 0:
        checks.append(("v->left_extension > 0.0", "parameter 'left_extension' must be > 0"))
    if layout.pwm is not None:
        checks += [("v->pwm_step > 0.0", "parameter 'pwm_step' must be > 0"),
                   ("v->pwm_u_max > v->pwm_u_min", "parameter 'pwm_u_max' must exceed 'pwm_u_min'"),
                   ("lround(v->pwm_period / v->pwm_step) >= 1 && "
                    "fabs((double)lround(v->pwm_period / v->pwm_step) * v->pwm_step - "
                    "v->pwm_period) <= 1e-9 * v->pwm_period",
                    "parameter 'pwm_period' must be a positive multiple of 'pwm_step'")]
    if layout.motor is not None:
        checks += [("v->motor_R > 0.0", "parameter 'motor_R' must be > 0"),
                   ("v->motor_L > 0.0", "parameter 'motor_L' must be > 0")]
    return checks


def _hook_c(spec: ControllerSpec, layout: _Layout) -> str:
    checks = "\n".join(f"        if (!({cond})) return \"{message}\";"
                        for cond, message in _checks_c(spec, layout))
    pwm = layout.pwm
    lines = [
        "/* At a communication point (fmi_pd_model.h): the parameters are checked at the end of",
        "   initialization." + ("" if pwm is None else " The PWM samples its input at the start "
                               "of each period, from the\n   inputs held over the step just "
                               "ended, and latches its output for the next step."),
        "   */",
        "const char *model_communication_point(double time, Variables *v, int initialization)",
        "{",
        "    if (initialization) {",
        checks,
    ]
    if pwm is None:
        lines += ["    }", "    (void)time;", "    return NULL;", "}"]
        return "\n".join(lines) + "\n"
    quantize = "        high = high >= 0.5 ? 1.0 : 0.0; /* switch on the grid only */\n" \
        if pwm.quantize else ""
    lines += [
        "        v->pwm_t0 = time;",
        "    } else if (fabs(time - v->pwm_t - v->pwm_step) > 1e-9 * fmax(v->pwm_step, "
        "fabs(time))) {",
        "        return \"the communication step differs from parameter 'pwm_step' (the PWM "
        "averages its output over steps of pwm_step)\";",
        "    }",
        "    v->pwm_t = time;",
        "    {",
        "        const double h = v->pwm_step, span = v->pwm_u_max - v->pwm_u_min;",
        "        const long k = lround(v->pwm_period / h);",
        "        const long j = lround((time - v->pwm_t0) * (1.0 / h)) % k; /* the step in "
        "its period */",
        "        double high;",
        "        if (j == 0) {",
        "            double r[NY], dr[NY], ddr[NY], e[NY], de[NY], u[NU], delta;",
        "            reference(time, v, r, dr, ddr);",
        "            pd_law(v, r, dr, e, de, u);",
        "            delta = (u[0] - v->pwm_u_min) / span;",
        "            v->pwm_duty = delta < 0.0 ? 0.0 : delta > 1.0 ? 1.0 : delta;",
        "        }",
        "        high = v->pwm_duty * (double)k - (double)j; /* the part of the step that is "
        "high */",
        quantize + "        v->pwm_y = high >= 1.0   ? v->pwm_u_max",
        "                   : high <= 0.0 ? v->pwm_u_min",
        "                                 : v->pwm_u_min + span * high;",
        "    }",
        "    return NULL;",
        "}",
    ]
    return "\n".join(lines) + "\n"


def _equations_c(spec: ControllerSpec, layout: _Layout) -> str:
    m, r = spec.m, spec.r
    lines = [
        "void model_equations(double time, Variables *v)",
        "{",
        "    double r[NY], dr[NY], ddr[NY], e[NY], de[NY], u[NU];",
        "    reference(time, v, r, dr, ddr);",
        "    pd_law(v, r, dr, e, de, u);",
    ]
    for j, (en, den, rn, drn) in enumerate(zip(_names("e", m), _names("de", m), _names("r", m),
                                               _names("dr", m))):
        lines += [f"    v->{en} = e[{j}];", f"    v->{den} = de[{j}];", f"    v->{rn} = r[{j}];",
                  f"    v->{drn} = dr[{j}];"]
    if not spec.actuators:
        lines += [f"    v->{n} = u[{i}];" for i, n in enumerate(_names("u", r))]
    else:
        lines.append("    v->u_pd = u[0];")
    if layout.pwm is not None:
        lines += ["    /* the PWM's discrete states change only at communication points */",
                  "    v->der_pwm_duty = 0.0;", "    v->der_pwm_y = 0.0;",
                  "    v->der_pwm_t0 = 0.0;", "    v->der_pwm_t = 0.0;"]
        if layout.motor is None:
            lines.append("    v->u = v->pwm_y;")
    if layout.motor is not None:
        drive = "v->pwm_y" if layout.pwm is not None else "u[0]"
        lines += [
            "    { /* the DC motor of eq. A10: du/dt = -(R/L) u - (H^2/L) dy + (H g/L) v */",
            "        const double ma = v->motor_R / v->motor_L;",
            "        const double mb = v->motor_H * v->motor_H / v->motor_L;",
            "        const double mc = v->motor_H * v->motor_g / v->motor_L;",
            f"        v->der_u = -ma * v->u - mb * v->{layout.dy[0]} + mc * {drive};",
            "    }",
        ]
    lines.append("}")
    return "\n".join(lines) + "\n"


def controller_sources(spec: ControllerSpec) -> dict[str, str]:
    """The model folder of `spec`: ``{"model.toml": ..., "model.c": ...}`` (checked first)."""
    check_spec(spec)
    layout = _layout(spec)
    c = "\n".join([_C_HEAD.format(name=spec.name, m=spec.m, r=spec.r),
                   _reference_c(spec, layout), _law_c(spec, layout), _hook_c(spec, layout),
                   _equations_c(spec, layout)])
    return {"model.toml": _model_toml(spec, layout), "model.c": c}
