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
 *
 * The linear mode (plant_core_equilibrium .. plant_core_linear_step) does what
 * stewart_model.linearize does with dense loops written here, in a fixed order of
 * operations: no BLAS, no LAPACK, so the same doubles in any host, whichever BLAS
 * kernel or thread count the process has.
 */
#include <math.h>
#include <stdlib.h>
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

/* ------------------------------------------------------------------ dense linear algebra
 * Row-major, written out in the order of the loops: every sum runs over its index from
 * 0 up, starting from 0.0 (or from the first term where the Python reference does). */

/* C = A B for A (m x k), B (k x n); C must not alias A or B */
static void mat_mul(int m, int k, int n, const double *A, const double *B, double *C) {
    int i, j, l;
    for (i = 0; i < m; i++) {
        double *c = C + (size_t)i * n;
        for (j = 0; j < n; j++) c[j] = 0.0;
        for (l = 0; l < k; l++) {
            const double a = A[(size_t)i * k + l];
            const double *b = B + (size_t)l * n;
            for (j = 0; j < n; j++) c[j] += a * b[j];
        }
    }
}

/* X = A^-1 X for A (n x n, overwritten by its elimination), X (n x m): Gaussian
 * elimination with partial pivoting (the first largest pivot), then back substitution.
 * Returns 0 if a pivot is zero or not a number. */
static int solve(int n, double *A, int m, double *X) {
    int i, j, k;
    for (k = 0; k < n; k++) {
        int p = k;
        for (i = k + 1; i < n; i++)
            if (fabs(A[(size_t)i * n + k]) > fabs(A[(size_t)p * n + k])) p = i;
        if (!(fabs(A[(size_t)p * n + k]) > 0.0)) return 0;
        if (p != k) {
            for (j = 0; j < n; j++) {
                double a = A[(size_t)k * n + j];
                A[(size_t)k * n + j] = A[(size_t)p * n + j];
                A[(size_t)p * n + j] = a;
            }
            for (j = 0; j < m; j++) {
                double b = X[(size_t)k * m + j];
                X[(size_t)k * m + j] = X[(size_t)p * m + j];
                X[(size_t)p * m + j] = b;
            }
        }
        for (i = k + 1; i < n; i++) {
            const double f = A[(size_t)i * n + k] / A[(size_t)k * n + k];
            for (j = k; j < n; j++) A[(size_t)i * n + j] -= f * A[(size_t)k * n + j];
            for (j = 0; j < m; j++) X[(size_t)i * m + j] -= f * X[(size_t)k * m + j];
        }
    }
    for (k = n - 1; k >= 0; k--)
        for (j = 0; j < m; j++) {
            double s = X[(size_t)k * m + j];
            for (i = k + 1; i < n; i++) s -= A[(size_t)k * n + i] * X[(size_t)i * m + j];
            X[(size_t)k * m + j] = s / A[(size_t)k * n + k];
        }
    return 1;
}

int plant_core_home_decoupling(const double params[81], double B[36]) {
    double M[36], Hp[36];
    int i;
    if (plant_core_home_mass_hp(params, M, Hp) != PLANT_CORE_OK) return PLANT_CORE_EVAL_FAILED;
    for (i = 0; i < 36; i++)
        if (!isfinite(M[i]) || !isfinite(Hp[i])) return PLANT_CORE_SINGULAR;
    memcpy(B, Hp, sizeof Hp);
    return solve(6, M, 6, B) ? PLANT_CORE_OK : PLANT_CORE_SINGULAR;
}

/* ------------------------------------------------------------------ the linear mode */
/* The columns of the linearization: stewart_tangent, the forward derivative of
 * (derivative, outputs) along seed, at X and u (the continuous model's 30 inputs). */
static int tangent(const double X[12], const double u[30], const double params[81], const double seed[42],
                   double dXdot[12], double dy[30]) {
    const double *arg[stewart_tangent_SZ_ARG + 1];
    double *res[stewart_tangent_SZ_RES + 1];
    casadi_int iw[stewart_tangent_SZ_IW + 1];
    double w[stewart_tangent_SZ_W + 1];
    arg[0] = X;
    arg[1] = u;
    arg[2] = params;
    arg[3] = seed;
    res[0] = dXdot;
    res[1] = dy;
    return stewart_tangent(arg, res, iw, w, 0) ? PLANT_CORE_EVAL_FAILED : PLANT_CORE_OK;
}

/* u of the continuous model: forces, wrench, base pose, velocity, acceleration */
static int eval_at(const double X[12], const double u[30], const double params[81], double f[12], double y[30]) {
    int err = plant_core_derivative(X, u + 12, u + 18, u + 24, u, u + 6, params, f);
    if (y) err |= plant_core_outputs(X, u + 12, u + 18, u + 24, u, u + 6, params, y);
    return err ? PLANT_CORE_EVAL_FAILED : PLANT_CORE_OK;
}

int plant_core_equilibrium(const double params[81], double X[12], double *residual) {
    const double tol = 1e-13;
    const int max_iter = 50;
    double x[12], u[30], f[12], r[6], J[36], dx[6], seed[42], dX[12], dy[30];
    double scale = 1.0, step = INFINITY, big = 0.0;
    int it, i, j;
    memset(x, 0, sizeof x);
    memset(u, 0, sizeof u);
    for (i = 0; i < 3; i++)
        if (fabs(params[78 + i]) > scale) scale = fabs(params[78 + i]); /* gravity: the last three parameters */
    for (it = 0; it < max_iter; it++) {
        if (eval_at(x, u, params, f, NULL)) return PLANT_CORE_EVAL_FAILED;
        big = 0.0;
        for (i = 0; i < 6; i++) {
            r[i] = f[6 + i];
            if (!(fabs(r[i]) <= big)) big = fabs(r[i]); /* NaN propagates */
        }
        if (big < tol * scale || step < 1e-15) {
            memcpy(X, x, sizeof x);
            return PLANT_CORE_OK;
        }
        for (j = 0; j < 6; j++) {
            memset(seed, 0, sizeof seed);
            seed[j] = 1.0;
            if (tangent(x, u, params, seed, dX, dy)) return PLANT_CORE_EVAL_FAILED;
            for (i = 0; i < 6; i++) J[6 * i + j] = dX[6 + i];
        }
        memcpy(dx, r, sizeof r);
        if (!solve(6, J, 1, dx)) break;
        step = 0.0;
        for (i = 0; i < 6; i++) {
            x[i] -= dx[i];
            if (!(fabs(dx[i]) <= step)) step = fabs(dx[i]);
        }
    }
    if (residual) *residual = big;
    return PLANT_CORE_NO_EQUILIBRIUM;
}

int plant_core_linearize(const double X0[12], const double u0[30], const double params[81], double A[144],
                         double B[360], double C[360], double D[900], double f0[12], double y0[30]) {
    double seed[42], dX[12], dy[30];
    int i, j;
    if (eval_at(X0, u0, params, f0, y0)) return PLANT_CORE_EVAL_FAILED;
    for (j = 0; j < 42; j++) {
        memset(seed, 0, sizeof seed);
        seed[j] = 1.0;
        if (tangent(X0, u0, params, seed, dX, dy)) return PLANT_CORE_EVAL_FAILED;
        if (j < 12) {
            for (i = 0; i < 12; i++) A[12 * i + j] = dX[i];
            for (i = 0; i < 30; i++) C[12 * i + j] = dy[i];
        } else {
            for (i = 0; i < 12; i++) B[30 * i + j - 12] = dX[i];
            for (i = 0; i < 30; i++) D[30 * i + j - 12] = dy[i];
        }
    }
    return PLANT_CORE_OK;
}

/* Pade coefficients of degree 13 (Higham 2005, Table 10.4 of Higham's "Functions of
 * Matrices") and the largest 1-norm for which it is accurate to double precision */
static const double PADE13[14] = {64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                                  1187353796428800.0,  129060195264000.0,   10559470521600.0,
                                  670442572800.0,      33522128640.0,       1323241920.0,
                                  40840800.0,          960960.0,            16380.0,
                                  182.0,               1.0};
static const double THETA13 = 5.371920351148152;

int plant_core_expm(int n, const double *M, double *E) {
    const size_t nn = (size_t)n * n;
    double *work, *A, *A2, *A4, *A6, *U, *V, *T;
    double norm = 0.0;
    int s = 0, i, j, k;
    for (k = 0; k < (int)nn; k++)
        if (!isfinite(M[k])) return PLANT_CORE_SINGULAR;
    work = (double *)malloc(7 * nn * sizeof *work);
    if (!work) return PLANT_CORE_NO_MEMORY;
    A = work, A2 = A + nn, A4 = A2 + nn, A6 = A4 + nn, U = A6 + nn, V = U + nn, T = V + nn;
    for (j = 0; j < n; j++) { /* the 1-norm: the largest column sum */
        double c = 0.0;
        for (i = 0; i < n; i++) c += fabs(M[(size_t)i * n + j]);
        if (c > norm) norm = c;
    }
    if (norm > THETA13) s = (int)ceil(log2(norm / THETA13));
    for (k = 0; k < (int)nn; k++) A[k] = ldexp(M[k], -s);
    mat_mul(n, n, n, A, A, A2);
    mat_mul(n, n, n, A2, A2, A4);
    mat_mul(n, n, n, A4, A2, A6);
    /* U = A [A6 (b13 A6 + b11 A4 + b9 A2) + b7 A6 + b5 A4 + b3 A2 + b1 I]
     * V =    A6 (b12 A6 + b10 A4 + b8 A2) + b6 A6 + b4 A4 + b2 A2 + b0 I */
    for (k = 0; k < (int)nn; k++) T[k] = PADE13[13] * A6[k] + PADE13[11] * A4[k] + PADE13[9] * A2[k];
    mat_mul(n, n, n, A6, T, V);
    for (k = 0; k < (int)nn; k++) V[k] += PADE13[7] * A6[k] + PADE13[5] * A4[k] + PADE13[3] * A2[k];
    for (i = 0; i < n; i++) V[(size_t)i * n + i] += PADE13[1];
    mat_mul(n, n, n, A, V, U);
    for (k = 0; k < (int)nn; k++) T[k] = PADE13[12] * A6[k] + PADE13[10] * A4[k] + PADE13[8] * A2[k];
    mat_mul(n, n, n, A6, T, V);
    for (k = 0; k < (int)nn; k++) V[k] += PADE13[6] * A6[k] + PADE13[4] * A4[k] + PADE13[2] * A2[k];
    for (i = 0; i < n; i++) V[(size_t)i * n + i] += PADE13[0];
    /* (V - U) R = (V + U) */
    for (k = 0; k < (int)nn; k++) {
        const double v = V[k], u = U[k];
        T[k] = v - u;
        E[k] = v + u;
    }
    if (!solve(n, T, n, E)) {
        free(work);
        return PLANT_CORE_SINGULAR;
    }
    for (i = 0; i < s; i++) { /* undo the scaling: R^(2^s) */
        mat_mul(n, n, n, E, E, T);
        memcpy(E, T, nn * sizeof *E);
    }
    free(work);
    for (k = 0; k < (int)nn; k++)
        if (!isfinite(E[k])) return PLANT_CORE_SINGULAR;
    return PLANT_CORE_OK;
}

int plant_core_discretize(const double A[144], const double B[360], const double C[360], const double D[900],
                          const double f0[12], const double y0[30], double h, double W[2310]) {
    enum { NX = PLANT_CORE_N_STATE, NU = PLANT_CORE_N_INPUT, NL = PLANT_CORE_N_LIN_INPUT,
           N = PLANT_CORE_W_COLS, NY = PLANT_CORE_N_OUTPUT };
    double *G, *Phi, *out;
    int i, j, k, status;
    if (!isfinite(h)) return PLANT_CORE_BAD_ARGUMENT;
    G = (double *)calloc((size_t)3 * N * N, sizeof *G);
    if (!G) return PLANT_CORE_NO_MEMORY;
    Phi = G + N * N;
    out = Phi + N * N;
    /* the augmented generator of DiscreteLinearPlant: x, the held inputs with the base's
     * derivative chain pose' = velocity, ..., jerk' = snap, and a constant 1 for f0 */
    for (i = 0; i < NX; i++) {
        for (j = 0; j < NX; j++) G[i * N + j] = A[NX * i + j];
        for (j = 0; j < NL; j++) G[i * N + NX + j] = B[NL * i + j];
        G[i * N + N - 1] = f0[i];
    }
    for (k = 0; k < 4; k++) /* rows of pose, velocity, acceleration, jerk (inputs 12.. of u) */
        for (i = 0; i < 6; i++) G[(NX + 12 + 6 * k + i) * N + NX + 12 + 6 * (k + 1) + i] = 1.0;
    for (k = 0; k < N * N; k++) G[k] *= h;
    status = plant_core_expm(N, G, Phi);
    if (status != PLANT_CORE_OK) {
        free(G);
        return status;
    }
    /* out = C Phi[x rows] + D Phi[continuous-input rows]; out[:, -1] += y0 */
    for (i = 0; i < NY; i++)
        for (j = 0; j < N; j++) {
            double c = 0.0, d = 0.0;
            for (k = 0; k < NX; k++) c += C[NX * i + k] * Phi[k * N + j];
            for (k = 0; k < NL; k++) d += D[NL * i + k] * Phi[(NX + k) * N + j];
            out[i * N + j] = c + d;
        }
    for (i = 0; i < NY; i++) out[i * N + N - 1] += y0[i];
    memcpy(W, Phi, (size_t)NX * N * sizeof *W);
    memcpy(W + NX * N, out, (size_t)NY * N * sizeof *W);
    free(G);
    return PLANT_CORE_OK;
}

int plant_core_linear_step(const double W[2310], double xin[55], double r[42], double limit2) {
    double next[PLANT_CORE_W_ROWS];
    int i, j;
    /* row i's sum runs over j from 0 up, as a dot product would; the 42 sums advance side
     * by side (independent accumulators, no dependency chain through one register) */
    for (i = 0; i < PLANT_CORE_W_ROWS; i++) next[i] = 0.0;
    for (j = 0; j < PLANT_CORE_W_COLS; j++) {
        const double x = xin[j];
        for (i = 0; i < PLANT_CORE_W_ROWS; i++) next[i] += W[i * PLANT_CORE_W_COLS + j] * x;
    }
    if (!(next[0] * next[0] + next[1] * next[1] + next[2] * next[2] < limit2)) return PLANT_CORE_DIVERGED;
    memcpy(r, next, sizeof next);
    memcpy(xin, next, PLANT_CORE_N_STATE * sizeof *xin);
    return PLANT_CORE_OK;
}

void plant_core_linear_outputs(const double C[360], const double D[900], const double y0[30], const double dx[12],
                               const double u[30], double y[30]) {
    int i, j;
    for (i = 0; i < PLANT_CORE_N_OUTPUT; i++) {
        double c = 0.0, d = 0.0;
        for (j = 0; j < PLANT_CORE_N_STATE; j++) c += C[PLANT_CORE_N_STATE * i + j] * dx[j];
        for (j = 0; j < PLANT_CORE_N_LIN_INPUT; j++) d += D[PLANT_CORE_N_LIN_INPUT * i + j] * u[j];
        y[i] = (y0[i] + c) + d;
    }
}
