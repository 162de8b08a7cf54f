/*
 * crash_fmu.c - CrashTest, an FMI 2.0 co-simulation FMU that misbehaves on purpose:
 * the stand-in for a vendor FMU that segfaults or calls exit() in the middle of a
 * run (the tests of running components out of process, tests/proxy/).
 *
 * Variables (value reference, name, causality):
 *
 *     0  u           input      Real, start 0
 *     1  y           output     Real: u as set before the step (y(t_k+1) = u(t_k); at
 *                               initialization y = u)
 *     2  crash_time  parameter  Real [s], start 0: when to misbehave
 *     3  crash_mode  parameter  Integer, start 0: what to do in the first fmi2DoStep whose
 *                               currentCommunicationPoint >= crash_time - h/2:
 *                               0 nothing (a healthy FMU), 1 segfault (a write through a
 *                               null pointer), 2 exit(3), 3 hang (sleep forever),
 *                               4 abort(), 5 ask to end the simulation (the step returns
 *                               fmi2Discard and fmi2GetBooleanStatus(fmi2Terminated) is
 *                               true from then on, as FMI 2.0 section 4.2.3 has it)
 *     4  steps       output     Integer: doSteps completed
 *     5  tolerance   output     Real: the tolerance fmi2SetupExperiment was given, -1 if none
 *
 * So with crash_time on the communication grid, the last completed communication
 * point is t = crash_time. Everything else follows the FMI 2.0 calling sequence
 * (FMU state and the optional functions return fmi2Error). libc only.
 */
#define _POSIX_C_SOURCE 200809L
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "fmi2Functions.h"

#ifndef CRASH_GUID
#define CRASH_GUID "{0b4c8e52-7f3e-4a55-9a0d-c0ffee000001}"
#endif

typedef struct {
    double u, y, crash_time, tolerance;
    int crash_mode, steps, terminated;
    fmi2CallbackFunctions cb;
    char *name;
} Crash;

/* the target of the segfault: a pointer the compiler cannot prove to be null */
static int *volatile null_target = NULL;

static void say(Crash *c, fmi2Status status, const char *msg)
{
    if (c && c->cb.logger)
        c->cb.logger(c->cb.componentEnvironment, c->name, status, status > fmi2Warning ? "logStatusError" : "log",
                     "%s", msg);
}

FMI2_Export const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
FMI2_Export const char *fmi2GetVersion(void) { return fmi2Version; }

FMI2_Export fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                          fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Crash *c;
    (void)fmuResourceLocation;
    (void)visible;
    (void)loggingOn;
    if (fmuType != fmi2CoSimulation || !fmuGUID || strcmp(fmuGUID, CRASH_GUID) != 0 || !functions)
        return NULL;
    c = (Crash *)calloc(1, sizeof *c);
    if (!c)
        return NULL;
    c->tolerance = -1.0;
    memcpy(&c->cb, functions, sizeof c->cb);
    c->name = (char *)malloc(strlen(instanceName ? instanceName : "") + 1);
    if (c->name)
        strcpy(c->name, instanceName ? instanceName : "");
    return c;
}

FMI2_Export void fmi2FreeInstance(fmi2Component comp)
{
    Crash *c = (Crash *)comp;
    if (c) {
        free(c->name);
        free(c);
    }
}

FMI2_Export fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[])
{
    (void)c, (void)on, (void)n, (void)cat;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean td, fmi2Real tol, fmi2Real t0,
                                           fmi2Boolean sd, fmi2Real t1)
{
    Crash *c = (Crash *)comp;
    (void)t0, (void)sd, (void)t1;
    c->tolerance = td ? tol : -1.0;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }

FMI2_Export fmi2Status fmi2ExitInitializationMode(fmi2Component comp)
{
    Crash *c = (Crash *)comp;
    if (c->crash_mode < 0 || c->crash_mode > 5) {
        say(c, fmi2Error, "crash_mode must be 0 (none), 1 (segfault), 2 (exit), 3 (hang), 4 (abort) or 5 (stop)");
        return fmi2Error;
    }
    c->y = c->u;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }

FMI2_Export fmi2Status fmi2Reset(fmi2Component comp)
{
    Crash *c = (Crash *)comp;
    c->u = c->y = c->crash_time = 0.0;
    c->tolerance = -1.0;
    c->crash_mode = c->steps = c->terminated = 0;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{
    Crash *c = (Crash *)comp;
    for (size_t i = 0; i < n; i++) {
        switch (vr[i]) {
        case 0: v[i] = c->u; break;
        case 1: v[i] = c->y; break;
        case 2: v[i] = c->crash_time; break;
        case 5: v[i] = c->tolerance; break;
        default: say(c, fmi2Error, "fmi2GetReal: unknown value reference"); return fmi2Error;
        }
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                      fmi2Integer v[])
{
    Crash *c = (Crash *)comp;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == 3)
            v[i] = c->crash_mode;
        else if (vr[i] == 4)
            v[i] = c->steps;
        else {
            say(c, fmi2Error, "fmi2GetInteger: unknown value reference");
            return fmi2Error;
        }
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
{
    (void)vr, (void)v;
    if (n)
        say((Crash *)c, fmi2Error, "fmi2GetBoolean: the FMU has no Boolean variables");
    return n ? fmi2Error : fmi2OK;
}

FMI2_Export fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{
    (void)vr, (void)v;
    if (n)
        say((Crash *)c, fmi2Error, "fmi2GetString: the FMU has no String variables");
    return n ? fmi2Error : fmi2OK;
}

FMI2_Export fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                   const fmi2Real v[])
{
    Crash *c = (Crash *)comp;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == 0)
            c->u = v[i];
        else if (vr[i] == 2)
            c->crash_time = v[i];
        else {
            say(c, fmi2Error, "fmi2SetReal: only u and crash_time can be set");
            return fmi2Error;
        }
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                      const fmi2Integer v[])
{
    Crash *c = (Crash *)comp;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == 3)
            c->crash_mode = v[i];
        else {
            say(c, fmi2Error, "fmi2SetInteger: only crash_mode can be set");
            return fmi2Error;
        }
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                      const fmi2Boolean v[])
{
    (void)vr, (void)v;
    return fmi2GetBoolean(c, NULL, n, NULL);
}

FMI2_Export fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                     const fmi2String v[])
{
    (void)vr, (void)v;
    return fmi2GetString(c, NULL, n, NULL);
}

FMI2_Export fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real h, fmi2Boolean noPrior)
{
    Crash *c = (Crash *)comp;
    (void)noPrior;
    if (c->crash_mode != 0 && t >= c->crash_time - 0.5 * h) {
        switch (c->crash_mode) {
        case 1: *null_target = 1; break;
        case 2: exit(3);
        case 3: for (;;) sleep(1);
        case 4: abort();
        case 5:
            c->terminated = 1;
            say(c, fmi2Discard, "the simulation is over: the FMU asks to end it (fmi2Terminated)");
            return fmi2Discard;
        default: break;
        }
    }
    c->y = c->u;
    c->steps += 1;
    return fmi2OK;
}

/* not supported (the model description declares none of them) */
#define UNSUPPORTED(c, what)                                   \
    do {                                                       \
        say((Crash *)(c), fmi2Error, what " is not supported"); \
        return fmi2Error;                                      \
    } while (0)

FMI2_Export fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; UNSUPPORTED(c, "fmi2GetFMUstate"); }
FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)s; UNSUPPORTED(c, "fmi2SetFMUstate"); }
FMI2_Export fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; UNSUPPORTED(c, "fmi2FreeFMUstate"); }
FMI2_Export fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n)
{
    (void)s, (void)n;
    UNSUPPORTED(c, "fmi2SerializedFMUstateSize");
}
FMI2_Export fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
{
    (void)s, (void)b, (void)n;
    UNSUPPORTED(c, "fmi2SerializeFMUstate");
}
FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
{
    (void)s, (void)b, (void)n;
    UNSUPPORTED(c, "fmi2DeSerializeFMUstate");
}
FMI2_Export fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                                    const fmi2ValueReference z[], size_t nz, const fmi2Real dz[],
                                                    fmi2Real du[])
{
    (void)u, (void)nu, (void)z, (void)nz, (void)dz, (void)du;
    UNSUPPORTED(c, "fmi2GetDirectionalDerivative");
}
FMI2_Export fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                                   const fmi2Integer o[], const fmi2Real v[])
{
    (void)vr, (void)n, (void)o, (void)v;
    UNSUPPORTED(c, "fmi2SetRealInputDerivatives");
}
FMI2_Export fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                                    const fmi2Integer o[], fmi2Real v[])
{
    (void)vr, (void)n, (void)o, (void)v;
    UNSUPPORTED(c, "fmi2GetRealOutputDerivatives");
}
FMI2_Export fmi2Status fmi2CancelStep(fmi2Component c) { UNSUPPORTED(c, "fmi2CancelStep"); }
FMI2_Export fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v)
{
    (void)k, (void)v;
    UNSUPPORTED(c, "fmi2GetStatus");
}
FMI2_Export fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
{
    (void)k, (void)v;
    UNSUPPORTED(c, "fmi2GetRealStatus");
}
FMI2_Export fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v)
{
    (void)k, (void)v;
    UNSUPPORTED(c, "fmi2GetIntegerStatus");
}
FMI2_Export fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind k, fmi2Boolean *v)
{
    Crash *c = (Crash *)comp;
    if (k == fmi2Terminated && v) {
        *v = c->terminated ? fmi2True : fmi2False;
        return fmi2OK;
    }
    UNSUPPORTED(c, "fmi2GetBooleanStatus (other than fmi2Terminated)");
}
FMI2_Export fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v)
{
    (void)k, (void)v;
    UNSUPPORTED(c, "fmi2GetStringStatus");
}
