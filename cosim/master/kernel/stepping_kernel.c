/*
 * The stepping loop of cosim's master, in C: N fixed communication steps over the FMUs'
 * own FMI 2.0 functions, without returning to Python between them.
 *
 * Python (cosim/master.py) stays the orchestrator: it reads the SSP, instantiates and
 * initializes the FMUs, resolves value references and the connection map, records and
 * reports errors. It hands this file one plan (sk_plan: the bus, one sk_port per FMU in
 * stepping order, the time grid; declared in stepping_kernel.h) and calls sk_run(plan, k0, k1)
 * for a run of steps. An exported FMU (fmu_container.c) builds the same plan in C and also
 * calls sk_push and sk_fetch, one port's exchange, for its initialization.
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
#include <string.h>

#include "stepping_kernel.h"

static double time_of(const sk_plan *p, int64_t k, int64_t k0)
{
    if (p->times) return p->times[k - k0];
    return (double)(p->a + k * p->b) / (double)p->den;
}

SK_EXPORT int sk_push(sk_plan *p, sk_port *q)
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

SK_EXPORT int sk_fetch(sk_plan *p, sk_port *q)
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
                int code = sk_push(p, q);
                if (code) { fail(p, q, code, k); return k; }
                int s = q->do_step(q->component, t, h, 1);
                if (s > 1) { fail(p, q, (SK_DO_STEP << 8) | s, k); return k; }
                code = sk_fetch(p, q);
                if (code) { fail(p, q, code, k + 1); return k; }
            }
        } else {
            for (size_t i = 0; i < p->n_ports; i++) {
                sk_port *q = &p->ports[i];
                int code = sk_push(p, q);
                if (code) { fail(p, q, code, k); return k; }
            }
            for (size_t i = 0; i < p->n_ports; i++) {
                sk_port *q = &p->ports[i];
                int s = q->do_step(q->component, t, h, 1);
                if (s > 1) { fail(p, q, (SK_DO_STEP << 8) | s, k); return k; }
            }
            for (size_t i = 0; i < p->n_ports; i++) {
                sk_port *q = &p->ports[i];
                int code = sk_fetch(p, q);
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
