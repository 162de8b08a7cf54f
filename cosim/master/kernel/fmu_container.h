/*
 * The table of an exported system (container_plan.c, written by cosim/master/container.py):
 * what fmu_container.c needs to run the system as one FMI 2.0 co-simulation FMU.
 *
 * Everything in it is constant data: the components (where their FMU lies under the
 * container's resources/, model identifier, GUID, the values the master sets on them before
 * initialization, their connections as bus slots and linear transformations), the stepping
 * order and scheme, the initial exchange's order, the time grid t_k = (a + k b) / den, and the
 * container's own variables (each one variable of one component).
 *
 * Written for stewart-cosim; depends on nothing but the C library.
 */
#ifndef FMU_CONTAINER_H
#define FMU_CONTAINER_H

#include <stddef.h>
#include <stdint.h>

enum { CT_REAL = 0, CT_INTEGER = 1, CT_BOOLEAN = 2, CT_STRING = 3 };

/* values of one FMI type set with one call, as the master sets them */
typedef struct {
    int type;                       /* CT_* */
    size_t n;
    const unsigned int *vr;
    const double *reals;            /* CT_REAL */
    const int *ints;                /* CT_INTEGER, CT_BOOLEAN */
    const char *const *strings;     /* CT_STRING */
} ct_values;

/* a run of Integer or Boolean connections (inputs) or discrete outputs of one component */
typedef struct {
    int boolean;
    size_t n;
    const unsigned int *vr;
    const intptr_t *src;            /* inputs: the bus slot of each value */
    intptr_t offset;                /* outputs: the first bus slot (consecutive) */
} ct_discrete;

typedef struct {
    const char *name;               /* the component's name in the system */
    const char *folder;             /* its FMU, extracted under resources/ */
    const char *model_identifier;
    const char *guid;
    int tolerance_defined;          /* the master's fmi2SetupExperiment tolerance (the FMU's own) */
    double tolerance;
    size_t n_start;                 /* values set after fmi2Instantiate, in this order */
    const ct_values *start;
    /* Real inputs: n_in values from the bus slots in_src (in_src == NULL: consecutive from in_offset) */
    size_t n_in;
    const unsigned int *in_vr;
    const intptr_t *in_src;
    intptr_t in_offset;
    const double *factor;           /* NULL: no linear transformation */
    const double *offset;
    /* Real outputs read into the bus from out_offset */
    size_t n_out;
    const unsigned int *out_vr;
    intptr_t out_offset;
    size_t n_disc_in, n_disc_out;
    const ct_discrete *disc_in;
    const ct_discrete *disc_out;
} ct_component;

/* one variable of the container: value reference = its index in ct_system.variables */
typedef struct {
    int type;                       /* CT_* */
    int causality;                  /* CT_INPUT, CT_OUTPUT, CT_PARAMETER */
    size_t component;
    unsigned int vr;                /* in the component's FMU */
    const char *name;               /* component.variable */
} ct_variable;

enum { CT_INPUT = 0, CT_OUTPUT = 1, CT_PARAMETER = 2 };

typedef struct {
    const char *model_identifier;
    const char *guid;
    const char *platform;           /* binaries/<platform>/<model identifier><suffix> of each component */
    const char *suffix;
    size_t n_components;
    const ct_component *components; /* in the system's order */
    const size_t *step_order;       /* component indices, the stepping (or calling) order */
    const size_t *init_order;       /* component indices, the initial exchange's order */
    int jacobi;                     /* 0: Gauss-Seidel, 1: Jacobi */
    size_t n_bus;
    double h;                       /* the inner communication step [s] */
    int64_t a, b, den;              /* t_k = (a + k b) / den */
    double start_time;              /* t_0 = a / den */
    size_t n_variables;
    const ct_variable *variables;
} ct_system;

extern const ct_system CT_SYSTEM;

#endif
