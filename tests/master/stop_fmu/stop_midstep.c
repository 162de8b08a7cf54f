/*
 * stop_midstep.c - StopMidStep, an FMI 2.0 co-simulation FMU that ends the simulation in
 * the middle of a communication step, as the Reference FMUs' Stair does at t = 9 s: the
 * step that would pass t_end stops there, returns fmi2Discard, and from then on
 * fmi2GetBooleanStatus(fmi2Terminated) is true and fmi2GetRealStatus(fmi2LastSuccessfulTime)
 * says how far it got (FMI 2.0 section 4.2.3).
 *
 * Variables (value reference, name, causality):
 *
 *     0  y       output     Real [s]: the FMU's own time (t_end after the last step)
 *     1  t_end   parameter  Real [s], start 0.055: where the model ends
 *     2  report  parameter  Integer, start 0: what fmi2LastSuccessfulTime says after the
 *                           end: 0 t_end, 1 the start of the discarded step (no progress),
 *                           2 nothing (the call returns fmi2Error)
 *     3  steps   output     Integer: fmi2DoStep calls that returned fmi2OK
 *
 * A step that ends at t_end (within 1e-12 s) completes; the next one ends the run where it
 * starts. FMU state and the other optional functions return fmi2Error. libc only.
 */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define STOP_GUID "{5d0a4c1e-2b7f-4d3a-8e9c-5709a1d5e7f2}"

typedef struct {
    double y, t_end, last;
    int report, steps, terminated;
    fmi2CallbackFunctions cb;
    char *name;
} Stop;

static void say(Stop *c, fmi2Status status, const char *msg)
{
    if (c && c->cb.logger)
        c->cb.logger(c->cb.componentEnvironment, c->name, status, status > fmi2Warning ? "logStatusError" : "log",
                     "%s", msg);
}

static fmi2Status refuse(fmi2Component c, const char *what)
{
    say((Stop *)c, fmi2Error, what);
    return fmi2Error;
}

FMI2_Export const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
FMI2_Export const char *fmi2GetVersion(void) { return fmi2Version; }

FMI2_Export fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                          fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Stop *c;
    (void)fmuResourceLocation, (void)visible, (void)loggingOn;
    if (fmuType != fmi2CoSimulation || !fmuGUID || strcmp(fmuGUID, STOP_GUID) != 0 || !functions)
        return NULL;
    c = (Stop *)calloc(1, sizeof *c);
    if (!c)
        return NULL;
    c->t_end = 0.055;
    memcpy(&c->cb, functions, sizeof c->cb);
    c->name = (char *)malloc(strlen(instanceName ? instanceName : "") + 1);
    if (c->name)
        strcpy(c->name, instanceName ? instanceName : "");
    return c;
}

FMI2_Export void fmi2FreeInstance(fmi2Component comp)
{
    Stop *c = (Stop *)comp;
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
    Stop *c = (Stop *)comp;
    (void)td, (void)tol, (void)sd, (void)t1;
    c->y = c->last = t0;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }

FMI2_Export fmi2Status fmi2ExitInitializationMode(fmi2Component comp)
{
    Stop *c = (Stop *)comp;
    if (c->report < 0 || c->report > 2)
        return refuse(c, "report must be 0 (t_end), 1 (the step's start) or 2 (no answer)");
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }

FMI2_Export fmi2Status fmi2Reset(fmi2Component comp)
{
    Stop *c = (Stop *)comp;
    c->y = c->last = 0.0;
    c->t_end = 0.055;
    c->report = c->steps = c->terminated = 0;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{
    Stop *c = (Stop *)comp;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == 0)
            v[i] = c->y;
        else if (vr[i] == 1)
            v[i] = c->t_end;
        else
            return refuse(c, "fmi2GetReal: unknown value reference");
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                      fmi2Integer v[])
{
    Stop *c = (Stop *)comp;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == 2)
            v[i] = c->report;
        else if (vr[i] == 3)
            v[i] = c->steps;
        else
            return refuse(c, "fmi2GetInteger: unknown value reference");
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
{
    (void)vr, (void)v;
    return n ? refuse(c, "fmi2GetBoolean: the FMU has no Boolean variables") : fmi2OK;
}

FMI2_Export fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{
    (void)vr, (void)v;
    return n ? refuse(c, "fmi2GetString: the FMU has no String variables") : fmi2OK;
}

FMI2_Export fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                   const fmi2Real v[])
{
    Stop *c = (Stop *)comp;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != 1)
            return refuse(c, "fmi2SetReal: only t_end can be set");
        c->t_end = v[i];
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                      const fmi2Integer v[])
{
    Stop *c = (Stop *)comp;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != 2)
            return refuse(c, "fmi2SetInteger: only report can be set");
        c->report = v[i];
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
    Stop *c = (Stop *)comp;
    (void)noPrior;
    if (c->terminated)
        return refuse(c, "fmi2DoStep after the end of the simulation");
    if (t + h > c->t_end + 1e-12) {
        c->terminated = 1;
        c->last = c->report == 1 ? t : c->t_end;
        c->y = c->last;
        say(c, fmi2Discard, "t_end reached inside the step: the FMU asks to end the simulation (fmi2Terminated)");
        return fmi2Discard;
    }
    c->y = c->last = t + h;
    c->steps += 1;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind k, fmi2Real *v)
{
    Stop *c = (Stop *)comp;
    if (k != fmi2LastSuccessfulTime || !v || c->report == 2)
        return refuse(c, "fmi2GetRealStatus: not available");
    *v = c->last;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind k, fmi2Boolean *v)
{
    Stop *c = (Stop *)comp;
    if (k != fmi2Terminated || !v)
        return refuse(c, "fmi2GetBooleanStatus: only fmi2Terminated is available");
    *v = c->terminated ? fmi2True : fmi2False;
    return fmi2OK;
}

/* not supported (the model description declares none of them) */
FMI2_Export fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return refuse(c, "no FMU state"); }
FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)s; return refuse(c, "no FMU state"); }
FMI2_Export fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return refuse(c, "no FMU state"); }
FMI2_Export fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n)
{
    (void)s, (void)n;
    return refuse(c, "no FMU state");
}
FMI2_Export fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
{
    (void)s, (void)b, (void)n;
    return refuse(c, "no FMU state");
}
FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
{
    (void)s, (void)b, (void)n;
    return refuse(c, "no FMU state");
}
FMI2_Export fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                                    const fmi2ValueReference z[], size_t nz, const fmi2Real dz[],
                                                    fmi2Real du[])
{
    (void)u, (void)nu, (void)z, (void)nz, (void)dz, (void)du;
    return refuse(c, "fmi2GetDirectionalDerivative is not supported");
}
FMI2_Export fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                                   const fmi2Integer o[], const fmi2Real v[])
{
    (void)vr, (void)n, (void)o, (void)v;
    return refuse(c, "fmi2SetRealInputDerivatives is not supported");
}
FMI2_Export fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                                    const fmi2Integer o[], fmi2Real v[])
{
    (void)vr, (void)n, (void)o, (void)v;
    return refuse(c, "fmi2GetRealOutputDerivatives is not supported");
}
FMI2_Export fmi2Status fmi2CancelStep(fmi2Component c) { return refuse(c, "fmi2CancelStep is not supported"); }
FMI2_Export fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v)
{
    (void)k, (void)v;
    return refuse(c, "fmi2GetStatus is not supported");
}
FMI2_Export fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v)
{
    (void)k, (void)v;
    return refuse(c, "fmi2GetIntegerStatus is not supported");
}
FMI2_Export fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v)
{
    (void)k, (void)v;
    return refuse(c, "fmi2GetStringStatus is not supported");
}
