/* A plant that fails on purpose, for the tests' fault injection (see model.toml). */
#include <stdlib.h>
#ifdef __linux__
#include <sys/prctl.h>
#endif

#include "fmi_pd_model.h"

enum { NONE, ERROR_STATUS, SEGFAULT, HANG, NAN_OUTPUT, EXIT };

static void fail(int mode)
{
    static int *volatile nowhere = NULL; /* volatile: the store really happens */
    volatile int spinning = 1;
    switch (mode) {
    case SEGFAULT: *nowhere = 1; break;
    case HANG:
#ifdef __linux__
        /* the thread's name says it hangs, so a test can tell this process from the others */
        prctl(PR_SET_NAME, "fmi-pd-hanging", 0, 0, 0);
#endif
        while (spinning) {}
        break;
    case EXIT: _Exit(3);
    default: break;
    }
}

void model_equations(double time, Variables *v)
{
    int mode = (int)v->mode;
    int failing = mode != NONE && time >= v->t_fault && v->M > v->M_fault;
    if (failing) fail(mode);
    v->der_y = v->dy;
    /* eq. A2: M y'' + K y' = u + d */
    v->der_dy = (v->u + v->d - v->K * v->dy) / v->M;
    v->speed = fabs(v->dy);
    if (failing && mode == ERROR_STATUS) v->der_dy = NAN;
    if (failing && mode == NAN_OUTPUT) v->speed = NAN;
}
