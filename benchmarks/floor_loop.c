/*
 * The floor of bench_batch.py: N instances of one FMI 2.0 Co-Simulation FMU stepped by a
 * plain C loop that only sets the inputs, calls doStep and gets the outputs, with no master,
 * no blocks and no Python in between.
 */
#include <stddef.h>

typedef int (*SetReal)(void *, const unsigned *, size_t, const double *);
typedef int (*GetReal)(void *, const unsigned *, size_t, double *);
typedef int (*DoStep)(void *, double, double, int);

__attribute__((visibility("default"))) int floor_loop(
    void *set_real, void *get_real, void *do_step, void *const *instances, size_t n,
    const unsigned *vr_in, size_t n_in, const double *u, const unsigned *vr_out, size_t n_out,
    double *y, double t0, double h, size_t steps)
{
    size_t s, i;
    for (s = 0; s < steps; s++) {
        double t = t0 + (double)s * h;
        for (i = 0; i < n; i++) {
            if (((SetReal)set_real)(instances[i], vr_in, n_in, u + i * n_in) > 1) return 1;
            if (((DoStep)do_step)(instances[i], t, h, 1) > 1) return 2;
            if (((GetReal)get_real)(instances[i], vr_out, n_out, y + i * n_out) > 1) return 3;
        }
    }
    return 0;
}
