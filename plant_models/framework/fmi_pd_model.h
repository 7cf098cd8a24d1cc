/*
 * What a plant model sees: its variables (the generated struct `Variables`, one double per
 * variable declared in model.toml, an array of doubles per array state; Integer and Boolean
 * outputs are doubles too) and the one function it defines.
 */
#ifndef FMI_PD_MODEL_H
#define FMI_PD_MODEL_H

#include <math.h>
#include <stddef.h>

#include "model_variables.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

/* Compute every derivative `der_x` and every output from time, states, inputs, parameters. */
void model_equations(double time, Variables *v);

/* Optional (model_support.c has a default that does nothing): called when a Co-Simulation
   instance arrives at a communication point, at the end of initialization (`initialization`
   1) and of every doStep (0), with the inputs it had over the step, before the outputs there
   are computed. A model with sampled parts (an exported controller's PWM) latches its
   discrete variables here (local states whose derivative is zero). Returns NULL, or why the
   model cannot go on (the FMI call then fails with that message). */
const char *model_communication_point(double time, Variables *v, int initialization);

/* The role of a variable, from its table in model.toml. */
typedef enum { KIND_PARAMETER, KIND_INPUT, KIND_STATE, KIND_DERIVATIVE, KIND_OUTPUT } VariableKind;

/* The type of a variable: Real (FMI 3.0 Float64), Integer (Int32) or Boolean. */
typedef enum { TYPE_REAL, TYPE_INTEGER, TYPE_BOOLEAN } VariableType;

/* One scalar: a scalar variable, or one element of an array state (a slot). */
typedef struct {
    const char *name;  /* FMI 2.0 name: "y", "x[2]", "der(x[2])" */
    size_t offset;     /* offsetof(Variables, field) (+ the element's offset) */
    VariableKind kind;
    VariableType type;
    int discrete;      /* a discrete input (Model Exchange: set in Event Mode only) */
    unsigned size;     /* the number of elements of its variable (1: a scalar) */
    unsigned element;  /* its index in its variable (0 for the first, the FMI 3.0 vr) */
} VariableInfo;

/* Generated tables (model_variables.c), indexed by slot (the FMI 2.0 value reference). */
extern const VariableInfo model_variables[N_VARIABLES];
extern const Variables model_start;
extern const unsigned model_states[N_STATES + 1];      /* value references of the states */
extern const unsigned model_derivatives[N_STATES + 1]; /* ... and of their derivatives */

#endif
