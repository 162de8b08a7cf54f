/*
 * plant_core.c - one communication step of the nonlinear Stewart-platform plant
 * (see plant_core.h). Hand-written C99 around the functions that
 * stewart_model/codegen.py generates from the numpy model (stewart_plant_gen.c).
 *
 * The integration follows stewart_model.integrate.rk4_step and
 * BaseMotion.taylor operation for operation (same products, same order of sums),
 * so that the C step agrees with the numpy one to rounding: the remaining
 * differences come from the order in which BLAS and the generated code sum the
 * products of a matrix product, and from the linear solve (Cholesky here, LU in
 * numpy).
 */
#include <math.h>
#include <string.h>

#include "plant_core.h"
#include "stewart_plant_gen.h"        /* generated: stewart_derivative, stewart_outputs, ... */
#include "stewart_plant_gen_layout.h" /* generated: STEWART_GEN_N_PARAMS, STEWART_GEN_PARAM_NAMES */

/* the generated code must have been generated for this interface's parameter count */
typedef char plant_core_params_match[(STEWART_GEN_N_PARAMS == PLANT_CORE_N_PARAMS) ? 1 : -1];

int plant_core_abi(void) { return PLANT_CORE_ABI; }

int plant_core_n_params(void) { return PLANT_CORE_N_PARAMS; }

const char *plant_core_param_names(void) { return STEWART_GEN_PARAM_NAMES; }

/* ------------------------------------------------------------------ generated calls */
/* CasADi's calling convention: argument and result pointer arrays plus integer and
 * real work arrays, sized by the generated header's *_SZ_* macros (+1: never empty). */

/* The state functions (derivative, outputs) take the same seven inputs and give one result. */
#define MAX_(a, b) ((a) > (b) ? (a) : (b))
typedef int (*state_function)(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);

static int call_state_function(state_function f, const double X[12], const double base_pose[6],
                               const double base_vel[6], const double base_acc[6], const double Fa[6],
                               const double wrench[6], const double params[81], double *out) {
    const double *arg[MAX_(stewart_derivative_SZ_ARG, stewart_outputs_SZ_ARG) + 1];
    double *res[MAX_(stewart_derivative_SZ_RES, stewart_outputs_SZ_RES) + 1];
    casadi_int iw[MAX_(stewart_derivative_SZ_IW, stewart_outputs_SZ_IW) + 1];
    double w[MAX_(stewart_derivative_SZ_W, stewart_outputs_SZ_W) + 1];
    arg[0] = X;
    arg[1] = base_pose;
    arg[2] = base_vel;
    arg[3] = base_acc;
    arg[4] = Fa;
    arg[5] = wrench;
    arg[6] = params;
    res[0] = out;
    return f(arg, res, iw, w, 0) ? PLANT_CORE_EVAL_FAILED : PLANT_CORE_OK;
}

int plant_core_derivative(const double X[12], const double base_pose[6], const double base_vel[6],
                          const double base_acc[6], const double Fa[6], const double wrench[6],
                          const double params[81], double Xdot[12]) {
    return call_state_function(stewart_derivative, X, base_pose, base_vel, base_acc, Fa, wrench, params, Xdot);
}

int plant_core_outputs(const double X[12], const double base_pose[6], const double base_vel[6],
                       const double base_acc[6], const double Fa[6], const double wrench[6],
                       const double params[81], double y[30]) {
    return call_state_function(stewart_outputs, X, base_pose, base_vel, base_acc, Fa, wrench, params, y);
}

int plant_core_home_mass_hp(const double params[81], double M[36], double Hp[36]) {
    const double *arg[stewart_home_mass_hp_SZ_ARG + 1];
    double *res[stewart_home_mass_hp_SZ_RES + 1];
    casadi_int iw[stewart_home_mass_hp_SZ_IW + 1];
    double w[stewart_home_mass_hp_SZ_W + 1];
    arg[0] = params;
    res[0] = M;
    res[1] = Hp;
    return stewart_home_mass_hp(arg, res, iw, w, 0) ? PLANT_CORE_EVAL_FAILED : PLANT_CORE_OK;
}

/* ------------------------------------------------------------------ initial state */
void plant_core_initial_state(const double pose[6], const double rate[6], double X[12]) {
    /* StewartPlatform._initial_state: [pose, rate[:3], omega_matrix(pose[3:]) @ rate[3:]],
     * omega_matrix = [[cp ct, -sp, z], [sp ct, cp, z], [-st, z, z + 1]], z = 0 * ct */
    double ct = cos(pose[4]), st = sin(pose[4]);
    double cp = cos(pose[5]), sp = sin(pose[5]);
    double z = 0.0 * ct;
    const double *r = rate + 3;
    int i;
    for (i = 0; i < 6; i++) X[i] = pose[i];
    for (i = 0; i < 3; i++) X[6 + i] = rate[i];
    X[9] = (cp * ct) * r[0] + (-sp) * r[1] + z * r[2];
    X[10] = (sp * ct) * r[0] + cp * r[1] + z * r[2];
    X[11] = (-st) * r[0] + z * r[1] + (z + 1.0) * r[2];
}

/* ------------------------------------------------------------------ the step */
typedef struct {
    double pose[6], vel[6], acc[6];
} BaseState;

/* BaseMotion.taylor(s) (pose, velocity and acceleration: the dynamics use no more):
 *   pose + vel s + acc (s^2/2) + jerk (s^3/6) + snap (s^4/24), and its derivatives */
static void taylor(const double *motion, double s, BaseState *b) {
    const double *p = motion, *v = motion + 6, *a = motion + 12, *j = motion + 18, *q = motion + 24;
    double s2 = s * s, s3 = s * s * s, s4 = s * s * s * s;
    double c2 = s2 / 2, c3 = s3 / 6, c4 = s4 / 24;
    int i;
    for (i = 0; i < 6; i++) {
        b->pose[i] = p[i] + v[i] * s + a[i] * c2 + j[i] * c3 + q[i] * c4;
        b->vel[i] = v[i] + a[i] * s + j[i] * c2 + q[i] * c3;
        b->acc[i] = a[i] + j[i] * s + q[i] * c2;
    }
}

static int deriv(const double *X, const BaseState *b, const double *Fa, const double *wrench, const double *params,
                 double *Xdot) {
    return plant_core_derivative(X, b->pose, b->vel, b->acc, Fa, wrench, params, Xdot);
}

int plant_core_step(double X[12], double y[30], const double u[42], const double params[81], double h, int substeps,
                    double limit2) {
    const double *Fa = u, *wrench = u + 6, *motion = u + 12;
    double x[12], xs[12], k1[12], k2[12], k3[12], k4[12], yn[30];
    BaseState b0, bm, b1;
    double dt, s = 0.0;
    int n, i, err = 0;
    if (substeps < 1 || !isfinite(h)) return PLANT_CORE_BAD_ARGUMENT;
    dt = h / substeps;
    memcpy(x, X, sizeof x);
    /* stewart_model.integrate.rk4_step */
    for (n = 0; n < substeps; n++) {
        double hd = 0.5 * dt, c = dt / 6.0;
        taylor(motion, s, &b0);
        taylor(motion, s + 0.5 * dt, &bm);
        taylor(motion, s + dt, &b1);
        err |= deriv(x, &b0, Fa, wrench, params, k1);
        for (i = 0; i < 12; i++) xs[i] = x[i] + hd * k1[i];
        err |= deriv(xs, &bm, Fa, wrench, params, k2);
        for (i = 0; i < 12; i++) xs[i] = x[i] + hd * k2[i];
        err |= deriv(xs, &bm, Fa, wrench, params, k3);
        for (i = 0; i < 12; i++) xs[i] = x[i] + dt * k3[i];
        err |= deriv(xs, &b1, Fa, wrench, params, k4);
        for (i = 0; i < 12; i++) x[i] = x[i] + c * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        s += dt;
    }
    if (err) return PLANT_CORE_EVAL_FAILED;
    /* StewartPlatform.step: refuse a non-finite state or one beyond the workspace */
    for (i = 0; i < 12; i++)
        if (!isfinite(x[i])) return PLANT_CORE_DIVERGED;
    if (!(x[0] * x[0] + x[1] * x[1] + x[2] * x[2] < limit2)) return PLANT_CORE_DIVERGED;
    /* outputs at the step's end: dyn.outputs(X, base.taylor(h), Fa, wrench) */
    taylor(motion, h, &b1);
    if (plant_core_outputs(x, b1.pose, b1.vel, b1.acc, Fa, wrench, params, yn)) return PLANT_CORE_EVAL_FAILED;
    memcpy(X, x, sizeof x);
    memcpy(y, yn, sizeof yn);
    return PLANT_CORE_OK;
}
