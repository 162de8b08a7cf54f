/*
 * py_repr.h - numbers and lists of numbers written as Python's repr writes them.
 *
 * The native FMUs refuse a parameter with the message their Python twins give
 * ("parameter leg.stiffness[2] = 0.0 is invalid: must be finite and > 0"), and the
 * Python message writes its values with repr(): the shortest digits that read back as
 * the same double, in repr's layout (1000.0, 0.0001, 1e-05, 1.5e+16, inf, nan). A
 * header of static functions: each model that needs them includes it.
 */
#ifndef STEWART_PY_REPR_H
#define STEWART_PY_REPR_H

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* repr(float(x)) into out (n bytes; 32 are always enough) */
static void py_repr_double(double x, char *out, size_t n)
{
    if (isnan(x)) {
        snprintf(out, n, "nan");
        return;
    }
    if (isinf(x)) {
        snprintf(out, n, x > 0 ? "inf" : "-inf");
        return;
    }
    const char *sign = signbit(x) ? "-" : "";
    const double a = fabs(x);
    char e[40];
    int p;
    for (p = 1; p < 17; p++) { /* the fewest significant digits that read back as a */
        snprintf(e, sizeof e, "%.*e", p - 1, a);
        if (strtod(e, NULL) == a) break;
    }
    snprintf(e, sizeof e, "%.*e", p - 1, a);
    /* e is d[.ddd]e[+-]XX: the digits without the point, and the decimal exponent */
    char digits[24];
    int nd = 0;
    const char *s = e;
    for (; *s && *s != 'e'; s++)
        if (*s != '.') digits[nd++] = *s;
    digits[nd] = 0;
    const int exp10 = atoi(s + 1);
    if (exp10 < -4 || exp10 >= 16) { /* repr's scientific layout: 1e-05, 1.5e+16 */
        if (nd == 1) snprintf(out, n, "%s%ce%c%02d", sign, digits[0], exp10 < 0 ? '-' : '+', abs(exp10));
        else snprintf(out, n, "%s%c.%se%c%02d", sign, digits[0], digits + 1, exp10 < 0 ? '-' : '+', abs(exp10));
        return;
    }
    const int point = exp10 + 1; /* digits before the decimal point */
    if (point <= 0) { /* 0.000ddd */
        char zeros[8] = "";
        for (int i = 0; i < -point; i++) zeros[i] = '0';
        zeros[-point] = 0;
        snprintf(out, n, "%s0.%s%s", sign, zeros, digits);
    } else if (point >= nd) { /* ddd000.0 */
        char zeros[20] = "";
        for (int i = 0; i < point - nd; i++) zeros[i] = '0';
        zeros[point - nd] = 0;
        snprintf(out, n, "%s%s%s.0", sign, digits, zeros);
    } else { /* dd.ddd */
        snprintf(out, n, "%s%.*s.%s", sign, point, digits, digits + point);
    }
}

/* repr(list) of rows x cols doubles, row-major: [a, b] for cols == 0 (a flat list of rows
 * values), [[a, b, c], [d, e, f]] otherwise; out holds n bytes (cut short if too small) */
static void py_repr_list(const double *x, int rows, int cols, char *out, size_t n)
{
    size_t used = 0;
    char item[40];
#define PY_REPR_PUT(str)                                                      \
    do {                                                                      \
        int w_ = snprintf(out + used, used < n ? n - used : 0, "%s", (str)); \
        if (w_ > 0) used += (size_t)w_;                                       \
    } while (0)
    if (n == 0) return;
    out[0] = 0;
    const int inner = cols > 0 ? cols : rows, outer = cols > 0 ? rows : 1;
    if (cols > 0) PY_REPR_PUT("[");
    for (int i = 0; i < outer; i++) {
        PY_REPR_PUT(i ? ", [" : "[");
        for (int j = 0; j < inner; j++) {
            py_repr_double(x[i * inner + j], item, sizeof item);
            if (j) PY_REPR_PUT(", ");
            PY_REPR_PUT(item);
        }
        PY_REPR_PUT("]");
    }
    if (cols > 0) PY_REPR_PUT("]");
#undef PY_REPR_PUT
    if (used >= n) out[n - 1] = 0;
}

#endif
