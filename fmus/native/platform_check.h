/*
 * platform_check.h - the platform parameters checked as the Python plant checks them.
 *
 * The native plant refuses exactly what the Python StewartPlatform refuses, with the
 * same message: the checks of stewart_model.params (Geometry, Payload, Legs, Platform,
 * in the order Platform.from_dict builds them), the renaming of
 * parameter_table.platform_from_values (leg.upper.inertia -> leg.upper.inertia_axial or
 * _transverse), and the refusal of a platform without a static equilibrium
 * (StewartPlatform._model and stewart_slavekit's model_failure). Values are written as
 * Python's repr writes them (py_repr.h). Included by plant_model.c, after native_vars.h
 * and platform_params.h.
 *
 * The singular values of H_p come from a one-sided Jacobi SVD and the inertia's
 * principal moments from a Jacobi eigensolver, not LAPACK's: the verdicts agree but for
 * values within rounding of a limit, and the condition number a singular layout's
 * message quotes (3 digits) may differ where it is beyond about 1e15.
 */
#ifndef STEWART_PLATFORM_CHECK_H
#define STEWART_PLATFORM_CHECK_H

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "py_repr.h"

/* "parameter NAME = VALUE is invalid: VALID" with VALUE the repr of rows x cols doubles
 * (a scalar for rows == 0, a flat list for cols == 0) */
static ModelStatus pc_refuse(char *msg, size_t n, const char *name, const double *x, int rows, int cols,
                             const char *valid)
{
    char value[1024];
    if (rows == 0) py_repr_double(x[0], value, sizeof value);
    else py_repr_list(x, rows, cols, value, sizeof value);
    snprintf(msg, n, "parameter %s = %s is invalid: %s", name, value, valid);
    return MODEL_ERROR;
}

static int pc_all_finite(const double *x, int count)
{
    for (int i = 0; i < count; i++)
        if (!isfinite(x[i])) return 0;
    return 1;
}

/* the singular values of the 6 x 6 matrix a (row-major), descending: one-sided Jacobi */
static void pc_singular_values6(const double a_in[36], double sv[6])
{
    double a[36];
    memcpy(a, a_in, sizeof a);
    for (int sweep = 0; sweep < 60; sweep++) {
        int rotated = 0;
        for (int p = 0; p < 5; p++)
            for (int q = p + 1; q < 6; q++) {
                double alpha = 0.0, beta = 0.0, gamma = 0.0;
                for (int i = 0; i < 6; i++) {
                    alpha += a[6 * i + p] * a[6 * i + p];
                    beta += a[6 * i + q] * a[6 * i + q];
                    gamma += a[6 * i + p] * a[6 * i + q];
                }
                if (gamma == 0.0 || fabs(gamma) <= 1e-17 * sqrt(alpha * beta)) continue;
                rotated = 1;
                const double zeta = (beta - alpha) / (2.0 * gamma);
                const double t = (zeta >= 0 ? 1.0 : -1.0) / (fabs(zeta) + sqrt(1.0 + zeta * zeta));
                const double c = 1.0 / sqrt(1.0 + t * t), s = c * t;
                for (int i = 0; i < 6; i++) {
                    const double x = a[6 * i + p], y = a[6 * i + q];
                    a[6 * i + p] = c * x - s * y;
                    a[6 * i + q] = s * x + c * y;
                }
            }
        if (!rotated) break;
    }
    for (int j = 0; j < 6; j++) {
        double s = 0.0;
        for (int i = 0; i < 6; i++) s += a[6 * i + j] * a[6 * i + j];
        sv[j] = sqrt(s);
    }
    for (int i = 0; i < 6; i++) /* descending */
        for (int j = i + 1; j < 6; j++)
            if (sv[j] > sv[i]) {
                const double t = sv[i];
                sv[i] = sv[j];
                sv[j] = t;
            }
}

/* the eigenvalues of the symmetric 3 x 3 matrix m (row-major), ascending: cyclic Jacobi */
static void pc_eigenvalues3(const double m[9], double ev[3])
{
    double a[9];
    memcpy(a, m, sizeof a);
    for (int sweep = 0; sweep < 50; sweep++) {
        const double off = a[1] * a[1] + a[2] * a[2] + a[5] * a[5];
        if (off == 0.0) break;
        for (int p = 0; p < 2; p++)
            for (int q = p + 1; q < 3; q++) {
                const double apq = a[3 * p + q];
                if (apq == 0.0) continue;
                const double theta = (a[3 * q + q] - a[3 * p + p]) / (2.0 * apq);
                const double t = (theta >= 0 ? 1.0 : -1.0) / (fabs(theta) + sqrt(1.0 + theta * theta));
                const double c = 1.0 / sqrt(1.0 + t * t), s = t * c;
                for (int k = 0; k < 3; k++) { /* columns p, q */
                    const double x = a[3 * k + p], y = a[3 * k + q];
                    a[3 * k + p] = c * x - s * y;
                    a[3 * k + q] = s * x + c * y;
                }
                for (int k = 0; k < 3; k++) { /* rows p, q */
                    const double x = a[3 * p + k], y = a[3 * q + k];
                    a[3 * p + k] = c * x - s * y;
                    a[3 * q + k] = s * x + c * y;
                }
                a[3 * p + q] = a[3 * q + p] = 0.0;
            }
    }
    ev[0] = a[0], ev[1] = a[4], ev[2] = a[8];
    for (int i = 0; i < 3; i++)
        for (int j = i + 1; j < 3; j++)
            if (ev[j] < ev[i]) {
                const double t = ev[i];
                ev[i] = ev[j];
                ev[j] = t;
            }
}

/* _finite_positive (strict) or _finite_nonnegative */
static ModelStatus pc_scalar(char *msg, size_t n, const char *name, double x, int strict)
{
    if (!isfinite(x) || (strict ? x <= 0.0 : x < 0.0))
        return pc_refuse(msg, n, name, &x, 0, 0, strict ? "must be finite and > 0" : "must be finite and >= 0");
    return MODEL_OK;
}

/* leg.upper.inertia / leg.lower.inertia = [axial, transverse], named as platform_from_values names them */
static ModelStatus pc_leg_inertia(char *msg, size_t n, const char *level, const double *axial,
                                  const double *transverse)
{
    const double a[2] = {*axial, *transverse};
    char name[64];
    const char *valid = !pc_all_finite(a, 2) ? "every entry must be finite"
                        : (a[0] < 0 || a[1] < 0) ? "moments of inertia must be >= 0" : NULL;
    if (!valid) return MODEL_OK;
    /* the culprit: the first of the two that is not finite or negative */
    const int k = !(isfinite(a[0]) && a[0] >= 0.0) ? 0 : 1;
    snprintf(name, sizeof name, "leg.%s.inertia_%s", level, k == 0 ? "axial" : "transverse");
    return pc_refuse(msg, n, name, &a[k], 0, 0, valid);
}

/* Geometry, Payload, Legs and Platform's checks of the 81 parameters p (PLATFORM_PARAMETERS order) */
static ModelStatus platform_check(const double *p, char *msg, size_t n)
{
    char name[64], valid[320];
    const double *b = p + PP_GEOMETRY_BASE_JOINT, *pj = p + PP_GEOMETRY_PAYLOAD_JOINT;
    const double *home = p + PP_GEOMETRY_HOME_POSITION;
    /* Geometry */
    if (!pc_all_finite(b, 18)) return pc_refuse(msg, n, "geometry.base_joint", b, 6, 3, "every entry must be finite");
    if (!pc_all_finite(pj, 18))
        return pc_refuse(msg, n, "geometry.payload_joint", pj, 6, 3, "every entry must be finite");
    if (!pc_all_finite(home, 3))
        return pc_refuse(msg, n, "geometry.home_position", home, 3, 0, "every entry must be finite");
    double legs[18], lengths[6], longest = 0.0;
    for (int i = 0; i < 6; i++) {
        double s = 0.0;
        for (int j = 0; j < 3; j++) {
            legs[3 * i + j] = home[j] + pj[3 * i + j] - b[3 * i + j];
            s += legs[3 * i + j] * legs[3 * i + j];
        }
        lengths[i] = sqrt(s);
        if (lengths[i] > longest) longest = lengths[i];
    }
    for (int i = 0; i < 6; i++)
        if (lengths[i] < 1e-6) {
            snprintf(name, sizeof name, "geometry.payload_joint[%d]", i + 1);
            snprintf(valid, sizeof valid, "leg %d has zero length at the home pose (geometry.base_joint[%d] and "
                     "geometry.payload_joint[%d] meet); joints must be distinct", i + 1, i + 1, i + 1);
            return pc_refuse(msg, n, name, pj + 3 * i, 3, 0, valid);
        }
    double Hp[36], sv[6]; /* eq. 5 at home: column i = [n_i; p_i x n_i] */
    for (int i = 0; i < 6; i++) {
        const double *u = &legs[3 * i], *q = pj + 3 * i, l = lengths[i];
        const double nx = u[0] / l, ny = u[1] / l, nz = u[2] / l;
        Hp[0 * 6 + i] = nx, Hp[1 * 6 + i] = ny, Hp[2 * 6 + i] = nz;
        Hp[3 * 6 + i] = q[1] * nz - q[2] * ny;
        Hp[4 * 6 + i] = q[2] * nx - q[0] * nz;
        Hp[5 * 6 + i] = q[0] * ny - q[1] * nx;
    }
    pc_singular_values6(Hp, sv);
    if (sv[5] < 1e-9 * fmax(sv[0], 1e-300)) {
        snprintf(valid, sizeof valid, "the joint layout (geometry.base_joint, geometry.payload_joint, "
                 "geometry.home_position) makes H_p singular at the home pose (condition number "
                 "%.3g); move the joints so that the six legs constrain all six axes", sv[0] / fmax(sv[5], 1e-300));
        return pc_refuse(msg, n, "geometry.payload_joint", pj, 6, 3, valid);
    }
    /* Payload */
    ModelStatus s;
    if ((s = pc_scalar(msg, n, "payload.mass", p[PP_PAYLOAD_MASS], 1)) != MODEL_OK) return s;
    if (!pc_all_finite(p + PP_PAYLOAD_COM, 3))
        return pc_refuse(msg, n, "payload.com", p + PP_PAYLOAD_COM, 3, 0, "every entry must be finite");
    const double *I = p + PP_PAYLOAD_INERTIA;
    if (!pc_all_finite(I, 9)) return pc_refuse(msg, n, "payload.inertia", I, 3, 3, "every entry must be finite");
    double asym = 0.0, big = 0.0, ev[3];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            asym = fmax(asym, fabs(I[3 * i + j] - I[3 * j + i]));
            big = fmax(big, fabs(I[3 * i + j]));
        }
    if (asym > 1e-12 * fmax(big, 1e-300)) return pc_refuse(msg, n, "payload.inertia", I, 3, 3, "must be symmetric");
    pc_eigenvalues3(I, ev);
    if (ev[0] <= 0.0)
        return pc_refuse(msg, n, "payload.inertia", I, 3, 3, "must be positive definite (all principal moments > 0)");
    if (ev[2] > ev[0] + ev[1] + 1e-12 * ev[2])
        return pc_refuse(msg, n, "payload.inertia", I, 3, 3,
                         "principal moments must satisfy the triangle inequality I3 <= I1 + I2");
    /* Legs */
    for (int i = 0; i < 6; i++) {
        snprintf(name, sizeof name, "leg.stiffness[%d]", i + 1);
        if ((s = pc_scalar(msg, n, name, p[PP_LEG_STIFFNESS + i], 1)) != MODEL_OK) return s;
        snprintf(name, sizeof name, "leg.damping[%d]", i + 1);
        if ((s = pc_scalar(msg, n, name, p[PP_LEG_DAMPING + i], 0)) != MODEL_OK) return s;
    }
    if ((s = pc_scalar(msg, n, "leg.upper.mass", p[PP_LEG_UPPER_MASS], 0)) != MODEL_OK) return s;
    if ((s = pc_scalar(msg, n, "leg.lower.mass", p[PP_LEG_LOWER_MASS], 0)) != MODEL_OK) return s;
    if ((s = pc_scalar(msg, n, "leg.upper.com_distance", p[PP_LEG_UPPER_COM_DISTANCE], 0)) != MODEL_OK) return s;
    if ((s = pc_scalar(msg, n, "leg.lower.com_distance", p[PP_LEG_LOWER_COM_DISTANCE], 0)) != MODEL_OK) return s;
    if ((s = pc_leg_inertia(msg, n, "upper", p + PP_LEG_UPPER_INERTIA_AXIAL, p + PP_LEG_UPPER_INERTIA_TRANSVERSE)))
        return s;
    if ((s = pc_leg_inertia(msg, n, "lower", p + PP_LEG_LOWER_INERTIA_AXIAL, p + PP_LEG_LOWER_INERTIA_TRANSVERSE)))
        return s;
    const double *l0 = p + PP_LEG_FREE_LENGTH;
    if (!pc_all_finite(l0, 6)) return pc_refuse(msg, n, "leg.free_length", l0, 6, 0, "every entry must be finite");
    for (int i = 0; i < 6; i++) {
        snprintf(name, sizeof name, "leg.free_length[%d]", i + 1);
        if ((s = pc_scalar(msg, n, name, l0[i], 1)) != MODEL_OK) return s;
    }
    /* Platform */
    if (!pc_all_finite(p + PP_GRAVITY, 3))
        return pc_refuse(msg, n, "gravity", p + PP_GRAVITY, 3, 0, "every entry must be finite");
    const char *com_names[2] = {"leg.upper.com_distance", "leg.lower.com_distance"};
    const double com[2] = {p[PP_LEG_UPPER_COM_DISTANCE], p[PP_LEG_LOWER_COM_DISTANCE]};
    for (int k = 0; k < 2; k++)
        if (com[k] > 2.0 * longest) {
            snprintf(valid, sizeof valid, "must not exceed twice the longest home leg (%.4g m)", 2.0 * longest);
            return pc_refuse(msg, n, com_names[k], &com[k], 0, 0, valid);
        }
    return MODEL_OK;
}

#endif
