/* A plant that fails on purpose, for the tests' fault injection (see model.toml). */
#include <stdlib.h>

#include "fmi_pd_model.h"

enum { NONE, ERROR_STATUS, SEGFAULT, HANG, NAN_OUTPUT, EXIT };

static void fail(int mode)
{
    static int *volatile nowhere = NULL; /* volatile: the store really happens */
    volatile int spinning = 1;
    switch (mode) {
    case SEGFAULT: *nowhere = 1; break;
    case HANG: while (spinning) {} break;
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
