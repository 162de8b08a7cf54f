/*
 * excitation_model.c - BaseExcitationNative: the base-motion source's model (native_model.h).
 *
 * Variables are the Python BaseExcitation's (native_vars.h). The model does what
 * fmus/excitation/BaseExcitation.py does with the signals of
 * fmus/excitation/stewart_excitation/signals.py: one signal on one axis of the base
 * pose, its exact value and first four time derivatives at the end of each step, every
 * other axis at its offset with zero derivatives. The arithmetic follows the Python
 * expressions operation for operation (the same libm functions: sin, cos, exp, expm1,
 * log, pow), so the two FMUs give the same bits.
 *
 * Signals: none, sine, pulse (ideal or with C4 smoothstep edges), sweep (log or
 * linear). The seeded random multisine stays Python-only: its phases come from numpy's
 * random generator, which this file does not reimplement; the FMU refuses it with a
 * message that says so.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "native_vars.h"

#define TIME_TOL 1e-9 /* stewart_excitation.base.TIME_TOL */

enum { SIG_NONE, SIG_SINE, SIG_PULSE, SIG_SWEEP };

typedef struct {
    int kind, axis, log_law;
    double start, offset;
    double A, w, phase, c[5];             /* sine: c = (A, A w, -A w^2, -A w^3, A w^4) */
    double width, edge, k[5];             /* pulse: k = (A, A/e, A/e^2, A/e^3, A/e^4) */
    double w1, w2, T, sk, sc;             /* sweep: k = ln(w2/w1)/T (log), c = (w2 - w1)/T (linear) */
} Model;

size_t model_size(void) { return sizeof(Model); }

static const char *str(const Values *v, int vr) { return v->s[VARIABLES[vr].string_index]; }

/* x as Python's repr writes a float: the fewest digits that read back, with ".0" on integers */
static const char *repr(double x, char *buf, size_t n)
{
    for (int digits = 1; digits <= 17; digits++) {
        snprintf(buf, n, "%.*g", digits, x);
        if (strtod(buf, NULL) == x || x != x) break;
    }
    if (isfinite(x) && !strpbrk(buf, ".e")) strncat(buf, ".0", n - strlen(buf) - 1);
    if (isinf(x)) snprintf(buf, n, "%s", x > 0 ? "inf" : "-inf");
    if (isnan(x)) snprintf(buf, n, "nan");
    return buf;
}

static ModelStatus refuse(const Values *v, int vr, const char *valid, char *msg, size_t n)
{
    char b[40];
    const NativeVariable *var = &VARIABLES[vr];
    if (var->type == T_STRING)
        snprintf(msg, n, "parameter %s = '%s' is invalid: %s (signal = '%s')", var->name, str(v, vr), valid,
                 str(v, VR_SIGNAL));
    else if (var->type == T_INTEGER)
        snprintf(msg, n, "parameter %s = %d is invalid: %s (signal = '%s')", var->name, v->i[vr], valid,
                 str(v, VR_SIGNAL));
    else
        snprintf(msg, n, "parameter %s = %s is invalid: %s (signal = '%s')", var->name, repr(v->r[vr], b, sizeof b),
                 valid, str(v, VR_SIGNAL));
    return MODEL_ERROR;
}

#define POSITIVE(vr) do { if (!(v->r[vr] > 0.0)) return refuse(v, vr, "must be finite and > 0", msg, n); } while (0)
#define NONNEGATIVE(vr) do { if (!(v->r[vr] >= 0.0)) return refuse(v, vr, "must be finite and >= 0", msg, n); } while (0)

/* the signal of the parameters (stewart_excitation.factory.make_signal and the classes' checks) */
static ModelStatus build(const Values *v, Model *m, char *msg, size_t n)
{
    memset(m, 0, sizeof *m);
    const int axis = v->i[VR_AXIS];
    if (axis < 1 || axis > 6) return refuse(v, VR_AXIS, "must be an integer in 1..6", msg, n);
    for (int vr = 0; vr < N_VARS; vr++) /* the layer checks this too; the Python adapter checks it here */
        if (VARIABLES[vr].type == T_REAL && VARIABLES[vr].causality == C_PARAMETER && !isfinite(v->r[vr]))
            return refuse(v, vr, "must be finite", msg, n);
    const char *kind = str(v, VR_SIGNAL);
    m->axis = axis;
    m->offset = v->r[VR_OFFSET_1 + axis - 1];
    m->start = v->r[VR_START_TIME];
    const double A = v->r[VR_AMPLITUDE];
    if (!strcmp(kind, "none")) {
        m->kind = SIG_NONE;
    } else if (!strcmp(kind, "sine")) {
        const double w = v->r[VR_FREQUENCY];
        NONNEGATIVE(VR_FREQUENCY);
        m->kind = SIG_SINE;
        m->A = A, m->w = w, m->phase = v->r[VR_PHASE];
        m->c[0] = A, m->c[1] = A * w, m->c[2] = -A * pow(w, 2.0), m->c[3] = -A * pow(w, 3.0),
        m->c[4] = A * pow(w, 4.0);
    } else if (!strcmp(kind, "pulse")) {
        const double w = v->r[VR_PULSE_WIDTH], e = v->r[VR_PULSE_EDGE];
        POSITIVE(VR_PULSE_WIDTH);
        NONNEGATIVE(VR_PULSE_EDGE);
        if (e > w) {
            char b[40], valid[80];
            snprintf(valid, sizeof valid, "must be <= the pulse width (%s s)", repr(w, b, sizeof b));
            return refuse(v, VR_PULSE_EDGE, valid, msg, n);
        }
        m->kind = SIG_PULSE;
        m->A = A, m->width = w, m->edge = e;
        m->k[0] = A;
        if (e > 0.0) m->k[1] = A / e, m->k[2] = A / pow(e, 2.0), m->k[3] = A / pow(e, 3.0), m->k[4] = A / pow(e, 4.0);
    } else if (!strcmp(kind, "sweep")) {
        const char *law = str(v, VR_SWEEP_LAW);
        if (strcmp(law, "log") && strcmp(law, "linear"))
            return refuse(v, VR_SWEEP_LAW, "must be one of 'log', 'linear'", msg, n);
        m->log_law = !strcmp(law, "log");
        if (m->log_law) {
            POSITIVE(VR_SWEEP_W_START);
            POSITIVE(VR_SWEEP_W_STOP);
        } else {
            NONNEGATIVE(VR_SWEEP_W_START);
            NONNEGATIVE(VR_SWEEP_W_STOP);
        }
        POSITIVE(VR_SWEEP_DURATION);
        m->kind = SIG_SWEEP;
        m->A = A, m->w1 = v->r[VR_SWEEP_W_START], m->w2 = v->r[VR_SWEEP_W_STOP], m->T = v->r[VR_SWEEP_DURATION];
        m->sk = m->log_law ? log(m->w2 / m->w1) / m->T : 0.0;
        m->sc = m->log_law ? 0.0 : (m->w2 - m->w1) / m->T;
    } else if (!strcmp(kind, "random")) {
        snprintf(msg, n, "parameter signal = 'random' is not available in BaseExcitationNative: the seeded multisine's "
                 "phases come from numpy's random generator, which the native FMU does not carry; use the Python "
                 "BaseExcitation FMU for it (same variables), or signal = none, sine, pulse or sweep");
        return MODEL_ERROR;
    } else {
        return refuse(v, VR_SIGNAL, "must be one of none, sine, pulse, sweep, random", msg, n);
    }
    return MODEL_OK;
}

static double smoothstep0(double s)
{
    const double s2 = s * s;
    return s2 * s2 * s * (126.0 + s * (-420.0 + s * (540.0 + s * (-315.0 + 70.0 * s))));
}

/* stewart_excitation.signals.smoothstep for a float */
static void smoothstep(double s, double S[5])
{
    const double u = s * (1.0 - s), r = 1.0 - 2.0 * s, u2 = u * u;
    S[0] = s <= 0.5 ? smoothstep0(s) : 1.0 - smoothstep0(1.0 - s);
    S[1] = 630.0 * u2 * u2;
    S[2] = 2520.0 * u2 * u * r;
    S[3] = 2520.0 * u2 * (3.0 - 14.0 * u);
    S[4] = 15120.0 * u * r * (1.0 - 7.0 * u);
}

/* the signal and its first four derivatives at t (the classes' _scalar) */
static void derivatives(const Model *m, double t, double out[5])
{
    for (int i = 0; i < 5; i++) out[i] = 0.0;
    const double tau = t - m->start;
    if (m->kind == SIG_SINE) {
        if (tau < -TIME_TOL) return;
        const double ph = m->w * tau + m->phase, s = sin(ph), c = cos(ph);
        out[0] = m->c[0] * s, out[1] = m->c[1] * c, out[2] = m->c[2] * s, out[3] = m->c[3] * c, out[4] = m->c[4] * s;
    } else if (m->kind == SIG_PULSE) {
        const double A = m->A, w = m->width, e = m->edge;
        if (e == 0.0) {
            out[0] = (-TIME_TOL <= tau && tau < w - TIME_TOL) ? A : 0.0;
            return;
        }
        if (tau <= 0.0 || tau >= w + e) return;
        if (e <= tau && tau <= w) {
            out[0] = A;
            return;
        }
        double S[5];
        if (tau < e) {
            smoothstep(tau / e, S);
            for (int i = 0; i < 5; i++) out[i] = m->k[i] * S[i];
        } else {
            smoothstep((tau - w) / e, S);
            out[0] = m->k[0] * (1.0 - S[0]);
            for (int i = 1; i < 5; i++) out[i] = -m->k[i] * S[i];
        }
    } else if (m->kind == SIG_SWEEP) {
        if (tau < -TIME_TOL || tau >= m->T - TIME_TOL) return;
        double P0, P1, P2, P3, P4;
        const double w1 = m->w1;
        if (!m->log_law) {
            const double c = m->sc;
            P0 = w1 * tau + 0.5 * c * tau * tau, P1 = w1 + c * tau, P2 = c, P3 = 0.0, P4 = 0.0;
        } else if (m->sk == 0.0) {
            P0 = w1 * tau, P1 = w1 + 0.0 * tau, P2 = 0.0, P3 = 0.0, P4 = 0.0;
        } else {
            const double k = m->sk;
            P1 = w1 * exp(k * tau);
            P0 = w1 * expm1(k * tau) / k, P2 = k * P1, P3 = k * k * P1, P4 = k * k * k * P1;
        }
        const double A = m->A, s = sin(P0), c = cos(P0), P1s = P1 * P1;
        out[0] = A * s;
        out[1] = A * P1 * c;
        out[2] = A * (P2 * c - P1s * s);
        out[3] = A * ((P3 - P1s * P1) * c - 3.0 * P1 * P2 * s);
        out[4] = A * ((P4 - 6.0 * P1s * P2) * c + (P1s * P1s - 4.0 * P1 * P3 - 3.0 * P2 * P2) * s);
    }
}

/* the outputs at time t: the axis's signal plus its offset, every other axis at its offset */
static void publish(Values *v, const Model *m, double t)
{
    for (int i = 0; i < 30; i++) v->r[VR_BASE_POSE_1 + i] = 0.0;
    for (int i = 0; i < 6; i++) v->r[VR_BASE_POSE_1 + i] = v->r[VR_OFFSET_1 + i];
    double d[5];
    derivatives(m, t, d);
    const int a = m->axis - 1;
    v->r[VR_BASE_POSE_1 + a] = d[0] + m->offset;
    v->r[VR_BASE_VELOCITY_1 + a] = d[1];
    v->r[VR_BASE_ACCELERATION_1 + a] = d[2];
    v->r[VR_BASE_JERK_1 + a] = d[3];
    v->r[VR_BASE_SNAP_1 + a] = d[4];
}

ModelStatus model_initial_outputs(Values *v, void *model, double start_time, char *msg, size_t n)
{
    Model scratch;
    (void)model;
    ModelStatus s = build(v, &scratch, msg, n);
    if (s == MODEL_OK) publish(v, &scratch, start_time);
    return s;
}

ModelStatus model_initialize(Values *v, void *model, double start_time, char *msg, size_t n)
{
    Model *m = (Model *)model;
    ModelStatus s = build(v, m, msg, n);
    if (s == MODEL_OK) publish(v, m, start_time);
    return s;
}

ModelStatus model_step(Values *v, void *model, double t, double h, char *msg, size_t n)
{
    (void)msg, (void)n;
    const Model *m = (const Model *)model;
    const double t1 = t + h; /* outputs are the exact values at the end of the step */
    double d[5];
    derivatives(m, t1, d);
    const int a = m->axis - 1;
    v->r[VR_BASE_POSE_1 + a] = d[0] + m->offset;
    v->r[VR_BASE_VELOCITY_1 + a] = d[1];
    v->r[VR_BASE_ACCELERATION_1 + a] = d[2];
    v->r[VR_BASE_JERK_1 + a] = d[3];
    v->r[VR_BASE_SNAP_1 + a] = d[4];
    return MODEL_OK;
}
