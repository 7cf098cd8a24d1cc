/* What the plant FMUs share whatever their FMI version: numerics and FMI logic (see
   model_support.h). */
#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "model_support.h"

/* -------------------------------------------------------------------- numerics -- */

double *variable_value(Variables *v, unsigned vr)
{
    return (double *)((char *)v + model_variables[vr].offset);
}

const char *variable_kind_name(VariableKind kind)
{
    switch (kind) {
    case KIND_PARAMETER: return "parameter";
    case KIND_INPUT: return "input";
    case KIND_STATE: return "state";
    case KIND_DERIVATIVE: return "derivative";
    case KIND_OUTPUT: return "output";
    }
    return "variable";
}

int variable_is_computed(VariableKind kind)
{
    return kind == KIND_DERIVATIVE || kind == KIND_OUTPUT;
}

int evaluate_equations(Variables *v, double time)
{
    unsigned vr;
    model_equations(time, v);
    for (vr = 0; vr < N_VARIABLES; vr++) {
        if (!isfinite(*variable_value(v, vr))) return (int)vr;
    }
    return -1;
}

int rk4_step(Variables *v, double t, double dt, double *failed_at)
{
    double x0[N_STATES + 1], k[4][N_STATES + 1];
    static const double stage[4] = {0.0, 0.5, 0.5, 1.0};
    int i, j, bad;

    for (j = 0; j < N_STATES; j++) x0[j] = *variable_value(v, model_states[j]);
    for (i = 0; i < 4; i++) {
        if (i > 0) {
            for (j = 0; j < N_STATES; j++)
                *variable_value(v, model_states[j]) = x0[j] + stage[i] * dt * k[i - 1][j];
        }
        bad = evaluate_equations(v, t + stage[i] * dt);
        if (bad >= 0) {
            *failed_at = t + stage[i] * dt;
            return bad;
        }
        for (j = 0; j < N_STATES; j++) k[i][j] = *variable_value(v, model_derivatives[j]);
    }
    for (j = 0; j < N_STATES; j++)
        *variable_value(v, model_states[j]) =
            x0[j] + dt / 6.0 * (k[0][j] + 2.0 * k[1][j] + 2.0 * k[2][j] + k[3][j]);
    return -1;
}

int central_difference(const Variables *v, double time, const unsigned known[], size_t n_known,
                       const double seed[], const unsigned unknown[], size_t n_unknown,
                       double sensitivity[])
{
    Variables plus = *v, minus = *v;
    double scale = 1.0, direction = 0.0, h;
    size_t i;
    int bad;

    for (i = 0; i < n_known; i++) {
        scale = fmax(scale, fabs(*variable_value(&plus, known[i])));
        direction = fmax(direction, fabs(seed[i]));
    }
    if (direction == 0.0) {
        for (i = 0; i < n_unknown; i++) sensitivity[i] = 0.0;
        return -1;
    }
    h = cbrt(DBL_EPSILON) * scale / direction;
    for (i = 0; i < n_known; i++) {
        *variable_value(&plus, known[i]) += h * seed[i];
        *variable_value(&minus, known[i]) -= h * seed[i];
    }
    if ((bad = evaluate_equations(&plus, time)) >= 0) return bad;
    if ((bad = evaluate_equations(&minus, time)) >= 0) return bad;
    for (i = 0; i < n_unknown; i++)
        sensitivity[i] = (*variable_value(&plus, unknown[i]) -
                          *variable_value(&minus, unknown[i])) / (2.0 * h);
    return -1;
}

/* ------------------------------------------------------------------- FMI logic -- */

#define REQUIRE_POINTER(p, function, what)                                                   \
    if ((p) == NULL) return null_argument(m, (function), (what))

const char *const log_category_names[N_LOG_CATEGORIES] = {
    "logCalls", "logStatusWarning", "logStatusError"};

/* A message in `category`, if the importer enabled it. */
static void log_message(const Instance *m, Status status, LogCategory category,
                        const char *format, ...) PRINTF_LIKE(4, 5);

static void log_message(const Instance *m, Status status, LogCategory category,
                        const char *format, ...)
{
    char message[MESSAGE_SIZE];
    va_list args;
    if (!m->log_on[category]) return;
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    fmi_version.log(m, status, category, message);
}

void log_call(const Instance *m, const char *function)
{
    log_message(m, OK, LOG_CALLS, "%s", function);
}

Status error(const Instance *m, const char *format, ...)
{
    char message[MESSAGE_SIZE];
    va_list args;
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    log_message(m, Error, LOG_ERROR, "%s", message);
    return Error;
}

Status null_argument(const Instance *m, const char *function, const char *what)
{
    return error(m, "%s: %s is NULL", function, what);
}

static const char *state_name(int state)
{
    int i;
    for (i = 0; i < N_MACHINE_STATES; i++) {
        if (state == 1 << i) return fmi_version.state_names[i];
    }
    return "unknown";
}

int allowed(const Instance *m, const char *function, int mask)
{
    if (m == NULL) return 0;
    log_call(m, function);
    if (!(m->s.state & mask)) {
        error(m, "%s must not be called in state '%s'", function, state_name(m->s.state));
        return 0;
    }
    if ((mask & ME_ONLY) && m->type != MODEL_EXCHANGE) {
        error(m, "%s is a Model Exchange function; this instance is Co-Simulation", function);
        return 0;
    }
    if ((mask & CS_ONLY) && m->type != CO_SIMULATION) {
        error(m, "%s is a Co-Simulation function; this instance is Model Exchange", function);
        return 0;
    }
    return 1;
}

/* The default of a model without sampled parts (fmi_pd_model.h); a model that defines its
   own takes precedence over this weak definition. */
#if defined(__GNUC__) || defined(__clang__)
__attribute__((weak))
#endif
const char *model_communication_point(double time, Variables *v, int initialization)
{
    (void)time;
    (void)v;
    (void)initialization;
    return NULL;
}

/* The model's hook at a communication point; a refusal is an error of `function`. */
static Status communication_point(Instance *m, const char *function, int initialization)
{
    const char *why = model_communication_point(m->s.time, &m->s.v, initialization);
    return why == NULL ? OK : error(m, "%s: %s at t = %.17g", function, why, m->s.time);
}

/* ------------------------------------------------------------------ the equations -- */

/* The error of a NaN or Inf of variable `vr` in `v` at `time`. */
static Status non_finite(const Instance *m, const char *function, Variables *v, int vr,
                         double time)
{
    double x = *variable_value(v, (unsigned)vr);
    return error(m, "%s: %s '%s' is %s at t = %.17g", function,
                 variable_kind_name(model_variables[vr].kind), model_variables[vr].name,
                 isnan(x) ? "NaN" : "infinite", time);
}

Status update(Instance *m, const char *function)
{
    int bad;
    if (!m->s.dirty) return OK;
    bad = evaluate_equations(&m->s.v, m->s.time);
    if (bad >= 0) return non_finite(m, function, &m->s.v, bad, m->s.time);
    m->s.dirty = 0;
    return OK;
}

/* One RK4 step of size dt; a NaN or Inf names the variable. */
static Status integrate(Instance *m, double t, double dt, const char *function)
{
    double failed_at = t;
    int bad = rk4_step(&m->s.v, t, dt, &failed_at);
    return bad < 0 ? OK : non_finite(m, function, &m->s.v, bad, failed_at);
}

/* ------------------------------------------------- instance and common functions -- */

void init_instance(Instance *m, const char *name, Interface type, int logging_on)
{
    snprintf(m->instance_name, sizeof m->instance_name, "%s", name ? name : MODEL_IDENTIFIER);
    m->type = type;
    m->log_on[LOG_CALLS] = logging_on;
    m->log_on[LOG_WARNING] = 1;
    m->log_on[LOG_ERROR] = 1;
    reset_instance(m);
}

Status instantiated(const Instance *m, const char *function, const char *what,
                    const char *token)
{
    if (token == NULL || strcmp(token, MODEL_GUID) != 0)
        return error(m, "%s: %s '%s' does not match this binary's '%s'", function, what,
                     token ? token : "(null)", MODEL_GUID);
    log_call(m, function);
    return OK;
}

void reset_instance(Instance *m)
{
    m->s.v = model_start;
    m->s.time = 0.0;
    m->s.state = Instantiated;
    m->s.dirty = 1;
    m->last_successful_time = 0.0;
    m->terminated = 0;
}

Status set_debug_logging(Instance *m, const char *function, int on, size_t n,
                         const char *const categories[])
{
    size_t i;
    int j;
    if (n == 0) {
        for (j = 0; j < N_LOG_CATEGORIES; j++) m->log_on[j] = on;
        return OK;
    }
    REQUIRE_POINTER(categories, function, "categories");
    for (i = 0; i < n; i++) {
        int found = 0;
        for (j = 0; j < N_LOG_CATEGORIES; j++) {
            if (categories[i] != NULL && strcmp(categories[i], log_category_names[j]) == 0) {
                m->log_on[j] = on;
                found = 1;
            }
        }
        if (!found)
            return error(m, "%s: unknown log category '%s'", function,
                         categories[i] ? categories[i] : "(null)");
    }
    return OK;
}

Status set_start_time(Instance *m, const char *function, double start, int stop_defined,
                      double stop)
{
    if (!isfinite(start)) return error(m, "%s: startTime is not finite", function);
    if (stop_defined && !(stop >= start))
        return error(m, "%s: stopTime %g is before startTime %g", function, stop, start);
    m->s.time = start;
    m->last_successful_time = start;
    m->s.dirty = 1;
    return OK;
}

Status exit_initialization(Instance *m, const char *function)
{
    if (m->type == CO_SIMULATION && !(m->s.v.solver_step > 0.0))
        return error(m, "%s: parameter 'solver_step' must be > 0, is %g", function,
                     m->s.v.solver_step);
    m->s.dirty = 1;
    if (m->type == CO_SIMULATION && communication_point(m, function, 1) != OK) return Error;
    return update(m, function);
}

/* ------------------------------------------------------- getting and setting -- */

const char *variable_type_name(VariableType type)
{
    int fmi3 = fmi_version.has_arrays;
    switch (type) {
    case TYPE_REAL: return fmi3 ? "Float64" : "Real";
    case TYPE_INTEGER: return fmi3 ? "Int32" : "Integer";
    case TYPE_BOOLEAN: return "Boolean";
    }
    return "variable";
}

const char *article(const char *word)
{
    return word[0] != '\0' && strchr("AEIOU", word[0]) != NULL ? "an" : "a";
}

/* The number of values of value reference `vr` (a valid one): its variable's elements where
   a value reference is a whole array (FMI 3.0), else 1. */
static size_t values_of(unsigned vr)
{
    if (vr == TIME_VR && fmi_version.has_time_variable) return 1;
    return fmi_version.has_arrays ? model_variables[vr].size : 1;
}

/* The value references of a get or set of `type` and the count of their values; `time`
   (where the version has it) only where `time_readable`. */
static Status check_references(const Instance *m, const char *function, VariableType type,
                               const unsigned vr[], size_t nvr, const void *values,
                               size_t n_values, int time_readable)
{
    /* the highest value reference */
    const unsigned last = fmi_version.has_time_variable ? TIME_VR : (unsigned)N_VARIABLES - 1;
    size_t i, count = 0;
    if (nvr > 0) REQUIRE_POINTER(vr, function, "the value-reference array");
    for (i = 0; i < nvr; i++) {
        if (vr[i] == TIME_VR && fmi_version.has_time_variable) {
            if (!time_readable)
                return error(m, "%s: value reference %u is the independent variable 'time', "
                                "which cannot be used here",
                             function, vr[i]);
            if (type != TYPE_REAL)
                return error(m, "%s: 'time' (value reference %u) is a Float64, not a %s",
                             function, vr[i], variable_type_name(type));
        } else if (vr[i] >= N_VARIABLES ||
                   (fmi_version.has_arrays && model_variables[vr[i]].element != 0)) {
            return error(m, "%s: unknown value reference %u (this FMU has 0..%u)", function,
                         vr[i], last);
        } else if (model_variables[vr[i]].type != type) {
            const char *actual = variable_type_name(model_variables[vr[i]].type);
            return error(m, "%s: variable '%s' (value reference %u) is %s %s, not %s %s",
                         function, model_variables[vr[i]].name, vr[i], article(actual), actual,
                         article(variable_type_name(type)), variable_type_name(type));
        }
        count += values_of(vr[i]);
    }
    if (n_values != count)
        return error(m, "%s: nValues = %lu, but %lu value references were given (with %lu "
                        "values)",
                     function, (unsigned long)n_values, (unsigned long)nvr,
                     (unsigned long)count);
    if (count > 0) REQUIRE_POINTER(values, function, "the value array");
    return OK;
}

/* Value j of `values`, an array of `type` of the version, as a double and back. */
static double load(VariableType type, const void *values, size_t j)
{
    if (type == TYPE_REAL) return ((const double *)values)[j];
    if (type == TYPE_INTEGER) return (double)((const int *)values)[j];
    if (fmi_version.boolean_size == 1) return ((const unsigned char *)values)[j] != 0;
    return ((const int *)values)[j] != 0;
}

static void store(VariableType type, void *values, size_t j, double x)
{
    if (type == TYPE_REAL)
        ((double *)values)[j] = x;
    else if (type == TYPE_INTEGER)
        ((int *)values)[j] = (int)x;
    else if (fmi_version.boolean_size == 1)
        ((unsigned char *)values)[j] = x != 0.0;
    else
        ((int *)values)[j] = x != 0.0;
}

Status get_values(Instance *m, const char *function, VariableType type, const unsigned vr[],
                  size_t nvr, void *values, size_t n_values)
{
    size_t i, k, j = 0;
    if (check_references(m, function, type, vr, nvr, values, n_values, 1) != OK) return Error;
    if (m->s.state != ErrorState && update(m, function) != OK) return Error;
    for (i = 0; i < nvr; i++) {
        if (vr[i] == TIME_VR && fmi_version.has_time_variable) {
            store(type, values, j++, m->s.time);
            continue;
        }
        for (k = 0; k < values_of(vr[i]); k++)
            store(type, values, j++, *variable_value(&m->s.v, vr[i] + (unsigned)k));
    }
    return OK;
}

Status get_reals(Instance *m, const char *function, const unsigned vr[], size_t nvr,
                 double values[], size_t n_values)
{
    return get_values(m, function, TYPE_REAL, vr, nvr, values, n_values);
}

/* Which variables may be set in the instance's state (FMI 2.0 section 2.2.7, FMI 3.0 2.3). */
static Status check_settable(const Instance *m, const char *function, unsigned vr)
{
    const VariableInfo *info = &model_variables[vr];
    const char *fmi = fmi_version.prefix;
    int before_init = m->s.state & fmi_version.before_initialization;
    if (info->kind == KIND_INPUT && info->discrete && m->type == MODEL_EXCHANGE &&
        !before_init && !(m->s.state & fmi_version.event_mode))
        return error(m, "%s: '%s' is a discrete input: Model Exchange sets it in Event Mode "
                        "only (%sEnterEventMode first)",
                     function, info->name, fmi);
    if (info->kind == KIND_INPUT) return OK;
    if ((info->kind == KIND_PARAMETER || info->kind == KIND_STATE) && before_init) return OK;
    if (info->kind == KIND_PARAMETER)
        return error(m, "%s: parameter '%s' is fixed: set it before %sExitInitializationMode",
                     function, info->name, fmi);
    if (info->kind == KIND_STATE)
        return error(m, "%s: state '%s' can only be set before %sExitInitializationMode "
                        "(Model Exchange: %sSetContinuousStates)",
                     function, info->name, fmi, fmi);
    return error(m, "%s: %s '%s' (value reference %u) is computed by the FMU and cannot be set",
                 function, variable_kind_name(info->kind), info->name, vr);
}

Status set_values(Instance *m, const char *function, VariableType type, const unsigned vr[],
                  size_t nvr, const void *values, size_t n_values)
{
    size_t i, k, j = 0;
    if (check_references(m, function, type, vr, nvr, values, n_values, 0) != OK) return Error;
    for (i = 0; i < nvr; i++) {
        if (check_settable(m, function, vr[i]) != OK) return Error;
        for (k = 0; k < values_of(vr[i]); k++, j++) {
            double x = load(type, values, j);
            if (!isfinite(x))
                return error(m, "%s: value of %s '%s' is %s", function,
                             variable_kind_name(model_variables[vr[i]].kind),
                             model_variables[vr[i] + k].name, isnan(x) ? "NaN" : "infinite");
        }
    }
    for (i = 0, j = 0; i < nvr; i++) {
        for (k = 0; k < values_of(vr[i]); k++)
            *variable_value(&m->s.v, vr[i] + (unsigned)k) = load(type, values, j++);
    }
    if (nvr > 0) m->s.dirty = 1;
    return OK;
}

Status set_reals(Instance *m, const char *function, const unsigned vr[], size_t nvr,
                 const double values[], size_t n_values)
{
    return set_values(m, function, TYPE_REAL, vr, nvr, values, n_values);
}

int termination_requested(const Instance *m)
{
#ifdef TERMINATE_WHEN_VR
    return *variable_value((Variables *)&m->s.v, TERMINATE_WHEN_VR) > 0.0;
#else
    (void)m;
    return 0;
#endif
}

/* ---------------------------------------------------------------- FMU states -- */

/* A serialized FMU state is this header, then the Snapshot's bytes. */
typedef struct {
    unsigned magic; /* fmi_version.serial_magic */
    unsigned size;  /* sizeof(Snapshot) */
    char token[64]; /* MODEL_GUID */
} SerialHeader;

#define SERIAL_SIZE (sizeof(SerialHeader) + sizeof(Snapshot))

/* The memory of FMU state `state`, new if it is NULL. */
static Snapshot *snapshot_memory(const Instance *m, void *state)
{
    return state != NULL ? (Snapshot *)state
                         : (Snapshot *)fmi_version.allocate(m, sizeof(Snapshot));
}

Status get_fmu_state(Instance *m, const char *function, void **state)
{
    Snapshot *snapshot;
    REQUIRE_POINTER(state, function, fmi_version.state_argument);
    snapshot = snapshot_memory(m, *state);
    if (snapshot == NULL) return error(m, "%s: out of memory", function);
    *snapshot = m->s;
    *state = snapshot;
    return OK;
}

Status set_fmu_state(Instance *m, const char *function, const void *state)
{
    REQUIRE_POINTER(state, function, fmi_version.state_argument);
    m->s = *(const Snapshot *)state;
    m->last_successful_time = m->s.time;
    return OK;
}

Status free_fmu_state(Instance *m, const char *function, void **state)
{
    REQUIRE_POINTER(state, function, fmi_version.state_argument);
    fmi_version.release(m, *state);
    *state = NULL;
    return OK;
}

Status serialized_size(const Instance *m, const char *function, const void *state,
                       size_t *size)
{
    REQUIRE_POINTER(state, function, fmi_version.state_argument);
    REQUIRE_POINTER(size, function, "size");
    *size = SERIAL_SIZE;
    return OK;
}

Status serialize_state(const Instance *m, const char *function, const void *state,
                       void *bytes, size_t size)
{
    SerialHeader header;
    REQUIRE_POINTER(state, function, fmi_version.state_argument);
    REQUIRE_POINTER(bytes, function, "serializedState");
    if (size < SERIAL_SIZE)
        return error(m, "%s: buffer of %lu bytes is too small (%lu needed)", function,
                     (unsigned long)size, (unsigned long)SERIAL_SIZE);
    memset(&header, 0, sizeof header);
    header.magic = fmi_version.serial_magic;
    header.size = (unsigned)sizeof(Snapshot);
    snprintf(header.token, sizeof header.token, "%s", MODEL_GUID);
    memcpy(bytes, &header, sizeof header);
    memcpy((char *)bytes + sizeof header, state, sizeof(Snapshot));
    return OK;
}

Status deserialize_state(Instance *m, const char *function, const void *bytes, size_t size,
                         void **state)
{
    SerialHeader header;
    Snapshot *snapshot;
    REQUIRE_POINTER(bytes, function, "serializedState");
    REQUIRE_POINTER(state, function, fmi_version.state_argument);
    if (size != SERIAL_SIZE)
        return error(m, "%s: %lu bytes given, a state of this FMU has %lu", function,
                     (unsigned long)size, (unsigned long)SERIAL_SIZE);
    memcpy(&header, bytes, sizeof header);
    if (header.magic != fmi_version.serial_magic || header.size != sizeof(Snapshot) ||
        strncmp(header.token, MODEL_GUID, sizeof header.token) != 0)
        return error(m, "%s: the bytes are not a state of this FMU", function);
    snapshot = snapshot_memory(m, *state);
    if (snapshot == NULL) return error(m, "%s: out of memory", function);
    memcpy(snapshot, (const char *)bytes + sizeof header, sizeof(Snapshot));
    *state = snapshot;
    return OK;
}

/* ---------------------------------------------------- directional derivatives -- */

/* The slots of value references `vr` (each a whole variable: its elements), in `slots`
   (n_values of them, as check_references counted). */
static void expand(const unsigned vr[], size_t nvr, unsigned slots[])
{
    size_t i, k, j = 0;
    for (i = 0; i < nvr; i++) {
        for (k = 0; k < values_of(vr[i]); k++) slots[j++] = vr[i] + (unsigned)k;
    }
}

Status directional_derivative(const Instance *m, const char *function, const unsigned unknown[],
                              size_t n_unknown, double sensitivity[], size_t n_sensitivity,
                              const unsigned known[], size_t n_known, const double seed[],
                              size_t n_seed)
{
    size_t i;
    int bad;
    unsigned *slots;
    Status status = OK;
    if (check_references(m, function, TYPE_REAL, unknown, n_unknown, sensitivity,
                         n_sensitivity, 0) != OK ||
        check_references(m, function, TYPE_REAL, known, n_known, seed, n_seed, 0) != OK)
        return Error;
    /* the slots of the unknowns, then of the knowns */
    slots = (unsigned *)fmi_version.allocate(m, (n_sensitivity + n_seed + 1) * sizeof(unsigned));
    if (slots == NULL) return error(m, "%s: out of memory", function);
    expand(unknown, n_unknown, slots);
    expand(known, n_known, slots + n_sensitivity);
    for (i = 0; i < n_seed && status == OK; i++) {
        VariableKind kind = model_variables[slots[n_sensitivity + i]].kind;
        if (variable_is_computed(kind))
            status = error(m, "%s: known '%s' is a %s, not a state, input or parameter",
                           function, model_variables[slots[n_sensitivity + i]].name,
                           variable_kind_name(kind));
        else if (!isfinite(seed[i]))
            status = error(m, "%s: %s[%lu] is not finite", function, fmi_version.seed_argument,
                           (unsigned long)i);
    }
    if (status == OK) {
        bad = central_difference(&m->s.v, m->s.time, slots + n_sensitivity, n_seed, seed, slots,
                                 n_sensitivity, sensitivity);
        if (bad >= 0)
            status = error(m, "%s: %s '%s' is not finite near the point (t = %.17g)", function,
                           variable_kind_name(model_variables[bad].kind),
                           model_variables[bad].name, m->s.time);
    }
    fmi_version.release(m, slots);
    return status;
}

/* ------------------------------------------------------------- Model Exchange -- */

Status set_time(Instance *m, const char *function, double time)
{
    if (!isfinite(time)) return error(m, "%s: time is not finite", function);
    m->s.time = time;
    m->s.dirty = 1;
    return OK;
}

/* An array of the continuous states (or their derivatives or nominals) with its length. */
static Status check_nx(const Instance *m, const char *function, const void *array, size_t nx)
{
    if (nx != N_STATES)
        return error(m, "%s: %s = %lu, but this FMU has %d continuous states", function,
                     fmi_version.n_states_argument, (unsigned long)nx, N_STATES);
    if (nx > 0 && array == NULL) return error(m, "%s: the array is NULL", function);
    return OK;
}

Status set_continuous_states(Instance *m, const char *function, const double x[], size_t nx)
{
    size_t i;
    if (check_nx(m, function, x, nx) != OK) return Error;
    for (i = 0; i < nx; i++) {
        if (!isfinite(x[i]))
            return error(m, "%s: state '%s' is %s", function,
                         model_variables[model_states[i]].name, isnan(x[i]) ? "NaN" : "infinite");
    }
    for (i = 0; i < nx; i++) *variable_value(&m->s.v, model_states[i]) = x[i];
    m->s.dirty = 1;
    return OK;
}

Status get_derivatives(Instance *m, const char *function, double derivatives[], size_t nx)
{
    size_t i;
    if (check_nx(m, function, derivatives, nx) != OK) return Error;
    if (m->s.state != ErrorState && update(m, function) != OK) {
        m->s.state = ErrorState;
        return Error;
    }
    for (i = 0; i < nx; i++) derivatives[i] = *variable_value(&m->s.v, model_derivatives[i]);
    return OK;
}

Status get_continuous_states(Instance *m, const char *function, double x[], size_t nx)
{
    size_t i;
    if (check_nx(m, function, x, nx) != OK) return Error;
    for (i = 0; i < nx; i++) x[i] = *variable_value(&m->s.v, model_states[i]);
    return OK;
}

Status get_nominals(const Instance *m, const char *function, double nominals[], size_t nx)
{
    size_t i;
    if (check_nx(m, function, nominals, nx) != OK) return Error;
    for (i = 0; i < nx; i++) nominals[i] = 1.0;
    return OK;
}

Status no_event_indicators(const Instance *m, const char *function, size_t n)
{
    if (n != 0)
        return error(m, "%s: %s = %lu, but this FMU has no event indicators", function,
                     fmi_version.n_indicators_argument, (unsigned long)n);
    return OK;
}

/* --------------------------------------------------------------- Co-Simulation -- */

Status no_output_derivatives(const Instance *m, const char *function, size_t nvr)
{
    if (nvr == 0) return OK;
    return error(m, "%s: this FMU provides no output derivatives (maxOutputDerivativeOrder = 0)",
                 function);
}

Status do_step(Instance *m, const char *function, double t0, double h)
{
    double dt, tolerance;
    long n, k;
    if (!isfinite(t0) || !isfinite(h)) return error(m, "%s: non-finite time or step", function);
    if (h < 0.0) return error(m, "%s: communicationStepSize %g is negative", function, h);
    tolerance = 1e-9 * fmax(1.0, fabs(m->s.time));
    if (fabs(t0 - m->s.time) > tolerance)
        return error(m, "%s: currentCommunicationPoint %.17g does not match the FMU's time "
                        "%.17g (the previous step ended there)",
                     function, t0, m->s.time);
    n = (long)ceil(h / m->s.v.solver_step * (1.0 - 1e-12));
    if (n < 1) n = 1;
    dt = h / (double)n;
    for (k = 0; k < n; k++) {
        if (integrate(m, t0 + (double)k * dt, dt, function) != OK) {
            m->s.state = ErrorState;
            return Error;
        }
    }
    m->s.time = t0 + h;
    m->s.dirty = 1;
    if (communication_point(m, function, 0) != OK || update(m, function) != OK) {
        m->s.state = ErrorState;
        return Error;
    }
    m->last_successful_time = m->s.time;
    return OK;
}
