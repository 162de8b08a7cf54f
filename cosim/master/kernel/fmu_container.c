/*
 * An exported system as one FMI 2.0 co-simulation FMU: the container's FMI functions.
 *
 * `stewart-cosim export` (cosim/master/container.py) writes the system's table
 * (container_plan.c, fmu_container.h) and compiles it with this file and the master's
 * stepping kernel (stepping_kernel.c) into the container's binary. The components' FMUs lie
 * extracted under the container's resources/<component>/.
 *
 * What the container does is what cosim's master does with the same system, call for call:
 *
 *   fmi2Instantiate      loads every component's binary (resources/<component>/binaries/
 *                        <platform>/<id>.so), instantiates it (its GUID, its own resources
 *                        folder as a file URI, logging on) and sets the values the master sets
 *                        before initialization (the SSD's bindings and parameter sets, resolved
 *                        at export), one call per FMI type in the master's order;
 *   fmi2SetupExperiment  only records the tolerance and stop time (the start time must be the
 *                        system's t_0: the time grid is fixed at export);
 *   fmi2EnterInitializationMode
 *                        fmi2SetupExperiment of every component (the tolerance given to the
 *                        container, else the component's own default one; t_0; the stop time
 *                        if given), then fmi2EnterInitializationMode of every component;
 *   fmi2ExitInitializationMode
 *                        the initial exchange (outputs to inputs in data-flow order, repeated
 *                        until the bus does not change, at most one pass per component and
 *                        one more), fmi2ExitInitializationMode of every component, the outputs
 *                        read once more;
 *   fmi2DoStep(t, H)     H must be a whole multiple n of the system's step h (within 1e-6 h:
 *                        an importer's step is often t_(k+n) - t_k, an ulp off n h) and t the
 *                        container's time t_k (within 1e-6 h); then sk_run takes the n steps
 *                        k .. k+n-1 with the master's arithmetic, times t_k = (a + k b) / den
 *                        rounded once and the step h itself, so the numbers are the master's;
 *   get and set          forwarded to the component's FMU, one value per call (the container's
 *                        value reference is the index of its variable in the table);
 *   fmi2Terminate, fmi2Reset, fmi2FreeInstance
 *                        forwarded to every component; fmi2Reset sets the bound values again.
 *
 * Log messages of the components go to the importer's logger prefixed with the component's
 * name ("component plant: ..."), their '#' doubled (a "#r12#" of the component is not a value
 * reference of the container). A failed call names the component, the function, its status,
 * the time and the step. FMU states are not supported (canGetAndSetFMUstate="false").
 *
 * Written for stewart-cosim; depends on the C library and libdl.
 */
#define _POSIX_C_SOURCE 200809L

#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_container.h"
#include "stepping_kernel.h"

/* how far an importer's time or step may be from the grid, in steps */
#define CT_TIME_TOLERANCE 1e-6
/* the grid (a + k b) / den is exact in a double while |a| + |b| k < 2^53 */
#define CT_EXACT_LIMIT 9007199254740992.0

enum { ST_INSTANTIATED, ST_INITIALIZATION, ST_STEP, ST_TERMINATED, ST_FAILED };

struct Container;

typedef struct {
    struct Container *owner;
    size_t index;
    const ct_component *spec;
    void *library;
    fmi2Component instance;
    fmi2CallbackFunctions callbacks;
    int failed;                       /* the worst status a call returned (fmi2Discard and up), else 0 */
    fmi2SetupExperimentTYPE *setup_experiment;
    fmi2EnterInitializationModeTYPE *enter_initialization;
    fmi2ExitInitializationModeTYPE *exit_initialization;
    fmi2TerminateTYPE *terminate;
    fmi2ResetTYPE *reset;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetDebugLoggingTYPE *set_debug_logging;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2SetIntegerTYPE *set_integer;
    fmi2GetIntegerTYPE *get_integer;
    fmi2SetBooleanTYPE *set_boolean;
    fmi2GetBooleanTYPE *get_boolean;
    fmi2SetStringTYPE *set_string;
    fmi2GetStringTYPE *get_string;
    fmi2DoStepTYPE *do_step;
    fmi2GetBooleanStatusTYPE *get_boolean_status;
} Inner;

typedef struct Container {
    char *name;
    fmi2CallbackFunctions functions;
    int logging_on;
    int state;
    char *resources;                  /* the container's resources folder (a path) */
    Inner *inner;
    double *bus;
    sk_plan plan;
    sk_port *ports;                   /* in stepping order */
    sk_port **port_of;                /* by component index */
    int64_t k;                        /* the container's step index: its time is t_k */
    int tolerance_defined, stop_defined;
    double tolerance, stop_time;
    int discarded;                    /* index + 1 of a component whose doStep was discarded */
    char **strings;                   /* copies handed out by the last fmi2GetString */
    size_t n_strings;
} Container;

static const char *status_name(int s)
{
    static const char *names[] = {"fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending"};
    return s >= 0 && s <= 5 ? names[s] : "an unknown status";
}

static void ct_log(Container *c, fmi2Status status, const char *category, const char *fmt, ...)
{
    char text[4096];
    va_list ap;
    if (!c->functions.logger) return;
    if (status == fmi2OK && !c->logging_on) return;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    c->functions.logger(c->functions.componentEnvironment, c->name, status, category, "%s", text);
}

static const char *error_category(int status)
{
    return status == fmi2Warning ? "logStatusWarning" : status == fmi2Discard ? "logStatusDiscard"
           : status == fmi2Fatal ? "logStatusFatal" : "logStatusError";
}

/* the components' logger: their messages, named and with '#' doubled, to the importer's */
static void inner_logger(fmi2ComponentEnvironment env, fmi2String instance_name, fmi2Status status,
                         fmi2String category, fmi2String message, ...)
{
    Inner *in = (Inner *)env;
    char text[4096], escaped[8192];
    size_t j = 0;
    va_list ap;
    (void)instance_name;
    va_start(ap, message);
    vsnprintf(text, sizeof text, message ? message : "", ap);
    va_end(ap);
    for (size_t i = 0; text[i] && j + 2 < sizeof escaped; i++) {
        if (text[i] == '#') escaped[j++] = '#';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    if (!in->owner->functions.logger) return;
    in->owner->functions.logger(in->owner->functions.componentEnvironment, in->owner->name, status,
                                category ? category : "", "component %s: %s", in->spec->name, escaped);
}

static double time_of(int64_t k)
{
    return (double)(CT_SYSTEM.a + k * CT_SYSTEM.b) / (double)CT_SYSTEM.den;
}

/* a call of a component failed: say so, remember it, and return its status */
static fmi2Status failed(Container *c, Inner *in, const char *function, fmi2Status s)
{
    if (s > fmi2Warning) {
        if ((int)s > in->failed) in->failed = (int)s;
        ct_log(c, s, error_category(s), "component %s: %s returned %s at t = %.17g s (step %lld)", in->spec->name,
               function, status_name(s), time_of(c->k), (long long)c->k);
    }
    return s;
}

/* ------------------------------------------------------------------ file URIs */
static int hex_value(char ch)
{
    if (ch >= '0' && ch <= '9') return ch - '0';
    if (ch >= 'a' && ch <= 'f') return ch - 'a' + 10;
    if (ch >= 'A' && ch <= 'F') return ch - 'A' + 10;
    return -1;
}

/* the path of a file URI (file:///p, file:/p, file://localhost/p), percent-decoded; NULL if not one */
static char *path_of_uri(const char *uri)
{
    const char *p;
    char *out, *o;
    if (!uri || strncmp(uri, "file:", 5) != 0) return NULL;
    p = uri + 5;
    if (!strncmp(p, "///", 3)) p += 2;
    else if (!strncmp(p, "//localhost/", 12)) p += 11;
    else if (!strncmp(p, "//", 2)) return NULL; /* another host */
    if (*p != '/') return NULL;
    out = o = (char *)malloc(strlen(p) + 1);
    if (!out) return NULL;
    for (; *p; p++) {
        int hi, lo;
        if (*p == '%' && (hi = hex_value(p[1])) >= 0 && (lo = hex_value(p[2])) >= 0) {
            *o++ = (char)(hi * 16 + lo);
            p += 2;
        } else {
            *o++ = *p;
        }
    }
    *o = '\0';
    while (o - out > 1 && o[-1] == '/') *--o = '\0';
    return out;
}

static char *uri_of_path(const char *path)
{
    static const char hex[] = "0123456789ABCDEF";
    size_t n = strlen(path);
    char *out = (char *)malloc(3 * n + 8), *o = out;
    if (!out) return NULL;
    memcpy(o, "file://", 7);
    o += 7;
    for (const unsigned char *p = (const unsigned char *)path; *p; p++) {
        if ((*p >= 'a' && *p <= 'z') || (*p >= 'A' && *p <= 'Z') || (*p >= '0' && *p <= '9') || strchr("/-._~", *p)) {
            *o++ = (char)*p;
        } else {
            *o++ = '%';
            *o++ = hex[*p >> 4];
            *o++ = hex[*p & 15];
        }
    }
    *o = '\0';
    return out;
}

static char *join(const char *a, const char *b, const char *c, const char *d)
{
    size_t n = strlen(a) + strlen(b) + strlen(c) + strlen(d) + 1;
    char *s = (char *)malloc(n);
    if (s) snprintf(s, n, "%s%s%s%s", a, b, c, d);
    return s;
}

/* ------------------------------------------------------------------ loading the components */
static void *symbol(Container *c, Inner *in, const char *name, int *missing)
{
    void *f = dlsym(in->library, name);
    if (!f) {
        ct_log(c, fmi2Error, "logStatusError", "component %s: its binary has no function %s", in->spec->name, name);
        *missing = 1;
    }
    return f;
}

static int load(Container *c, Inner *in)
{
    const ct_component *spec = in->spec;
    char *folder = join(c->resources, "/", spec->folder, "");
    char *binaries = join(folder, "/binaries/", CT_SYSTEM.platform, "/");
    char *library = join(binaries, spec->model_identifier, CT_SYSTEM.suffix, "");
    int missing = 0;
    free(binaries);
    in->library = library ? dlopen(library, RTLD_NOW | RTLD_LOCAL) : NULL;
    if (!in->library) {
        ct_log(c, fmi2Error, "logStatusError", "component %s: cannot load %s: %s", spec->name,
               library ? library : "(out of memory)", dlerror());
        free(library);
        free(folder);
        return 0;
    }
    free(library);
#define LOOKUP(field, name) in->field = (name##TYPE *)symbol(c, in, #name, &missing)
    LOOKUP(setup_experiment, fmi2SetupExperiment);
    LOOKUP(enter_initialization, fmi2EnterInitializationMode);
    LOOKUP(exit_initialization, fmi2ExitInitializationMode);
    LOOKUP(terminate, fmi2Terminate);
    LOOKUP(reset, fmi2Reset);
    LOOKUP(free_instance, fmi2FreeInstance);
    LOOKUP(set_debug_logging, fmi2SetDebugLogging);
    LOOKUP(set_real, fmi2SetReal);
    LOOKUP(get_real, fmi2GetReal);
    LOOKUP(set_integer, fmi2SetInteger);
    LOOKUP(get_integer, fmi2GetInteger);
    LOOKUP(set_boolean, fmi2SetBoolean);
    LOOKUP(get_boolean, fmi2GetBoolean);
    LOOKUP(set_string, fmi2SetString);
    LOOKUP(get_string, fmi2GetString);
    LOOKUP(do_step, fmi2DoStep);
    LOOKUP(get_boolean_status, fmi2GetBooleanStatus);
#undef LOOKUP
    fmi2InstantiateTYPE *instantiate = (fmi2InstantiateTYPE *)symbol(c, in, "fmi2Instantiate", &missing);
    if (missing) {
        free(folder);
        return 0;
    }
    in->callbacks.logger = inner_logger;
    in->callbacks.allocateMemory = calloc;
    in->callbacks.freeMemory = free;
    in->callbacks.stepFinished = NULL;
    in->callbacks.componentEnvironment = in;
    char *resources = join(folder, "/resources", "", "");
    char *uri = resources ? uri_of_path(resources) : NULL;
    free(resources);
    free(folder);
    in->instance = uri ? instantiate(spec->name, fmi2CoSimulation, spec->guid, uri, &in->callbacks, fmi2False, fmi2True)
                       : NULL;
    free(uri);
    if (!in->instance) {
        ct_log(c, fmi2Error, "logStatusError", "component %s: fmi2Instantiate returned NULL (model %s, GUID %s)",
               spec->name, spec->model_identifier, spec->guid);
        return 0;
    }
    return 1;
}

/* the values the master sets on a component before initialization */
static fmi2Status apply_start(Container *c, Inner *in)
{
    for (size_t j = 0; j < in->spec->n_start; j++) {
        const ct_values *v = &in->spec->start[j];
        fmi2Status s;
        const char *function;
        switch (v->type) {
        case CT_REAL: s = in->set_real(in->instance, v->vr, v->n, v->reals); function = "fmi2SetReal"; break;
        case CT_INTEGER: s = in->set_integer(in->instance, v->vr, v->n, v->ints); function = "fmi2SetInteger"; break;
        case CT_BOOLEAN: s = in->set_boolean(in->instance, v->vr, v->n, v->ints); function = "fmi2SetBoolean"; break;
        default: s = in->set_string(in->instance, v->vr, v->n, (const fmi2String *)v->strings);
            function = "fmi2SetString"; break;
        }
        if (s > fmi2Warning) return failed(c, in, function, s);
    }
    return fmi2OK;
}

/* the kernel's plan over the loaded components: ports in stepping order, buffers of their own */
static int build_plan(Container *c)
{
    size_t n = CT_SYSTEM.n_components;
    c->bus = (double *)calloc(CT_SYSTEM.n_bus ? CT_SYSTEM.n_bus : 1, sizeof(double));
    c->ports = (sk_port *)calloc(n, sizeof(sk_port));
    c->port_of = (sk_port **)calloc(n, sizeof(sk_port *));
    if (!c->bus || !c->ports || !c->port_of) return 0;
    for (size_t j = 0; j < n; j++) {
        size_t i = CT_SYSTEM.step_order[j];
        const ct_component *spec = &CT_SYSTEM.components[i];
        Inner *in = &c->inner[i];
        sk_port *q = &c->ports[j];
        c->port_of[i] = q;
        q->index = (int)i;
        q->component = in->instance;
        q->set_real = (sk_set_real)(void (*)(void))in->set_real;
        q->get_real = (sk_get_real)(void (*)(void))in->get_real;
        q->do_step = (sk_do_step)(void (*)(void))in->do_step;
        q->n_in = spec->n_in;
        q->in_vr = spec->in_vr;
        q->in_src = spec->in_src;
        q->in_offset = spec->in_offset;
        q->factor = spec->factor;
        q->offset = spec->offset;
        if (spec->in_src && !(q->in_buf = (double *)calloc(spec->n_in, sizeof(double)))) return 0;
        q->n_out = spec->n_out;
        q->out_vr = spec->out_vr;
        q->out_offset = spec->out_offset;
        q->n_disc_in = spec->n_disc_in;
        q->n_disc_out = spec->n_disc_out;
        if (spec->n_disc_in) {
            q->disc_in = (sk_discrete *)calloc(spec->n_disc_in, sizeof(sk_discrete));
            if (!q->disc_in) return 0;
            for (size_t d = 0; d < spec->n_disc_in; d++) {
                const ct_discrete *e = &spec->disc_in[d];
                sk_discrete *x = &q->disc_in[d];
                x->set = (e->boolean ? (sk_set_int)(void (*)(void))in->set_boolean
                                   : (sk_set_int)(void (*)(void))in->set_integer);
                x->boolean = e->boolean;
                x->n = e->n;
                x->vr = e->vr;
                x->src = e->src;
                if (!(x->buf = (int *)calloc(e->n, sizeof(int)))) return 0;
            }
        }
        if (spec->n_disc_out) {
            q->disc_out = (sk_discrete *)calloc(spec->n_disc_out, sizeof(sk_discrete));
            if (!q->disc_out) return 0;
            for (size_t d = 0; d < spec->n_disc_out; d++) {
                const ct_discrete *e = &spec->disc_out[d];
                sk_discrete *x = &q->disc_out[d];
                x->get = (e->boolean ? (sk_get_int)(void (*)(void))in->get_boolean
                                   : (sk_get_int)(void (*)(void))in->get_integer);
                x->boolean = e->boolean;
                x->n = e->n;
                x->vr = e->vr;
                x->offset = e->offset;
                if (!(x->buf = (int *)calloc(e->n, sizeof(int)))) return 0;
            }
        }
    }
    c->plan.version = SK_VERSION;
    c->plan.jacobi = CT_SYSTEM.jacobi;
    c->plan.n_ports = n;
    c->plan.ports = c->ports;
    c->plan.bus = c->bus;
    c->plan.n_bus = CT_SYSTEM.n_bus;
    c->plan.h = CT_SYSTEM.h;
    c->plan.a = CT_SYSTEM.a;
    c->plan.b = CT_SYSTEM.b;
    c->plan.den = CT_SYSTEM.den;
    c->plan.times = NULL;
    c->plan.stride = 1;
    c->plan.record_rows = 0;
    return 1;
}

static void release(Container *c)
{
    if (c->inner) {
        for (size_t i = 0; i < CT_SYSTEM.n_components; i++) {
            Inner *in = &c->inner[i];
            if (in->instance && in->free_instance && in->failed != fmi2Fatal) in->free_instance(in->instance);
            if (in->library) dlclose(in->library);
        }
    }
    if (c->ports) {
        for (size_t j = 0; j < CT_SYSTEM.n_components; j++) {
            sk_port *q = &c->ports[j];
            free(q->in_buf);
            for (size_t d = 0; q->disc_in && d < q->n_disc_in; d++) free(q->disc_in[d].buf);
            for (size_t d = 0; q->disc_out && d < q->n_disc_out; d++) free(q->disc_out[d].buf);
            free(q->disc_in);
            free(q->disc_out);
        }
    }
    for (size_t i = 0; i < c->n_strings; i++) free(c->strings[i]);
    free(c->strings);
    free(c->ports);
    free(c->port_of);
    free(c->bus);
    free(c->inner);
    free(c->resources);
    free(c->name);
    free(c);
}

/* ------------------------------------------------------------------ the FMI 2.0 interface */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Container *c;
    (void)visible;
    if (!functions || !instanceName) return NULL;
    c = (Container *)calloc(1, sizeof(Container));
    if (!c) return NULL;
    c->functions = *functions;
    c->logging_on = loggingOn != fmi2False;
    c->name = (char *)malloc(strlen(instanceName) + 1);
    if (!c->name) { free(c); return NULL; }
    strcpy(c->name, instanceName);
    if (fmuType != fmi2CoSimulation) {
        ct_log(c, fmi2Error, "logStatusError", "%s is a co-simulation FMU only (fmi2CoSimulation), not model exchange",
               CT_SYSTEM.model_identifier);
        release(c);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, CT_SYSTEM.guid) != 0) {
        ct_log(c, fmi2Error, "logStatusError", "GUID %s is not this FMU's (%s)", fmuGUID ? fmuGUID : "(null)",
               CT_SYSTEM.guid);
        release(c);
        return NULL;
    }
    c->resources = path_of_uri(fmuResourceLocation);
    if (!c->resources) {
        ct_log(c, fmi2Error, "logStatusError", "the resource location %s is not a file URI of this machine (file:///...); "
               "the components' FMUs are under it", fmuResourceLocation ? fmuResourceLocation : "(null)");
        release(c);
        return NULL;
    }
    c->inner = (Inner *)calloc(CT_SYSTEM.n_components, sizeof(Inner));
    if (!c->inner) { release(c); return NULL; }
    for (size_t i = 0; i < CT_SYSTEM.n_components; i++) {
        c->inner[i].owner = c;
        c->inner[i].index = i;
        c->inner[i].spec = &CT_SYSTEM.components[i];
    }
    for (size_t i = 0; i < CT_SYSTEM.n_components; i++) {
        if (!load(c, &c->inner[i])) { release(c); return NULL; }
    }
    for (size_t i = 0; i < CT_SYSTEM.n_components; i++) {
        if (apply_start(c, &c->inner[i]) > fmi2Warning) { release(c); return NULL; }
    }
    if (!build_plan(c)) {
        ct_log(c, fmi2Error, "logStatusError", "out of memory");
        release(c);
        return NULL;
    }
    c->state = ST_INSTANTIATED;
    return c;
}

void fmi2FreeInstance(fmi2Component component)
{
    if (component) release((Container *)component);
}

fmi2Status fmi2SetDebugLogging(fmi2Component component, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    Container *c = (Container *)component;
    fmi2Status worst = fmi2OK;
    (void)nCategories;
    (void)categories;
    if (!c) return fmi2Error;
    c->logging_on = loggingOn != fmi2False;
    for (size_t i = 0; i < CT_SYSTEM.n_components; i++) {
        Inner *in = &c->inner[i];
        fmi2Status s = in->set_debug_logging(in->instance, loggingOn, 0, NULL); /* its own categories: all */
        if (s > worst) worst = s;
        failed(c, in, "fmi2SetDebugLogging", s);
    }
    return worst;
}

static int refuse_state(Container *c, const char *function, int allowed)
{
    static const char *names[] = {"instantiated", "initialization mode", "step mode", "terminated", "failed"};
    if (allowed & (1 << c->state)) return 0;
    ct_log(c, fmi2Error, "logStatusError", "%s is not allowed when the FMU is %s", function, names[c->state]);
    return 1;
}

#define IN_STATES(...) ct_states(__VA_ARGS__, -1)
static int ct_states(int first, ...)
{
    int mask = 0, s = first;
    va_list ap;
    va_start(ap, first);
    while (s >= 0) {
        mask |= 1 << s;
        s = va_arg(ap, int);
    }
    va_end(ap);
    return mask;
}

fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    Container *c = (Container *)component;
    if (!c || refuse_state(c, "fmi2SetupExperiment", IN_STATES(ST_INSTANTIATED))) return fmi2Error;
    if (fabs(startTime - CT_SYSTEM.start_time) > CT_TIME_TOLERANCE * CT_SYSTEM.h) {
        ct_log(c, fmi2Error, "logStatusError", "the start time %.17g s is not the system's t_0 = %.17g s: the time "
               "grid t_0 + k h (h = %.17g s) is fixed at export; export the system with the start time wanted",
               startTime, CT_SYSTEM.start_time, CT_SYSTEM.h);
        return fmi2Error;
    }
    c->tolerance_defined = toleranceDefined != fmi2False;
    c->tolerance = tolerance;
    c->stop_defined = stopTimeDefined != fmi2False;
    c->stop_time = stopTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component component)
{
    Container *c = (Container *)component;
    if (!c || refuse_state(c, "fmi2EnterInitializationMode", IN_STATES(ST_INSTANTIATED))) return fmi2Error;
    for (size_t i = 0; i < CT_SYSTEM.n_components; i++) {
        Inner *in = &c->inner[i];
        int tol_defined = c->tolerance_defined || in->spec->tolerance_defined;
        double tol = c->tolerance_defined ? c->tolerance : in->spec->tolerance_defined ? in->spec->tolerance : 0.0;
        fmi2Status s = in->setup_experiment(in->instance, tol_defined, tol, CT_SYSTEM.start_time, c->stop_defined,
                                            c->stop_defined ? c->stop_time : 0.0);
        if (s > fmi2Warning) { c->state = ST_FAILED; return failed(c, in, "fmi2SetupExperiment", s); }
    }
    for (size_t i = 0; i < CT_SYSTEM.n_components; i++) {
        Inner *in = &c->inner[i];
        fmi2Status s = in->enter_initialization(in->instance);
        if (s > fmi2Warning) { c->state = ST_FAILED; return failed(c, in, "fmi2EnterInitializationMode", s); }
    }
    c->state = ST_INITIALIZATION;
    return fmi2OK;
}

static const char *kernel_function(int code)
{
    static const char *names[] = {"?", "fmi2SetReal", "fmi2DoStep", "fmi2GetReal", "fmi2SetInteger", "fmi2SetBoolean",
                                  "fmi2GetInteger", "fmi2GetBoolean"};
    return code >= 1 && code <= 7 ? names[code] : "?";
}

/* a push or fetch of the kernel failed (code = function << 8 | status) */
static fmi2Status exchange_failed(Container *c, size_t i, int code)
{
    c->state = ST_FAILED;
    return failed(c, &c->inner[i], kernel_function(code >> 8), (fmi2Status)(code & 0xff));
}

static int same_bus(const double *x, const double *y, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        if (!(x[i] == y[i] || (isnan(x[i]) && isnan(y[i])))) return 0;
    }
    return 1;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component component)
{
    Container *c = (Container *)component;
    size_t n = CT_SYSTEM.n_components;
    int code, settled = 0;
    double *before;
    if (!c || refuse_state(c, "fmi2ExitInitializationMode", IN_STATES(ST_INITIALIZATION))) return fmi2Error;
    /* the initial exchange: outputs to inputs in data-flow order until nothing changes */
    for (size_t j = 0; j < n; j++) {
        size_t i = CT_SYSTEM.init_order[j];
        if ((code = sk_fetch(&c->plan, c->port_of[i]))) return exchange_failed(c, i, code);
    }
    before = (double *)malloc((CT_SYSTEM.n_bus ? CT_SYSTEM.n_bus : 1) * sizeof(double));
    if (!before) return fmi2Error;
    for (size_t pass = 0; pass < n + 1 && !settled; pass++) {
        memcpy(before, c->bus, CT_SYSTEM.n_bus * sizeof(double));
        for (size_t j = 0; j < n; j++) {
            size_t i = CT_SYSTEM.init_order[j];
            if ((code = sk_push(&c->plan, c->port_of[i])) || (code = sk_fetch(&c->plan, c->port_of[i]))) {
                free(before);
                return exchange_failed(c, i, code);
            }
        }
        settled = same_bus(before, c->bus, CT_SYSTEM.n_bus);
    }
    free(before);
    if (!settled)
        ct_log(c, fmi2Warning, "logStatusWarning", "the initial values did not settle after %zu exchanges (an "
               "algebraic loop in initialization mode?); continuing with the last values", n + 1);
    for (size_t i = 0; i < n; i++) {
        Inner *in = &c->inner[i];
        fmi2Status s = in->exit_initialization(in->instance);
        if (s > fmi2Warning) { c->state = ST_FAILED; return failed(c, in, "fmi2ExitInitializationMode", s); }
    }
    for (size_t j = 0; j < n; j++) {
        size_t i = CT_SYSTEM.init_order[j];
        if ((code = sk_fetch(&c->plan, c->port_of[i]))) return exchange_failed(c, i, code);
    }
    c->k = 0;
    c->state = ST_STEP;
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component component, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    Container *c = (Container *)component;
    const double h = CT_SYSTEM.h, t = time_of(c ? c->k : 0);
    double steps;
    int64_t n, reached;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!c || refuse_state(c, "fmi2DoStep", IN_STATES(ST_STEP))) return fmi2Error;
    steps = nearbyint(communicationStepSize / h);
    if (!(steps >= 1.0) || !(fabs(communicationStepSize - steps * h) <= CT_TIME_TOLERANCE * h) || steps > 1e15) {
        ct_log(c, fmi2Error, "logStatusError", "fmi2DoStep: the communication step %.17g s is not a whole multiple of "
               "the system's step h = %.17g s (within %g h); give n h, n = 1, 2, ...", communicationStepSize, h,
               CT_TIME_TOLERANCE);
        return fmi2Error;
    }
    if (!(fabs(currentCommunicationPoint - t) <= CT_TIME_TOLERANCE * h)) {
        ct_log(c, fmi2Error, "logStatusError", "fmi2DoStep: the communication point %.17g s is not this FMU's time "
               "t_%lld = %.17g s (it steps on from where it is, on the grid t_0 + k h, h = %.17g s)",
               currentCommunicationPoint, (long long)c->k, t, h);
        return fmi2Error;
    }
    n = (int64_t)steps;
    if ((double)llabs(CT_SYSTEM.a) + (double)llabs(CT_SYSTEM.b) * (double)(c->k + n) >= CT_EXACT_LIMIT) {
        ct_log(c, fmi2Error, "logStatusError", "fmi2DoStep: step %lld is past the exact time grid (t_0 + k h exact in a "
               "double for |a| + |b| k < 2^53)", (long long)(c->k + n));
        return fmi2Error;
    }
    reached = sk_run(&c->plan, c->k, c->k + n);
    c->k = reached;
    if (c->plan.fail_port >= 0) {
        Inner *in = &c->inner[c->plan.fail_port];
        fmi2Status s = (fmi2Status)c->plan.fail_status;
        const char *function = kernel_function(c->plan.fail_function);
        if ((int)s > in->failed) in->failed = (int)s;
        ct_log(c, s, error_category(s), "component %s: %s returned %s at t = %.17g s (step %lld)", in->spec->name,
               function, status_name(s), time_of(c->plan.fail_k), (long long)c->plan.fail_k);
        if (s == fmi2Discard && !strcmp(function, "fmi2DoStep")) c->discarded = (int)c->plan.fail_port + 1;
        c->state = ST_FAILED;
        return s;
    }
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component component)
{
    Container *c = (Container *)component;
    if (c) ct_log(c, fmi2Error, "logStatusError", "fmi2CancelStep: doStep is synchronous, there is nothing to cancel");
    return fmi2Error;
}

fmi2Status fmi2Terminate(fmi2Component component)
{
    Container *c = (Container *)component;
    fmi2Status worst = fmi2OK;
    if (!c || refuse_state(c, "fmi2Terminate", IN_STATES(ST_INITIALIZATION, ST_STEP, ST_FAILED))) return fmi2Error;
    for (size_t i = 0; i < CT_SYSTEM.n_components; i++) {
        Inner *in = &c->inner[i];
        if (in->failed >= fmi2Error) continue; /* after fmi2Error only fmi2FreeInstance (or fmi2Reset) */
        fmi2Status s = in->terminate(in->instance);
        if (s > worst) worst = s;
        failed(c, in, "fmi2Terminate", s);
    }
    c->state = ST_TERMINATED;
    return worst;
}

fmi2Status fmi2Reset(fmi2Component component)
{
    Container *c = (Container *)component;
    if (!c) return fmi2Error;
    for (size_t i = 0; i < CT_SYSTEM.n_components; i++) {
        Inner *in = &c->inner[i];
        if (in->failed == fmi2Fatal) {
            ct_log(c, fmi2Error, "logStatusError", "fmi2Reset: component %s ended with fmi2Fatal; free the FMU",
                   in->spec->name);
            return fmi2Error;
        }
        fmi2Status s = in->reset(in->instance);
        if (s > fmi2Warning) return failed(c, in, "fmi2Reset", s);
        in->failed = 0;
    }
    for (size_t i = 0; i < CT_SYSTEM.n_components; i++) {
        if (apply_start(c, &c->inner[i]) > fmi2Warning) return fmi2Error;
    }
    memset(c->bus, 0, CT_SYSTEM.n_bus * sizeof(double));
    c->k = 0;
    c->discarded = 0;
    c->tolerance_defined = c->stop_defined = 0;
    c->state = ST_INSTANTIATED;
    return fmi2OK;
}

/* ------------------------------------------------------------------ get and set */
static const ct_variable *variable(Container *c, fmi2ValueReference vr, int type, const char *function)
{
    static const char *types[] = {"Real", "Integer", "Boolean", "String"};
    if (vr >= CT_SYSTEM.n_variables) {
        ct_log(c, fmi2Error, "logStatusError", "%s: no variable has value reference %u", function, vr);
        return NULL;
    }
    const ct_variable *v = &CT_SYSTEM.variables[vr];
    if (v->type != type) {
        ct_log(c, fmi2Error, "logStatusError", "%s: %s (value reference %u) is a %s variable", function, v->name, vr,
               types[v->type]);
        return NULL;
    }
    return v;
}

static int refuse_set(Container *c, const ct_variable *v, const char *function)
{
    if (v->causality == CT_OUTPUT) {
        ct_log(c, fmi2Error, "logStatusError", "%s: %s is an output", function, v->name);
        return 1;
    }
    return 0;
}

#define GETTER(NAME, TYPE, CODE, FIELD)                                                                           \
    fmi2Status NAME(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, TYPE value[])             \
    {                                                                                                             \
        Container *c = (Container *)component;                                                                    \
        fmi2Status worst = fmi2OK;                                                                                \
        if (!c || (nvr && (!vr || !value))) return fmi2Error;                                                     \
        if (refuse_state(c, #NAME, IN_STATES(ST_INSTANTIATED, ST_INITIALIZATION, ST_STEP, ST_TERMINATED, ST_FAILED))) \
            return fmi2Error;                                                                                     \
        for (size_t i = 0; i < nvr; i++) {                                                                        \
            const ct_variable *v = variable(c, vr[i], CODE, #NAME);                                               \
            if (!v) return fmi2Error;                                                                             \
            Inner *in = &c->inner[v->component];                                                                  \
            fmi2Status s = in->FIELD(in->instance, &v->vr, 1, &value[i]);                                         \
            if (s > worst) worst = s;                                                                             \
            if (s > fmi2Warning) return failed(c, in, #NAME, s);                                                  \
        }                                                                                                         \
        return worst;                                                                                             \
    }

#define SETTER(NAME, TYPE, CODE, FIELD)                                                                           \
    fmi2Status NAME(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, const TYPE value[])       \
    {                                                                                                             \
        Container *c = (Container *)component;                                                                    \
        fmi2Status worst = fmi2OK;                                                                                \
        if (!c || (nvr && (!vr || !value))) return fmi2Error;                                                     \
        if (refuse_state(c, #NAME, IN_STATES(ST_INSTANTIATED, ST_INITIALIZATION, ST_STEP))) return fmi2Error;     \
        for (size_t i = 0; i < nvr; i++) {                                                                        \
            const ct_variable *v = variable(c, vr[i], CODE, #NAME);                                               \
            if (!v || refuse_set(c, v, #NAME)) return fmi2Error;                                                  \
            Inner *in = &c->inner[v->component];                                                                  \
            fmi2Status s = in->FIELD(in->instance, &v->vr, 1, &value[i]);                                         \
            if (s > worst) worst = s;                                                                             \
            if (s > fmi2Warning) return failed(c, in, #NAME, s);                                                  \
        }                                                                                                         \
        return worst;                                                                                             \
    }

GETTER(fmi2GetReal, fmi2Real, CT_REAL, get_real)
GETTER(fmi2GetInteger, fmi2Integer, CT_INTEGER, get_integer)
GETTER(fmi2GetBoolean, fmi2Boolean, CT_BOOLEAN, get_boolean)
SETTER(fmi2SetReal, fmi2Real, CT_REAL, set_real)
SETTER(fmi2SetInteger, fmi2Integer, CT_INTEGER, set_integer)
SETTER(fmi2SetBoolean, fmi2Boolean, CT_BOOLEAN, set_boolean)
SETTER(fmi2SetString, fmi2String, CT_STRING, set_string)

fmi2Status fmi2GetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    Container *c = (Container *)component;
    fmi2Status worst = fmi2OK;
    if (!c || (nvr && (!vr || !value))) return fmi2Error;
    if (refuse_state(c, "fmi2GetString", IN_STATES(ST_INSTANTIATED, ST_INITIALIZATION, ST_STEP, ST_TERMINATED,
                                                    ST_FAILED)))
        return fmi2Error;
    /* the strings handed out stay valid until the next fmi2GetString of the container */
    for (size_t i = 0; i < c->n_strings; i++) free(c->strings[i]);
    free(c->strings);
    c->n_strings = 0;
    c->strings = (char **)calloc(nvr ? nvr : 1, sizeof(char *));
    if (!c->strings) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        const ct_variable *v = variable(c, vr[i], CT_STRING, "fmi2GetString");
        fmi2String text = NULL;
        if (!v) return fmi2Error;
        Inner *in = &c->inner[v->component];
        fmi2Status s = in->get_string(in->instance, &v->vr, 1, &text);
        if (s > worst) worst = s;
        if (s > fmi2Warning) return failed(c, in, "fmi2GetString", s);
        if (!text) text = "";
        c->strings[i] = (char *)malloc(strlen(text) + 1);
        if (!c->strings[i]) return fmi2Error;
        strcpy(c->strings[i], text);
        c->n_strings = i + 1;
        value[i] = c->strings[i];
    }
    return worst;
}

/* ------------------------------------------------------------------ what the container does not offer */
static fmi2Status unsupported(fmi2Component component, const char *function, const char *why)
{
    Container *c = (Container *)component;
    if (c) ct_log(c, fmi2Error, "logStatusError", "%s is not supported: %s", function, why);
    return fmi2Error;
}

#define NO_STATES "the exported system does not get or set FMU states (canGetAndSetFMUstate=\"false\")"

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return unsupported(c, "fmi2GetFMUstate", NO_STATES); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)s; return unsupported(c, "fmi2SetFMUstate", NO_STATES); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return unsupported(c, "fmi2FreeFMUstate", NO_STATES); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n)
{
    (void)s; (void)n;
    return unsupported(c, "fmi2SerializedFMUstateSize", NO_STATES);
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
{
    (void)s; (void)b; (void)n;
    return unsupported(c, "fmi2SerializeFMUstate", NO_STATES);
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
{
    (void)s; (void)b; (void)n;
    return unsupported(c, "fmi2DeSerializeFMUstate", NO_STATES);
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[])
{
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    return unsupported(c, "fmi2GetDirectionalDerivative", "providesDirectionalDerivative=\"false\"");
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives", "canInterpolateInputs=\"false\"");
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives", "maxOutputDerivativeOrder=\"0\"");
}

/* ------------------------------------------------------------------ status */
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStatus", "doStep is synchronous (no fmi2Pending)");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s; (void)value;
    return unsupported(c, "fmi2GetIntegerStatus", "no integer status is defined");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStringStatus", "doStep is synchronous (no fmi2PendingStatus)");
}

fmi2Status fmi2GetRealStatus(fmi2Component component, const fmi2StatusKind s, fmi2Real *value)
{
    Container *c = (Container *)component;
    if (!c || !value) return fmi2Error;
    if (s != fmi2LastSuccessfulTime) return unsupported(c, "fmi2GetRealStatus", "only fmi2LastSuccessfulTime is");
    *value = time_of(c->k);
    return fmi2OK;
}

/* fmi2Terminated: true when a component's doStep was discarded and it asks to end the simulation */
fmi2Status fmi2GetBooleanStatus(fmi2Component component, const fmi2StatusKind s, fmi2Boolean *value)
{
    Container *c = (Container *)component;
    if (!c || !value) return fmi2Error;
    if (s != fmi2Terminated) return unsupported(c, "fmi2GetBooleanStatus", "only fmi2Terminated is");
    *value = fmi2False;
    if (c->discarded) {
        Inner *in = &c->inner[c->discarded - 1];
        if (in->get_boolean_status(in->instance, fmi2Terminated, value) > fmi2Warning) *value = fmi2False;
    }
    return fmi2OK;
}
