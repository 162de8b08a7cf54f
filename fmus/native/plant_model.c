/*
 * plant_model.c - StewartPlatformNative: the plant FMU's model (native_model.h) over
 * plant_core (RK4 substeps of the dynamics generated from the numpy model).
 *
 * Variables are the Python StewartPlatform's (native_vars.h): inputs leg.force ..
 * base.snap (42 consecutive values), outputs payload.pose .. leg.velocity (30), the
 * platform parameters in PLATFORM_PARAMETERS order (81), initial.pose, initial.velocity,
 * solver.mode (String) and solver.substeps (Integer). The model does what the Python
 * slave does in nonlinear mode (fmus/plant/StewartPlatform.py): the same checks and
 * messages where they apply, the same step.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "native_vars.h"
#include "plant_core.h"
#include "platform_params.h"
#include "platform_check.h"

typedef struct {
    double X[PLANT_CORE_N_STATE]; /* the nonlinear state */
    double limit2;                /* square of the shortest leg length at home */
    int substeps;
#ifdef NATIVE_MODEL_EXCHANGE
    double anchor; /* model exchange: the time the base-motion inputs were set (the hold's start) */
#endif
} Model;

/* most RK4 substeps per communication step, as the Python plant (StewartPlatform.MAX_SUBSTEPS) */
#define PLANT_MAX_SUBSTEPS 1000
#define INPUTS(v) (&(v)->r[VR_LEG_FORCE_1])
#define OUTPUTS(v) (&(v)->r[VR_PAYLOAD_POSE_1])
#define PARAMS(v) (&(v)->r[VR_GEOMETRY_BASE_JOINT_1_1])

size_t model_size(void) { return sizeof(Model); }

static double shortest_leg2(const double *p)
{
    double best = INFINITY;
    for (int i = 0; i < 6; i++) {
        double s = 0.0;
        for (int j = 0; j < 3; j++) {
            const double d = p[PP_GEOMETRY_HOME_POSITION + j] + p[PP_GEOMETRY_PAYLOAD_JOINT + 3 * i + j]
                             - p[PP_GEOMETRY_BASE_JOINT + 3 * i + j];
            s += d * d;
        }
        if (s < best) best = s;
    }
    return best;
}

/* StewartPlatform._model's refusal of valid values that make no platform (no static
 * equilibrium): named as stewart_slavekit's model_failure names it, the first platform
 * parameter changed from its start value as the culprit, and up to five listed */
static ModelStatus no_platform(const Values *v, const char *why, char *msg, size_t n)
{
    char listed[1024] = "", value[40];
    size_t used = 0;
    int culprit = -1, shown = 0;
    for (int k = 0; k < PLANT_CORE_N_PARAMS; k++) {
        const int vr = VR_GEOMETRY_BASE_JOINT_1_1 + k;
        const double x = v->r[vr], x0 = VARIABLES[vr].start;
        if (x == x0 || (isnan(x) && isnan(x0))) continue;
        if (culprit < 0) culprit = vr;
        if (shown < 5 && used < sizeof listed) {
            py_repr_double(x, value, sizeof value);
            int w = snprintf(listed + used, sizeof listed - used, "%s%s = %s", shown ? ", " : "", VARIABLES[vr].name,
                             value);
            if (w > 0) used += (size_t)w;
            shown++;
        }
    }
    if (culprit < 0) culprit = VR_GEOMETRY_BASE_JOINT_1_1;
    py_repr_double(v->r[culprit], value, sizeof value);
    snprintf(msg, n, "parameter %s = %s is invalid: these parameters give no usable platform model (%s); parameters "
                     "changed from their start values: %s", VARIABLES[culprit].name, value, why,
             shown ? listed : "none");
    return MODEL_ERROR;
}

/* the checks of StewartPlatform._model and _initial_state, in their order and with their
 * messages (the platform's in platform_check.h); also the layer's model_check_parameters,
 * before its own checks (NATIVE_PARAMETER_CHECK) */
static ModelStatus check(const Values *v, double X[12], double *limit2, char *msg, size_t n)
{
    const char *mode = v->s[VARIABLES[VR_SOLVER_MODE].string_index];
    if (strcmp(mode, "nonlinear") != 0) {
        snprintf(msg, n, "parameter solver.mode = '%s' is invalid: the native plant integrates the nonlinear "
                         "dynamics only ('nonlinear'); the Python StewartPlatform FMU has the linear mode", mode);
        return MODEL_ERROR;
    }
    const int substeps = v->i[VR_SOLVER_SUBSTEPS];
    if (substeps < 1 || substeps > PLANT_MAX_SUBSTEPS) {
        snprintf(msg, n, "parameter solver.substeps = %d is invalid: must be an integer in 1..%d (RK4 steps of 0.5 us "
                         "at the 0.5 ms communication step are far below the plant's fastest time constant; more "
                         "only cost time)", substeps, PLANT_MAX_SUBSTEPS);
        return MODEL_ERROR;
    }
    ModelStatus s = platform_check(PARAMS(v), msg, n);
    if (s != MODEL_OK) return s;
    double xeq[12], residual = 0.0;
    const int eq = plant_core_equilibrium(PARAMS(v), xeq, &residual);
    if (eq == PLANT_CORE_EVAL_FAILED)
        return no_platform(v, "PlantCoreError: plant_core_equilibrium: a generated function failed", msg, n);
    if (eq != PLANT_CORE_OK) {
        char why[96];
        snprintf(why, sizeof why, "RuntimeError: no static equilibrium found (residual %.3g)", residual);
        return no_platform(v, why, msg, n);
    }
    *limit2 = shortest_leg2(PARAMS(v));
    const double *pose = &v->r[VR_INITIAL_POSE_1];
    plant_core_initial_state(pose, &v->r[VR_INITIAL_VELOCITY_1], X);
    const double d2 = pose[0] * pose[0] + pose[1] * pose[1] + pose[2] * pose[2];
    if (!pc_all_finite(pose, 6) || !(d2 < *limit2)) {
        char valid[96];
        snprintf(valid, sizeof valid, "must be finite and within %.3g m of home", sqrt(*limit2));
        return pc_refuse(msg, n, "initial.pose", pose, 6, 0, valid);
    }
    if (!pc_all_finite(&v->r[VR_INITIAL_VELOCITY_1], 6) || !pc_all_finite(X, 12))
        return pc_refuse(msg, n, "initial.velocity", &v->r[VR_INITIAL_VELOCITY_1], 6, 0,
                         "every entry must be finite (and the initial twist it gives)");
    return MODEL_OK;
}

ModelStatus model_check_parameters(const Values *v, char *msg, size_t n)
{
    double X[12], limit2;
    return check(v, X, &limit2, msg, n);
}

static ModelStatus outputs(Values *v, const double X[12], char *msg, size_t n)
{
    const double *u = INPUTS(v);
    if (plant_core_outputs(X, u + 12, u + 18, u + 24, u, u + 6, PARAMS(v), OUTPUTS(v)) != PLANT_CORE_OK) {
        snprintf(msg, n, "the generated dynamics could not be evaluated (a singular mass matrix?); check the "
                         "platform parameters");
        return MODEL_ERROR;
    }
    return MODEL_OK;
}

ModelStatus model_initial_outputs(Values *v, void *model, double start_time, char *msg, size_t n)
{
    double X[12], limit2;
    (void)model, (void)start_time;
    ModelStatus s = check(v, X, &limit2, msg, n);
    return s == MODEL_OK ? outputs(v, X, msg, n) : s;
}

ModelStatus model_initialize(Values *v, void *model, double start_time, char *msg, size_t n)
{
    Model *m = (Model *)model;
    (void)start_time;
    ModelStatus s = check(v, m->X, &m->limit2, msg, n);
    if (s != MODEL_OK) return s;
    m->substeps = v->i[VR_SOLVER_SUBSTEPS];
    return outputs(v, m->X, msg, n);
}

ModelStatus model_step(Values *v, void *model, double t, double h, char *msg, size_t n)
{
    Model *m = (Model *)model;
    const double *u = INPUTS(v);
    int s = plant_core_step(m->X, OUTPUTS(v), u, PARAMS(v), h, m->substeps, m->limit2);
    if (s == PLANT_CORE_OK) return MODEL_OK;
    for (int i = 0; i < PLANT_CORE_N_INPUT; i++) /* StewartPlatform._step_error */
        if (!isfinite(u[i])) {
            snprintf(msg, n, "input %s = %s is not finite in the step from t = %.6g s; every input must be a finite "
                             "number", VARIABLES[VR_LEG_FORCE_1 + i].name, isnan(u[i]) ? "nan" : u[i] > 0 ? "inf"
                     : "-inf", t);
            return MODEL_DISCARD;
        }
    snprintf(msg, n, "the payload state diverged in the step from t = %.6g s to %.6g s (displacement beyond the "
                     "shortest leg length, %.3g m); check the inputs' magnitudes and the controller's stability",
             t, t + h, sqrt(m->limit2));
    return MODEL_DISCARD;
}

#ifdef NATIVE_MODEL_EXCHANGE
#include "fmi2Functions.h"

/* ------------------------------------------------------------------ model exchange
 * StewartPlatformNativeME (fmi2_native_me.h): the importer integrates the state X (the
 * variables state[1..12]) with the derivatives of the generated dynamics. The inputs are
 * held as in the co-simulation step (fmus/INTERFACE.md): leg.force and payload.wrench as
 * they are set, the base motion as the fourth-order Taylor polynomial of base.pose ..
 * base.snap about the time they were last set (model_me_inputs_set), evaluated at every
 * time the importer asks for. An importer that sets the base motion at every time it
 * evaluates gets that motion (the polynomial at s = 0). */

/* nominal magnitudes of the state (pose [m, rad], twist [m/s, rad/s]): the scale of the
 * closed-loop isolator's motion (micrometres); the state[i] nominal attributes say the same */
#define ME_NOMINAL_POSE 1e-6
#define ME_NOMINAL_TWIST 1e-4

int model_me_nx(void) { return PLANT_CORE_N_STATE; }
int model_me_nz(void) { return 0; }

static void publish_state(Values *v, const double X[12])
{
    memcpy(&v->r[VR_STATE_1], X, 12 * sizeof(double));
}

void model_me_start(Values *v, void *model, double t)
{
    Model *m = (Model *)model;
    m->anchor = t;
    publish_state(v, m->X);
}

void model_me_inputs_set(Values *v, void *model, double t, const fmi2ValueReference vr[], size_t n)
{
    (void)v;
    for (size_t i = 0; i < n; i++)
        if (vr[i] >= VR_BASE_POSE_1 && vr[i] <= VR_BASE_SNAP_6) {
            ((Model *)model)->anchor = t;
            return;
        }
}

void model_me_get_states(const Values *v, const void *model, double x[])
{
    (void)v;
    memcpy(x, ((const Model *)model)->X, 12 * sizeof(double));
}

void model_me_set_states(Values *v, void *model, const double x[])
{
    memcpy(((Model *)model)->X, x, 12 * sizeof(double));
    publish_state(v, x);
}

void model_me_nominals(const Values *v, double x_nominal[])
{
    (void)v;
    for (int i = 0; i < 12; i++) x_nominal[i] = i < 6 ? ME_NOMINAL_POSE : ME_NOMINAL_TWIST;
}

/* the base motion at s after the anchor: plant_core.c's taylor(), the same operations */
static void base_at(const double *motion, double s, double pose[6], double vel[6], double acc[6])
{
    const double *p = motion, *w = motion + 6, *a = motion + 12, *j = motion + 18, *q = motion + 24;
    double s2 = s * s, s3 = s * s * s, s4 = s * s * s * s;
    double c2 = s2 / 2, c3 = s3 / 6, c4 = s4 / 24;
    for (int i = 0; i < 6; i++) {
        pose[i] = p[i] + w[i] * s + a[i] * c2 + j[i] * c3 + q[i] * c4;
        vel[i] = w[i] + a[i] * s + j[i] * c2 + q[i] * c3;
        acc[i] = a[i] + j[i] * s + q[i] * c2;
    }
}

/* the state and the inputs within the model's domain (StewartPlatform.step's checks) */
static ModelStatus domain(const Values *v, const Model *m, double t, char *msg, size_t n)
{
    const double *u = INPUTS(v);
    for (int i = 0; i < PLANT_CORE_N_INPUT; i++)
        if (!isfinite(u[i])) {
            snprintf(msg, n, "input %s = %s is not finite at t = %.6g s; every input must be a finite number",
                     VARIABLES[VR_LEG_FORCE_1 + i].name, isnan(u[i]) ? "nan" : u[i] > 0 ? "inf" : "-inf", t);
            return MODEL_DISCARD;
        }
    for (int i = 0; i < 12; i++)
        if (!isfinite(m->X[i])) {
            snprintf(msg, n, "state[%d] = %g is not finite at t = %.6g s", i + 1, m->X[i], t);
            return MODEL_DISCARD;
        }
    if (!(m->X[0] * m->X[0] + m->X[1] * m->X[1] + m->X[2] * m->X[2] < m->limit2)) {
        snprintf(msg, n, "the payload state diverged at t = %.6g s (displacement beyond the shortest leg length, "
                         "%.3g m); check the inputs' magnitudes and the controller's stability", t, sqrt(m->limit2));
        return MODEL_DISCARD;
    }
    return MODEL_OK;
}

ModelStatus model_me_derivatives(Values *v, void *model, double t, double dx[], char *msg, size_t n)
{
    Model *m = (Model *)model;
    const double *u = INPUTS(v);
    double pose[6], vel[6], acc[6];
    ModelStatus s = domain(v, m, t, msg, n);
    if (s != MODEL_OK) return s;
    base_at(u + 12, t - m->anchor, pose, vel, acc);
    if (plant_core_derivative(m->X, pose, vel, acc, u, u + 6, PARAMS(v), dx) != PLANT_CORE_OK) {
        snprintf(msg, n, "the generated dynamics could not be evaluated at t = %.6g s (a singular mass matrix?)", t);
        return MODEL_ERROR;
    }
    return MODEL_OK;
}

ModelStatus model_me_outputs(Values *v, void *model, double t, char *msg, size_t n)
{
    Model *m = (Model *)model;
    const double *u = INPUTS(v);
    double pose[6], vel[6], acc[6];
    base_at(u + 12, t - m->anchor, pose, vel, acc);
    publish_state(v, m->X);
    if (plant_core_outputs(m->X, pose, vel, acc, u, u + 6, PARAMS(v), OUTPUTS(v)) != PLANT_CORE_OK ||
        plant_core_derivative(m->X, pose, vel, acc, u, u + 6, PARAMS(v), &v->r[VR_DER_STATE_1]) != PLANT_CORE_OK) {
        snprintf(msg, n, "the generated dynamics could not be evaluated at t = %.6g s (a singular mass matrix?)", t);
        return MODEL_ERROR;
    }
    return MODEL_OK;
}

ModelStatus model_me_indicators(Values *v, void *model, double t, double z[], char *msg, size_t n)
{
    (void)v; (void)model; (void)t; (void)z; (void)msg; (void)n;
    return MODEL_OK; /* no event indicators */
}

ModelStatus model_me_event(Values *v, void *model, double t, fmi2EventInfo *info, char *msg, size_t n)
{
    (void)v; (void)model; (void)t; (void)msg; (void)n;
    info->newDiscreteStatesNeeded = fmi2False; /* no discrete states: nothing changes at an event */
    return MODEL_OK;
}

int model_me_step_event(Values *v, void *model, double t)
{
    (void)v; (void)model; (void)t;
    return 0;
}
#endif
