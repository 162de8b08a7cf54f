/* CSV text of a block of doubles: every value with a short decimal text that reads back
 * to the identical double, in the layout of Python's repr (cosim/master/recording.py,
 * CSVRecorder).
 *
 * Method. For a finite nonzero x with 10^E <= |x| < 10^(E+1), y = |x| 10^(16-E) lies in
 * [1e16, 1e17) and is computed as x's significand times the 64-bit significand of the
 * long double 10^(16-E), exact in 128-bit integers (long double arithmetic where the
 * compiler has no 128-bit integers); its relative error, that of the long double power,
 * is below 2e-19, about 0.02 of the double's ulp u = ulp(x) 10^(16-E) >= 1.11 in these
 * units.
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

#if defined(__SIZEOF_INT128__) && LDBL_MANT_DIG == 64
#define CT_INT128 1
static uint64_t p10m[P10_MAX - P10_MIN + 1]; /* 10^n = p10m 2^p10e, p10m with its top bit set */
static int p10e[P10_MAX - P10_MIN + 1];
#else
#define CT_INT128 0
#endif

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
#if CT_INT128
        int ex;
        long double fr = frexpl(v, &ex); /* v = fr 2^ex, 1/2 <= fr < 1: 64 significant bits */
        p10m[n - P10_MIN] = (uint64_t)ldexpl(fr, 64);
        p10e[n - P10_MIN] = ex - 64;
#endif
    }
}

/* v 2^k for a normal result (k within the double's exponent range) */
static double pow2(double v, int k)
{
    uint64_t b = (uint64_t)(k + 1023) << 52;
    double p;
    memcpy(&p, &b, sizeof p);
    return v * p;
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
    /* E = floor(log10 x), estimated from the binary exponent (never above it) and corrected */
    int E = floor_log10_pow2(e2 - 1);
    uint64_t N;
    double f; /* y = N + f, 0 <= f <= 1 */
    double u_above;
#if CT_INT128
    /* y in integers: the significand normalised to 64 bits times the 64-bit significand of
     * 10^(16-E) (p10m, p10e: those of the long double table), exact in 128 bits */
    {
        uint64_t m = be ? (frac | (1ULL << 52)) : frac;
        int q = be ? be - 1075 : -1074; /* x = m 2^q */
        int lz = __builtin_clzll(m);
        m <<= lz;
        q -= lz;
        for (int pass = 0;; pass++) {
            int i = 16 - E - P10_MIN;
            unsigned __int128 prod = (unsigned __int128)m * p10m[i];
            int sh = -(q + p10e[i]); /* y = prod 2^-sh, 66 <= sh <= 75 */
            N = (uint64_t)(prod >> sh);
            if (N >= 100000000000000000ULL && pass == 0) { /* E was one low */
                E++;
                continue;
            }
            f = (double)(uint64_t)(prod >> (sh - 64)) * 0x1p-64;
            u_above = pow2((double)p10m[i], ue + p10e[i]);
            break;
        }
    }
#else
    {
        long double lx = (long double)x;
        while (E + 1 <= P10_MAX && lx >= p10[E + 1 - P10_MIN]) E++;
        long double scale = p10[16 - E - P10_MIN];
        long double y = lx * scale; /* in [1e16, 1e17) */
        N = (uint64_t)(int64_t)y;
        f = (double)(y - (long double)(int64_t)N);
        u_above = (double)((long double)ulp * scale);
    }
#endif
    if (N >= 100000000000000000ULL) { /* y rounded up to 1e17 */
        f = ((double)(N % 10) + f) / 10;
        N /= 10;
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
