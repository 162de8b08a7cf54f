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

typedef struct {
    double X[PLANT_CORE_N_STATE]; /* the nonlinear state */
    double limit2;                /* square of the shortest leg length at home */
    int substeps;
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

/* the checks of StewartPlatform._model and _initial_state */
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
    *limit2 = shortest_leg2(PARAMS(v));
    const double *pose = &v->r[VR_INITIAL_POSE_1];
    const double d2 = pose[0] * pose[0] + pose[1] * pose[1] + pose[2] * pose[2];
    if (!(d2 < *limit2)) {
        snprintf(msg, n, "parameter initial.pose = [%.17g, %.17g, %.17g, %.17g, %.17g, %.17g] is invalid: must be "
                         "finite and within %.3g m of home", pose[0], pose[1], pose[2], pose[3], pose[4], pose[5],
                 sqrt(*limit2));
        return MODEL_ERROR;
    }
    plant_core_initial_state(pose, &v->r[VR_INITIAL_VELOCITY_1], X);
    return MODEL_OK;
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

ModelStatus model_initial_outputs(Values *v, void *model, char *msg, size_t n)
{
    double X[12], limit2;
    (void)model;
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
