/*
 * The probing loop of fmi-pd: one call drives one Model Exchange instance through K points.
 * At each point it (re-)initializes the instance when the point's parameters differ from the
 * last ones set, sets the time, the real inputs and the continuous states, and reads the
 * derivatives, real outputs and directional derivatives (one known at a time, seed 1: a
 * column of a Jacobian per call), writing into the caller's arrays (one row per point).
 *
 * It knows nothing of what the points are for: the caller says which values to set and which
 * to read. A failing call stops the loop; the point, the call and the status are returned.
 * The FMI functions are passed as pointers taken from the FMU's library, for FMI 2.0 or 3.0,
 * so this file needs no FMI header and serves every FMU (scalar Real / Float64 variables).
 */
#include <math.h>
#include <stddef.h>
#include <string.h>

#define EXPORT __attribute__((visibility("default")))

/* The calls, as reported in Probe.failed_call. */
enum {
    CALL_RESET = 1,
    CALL_SET_PARAMETERS,
    CALL_SETUP_EXPERIMENT,
    CALL_ENTER_INITIALIZATION,
    CALL_EXIT_INITIALIZATION,
    CALL_UPDATE_DISCRETE_STATES,
    CALL_ENTER_CONTINUOUS_TIME,
    CALL_SET_TIME,
    CALL_SET_INPUTS,
    CALL_SET_STATES,
    CALL_GET_DERIVATIVES,
    CALL_GET_OUTPUTS,
    CALL_DIRECTIONAL_DERIVATIVE
};

/* A status beyond FMI's: the FMU asked to terminate in its initial event iteration. */
enum { TERMINATED = -1 };

typedef struct {
    int version; /* 2 or 3 */
    void *reset;            /* fmi2Reset / fmi3Reset */
    void *set_real;         /* fmi2SetReal / fmi3SetFloat64 */
    void *get_real;         /* fmi2GetReal / fmi3GetFloat64 */
    void *setup_experiment; /* fmi2SetupExperiment / NULL */
    void *enter_initialization; /* fmi2EnterInitializationMode / fmi3EnterInitializationMode */
    void *exit_initialization;  /* fmi2ExitInitializationMode / fmi3ExitInitializationMode */
    void *update_discrete;  /* fmi2NewDiscreteStates / fmi3UpdateDiscreteStates */
    void *enter_continuous; /* fmi2EnterContinuousTimeMode / fmi3EnterContinuousTimeMode */
    void *set_time;         /* fmi2SetTime / fmi3SetTime */
    void *set_states;       /* fmi2SetContinuousStates / fmi3SetContinuousStates */
    void *get_derivatives;  /* fmi2GetDerivatives / fmi3GetContinuousStateDerivatives */
    void *directional;      /* fmi2GetDirectionalDerivative / fmi3GetDirectionalDerivative */
} ProbeFunctions;

/* d unknowns / d knowns at every point: out[k * n_unknown * n_known + i * n_known + j]. */
typedef struct {
    size_t n_unknown;
    const unsigned *unknown;
    size_t n_known;
    const unsigned *known;
    double *out;
} Jacobian;

typedef struct {
    void *instance;
    size_t n;                 /* points */
    double start_time;        /* of a re-initialization */
    size_t n_par;             /* parameters: re-initialize when a point's differ from par_last */
    const unsigned *vr_par;
    const double *par;        /* n x n_par, or NULL */
    double *par_last;         /* n_par: the values the instance holds */
    const double *t;          /* n times, or NULL: the time is not set */
    size_t n_in;              /* real inputs */
    const unsigned *vr_in;
    const double *u;          /* n x n_in, or NULL */
    size_t nx;                /* continuous states */
    const double *x;          /* n x nx, or NULL: the states are not set */
    double *dx;               /* n x nx derivatives, or NULL: not read */
    size_t n_out;             /* real outputs */
    const unsigned *vr_out;
    double *y;                /* n x n_out, or NULL */
    size_t n_jacobians;
    const Jacobian *jacobians;
    double *column;           /* room for the largest n_unknown */
    size_t failed_point;      /* out: where a call failed */
    int failed_call;          /* out: which (0: none) */
    int status;               /* out: its status */
} Probe;

typedef int (*Reset)(void *);
typedef int (*SetReal2)(void *, const unsigned *, size_t, const double *);
typedef int (*GetReal2)(void *, const unsigned *, size_t, double *);
typedef int (*SetFloat3)(void *, const unsigned *, size_t, const double *, size_t);
typedef int (*GetFloat3)(void *, const unsigned *, size_t, double *, size_t);
typedef int (*Setup2)(void *, int, double, double, int, double);
typedef int (*EnterInit2)(void *);
typedef int (*EnterInit3)(void *, _Bool, double, double, _Bool, double);
typedef int (*ExitInit)(void *);
typedef int (*EnterContinuous)(void *);
typedef int (*SetTime)(void *, double);
typedef int (*SetStates)(void *, const double *, size_t);
typedef int (*GetDerivatives)(void *, double *, size_t);
typedef int (*Directional2)(void *, const unsigned *, size_t, const unsigned *, size_t,
                            const double *, double *);
typedef int (*Directional3)(void *, const unsigned *, size_t, const unsigned *, size_t,
                            const double *, size_t, double *, size_t);

typedef struct {
    int newDiscreteStatesNeeded;
    int terminateSimulation;
    int nominalsOfContinuousStatesChanged;
    int valuesOfContinuousStatesChanged;
    int nextEventTimeDefined;
    double nextEventTime;
} EventInfo2;

typedef int (*NewDiscreteStates2)(void *, EventInfo2 *);
typedef int (*UpdateDiscreteStates3)(void *, _Bool *, _Bool *, _Bool *, _Bool *, _Bool *,
                                     double *);

/* OK and Warning go on; anything else stops the loop. */
static int failed(int status) { return status > 1; }

static int set_real(const ProbeFunctions *f, void *c, const unsigned *vr, size_t n,
                    const double *values)
{
    if (n == 0) return 0;
    if (f->version == 2) return ((SetReal2)f->set_real)(c, vr, n, values);
    return ((SetFloat3)f->set_real)(c, vr, n, values, n);
}

static int get_real(const ProbeFunctions *f, void *c, const unsigned *vr, size_t n,
                    double *values)
{
    if (n == 0) return 0;
    if (f->version == 2) return ((GetReal2)f->get_real)(c, vr, n, values);
    return ((GetFloat3)f->get_real)(c, vr, n, values, n);
}

/* The event iteration of an initialization: until no more discrete-state updates. */
static int iterate(const ProbeFunctions *f, void *c)
{
    int status, rounds;
    for (rounds = 0; rounds < 1000; rounds++) {
        if (f->version == 2) {
            EventInfo2 info = {0, 0, 0, 0, 0, 0.0};
            status = ((NewDiscreteStates2)f->update_discrete)(c, &info);
            if (failed(status)) return status;
            if (info.terminateSimulation) return TERMINATED;
            if (!info.newDiscreteStatesNeeded) return status;
        } else {
            _Bool more = 0, terminate = 0, nominals = 0, values = 0, next_defined = 0;
            double next = 0.0;
            status = ((UpdateDiscreteStates3)f->update_discrete)(c, &more, &terminate, &nominals,
                                                                  &values, &next_defined, &next);
            if (failed(status)) return status;
            if (terminate) return TERMINATED;
            if (!more) return status;
        }
    }
    return 3; /* an iteration that does not end: an error */
}

/* Reset the instance and initialize it with the parameters `par` (the sequence of
   fmi_pd.fmi.session.initialize: values, experiment, initialization mode, event iteration,
   continuous-time mode). Returns the failing call, 0 when all went well. */
static int initialize(const ProbeFunctions *f, Probe *p, const double *par)
{
    void *c = p->instance;
    int status;
#define CALL(expression, call)                 \
    if (failed(status = (expression))) {       \
        p->status = status;                    \
        return call;                           \
    }
    CALL(((Reset)f->reset)(c), CALL_RESET);
    CALL(set_real(f, c, p->vr_par, p->n_par, par), CALL_SET_PARAMETERS);
    if (f->version == 2) {
        CALL(((Setup2)f->setup_experiment)(c, 0, 0.0, p->start_time, 0, 0.0),
             CALL_SETUP_EXPERIMENT);
        CALL(((EnterInit2)f->enter_initialization)(c), CALL_ENTER_INITIALIZATION);
    } else {
        CALL(((EnterInit3)f->enter_initialization)(c, 0, 0.0, p->start_time, 0, 0.0),
             CALL_ENTER_INITIALIZATION);
    }
    CALL(((ExitInit)f->exit_initialization)(c), CALL_EXIT_INITIALIZATION);
    status = iterate(f, c);
    if (status == TERMINATED || failed(status)) {
        p->status = status;
        return CALL_UPDATE_DISCRETE_STATES;
    }
    CALL(((EnterContinuous)f->enter_continuous)(c), CALL_ENTER_CONTINUOUS_TIME);
#undef CALL
    return 0;
}

static int directional(const ProbeFunctions *f, void *c, const Jacobian *J, size_t j,
                       double *column)
{
    static const double one = 1.0;
    if (f->version == 2)
        return ((Directional2)f->directional)(c, J->unknown, J->n_unknown, J->known + j, 1,
                                              &one, column);
    return ((Directional3)f->directional)(c, J->unknown, J->n_unknown, J->known + j, 1, &one, 1,
                                          column, J->n_unknown);
}

/* Every point in turn; returns 0, or the failing call (Probe.failed_point, .status). */
EXPORT int fmi_pd_probe(const ProbeFunctions *f, Probe *p)
{
    size_t k, b, i, j;
    void *c = p->instance;
    int status = 0, call = 0;
    p->failed_call = 0;
    p->status = 0;
    for (k = 0; k < p->n; k++) {
        if (p->par != NULL && p->n_par > 0) {
            const double *par = p->par + k * p->n_par;
            if (memcmp(par, p->par_last, p->n_par * sizeof(double)) != 0) {
                /* forget the old values first: a failed initialization holds none */
                for (i = 0; i < p->n_par; i++) p->par_last[i] = NAN;
                if ((call = initialize(f, p, par)) != 0) {
                    status = p->status;
                    break;
                }
                memcpy(p->par_last, par, p->n_par * sizeof(double));
            }
        }
        if (p->t != NULL && failed(status = ((SetTime)f->set_time)(c, p->t[k]))) {
            call = CALL_SET_TIME;
            break;
        }
        if (p->u != NULL &&
            failed(status = set_real(f, c, p->vr_in, p->n_in, p->u + k * p->n_in))) {
            call = CALL_SET_INPUTS;
            break;
        }
        if (p->x != NULL &&
            failed(status = ((SetStates)f->set_states)(c, p->x + k * p->nx, p->nx))) {
            call = CALL_SET_STATES;
            break;
        }
        if (p->dx != NULL &&
            failed(status = ((GetDerivatives)f->get_derivatives)(c, p->dx + k * p->nx, p->nx))) {
            call = CALL_GET_DERIVATIVES;
            break;
        }
        if (p->y != NULL &&
            failed(status = get_real(f, c, p->vr_out, p->n_out, p->y + k * p->n_out))) {
            call = CALL_GET_OUTPUTS;
            break;
        }
        for (b = 0; b < p->n_jacobians && !call; b++) {
            const Jacobian *J = p->jacobians + b;
            double *out = J->out + k * J->n_unknown * J->n_known;
            for (j = 0; j < J->n_known; j++) {
                if (failed(status = directional(f, c, J, j, p->column))) {
                    call = CALL_DIRECTIONAL_DERIVATIVE;
                    break;
                }
                for (i = 0; i < J->n_unknown; i++) out[i * J->n_known + j] = p->column[i];
            }
        }
        if (call) break;
    }
    if (call) {
        p->failed_point = k;
        p->failed_call = call;
        p->status = status;
    }
    return call;
}
