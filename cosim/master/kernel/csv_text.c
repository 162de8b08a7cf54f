/* CSV text of a block of doubles: every value with a short decimal text that reads back
 * to the identical double, in the layout of Python's repr (cosim/master/recording.py,
 * CSVRecorder).
 *
 * Method. For a finite nonzero x with 10^E <= |x| < 10^(E+1), y = |x| 10^(16-E) lies in
 * [1e16, 1e17) and is computed in long double (64-bit significand: relative error below
 * 2e-19, about 0.02 of the double's ulp u = ulp(x) 10^(16-E) >= 1.11 in these units).
 * The text with k significant digits is q 10^(17-k) with q = round(y / 10^(17-k)); it
 * is accepted when |q 10^(17-k) - y| < 0.45 u (0.45 u/2 below a power of two, where
 * the gap below x is half the gap above), so its true distance from x is below 0.5 ulp
 * and correctly rounded decimal-to-double conversion (strtod, Python's float) returns
 * x. The smallest accepted k is searched by bisection (if k digits are accepted, so
 * are k + 1). This is repr's text except, rarely, one or more digits longer, never
 * inexact. If even 17 digits are not accepted within the margin (|x| of 17 significant
 * digits almost halfway, about one value in 10^3), C's "%.17g", correctly rounded by
 * the C library, is written instead.
 *
 * Without a long double of at least 64 significand bits (MSVC) ct_available() is 0 and
 * the recorder formats in Python.
 */
#include <float.h>
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if defined(_WIN32)
#define CT_EXPORT __declspec(dllexport)
#else
#define CT_EXPORT __attribute__((visibility("default")))
#endif

#define CT_VERSION 1
/* bytes a value can take: "-" + 17 digits + "." + "e-308", or "-0.000" + 17 digits */
#define CT_MAX_FIELD 32

#define P10_MIN (-360)
#define P10_MAX 360
static long double p10[P10_MAX - P10_MIN + 1]; /* 10^n, filled by ct_init() */

static void init_p10(void)
{
    for (int n = P10_MIN; n <= P10_MAX; n++) {
        long double v = 1.0L;
        if (n >= 0 && n <= 27) { /* exact: 5^27 < 2^64 */
            for (int i = 0; i < n; i++) v *= 10.0L;
        } else {
            v = powl(10.0L, (long double)n);
        }
        p10[n - P10_MIN] = v;
    }
}

static char *put_uint(char *s, uint64_t v)
{
    char tmp[24];
    int n = 0;
    do {
        tmp[n++] = (char)('0' + v % 10);
        v /= 10;
    } while (v);
    while (n) *s++ = tmp[--n];
    return s;
}

/* digits d[0..k-1] (no trailing zeros), value 0.d1..dk x 10^(E+1), as Python's repr lays it out */
static char *put_repr(char *s, const char *d, int k, int E)
{
    if (E >= -4 && E < 16) {
        if (E >= 0) {
            int point = E + 1;
            if (k <= point) {
                memcpy(s, d, (size_t)k);
                s += k;
                for (int i = k; i < point; i++) *s++ = '0';
                *s++ = '.';
                *s++ = '0';
            } else {
                memcpy(s, d, (size_t)point);
                s += point;
                *s++ = '.';
                memcpy(s, d + point, (size_t)(k - point));
                s += k - point;
            }
        } else {
            *s++ = '0';
            *s++ = '.';
            for (int i = 0; i < -E - 1; i++) *s++ = '0';
            memcpy(s, d, (size_t)k);
            s += k;
        }
        return s;
    }
    *s++ = d[0];
    if (k > 1) {
        *s++ = '.';
        memcpy(s, d + 1, (size_t)(k - 1));
        s += k - 1;
    }
    *s++ = 'e';
    *s++ = E < 0 ? '-' : '+';
    {
        int a = E < 0 ? -E : E;
        if (a < 10) *s++ = '0';
        s = put_uint(s, (uint64_t)a);
    }
    return s;
}

/* floor(n log10(2)) for |n| < 1650 */
static int floor_log10_pow2(int n)
{
    long v = (long)n * 78913L;
    return (int)(v >= 0 ? v >> 18 : -((-v + (1L << 18) - 1) >> 18));
}

/* does the decimal q 10^ex read back to x (correctly rounded strtod)? */
static int reads_back(uint64_t q, int ex, double x)
{
    char t[48];
    char *s = put_uint(t, q);
    *s++ = 'e';
    if (ex < 0) {
        *s++ = '-';
        ex = -ex;
    }
    s = put_uint(s, (uint64_t)ex);
    *s = 0;
    return strtod(t, NULL) == x;
}

static char *put_double(char *s, double x)
{
    if (x != x) {
        memcpy(s, "nan", 3);
        return s + 3;
    }
    if (signbit(x)) {
        *s++ = '-';
        x = -x;
    }
    if (x == 0.0) {
        memcpy(s, "0.0", 3);
        return s + 3;
    }
    if (x > DBL_MAX) {
        memcpy(s, "inf", 3);
        return s + 3;
    }
    uint64_t bits;
    memcpy(&bits, &x, sizeof bits);
    int be = (int)(bits >> 52);
    uint64_t frac = bits & ((1ULL << 52) - 1);
    int e2; /* 2^(e2-1) <= x < 2^e2 */
    if (be == 0) {
        e2 = -1074;
        for (uint64_t f = frac; f; f >>= 1) e2++;
    } else {
        e2 = be - 1022;
    }
    /* the gaps to the neighbours: ulp = 2^(be-1075), 2^-1074 for subnormal x; half below a power of two */
    int ue = be <= 1 ? -1074 : be - 1075;
    uint64_t ub = ue >= -1022 ? (uint64_t)(ue + 1023) << 52 : 1ULL << (ue + 1074); /* 2^ue */
    double ulp;
    memcpy(&ulp, &ub, sizeof ulp);
    /* E = floor(log10 x), estimated from the binary exponent and corrected */
    int E = floor_log10_pow2(e2 - 1);
    long double lx = (long double)x;
    while (E + 1 <= P10_MAX && lx >= p10[E + 1 - P10_MIN]) E++;
    while (E - 1 >= P10_MIN && lx < p10[E - P10_MIN]) E--;
    long double scale = p10[16 - E - P10_MIN];
    long double y = lx * scale; /* in [1e16, 1e17) */
    uint64_t N;
    double f; /* y = N + f, 0 <= f < 1 */
    {
        /* y + 2^63 lies in [2^63, 2^64), where the 64-bit significand is the integer itself:
         * rounded to the nearest whole number, read from the bits (no change of the x87
         * rounding mode, which a conversion to an integer type costs) */
        long double r = y + 0x1p63L;
        long double w = r - 0x1p63L;
#if LDBL_MANT_DIG == 64
        uint64_t sig;
        memcpy(&sig, &r, sizeof sig); /* x87 extended: the significand in the low 8 bytes */
        N = sig - (1ULL << 63);
#else
        N = (uint64_t)(int64_t)w;
#endif
        f = (double)(y - w);
        if (f < 0) {
            N -= 1;
            f += 1.0;
        }
    }
    double u_above = (double)((long double)ulp * scale);
    if (N >= 100000000000000000ULL) { /* y rounded up to 1e17 */
        N /= 10;
        f /= 10;
        u_above /= 10;
        E += 1;
    }
    double u_below = (frac == 0 && be > 1) ? 0.5 * u_above : u_above;

    char d[24]; /* the 17 digits of N, in two independent halves */
    {
        uint32_t hi = (uint32_t)(N / 100000000U), lo = (uint32_t)(N % 100000000U);
        for (int i = 7; i >= 0; i--) {
            d[9 + i] = (char)('0' + lo % 10);
            lo /= 10;
            d[i + 1] = (char)('0' + hi % 10);
            hi /= 10;
        }
        d[0] = (char)('0' + hi);
    }
    /* k digits: d[0..k-1], rounded up if the dropped part (tail + f) exceeds half of 10^(17-k).
     * Scan k = 17, 16, ... while the candidate reads back; keep the last that does. */
    uint64_t tail = 0, P = 1, head = N;
    int best = 0, best_up = 0;
    for (int k = 17; k >= 1; k--) {
        /* up if tail + f > P/2; the integer parts exact, so dist is exact where it matters (small) */
        int up = (double)(int64_t)(2 * tail - P) + 2.0 * f > 0.0;
        double dist = up ? (double)(P - tail) - f : (double)tail + f;
        double gap = up ? u_above : u_below;
        int ok;
        if (dist < 0.45 * gap) {
            ok = 1;
        } else if (dist > 0.55 * gap) {
            ok = 0;
        } else { /* within the estimate's error margin: ask the correctly rounded conversion */
            ok = reads_back(head + (uint64_t)up, E + 1 - k, x);
        }
        if (!ok && frac == 0 && be > 1) { /* a power of two: the other neighbour may read back */
            ok = reads_back(head + (uint64_t)!up, E + 1 - k, x);
            up = !up;
        }
        if (!ok) break;
        best = k;
        best_up = up;
        if (k > 1) {
            tail += (uint64_t)(d[k - 1] - '0') * P;
            P *= 10;
            head /= 10;
        }
    }
    if (!best) { /* not expected (see the top): C's correctly rounded 17 digits */
        char tmp[40];
        int n = snprintf(tmp, sizeof tmp, "%.17g", x);
        memcpy(s, tmp, (size_t)n);
        return s + n;
    }
    int nd = best;
    if (best_up) {
        int i = nd - 1;
        while (i >= 0 && d[i] == '9') d[i--] = '0';
        if (i >= 0) {
            d[i]++;
        } else { /* 99..9 + 1: 10^k */
            d[0] = '1';
            nd = 1;
            E += 1;
        }
    }
    while (nd > 1 && d[nd - 1] == '0') nd--;
    return put_repr(s, d, nd, E);
}

CT_EXPORT int ct_version(void) { return CT_VERSION; }

/* Fill the table of powers of ten; call once, before any ct_format_block (the loader does). */
CT_EXPORT void ct_init(void) { init_p10(); }

CT_EXPORT int ct_available(void) { return LDBL_MANT_DIG >= 64; }

CT_EXPORT size_t ct_max_field(void) { return CT_MAX_FIELD; }

/* Write rows x cols values (row-major) as CSV lines into out, which holds at least
 * rows * (cols * CT_MAX_FIELD + 1) bytes; columns with is_int[j] != 0 are written as
 * integers (their values are whole numbers). Returns the number of bytes written. */
CT_EXPORT size_t ct_format_block(const double *data, size_t rows, size_t cols, const unsigned char *is_int,
                                 char delimiter, char *out)
{
    char *s = out;
    for (size_t i = 0; i < rows; i++) {
        const double *row = data + i * cols;
        for (size_t j = 0; j < cols; j++) {
            if (j) *s++ = delimiter;
            double v = row[j];
            if (is_int[j] && v == v && fabs(v) < 9.2e18) {
                int64_t n = (int64_t)v;
                if (n < 0) {
                    *s++ = '-';
                    s = put_uint(s, (uint64_t)(-n));
                } else {
                    s = put_uint(s, (uint64_t)n);
                }
            } else {
                s = put_double(s, v);
            }
        }
        *s++ = '\n';
    }
    return (size_t)(s - out);
}
