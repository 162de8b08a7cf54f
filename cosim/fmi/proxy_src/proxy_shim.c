/*
 * proxy_shim.c - an FMI 2.0 co-simulation binary that runs the real FMU in a
 * child process.
 *
 * The host loads this library in place of the FMU's binary and calls it like any
 * FMU. fmi2Instantiate starts the server (proxy_server.c) with one end of a
 * socket pair; every further call is sent to it and its answer awaited
 * (proxy_protocol.h). The FMU's log messages come back with the answer and go to
 * the host's logger in order.
 *
 * What the host is told when the child goes away: if the socket closes (the FMU
 * crashed, called exit() or was killed) or no answer arrives within the timeout
 * (the FMU hangs: the child is then killed; sending is bounded by the same
 * timeout), the call returns fmi2Fatal after a log message, category "proxy",
 * that names the instance, the process, how it ended ("died of signal 11
 * (Segmentation fault)", "exited with code 3") and the call with its simulated
 * time. Every later call returns fmi2Fatal at once, and fmi2FreeInstance only
 * releases this side's memory. The host never waits longer than the timeout and
 * never receives SIGPIPE.
 *
 * Configuration: the file cosim_proxy.conf next to this library (found with
 * dladdr), one key=value a line:
 *
 *     server=/path/to/cosim_proxy_server     the server executable
 *     library=/path/to/the/real/binary.so    the FMU's own binary
 *     resources=file:///...                  resource location for the FMU (optional:
 *                                            default the one the host passes)
 *     timeout=60                             seconds to wait for any answer
 *
 * Written for stewart-cosim (cosim/proxy.py writes the configuration); POSIX
 * (Linux, macOS).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <fcntl.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <sys/time.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "fmi2Functions.h"
#include "proxy_protocol.h"

#define CONF_NAME "cosim_proxy.conf"

typedef struct {
    int sock;
    pid_t pid;
    int dead;               /* the child is gone: every call returns fmi2Fatal */
    char *name;             /* instance name */
    char *library;          /* the real binary, for messages */
    const fmi2CallbackFunctions *cb;
    double timeout;         /* [s] */
    pbuf req, rep;
    int stepped;            /* a doStep was sent */
    double t_step, h_step;  /* its arguments */
    char **strings;         /* results of the last fmi2GetString */
    size_t n_strings;
    char *status_string;    /* result of the last fmi2GetStringStatus */
    char ended[256];        /* how the child ended */
} Proxy;

/* ------------------------------------------------------------------ helpers */
static void host_log(Proxy *p, fmi2Status status, const char *category, const char *text)
{
    if (p && p->cb && p->cb->logger)
        p->cb->logger(p->cb->componentEnvironment, p->name, status, category, "%s", text);
}

/* the shortest %g text that reads back to the same double (0.1, not 0.10000000000000001) */
static void fmt_double(char *out, size_t size, double x)
{
    for (int digits = 1; digits <= 17; digits++) {
        snprintf(out, size, "%.*g", digits, x);
        if (strtod(out, NULL) == x)
            return;
    }
}

static void sleep_ms(long ms)
{
    struct timespec ts = {ms / 1000, (ms % 1000) * 1000000L};
    nanosleep(&ts, NULL);
}

/* wait for the child to end (up to grace_ms), kill it if it does not; describes how it ended */
static void reap(Proxy *p, long grace_ms)
{
    if (p->pid <= 0)
        return;
    int st = 0;
    pid_t r = 0;
    for (long waited = 0;; waited++) {
        r = waitpid(p->pid, &st, WNOHANG);
        if (r != 0 || waited >= grace_ms)
            break;
        sleep_ms(1);
    }
    if (r == 0) {
        kill(p->pid, SIGKILL);
        r = waitpid(p->pid, &st, 0);
        if (!p->ended[0])
            snprintf(p->ended, sizeof p->ended, "did not end after its socket closed and was killed");
    }
    if (r == p->pid && !p->ended[0]) {
        if (WIFSIGNALED(st))
            snprintf(p->ended, sizeof p->ended, "died of signal %d (%s)", WTERMSIG(st), strsignal(WTERMSIG(st)));
        else if (WIFEXITED(st))
            snprintf(p->ended, sizeof p->ended, "exited with code %d", WEXITSTATUS(st));
    } else if (r < 0 && !p->ended[0]) {
        snprintf(p->ended, sizeof p->ended, "ended (its exit status is unknown: %s)", strerror(errno));
    }
    p->pid = -1;
}

static void describe_call(Proxy *p, const char *function, char *out, size_t size)
{
    char t[40], h[40];
    if (strcmp(function, "fmi2DoStep") == 0) {
        fmt_double(t, sizeof t, p->t_step);
        fmt_double(h, sizeof h, p->h_step);
        snprintf(out, size, "fmi2DoStep(currentCommunicationPoint = %s, communicationStepSize = %s)", t, h);
    } else if (p->stepped) {
        fmt_double(t, sizeof t, p->t_step + p->h_step);
        snprintf(out, size, "%s (after the step to t = %s)", function, t);
    } else {
        snprintf(out, size, "%s (before the first fmi2DoStep)", function);
    }
}

/* the child is gone (or was killed): close, reap, tell the host */
static fmi2Status lost(Proxy *p, const char *function, int timed_out)
{
    char call[256], text[1024];
    describe_call(p, function, call, sizeof call);
    if (timed_out) {
        char secs[40];
        fmt_double(secs, sizeof secs, p->timeout);
        snprintf(p->ended, sizeof p->ended, "did not answer within %s s and was killed", secs);
        kill(p->pid, SIGKILL);
    }
    close(p->sock);
    p->sock = -1;
    reap(p, 2000);
    p->dead = 1;
    snprintf(text, sizeof text,
             "the process of component '%s' (the FMU's binary %s, run out of process) %s during %s; "
             "every further call to this instance returns fmi2Fatal",
             p->name, p->library, p->ended, call);
    host_log(p, fmi2Fatal, "proxy", text);
    return fmi2Fatal;
}

static fmi2Status refuse_dead(Proxy *p, const char *function)
{
    char text[512];
    snprintf(text, sizeof text, "%s not called: the process of component '%s' %s earlier", function, p->name,
             p->ended);
    host_log(p, fmi2Fatal, "proxy", text);
    return fmi2Fatal;
}

static void begin(Proxy *p, uint32_t op) { pbuf_begin_frame(&p->req, op); }

/* send the request built in p->req, forward log frames, leave the reply's results at p->rep.pos */
static fmi2Status call(Proxy *p, const char *function)
{
    if (p->dead)
        return refuse_dead(p, function);
    pbuf_end_frame(&p->req);
    if (p->req.bad) {
        host_log(p, fmi2Error, "proxy", "out of memory building a request");
        return fmi2Error;
    }
    if (proxy_write_full(p->sock, p->req.data, p->req.len) < 0)
        return lost(p, function, errno == EAGAIN || errno == EWOULDBLOCK);
    for (;;) {
        uint32_t kind = 0;
        int r = proxy_read_frame(p->sock, &p->rep, &kind);
        if (r == 0)
            return lost(p, function, 0);
        if (r < 0)
            return lost(p, function, errno == EAGAIN || errno == EWOULDBLOCK);
        if (kind == KIND_LOG) {
            int32_t status = pbuf_get_i32(&p->rep);
            char *category = pbuf_dup_str(&p->rep);
            char *message = pbuf_dup_str(&p->rep);
            host_log(p, (fmi2Status)status, category ? category : "", message ? message : "");
            free(category);
            free(message);
            continue;
        }
        if (kind == KIND_REPLY && p->rep.len >= 4)
            return (fmi2Status)pbuf_get_i32(&p->rep);
        snprintf(p->ended, sizeof p->ended, "sent an unreadable answer (frame kind %u) and was killed",
                 (unsigned)kind);
        kill(p->pid, SIGKILL);
        return lost(p, function, 0);
    }
}

/* ------------------------------------------------------------------ configuration and start-up */
typedef struct {
    char server[4096], library[4096], resources[4096];
    double timeout;
} Conf;

static int read_conf(Conf *c, char *err, size_t errsize)
{
    Dl_info info;
    memset(c, 0, sizeof *c);
    c->timeout = 60.0;
    if (!dladdr((void *)&read_conf, &info) || !info.dli_fname) {
        snprintf(err, errsize, "cannot find the proxy library's own path (dladdr)");
        return 0;
    }
    char path[4096];
    snprintf(path, sizeof path, "%s", info.dli_fname);
    char *slash = strrchr(path, '/');
    if (slash)
        slash[1] = 0;
    else
        path[0] = 0;
    strncat(path, CONF_NAME, sizeof path - strlen(path) - 1);
    FILE *f = fopen(path, "r");
    if (!f) {
        snprintf(err, errsize, "cannot read %s: %s", path, strerror(errno));
        return 0;
    }
    char line[4200];
    while (fgets(line, sizeof line, f)) {
        line[strcspn(line, "\r\n")] = 0;
        char *eq = strchr(line, '=');
        if (!eq || line[0] == '#')
            continue;
        *eq = 0;
        const char *v = eq + 1;
        if (strcmp(line, "server") == 0)
            snprintf(c->server, sizeof c->server, "%s", v);
        else if (strcmp(line, "library") == 0)
            snprintf(c->library, sizeof c->library, "%s", v);
        else if (strcmp(line, "resources") == 0)
            snprintf(c->resources, sizeof c->resources, "%s", v);
        else if (strcmp(line, "timeout") == 0)
            c->timeout = strtod(v, NULL);
    }
    fclose(f);
    if (!c->server[0] || !c->library[0]) {
        snprintf(err, errsize, "%s names no server or no library", path);
        return 0;
    }
    if (!(c->timeout > 0.0))
        c->timeout = 60.0;
    return 1;
}

static int start_server(Proxy *p, const Conf *c, char *err, size_t errsize)
{
    int sv[2];
    if (access(c->server, X_OK) != 0) {
        snprintf(err, errsize, "the proxy server %s cannot be run: %s", c->server, strerror(errno));
        return 0;
    }
#ifdef SOCK_CLOEXEC /* atomic: no other thread of the host can fork between creating and marking */
    int type = SOCK_STREAM | SOCK_CLOEXEC;
#else
    int type = SOCK_STREAM;
#endif
    if (socketpair(AF_UNIX, type, 0, sv) != 0) {
        snprintf(err, errsize, "socketpair failed: %s", strerror(errno));
        return 0;
    }
    /* close-on-exec on both ends: other children of the host never hold them, so the
     * child's end closes exactly when the child ends */
    fcntl(sv[0], F_SETFD, FD_CLOEXEC);
    fcntl(sv[1], F_SETFD, FD_CLOEXEC);
    char *argv[] = {(char *)c->server, (char *)"3", (char *)c->library, NULL};
    pid_t pid = fork();
    if (pid < 0) {
        snprintf(err, errsize, "fork failed: %s", strerror(errno));
        close(sv[0]);
        close(sv[1]);
        return 0;
    }
    if (pid == 0) { /* child: only async-signal-safe calls until exec */
        if (sv[1] == 3)
            fcntl(3, F_SETFD, 0);
        else if (dup2(sv[1], 3) < 0)
            _exit(126);
        execv(c->server, argv);
        _exit(127);
    }
    close(sv[1]);
    struct timeval tv;
    tv.tv_sec = (time_t)c->timeout;
    tv.tv_usec = (suseconds_t)((c->timeout - (double)tv.tv_sec) * 1e6);
    setsockopt(sv[0], SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    setsockopt(sv[0], SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv); /* a large request to a hung child */
#ifdef SO_NOSIGPIPE
    {
        int one = 1;
        setsockopt(sv[0], SOL_SOCKET, SO_NOSIGPIPE, &one, sizeof one);
    }
#endif
    p->sock = sv[0];
    p->pid = pid;
    return 1;
}

static void free_proxy(Proxy *p)
{
    if (!p)
        return;
    for (size_t i = 0; i < p->n_strings; i++)
        free(p->strings[i]);
    free(p->strings);
    free(p->status_string);
    free(p->req.data);
    free(p->rep.data);
    free(p->name);
    free(p->library);
    free(p);
}

/* ------------------------------------------------------------------ the FMI functions */
FMI2_Export const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
FMI2_Export const char *fmi2GetVersion(void) { return fmi2Version; }

FMI2_Export fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                          fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Proxy *p = (Proxy *)calloc(1, sizeof *p);
    Conf conf;
    char err[4400];
    if (!p)
        return NULL;
    p->sock = -1;
    p->pid = -1;
    p->cb = functions;
    p->name = strdup(instanceName ? instanceName : "?");
    if (!read_conf(&conf, err, sizeof err) || !start_server(p, &conf, err, sizeof err)) {
        char text[4600];
        snprintf(text, sizeof text, "component '%s' cannot be run out of process: %s", p->name, err);
        host_log(p, fmi2Fatal, "proxy", text);
        free_proxy(p);
        return NULL;
    }
    p->library = strdup(conf.library);
    p->timeout = conf.timeout;
    begin(p, OP_INSTANTIATE);
    pbuf_i32(&p->req, (int32_t)fmuType);
    pbuf_i32(&p->req, visible);
    pbuf_i32(&p->req, loggingOn);
    pbuf_str(&p->req, instanceName);
    pbuf_str(&p->req, fmuGUID);
    pbuf_str(&p->req, conf.resources[0] ? conf.resources : fmuResourceLocation);
    fmi2Status s = call(p, "fmi2Instantiate");
    if (s > fmi2Warning) {
        if (!p->dead) { /* the FMU refused: end the server politely */
            begin(p, OP_FREE_INSTANCE);
            call(p, "fmi2FreeInstance");
            if (p->sock >= 0)
                close(p->sock);
            reap(p, (long)(p->timeout * 1000));
        }
        free_proxy(p);
        return NULL;
    }
    return (fmi2Component)p;
}

FMI2_Export void fmi2FreeInstance(fmi2Component c)
{
    Proxy *p = (Proxy *)c;
    if (!p)
        return;
    if (!p->dead) {
        begin(p, OP_FREE_INSTANCE);
        fmi2Status s = call(p, "fmi2FreeInstance");
        (void)s;
    }
    if (p->sock >= 0) {
        close(p->sock);
        p->sock = -1;
    }
    reap(p, (long)(p->timeout * 1000));
    free_proxy(p);
}

#define PROXY_OR_ERROR(c)      \
    Proxy *p = (Proxy *)(c);   \
    if (!p)                    \
        return fmi2Error

FMI2_Export fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                                           const fmi2String categories[])
{
    PROXY_OR_ERROR(c);
    begin(p, OP_SET_DEBUG_LOGGING);
    pbuf_i32(&p->req, loggingOn);
    pbuf_u32(&p->req, (uint32_t)nCategories);
    for (size_t i = 0; i < nCategories; i++)
        pbuf_str(&p->req, categories[i]);
    return call(p, "fmi2SetDebugLogging");
}

FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                           fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    PROXY_OR_ERROR(c);
    begin(p, OP_SETUP_EXPERIMENT);
    pbuf_i32(&p->req, toleranceDefined);
    pbuf_f64(&p->req, tolerance);
    pbuf_f64(&p->req, startTime);
    pbuf_i32(&p->req, stopTimeDefined);
    pbuf_f64(&p->req, stopTime);
    return call(p, "fmi2SetupExperiment");
}

static fmi2Status simple(fmi2Component c, uint32_t op, const char *function)
{
    PROXY_OR_ERROR(c);
    begin(p, op);
    return call(p, function);
}

FMI2_Export fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    return simple(c, OP_ENTER_INITIALIZATION_MODE, "fmi2EnterInitializationMode");
}

FMI2_Export fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    return simple(c, OP_EXIT_INITIALIZATION_MODE, "fmi2ExitInitializationMode");
}

FMI2_Export fmi2Status fmi2Terminate(fmi2Component c) { return simple(c, OP_TERMINATE, "fmi2Terminate"); }
FMI2_Export fmi2Status fmi2Reset(fmi2Component c)
{
    PROXY_OR_ERROR(c);
    p->stepped = 0;
    return simple(c, OP_RESET, "fmi2Reset");
}
FMI2_Export fmi2Status fmi2CancelStep(fmi2Component c) { return simple(c, OP_CANCEL_STEP, "fmi2CancelStep"); }

/* get Real/Integer/Boolean: the values come back as raw bytes of the same size */
static fmi2Status get_numbers(fmi2Component c, uint32_t op, const char *function, const fmi2ValueReference vr[],
                              size_t nvr, void *values, size_t size)
{
    PROXY_OR_ERROR(c);
    begin(p, op);
    pbuf_u32(&p->req, (uint32_t)nvr);
    pbuf_put(&p->req, vr, nvr * sizeof *vr);
    fmi2Status s = call(p, function);
    if (!p->dead)
        pbuf_get_array(&p->rep, values, nvr, size);
    return s;
}

static fmi2Status set_numbers(fmi2Component c, uint32_t op, const char *function, const fmi2ValueReference vr[],
                              size_t nvr, const void *values, size_t size)
{
    PROXY_OR_ERROR(c);
    begin(p, op);
    pbuf_u32(&p->req, (uint32_t)nvr);
    pbuf_put(&p->req, vr, nvr * sizeof *vr);
    pbuf_put(&p->req, values, nvr * size);
    return call(p, function);
}

FMI2_Export fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    return get_numbers(c, OP_GET_REAL, "fmi2GetReal", vr, nvr, value, sizeof *value);
}

FMI2_Export fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      fmi2Integer value[])
{
    return get_numbers(c, OP_GET_INTEGER, "fmi2GetInteger", vr, nvr, value, sizeof *value);
}

FMI2_Export fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      fmi2Boolean value[])
{
    return get_numbers(c, OP_GET_BOOLEAN, "fmi2GetBoolean", vr, nvr, value, sizeof *value);
}

FMI2_Export fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                   const fmi2Real value[])
{
    return set_numbers(c, OP_SET_REAL, "fmi2SetReal", vr, nvr, value, sizeof *value);
}

FMI2_Export fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Integer value[])
{
    return set_numbers(c, OP_SET_INTEGER, "fmi2SetInteger", vr, nvr, value, sizeof *value);
}

FMI2_Export fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Boolean value[])
{
    return set_numbers(c, OP_SET_BOOLEAN, "fmi2SetBoolean", vr, nvr, value, sizeof *value);
}

FMI2_Export fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                     fmi2String value[])
{
    PROXY_OR_ERROR(c);
    begin(p, OP_GET_STRING);
    pbuf_u32(&p->req, (uint32_t)nvr);
    pbuf_put(&p->req, vr, nvr * sizeof *vr);
    fmi2Status s = call(p, "fmi2GetString");
    if (p->dead)
        return s;
    /* the strings stay valid until the next fmi2GetString of this instance */
    for (size_t i = 0; i < p->n_strings; i++)
        free(p->strings[i]);
    free(p->strings);
    p->strings = (char **)calloc(nvr ? nvr : 1, sizeof(char *));
    p->n_strings = p->strings ? nvr : 0;
    for (size_t i = 0; i < p->n_strings; i++) {
        p->strings[i] = pbuf_dup_str(&p->rep);
        value[i] = p->strings[i];
    }
    return s;
}

FMI2_Export fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                     const fmi2String value[])
{
    PROXY_OR_ERROR(c);
    begin(p, OP_SET_STRING);
    pbuf_u32(&p->req, (uint32_t)nvr);
    pbuf_put(&p->req, vr, nvr * sizeof *vr);
    for (size_t i = 0; i < nvr; i++)
        pbuf_str(&p->req, value[i]);
    return call(p, "fmi2SetString");
}

/* FMU states: the child's pointer, carried here as an opaque handle */
FMI2_Export fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    PROXY_OR_ERROR(c);
    begin(p, OP_GET_FMU_STATE);
    pbuf_u64(&p->req, (uint64_t)(uintptr_t)*FMUstate);
    fmi2Status s = call(p, "fmi2GetFMUstate");
    if (!p->dead)
        *FMUstate = (fmi2FMUstate)(uintptr_t)pbuf_get_u64(&p->rep);
    return s;
}

FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    PROXY_OR_ERROR(c);
    begin(p, OP_SET_FMU_STATE);
    pbuf_u64(&p->req, (uint64_t)(uintptr_t)FMUstate);
    return call(p, "fmi2SetFMUstate");
}

FMI2_Export fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    PROXY_OR_ERROR(c);
    begin(p, OP_FREE_FMU_STATE);
    pbuf_u64(&p->req, (uint64_t)(uintptr_t)*FMUstate);
    fmi2Status s = call(p, "fmi2FreeFMUstate");
    if (s <= fmi2Warning)
        *FMUstate = NULL;
    return s;
}

FMI2_Export fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    PROXY_OR_ERROR(c);
    begin(p, OP_SERIALIZED_FMU_STATE_SIZE);
    pbuf_u64(&p->req, (uint64_t)(uintptr_t)FMUstate);
    fmi2Status s = call(p, "fmi2SerializedFMUstateSize");
    if (!p->dead)
        *size = (size_t)pbuf_get_u64(&p->rep);
    return s;
}

FMI2_Export fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                             size_t size)
{
    PROXY_OR_ERROR(c);
    begin(p, OP_SERIALIZE_FMU_STATE);
    pbuf_u64(&p->req, (uint64_t)(uintptr_t)FMUstate);
    pbuf_u64(&p->req, (uint64_t)size);
    fmi2Status s = call(p, "fmi2SerializeFMUstate");
    if (!p->dead)
        pbuf_get_array(&p->rep, serializedState, size, 1);
    return s;
}

FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                               fmi2FMUstate *FMUstate)
{
    PROXY_OR_ERROR(c);
    begin(p, OP_DESERIALIZE_FMU_STATE);
    pbuf_u64(&p->req, (uint64_t)size);
    pbuf_put(&p->req, serializedState, size);
    fmi2Status s = call(p, "fmi2DeSerializeFMUstate");
    if (!p->dead)
        *FMUstate = (fmi2FMUstate)(uintptr_t)pbuf_get_u64(&p->rep);
    return s;
}

FMI2_Export fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                                    size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                                    size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    PROXY_OR_ERROR(c);
    begin(p, OP_GET_DIRECTIONAL_DERIVATIVE);
    pbuf_u32(&p->req, (uint32_t)nUnknown);
    pbuf_put(&p->req, vUnknown_ref, nUnknown * sizeof *vUnknown_ref);
    pbuf_u32(&p->req, (uint32_t)nKnown);
    pbuf_put(&p->req, vKnown_ref, nKnown * sizeof *vKnown_ref);
    pbuf_put(&p->req, dvKnown, nKnown * sizeof *dvKnown);
    fmi2Status s = call(p, "fmi2GetDirectionalDerivative");
    if (!p->dead)
        pbuf_get_array(&p->rep, dvUnknown, nUnknown, sizeof *dvUnknown);
    return s;
}

FMI2_Export fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                   const fmi2Integer order[], const fmi2Real value[])
{
    PROXY_OR_ERROR(c);
    begin(p, OP_SET_REAL_INPUT_DERIVATIVES);
    pbuf_u32(&p->req, (uint32_t)nvr);
    pbuf_put(&p->req, vr, nvr * sizeof *vr);
    pbuf_put(&p->req, order, nvr * sizeof *order);
    pbuf_put(&p->req, value, nvr * sizeof *value);
    return call(p, "fmi2SetRealInputDerivatives");
}

FMI2_Export fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                    const fmi2Integer order[], fmi2Real value[])
{
    PROXY_OR_ERROR(c);
    begin(p, OP_GET_REAL_OUTPUT_DERIVATIVES);
    pbuf_u32(&p->req, (uint32_t)nvr);
    pbuf_put(&p->req, vr, nvr * sizeof *vr);
    pbuf_put(&p->req, order, nvr * sizeof *order);
    fmi2Status s = call(p, "fmi2GetRealOutputDerivatives");
    if (!p->dead)
        pbuf_get_array(&p->rep, value, nvr, sizeof *value);
    return s;
}

FMI2_Export fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                                  fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    PROXY_OR_ERROR(c);
    p->stepped = 1;
    p->t_step = currentCommunicationPoint;
    p->h_step = communicationStepSize;
    begin(p, OP_DO_STEP);
    pbuf_f64(&p->req, currentCommunicationPoint);
    pbuf_f64(&p->req, communicationStepSize);
    pbuf_i32(&p->req, noSetFMUStatePriorToCurrentPoint);
    return call(p, "fmi2DoStep");
}

/* fmi2GetStatus, fmi2GetRealStatus, ...: the kind out, the value back (kept as it was if the server died) */
#define STATUS_GETTER(NAME, OP, TYPE, READ)                                          \
    FMI2_Export fmi2Status NAME(fmi2Component c, const fmi2StatusKind s, TYPE *value) \
    {                                                                                \
        PROXY_OR_ERROR(c);                                                           \
        begin(p, OP);                                                                \
        pbuf_i32(&p->req, (int32_t)s);                                               \
        fmi2Status r = call(p, #NAME);                                               \
        if (!p->dead)                                                                \
            *value = (TYPE)READ(&p->rep);                                            \
        return r;                                                                    \
    }
STATUS_GETTER(fmi2GetStatus, OP_GET_STATUS, fmi2Status, pbuf_get_i32)
STATUS_GETTER(fmi2GetRealStatus, OP_GET_REAL_STATUS, fmi2Real, pbuf_get_f64)
STATUS_GETTER(fmi2GetIntegerStatus, OP_GET_INTEGER_STATUS, fmi2Integer, pbuf_get_i32)
STATUS_GETTER(fmi2GetBooleanStatus, OP_GET_BOOLEAN_STATUS, fmi2Boolean, pbuf_get_i32)
#undef STATUS_GETTER

FMI2_Export fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    PROXY_OR_ERROR(c);
    begin(p, OP_GET_STRING_STATUS);
    pbuf_i32(&p->req, (int32_t)s);
    fmi2Status r = call(p, "fmi2GetStringStatus");
    if (!p->dead) {
        free(p->status_string);
        p->status_string = pbuf_dup_str(&p->rep);
        *value = p->status_string;
    }
    return r;
}
