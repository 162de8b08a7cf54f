/*
 * bouncing_ball.c - a test model for the native FMI layer (fmi2_native.c compiled with
 * NATIVE_MODEL_EXCHANGE): a ball falling onto a floor, with every kind of FMI 2.0 event.
 *
 *   der(h) = v, der(v) = -g + push            (push: a Real input, held by the importer)
 *   state event   z = h: at h <= 0 while falling, v := -e v (bounces += 1); below v_min the
 *                 ball rests on the floor (h = 0, v = 0, der = 0 while push <= g)
 *   time event    at t = kick.time: v := v + kick.dv (once)
 *   step event    the first completed integrator step with h < h_mark sets `below`
 *   terminate     terminateSimulation at the bounce number terminate_after (0: never)
 *   discard       fmi2GetDerivatives returns fmi2Discard for t > discard_after
 *   hold          a discrete Boolean input: while true the ball stays where it is
 *
 * Co-simulation (the same binary): doStep moves the ball exactly (the motion is piecewise
 * quadratic), bounce and kick at their exact times; `below` at the end of a step.
 *
 * Variables (value references): 0 h, 1 v (outputs and states), 2 g, 3 e, 4 h0, 5 v0,
 * 6 kick.time, 7 kick.dv, 8 h_mark, 9 v_min, 10 discard_after, 11 terminate_after (Integer),
 * 12 bounces (Integer output), 13 below (Boolean output), 14 push (input), 15 der(h), 16 der(v),
 * 17 hold (Boolean input).
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "native_vars.h"

typedef struct {
    double h, v;
    int kicked, resting;
} Model;

size_t model_size(void) { return sizeof(Model); }

#define P(v, name) ((v)->r[VR_##name])

static ModelStatus check(const Values *v, char *msg, size_t n)
{
    if (!(P(v, G) > 0) || !(P(v, E) >= 0 && P(v, E) < 1) || !(P(v, H0) >= 0)) {
        snprintf(msg, n, "parameters g = %g, e = %g, h0 = %g: need g > 0, 0 <= e < 1, h0 >= 0", P(v, G), P(v, E),
                 P(v, H0));
        return MODEL_ERROR;
    }
    return MODEL_OK;
}

static void publish(Values *v, const Model *m)
{
    v->r[VR_H] = m->h;
    v->r[VR_V] = m->v;
    const int still = m->resting || v->i[VR_HOLD];
    v->r[VR_DER_H] = still ? 0.0 : m->v;
    v->r[VR_DER_V] = still ? 0.0 : -P(v, G) + v->r[VR_PUSH];
}

ModelStatus model_initial_outputs(Values *v, void *model, char *msg, size_t n)
{
    (void)model;
    v->r[VR_H] = P(v, H0);
    v->r[VR_V] = P(v, V0);
    return check(v, msg, n);
}

ModelStatus model_initialize(Values *v, void *model, double start_time, char *msg, size_t n)
{
    Model *m = (Model *)model;
    (void)start_time;
    ModelStatus s = check(v, msg, n);
    if (s != MODEL_OK) return s;
    memset(m, 0, sizeof *m);
    m->h = P(v, H0);
    m->v = P(v, V0);
    v->i[VR_BOUNCES] = 0;
    v->i[VR_BELOW] = 0;
    publish(v, m);
    return MODEL_OK;
}

/* the bounce at the floor: the new velocity, or rest */
static void bounce(Values *v, Model *m)
{
    m->h = 0.0;
    m->v = -P(v, E) * m->v;
    v->i[VR_BOUNCES] += 1;
    if (m->v < P(v, V_MIN)) {
        m->v = 0.0;
        m->resting = 1;
    }
}

/* ------------------------------------------------------------------ co-simulation: the exact motion */
ModelStatus model_step(Values *v, void *model, double t, double h, char *msg, size_t n)
{
    Model *m = (Model *)model;
    const double a = -P(v, G) + v->r[VR_PUSH], t_end = t + h;
    (void)msg; (void)n;
    if (v->i[VR_HOLD]) { /* held: only the kick */
        if (!m->kicked && P(v, KICK_TIME) > t && P(v, KICK_TIME) <= t_end) {
            m->v += P(v, KICK_DV);
            m->kicked = 1;
        }
        publish(v, m);
        return MODEL_OK;
    }
    while (t < t_end) {
        double until = t_end;
        if (!m->kicked && P(v, KICK_TIME) > t && P(v, KICK_TIME) <= t_end) until = P(v, KICK_TIME);
        if (m->resting && a <= 0) {
            t = until;
        } else {
            /* the floor: h + v s + a s^2 / 2 = 0 for the first s > 0 (falling) */
            double s_floor = INFINITY;
            if (a < 0) {
                const double disc = m->v * m->v - 2.0 * a * m->h;
                s_floor = (-m->v - sqrt(disc)) / a;
                if (!(s_floor > 0)) s_floor = INFINITY;
            }
            m->resting = 0;
            if (t + s_floor <= until) {
                m->v += a * s_floor;
                t += s_floor;
                bounce(v, m);
                continue;
            }
            const double s = until - t;
            m->h += m->v * s + 0.5 * a * s * s;
            m->v += a * s;
            t = until;
        }
        if (!m->kicked && t == P(v, KICK_TIME)) {
            m->v += P(v, KICK_DV);
            m->kicked = 1;
            m->resting = 0;
        }
    }
    if (m->h < P(v, H_MARK)) v->i[VR_BELOW] = 1;
    publish(v, m);
    return MODEL_OK;
}

/* ------------------------------------------------------------------ model exchange */
int model_me_nx(void) { return 2; }
int model_me_nz(void) { return 1; }
void model_me_start(Values *v, void *model, double t) { (void)t; publish(v, (Model *)model); }
void model_me_inputs_set(Values *v, void *model, double t, const fmi2ValueReference vr[], size_t n)
{
    (void)v; (void)model; (void)t; (void)vr; (void)n;
}
void model_me_get_states(const Values *v, const void *model, double x[])
{
    (void)v;
    x[0] = ((const Model *)model)->h;
    x[1] = ((const Model *)model)->v;
}
void model_me_set_states(Values *v, void *model, const double x[])
{
    Model *m = (Model *)model;
    m->h = x[0];
    m->v = x[1];
    publish(v, m);
}
void model_me_nominals(const Values *v, double x_nominal[])
{
    (void)v;
    x_nominal[0] = x_nominal[1] = 1.0;
}

ModelStatus model_me_derivatives(Values *v, void *model, double t, double dx[], char *msg, size_t n)
{
    Model *m = (Model *)model;
    if (t > P(v, DISCARD_AFTER)) {
        snprintf(msg, n, "t = %g s is after discard_after = %g s: the model cannot be evaluated there", t,
                 P(v, DISCARD_AFTER));
        return MODEL_DISCARD;
    }
    const int still = m->resting || v->i[VR_HOLD];
    dx[0] = still ? 0.0 : m->v;
    dx[1] = still ? 0.0 : -P(v, G) + v->r[VR_PUSH];
    return MODEL_OK;
}

ModelStatus model_me_outputs(Values *v, void *model, double t, char *msg, size_t n)
{
    (void)t; (void)msg; (void)n;
    publish(v, (Model *)model);
    return MODEL_OK;
}

ModelStatus model_me_indicators(Values *v, void *model, double t, double z[], char *msg, size_t n)
{
    const Model *m = (const Model *)model;
    (void)t; (void)msg; (void)n;
    z[0] = m->resting || v->i[VR_HOLD] ? 1.0 : m->h; /* a resting or held ball does not bounce */
    return MODEL_OK;
}

ModelStatus model_me_event(Values *v, void *model, double t, fmi2EventInfo *info, char *msg, size_t n)
{
    Model *m = (Model *)model;
    (void)msg; (void)n;
    if (!m->resting && m->h <= 0.0 && m->v < 0.0) {
        bounce(v, m);
        if (m->resting) m->h = 0.0;
        else m->h = 1e-300; /* just above the floor: the indicator is back in its domain z > 0 */
        info->valuesOfContinuousStatesChanged = fmi2True;
    }
    if (!m->kicked && t >= P(v, KICK_TIME)) {
        m->v += P(v, KICK_DV);
        m->kicked = 1;
        m->resting = 0;
        info->valuesOfContinuousStatesChanged = fmi2True;
    }
    if (m->h < P(v, H_MARK) && !v->i[VR_BELOW]) v->i[VR_BELOW] = 1;
    if (v->i[VR_TERMINATE_AFTER] > 0 && v->i[VR_BOUNCES] >= v->i[VR_TERMINATE_AFTER])
        info->terminateSimulation = fmi2True;
    if (!m->kicked) {
        info->nextEventTimeDefined = fmi2True;
        info->nextEventTime = P(v, KICK_TIME);
    }
    publish(v, m);
    return MODEL_OK;
}

int model_me_step_event(Values *v, void *model, double t)
{
    (void)t;
    return !v->i[VR_BELOW] && ((const Model *)model)->h < P(v, H_MARK);
}
