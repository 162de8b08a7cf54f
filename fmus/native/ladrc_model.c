/*
 * ladrc_model.c - LADRCNative: the controller FMU's model (native_model.h) over
 * ladrc_core (the law) and plant_core (the mass matrix and H_p at home, generated
 * from the numpy model, for B = M^-1 H_p).
 *
 * Variables are the Python LADRC's (native_vars.h). The model does what the Python
 * adapter fmus/controller/LADRC.py does: B from the controller's own plant model
 * (model.*, with the payload's mass and inertia scaled) or the explicit B[i,j], the
 * law configured and started from the initial measurement, one law step per doStep,
 * a tunable parameter set between steps applied (and validated) by the next step.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "ladrc_core.h"
#include "native_vars.h"
#include "plant_core.h"
#include "platform_params.h"

/* Forces are published in N; a build with -DLADRC_FORCE_SCALE=1000 publishes them in mN (the
 * LADRCVendor FMU, which plays a vendor's controller with other names and units). */
#ifndef LADRC_FORCE_SCALE
#define LADRC_FORCE_SCALE 1.0
#endif

/* The law's messages name an input as the Python twin does ("payload.pose[3] = nan ..."); a
 * build whose variables have other names (LADRCVendor: y[3]) says its own name instead, the one
 * a user finds in the model description. */
static void own_input_names(char *msg, size_t n)
{
    static const char *const twin[2] = {"payload.pose", "reference"};
    const int first[2] = {VR_PAYLOAD_POSE_1, VR_REFERENCE_1};
    char pattern[32], out[1024];
    for (int k = 0; k < 2; k++) {
        for (int i = 0; i < 6; i++) {
            const char *own = VARIABLES[first[k] + i].name;
            snprintf(pattern, sizeof pattern, "%s[%d] = ", twin[k], i + 1);
            char *at = strstr(msg, pattern);
            if (!at || strncmp(own, pattern, strlen(own)) == 0) continue; /* absent, or the same name */
            snprintf(out, sizeof out, "%.*s%s%s", (int)(at - msg), msg, own, at + strlen(pattern) - 3);
            snprintf(msg, n, "%s", out);
            return; /* the law names one input per message */
        }
    }
}

typedef struct {
    ladrc_core c;
    double tuning[5]; /* omega_o, omega_c, xi, b0, u_max as last handed to the law */
} Model;

size_t model_size(void) { return sizeof(Model); }

static void publish_scale(Values *v)
{
    if (LADRC_FORCE_SCALE == 1.0) return;
    for (int i = 0; i < 6; i++) {
        v->r[VR_LEG_FORCE_1 + i] *= LADRC_FORCE_SCALE;
        v->r[VR_LEG_FORCE_COMMAND_1 + i] *= LADRC_FORCE_SCALE;
    }
}

static const char *str(const Values *v, int vr) { return v->s[VARIABLES[vr].string_index]; }

static void tuning_of(const Values *v, double t[5])
{
    t[0] = v->r[VR_OMEGA_O];
    t[1] = v->r[VR_OMEGA_C];
    t[2] = v->r[VR_XI];
    t[3] = v->r[VR_B0];
    t[4] = v->r[VR_U_MAX];
}

/* x = A^-1 B for 6x6 row-major A (copied), B: Gaussian elimination with partial pivoting */
static int solve6(const double A_[36], const double B_[36], double X[36])
{
    double A[36];
    memcpy(A, A_, sizeof A);
    memcpy(X, B_, 36 * sizeof *X);
    for (int k = 0; k < 6; k++) {
        int p = k;
        for (int i = k + 1; i < 6; i++)
            if (fabs(A[6 * i + k]) > fabs(A[6 * p + k])) p = i;
        if (!(fabs(A[6 * p + k]) > 0.0)) return 0;
        if (p != k)
            for (int j = 0; j < 6; j++) {
                double a = A[6 * k + j]; A[6 * k + j] = A[6 * p + j]; A[6 * p + j] = a;
                double b = X[6 * k + j]; X[6 * k + j] = X[6 * p + j]; X[6 * p + j] = b;
            }
        for (int i = k + 1; i < 6; i++) {
            const double f = A[6 * i + k] / A[6 * k + k];
            for (int j = k; j < 6; j++) A[6 * i + j] -= f * A[6 * k + j];
            for (int j = 0; j < 6; j++) X[6 * i + j] -= f * X[6 * k + j];
        }
    }
    for (int k = 5; k >= 0; k--)
        for (int j = 0; j < 6; j++) {
            double s = X[6 * k + j];
            for (int i = k + 1; i < 6; i++) s -= A[6 * k + i] * X[6 * i + j];
            X[6 * k + j] = s / A[6 * k + k];
        }
    return 1;
}

/* B = M^-1 H_p at home from the controller's model (LADRC._B, stewart_ladrc.decoupling) */
static ModelStatus model_B(const Values *v, double B[36], char *msg, size_t n)
{
    if (v->i[VR_USE_EXPLICIT_B]) {
        memcpy(B, &v->r[VR_B_1_1], 36 * sizeof *B);
        return MODEL_OK;
    }
    const double mass = v->r[VR_MODEL_PAYLOAD_MASS];
    if (!(isfinite(mass) && mass > 0.0)) {
        snprintf(msg, n, "parameter model.payload.mass = %.17g is invalid: must be finite and > 0", mass);
        return MODEL_ERROR;
    }
    const int scales[2] = {VR_MODEL_MASS_SCALE, VR_MODEL_INERTIA_SCALE};
    for (int k = 0; k < 2; k++) {
        const double s = v->r[scales[k]];
        if (!(isfinite(s) && s > 0.0)) {
            snprintf(msg, n, "parameter %s = %.17g is invalid: must be finite and > 0", VARIABLES[scales[k]].name, s);
            return MODEL_ERROR;
        }
    }
    /* the model.* parameters are INERTIA_PARAMETERS: geometry and payload, then the upper and lower legs */
    double p[PP_COUNT], M[36], Hp[36];
    memset(p, 0, sizeof p);
    memcpy(p + PP_GEOMETRY_BASE_JOINT, &v->r[VR_MODEL_GEOMETRY_BASE_JOINT_1_1],
           (PP_LEG_STIFFNESS - PP_GEOMETRY_BASE_JOINT) * sizeof *p);
    memcpy(p + PP_LEG_UPPER_MASS, &v->r[VR_MODEL_LEG_UPPER_MASS], (PP_GRAVITY - PP_LEG_UPPER_MASS) * sizeof *p);
    p[PP_PAYLOAD_MASS] *= v->r[VR_MODEL_MASS_SCALE];
    for (int i = 0; i < 9; i++) p[PP_PAYLOAD_INERTIA + i] *= v->r[VR_MODEL_INERTIA_SCALE];
    if (plant_core_home_mass_hp(p, M, Hp) != PLANT_CORE_OK || !solve6(M, Hp, B)) {
        snprintf(msg, n, "the controller's model gives a singular mass matrix at home; check the model.* parameters");
        return MODEL_ERROR;
    }
    return MODEL_OK;
}

/* configure and start the law from the initial measurement; publish the outputs */
static ModelStatus build(Values *v, Model *m, char *msg, size_t n)
{
    double t[5], B[36];
    tuning_of(v, t);
    const double h = v->r[VR_SAMPLE_PERIOD];
    if (ladrc_validate_params(t[0], t[1], t[2], t[3], t[4], h, str(v, VR_OBSERVER), str(v, VR_GAINS), msg, n))
        return MODEL_ERROR;
    ModelStatus s = model_B(v, B, msg, n);
    if (s != MODEL_OK) return s;
    if (ladrc_configure(&m->c, t[0], t[1], t[2], t[3], t[4], h, str(v, VR_OBSERVER), str(v, VR_GAINS),
                        v->i[VR_ACTIVE], B, msg, n)) {
        const size_t len = strlen(msg);
        if (!v->i[VR_USE_EXPLICIT_B] && strncmp(msg, "parameter B ", 12) == 0 && len < n)
            snprintf(msg + len, n - len, " (B = J_p^-1 H_p of the controller's model, use_explicit_B = false: "
                                         "check the model.* parameters)");
        return MODEL_ERROR;
    }
    if (ladrc_initialize(&m->c, &v->r[VR_PAYLOAD_POSE_1], &v->r[VR_REFERENCE_1], &v->r[VR_LEG_FORCE_1],
                         &v->r[VR_LEG_FORCE_COMMAND_1], &v->r[VR_ESTIMATE_POSE_1], &v->r[VR_ESTIMATE_VELOCITY_1],
                         &v->r[VR_ESTIMATE_DISTURBANCE_1], msg, n)) {
        own_input_names(msg, n);
        return MODEL_ERROR;
    }
    publish_scale(v);
    memcpy(m->tuning, t, sizeof t);
    return MODEL_OK;
}

ModelStatus model_initial_outputs(Values *v, void *model, double start_time, char *msg, size_t n)
{
    Model scratch; /* the initial outputs only: the state is set up on leaving initialization mode */
    (void)model, (void)start_time;
    memset(&scratch, 0, sizeof scratch);
    return build(v, &scratch, msg, n);
}

ModelStatus model_initialize(Values *v, void *model, double start_time, char *msg, size_t n)
{
    (void)start_time;
    return build(v, (Model *)model, msg, n);
}

ModelStatus model_step(Values *v, void *model, double t, double h, char *msg, size_t n)
{
    Model *m = (Model *)model;
    double tune[5];
    tuning_of(v, tune);
    if (memcmp(tune, m->tuning, sizeof tune) != 0) { /* a tunable parameter was set: the next step applies it */
        ladrc_set_tuning(&m->c, tune[0], tune[1], tune[2], tune[3], tune[4]);
        memcpy(m->tuning, tune, sizeof tune);
    }
    int s = ladrc_step(&m->c, t, h, &v->r[VR_PAYLOAD_POSE_1], &v->r[VR_REFERENCE_1], &v->r[VR_LEG_FORCE_1],
                       &v->r[VR_LEG_FORCE_COMMAND_1], &v->r[VR_ESTIMATE_POSE_1], &v->r[VR_ESTIMATE_VELOCITY_1],
                       &v->r[VR_ESTIMATE_DISTURBANCE_1], msg, n);
    if (s == LADRC_OK) {
        publish_scale(v);
        return MODEL_OK;
    }
    own_input_names(msg, n);
    return s > LADRC_ERROR_STEP_SIZE ? MODEL_DISCARD : MODEL_ERROR;  /* a wrong step size: fmi2Error */
}
