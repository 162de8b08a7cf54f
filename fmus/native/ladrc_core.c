/*
 * ladrc_core.c - the discrete six-channel LADRC law in plain C99 (see ladrc_core.h).
 *
 * The reference is the Python law fmus/controller/stewart_ladrc/law.py and its FMU
 * adapter fmus/controller/LADRC.py; tests/unit/test_ladrc_core.py checks this file
 * against both. The arithmetic follows the Python expressions operation by operation
 * where that is cheap (the gains use the same libm functions in the same order, so
 * they come out bit-identical with the same C library); the matrix products of the
 * Python run in OpenBLAS, whose summation order and fused multiply-adds are not
 * reproduced, so the law agrees to rounding, not bit for bit: each step to a few eps,
 * and over 2000 steps (the observer's z3 integrates the differences) to about 1e-13 of
 * each signal's size, as far as the Python drifts from itself with another valid B^-1.
 *
 * Compile without contraction of a * b + c into fused multiply-adds (GCC's default in
 * ISO C mode, -std=c99; clang honours the pragma below) and without -ffast-math.
 */
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#endif

#include "ladrc_core.h"

#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define N LADRC_N

static const char *const OBSERVER_NAMES[3] = {"current", "predictive", "euler"};
static const char *const GAINS_NAMES[2] = {"pole-mapped", "continuous"};

/* ======================================================================== messages */

typedef struct msgbuf {
    char *buf;
    size_t cap;
    size_t len;
} msgbuf;

static void mb_init(msgbuf *m, char *buf, size_t cap)
{
    m->buf = buf;
    m->cap = buf ? cap : 0;
    m->len = 0;
    if (m->cap)
        buf[0] = '\0';
}

static void mb_putn(msgbuf *m, const char *s, size_t n)
{
    size_t room;
    if (m->cap == 0)
        return;
    room = m->cap - 1 - m->len; /* len < cap always */
    if (n > room)
        n = room;
    memcpy(m->buf + m->len, s, n);
    m->len += n;
    m->buf[m->len] = '\0';
}

static void mb_put(msgbuf *m, const char *s) { mb_putn(m, s, strlen(s)); }

static void mb_putc(msgbuf *m, char ch) { mb_putn(m, &ch, 1); }

/* Parse "%.*e" output: the significant digits (the C locale's decimal point is skipped,
 * whatever it is) and the decimal exponent of the first digit. Returns the digit count. */
static int parse_e(const char *buf, char digits[24], int *exp10)
{
    const char *s;
    int k = 0;
    for (s = buf; *s && *s != 'e' && *s != 'E'; ++s)
        if (*s >= '0' && *s <= '9' && k < 20)
            digits[k++] = *s;
    digits[k] = '\0';
    *exp10 = *s ? atoi(s + 1) : 0;
    return k;
}

/* Does digits[0..k) x 10^(exp10 - k + 1) read back as x? (No decimal point is written, so
 * strtod's locale does not matter.) */
static int reads_back(const char *digits, int k, int exp10, double x)
{
    char buf[48];
    snprintf(buf, sizeof buf, "%.*se%d", k, digits, exp10 - k + 1);
    return strtod(buf, NULL) == x;
}

/* The next k-digit decimal above (dir > 0) or below (dir < 0) digits x 10^exp10, in place. */
static void step_digits(char digits[24], int k, int *exp10, int dir)
{
    int i;
    if (dir > 0) {
        for (i = k - 1; i >= 0 && digits[i] == '9'; --i)
            digits[i] = '0';
        if (i >= 0) {
            digits[i]++;
        } else { /* 99..9 -> 100..0, one decade up */
            digits[0] = '1';
            ++*exp10;
        }
    } else {
        for (i = k - 1; i >= 0 && digits[i] == '0'; --i)
            digits[i] = '9';
        if (i >= 0)
            digits[i]--;
        if (digits[0] == '0') { /* 100..0 -> 99..9 of the decade below */
            for (i = 0; i < k; ++i)
                digits[i] = '9';
            --*exp10;
        }
    }
}

/* Significant decimal digits of the finite x >= 0: ndig of them (1..17), correctly rounded,
 * or with ndig = 0 the fewest that read back as x and, of those, the nearest to x (Python's
 * repr, David Gay's shortest mode). Trailing zeros are dropped (one digit is kept); *decpt
 * is the position of the decimal point, x = 0.d1d2... 10^decpt. */
static int decimal_digits(double x, int ndig, char digits[24], int *decpt)
{
    char buf[48], alt[24];
    int p, k = 0, e = 0, e2, dir, done = 0;
    if (ndig == 0) {
        for (p = 0; p < 17 && !done; ++p) {
            snprintf(buf, sizeof buf, "%.*e", p, x);
            k = parse_e(buf, digits, &e);
            done = reads_back(digits, k, e, x);
            /* The nearest decimal of p+1 digits is outside the interval that rounds to x; at
             * a power of two that interval is lopsided and the neighbour on its other side
             * may be inside (the shortest string is then not the nearest one of its length). */
            for (dir = 1; dir >= -1 && !done; dir -= 2) {
                memcpy(alt, digits, (size_t)k + 1);
                e2 = e;
                step_digits(alt, k, &e2, dir);
                if (reads_back(alt, k, e2, x)) {
                    memcpy(digits, alt, (size_t)k + 1);
                    e = e2;
                    done = 1;
                }
            }
        }
    } else {
        snprintf(buf, sizeof buf, "%.*e", ndig - 1, x);
        k = parse_e(buf, digits, &e);
    }
    *decpt = e + 1;
    while (k > 1 && digits[k - 1] == '0')
        digits[--k] = '\0';
    return k;
}

static void put_exponent(msgbuf *m, int e)
{
    char buf[16];
    snprintf(buf, sizeof buf, "e%c%02d", e < 0 ? '-' : '+', e < 0 ? -e : e);
    mb_put(m, buf);
}

static void put_zeros(msgbuf *m, int n)
{
    while (n-- > 0)
        mb_putc(m, '0');
}

/* Python's repr(float). */
static void put_repr(msgbuf *m, double x)
{
    char d[24];
    int n, decpt;
    if (isnan(x)) {
        mb_put(m, "nan");
        return;
    }
    if (isinf(x)) {
        mb_put(m, x > 0 ? "inf" : "-inf");
        return;
    }
    if (signbit(x))
        mb_putc(m, '-');
    n = decimal_digits(fabs(x), 0, d, &decpt);
    if (decpt <= -4 || decpt > 16) { /* CPython's format_float_short, type 'r' */
        mb_putc(m, d[0]);
        if (n > 1) {
            mb_putc(m, '.');
            mb_put(m, d + 1);
        }
        put_exponent(m, decpt - 1);
    } else if (decpt <= 0) {
        mb_put(m, "0.");
        put_zeros(m, -decpt);
        mb_put(m, d);
    } else if (decpt >= n) {
        mb_put(m, d);
        put_zeros(m, decpt - n);
        mb_put(m, ".0");
    } else {
        mb_putn(m, d, (size_t)decpt);
        mb_putc(m, '.');
        mb_put(m, d + decpt);
    }
}

/* Python's format(x, ".<prec>g"). */
static void put_g(msgbuf *m, double x, int prec)
{
    char d[24];
    int n, decpt, e;
    if (isnan(x)) {
        mb_put(m, "nan");
        return;
    }
    if (isinf(x)) {
        mb_put(m, x > 0 ? "inf" : "-inf");
        return;
    }
    if (signbit(x))
        mb_putc(m, '-');
    n = decimal_digits(fabs(x), prec, d, &decpt);
    e = decpt - 1;
    if (e >= -4 && e < prec) {
        if (decpt <= 0) {
            mb_put(m, "0.");
            put_zeros(m, -decpt);
            mb_put(m, d);
        } else if (decpt >= n) {
            mb_put(m, d);
            put_zeros(m, decpt - n);
        } else {
            mb_putn(m, d, (size_t)decpt);
            mb_putc(m, '.');
            mb_put(m, d + decpt);
        }
    } else {
        mb_putc(m, d[0]);
        if (n > 1) {
            mb_putc(m, '.');
            mb_put(m, d + 1);
        }
        put_exponent(m, e);
    }
}

/* Python's repr(str) for the ASCII range; other bytes (UTF-8) are copied as they are,
 * which is what Python does for printable non-ASCII characters. NULL reads as None. */
static void put_repr_str(msgbuf *m, const char *s)
{
    char q, esc[8];
    const unsigned char *p;
    if (!s) {
        mb_put(m, "None");
        return;
    }
    q = (strchr(s, '\'') && !strchr(s, '"')) ? '"' : '\'';
    mb_putc(m, q);
    for (p = (const unsigned char *)s; *p; ++p) {
        if (*p == (unsigned char)q || *p == '\\') {
            mb_putc(m, '\\');
            mb_putc(m, (char)*p);
        } else if (*p == '\t') {
            mb_put(m, "\\t");
        } else if (*p == '\n') {
            mb_put(m, "\\n");
        } else if (*p == '\r') {
            mb_put(m, "\\r");
        } else if (*p < 0x20 || *p == 0x7f) {
            snprintf(esc, sizeof esc, "\\x%02x", (unsigned)*p);
            mb_put(m, esc);
        } else {
            mb_putc(m, (char)*p);
        }
    }
    mb_putc(m, q);
}

/* ParameterError's text: "parameter NAME = VALUE is invalid: VALID" (VALID put by the caller). */
static void put_parameter_error(msgbuf *m, const char *name, double value)
{
    mb_put(m, "parameter ");
    mb_put(m, name);
    mb_put(m, " = ");
    put_repr(m, value);
    mb_put(m, " is invalid: ");
}

/* The value of B in validate_B's error: a.tolist(). */
static void put_B_error(msgbuf *m, const double B[36])
{
    int i, j;
    mb_put(m, "parameter B = [");
    for (i = 0; i < N; ++i) {
        mb_put(m, i ? ", [" : "[");
        for (j = 0; j < N; ++j) {
            if (j)
                mb_put(m, ", ");
            put_repr(m, B[N * i + j]);
        }
        mb_putc(m, ']');
    }
    mb_put(m, "] is invalid: ");
}

int ladrc_repr(double x, char *buf, size_t size)
{
    char tmp[64];
    msgbuf m;
    mb_init(&m, tmp, sizeof tmp);
    put_repr(&m, x);
    if (buf && size) {
        msgbuf o;
        mb_init(&o, buf, size);
        mb_put(&o, tmp);
    }
    return (int)m.len;
}

/* ======================================================================== validation */

/* law._finite: finite, and > 0 (positive) or != 0 (nonzero). */
static int check_real(msgbuf *m, const char *name, double v, const char *valid, int positive, int nonzero)
{
    if (!isfinite(v) || (positive && v <= 0.0) || (nonzero && v == 0.0)) {
        put_parameter_error(m, name, v);
        mb_put(m, valid);
        return 1;
    }
    return 0;
}

static int check_tuning(msgbuf *m, double omega_o, double omega_c, double xi, double b0, double u_max)
{
    return check_real(m, "omega_o", omega_o, "observer bandwidth [rad/s]: must be finite and > 0", 1, 0) ||
           check_real(m, "omega_c", omega_c, "controller bandwidth [rad/s]: must be finite and > 0", 1, 0) ||
           check_real(m, "xi", xi, "damping ratio [1]: must be finite and > 0", 1, 0) ||
           check_real(m, "b0", b0, "input gain [1]: must be finite and != 0", 0, 1) ||
           check_real(m, "u_max", u_max, "force limit [N]: must be finite and > 0", 1, 0);
}

static int lookup(const char *s, const char *const *names, int n)
{
    int i;
    if (!s)
        return -1;
    for (i = 0; i < n; ++i)
        if (strcmp(s, names[i]) == 0)
            return i;
    return -1;
}

static int check_choice(msgbuf *m, const char *name, const char *value, const char *const *names, int n)
{
    int i;
    if (lookup(value, names, n) >= 0)
        return 0;
    mb_put(m, "parameter ");
    mb_put(m, name);
    mb_put(m, " = ");
    put_repr_str(m, value);
    mb_put(m, " is invalid: must be one of ");
    for (i = 0; i < n; ++i) {
        if (i)
            mb_put(m, ", ");
        put_repr_str(m, names[i]);
    }
    return 1;
}

int ladrc_validate_params(double omega_o, double omega_c, double xi, double b0, double u_max, double h,
                          const char *observer, const char *gains, char *msg, size_t msg_size)
{
    msgbuf m;
    mb_init(&m, msg, msg_size);
    if (check_tuning(&m, omega_o, omega_c, xi, b0, u_max) ||
        check_real(&m, "sample_period", h, "sample period [s]: must be finite and > 0", 1, 0) ||
        check_choice(&m, "observer", observer, OBSERVER_NAMES, 3) ||
        check_choice(&m, "gains", gains, GAINS_NAMES, 2))
        return LADRC_BAD_PARAMETER;
    return LADRC_OK;
}

/* Largest and smallest singular value of the 6x6 row-major A (one-sided Jacobi, on A
 * scaled by a power of two so that no sum of squares overflows or underflows). Only
 * their ratio is used. */
static void singular_value_range(const double A[36], double *smax, double *smin)
{
    double col[N][N], amax = 0.0, scale, s;
    int i, j, p, q, sweep, e, rotated;
    for (i = 0; i < 36; ++i)
        if (fabs(A[i]) > amax)
            amax = fabs(A[i]);
    if (amax == 0.0) {
        *smax = *smin = 0.0;
        return;
    }
    frexp(amax, &e);
    scale = ldexp(1.0, -e);
    for (i = 0; i < N; ++i)
        for (j = 0; j < N; ++j)
            col[j][i] = A[N * i + j] * scale;
    for (sweep = 0; sweep < 100; ++sweep) {
        rotated = 0;
        for (p = 0; p < N - 1; ++p) {
            for (q = p + 1; q < N; ++q) {
                double alpha = 0.0, beta = 0.0, gamma = 0.0, zeta, t, c, sn;
                for (i = 0; i < N; ++i) {
                    alpha += col[p][i] * col[p][i];
                    beta += col[q][i] * col[q][i];
                    gamma += col[p][i] * col[q][i];
                }
                if (gamma == 0.0 || fabs(gamma) <= DBL_EPSILON * sqrt(alpha) * sqrt(beta))
                    continue;
                rotated = 1;
                zeta = (beta - alpha) / (2.0 * gamma);
                t = (zeta >= 0.0 ? 1.0 : -1.0) / (fabs(zeta) + hypot(1.0, zeta));
                c = 1.0 / sqrt(1.0 + t * t);
                sn = c * t;
                for (i = 0; i < N; ++i) {
                    double x = col[p][i], y = col[q][i];
                    col[p][i] = c * x - sn * y;
                    col[q][i] = sn * x + c * y;
                }
            }
        }
        if (!rotated)
            break;
    }
    *smax = 0.0;
    *smin = INFINITY;
    for (j = 0; j < N; ++j) {
        s = 0.0;
        for (i = 0; i < N; ++i)
            s += col[j][i] * col[j][i];
        s = sqrt(s);
        if (s > *smax)
            *smax = s;
        if (s < *smin)
            *smin = s;
    }
}

int ladrc_validate_B(const double B[36], char *msg, size_t msg_size)
{
    msgbuf m;
    double smax, smin;
    int i;
    mb_init(&m, msg, msg_size);
    for (i = 0; i < 36; ++i) {
        if (!isfinite(B[i])) {
            put_B_error(&m, B);
            mb_put(&m, "every entry must be finite");
            return LADRC_BAD_B;
        }
    }
    singular_value_range(B, &smax, &smin);
    if (!(smin > smax / 1e12)) {
        put_B_error(&m, B);
        mb_put(&m, "must be invertible (condition number < 1e+12); here it is ");
        put_g(&m, smin > 0.0 ? smax / smin : INFINITY, 3);
        return LADRC_BAD_B;
    }
    return LADRC_OK;
}

/* ======================================================================== design */

/* Inverse of the 6x6 row-major A by LU with partial pivoting and a solve with the
 * identity (what numpy.linalg.inv asks LAPACK's dgesv for). Returns -1 on a zero pivot. */
static int invert6(const double A[36], double X[6][6])
{
    double lu[N][N], b[N];
    int piv[N], i, j, k, p;
    for (i = 0; i < N; ++i)
        for (j = 0; j < N; ++j)
            lu[i][j] = A[N * i + j];
    for (k = 0; k < N; ++k) {
        double amax = fabs(lu[k][k]), r;
        p = k;
        for (i = k + 1; i < N; ++i)
            if (fabs(lu[i][k]) > amax) {
                amax = fabs(lu[i][k]);
                p = i;
            }
        piv[k] = p;
        if (lu[p][k] == 0.0)
            return -1;
        if (p != k)
            for (j = 0; j < N; ++j) {
                double tmp = lu[k][j];
                lu[k][j] = lu[p][j];
                lu[p][j] = tmp;
            }
        r = 1.0 / lu[k][k];
        for (i = k + 1; i < N; ++i) {
            lu[i][k] *= r;
            for (j = k + 1; j < N; ++j)
                lu[i][j] -= lu[i][k] * lu[k][j];
        }
    }
    for (j = 0; j < N; ++j) {
        for (i = 0; i < N; ++i)
            b[i] = (i == j) ? 1.0 : 0.0;
        for (k = 0; k < N; ++k)
            if (piv[k] != k) {
                double tmp = b[k];
                b[k] = b[piv[k]];
                b[piv[k]] = tmp;
            }
        for (i = 1; i < N; ++i)
            for (k = 0; k < i; ++k)
                b[i] -= lu[i][k] * b[k];
        for (i = N - 1; i >= 0; --i) {
            for (k = i + 1; k < N; ++k)
                b[i] -= lu[i][k] * b[k];
            b[i] /= lu[i][i];
        }
        for (i = 0; i < N; ++i)
            X[i][j] = b[i];
    }
    return 0;
}

/* law.design and MimoLADRC.set_params, expression by expression. */
static void make_design(ladrc_design *d, double omega_o, double omega_c, double xi, double b0, double u_max,
                        double h, int observer, int gains)
{
    static const double H[3] = {1.0, 0.0, 0.0};
    double Mz[3][5], Kz[3], a, beta, w;
    int i, j, k;
    memset(d, 0, sizeof *d);
    d->omega_o = omega_o;
    d->omega_c = omega_c;
    d->xi = xi;
    d->b0 = b0;
    d->u_max = u_max;
    d->Phi[0][0] = d->Phi[1][1] = d->Phi[2][2] = 1.0;
    d->Phi[0][1] = d->Phi[1][2] = h;
    if (observer == LADRC_OBSERVER_EULER) {
        d->Phi[0][2] = 0.0;
        d->Gamma[0] = 0.0;
        d->Gamma[1] = b0 * h;
        d->Gamma[2] = 0.0;
        w = omega_o; /* h * eso_gains_continuous(w) */
        d->L[0] = h * (3.0 * w);
        d->L[1] = h * (3.0 * w * w);
        d->L[2] = h * (w * w * w);
    } else {
        d->Phi[0][2] = 0.5 * h * h; /* extended_plant_zoh */
        d->Gamma[0] = b0 * (0.5 * h * h);
        d->Gamma[1] = b0 * h;
        d->Gamma[2] = b0 * 0.0;
        a = -expm1(-omega_o * h);
        beta = 1.0 - a;
        if (observer == LADRC_OBSERVER_CURRENT) { /* eso_gains_current */
            d->L[0] = a * (3.0 - 3.0 * a + a * a);
            d->L[1] = 1.5 * a * a * (1.0 + beta) / h;
            d->L[2] = pow(a, 3.0) / (h * h);
        } else { /* eso_gains_predictive */
            d->L[0] = 3.0 * a;
            d->L[1] = a * a * (5.0 + beta) / (2.0 * h);
            d->L[2] = pow(a, 3.0) / (h * h);
        }
    }
    w = omega_c;
    if (gains == LADRC_GAINS_POLE_MAPPED) { /* pd_gains_pole_mapped */
        double sigma = xi * w * h, prod, total;
        if (xi < 1.0) {
            double theta = w * h * sqrt(1.0 - xi * xi);
            double re_e = expm1(-sigma) * cos(theta) - 2.0 * pow(fabs(sin(0.5 * theta)), 2.0);
            double im_e = exp(-sigma) * sin(theta);
            prod = re_e * re_e + im_e * im_e;
            total = 2.0 * re_e;
        } else {
            double dd = w * h * sqrt(xi * xi - 1.0);
            double e1 = expm1(-sigma + dd), e2 = expm1(-sigma - dd);
            prod = e1 * e2;
            total = e1 + e2;
        }
        d->kp = prod / (h * h);
        d->kd = -total / h - 0.5 * d->kp * h;
    } else { /* pd_gains_continuous */
        d->kp = w * w;
        d->kd = 2.0 * xi * w;
    }
    /* Mz = [(I - L H) Phi, (I - L H) Gamma, L] (current) or [Phi - L H, Gamma, L] */
    if (observer == LADRC_OBSERVER_CURRENT) {
        double IL[3][3];
        for (i = 0; i < 3; ++i)
            for (j = 0; j < 3; ++j)
                IL[i][j] = (i == j ? 1.0 : 0.0) - d->L[i] * H[j];
        for (i = 0; i < 3; ++i) {
            for (j = 0; j < 3; ++j) {
                double acc = IL[i][0] * d->Phi[0][j];
                for (k = 1; k < 3; ++k)
                    acc += IL[i][k] * d->Phi[k][j];
                Mz[i][j] = acc;
            }
            Mz[i][3] = IL[i][0] * d->Gamma[0] + IL[i][1] * d->Gamma[1] + IL[i][2] * d->Gamma[2];
            Mz[i][4] = d->L[i];
        }
    } else {
        for (i = 0; i < 3; ++i) {
            for (j = 0; j < 3; ++j)
                Mz[i][j] = d->Phi[i][j] - d->L[i] * H[j];
            Mz[i][3] = d->Gamma[i];
            Mz[i][4] = d->L[i];
        }
    }
    Kz[0] = -d->kp / b0; /* -K / b0, K = [kp, kd, 1] */
    Kz[1] = -d->kd / b0;
    Kz[2] = -1.0 / b0;
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 5; ++j)
            d->M[i][j] = Mz[i][j];
        d->M[i][5] = 0.0;
    }
    for (j = 0; j < 5; ++j)
        d->M[3][j] = Kz[0] * Mz[0][j] + Kz[1] * Mz[1][j] + Kz[2] * Mz[2][j];
    d->M[3][5] = d->kp / b0;
}

/* ======================================================================== the law */

/* MimoLADRC._apply: u_cmd = B^-1 U_cmd, u = clip(u_cmd, -u_max, u_max) (NaN stays NaN,
 * as with np.minimum/np.maximum), U = B u. */
static void apply(const ladrc_core *c, double u_max, const double Ucmd[6], double u_cmd[6], double u[6],
                  double U[6])
{
    int i, j;
    for (i = 0; i < N; ++i) {
        double acc = c->B_inv[i][0] * Ucmd[0];
        for (j = 1; j < N; ++j)
            acc += c->B_inv[i][j] * Ucmd[j];
        u_cmd[i] = acc;
    }
    for (i = 0; i < N; ++i) {
        double v = u_cmd[i];
        if (v > u_max)
            v = u_max;
        if (v < -u_max)
            v = -u_max;
        u[i] = v;
    }
    for (i = 0; i < N; ++i) {
        double acc = c->B[i][0] * u[0];
        for (j = 1; j < N; ++j)
            acc += c->B[i][j] * u[j];
        U[i] = acc;
    }
}

static void copy6(double *dst, const double *src)
{
    if (dst)
        memcpy(dst, src, N * sizeof(double));
}

void ladrc_outputs(const ladrc_core *c, double u[6], double u_cmd[6], double z1[6], double z2[6], double z3[6])
{
    static const double zero[N] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    copy6(u, c->active ? c->u : zero);
    copy6(u_cmd, c->active ? c->u_cmd : zero);
    copy6(z1, c->z[0]);
    copy6(z2, c->z[1]);
    copy6(z3, c->z[2]);
}

size_t ladrc_size(void) { return sizeof(ladrc_core); }

static int not_ready(const ladrc_core *c, msgbuf *m, const char *what)
{
    if (!c || !c->configured || c->layout != LADRC_LAYOUT) {
        mb_put(m, what);
        mb_put(m, " called before ladrc_configure");
        return 1;
    }
    return 0;
}

int ladrc_configure(ladrc_core *c, double omega_o, double omega_c, double xi, double b0, double u_max, double h,
                    const char *observer, const char *gains, int active, const double B[36], char *msg,
                    size_t msg_size)
{
    ladrc_core tmp;
    int rc, i, j;
    rc = ladrc_validate_params(omega_o, omega_c, xi, b0, u_max, h, observer, gains, msg, msg_size);
    if (rc)
        return rc;
    rc = ladrc_validate_B(B, msg, msg_size);
    if (rc)
        return rc;
    memset(&tmp, 0, sizeof tmp);
    tmp.h = h;
    for (i = 0; i < N; ++i)
        for (j = 0; j < N; ++j)
            tmp.B[i][j] = B[N * i + j];
    if (invert6(B, tmp.B_inv) != 0) { /* cannot happen after the condition check */
        msgbuf m;
        mb_init(&m, msg, msg_size);
        put_B_error(&m, B);
        mb_put(&m, "must be invertible (condition number < 1e+12); here it is inf");
        return LADRC_BAD_B;
    }
    tmp.observer = lookup(observer, OBSERVER_NAMES, 3);
    tmp.gains = lookup(gains, GAINS_NAMES, 2);
    tmp.active = active ? 1 : 0;
    make_design(&tmp.d, omega_o, omega_c, xi, b0, u_max, h, tmp.observer, tmp.gains);
    tmp.configured = 1;
    tmp.layout = LADRC_LAYOUT;
    memcpy(c, &tmp, sizeof tmp);
    if (msg && msg_size)
        msg[0] = '\0';
    return LADRC_OK;
}

static int first_nonfinite(const double *v)
{
    int i;
    for (i = 0; i < N; ++i)
        if (!isfinite(v[i]))
            return i;
    return -1;
}

static void put_input_name(msgbuf *m, const char *base, int i)
{
    char buf[8];
    snprintf(buf, sizeof buf, "[%d]", i + 1);
    mb_put(m, base);
    mb_put(m, buf);
}

int ladrc_initialize(ladrc_core *c, const double y0[6], const double r[6], double u[6], double u_cmd[6],
                     double z1[6], double z2[6], double z3[6], char *msg, size_t msg_size)
{
    msgbuf m;
    double Ucmd[N];
    int i, bad;
    mb_init(&m, msg, msg_size);
    if (not_ready(c, &m, "ladrc_initialize"))
        return LADRC_NOT_READY;
    for (i = 0; i < 2; ++i) { /* the adapter's check: payload.pose first, then reference */
        const double *v = i ? r : y0;
        bad = first_nonfinite(v);
        if (bad >= 0) {
            mb_put(&m, "parameter ");
            put_input_name(&m, i ? "reference" : "payload.pose", bad);
            mb_put(&m, " = ");
            put_repr(&m, v[bad]);
            mb_put(&m, " is invalid: the initial input must be finite");
            return LADRC_BAD_INITIAL_INPUT;
        }
    }
    memset(c->z, 0, sizeof c->z);
    for (i = 0; i < N; ++i) {
        c->z[0][i] = y0[i];
        c->y[i] = y0[i];
        Ucmd[i] = (c->d.kp * (r[i] - y0[i])) / c->d.b0; /* z2 = z3 = 0 */
    }
    apply(c, c->d.u_max, Ucmd, c->u_cmd, c->u, c->U);
    c->initialized = 1;
    ladrc_outputs(c, u, u_cmd, z1, z2, z3);
    return LADRC_OK;
}

void ladrc_set_tuning(ladrc_core *c, double omega_o, double omega_c, double xi, double b0, double u_max)
{
    c->pending[0] = omega_o;
    c->pending[1] = omega_c;
    c->pending[2] = xi;
    c->pending[3] = b0;
    c->pending[4] = u_max;
    c->has_pending = 1;
}

int ladrc_retune(ladrc_core *c, double omega_o, double omega_c, double xi, double b0, double u_max, char *msg,
                 size_t msg_size)
{
    msgbuf m;
    mb_init(&m, msg, msg_size);
    if (not_ready(c, &m, "ladrc_retune"))
        return LADRC_NOT_READY;
    if (check_tuning(&m, omega_o, omega_c, xi, b0, u_max))
        return LADRC_BAD_PARAMETER;
    make_design(&c->d, omega_o, omega_c, xi, b0, u_max, c->h, c->observer, c->gains);
    return LADRC_OK;
}

/* One sample of the law at t (the step-size check done): inputs, pending retune, the law,
 * divergence, commit. Nothing changes on a refusal. */
static int step_once(ladrc_core *c, double t, const double y[6], const double r[6], msgbuf *mp)
{
    msgbuf m = *mp;
    ladrc_design nd;
    const ladrc_design *d;
    const double *yy;
    double top[4][N], Ucmd[N], u_new[N], ucmd_new[N], U_new[N];
    int i, j, bad;
    /* 2. the inputs, before anything changes */
    for (i = 0; i < 2; ++i) {
        const double *v = i ? r : y;
        bad = first_nonfinite(v);
        if (bad >= 0) {
            mb_put(&m, "input ");
            put_input_name(&m, i ? "reference" : "payload.pose", bad);
            mb_put(&m, " = ");
            put_repr(&m, v[bad]);
            mb_put(&m, " is not finite in the step from t = ");
            put_g(&m, t, 6);
            mb_put(&m, " s; every input must be a finite number");
            return LADRC_DISCARD_INPUT;
        }
    }
    /* 3. a pending retune (committed with the step) */
    d = &c->d;
    if (c->has_pending) {
        const double *p = c->pending;
        if (check_tuning(&m, p[0], p[1], p[2], p[3], p[4])) {
            mb_put(&m, " (tuned at t = ");
            put_g(&m, t, 6);
            mb_put(&m, " s)");
            return LADRC_DISCARD_RETUNE;
        }
        make_design(&nd, p[0], p[1], p[2], p[3], p[4], c->h, c->observer, c->gains);
        d = &nd;
    }
    if (!c->active) {
        if (c->has_pending) {
            c->d = nd;
            c->has_pending = 0;
        }
        *mp = m;
        return LADRC_OK;
    }
    /* 4. the law (MimoLADRC.step): [z_new; U_cmd] = M [z; U; y; r] per channel; current
     * corrects with this y, the predictor forms update with the stored one */
    yy = (c->observer == LADRC_OBSERVER_CURRENT) ? y : c->y;
    for (i = 0; i < 4; ++i) {
        const double *Mi = d->M[i];
        for (j = 0; j < N; ++j) {
            double acc = Mi[0] * c->z[0][j];
            acc += Mi[1] * c->z[1][j];
            acc += Mi[2] * c->z[2][j];
            acc += Mi[3] * c->U[j];
            acc += Mi[4] * yy[j];
            acc += Mi[5] * r[j];
            top[i][j] = acc;
        }
    }
    for (j = 0; j < N; ++j)
        Ucmd[j] = top[3][j];
    apply(c, d->u_max, Ucmd, ucmd_new, u_new, U_new);
    for (j = 0; j < N; ++j) {
        if (!isfinite(top[0][j]) || !isfinite(top[1][j]) || !isfinite(top[2][j]) || !isfinite(u_new[j])
            || !isfinite(ucmd_new[j])) {
            mb_put(&m, "the controller state is not finite after the step from t = ");
            put_g(&m, t, 6);
            mb_put(&m, " s (the loop is unstable: check omega_o, omega_c, the observer form and the model B)");
            return LADRC_DISCARD_DIVERGED;
        }
    }
    /* 5. commit */
    if (c->has_pending) {
        c->d = nd;
        c->has_pending = 0;
    }
    for (i = 0; i < 3; ++i)
        memcpy(c->z[i], top[i], sizeof top[i]);
    memcpy(c->U, U_new, sizeof U_new);
    memcpy(c->y, y, sizeof c->y);
    memcpy(c->u_cmd, ucmd_new, sizeof ucmd_new);
    memcpy(c->u, u_new, sizeof u_new);
    *mp = m;
    return LADRC_OK;
}

int ladrc_step(ladrc_core *c, double t, double step_size, const double y[6], const double r[6], double u[6],
               double u_cmd[6], double z1[6], double z2[6], double z3[6], char *msg, size_t msg_size)
{
    msgbuf m;
    double samples;
    long n, k;
    int status;
    mb_init(&m, msg, msg_size);
    if (not_ready(c, &m, "ladrc_step"))
        return LADRC_NOT_READY;
    if (!c->initialized) {
        mb_put(&m, "ladrc_step called before ladrc_initialize (or ladrc_set_state)");
        return LADRC_NOT_READY;
    }
    /* 1. the step size: a whole number n >= 1 of sample periods, within 1e-9 of the step
     * (a NaN step is refused too); n samples with the inputs held (as fixed-step exports do) */
    samples = step_size / c->h;
    n = (samples >= 0.5 && samples < 1e9) ? lround(samples) : 0;
    if (!(n >= 1 && fabs(step_size - (double)n * c->h) <= 1e-9 * step_size)) {
        mb_put(&m, "communication step ");
        put_repr(&m, step_size);
        mb_put(&m, " s at t = ");
        put_g(&m, t, 6);
        mb_put(&m, " s is not a whole multiple of the controller's sample period sample_period = ");
        put_repr(&m, c->h);
        mb_put(&m, " s; run the master at a multiple of ");
        put_repr(&m, c->h);
        mb_put(&m, " s or set sample_period (the controller is a sampled-data law designed for one period)");
        return LADRC_ERROR_STEP_SIZE;
    }
    if (n == 1) {
        status = step_once(c, t, y, r, &m);
    } else { /* all samples or none: a refusal in sample k leaves the controller as before the step */
        ladrc_core saved;
        memcpy(&saved, c, sizeof saved);
        status = LADRC_OK;
        for (k = 0; k < n && status == LADRC_OK; ++k)
            status = step_once(c, t + (double)k * c->h, y, r, &m);
        if (status != LADRC_OK)
            memcpy(c, &saved, sizeof saved);
    }
    if (status == LADRC_OK)
        ladrc_outputs(c, u, u_cmd, z1, z2, z3);
    return status;
}

void ladrc_get_state(const ladrc_core *c, double state[LADRC_STATE_SIZE])
{
    memcpy(state, c->z, sizeof c->z);
    memcpy(state + 18, c->U, sizeof c->U);
    memcpy(state + 24, c->y, sizeof c->y);
    memcpy(state + 30, c->u_cmd, sizeof c->u_cmd);
    memcpy(state + 36, c->u, sizeof c->u);
}

int ladrc_set_state(ladrc_core *c, const double state[LADRC_STATE_SIZE])
{
    msgbuf m;
    mb_init(&m, NULL, 0);
    if (not_ready(c, &m, "ladrc_set_state"))
        return LADRC_NOT_READY;
    memcpy(c->z, state, sizeof c->z);
    memcpy(c->U, state + 18, sizeof c->U);
    memcpy(c->y, state + 24, sizeof c->y);
    memcpy(c->u_cmd, state + 30, sizeof c->u_cmd);
    memcpy(c->u, state + 36, sizeof c->u);
    c->initialized = 1;
    return LADRC_OK;
}
