/*
 * proxy_server.c - the child process of an out-of-process FMU instance.
 *
 *     cosim_proxy_server FD LIBRARY
 *
 * Loads the FMU's real binary LIBRARY, then serves the FMI 2.0 calls that the shim
 * (proxy_shim.c) sends over the connected socket FD, one at a time, until
 * fmi2FreeInstance or until the socket closes (the host process is gone). The
 * FMU's logger calls are formatted here and sent back as LOG frames ahead of the
 * call's REPLY (proxy_protocol.h). If the FMU crashes or calls exit(), this process
 * ends with it and the shim sees the socket close.
 *
 * Frames are written under one mutex, so an FMU that logs from a thread of its own
 * cannot interleave its message with a reply.
 *
 * After fmi2FreeInstance the process ends with _exit(0): the FMU's library
 * destructors and atexit handlers are not run (an FMU that corrupts memory at
 * teardown cannot turn a finished run into a crash).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <unistd.h>

#include "fmi2FunctionTypes.h"
#include "proxy_protocol.h"

typedef struct {
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *freeInstance;
    fmi2SetDebugLoggingTYPE *setDebugLogging;
    fmi2SetupExperimentTYPE *setupExperiment;
    fmi2EnterInitializationModeTYPE *enterInitializationMode;
    fmi2ExitInitializationModeTYPE *exitInitializationMode;
    fmi2TerminateTYPE *terminate;
    fmi2ResetTYPE *reset;
    fmi2GetRealTYPE *getReal;
    fmi2GetIntegerTYPE *getInteger;
    fmi2GetBooleanTYPE *getBoolean;
    fmi2GetStringTYPE *getString;
    fmi2SetRealTYPE *setReal;
    fmi2SetIntegerTYPE *setInteger;
    fmi2SetBooleanTYPE *setBoolean;
    fmi2SetStringTYPE *setString;
    fmi2GetFMUstateTYPE *getFMUstate;
    fmi2SetFMUstateTYPE *setFMUstate;
    fmi2FreeFMUstateTYPE *freeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *serializedFMUstateSize;
    fmi2SerializeFMUstateTYPE *serializeFMUstate;
    fmi2DeSerializeFMUstateTYPE *deSerializeFMUstate;
    fmi2GetDirectionalDerivativeTYPE *getDirectionalDerivative;
    fmi2SetRealInputDerivativesTYPE *setRealInputDerivatives;
    fmi2GetRealOutputDerivativesTYPE *getRealOutputDerivatives;
    fmi2DoStepTYPE *doStep;
    fmi2CancelStepTYPE *cancelStep;
    fmi2GetStatusTYPE *getStatus;
    fmi2GetRealStatusTYPE *getRealStatus;
    fmi2GetIntegerStatusTYPE *getIntegerStatus;
    fmi2GetBooleanStatusTYPE *getBooleanStatus;
    fmi2GetStringStatusTYPE *getStringStatus;
} Functions;

static int sock = -1;
static Functions F;
static fmi2Component comp = NULL;
static pbuf in, out;
/* the instance name passed to fmi2Instantiate, kept until fmi2FreeInstance (an FMU may keep the
 * pointer); volatile: a static only written here would be dropped at -O2, and the block look lost
 * to a leak checker when the process ends with the instance alive */
static char *volatile instance_name = NULL;
static pthread_mutex_t write_lock = PTHREAD_MUTEX_INITIALIZER;

static int send_frame(const pbuf *b)
{
    pthread_mutex_lock(&write_lock);
    int r = proxy_write_full(sock, b->data, b->len);
    pthread_mutex_unlock(&write_lock);
    return r;
}

/* ------------------------------------------------------------------ logging */
static void send_log(fmi2Status status, const char *category, const char *text)
{
    pbuf frame = {0}; /* a frame of its own: the logger may be called from any thread */
    pbuf_begin_frame(&frame, KIND_LOG);
    pbuf_i32(&frame, (int32_t)status);
    pbuf_str(&frame, category);
    pbuf_str(&frame, text);
    pbuf_end_frame(&frame);
    int r = frame.bad ? 1 : send_frame(&frame);
    free(frame.data);
    if (r < 0)
        _exit(0); /* the host is gone */
}

static void server_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                          fmi2String message, ...)
{
    char small[2048];
    char *text = small;
    va_list ap, again;
    (void)env;
    (void)name;
    va_start(ap, message);
    va_copy(again, ap);
    int n = vsnprintf(small, sizeof small, message ? message : "", ap);
    if (n >= (int)sizeof small) {
        char *big = (char *)malloc((size_t)n + 1);
        if (big) {
            vsnprintf(big, (size_t)n + 1, message ? message : "", again);
            text = big;
        }
    }
    va_end(again);
    va_end(ap);
    send_log(status, category, n < 0 ? (message ? message : "") : text);
    if (text != small)
        free(text);
}

static const fmi2CallbackFunctions callbacks = {server_logger, calloc, free, NULL, NULL};

/* ------------------------------------------------------------------ replies */
static void reply_begin(void)
{
    pbuf_begin_frame(&out, KIND_REPLY);
    pbuf_i32(&out, 0); /* the status, patched by reply_status */
}

static void reply_status(fmi2Status status)
{
    int32_t s = (int32_t)status;
    memcpy(out.data + 8, &s, sizeof s);
}

static fmi2Status missing(const char *function)
{
    char text[256];
    snprintf(text, sizeof text, "the FMU's binary does not export %s", function);
    send_log(fmi2Error, "proxy", text);
    return fmi2Error;
}

/* scratch arrays reused across calls */
static void *scratch(int slot, size_t bytes)
{
    static void *mem[4];
    static size_t cap[4];
    if (bytes == 0)
        bytes = 1;
    if (bytes > cap[slot]) {
        void *p = realloc(mem[slot], bytes);
        if (!p)
            return NULL;
        mem[slot] = p;
        cap[slot] = bytes;
    }
    return mem[slot];
}

/* n elements of `size` bytes read from the request into scratch slot `slot` (NULL when out of memory) */
static void *read_array(pbuf *b, int slot, uint32_t n, size_t size)
{
    void *p = scratch(slot, (size_t)n * size);
    if (p)
        pbuf_get_array(b, p, n, size);
    return p;
}

#define NEED(fn, name)             \
    do {                           \
        if (!(fn))                 \
            return missing(name);  \
    } while (0)

static fmi2Status serve(uint32_t op)
{
    pbuf *b = &in;
    switch (op) {
    case OP_INSTANTIATE: {
        int32_t type = pbuf_get_i32(b), visible = pbuf_get_i32(b), logging_on = pbuf_get_i32(b);
        if (!comp) /* a second fmi2Instantiate after a failed one: the first name is no one's */
            free(instance_name);
        instance_name = pbuf_dup_str(b);
        char *guid = pbuf_dup_str(b), *resources = pbuf_dup_str(b);
        NEED(F.instantiate, "fmi2Instantiate");
        comp = F.instantiate(instance_name, (fmi2Type)type, guid, resources, &callbacks, visible, logging_on);
        free(guid);
        free(resources);
        return comp ? fmi2OK : fmi2Error;
    }
    case OP_SET_DEBUG_LOGGING: {
        int32_t on = pbuf_get_i32(b);
        uint32_t n = pbuf_get_u32(b);
        char **cats = (char **)scratch(0, n * sizeof(char *));
        if (!cats)
            return fmi2Error;
        for (uint32_t i = 0; i < n; i++)
            cats[i] = pbuf_dup_str(b);
        NEED(F.setDebugLogging, "fmi2SetDebugLogging");
        fmi2Status s = F.setDebugLogging(comp, on, n, (const fmi2String *)cats);
        for (uint32_t i = 0; i < n; i++)
            free(cats[i]);
        return s;
    }
    case OP_SETUP_EXPERIMENT: {
        int32_t tol_defined = pbuf_get_i32(b);
        double tol = pbuf_get_f64(b), start = pbuf_get_f64(b);
        int32_t stop_defined = pbuf_get_i32(b);
        double stop = pbuf_get_f64(b);
        NEED(F.setupExperiment, "fmi2SetupExperiment");
        return F.setupExperiment(comp, tol_defined, tol, start, stop_defined, stop);
    }
    case OP_ENTER_INITIALIZATION_MODE:
        NEED(F.enterInitializationMode, "fmi2EnterInitializationMode");
        return F.enterInitializationMode(comp);
    case OP_EXIT_INITIALIZATION_MODE:
        NEED(F.exitInitializationMode, "fmi2ExitInitializationMode");
        return F.exitInitializationMode(comp);
    case OP_TERMINATE:
        NEED(F.terminate, "fmi2Terminate");
        return F.terminate(comp);
    case OP_RESET:
        NEED(F.reset, "fmi2Reset");
        return F.reset(comp);
    case OP_GET_REAL:
    case OP_GET_INTEGER:
    case OP_GET_BOOLEAN: {
        uint32_t n = pbuf_get_u32(b);
        fmi2ValueReference *vr = (fmi2ValueReference *)read_array(b, 0, n, sizeof *vr);
        size_t size = op == OP_GET_REAL ? sizeof(fmi2Real) : sizeof(fmi2Integer);
        void *values = scratch(1, n * size);
        if (!vr || !values || b->bad)
            return fmi2Error;
        fmi2Status s;
        if (op == OP_GET_REAL) {
            NEED(F.getReal, "fmi2GetReal");
            s = F.getReal(comp, vr, n, (fmi2Real *)values);
        } else if (op == OP_GET_INTEGER) {
            NEED(F.getInteger, "fmi2GetInteger");
            s = F.getInteger(comp, vr, n, (fmi2Integer *)values);
        } else {
            NEED(F.getBoolean, "fmi2GetBoolean");
            s = F.getBoolean(comp, vr, n, (fmi2Boolean *)values);
        }
        pbuf_put(&out, values, n * size);
        return s;
    }
    case OP_GET_STRING: {
        uint32_t n = pbuf_get_u32(b);
        fmi2ValueReference *vr = (fmi2ValueReference *)read_array(b, 0, n, sizeof *vr);
        fmi2String *values = (fmi2String *)scratch(1, n * sizeof *values);
        if (!vr || !values)
            return fmi2Error;
        memset(values, 0, n * sizeof *values);
        NEED(F.getString, "fmi2GetString");
        fmi2Status s = F.getString(comp, vr, n, values);
        for (uint32_t i = 0; i < n; i++)
            pbuf_str(&out, values[i]);
        return s;
    }
    case OP_SET_REAL:
    case OP_SET_INTEGER:
    case OP_SET_BOOLEAN: {
        uint32_t n = pbuf_get_u32(b);
        size_t size = op == OP_SET_REAL ? sizeof(fmi2Real) : sizeof(fmi2Integer);
        fmi2ValueReference *vr = (fmi2ValueReference *)read_array(b, 0, n, sizeof *vr);
        void *values = read_array(b, 1, n, size);
        if (!vr || !values || b->bad)
            return fmi2Error;
        if (op == OP_SET_REAL) {
            NEED(F.setReal, "fmi2SetReal");
            return F.setReal(comp, vr, n, (const fmi2Real *)values);
        }
        if (op == OP_SET_INTEGER) {
            NEED(F.setInteger, "fmi2SetInteger");
            return F.setInteger(comp, vr, n, (const fmi2Integer *)values);
        }
        NEED(F.setBoolean, "fmi2SetBoolean");
        return F.setBoolean(comp, vr, n, (const fmi2Boolean *)values);
    }
    case OP_SET_STRING: {
        uint32_t n = pbuf_get_u32(b);
        fmi2ValueReference *vr = (fmi2ValueReference *)read_array(b, 0, n, sizeof *vr);
        char **values = (char **)scratch(1, n * sizeof *values);
        if (!vr || !values)
            return fmi2Error;
        for (uint32_t i = 0; i < n; i++)
            values[i] = pbuf_dup_str(b);
        fmi2Status s = F.setString ? F.setString(comp, vr, n, (const fmi2String *)values)
                                   : missing("fmi2SetString");
        for (uint32_t i = 0; i < n; i++)
            free(values[i]);
        return s;
    }
    case OP_GET_FMU_STATE: {
        fmi2FMUstate state = (fmi2FMUstate)(uintptr_t)pbuf_get_u64(b);
        NEED(F.getFMUstate, "fmi2GetFMUstate");
        fmi2Status s = F.getFMUstate(comp, &state);
        pbuf_u64(&out, (uint64_t)(uintptr_t)state);
        return s;
    }
    case OP_SET_FMU_STATE: {
        fmi2FMUstate state = (fmi2FMUstate)(uintptr_t)pbuf_get_u64(b);
        NEED(F.setFMUstate, "fmi2SetFMUstate");
        return F.setFMUstate(comp, state);
    }
    case OP_FREE_FMU_STATE: {
        fmi2FMUstate state = (fmi2FMUstate)(uintptr_t)pbuf_get_u64(b);
        NEED(F.freeFMUstate, "fmi2FreeFMUstate");
        return F.freeFMUstate(comp, &state);
    }
    case OP_SERIALIZED_FMU_STATE_SIZE: {
        fmi2FMUstate state = (fmi2FMUstate)(uintptr_t)pbuf_get_u64(b);
        size_t size = 0;
        NEED(F.serializedFMUstateSize, "fmi2SerializedFMUstateSize");
        fmi2Status s = F.serializedFMUstateSize(comp, state, &size);
        pbuf_u64(&out, (uint64_t)size);
        return s;
    }
    case OP_SERIALIZE_FMU_STATE: {
        fmi2FMUstate state = (fmi2FMUstate)(uintptr_t)pbuf_get_u64(b);
        size_t size = (size_t)pbuf_get_u64(b);
        fmi2Byte *bytes = (fmi2Byte *)scratch(0, size);
        if (!bytes)
            return fmi2Error;
        NEED(F.serializeFMUstate, "fmi2SerializeFMUstate");
        fmi2Status s = F.serializeFMUstate(comp, state, bytes, size);
        pbuf_put(&out, bytes, size);
        return s;
    }
    case OP_DESERIALIZE_FMU_STATE: {
        size_t size = (size_t)pbuf_get_u64(b);
        const fmi2Byte *bytes = (const fmi2Byte *)pbuf_get(b, size);
        fmi2FMUstate state = NULL;
        if (!bytes && size)
            return fmi2Error;
        NEED(F.deSerializeFMUstate, "fmi2DeSerializeFMUstate");
        fmi2Status s = F.deSerializeFMUstate(comp, bytes, size, &state);
        pbuf_u64(&out, (uint64_t)(uintptr_t)state);
        return s;
    }
    case OP_GET_DIRECTIONAL_DERIVATIVE: {
        uint32_t nu = pbuf_get_u32(b);
        fmi2ValueReference *vu = (fmi2ValueReference *)read_array(b, 0, nu, sizeof *vu);
        if (!vu)
            return fmi2Error;
        uint32_t nz = pbuf_get_u32(b);
        fmi2ValueReference *vz = (fmi2ValueReference *)read_array(b, 1, nz, sizeof *vz);
        fmi2Real *known = (fmi2Real *)read_array(b, 2, nz, sizeof *known);
        fmi2Real *unknown = (fmi2Real *)scratch(3, nu * sizeof *unknown);
        if (!vz || !known || !unknown)
            return fmi2Error;
        memset(unknown, 0, nu * sizeof *unknown);
        NEED(F.getDirectionalDerivative, "fmi2GetDirectionalDerivative");
        fmi2Status s = F.getDirectionalDerivative(comp, vu, nu, vz, nz, known, unknown);
        pbuf_put(&out, unknown, nu * sizeof *unknown);
        return s;
    }
    case OP_SET_REAL_INPUT_DERIVATIVES:
    case OP_GET_REAL_OUTPUT_DERIVATIVES: {
        uint32_t n = pbuf_get_u32(b);
        fmi2ValueReference *vr = (fmi2ValueReference *)read_array(b, 0, n, sizeof *vr);
        fmi2Integer *order = (fmi2Integer *)read_array(b, 1, n, sizeof *order);
        fmi2Real *values = (fmi2Real *)scratch(2, n * sizeof *values);
        if (!vr || !order || !values)
            return fmi2Error;
        if (op == OP_SET_REAL_INPUT_DERIVATIVES) {
            pbuf_get_array(b, values, n, sizeof *values);
            NEED(F.setRealInputDerivatives, "fmi2SetRealInputDerivatives");
            return F.setRealInputDerivatives(comp, vr, n, order, values);
        }
        memset(values, 0, n * sizeof *values);
        NEED(F.getRealOutputDerivatives, "fmi2GetRealOutputDerivatives");
        fmi2Status s = F.getRealOutputDerivatives(comp, vr, n, order, values);
        pbuf_put(&out, values, n * sizeof *values);
        return s;
    }
    case OP_DO_STEP: {
        double t = pbuf_get_f64(b), h = pbuf_get_f64(b);
        int32_t no_set_prior = pbuf_get_i32(b);
        return F.doStep(comp, t, h, no_set_prior); /* checked at start-up: every CS FMU has it */
    }
    case OP_CANCEL_STEP:
        NEED(F.cancelStep, "fmi2CancelStep");
        return F.cancelStep(comp);
    case OP_GET_STATUS: {
        fmi2StatusKind kind = (fmi2StatusKind)pbuf_get_i32(b);
        fmi2Status value = fmi2OK;
        NEED(F.getStatus, "fmi2GetStatus");
        fmi2Status s = F.getStatus(comp, kind, &value);
        pbuf_i32(&out, (int32_t)value);
        return s;
    }
    case OP_GET_REAL_STATUS: {
        fmi2StatusKind kind = (fmi2StatusKind)pbuf_get_i32(b);
        fmi2Real value = 0.0;
        NEED(F.getRealStatus, "fmi2GetRealStatus");
        fmi2Status s = F.getRealStatus(comp, kind, &value);
        pbuf_f64(&out, value);
        return s;
    }
    case OP_GET_INTEGER_STATUS:
    case OP_GET_BOOLEAN_STATUS: {
        fmi2StatusKind kind = (fmi2StatusKind)pbuf_get_i32(b);
        fmi2Integer value = 0;
        fmi2Status s;
        if (op == OP_GET_INTEGER_STATUS) {
            NEED(F.getIntegerStatus, "fmi2GetIntegerStatus");
            s = F.getIntegerStatus(comp, kind, &value);
        } else {
            NEED(F.getBooleanStatus, "fmi2GetBooleanStatus");
            s = F.getBooleanStatus(comp, kind, &value);
        }
        pbuf_i32(&out, (int32_t)value);
        return s;
    }
    case OP_GET_STRING_STATUS: {
        fmi2StatusKind kind = (fmi2StatusKind)pbuf_get_i32(b);
        fmi2String value = NULL;
        NEED(F.getStringStatus, "fmi2GetStringStatus");
        fmi2Status s = F.getStringStatus(comp, kind, &value);
        pbuf_str(&out, value);
        return s;
    }
    default: {
        char text[128];
        snprintf(text, sizeof text, "unknown request %u (the shim and the server are of different versions)",
                 (unsigned)op);
        send_log(fmi2Fatal, "proxy", text);
        return fmi2Fatal;
    }
    }
}

#define LOAD(field, name) F.field = (name##TYPE *)dlsym(lib, #name)

int main(int argc, char **argv)
{
    if (argc != 3) {
        fprintf(stderr, "usage: %s FD LIBRARY (started by the stewart-cosim FMU proxy)\n", argv[0]);
        return 2;
    }
    sock = atoi(argv[1]);
    void *lib = dlopen(argv[2], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        /* answer the first request (fmi2Instantiate) with the reason */
        char text[2048];
        snprintf(text, sizeof text, "cannot load the FMU's binary %s: %s", argv[2], dlerror());
        uint32_t op;
        if (proxy_read_frame(sock, &in, &op) > 0) {
            send_log(fmi2Fatal, "proxy", text);
            reply_begin();
            reply_status(fmi2Fatal);
            pbuf_end_frame(&out);
            send_frame(&out);
        }
        _exit(3);
    }
    LOAD(instantiate, fmi2Instantiate);
    LOAD(freeInstance, fmi2FreeInstance);
    LOAD(setDebugLogging, fmi2SetDebugLogging);
    LOAD(setupExperiment, fmi2SetupExperiment);
    LOAD(enterInitializationMode, fmi2EnterInitializationMode);
    LOAD(exitInitializationMode, fmi2ExitInitializationMode);
    LOAD(terminate, fmi2Terminate);
    LOAD(reset, fmi2Reset);
    LOAD(getReal, fmi2GetReal);
    LOAD(getInteger, fmi2GetInteger);
    LOAD(getBoolean, fmi2GetBoolean);
    LOAD(getString, fmi2GetString);
    LOAD(setReal, fmi2SetReal);
    LOAD(setInteger, fmi2SetInteger);
    LOAD(setBoolean, fmi2SetBoolean);
    LOAD(setString, fmi2SetString);
    LOAD(getFMUstate, fmi2GetFMUstate);
    LOAD(setFMUstate, fmi2SetFMUstate);
    LOAD(freeFMUstate, fmi2FreeFMUstate);
    LOAD(serializedFMUstateSize, fmi2SerializedFMUstateSize);
    LOAD(serializeFMUstate, fmi2SerializeFMUstate);
    LOAD(deSerializeFMUstate, fmi2DeSerializeFMUstate);
    LOAD(getDirectionalDerivative, fmi2GetDirectionalDerivative);
    LOAD(setRealInputDerivatives, fmi2SetRealInputDerivatives);
    LOAD(getRealOutputDerivatives, fmi2GetRealOutputDerivatives);
    LOAD(doStep, fmi2DoStep);
    LOAD(cancelStep, fmi2CancelStep);
    LOAD(getStatus, fmi2GetStatus);
    LOAD(getRealStatus, fmi2GetRealStatus);
    LOAD(getIntegerStatus, fmi2GetIntegerStatus);
    LOAD(getBooleanStatus, fmi2GetBooleanStatus);
    LOAD(getStringStatus, fmi2GetStringStatus);

    for (;;) {
        uint32_t op;
        int r = proxy_read_frame(sock, &in, &op);
        if (r <= 0)
            _exit(0); /* the host closed the socket (or died): nothing left to serve */
        reply_begin();
        fmi2Status s;
        if (op == OP_FREE_INSTANCE) {
            if (comp && F.freeInstance)
                F.freeInstance(comp);
            comp = NULL;
            free(instance_name);
            instance_name = NULL;
            s = fmi2OK;
        } else if (op == OP_DO_STEP && !F.doStep) {
            s = missing("fmi2DoStep");
        } else if (op != OP_INSTANTIATE && !comp) {
            send_log(fmi2Error, "proxy", "the FMU has no instance (fmi2Instantiate failed or was not called)");
            s = fmi2Error;
        } else {
            s = serve(op);
        }
        reply_status(s);
        pbuf_end_frame(&out);
        if (out.bad || send_frame(&out) < 0)
            _exit(0);
        if (op == OP_FREE_INSTANCE)
            _exit(0);
    }
}
