/*
 * fmi2_base.c - the part of the FMI 2.0 co-simulation layer that the Python FMUs and the
 * native FMUs share (fmi2_base.h): state machine refusals, logging, the doStep checks, and
 * the FMI functions both implement alike. Compiled into every FMU the project builds.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2_base.h"

const char *const FMI2_MODE_NAMES[] = {"instantiated", "initialization mode", "step mode",
                                       "step failed (after fmi2Discard)", "terminated", "error", "fatal"};

void fmi2_log(Fmi2Base *b, fmi2Status status, const char *category, const char *fmt, ...)
{
    char buf[4096], esc[8192];
    va_list ap;
    if (!b || !b->cb.logger) return;
    if (status == fmi2OK && !b->logging_on) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    size_t j = 0;
    for (const char *p = buf; *p && j + 2 < sizeof esc; p++) {
        if (*p == '%') esc[j++] = '%';
        esc[j++] = *p;
    }
    esc[j] = 0;
    b->cb.logger(b->cb.componentEnvironment, b->name, status, category, esc);
}

void fmi2_base_init(Fmi2Base *b, fmi2String instanceName, const fmi2CallbackFunctions *functions,
                    fmi2Boolean loggingOn)
{
    memset(b, 0, sizeof *b);
    snprintf(b->name, sizeof b->name, "%s", instanceName ? instanceName : "?");
    if (functions) b->cb = *functions;
    b->logging_on = loggingOn;
    b->mode = ST_INSTANTIATED;
}

int fmi2_allowed(Fmi2Base *b, const char *function, unsigned mask)
{
    if (mask & (1u << b->mode)) return 1;
    FMI2_ERROR(b, "%s is not allowed in the %s state%s", function, FMI2_MODE_NAMES[b->mode],
               b->mode == ST_ERROR ? " (after an error only fmi2Get*, fmi2SetFMUstate, fmi2Reset and "
                                     "fmi2FreeInstance are; see the earlier message)"
               : b->mode == ST_FATAL ? " (after fmi2Fatal only fmi2FreeInstance is)" : "");
    return 0;
}

/* x in the fewest digits that read back as x (as Python's repr does), into buf */
static const char *shortest(double x, char *buf, size_t n)
{
    for (int digits = 1; digits <= 17; digits++) {
        snprintf(buf, n, "%.*g", digits, x);
        if (strtod(buf, NULL) == x || x != x) break;
    }
    return buf;
}

int fmi2_step_arguments_ok(Fmi2Base *b, double t, double h)
{
    char tb[32], hb[32], fb[32];
    if (!(h > 0.0) || !isfinite(h)) {
        FMI2_ERROR(b, "fmi2DoStep at t = %s s: communicationStepSize = %s; it must be a positive number",
                   shortest(t, tb, sizeof tb), shortest(h, hb, sizeof hb));
        return 0;
    }
    const double scale = fabs(b->time) > h ? fabs(b->time) : h;
    if (!(fabs(t - b->time) <= 1e-9 * scale)) {
        FMI2_ERROR(b, "fmi2DoStep: currentCommunicationPoint = %s s, but the FMU is at t = %s s (the end of its "
                      "last step); steps must follow each other unless a state is restored with fmi2SetFMUstate",
                   shortest(t, tb, sizeof tb), shortest(b->time, fb, sizeof fb));
        return 0;
    }
    return 1;
}

/* ------------------------------------------------------------------ the functions both layers share */
FMI2_Export const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
FMI2_Export const char *fmi2GetVersion(void) { return fmi2Version; }

FMI2_Export fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                                           const fmi2String categories[])
{
    (void)nCategories; (void)categories;
    if (!c) return fmi2Error;
    ((Fmi2Base *)c)->logging_on = loggingOn;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2CancelStep(fmi2Component c_)
{
    FMI2_CHECK(Fmi2Base, c, "fmi2CancelStep", 0u);
    return fmi2Error;
}

FMI2_Export fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)value;
    if (!c) return fmi2Error;
    FMI2_ERROR(c, "fmi2GetStatus(%d): not supported (doStep never returns fmi2Pending)", (int)s);
    return fmi2Discard;
}

FMI2_Export fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    if (!c) return fmi2Error;
    if (s == fmi2LastSuccessfulTime && value) {
        *value = ((Fmi2Base *)c)->time;
        return fmi2OK;
    }
    FMI2_ERROR(c, "fmi2GetRealStatus(%d): only fmi2LastSuccessfulTime is available", (int)s);
    return fmi2Discard;
}

FMI2_Export fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)value;
    if (!c) return fmi2Error;
    FMI2_ERROR(c, "fmi2GetIntegerStatus(%d): not supported", (int)s);
    return fmi2Discard;
}

FMI2_Export fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    if (!c) return fmi2Error;
    if (s == fmi2Terminated && value) { /* the FMUs never end a run by themselves */
        *value = fmi2False;
        return fmi2OK;
    }
    FMI2_ERROR(c, "fmi2GetBooleanStatus(%d): only fmi2Terminated is available", (int)s);
    return fmi2Discard;
}

FMI2_Export fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)value;
    if (!c) return fmi2Error;
    FMI2_ERROR(c, "fmi2GetStringStatus(%d): not supported", (int)s);
    return fmi2Discard;
}

FMI2_Export fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                                    size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                                    size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    if (c) FMI2_ERROR(c, "fmi2GetDirectionalDerivative: not supported (providesDirectionalDerivative is false)");
    return fmi2Error;
}

FMI2_Export fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                   const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    if (c) FMI2_ERROR(c, "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs is false; the plant "
                         "takes base.velocity ... base.snap as inputs instead)");
    return fmi2Error;
}

FMI2_Export fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                    const fmi2Integer order[], fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    if (c) FMI2_ERROR(c, "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder is 0)");
    return fmi2Error;
}
