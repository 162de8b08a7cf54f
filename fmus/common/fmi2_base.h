/*
 * fmi2_base.h - what the project's two FMI 2.0 co-simulation layers share: the Python FMUs'
 * (fmus/pyfmu/pyfmu_fmi2.c) and the native FMUs' (fmus/native/fmi2_native.c).
 *
 * Each layer's instance struct starts with an Fmi2Base, so that the functions here (and
 * in fmi2_base.c, compiled into every FMU) take either: the FMI 2.0 state machine and its
 * refusals, logging through the host's callback, the checks of fmi2DoStep's arguments,
 * and the FMI functions both layers implement alike (status inquiries, the unsupported
 * ones). C99, libc only.
 */
#ifndef STEWART_FMI2_BASE_H
#define STEWART_FMI2_BASE_H

#include "fmi2Functions.h"

typedef enum { ST_INSTANTIATED, ST_INIT, ST_STEP, ST_STEP_FAILED, ST_TERMINATED, ST_ERROR, ST_FATAL } Fmi2Mode;

extern const char *const FMI2_MODE_NAMES[];

typedef struct {
    char name[256];           /* instance name */
    fmi2CallbackFunctions cb; /* the host's callbacks (a copy) */
    int logging_on;           /* fmi2OK messages are forwarded only when on */
    Fmi2Mode mode;
    double time;              /* the FMU's time: the start time, then the end of the last completed step */
} Fmi2Base;

/* A message to the host's logger ('%' doubled: hosts that format the message as FMI 2.0
 * says they do and hosts that do not both show it as it is). fmi2OK messages only with
 * logging on. */
void fmi2_log(Fmi2Base *b, fmi2Status status, const char *category, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;
#define FMI2_ERROR(b, ...) fmi2_log((Fmi2Base *)(b), fmi2Error, "logStatusError", __VA_ARGS__)

/* Set up a base from fmi2Instantiate's arguments (mode: instantiated, time 0). */
void fmi2_base_init(Fmi2Base *b, fmi2String instanceName, const fmi2CallbackFunctions *functions,
                    fmi2Boolean loggingOn);

/* The modes a call is allowed in, as a mask of bits (1 << mode). */
#define FMI2_MODE(s) (1u << (s))
#define FMI2_CAN_SET (FMI2_MODE(ST_INSTANTIATED) | FMI2_MODE(ST_INIT) | FMI2_MODE(ST_STEP) | FMI2_MODE(ST_STEP_FAILED))
#define FMI2_CAN_GET (FMI2_CAN_SET | FMI2_MODE(ST_TERMINATED) | FMI2_MODE(ST_ERROR))
#define FMI2_CAN_STATE FMI2_CAN_GET

/* 1 if `function` may be called in the base's mode, else 0 and a message naming it. */
int fmi2_allowed(Fmi2Base *b, const char *function, unsigned mask);

/* The instance behind a component handle, or return fmi2Error when the call is not allowed. */
#define FMI2_CHECK(type, c, fn, mask)                                                    \
    type *c = (type *)(c##_);                                                            \
    if (!c) return fmi2Error;                                                            \
    if (!fmi2_allowed((Fmi2Base *)c, fn, mask)) return fmi2Error

/* fmi2DoStep's arguments: a positive, finite step from the FMU's time; else 0 and a message. */
int fmi2_step_arguments_ok(Fmi2Base *b, double t, double h);

#endif
