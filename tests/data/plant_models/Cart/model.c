#include "fmi_pd_model.h"

/* The cart of model.toml: x[1] is the position, x[2] the velocity. */
void model_equations(double time, Variables *v)
{
    (void)time;
    v->der_x[0] = v->x[1];
    v->der_x[1] = (v->gear * v->u - v->c * v->x[1]) / v->m;
    v->gear_number = round(v->gear);
    v->reversing = v->gear < 0.0;
    v->beyond = v->x[0] - v->stop_position;
}
