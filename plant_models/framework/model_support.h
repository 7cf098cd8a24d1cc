/*
 * What every plant FMU shares, whatever its FMI version.
 *
 * The numerics: reading a variable by value reference, evaluating the equations with the
 * NaN/Inf check, one RK4 step, and directional derivatives by central differences. Functions
 * that evaluate the equations return -1 when every variable came out finite, else the value
 * reference of the first NaN or infinite one.
 *
 * The FMI logic: the instance and its FMU state, logging, the call-sequence checks, getting
 * and setting, FMU states and their serialization, directional derivatives, the Model
 * Exchange functions and doStep's substepping. framework_fmi2.c (FMI 2.0) and framework_fmi3.c
 * (FMI 3.0) are the API surface: each FMI function checks the call sequence with allowed()
 * against its row of the framework's table of states, calls one of these and maps the Status
 * onto its own status type; `fmi_version` tells these functions the little that differs
 * (names in messages, logger, memory, state names).
 */
#ifndef FMI_PD_MODEL_SUPPORT_H
#define FMI_PD_MODEL_SUPPORT_H

#include "fmi_pd_model.h"

/* -------------------------------------------------------------------- numerics -- */

/* The field of variable `vr` in `v`. */
double *variable_value(Variables *v, unsigned vr);

/* "parameter", "input", "state", "derivative" or "output". */
const char *variable_kind_name(VariableKind kind);

/* Whether the equations compute the variable (derivatives and outputs). */
int variable_is_computed(VariableKind kind);

/* model_equations at `time`, then the finiteness check of every variable. */
int evaluate_equations(Variables *v, double time);

/* One classic Runge-Kutta step of size dt from t, inputs held constant (the paper's ode4);
   on failure *failed_at is the time of the stage that failed and the states are those of
   that stage. */
int rk4_step(Variables *v, double t, double dt, double *failed_at);

/* sensitivity = (d unknown / d known) seed at (v, time), by central differences with a step
   that balances truncation and rounding error; `v` is not changed. */
int central_difference(const Variables *v, double time, const unsigned known[], size_t n_known,
                       const double seed[], const unsigned unknown[], size_t n_unknown,
                       double sensitivity[]);

/* ------------------------------------------------------------------- FMI logic -- */

#if defined(__GNUC__)
#define PRINTF_LIKE(f, a) __attribute__((__format__(__printf__, f, a)))
#else
#define PRINTF_LIKE(f, a)
#endif

/* The result of the FMI logic; each framework maps it onto its own status type. */
typedef enum { OK, Error } Status;

/* The interface of an instance. */
typedef enum { MODEL_EXCHANGE = 1, CO_SIMULATION = 2 } Interface;

/* The states of the FMI state machines are bits of Snapshot.state. The states both versions
   have are these, with the same bit in both builds; the modes between (bits 2 to 6) are the
   framework's own, and fmi_version.state_names names every bit. */
enum {
    StartAndEnd = 1 << 0,
    Instantiated = 1 << 1,
    Terminated = 1 << 7,
    ErrorState = 1 << 8,
    FatalState = 1 << 9
};
#define N_MACHINE_STATES 10

/* In the mask of the states in which a function may be called: the function is one of Model
   Exchange only, or of Co-Simulation only. */
enum { ME_ONLY = 1 << N_MACHINE_STATES, CS_ONLY = 1 << (N_MACHINE_STATES + 1) };

/* The value reference of FMI 3.0's independent variable `time` (FMI 2.0 has none). */
#define TIME_VR ((unsigned)N_VARIABLES)

/* Messages are cut to this many bytes (with the terminating zero). */
#define MESSAGE_SIZE 1024

typedef enum { LOG_CALLS, LOG_WARNING, LOG_ERROR, N_LOG_CATEGORIES } LogCategory;
extern const char *const log_category_names[N_LOG_CATEGORIES];

/* Everything an FMU state must capture (GetFMUstate); serialized as it is in memory. */
typedef struct {
    Variables v;
    double time;
    int state; /* the state of the FMI state machine: one bit */
    int dirty; /* derivatives and outputs must be recomputed */
} Snapshot;

/* What the FMI logic knows of an instance; a framework's instance begins with it. */
typedef struct {
    char instance_name[128];
    Interface type;
    int log_on[N_LOG_CATEGORIES];
    Snapshot s;
    double last_successful_time; /* where the last doStep ended */
    int terminated;              /* the FMU asked to end the simulation (termination_requested) */
} Instance;

/* What differs between the versions, as far as the FMI logic is concerned; each framework
   defines `fmi_version`. */
typedef struct {
    const char *prefix;                /* how the version's function names begin: "fmi2" */
    const char *state_argument;        /* the names of arguments in messages: "FMUstate", */
    const char *n_states_argument;     /* "nx", */
    const char *n_indicators_argument; /* "ni", */
    const char *seed_argument;         /* "dvKnown" */
    int has_time_variable;             /* `time` is a variable, value reference TIME_VR */
    int has_arrays;                    /* a value reference is a whole array variable */
    size_t boolean_size;               /* sizeof the version's Boolean */
    int event_mode;                    /* the state bit of Event Mode */
    unsigned serial_magic;             /* the first bytes of a serialized FMU state */
    int before_initialization;         /* the states in which parameters and states are set */
    const char *state_names[N_MACHINE_STATES]; /* the name of each state bit, lowest first */
    /* Hand a message to the importer's logger (a message of LOG_CALLS has status OK). */
    void (*log)(const Instance *m, Status status, LogCategory category, const char *message);
    void *(*allocate)(const Instance *m, size_t size); /* zeroed memory, or NULL */
    void (*release)(const Instance *m, void *memory);
} FmiVersion;

extern const FmiVersion fmi_version;

/* Logging, in the categories the importer enabled: log_call() logs a call (LOG_CALLS),
   error() logs in LOG_ERROR and returns Error, null_argument() is the error of a NULL
   argument. */
void log_call(const Instance *m, const char *function);
Status error(const Instance *m, const char *format, ...) PRINTF_LIKE(2, 3);
Status null_argument(const Instance *m, const char *function, const char *what);

/* The call-sequence check at the start of an FMI function: logs the call and returns 1 when
   `function` may be called in the instance's state and interface, by `mask`: the states in
   which it may be called, with ME_ONLY or CS_ONLY for a function of one interface. Else logs
   why and returns 0 (also for m == NULL, without a log). */
int allowed(const Instance *m, const char *function, int mask);

/* ------------------------------------------------- instance and common functions -- */

/* Fill a new instance (the logger already set): name, interface, logging, start values. */
void init_instance(Instance *m, const char *name, Interface type, int logging_on);

/* The end of instantiation: `token` (the version calls it `what`) must be this binary's
   MODEL_GUID. Logs the call, or why it failed. */
Status instantiated(const Instance *m, const char *function, const char *what,
                    const char *token);

/* Back to the start values in state Instantiated (Reset). */
void reset_instance(Instance *m);

Status set_debug_logging(Instance *m, const char *function, int on, size_t n,
                         const char *const categories[]);

/* The start time of the experiment (and the stop time's check). */
Status set_start_time(Instance *m, const char *function, double start, int stop_defined,
                      double stop);

/* The checks and the first evaluation of ExitInitializationMode; the caller sets the state. */
Status exit_initialization(Instance *m, const char *function);

/* Evaluate the equations if anything changed since they were; a NaN or Inf is an error
   naming the variable. */
Status update(Instance *m, const char *function);

/* ------------------------------------------------------- getting and setting -- */

/* Values of `type` by value reference: a scalar's one value, an array's elements (FMI 3.0,
   where nValues must be their total; FMI 2.0 passes nvr). `values` holds doubles (Real),
   32-bit ints (Integer) or the version's Booleans (fmi_version.boolean_size). get_values also
   reads `time` where the version has it. */
Status get_values(Instance *m, const char *function, VariableType type, const unsigned vr[],
                  size_t nvr, void *values, size_t n_values);
Status set_values(Instance *m, const char *function, VariableType type, const unsigned vr[],
                  size_t nvr, const void *values, size_t n_values);
/* The get and set of the Reals (Float64). */
Status get_reals(Instance *m, const char *function, const unsigned vr[], size_t nvr,
                 double values[], size_t n_values);
Status set_reals(Instance *m, const char *function, const unsigned vr[], size_t nvr,
                 const double values[], size_t n_values);

/* "Real" (FMI 3.0: "Float64"), "Integer" ("Int32") or "Boolean". */
const char *variable_type_name(VariableType type);

/* "an" before a word that begins with a vowel (Integer, Int32), else "a". */
const char *article(const char *word);

/* Whether the model asks to end the simulation now: its `terminate_when` output is > 0 (the
   values are up to date: after update()). */
int termination_requested(const Instance *m);

/* ---------------------------------------------------------------- FMU states -- */

Status get_fmu_state(Instance *m, const char *function, void **state);
Status set_fmu_state(Instance *m, const char *function, const void *state);
Status free_fmu_state(Instance *m, const char *function, void **state);
Status serialized_size(const Instance *m, const char *function, const void *state,
                       size_t *size);
Status serialize_state(const Instance *m, const char *function, const void *state,
                       void *bytes, size_t size);
Status deserialize_state(Instance *m, const char *function, const void *bytes, size_t size,
                         void **state);

/* sensitivity = (d unknown / d known) seed, by central differences on a copy. */
Status directional_derivative(const Instance *m, const char *function, const unsigned unknown[],
                              size_t n_unknown, double sensitivity[], size_t n_sensitivity,
                              const unsigned known[], size_t n_known, const double seed[],
                              size_t n_seed);

/* ------------------------------------------------------------- Model Exchange -- */

Status set_time(Instance *m, const char *function, double time);
Status set_continuous_states(Instance *m, const char *function, const double x[], size_t nx);
/* On a NaN or Inf the instance goes to ErrorState. */
Status get_derivatives(Instance *m, const char *function, double derivatives[], size_t nx);
Status get_continuous_states(Instance *m, const char *function, double x[], size_t nx);
Status get_nominals(const Instance *m, const char *function, double nominals[], size_t nx);
Status no_event_indicators(const Instance *m, const char *function, size_t n);

/* --------------------------------------------------------------- Co-Simulation -- */

Status no_output_derivatives(const Instance *m, const char *function, size_t nvr);

/* Advance from the communication point t0 by h with ceil(h / solver_step) equal RK4
   substeps; on a NaN or Inf the instance goes to ErrorState. */
Status do_step(Instance *m, const char *function, double t0, double h);

#endif
