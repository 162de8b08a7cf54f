/*
 * The stepping loop of cosim's master, in C: N fixed communication steps over the FMUs'
 * own FMI 2.0 functions, without returning to Python between them.
 *
 * Python (cosim/master.py) stays the orchestrator: it reads the SSP, instantiates and
 * initializes the FMUs, resolves value references and the connection map, records and
 * reports errors. It hands this file one plan (sk_plan: the bus, one sk_port per FMU in
 * stepping order, the time grid) and calls sk_run(plan, k0, k1) for a run of steps.
 *
 * The arithmetic is the Python loop's, operation for operation, so the results are the
 * same bits:
 *   - the time of step k is (a + k b) / den, the exact rational t0 + k h rounded once
 *     (the plan is used only when a + k b and den are exact in a double, checked in
 *     Python; otherwise Python passes the times);
 *   - an input with a linear transformation is (source * factor) + offset, two roundings,
 *     never fused (this file is compiled as ISO C, where GCC and Clang contract nothing);
 *   - Integer and Boolean values live on the bus as doubles, as in Python: inputs are
 *     converted with a C cast (Booleans first to 0/1), outputs back to double.
 *
 * Control returns to Python after the last step, after `stride` steps when the plan
 * records the bus for the observers (rows of the bus after every `stride`-th step go to
 * `record`), and at once when an FMI call returns more than fmi2Warning: the plan then
 * names the FMU, the function, its status and the step. Warnings go on, as in the Python
 * loop (the FMU has already logged them through its callback).
 *
 * Written for stewart-cosim; depends on nothing but the C library.
 */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#if defined(_WIN32)
#define SK_EXPORT __declspec(dllexport)
#else
#define SK_EXPORT __attribute__((visibility("default")))
#endif

#define SK_VERSION 1

typedef int (*sk_set_real)(void *, const unsigned int *, size_t, const double *);
typedef int (*sk_get_real)(void *, const unsigned int *, size_t, double *);
typedef int (*sk_set_int)(void *, const unsigned int *, size_t, const int *);
typedef int (*sk_get_int)(void *, const unsigned int *, size_t, int *);
typedef int (*sk_do_step)(void *, double, double, int);

/* a run of Integer or Boolean connections of one FMU (inputs) or its discrete outputs */
typedef struct {
    sk_set_int set;           /* fmi2SetInteger / fmi2SetBoolean (inputs) */
    sk_get_int get;           /* fmi2GetInteger / fmi2GetBoolean (outputs) */
    int boolean;              /* inputs: values are first mapped to 0/1 */
    size_t n;
    const unsigned int *vr;
    const intptr_t *src;      /* inputs: bus slot of each value */
    intptr_t offset;          /* outputs: first bus slot (consecutive) */
    int *buf;
} sk_discrete;

typedef struct {
    int index;                /* the FMU's index in the master's list (for messages) */
    void *component;
    sk_set_real set_real;
    sk_get_real get_real;
    sk_do_step do_step;
    /* Real inputs: n_in values, from bus slots in_src into in_buf, or (in_src == NULL)
       straight from the bus at in_offset */
    size_t n_in;
    const unsigned int *in_vr;
    const intptr_t *in_src;
    intptr_t in_offset;
    double *in_buf;
    const double *factor;     /* NULL: no linear transformation */
    const double *offset;
    /* Real outputs: n_out values into the bus at out_offset */
    size_t n_out;
    const unsigned int *out_vr;
    intptr_t out_offset;
    /* Integer and Boolean inputs (at most one run each) and outputs */
    size_t n_disc_in, n_disc_out;
    sk_discrete *disc_in;
    sk_discrete *disc_out;
} sk_port;

enum { SK_SET_REAL = 1, SK_DO_STEP, SK_GET_REAL, SK_SET_INTEGER, SK_SET_BOOLEAN, SK_GET_INTEGER, SK_GET_BOOLEAN };

typedef struct {
    int version;
    int jacobi;               /* 0: Gauss-Seidel (ports in stepping order), 1: Jacobi */
    size_t n_ports;
    sk_port *ports;
    double *bus;
    size_t n_bus;
    double h;
    /* the time grid: t_k = (a + k b) / den when times == NULL, else times[k - k0] */
    int64_t a, b, den;
    const double *times;
    /* observers: the bus after every stride-th step (k % stride == 0) goes to the next
       row of record (n_bus doubles), with its step index and time; 0 rows: no record */
    int64_t stride;
    size_t record_rows;
    double *record;
    int64_t *record_k;
    double *record_t;
    size_t rows;              /* out: rows written by the last sk_run */
    /* out: the failed call */
    int fail_port, fail_function, fail_status;
    int64_t fail_k;
} sk_plan;

static double time_of(const sk_plan *p, int64_t k, int64_t k0)
{
    if (p->times) return p->times[k - k0];
    return (double)(p->a + k * p->b) / (double)p->den;
}

static int push(sk_plan *p, sk_port *q)
{
    double *bus = p->bus;
    if (q->n_in) {
        const double *values;
        if (q->in_src) {
            double *buf = q->in_buf;
            for (size_t i = 0; i < q->n_in; i++) buf[i] = bus[q->in_src[i]];
            if (q->factor) {
                for (size_t i = 0; i < q->n_in; i++) buf[i] = buf[i] * q->factor[i];
                for (size_t i = 0; i < q->n_in; i++) buf[i] = buf[i] + q->offset[i];
            }
            values = buf;
        } else {
            values = bus + q->in_offset;
        }
        int s = q->set_real(q->component, q->in_vr, q->n_in, values);
        if (s > 1) return (SK_SET_REAL << 8) | s;
    }
    for (size_t j = 0; j < q->n_disc_in; j++) {
        sk_discrete *d = &q->disc_in[j];
        for (size_t i = 0; i < d->n; i++) {
            double v = bus[d->src[i]];
            if (d->boolean) v = (v != 0.0) ? 1.0 : 0.0;
            d->buf[i] = (int)v;
        }
        int s = d->set(q->component, d->vr, d->n, d->buf);
        if (s > 1) return ((d->boolean ? SK_SET_BOOLEAN : SK_SET_INTEGER) << 8) | s;
    }
    return 0;
}

static int fetch(sk_plan *p, sk_port *q)
{
    if (q->n_out) {
        int s = q->get_real(q->component, q->out_vr, q->n_out, p->bus + q->out_offset);
        if (s > 1) return (SK_GET_REAL << 8) | s;
    }
    for (size_t j = 0; j < q->n_disc_out; j++) {
        sk_discrete *d = &q->disc_out[j];
        int s = d->get(q->component, d->vr, d->n, d->buf);
        if (s > 1) return ((d->boolean ? SK_GET_BOOLEAN : SK_GET_INTEGER) << 8) | s;
        for (size_t i = 0; i < d->n; i++) p->bus[d->offset + i] = (double)d->buf[i];
    }
    return 0;
}

static void fail(sk_plan *p, const sk_port *q, int code, int64_t k)
{
    p->fail_port = q->index;
    p->fail_function = code >> 8;
    p->fail_status = code & 0xff;
    p->fail_k = k;
}

/* Take steps k0 .. k1-1 (to t_k1), stopping early when the record is full or a call
   fails. Returns the step index reached (k1, or less); plan->rows rows recorded. */
SK_EXPORT int64_t sk_run(sk_plan *p, int64_t k0, int64_t k1)
{
    const double h = p->h;
    p->rows = 0;
    p->fail_port = -1;
    p->fail_function = p->fail_status = 0;
    p->fail_k = 0;
    for (int64_t k = k0; k < k1; k++) {
        const double t = time_of(p, k, k0);
        if (!p->jacobi) {
            for (size_t i = 0; i < p->n_ports; i++) {
                sk_port *q = &p->ports[i];
                int code = push(p, q);
                if (code) { fail(p, q, code, k); return k; }
                int s = q->do_step(q->component, t, h, 1);
                if (s > 1) { fail(p, q, (SK_DO_STEP << 8) | s, k); return k; }
                code = fetch(p, q);
                if (code) { fail(p, q, code, k + 1); return k; }
            }
        } else {
            for (size_t i = 0; i < p->n_ports; i++) {
                sk_port *q = &p->ports[i];
                int code = push(p, q);
                if (code) { fail(p, q, code, k); return k; }
            }
            for (size_t i = 0; i < p->n_ports; i++) {
                sk_port *q = &p->ports[i];
                int s = q->do_step(q->component, t, h, 1);
                if (s > 1) { fail(p, q, (SK_DO_STEP << 8) | s, k); return k; }
            }
            for (size_t i = 0; i < p->n_ports; i++) {
                sk_port *q = &p->ports[i];
                int code = fetch(p, q);
                if (code) { fail(p, q, code, k + 1); return k; }
            }
        }
        const int64_t done = k + 1;
        if (p->record_rows && done % p->stride == 0) {
            size_t r = p->rows++;
            memcpy(p->record + r * p->n_bus, p->bus, p->n_bus * sizeof(double));
            p->record_k[r] = done;
            p->record_t[r] = time_of(p, done, k0);
            if (p->rows == p->record_rows) return done;
        }
    }
    return k1;
}

SK_EXPORT int sk_version(void) { return SK_VERSION; }

SK_EXPORT size_t sk_sizeof_plan(void) { return sizeof(sk_plan); }
SK_EXPORT size_t sk_sizeof_port(void) { return sizeof(sk_port); }
SK_EXPORT size_t sk_sizeof_discrete(void) { return sizeof(sk_discrete); }
