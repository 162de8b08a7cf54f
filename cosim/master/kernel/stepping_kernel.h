/*
 * The stepping kernel's plan (stepping_kernel.c): the bus, one sk_port per FMU in stepping
 * order, the time grid, and the entry points. cosim/master/kernel/__init__.py mirrors these
 * structures in ctypes; the FMU container (fmu_container.c) fills them in C.
 *
 * SK_EXPORT is the visibility of the entry points: exported from the kernel's own library,
 * and defined empty (-DSK_EXPORT=) where the kernel is compiled into another library.
 *
 * Written for stewart-cosim; depends on nothing but the C library.
 */
#ifndef STEPPING_KERNEL_H
#define STEPPING_KERNEL_H

#include <stddef.h>
#include <stdint.h>

#ifndef SK_EXPORT
#if defined(_WIN32)
#define SK_EXPORT __declspec(dllexport)
#else
#define SK_EXPORT __attribute__((visibility("default")))
#endif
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

/* Take steps k0 .. k1-1 (to t_k1); see stepping_kernel.c. */
SK_EXPORT int64_t sk_run(sk_plan *p, int64_t k0, int64_t k1);
/* One port's exchange outside the loop (initialization): set its inputs from the bus, or read
   its outputs into it, with the loop's arithmetic. 0, or (function code << 8) | status. */
SK_EXPORT int sk_push(sk_plan *p, sk_port *q);
SK_EXPORT int sk_fetch(sk_plan *p, sk_port *q);
SK_EXPORT int sk_version(void);

#endif
