/*
 * types3.c - an FMI 3.0 co-simulation test FMU with variables of FMI 3.0's scalar types: every
 * output is a closed form of its input, computed in the C arithmetic of its type whenever it is
 * read (direct feedthrough),
 *
 *   T.y     = (T) gain * T.u + T.offset          T = int64, uint32, uint64, int8, uint8, int16,
 *                                                     uint16 (unsigned types modulo 2^bits), float32
 *   T.yv[i] = (T) gain * T.uv[i] + T.offset      T = int64, uint32, uint64 (arrays of 2)
 *   binary.y = binary.u, its bytes in reverse order
 *
 * T.offset is a fixed parameter of type T; gain, an Int32 parameter (start 1), is the way to
 * drive an output beyond what a 32-bit Integer holds (int64.y = 2^40 with gain = u = 2^20).
 * binary.blob is a Binary parameter that nothing reads.
 *
 * Value references (build_types3.py writes the model description): 0 time; for the k-th type
 * of int64, uint32, uint64, int8, uint8, int16, uint16, float32 (k = 0 .. 7): 3k+1 T.u (input),
 * 3k+2 T.offset (parameter), 3k+3 T.y (output); 25 gain; 26 binary.u (input), 27 binary.y
 * (output), 28 binary.blob (parameter); 29 int64.uv, 30 int64.yv, 31 uint32.uv, 32 uint32.yv,
 * 33 uint64.uv, 34 uint64.yv.
 *
 * Modes: instantiated, initialization mode, step mode, terminated; a call out of its modes is
 * fmi3Error with a message naming it, as is a value reference of another type or a wrong
 * nValues. Every other FMI 3.0 function is exported (fmpy loads them all) and returns
 * fmi3Error, "not supported". C99, libc only.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

#define VR_TIME 0u
#define VR_GAIN 25u
#define VR_BIN_U 26u
#define VR_BIN_Y 27u
#define VR_BLOB 28u
#define NO_ARRAY 1000u /* the array value reference of a type without arrays: matches nothing */
#define BIN_MAX 64

/* X(FMI 3.0 type name, C type, field prefix, value reference of T.u, value reference of T.uv) */
#define TYPES(X)                                                                                                  \
    X(Int64, int64_t, i64, 1u, 29u)                                                                               \
    X(UInt32, uint32_t, u32, 4u, 31u)                                                                             \
    X(UInt64, uint64_t, u64, 7u, 33u)                                                                             \
    X(Int8, int8_t, i8, 10u, NO_ARRAY)                                                                            \
    X(UInt8, uint8_t, u8, 13u, NO_ARRAY)                                                                          \
    X(Int16, int16_t, i16, 16u, NO_ARRAY)                                                                         \
    X(UInt16, uint16_t, u16, 19u, NO_ARRAY)                                                                       \
    X(Float32, float, f32, 22u, NO_ARRAY)

typedef enum { M_INSTANTIATED, M_INIT, M_STEP, M_TERMINATED } Mode;
static const char *const MODE_NAMES[] = {"instantiated", "initialization mode", "step mode", "terminated"};

typedef struct {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    Mode mode;
    double time;
    int32_t gain;
#define FIELDS(TN, CT, S, VR, AVR) CT S##_u, S##_offset, S##_uv[2];
    TYPES(FIELDS)
    unsigned char bin_u[BIN_MAX], bin_y[BIN_MAX], blob[BIN_MAX];
    size_t bin_u_n, blob_n;
} Model;

static void say(Model *m, fmi3Status s, const char *fmt, ...)
{
    char msg[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    if (m->log) m->log(m->env, s, s > fmi3Warning ? "logStatusError" : "logAll", msg);
}

static int allowed(Model *m, const char *fn, unsigned mask)
{
    if (mask & (1u << m->mode)) return 1;
    say(m, fmi3Error, "%s: not allowed in %s", fn, MODE_NAMES[m->mode]);
    return 0;
}
#define BIT(mode) (1u << (mode))
#define BEFORE_STEP (BIT(M_INSTANTIATED) | BIT(M_INIT))

static void defaults(Model *m)
{
    m->gain = 1;
#define ZERO(TN, CT, S, VR, AVR) m->S##_u = m->S##_offset = m->S##_uv[0] = m->S##_uv[1] = (CT)0;
    TYPES(ZERO)
    m->bin_u_n = m->blob_n = 0;
    m->time = 0.0;
}

static fmi3Status bad_count(Model *m, const char *fn, size_t needed, size_t nValues)
{
    say(m, fmi3Error, "%s: the value references need %zu values, but nValues = %zu", fn, needed, nValues);
    return fmi3Error;
}

static fmi3Status not_mine(Model *m, const char *fn, fmi3ValueReference vr, const char *what)
{
    say(m, fmi3Error, "%s: value reference %u is not %s of this FMU", fn, vr, what);
    return fmi3Error;
}

static size_t count_values(const fmi3ValueReference vr[], size_t nvr, fmi3ValueReference avr)
{
    size_t n = 0;
    for (size_t i = 0; i < nvr; i++) n += (vr[i] == avr || vr[i] == avr + 1) ? 2 : 1;
    return n;
}

#define ACCESS(TN, CT, S, VR, AVR)                                                                                \
    FMI3_Export fmi3Status fmi3Get##TN(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,         \
                                       fmi3##TN values[], size_t nValues)                                         \
    {                                                                                                             \
        Model *m = (Model *)instance;                                                                             \
        size_t k = 0, need = count_values(vr, nvr, AVR);                                                          \
        if (need != nValues) return bad_count(m, "fmi3Get" #TN, need, nValues);                                   \
        for (size_t i = 0; i < nvr; i++) {                                                                        \
            if (vr[i] == VR) values[k++] = m->S##_u;                                                              \
            else if (vr[i] == VR + 1) values[k++] = m->S##_offset;                                                \
            else if (vr[i] == VR + 2) values[k++] = (CT)((CT)m->gain * m->S##_u + m->S##_offset);                 \
            else if (vr[i] == AVR) {                                                                              \
                values[k++] = m->S##_uv[0];                                                                       \
                values[k++] = m->S##_uv[1];                                                                       \
            } else if (vr[i] == AVR + 1) {                                                                        \
                values[k++] = (CT)((CT)m->gain * m->S##_uv[0] + m->S##_offset);                                   \
                values[k++] = (CT)((CT)m->gain * m->S##_uv[1] + m->S##_offset);                                   \
            } else                                                                                                \
                return not_mine(m, "fmi3Get" #TN, vr[i], "a " #TN);                                               \
        }                                                                                                         \
        return fmi3OK;                                                                                            \
    }                                                                                                             \
    FMI3_Export fmi3Status fmi3Set##TN(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,         \
                                       const fmi3##TN values[], size_t nValues)                                   \
    {                                                                                                             \
        Model *m = (Model *)instance;                                                                             \
        size_t k = 0, need = count_values(vr, nvr, AVR);                                                          \
        if (need != nValues) return bad_count(m, "fmi3Set" #TN, need, nValues);                                   \
        for (size_t i = 0; i < nvr; i++) {                                                                        \
            if (vr[i] == VR) m->S##_u = values[k++];                                                              \
            else if (vr[i] == VR + 1) {                                                                           \
                if (!allowed(m, "fmi3Set" #TN " (the fixed parameter " #S ".offset)", BEFORE_STEP))               \
                    return fmi3Error;                                                                             \
                m->S##_offset = values[k++];                                                                      \
            } else if (vr[i] == AVR) {                                                                            \
                m->S##_uv[0] = values[k++];                                                                       \
                m->S##_uv[1] = values[k++];                                                                       \
            } else                                                                                                \
                return not_mine(m, "fmi3Set" #TN, vr[i], "a settable " #TN);                                      \
        }                                                                                                         \
        return fmi3OK;                                                                                            \
    }
TYPES(ACCESS)

FMI3_Export fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                      fmi3Float64 values[], size_t nValues)
{
    Model *m = (Model *)instance;
    if (nvr != nValues) return bad_count(m, "fmi3GetFloat64", nvr, nValues);
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != VR_TIME) return not_mine(m, "fmi3GetFloat64", vr[i], "a Float64");
        values[i] = m->time;
    }
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    fmi3Int32 values[], size_t nValues)
{
    Model *m = (Model *)instance;
    if (nvr != nValues) return bad_count(m, "fmi3GetInt32", nvr, nValues);
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != VR_GAIN) return not_mine(m, "fmi3GetInt32", vr[i], "an Int32");
        values[i] = m->gain;
    }
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 values[], size_t nValues)
{
    Model *m = (Model *)instance;
    if (nvr != nValues) return bad_count(m, "fmi3SetInt32", nvr, nValues);
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != VR_GAIN) return not_mine(m, "fmi3SetInt32", vr[i], "a settable Int32");
        if (!allowed(m, "fmi3SetInt32 (the fixed parameter gain)", BEFORE_STEP)) return fmi3Error;
        m->gain = values[i];
    }
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                     size_t valueSizes[], fmi3Binary values[], size_t nValues)
{
    Model *m = (Model *)instance;
    if (nvr != nValues) return bad_count(m, "fmi3GetBinary", nvr, nValues);
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == VR_BIN_U) {
            valueSizes[i] = m->bin_u_n;
            values[i] = m->bin_u;
        } else if (vr[i] == VR_BIN_Y) {
            for (size_t j = 0; j < m->bin_u_n; j++) m->bin_y[j] = m->bin_u[m->bin_u_n - 1 - j];
            valueSizes[i] = m->bin_u_n;
            values[i] = m->bin_y;
        } else if (vr[i] == VR_BLOB) {
            valueSizes[i] = m->blob_n;
            values[i] = m->blob;
        } else
            return not_mine(m, "fmi3GetBinary", vr[i], "a Binary");
    }
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                     const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
{
    Model *m = (Model *)instance;
    if (nvr != nValues) return bad_count(m, "fmi3SetBinary", nvr, nValues);
    for (size_t i = 0; i < nvr; i++) {
        if (valueSizes[i] > BIN_MAX) {
            say(m, fmi3Error, "fmi3SetBinary: %zu bytes; this FMU holds at most %d", valueSizes[i], BIN_MAX);
            return fmi3Error;
        }
        if (vr[i] == VR_BIN_U) {
            memcpy(m->bin_u, values[i], valueSizes[i]);
            m->bin_u_n = valueSizes[i];
        } else if (vr[i] == VR_BLOB) {
            if (!allowed(m, "fmi3SetBinary (the fixed parameter binary.blob)", BEFORE_STEP)) return fmi3Error;
            memcpy(m->blob, values[i], valueSizes[i]);
            m->blob_n = valueSizes[i];
        } else
            return not_mine(m, "fmi3SetBinary", vr[i], "a settable Binary");
    }
    return fmi3OK;
}

/* ------------------------------------------------------------------ lifecycle */
FMI3_Export const char *fmi3GetVersion(void) { return fmi3Version; }

FMI3_Export fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                                           const fmi3String categories[])
{
    (void)instance; (void)loggingOn; (void)nCategories; (void)categories;
    return fmi3OK;
}

FMI3_Export fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath, fmi3Boolean visible,
    fmi3Boolean loggingOn, fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
    const fmi3ValueReference requiredIntermediateVariables[], size_t nRequiredIntermediateVariables,
    fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage,
    fmi3IntermediateUpdateCallback intermediateUpdate)
{
    (void)instanceName; (void)resourcePath; (void)visible; (void)loggingOn; (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables; (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    if (!instantiationToken || strcmp(instantiationToken, TYPES_TOKEN) != 0) {
        if (logMessage) logMessage(env, fmi3Error, "logStatusError", "fmi3InstantiateCoSimulation: wrong "
                                                                     "instantiationToken");
        return NULL;
    }
    if (eventModeUsed) {
        if (logMessage) logMessage(env, fmi3Error, "logStatusError", "fmi3InstantiateCoSimulation: this FMU "
                                                                     "has no event mode");
        return NULL;
    }
    Model *m = (Model *)calloc(1, sizeof *m);
    if (!m) return NULL;
    m->env = env;
    m->log = logMessage;
    m->mode = M_INSTANTIATED;
    defaults(m);
    return m;
}

FMI3_Export fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                                      fmi3String resourcePath, fmi3Boolean visible,
                                                      fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                                                      fmi3LogMessageCallback logMessage)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    if (logMessage) logMessage(env, fmi3Error, "logStatusError", "this FMU offers co-simulation only");
    return NULL;
}

FMI3_Export fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath, fmi3Boolean visible,
    fmi3Boolean loggingOn, fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage,
    fmi3ClockUpdateCallback clockUpdate, fmi3LockPreemptionCallback lockPreemption,
    fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage) logMessage(env, fmi3Error, "logStatusError", "this FMU offers co-simulation only");
    return NULL;
}

FMI3_Export void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

FMI3_Export fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                                   fmi3Float64 tolerance, fmi3Float64 startTime,
                                                   fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    Model *m = (Model *)instance;
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!allowed(m, "fmi3EnterInitializationMode", BIT(M_INSTANTIATED))) return fmi3Error;
    m->time = startTime;
    m->mode = M_INIT;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    Model *m = (Model *)instance;
    if (!allowed(m, "fmi3ExitInitializationMode", BIT(M_INIT))) return fmi3Error;
    m->mode = M_STEP;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                                  fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                  fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                                  fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    Model *m = (Model *)instance;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!allowed(m, "fmi3DoStep", BIT(M_STEP))) return fmi3Error;
    if (fabs(currentCommunicationPoint - m->time) > 1e-9 * (1.0 + fabs(m->time)) || !(communicationStepSize > 0)) {
        say(m, fmi3Error, "fmi3DoStep: currentCommunicationPoint = %.17g s, communicationStepSize = %.17g s, but "
                          "the FMU is at t = %.17g s", currentCommunicationPoint, communicationStepSize, m->time);
        return fmi3Error;
    }
    m->time = currentCommunicationPoint + communicationStepSize;
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = m->time;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3Terminate(fmi3Instance instance)
{
    Model *m = (Model *)instance;
    if (!allowed(m, "fmi3Terminate", BIT(M_STEP))) return fmi3Error;
    m->mode = M_TERMINATED;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3Reset(fmi3Instance instance)
{
    Model *m = (Model *)instance;
    m->mode = M_INSTANTIATED;
    defaults(m);
    return fmi3OK;
}

/* ------------------------------------------------------------------ not supported */
static fmi3Status unsupported(fmi3Instance instance, const char *fn)
{
    if (instance) say((Model *)instance, fmi3Error, "%s is not supported by this FMU", fn);
    return fmi3Error;
}

#define NO_TYPE(fn, T, C)                                                                                         \
    FMI3_Export fmi3Status fn(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, C T values[],    \
                              size_t nValues)                                                                     \
    {                                                                                                             \
        (void)vr; (void)nvr; (void)values; (void)nValues;                                                         \
        return unsupported(instance, #fn);                                                                        \
    }
#define NOTHING
NO_TYPE(fmi3GetBoolean, fmi3Boolean, NOTHING)
NO_TYPE(fmi3GetString, fmi3String, NOTHING)
NO_TYPE(fmi3SetFloat64, fmi3Float64, const)
NO_TYPE(fmi3SetBoolean, fmi3Boolean, const)
NO_TYPE(fmi3SetString, fmi3String, const)

FMI3_Export fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    fmi3Clock values[])
{
    (void)vr; (void)nvr; (void)values;
    return unsupported(instance, "fmi3GetClock");
}
FMI3_Export fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Clock values[])
{
    (void)vr; (void)nvr; (void)values;
    return unsupported(instance, "fmi3SetClock");
}
FMI3_Export fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                                           size_t *n)
{
    (void)valueReference; (void)n;
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies");
}
FMI3_Export fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                                   size_t elementIndicesOfDependent[],
                                                   fmi3ValueReference independents[],
                                                   size_t elementIndicesOfIndependents[],
                                                   fmi3DependencyKind dependencyKinds[], size_t nDependencies)
{
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    return unsupported(instance, "fmi3GetVariableDependencies");
}
FMI3_Export fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *s)
{
    (void)s;
    return unsupported(instance, "fmi3GetFMUState");
}
FMI3_Export fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState s)
{
    (void)s;
    return unsupported(instance, "fmi3SetFMUState");
}
FMI3_Export fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *s)
{
    (void)s;
    return unsupported(instance, "fmi3FreeFMUState");
}
FMI3_Export fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState s, size_t *size)
{
    (void)s; (void)size;
    return unsupported(instance, "fmi3SerializedFMUStateSize");
}
FMI3_Export fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState s, fmi3Byte state[], size_t size)
{
    (void)s; (void)state; (void)size;
    return unsupported(instance, "fmi3SerializeFMUState");
}
FMI3_Export fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte state[], size_t size,
                                               fmi3FMUState *s)
{
    (void)s; (void)state; (void)size;
    return unsupported(instance, "fmi3DeserializeFMUState");
}
FMI3_Export fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                                    fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "fmi3GetDirectionalDerivative");
}
FMI3_Export fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                                size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                                const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                                size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "fmi3GetAdjointDerivative");
}
FMI3_Export fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterConfigurationMode");
}
FMI3_Export fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3ExitConfigurationMode");
}
FMI3_Export fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                              fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
{
    (void)vr; (void)nvr; (void)intervals; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalDecimal");
}
FMI3_Export fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                               fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                               fmi3IntervalQualifier qualifiers[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalFraction");
}
FMI3_Export fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                           fmi3Float64 shifts[])
{
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(instance, "fmi3GetShiftDecimal");
}
FMI3_Export fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                            fmi3UInt64 counters[], fmi3UInt64 resolutions[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3GetShiftFraction");
}
FMI3_Export fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                              const fmi3Float64 intervals[])
{
    (void)vr; (void)nvr; (void)intervals;
    return unsupported(instance, "fmi3SetIntervalDecimal");
}
FMI3_Export fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                               const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetIntervalFraction");
}
FMI3_Export fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                           const fmi3Float64 shifts[])
{
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(instance, "fmi3SetShiftDecimal");
}
FMI3_Export fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                            const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetShiftFraction");
}
FMI3_Export fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EvaluateDiscreteStates");
}
FMI3_Export fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                                fmi3Boolean *terminateSimulation,
                                                fmi3Boolean *nominalsOfContinuousStatesChanged,
                                                fmi3Boolean *valuesOfContinuousStatesChanged,
                                                fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime)
{
    (void)discreteStatesNeedUpdate; (void)terminateSimulation; (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged; (void)nextEventTimeDefined; (void)nextEventTime;
    return unsupported(instance, "fmi3UpdateDiscreteStates");
}
FMI3_Export fmi3Status fmi3EnterEventMode(fmi3Instance instance) { return unsupported(instance, "fmi3EnterEventMode"); }
FMI3_Export fmi3Status fmi3EnterStepMode(fmi3Instance instance) { return unsupported(instance, "fmi3EnterStepMode"); }
FMI3_Export fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                                const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues)
{
    (void)vr; (void)nvr; (void)orders; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetOutputDerivatives");
}
FMI3_Export fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                                  fmi3Float64 activationTime)
{
    (void)clockReference; (void)activationTime;
    return unsupported(instance, "fmi3ActivateModelPartition");
}
/* model exchange */
FMI3_Export fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterContinuousTimeMode");
}
FMI3_Export fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                                   fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return unsupported(instance, "fmi3CompletedIntegratorStep");
}
FMI3_Export fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    (void)time;
    return unsupported(instance, "fmi3SetTime");
}
FMI3_Export fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t nx)
{
    (void)x; (void)nx;
    return unsupported(instance, "fmi3SetContinuousStates");
}
FMI3_Export fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 dx[], size_t nx)
{
    (void)dx; (void)nx;
    return unsupported(instance, "fmi3GetContinuousStateDerivatives");
}
FMI3_Export fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 z[], size_t nz)
{
    (void)z; (void)nz;
    return unsupported(instance, "fmi3GetEventIndicators");
}
FMI3_Export fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t nx)
{
    (void)x; (void)nx;
    return unsupported(instance, "fmi3GetContinuousStates");
}
FMI3_Export fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nx)
{
    (void)nominals; (void)nx;
    return unsupported(instance, "fmi3GetNominalsOfContinuousStates");
}
FMI3_Export fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *n)
{
    (void)n;
    return unsupported(instance, "fmi3GetNumberOfEventIndicators");
}
FMI3_Export fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *n)
{
    (void)n;
    return unsupported(instance, "fmi3GetNumberOfContinuousStates");
}
