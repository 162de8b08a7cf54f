/*
 * empty_fmu.c - the floor of benchmarks/bench_native.py: a minimal FMI 2.0
 * co-simulation FMU in C whose fmi2DoStep does nothing.
 *
 * One Real input u (value reference 0) and one Real output y (value reference 1,
 * always 0.0: doStep computes nothing). Everything a host calls in the normal
 * calling sequence works (instantiate, setup, initialization, get/set Real,
 * doStep, terminate, reset, free); the optional capabilities the model description
 * does not declare (FMU state, directional derivatives, input derivatives,
 * asynchronous steps) return fmi2Error. Written for the benchmark, from scratch;
 * libc only. bench_native.py compiles it with cosim.native.compile_shared against
 * the FMI 2.0 headers that fmpy ships (cosim.native.fmi_headers) and packs it,
 * with a hand-written modelDescription.xml, into a temporary BenchEmptyC.fmu:
 *
 *     cc -O2 -std=c99 -fPIC -shared -fvisibility=hidden -I<fmpy>/c-code empty_fmu.c -o BenchEmptyC.so
 *
 * The GUID below must match the one in that modelDescription.xml.
 */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define EMPTY_GUID "{6d1f3f8e-1c55-4a57-9b0e-0e3b7c1d2a90}"
#define N_REALS 2

typedef struct {
    double r[N_REALS]; /* [0] = u (input), [1] = y (output) */
    double time;
    fmi2CallbackFunctions cb;
    char *name;
} Empty;

static void say(Empty *e, fmi2Status status, const char *msg)
{
    if (e && e->cb.logger)
        e->cb.logger(e->cb.componentEnvironment, e->name, status, "error", "%s", msg);
}

FMI2_Export const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
FMI2_Export const char *fmi2GetVersion(void) { return fmi2Version; }

FMI2_Export fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                          fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Empty *e;
    (void)fmuResourceLocation;
    (void)visible;
    (void)loggingOn;
    if (fmuType != fmi2CoSimulation || !fmuGUID || strcmp(fmuGUID, EMPTY_GUID) != 0)
        return NULL;
    e = calloc(1, sizeof *e);
    if (!e)
        return NULL;
    if (functions)
        e->cb = *functions;
    e->name = malloc(strlen(instanceName ? instanceName : "") + 1);
    if (!e->name) {
        free(e);
        return NULL;
    }
    strcpy(e->name, instanceName ? instanceName : "");
    return e;
}

FMI2_Export void fmi2FreeInstance(fmi2Component c)
{
    Empty *e = c;
    if (!e)
        return;
    free(e->name);
    free(e);
}

FMI2_Export fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                                           const fmi2String categories[])
{
    (void)c;
    (void)loggingOn;
    (void)nCategories;
    (void)categories;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                           fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    ((Empty *)c)->time = startTime;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
FMI2_Export fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
FMI2_Export fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }

FMI2_Export fmi2Status fmi2Reset(fmi2Component c)
{
    Empty *e = c;
    e->r[0] = e->r[1] = 0.0;
    e->time = 0.0;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    Empty *e = c;
    size_t i;
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= N_REALS) {
            say(e, fmi2Error, "fmi2GetReal: unknown value reference");
            return fmi2Error;
        }
        value[i] = e->r[vr[i]];
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                   const fmi2Real value[])
{
    Empty *e = c;
    size_t i;
    for (i = 0; i < nvr; i++) {
        if (vr[i] != 0) { /* only the input u may be set */
            say(e, fmi2Error, "fmi2SetReal: only u (value reference 0) can be set");
            return fmi2Error;
        }
        e->r[0] = value[i];
    }
    return fmi2OK;
}

/* no Integer, Boolean or String variables */
FMI2_Export fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      fmi2Integer value[])
{
    (void)vr;
    (void)value;
    return nvr ? (say(c, fmi2Error, "no Integer variables"), fmi2Error) : fmi2OK;
}

FMI2_Export fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      fmi2Boolean value[])
{
    (void)vr;
    (void)value;
    return nvr ? (say(c, fmi2Error, "no Boolean variables"), fmi2Error) : fmi2OK;
}

FMI2_Export fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                     fmi2String value[])
{
    (void)vr;
    (void)value;
    return nvr ? (say(c, fmi2Error, "no String variables"), fmi2Error) : fmi2OK;
}

FMI2_Export fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Integer value[])
{
    (void)vr;
    (void)value;
    return nvr ? (say(c, fmi2Error, "no Integer variables"), fmi2Error) : fmi2OK;
}

FMI2_Export fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Boolean value[])
{
    (void)vr;
    (void)value;
    return nvr ? (say(c, fmi2Error, "no Boolean variables"), fmi2Error) : fmi2OK;
}

FMI2_Export fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                     const fmi2String value[])
{
    (void)vr;
    (void)value;
    return nvr ? (say(c, fmi2Error, "no String variables"), fmi2Error) : fmi2OK;
}

/* the step: nothing to compute */
FMI2_Export fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                                  fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    ((Empty *)c)->time = currentCommunicationPoint + communicationStepSize;
    return fmi2OK;
}

/* ------------------------------------------------- capabilities not declared: refused */
static fmi2Status unsupported(fmi2Component c, const char *what)
{
    say(c, fmi2Error, what);
    return fmi2Error;
}

FMI2_Export fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    (void)s;
    return unsupported(c, "fmi2GetFMUstate: not supported");
}

FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s)
{
    (void)s;
    return unsupported(c, "fmi2SetFMUstate: not supported");
}

FMI2_Export fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    (void)s;
    return unsupported(c, "fmi2FreeFMUstate: not supported");
}

FMI2_Export fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size)
{
    (void)s;
    (void)size;
    return unsupported(c, "fmi2SerializedFMUstateSize: not supported");
}

FMI2_Export fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte bytes[], size_t size)
{
    (void)s;
    (void)bytes;
    (void)size;
    return unsupported(c, "fmi2SerializeFMUstate: not supported");
}

FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                               fmi2FMUstate *s)
{
    (void)bytes;
    (void)size;
    (void)s;
    return unsupported(c, "fmi2DeSerializeFMUstate: not supported");
}

FMI2_Export fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown[],
                                                    size_t nUnknown, const fmi2ValueReference vKnown[],
                                                    size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown;
    (void)nUnknown;
    (void)vKnown;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return unsupported(c, "fmi2GetDirectionalDerivative: not supported");
}

FMI2_Export fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                   const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives: not supported");
}

FMI2_Export fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                    const fmi2Integer order[], fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives: not supported");
}

FMI2_Export fmi2Status fmi2CancelStep(fmi2Component c)
{
    return unsupported(c, "fmi2CancelStep: no asynchronous steps");
}

FMI2_Export fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s;
    (void)value;
    return unsupported(c, "fmi2GetStatus: no asynchronous steps");
}

FMI2_Export fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    if (s == fmi2LastSuccessfulTime) {
        *value = ((Empty *)c)->time;
        return fmi2OK;
    }
    return unsupported(c, "fmi2GetRealStatus: only fmi2LastSuccessfulTime");
}

FMI2_Export fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s;
    (void)value;
    return unsupported(c, "fmi2GetIntegerStatus: no asynchronous steps");
}

FMI2_Export fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    (void)s;
    (void)value;
    return unsupported(c, "fmi2GetBooleanStatus: no asynchronous steps");
}

FMI2_Export fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s;
    (void)value;
    return unsupported(c, "fmi2GetStringStatus: no asynchronous steps");
}
