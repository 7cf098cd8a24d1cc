/*
 * The batch loop of fmi-pd's master: one call drives N instances of one FMU through one phase
 * of a step (set inputs, doStep, get outputs; or, for Model Exchange, set time, states and
 * inputs, get derivatives and outputs, completed integrator step), so that the Python master
 * pays one call per phase for all the points of a parameter sweep instead of several per point.
 *
 * Every instance has its own status: an instance whose call fails (or that asks to end the
 * simulation) is marked with the status and the call, skipped from then on, and the others go
 * on. The FMI functions are passed as pointers taken from the FMU's library, for FMI 2.0 or
 * 3.0, so this file needs no FMI header and serves every FMU.
 */
#include <stddef.h>
#include <string.h>

#define EXPORT __attribute__((visibility("default")))

/* What a call does, in this order for each instance (the flags of fmi_pd_batch). */
enum {
    SET_TIME = 1 << 0,
    SET_STATES = 1 << 1,
    SET_INPUTS = 1 << 2,
    DO_STEP = 1 << 3,
    GET_DERIVATIVES = 1 << 4,
    GET_OUTPUTS = 1 << 5,
    COMPLETED_STEP = 1 << 6
};

/* status[i]: RUNNING, ENDED (the FMU asked to end the simulation), or the FMI status (2 and
   up: discard, error, fatal) of the call that failed; failed_call[i] says which call. */
enum { RUNNING = 0, ENDED = -1 };

/* events[i] after a call: EVENT when a Model Exchange instance asked for event mode. */
enum { NO_EVENT = 0, EVENT = 1 };

typedef struct {
    int version; /* 2 or 3 */
    void *set_real;        /* fmi2SetReal / fmi3SetFloat64 */
    void *get_real;        /* fmi2GetReal / fmi3GetFloat64 */
    void *do_step;         /* fmi2DoStep / fmi3DoStep */
    void *set_time;        /* fmi2SetTime / fmi3SetTime */
    void *set_states;      /* fmi2SetContinuousStates / fmi3SetContinuousStates */
    void *get_derivatives; /* fmi2GetDerivatives / fmi3GetContinuousStateDerivatives */
    void *completed;       /* fmi2CompletedIntegratorStep / fmi3CompletedIntegratorStep */
} Functions;

/* A matrix of values, one vector per instance: element j of instance i is at
   data[i * instance_stride + j * element_stride] (the master keeps one row per signal and one
   column per instance, so its element stride is the number of instances). */
typedef struct {
    double *data;
    size_t instance_stride;
    size_t element_stride;
} Values;

typedef struct {
    size_t n;              /* instances */
    void *const *instances;
    int *status;           /* per instance, see above */
    int *failed_call;      /* per instance: the flag of the call that failed */
    int *events;           /* per instance, see above */
    const unsigned *vr_in; /* inputs: value references and values */
    size_t n_in;
    Values u;
    double *u_last;        /* the inputs last set (n_in per instance): unchanged ones are not set */
    const unsigned *vr_out; /* outputs: value references and values */
    size_t n_out;
    Values y;
    size_t nx;             /* continuous states and their derivatives */
    Values x;
    Values dx;
    double *scratch;       /* room for max(n_in, n_out, nx) values */
} Batch;

static void gather(const Values *v, size_t i, size_t count, double *out)
{
    size_t j;
    const double *base = v->data + i * v->instance_stride;
    for (j = 0; j < count; j++) out[j] = base[j * v->element_stride];
}

static void scatter(const Values *v, size_t i, size_t count, const double *in)
{
    size_t j;
    double *base = v->data + i * v->instance_stride;
    for (j = 0; j < count; j++) base[j * v->element_stride] = in[j];
}

typedef int (*SetReal2)(void *, const unsigned *, size_t, const double *);
typedef int (*GetReal2)(void *, const unsigned *, size_t, double *);
typedef int (*DoStep2)(void *, double, double, int);
typedef int (*Completed2)(void *, int, int *, int *);
typedef int (*SetFloat3)(void *, const unsigned *, size_t, const double *, size_t);
typedef int (*GetFloat3)(void *, const unsigned *, size_t, double *, size_t);
typedef int (*DoStep3)(void *, double, double, _Bool, _Bool *, _Bool *, _Bool *, double *);
typedef int (*Completed3)(void *, _Bool, _Bool *, _Bool *);
typedef int (*SetTime)(void *, double);
typedef int (*SetStates)(void *, const double *, size_t);
typedef int (*GetDerivatives)(void *, double *, size_t);

/* OK and Warning go on; anything else stops the instance. */
static int failed(int status) { return status > 1; }

static int set_inputs(const Functions *f, const Batch *b, size_t i)
{
    double *u = b->scratch, *last = b->u_last + i * b->n_in;
    int status = 0;
    if (b->n_in == 0) return 0;
    gather(&b->u, i, b->n_in, u);
    if (memcmp(u, last, b->n_in * sizeof(double)) == 0) return 0;
    if (f->version == 2)
        status = ((SetReal2)f->set_real)(b->instances[i], b->vr_in, b->n_in, u);
    else
        status = ((SetFloat3)f->set_real)(b->instances[i], b->vr_in, b->n_in, u, b->n_in);
    memcpy(last, u, b->n_in * sizeof(double));
    return status;
}

static int get_outputs(const Functions *f, const Batch *b, size_t i)
{
    double *y = b->scratch;
    int status;
    if (b->n_out == 0) return 0;
    if (f->version == 2)
        status = ((GetReal2)f->get_real)(b->instances[i], b->vr_out, b->n_out, y);
    else
        status = ((GetFloat3)f->get_real)(b->instances[i], b->vr_out, b->n_out, y, b->n_out);
    if (!failed(status)) scatter(&b->y, i, b->n_out, y);
    return status;
}

static int set_states(const Functions *f, const Batch *b, size_t i)
{
    gather(&b->x, i, b->nx, b->scratch);
    return ((SetStates)f->set_states)(b->instances[i], b->scratch, b->nx);
}

static int get_derivatives(const Functions *f, const Batch *b, size_t i)
{
    int status = ((GetDerivatives)f->get_derivatives)(b->instances[i], b->scratch, b->nx);
    if (!failed(status)) scatter(&b->dx, i, b->nx, b->scratch);
    return status;
}

static int do_step(const Functions *f, const Batch *b, size_t i, double t, double h)
{
    if (f->version == 2) return ((DoStep2)f->do_step)(b->instances[i], t, h, 1);
    {
        _Bool event = 0, terminate = 0, early = 0;
        double last = t;
        int status = ((DoStep3)f->do_step)(b->instances[i], t, h, 1, &event, &terminate,
                                           &early, &last);
        if (!failed(status) && (terminate || early)) return ENDED;
        return status;
    }
}

static int completed(const Functions *f, const Batch *b, size_t i)
{
    int status;
    if (f->version == 2) {
        int event = 0, terminate = 0;
        status = ((Completed2)f->completed)(b->instances[i], 1, &event, &terminate);
        if (!failed(status) && terminate) return ENDED;
        if (event) b->events[i] = EVENT;
    } else {
        _Bool event = 0, terminate = 0;
        status = ((Completed3)f->completed)(b->instances[i], 1, &event, &terminate);
        if (!failed(status) && terminate) return ENDED;
        if (event) b->events[i] = EVENT;
    }
    return status;
}

/* One phase for every running instance; returns how many stopped in this call. */
EXPORT int fmi_pd_batch(const Functions *f, const Batch *b, int flags, double t, double h)
{
    size_t i;
    int stopped = 0;
    for (i = 0; i < b->n; i++) {
        int status = 0, call = 0;
        if (b->status[i] != RUNNING) continue;
        b->events[i] = NO_EVENT;
        if ((flags & SET_TIME) && failed(status = ((SetTime)f->set_time)(b->instances[i], t))) {
            call = SET_TIME;
        } else if ((flags & SET_STATES) && failed(status = set_states(f, b, i))) {
            call = SET_STATES;
        } else if ((flags & SET_INPUTS) && failed(status = set_inputs(f, b, i))) {
            call = SET_INPUTS;
        } else if ((flags & DO_STEP) &&
                   ((status = do_step(f, b, i, t, h)) == ENDED || failed(status))) {
            call = DO_STEP;
        } else if ((flags & GET_DERIVATIVES) && failed(status = get_derivatives(f, b, i))) {
            call = GET_DERIVATIVES;
        } else if ((flags & GET_OUTPUTS) && failed(status = get_outputs(f, b, i))) {
            call = GET_OUTPUTS;
        } else if ((flags & COMPLETED_STEP) &&
                   ((status = completed(f, b, i)) == ENDED || failed(status))) {
            call = COMPLETED_STEP;
        }
        if (call) {
            b->status[i] = status;
            b->failed_call[i] = call;
            stopped++;
        }
    }
    return stopped;
}
