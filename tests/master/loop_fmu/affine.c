/*
 * affine.c - a test model for the master's algebraic loops, over the native FMI layer
 * compiled with NATIVE_FEEDTHROUGH: a static block with direct feedthrough,
 *
 *   y = a u + b + c u^3
 *
 * The output follows the input at once: set u, get y, with no step in between (the layer
 * recomputes y before every get). Two of them in a ring make an algebraic loop whose
 * solution is known in closed form (c = 0), or by a scalar root (c != 0).
 *
 * Variables (value references): 0 u (input), 1 y (output), 2 a, 3 b, 4 c (tunable parameters).
 */
#include <stdio.h>

#include "fmi2Functions.h"
#include "native_vars.h"

typedef struct {
    int unused;
} Model;

size_t model_size(void) { return sizeof(Model); }

static void output(Values *v)
{
    const double u = v->r[VR_U];
    v->r[VR_Y] = v->r[VR_A] * u + v->r[VR_B] + v->r[VR_C] * u * u * u;
}

void model_feedthrough(Values *v, void *model, double t)
{
    (void)model;
    (void)t;
    output(v);
}

ModelStatus model_initial_outputs(Values *v, void *model, double start_time, char *msg, size_t n)
{
    (void)model;
    (void)start_time;
    (void)msg;
    (void)n;
    output(v);
    return MODEL_OK;
}

ModelStatus model_initialize(Values *v, void *model, double start_time, char *msg, size_t n)
{
    return model_initial_outputs(v, model, start_time, msg, n);
}

ModelStatus model_step(Values *v, void *model, double t, double h, char *msg, size_t n)
{
    (void)t;
    (void)h;
    return model_initial_outputs(v, model, t, msg, n);
}
