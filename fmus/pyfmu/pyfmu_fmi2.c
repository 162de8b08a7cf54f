/*
 * pyfmu_fmi2.c - the FMI 2.0 co-simulation binary of stewart-cosim's Python FMUs.
 *
 * An FMU built by `stewart-cosim build` is a pythonfmu slave (a Python class derived
 * from pythonfmu's Fmi2Slave, its modules under resources/) with THIS library as its
 * binaries/<platform>/<modelIdentifier>.so, in place of pythonfmu's own binary.
 * It implements every FMI 2.0 co-simulation function by calling the slave's Python
 * methods (the protocol of pythonfmu's Fmi2Slave: do_step, get_real, set_real, ...).
 *
 * What it does that pythonfmu 0.7.0's binary does not:
 *
 * - It loads in any process. The library links to libc and libdl only and leaves no
 *   symbol to the host: every Python C-API function is looked up at run time
 *   (dlsym), from the host process when it already runs Python (fmpy, a Python
 *   master), else from the libpython named in resources/pyfmu.cfg, which
 *   `stewart-cosim build` records from the building interpreter. The environment
 *   variable STEWART_COSIM_PYTHON (a Python executable) overrides that record.
 * - In a process without Python it starts the interpreter itself (the recorded
 *   executable as program name, so that a venv is found as `python` finds it; the
 *   host's PYTHON* variables and the user site directory ignored; no signal
 *   handlers), releases the GIL, and NEVER finalizes it: no exit-time or unload-time
 *   destructor of this library touches Python or the heap. (pythonfmu 0.7.0 keeps its
 *   interpreter guard in a static std::shared_ptr that is destroyed twice at exit or
 *   dlclose: once by its C++ static destructor, once by the library destructor
 *   finalizePythonInterpreter() that assigns nullptr to the destroyed object; the
 *   second release writes into freed memory, and the libraries torn down after it
 *   abort on the corrupted heap.)
 * - It uses only Python's stable ABI (no struct layouts, no macros that touch object
 *   internals), so one build serves any CPython 3.8 or newer; tested with 3.11.
 * - It keeps the FMI 2.0 state machine: calls out of order, a non-positive step, a
 *   communication point other than the FMU's time, unknown value references are
 *   refused with fmi2Error and a log message that names the call; a Python exception
 *   is fmi2Error (not fmi2Fatal) with the exception's type and text; do_step
 *   returning False is fmi2Discard, with fmi2LastSuccessfulTime available.
 * - Real values of slaves that offer it (stewart_slavekit.ArraySlave:
 *   `_pyfmu_real_access`) are read and written in place, without entering Python:
 *   getReal in step mode and setReal of inputs cost no interpreter call.
 *
 * What it shares with the native FMUs' layer (state machine refusals, logging, the doStep
 * checks, status inquiries and the unsupported functions) is in fmus/common/fmi2_base.c.
 *
 * Build (done by `stewart-cosim build`, cosim/build.py):
 *   cc -O2 -std=c99 -fPIC -shared -fvisibility=hidden -I<fmpy>/c-code -I../common \
 *      pyfmu_fmi2.c ../common/fmi2_base.c -o <modelIdentifier>.so -ldl -lpthread
 * The FMI 2.0 headers are the standard's, as fmpy ships them (fmpy/c-code).
 * Windows: the dynamic-loading calls are POSIX (dlopen, dlsym, popen); a Windows
 * build needs LoadLibrary/GetProcAddress in their place and is not provided.
 */
#define _POSIX_C_SOURCE 200809L
#define _DEFAULT_SOURCE

#include <dlfcn.h>
#include <limits.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <wchar.h>

#include "fmi2Functions.h"
#include "fmi2_base.h"

/* ------------------------------------------------------------------ Python, by hand
 * Opaque types and the stable-ABI functions we call, resolved at run time. */
typedef struct _object PyObject;
typedef intptr_t Py_ssize_t_;
typedef int PyGILState_STATE_;

#define PY_FUNCTIONS(X)                                                                  \
    X(int, Py_IsInitialized, (void))                                                     \
    X(void, Py_InitializeEx, (int))                                                      \
    X(void, Py_SetProgramName, (const wchar_t *))                                        \
    X(wchar_t *, Py_DecodeLocale, (const char *, size_t *))                              \
    X(const char *, Py_GetVersion, (void))                                               \
    X(void *, PyEval_SaveThread, (void))                                                 \
    X(PyGILState_STATE_, PyGILState_Ensure, (void))                                      \
    X(void, PyGILState_Release, (PyGILState_STATE_))                                     \
    X(void, Py_IncRef, (PyObject *))                                                     \
    X(void, Py_DecRef, (PyObject *))                                                     \
    X(PyObject *, PyImport_ImportModule, (const char *))                                 \
    X(PyObject *, PyObject_GetAttrString, (PyObject *, const char *))                    \
    X(int, PyObject_HasAttrString, (PyObject *, const char *))                           \
    X(PyObject *, PyObject_Call, (PyObject *, PyObject *, PyObject *))                   \
    X(PyObject *, PyObject_CallObject, (PyObject *, PyObject *))                         \
    X(PyObject *, PyObject_Str, (PyObject *))                                            \
    X(int, PyObject_IsTrue, (PyObject *))                                                \
    X(PyObject *, PyTuple_New, (Py_ssize_t_))                                            \
    X(int, PyTuple_SetItem, (PyObject *, Py_ssize_t_, PyObject *))                       \
    X(PyObject *, PyTuple_GetItem, (PyObject *, Py_ssize_t_))                            \
    X(Py_ssize_t_, PyTuple_Size, (PyObject *))                                           \
    X(PyObject *, PyList_New, (Py_ssize_t_))                                             \
    X(int, PyList_SetItem, (PyObject *, Py_ssize_t_, PyObject *))                        \
    X(PyObject *, PyList_GetItem, (PyObject *, Py_ssize_t_))                             \
    X(Py_ssize_t_, PyList_Size, (PyObject *))                                            \
    X(int, PyList_Insert, (PyObject *, Py_ssize_t_, PyObject *))                         \
    X(int, PyList_SetSlice, (PyObject *, Py_ssize_t_, Py_ssize_t_, PyObject *))          \
    X(int, PySequence_Contains, (PyObject *, PyObject *))                                \
    X(PyObject *, PySequence_Fast, (PyObject *, const char *))                           \
    X(PyObject *, PySequence_GetItem, (PyObject *, Py_ssize_t_))                         \
    X(Py_ssize_t_, PySequence_Size, (PyObject *))                                        \
    X(PyObject *, PyDict_New, (void))                                                    \
    X(int, PyDict_SetItemString, (PyObject *, const char *, PyObject *))                 \
    X(PyObject *, PyLong_FromLong, (long))                                               \
    X(PyObject *, PyLong_FromUnsignedLong, (unsigned long))                              \
    X(long, PyLong_AsLong, (PyObject *))                                                 \
    X(void *, PyLong_AsVoidPtr, (PyObject *))                                            \
    X(PyObject *, PyFloat_FromDouble, (double))                                          \
    X(double, PyFloat_AsDouble, (PyObject *))                                            \
    X(PyObject *, PyBool_FromLong, (long))                                               \
    X(PyObject *, PyUnicode_FromString, (const char *))                                  \
    X(PyObject *, PyUnicode_AsUTF8String, (PyObject *))                                  \
    X(PyObject *, PyBytes_FromStringAndSize, (const char *, Py_ssize_t_))                \
    X(char *, PyBytes_AsString, (PyObject *))                                            \
    X(Py_ssize_t_, PyBytes_Size, (PyObject *))                                           \
    X(int, PySys_SetObject, (const char *, PyObject *))                                  \
    X(int, PyRun_SimpleString, (const char *))                                           \
    X(PyObject *, PySys_GetObject, (const char *))                                       \
    X(PyObject *, PyErr_Occurred, (void))                                                \
    X(void, PyErr_Fetch, (PyObject **, PyObject **, PyObject **))                        \
    X(void, PyErr_Clear, (void))

#define DECLARE(ret, name, args) ret(*name) args;
static struct {
    PY_FUNCTIONS(DECLARE)
    int *Py_IgnoreEnvironmentFlag;
    int *Py_NoUserSiteDirectory;
    int (*Py_IsFinalizing)(void); /* optional: Py_IsFinalizing (3.13) or _Py_IsFinalizing */
    int ready;
} py;
#undef DECLARE

static pthread_mutex_t py_lock = PTHREAD_MUTEX_INITIALIZER;
/* The program name given to Py_SetProgramName: the interpreter is never finalized and the
 * C API asks for storage that lives as long as it does. volatile: the store is kept (a
 * static that is only written is otherwise dropped at -O2, and the block looks lost to a
 * leak checker). */
static wchar_t *volatile program_name = NULL;

/* ------------------------------------------------------------------ instance */

typedef struct {
    Fmi2Base b;         /* name, callbacks, logging, FMI state, time (fmi2_base.h); first member */
    char *resources;    /* resources folder (a path) */
    char *module;       /* slave module and class, from pyfmu.cfg */
    char *klass;
    int visible;
    double start, stop, tolerance;
    int stop_defined, tolerance_defined;
    PyObject *inst;     /* the slave instance and its methods */
    PyObject *log_queue;
    PyObject *m_do_step, *m_get_real, *m_set_real;
    /* in-place Real access (ArraySlave): values[pos[vr]], inputs settable in place */
    PyObject *values_obj;
    double *values;
    long nvalues;
    long *pos;          /* vr -> position, -1: not Real */
    unsigned char *fast_set;
    unsigned char *fixed; /* vr -> a fixed parameter (settable only before leaving initialization mode) */
    PyObject *names;    /* vr -> variable name (for messages) */
    unsigned long nvr;
    PyObject *strings;  /* keeps fmi2GetString results alive until the next call */
} Instance;

typedef struct {         /* an fmi2FMUstate */
    PyObject *py;
    double time;
    Fmi2Mode mode;
} State;

#define LOG_ERROR(c, ...) FMI2_ERROR(c, __VA_ARGS__)

/* ------------------------------------------------------------------ small helpers */
static char *dupstr(const char *s)
{
    size_t n = strlen(s) + 1;
    char *d = malloc(n);
    if (d) memcpy(d, s, n);
    return d;
}

static void trim(char *s)
{
    char *e = s + strlen(s);
    while (e > s && (e[-1] == '\n' || e[-1] == '\r' || e[-1] == ' ' || e[-1] == '\t')) *--e = 0;
    char *b = s;
    while (*b == ' ' || *b == '\t') b++;
    if (b != s) memmove(s, b, strlen(b) + 1);
}

/* Value of `key = value` in a pyfmu.cfg-style text (lines; '#' comments), copied to out. */
static int cfg_value(const char *text, const char *key, char *out, size_t n)
{
    size_t klen = strlen(key);
    const char *line = text;
    while (line && *line) {
        const char *end = strchr(line, '\n');
        size_t len = end ? (size_t)(end - line) : strlen(line);
        const char *p = line;
        while (*p == ' ' || *p == '\t') p++;
        if (*p != '#' && strncmp(p, key, klen) == 0) {
            const char *q = p + klen;
            while (*q == ' ' || *q == '\t') q++;
            if (*q == '=') {
                q++;
                size_t vlen = len - (size_t)(q - line);
                if (vlen >= n) vlen = n - 1;
                memcpy(out, q, vlen);
                out[vlen] = 0;
                trim(out);
                return 1;
            }
        }
        line = end ? end + 1 : NULL;
    }
    return 0;
}

static char *read_file(const char *path)
{
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    size_t cap = 4096, len = 0;
    char *buf = malloc(cap);
    size_t k;
    while (buf && (k = fread(buf + len, 1, cap - len - 1, f)) > 0) {
        len += k;
        if (cap - len < 2) {
            char *nb = realloc(buf, cap *= 2);
            if (!nb) { free(buf); buf = NULL; }
            else buf = nb;
        }
    }
    fclose(f);
    if (buf) buf[len] = 0;
    return buf;
}

/* file:///a%20b/resources or file:/a/resources -> /a b/resources */
static char *uri_to_path(const char *uri)
{
    const char *p = uri;
    if (strncmp(p, "file://", 7) == 0) {
        p += 7;
        if (strncmp(p, "localhost/", 10) == 0) p += 9;
    } else if (strncmp(p, "file:", 5) == 0) {
        p += 5;
    }
    char *out = malloc(strlen(p) + 1), *o = out;
    if (!out) return NULL;
    for (; *p; p++) {
        if (*p == '%' && p[1] && p[2]) {
            char hex[3] = {p[1], p[2], 0};
            *o++ = (char)strtol(hex, NULL, 16);
            p += 2;
        } else {
            *o++ = *p;
        }
    }
    *o = 0;
    size_t n = strlen(out);
    while (n > 1 && out[n - 1] == '/') out[--n] = 0;
    return out;
}

/* ------------------------------------------------------------------ the interpreter */
static int resolve(void *lib, char *err, size_t n)
{
#define RESOLVE(ret, name, args)                                                         \
    *(void **)(&py.name) = dlsym(lib, #name);                                            \
    if (!py.name) { snprintf(err, n, "Python C-API function %s not found", #name); return 0; }
    PY_FUNCTIONS(RESOLVE)
#undef RESOLVE
    py.Py_IgnoreEnvironmentFlag = (int *)dlsym(lib, "Py_IgnoreEnvironmentFlag");
    py.Py_NoUserSiteDirectory = (int *)dlsym(lib, "Py_NoUserSiteDirectory");
    *(void **)(&py.Py_IsFinalizing) = dlsym(lib, "Py_IsFinalizing");
    if (!py.Py_IsFinalizing) *(void **)(&py.Py_IsFinalizing) = dlsym(lib, "_Py_IsFinalizing");
    return 1;
}

/* Run `python -I probe.py` (STEWART_COSIM_PYTHON) and keep its key = value lines. */
static char *probe_python(const char *exe, const char *resources, char *err, size_t n)
{
    char cmd[3 * PATH_MAX];
    snprintf(cmd, sizeof cmd, "'%s' -I '%s/pyfmu_probe.py' 2>&1", exe, resources);
    FILE *p = popen(cmd, "r");
    if (!p) { snprintf(err, n, "cannot run %s", exe); return NULL; }
    size_t cap = 8192, len = 0, k;
    char *buf = malloc(cap);
    while (buf && len < cap - 1 && (k = fread(buf + len, 1, cap - 1 - len, p)) > 0) len += k;
    int rc = pclose(p);
    if (buf) buf[len] = 0;
    if (rc != 0 || !buf) {
        snprintf(err, n, "STEWART_COSIM_PYTHON=%s could not describe itself (exit status %d): %.300s", exe, rc,
                 buf ? buf : "");
        free(buf);
        return NULL;
    }
    return buf;
}

/* Make the Python C API usable: the host's interpreter, or one we start. */
static int ensure_python(const char *cfg, const char *resources, char *err, size_t n)
{
    int ok = 0;
    pthread_mutex_lock(&py_lock);
    if (py.ready) { ok = 1; goto done; }

    /* 1. a Python host (or an FMU before us) has an interpreter running */
    int (*is_init)(void);
    *(void **)(&is_init) = dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (is_init && is_init()) {
        if (!resolve(RTLD_DEFAULT, err, n)) goto done;
        py.ready = ok = 1;
        goto done;
    }

    /* 2. no interpreter: load the recorded (or the overriding) Python and start it */
    char exe[PATH_MAX] = "", lib[PATH_MAX] = "", version[64] = "";
    char *probed = NULL;
    const char *source = "resources/pyfmu.cfg";
    const char *override = getenv("STEWART_COSIM_PYTHON");
    if (override && *override) {
        probed = probe_python(override, resources, err, n);
        if (!probed) goto done;
        cfg = probed;
        source = "STEWART_COSIM_PYTHON";
    }
    cfg_value(cfg, "python.executable", exe, sizeof exe);
    cfg_value(cfg, "python.libpython", lib, sizeof lib);
    cfg_value(cfg, "python.version", version, sizeof version);
    free(probed);
    if (!*lib) {
        snprintf(err, n,
                 "this process runs no Python and %s names no shared libpython (python %s has none); "
                 "set STEWART_COSIM_PYTHON to a Python %s+ built with a shared libpython that has the FMU's "
                 "packages (resources/requirements.txt)", source, exe, "3.8");
        goto done;
    }
    void *h = dlopen(lib, RTLD_NOW | RTLD_GLOBAL);
    if (!h) {
        snprintf(err, n, "cannot load libpython %s (from %s): %s; set STEWART_COSIM_PYTHON to a Python executable "
                 "that has the FMU's packages", lib, source, dlerror());
        goto done;
    }
    if (!resolve(h, err, n)) goto done;
    if (!py.Py_IsInitialized()) {
        if (py.Py_IgnoreEnvironmentFlag) *py.Py_IgnoreEnvironmentFlag = 1;
        if (py.Py_NoUserSiteDirectory) *py.Py_NoUserSiteDirectory = 1;
        if (*exe) {
            program_name = py.Py_DecodeLocale(exe, NULL);
            if (program_name) py.Py_SetProgramName(program_name);
        }
        py.Py_InitializeEx(0); /* 0: leave the host's signal handlers alone */
        if (!py.Py_IsInitialized()) {
            snprintf(err, n, "Python %s (%s) failed to initialize", version, lib);
            goto done;
        }
        PyObject *argv = py.PyList_New(1);
        py.PyList_SetItem(argv, 0, py.PyUnicode_FromString(""));
        py.PySys_SetObject("argv", argv);
        py.Py_DecRef(argv);
        /* This interpreter serves the FMUs alone, so its BLAS libraries get one thread each:
           OpenBLAS sizes its pool when the library loads (numpy's and scipy's, one each), and
           a pool's threads spin on a second CPU after each threaded call. The variables are
           set only while numpy and scipy load and are then restored, so the host's
           environment (and what it starts) stays as it was. */
        py.PyRun_SimpleString(
            "def _load_blas_with_one_thread():\n"
            "    import os\n"
            "    unset = [k for k in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS') if k not in os.environ]\n"
            "    os.environ.update({k: '1' for k in unset})\n"
            "    try:\n"
            "        import numpy, scipy.linalg\n"
            "    except ImportError:\n"
            "        pass\n"
            "    finally:\n"
            "        for k in unset:\n"
            "            os.environ.pop(k, None)\n"
            "_load_blas_with_one_thread()\n"
            "del _load_blas_with_one_thread\n");
        py.PyEval_SaveThread(); /* release the GIL; every call takes it with PyGILState_Ensure */
    }
    py.ready = ok = 1;
done:
    pthread_mutex_unlock(&py_lock);
    return ok;
}

static int python_alive(void)
{
    if (!py.ready || !py.Py_IsInitialized()) return 0;
    if (py.Py_IsFinalizing && py.Py_IsFinalizing()) return 0;
    return 1;
}

#define failed_status(c) ((c)->b.mode == ST_FATAL ? fmi2Fatal : fmi2Error)
#define DECREF(o) do { if (o) { py.Py_DecRef((PyObject *)(o)); (o) = NULL; } } while (0)

/* A new reference to None (the stable ABI has no Py_None to take the address of portably). */
static PyObject *py_none(void)
{
    PyObject *builtins = py.PyImport_ImportModule("builtins");
    PyObject *none = builtins ? py.PyObject_GetAttrString(builtins, "None") : NULL;
    DECREF(builtins);
    return none;
}

/* Forward the slave's queued log messages (pythonfmu LogMsg: status, category, msg). */
static void drain_log(Instance *c)
{
    if (!c->log_queue) return;
    Py_ssize_t_ k = py.PyList_Size(c->log_queue);
    if (k <= 0) { if (k < 0) py.PyErr_Clear(); return; }
    for (Py_ssize_t_ i = 0; i < k; i++) {
        PyObject *m = py.PyList_GetItem(c->log_queue, i); /* borrowed */
        PyObject *st = py.PyObject_GetAttrString(m, "status");
        PyObject *cat = py.PyObject_GetAttrString(m, "category");
        PyObject *msg = py.PyObject_GetAttrString(m, "msg");
        long status = st ? py.PyLong_AsLong(st) : fmi2OK;
        PyObject *cs = cat ? py.PyObject_Str(cat) : NULL, *cb = cs ? py.PyUnicode_AsUTF8String(cs) : NULL;
        PyObject *ms = msg ? py.PyObject_Str(msg) : NULL, *mb = ms ? py.PyUnicode_AsUTF8String(ms) : NULL;
        if (py.PyErr_Occurred()) py.PyErr_Clear();
        if (status < fmi2OK || status > fmi2Pending) status = fmi2OK;
        fmi2_log(&c->b, (fmi2Status)status, cb ? py.PyBytes_AsString(cb) : "logAll", "%s", mb ? py.PyBytes_AsString(mb) : "");
        DECREF(st); DECREF(cat); DECREF(msg); DECREF(cs); DECREF(cb); DECREF(ms); DECREF(mb);
    }
    py.PyList_SetSlice(c->log_queue, 0, k, NULL);
    if (py.PyErr_Occurred()) py.PyErr_Clear();
}

/* The pending Python exception as "Type: text" in buf (and cleared); returns the status it asks
 * for: its `fmi2_status` attribute if that is fmi2Fatal, else fmi2Error. */
static fmi2Status exception_text(char *buf, size_t n)
{
    PyObject *type = NULL, *value = NULL, *tb = NULL;
    fmi2Status status = fmi2Error;
    py.PyErr_Fetch(&type, &value, &tb);
    const char *tname = "Exception";
    PyObject *name = type ? py.PyObject_GetAttrString(type, "__name__") : NULL;
    PyObject *nb = name ? py.PyUnicode_AsUTF8String(name) : NULL;
    if (nb) tname = py.PyBytes_AsString(nb);
    PyObject *s = value ? py.PyObject_Str(value) : NULL, *sb = s ? py.PyUnicode_AsUTF8String(s) : NULL;
    snprintf(buf, n, "%s: %s", tname, sb ? py.PyBytes_AsString(sb) : "(no message)");
    if (value && py.PyObject_HasAttrString(value, "fmi2_status")) {
        PyObject *st = py.PyObject_GetAttrString(value, "fmi2_status");
        if (st && py.PyLong_AsLong(st) == fmi2Fatal) status = fmi2Fatal;
        DECREF(st);
    }
    DECREF(name); DECREF(nb); DECREF(s); DECREF(sb);
    DECREF(type); DECREF(value); DECREF(tb);
    py.PyErr_Clear();
    return status;
}

/* After a failed Python call: log the exception, enter the error (or fatal) state. */
static fmi2Status py_failure(Instance *c, const char *function)
{
    char text[3000];
    fmi2Status status = exception_text(text, sizeof text);
    drain_log(c);
    fmi2_log(&c->b, status, status == fmi2Fatal ? "logStatusFatal" : "logStatusError", "%s: %s", function, text);
    c->b.mode = status == fmi2Fatal ? ST_FATAL : ST_ERROR;
    return status;
}

/* ------------------------------------------------------------------ the slave object */
static void drop_slave(Instance *c)
{
    DECREF(c->m_do_step); DECREF(c->m_get_real); DECREF(c->m_set_real);
    DECREF(c->log_queue); DECREF(c->values_obj); DECREF(c->strings); DECREF(c->inst);
    free(c->pos); c->pos = NULL;
    free(c->fast_set); c->fast_set = NULL;
    free(c->fixed); c->fixed = NULL;
    DECREF(c->names);
    c->values = NULL;
    c->nvalues = 0;
    c->nvr = 0;
}

/* In-place Real access offered by the slave: (values array, its address, its length, [pos per vr],
 * [settable per vr], [fixed per vr], [name per vr]). */
static int setup_real_access(Instance *c)
{
    if (!py.PyObject_HasAttrString(c->inst, "_pyfmu_real_access")) return 1;
    PyObject *m = py.PyObject_GetAttrString(c->inst, "_pyfmu_real_access");
    PyObject *r = m ? py.PyObject_CallObject(m, NULL) : NULL;
    DECREF(m);
    if (!r) return 0;
    int ok = 0;
    if (py.PyTuple_Size(r) == 7) {
        PyObject *arr = py.PyTuple_GetItem(r, 0);
        double *addr = (double *)py.PyLong_AsVoidPtr(py.PyTuple_GetItem(r, 1));
        long nvalues = py.PyLong_AsLong(py.PyTuple_GetItem(r, 2));
        PyObject *pos = py.PySequence_Fast(py.PyTuple_GetItem(r, 3), "positions");
        PyObject *fast = py.PySequence_Fast(py.PyTuple_GetItem(r, 4), "settable");
        PyObject *fixed = py.PySequence_Fast(py.PyTuple_GetItem(r, 5), "fixed");
        PyObject *names = py.PyTuple_GetItem(r, 6);
        Py_ssize_t_ nvr = pos ? py.PySequence_Size(pos) : -1;
        if (addr && nvalues >= 0 && nvr >= 0 && fast && py.PySequence_Size(fast) == nvr && fixed
            && py.PySequence_Size(fixed) == nvr && names && py.PySequence_Size(names) == nvr) {
            c->pos = calloc((size_t)nvr + 1, sizeof *c->pos);
            c->fast_set = calloc((size_t)nvr + 1, 1);
            c->fixed = calloc((size_t)nvr + 1, 1);
            if (c->pos && c->fast_set && c->fixed) {
                ok = 1;
                for (Py_ssize_t_ i = 0; i < nvr; i++) {
                    PyObject *p = py.PySequence_GetItem(pos, i), *f = py.PySequence_GetItem(fast, i);
                    PyObject *x = py.PySequence_GetItem(fixed, i);
                    long v = p ? py.PyLong_AsLong(p) : -1;
                    c->pos[i] = (v >= 0 && v < nvalues) ? v : -1;
                    c->fast_set[i] = (unsigned char)(f && py.PyObject_IsTrue(f) == 1 && c->pos[i] >= 0);
                    c->fixed[i] = (unsigned char)(x && py.PyObject_IsTrue(x) == 1);
                    DECREF(p); DECREF(f); DECREF(x);
                }
                py.Py_IncRef(names);
                c->names = names;
                c->nvr = (unsigned long)nvr;
                c->values = addr;
                c->nvalues = nvalues;
                py.Py_IncRef(arr);
                c->values_obj = arr; /* keeps the array (and so its memory) alive */
            }
        }
        DECREF(pos); DECREF(fast); DECREF(fixed);
    }
    DECREF(r);
    if (py.PyErr_Occurred()) return 0;
    return ok;
}

/* Import the slave module, instantiate the class: pythonfmu's constructor protocol. */
static int create_slave(Instance *c, char *err, size_t n)
{
    PyObject *sys_path = py.PySys_GetObject("path"); /* borrowed */
    PyObject *res = py.PyUnicode_FromString(c->resources);
    if (sys_path && res && py.PySequence_Contains(sys_path, res) == 0) py.PyList_Insert(sys_path, 0, res);
    DECREF(res);
    /* resources/pyfmu_env.py: the packages of requirements.txt made importable (in a Python host of the
     * build's version that lacks some, from the build's site-packages), or an ImportError that names
     * what is missing and the ways out. An FMU built without it goes straight to the import. */
    PyObject *env = py.PyImport_ImportModule("pyfmu_env");
    if (!env) {
        py.PyErr_Clear();
    } else {
        PyObject *prepare = py.PyObject_GetAttrString(env, "prepare");
        PyObject *args = py.PyTuple_New(1);
        PyObject *ok = NULL;
        if (prepare && args && py.PyTuple_SetItem(args, 0, py.PyUnicode_FromString(c->resources)) == 0)
            ok = py.PyObject_CallObject(prepare, args);
        DECREF(args); DECREF(prepare); DECREF(env);
        if (!ok) {
            char text[2500] = "resources/pyfmu_env.py failed";
            if (py.PyErr_Occurred()) (void)exception_text(text, sizeof text);
            snprintf(err, n, "cannot create the Python slave %s.%s from %s: %s", c->module, c->klass, c->resources,
                     text);
            return 0;
        }
        DECREF(ok);
    }
    PyObject *module = py.PyImport_ImportModule(c->module);
    PyObject *cls = module ? py.PyObject_GetAttrString(module, c->klass) : NULL;
    PyObject *args = py.PyTuple_New(0), *kwargs = py.PyDict_New();
    PyObject *name = py.PyUnicode_FromString(c->b.name), *resources = py.PyUnicode_FromString(c->resources);
    PyObject *visible = py.PyBool_FromLong(c->visible);
    if (cls) {
        py.PyDict_SetItemString(kwargs, "instance_name", name);
        py.PyDict_SetItemString(kwargs, "resources", resources);
        py.PyDict_SetItemString(kwargs, "visible", visible);
        c->inst = py.PyObject_Call(cls, args, kwargs);
    }
    DECREF(module); DECREF(cls); DECREF(args); DECREF(kwargs); DECREF(name); DECREF(resources); DECREF(visible);
    if (c->inst) {
        PyObject *q = py.PyObject_GetAttrString(c->inst, "_get_log_queue");
        c->log_queue = q ? py.PyObject_CallObject(q, NULL) : NULL;
        DECREF(q);
        c->m_do_step = py.PyObject_GetAttrString(c->inst, "do_step");
        c->m_get_real = py.PyObject_GetAttrString(c->inst, "get_real");
        c->m_set_real = py.PyObject_GetAttrString(c->inst, "set_real");
        c->strings = py.PyList_New(0);
    }
    if (!c->inst || !c->log_queue || !c->m_do_step || !c->m_get_real || !c->m_set_real || !setup_real_access(c)) {
        char text[2500] = "the slave lacks pythonfmu's Fmi2Slave protocol";
        if (py.PyErr_Occurred()) (void)exception_text(text, sizeof text);
        drain_log(c);
        snprintf(err, n, "cannot create the Python slave %s.%s from %s: %s", c->module, c->klass, c->resources, text);
        drop_slave(c);
        return 0;
    }
    drain_log(c);
    return 1;
}

/* Call a slave method with a tuple of args (stolen); returns the result or NULL (error logged). */
static PyObject *call(Instance *c, const char *function, const char *method, PyObject *args)
{
    PyObject *m = py.PyObject_GetAttrString(c->inst, method);
    PyObject *r = m ? py.PyObject_CallObject(m, args) : NULL;
    DECREF(m);
    DECREF(args);
    if (!r) { py_failure(c, function); return NULL; }  /* the caller reports failed_status(c) */
    drain_log(c);
    return r;
}

/* ------------------------------------------------------------------ checks */
#define GIL_ENTER PyGILState_STATE_ gil_ = py.PyGILState_Ensure()
#define GIL_LEAVE py.PyGILState_Release(gil_)
#define CHECK(c, fn, mask) FMI2_CHECK(Instance, c, fn, mask)

static int check_vrs(Instance *c, const char *function, const fmi2ValueReference vr[], size_t nvr)
{
    if (nvr > 0 && !vr) { LOG_ERROR(c, "%s: vr is NULL for nvr = %zu", function, nvr); return 0; }
    if (c->pos) /* the slave told us its variables: refuse unknown ones without entering Python */
        for (size_t i = 0; i < nvr; i++)
            if (vr[i] >= c->nvr) {
                LOG_ERROR(c, "%s: unknown value reference %u (this FMU has 0 .. %lu)", function, (unsigned)vr[i],
                          c->nvr - 1);
                return 0;
            }
    return 1;
}

/* After initialization only inputs and tunable parameters may be set (FMI 2.0): refuse a fixed one,
 * naming it, and leave the instance as it was. */
static int check_settable(Instance *c, const char *function, const fmi2ValueReference vr[], size_t nvr)
{
    if (!c->fixed || c->b.mode == ST_INSTANTIATED || c->b.mode == ST_INIT) return 1;
    for (size_t i = 0; i < nvr; i++)
        if (c->fixed[vr[i]]) {
            PyObject *n = py.PySequence_GetItem(c->names, (Py_ssize_t_)vr[i]);
            PyObject *b = n ? py.PyUnicode_AsUTF8String(n) : NULL;
            LOG_ERROR(c, "%s: %s (value reference %u) cannot be set in the %s state (a fixed parameter: set it "
                         "before fmi2ExitInitializationMode)", function, b ? py.PyBytes_AsString(b) : "?",
                      (unsigned)vr[i], FMI2_MODE_NAMES[c->b.mode]);
            DECREF(n); DECREF(b);
            if (py.PyErr_Occurred()) py.PyErr_Clear();
            return 0;
        }
    return 1;
}

/* ------------------------------------------------------------------ FMI 2.0 */
FMI2_Export fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                          fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Instance tmp;
    memset(&tmp, 0, sizeof tmp);
    fmi2_base_init(&tmp.b, instanceName, functions, loggingOn);
#define FAIL(...) do { LOG_ERROR(&tmp, __VA_ARGS__); goto fail; } while (0)
    char err[3000] = "", path[PATH_MAX + 32], guid[128] = "";
    char *cfg = NULL, *resources = NULL;
    Instance *c = NULL;
    if (!functions || !functions->logger) { /* FMI 2.0 requires a logger; go on without messages */ }
    if (fmuType != fmi2CoSimulation) FAIL("fmi2Instantiate: this FMU supports co-simulation only (fmuType = %d)", (int)fmuType);
    if (!instanceName || !*instanceName) FAIL("fmi2Instantiate: instanceName must be a non-empty string");
    if (!fmuResourceLocation) FAIL("fmi2Instantiate: fmuResourceLocation is NULL; this FMU needs its resources folder");
    resources = uri_to_path(fmuResourceLocation);
    if (!resources) FAIL("fmi2Instantiate: out of memory");
    snprintf(path, sizeof path, "%s/pyfmu.cfg", resources);
    cfg = read_file(path);
    if (!cfg) FAIL("fmi2Instantiate: cannot read %s (from fmuResourceLocation %s); is this an FMU built by stewart-cosim?",
                   path, fmuResourceLocation);
    cfg_value(cfg, "guid", guid, sizeof guid);
    if (*guid && fmuGUID && strcmp(guid, fmuGUID) != 0)
        FAIL("fmi2Instantiate: fmuGUID %s does not match this FMU's GUID %s (model description and binary from "
             "different builds?)", fmuGUID, guid);
    c = calloc(1, sizeof *c);
    if (!c) FAIL("fmi2Instantiate: out of memory");
    char module[256] = "", klass[256] = "";
    cfg_value(cfg, "module", module, sizeof module);
    cfg_value(cfg, "class", klass, sizeof klass);
    if (!*module || !*klass) FAIL("fmi2Instantiate: %s names no slave module and class", path);
    c->b = tmp.b;
    c->resources = resources; resources = NULL;
    c->module = dupstr(module);
    c->klass = dupstr(klass);
    c->visible = visible;
    if (!ensure_python(cfg, c->resources, err, sizeof err)) FAIL("fmi2Instantiate: %s", err);
    GIL_ENTER;
    int created = create_slave(c, err, sizeof err);
    GIL_LEAVE;
    if (!created) FAIL("fmi2Instantiate: %s", err);
    free(cfg);
    return c;
fail:
    free(cfg);
    free(resources);
    if (c) { free(c->resources); free(c->module); free(c->klass); free(c); }
    return NULL;
#undef FAIL
}

FMI2_Export void fmi2FreeInstance(fmi2Component c_)
{
    Instance *c = (Instance *)c_;
    if (!c) return;
    if (python_alive()) { /* after the host's Py_Finalize the objects are gone already */
        GIL_ENTER;
        drop_slave(c);
        GIL_LEAVE;
    }
    free(c->pos); free(c->fast_set); free(c->fixed);
    free(c->resources); free(c->module); free(c->klass);
    free(c);
}

FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component c_, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                           fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    CHECK(c, "fmi2SetupExperiment", FMI2_MODE(ST_INSTANTIATED));
    if (!isfinite(startTime) || (stopTimeDefined && !(stopTime >= startTime))) {
        LOG_ERROR(c, "fmi2SetupExperiment: startTime = %g, stopTime = %g%s: need a finite start time and stopTime >= "
                  "startTime", startTime, stopTime, stopTimeDefined ? "" : " (undefined)");
        return fmi2Error;
    }
    c->start = c->b.time = startTime;
    c->stop = stopTime; c->stop_defined = stopTimeDefined;
    c->tolerance = tolerance; c->tolerance_defined = toleranceDefined;
    fmi2Status s = fmi2OK;
    GIL_ENTER;
    PyObject *args = py.PyTuple_New(3);
    py.PyTuple_SetItem(args, 0, py.PyFloat_FromDouble(startTime));
    py.PyTuple_SetItem(args, 1, stopTimeDefined ? py.PyFloat_FromDouble(stopTime) : py_none());
    py.PyTuple_SetItem(args, 2, toleranceDefined ? py.PyFloat_FromDouble(tolerance) : py_none());
    PyObject *r = call(c, "fmi2SetupExperiment", "setup_experiment", args);
    if (!r) s = failed_status(c);
    DECREF(r);
    GIL_LEAVE;
    return s;
}

static fmi2Status simple_call(Instance *c, const char *function, const char *method)
{
    fmi2Status s = fmi2OK;
    GIL_ENTER;
    PyObject *r = call(c, function, method, py.PyTuple_New(0));
    if (!r) s = failed_status(c);
    DECREF(r);
    GIL_LEAVE;
    return s;
}

FMI2_Export fmi2Status fmi2EnterInitializationMode(fmi2Component c_)
{
    CHECK(c, "fmi2EnterInitializationMode", FMI2_MODE(ST_INSTANTIATED));
    fmi2Status s = simple_call(c, "fmi2EnterInitializationMode", "enter_initialization_mode");
    if (s == fmi2OK) c->b.mode = ST_INIT;
    return s;
}

FMI2_Export fmi2Status fmi2ExitInitializationMode(fmi2Component c_)
{
    CHECK(c, "fmi2ExitInitializationMode", FMI2_MODE(ST_INIT));
    fmi2Status s = simple_call(c, "fmi2ExitInitializationMode", "exit_initialization_mode");
    if (s == fmi2OK) c->b.mode = ST_STEP;
    return s;
}

FMI2_Export fmi2Status fmi2Terminate(fmi2Component c_)
{
    CHECK(c, "fmi2Terminate", FMI2_MODE(ST_STEP) | FMI2_MODE(ST_STEP_FAILED));
    fmi2Status s = simple_call(c, "fmi2Terminate", "terminate");
    if (s == fmi2OK) c->b.mode = ST_TERMINATED;
    return s;
}

FMI2_Export fmi2Status fmi2Reset(fmi2Component c_)
{
    Instance *c = (Instance *)c_;
    char err[3000];
    if (!c) return fmi2Error;
    GIL_ENTER;
    drop_slave(c);
    int ok = create_slave(c, err, sizeof err);
    GIL_LEAVE;
    if (!ok) {
        LOG_ERROR(c, "fmi2Reset: %s", err);
        c->b.mode = ST_ERROR;
        return fmi2Error;
    }
    c->b.mode = ST_INSTANTIATED;
    c->b.time = c->start = 0.0;
    return fmi2OK;
}

/* ------------------------------------------------------------------ values */
static PyObject *vr_list(const fmi2ValueReference vr[], size_t nvr)
{
    PyObject *l = py.PyList_New((Py_ssize_t_)nvr);
    for (size_t i = 0; l && i < nvr; i++) py.PyList_SetItem(l, (Py_ssize_t_)i, py.PyLong_FromUnsignedLong(vr[i]));
    return l;
}

/* values from a Python sequence of length nvr, converted by conv; 0 and a logged error on a mismatch */
static int unpack(Instance *c, const char *function, PyObject *r, size_t nvr, void (*conv)(PyObject *, void *, size_t),
                  void *out)
{
    PyObject *seq = py.PySequence_Fast(r, "the slave must return a list");
    if (!seq || py.PySequence_Size(seq) != (Py_ssize_t_)nvr) {
        if (py.PyErr_Occurred()) py.PyErr_Clear();
        LOG_ERROR(c, "%s: the slave returned %ld values for %zu value references", function,
                  seq ? (long)py.PySequence_Size(seq) : -1L, nvr);
        DECREF(seq);
        return 0;
    }
    for (size_t i = 0; i < nvr; i++) {
        PyObject *item = py.PySequence_GetItem(seq, (Py_ssize_t_)i);
        conv(item, out, i);
        DECREF(item);
    }
    DECREF(seq);
    if (py.PyErr_Occurred()) { py_failure(c, function); return 0; }
    return 1;
}

static void conv_real(PyObject *o, void *out, size_t i) { ((fmi2Real *)out)[i] = py.PyFloat_AsDouble(o); }
static void conv_int(PyObject *o, void *out, size_t i) { ((fmi2Integer *)out)[i] = (fmi2Integer)py.PyLong_AsLong(o); }
static void conv_bool(PyObject *o, void *out, size_t i) { ((fmi2Boolean *)out)[i] = py.PyObject_IsTrue(o) == 1; }

FMI2_Export fmi2Status fmi2GetReal(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    CHECK(c, "fmi2GetReal", FMI2_CAN_GET);
    if (!check_vrs(c, "fmi2GetReal", vr, nvr)) return fmi2Error;
    if (c->values && c->b.mode != ST_INIT && c->b.mode != ST_INSTANTIATED) { /* in place, no interpreter call */
        size_t i = 0;
        for (; i < nvr; i++) {
            if (vr[i] >= c->nvr || c->pos[vr[i]] < 0) break;
            value[i] = c->values[c->pos[vr[i]]];
        }
        if (i == nvr) return fmi2OK;
    }
    fmi2Status s = fmi2OK;
    GIL_ENTER;
    PyObject *args = py.PyTuple_New(1);
    py.PyTuple_SetItem(args, 0, vr_list(vr, nvr));
    PyObject *r = call(c, "fmi2GetReal", "get_real", args);
    if (!r || !unpack(c, "fmi2GetReal", r, nvr, conv_real, value)) s = failed_status(c);
    DECREF(r);
    GIL_LEAVE;
    return s;
}

FMI2_Export fmi2Status fmi2SetReal(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    CHECK(c, "fmi2SetReal", FMI2_CAN_SET);
    if (!check_vrs(c, "fmi2SetReal", vr, nvr)) return fmi2Error;
    if (c->values) { /* inputs in place; anything else (parameters) through the slave */
        size_t i = 0;
        for (; i < nvr; i++)
            if (vr[i] >= c->nvr || !c->fast_set[vr[i]]) break;
        if (i == nvr) {
            for (i = 0; i < nvr; i++) c->values[c->pos[vr[i]]] = value[i];
            return fmi2OK;
        }
    }
    fmi2Status s = fmi2OK;
    GIL_ENTER;
    if (!check_settable(c, "fmi2SetReal", vr, nvr)) { GIL_LEAVE; return fmi2Error; }
    PyObject *vals = py.PyList_New((Py_ssize_t_)nvr);
    for (size_t i = 0; vals && i < nvr; i++) py.PyList_SetItem(vals, (Py_ssize_t_)i, py.PyFloat_FromDouble(value[i]));
    PyObject *args = py.PyTuple_New(2);
    py.PyTuple_SetItem(args, 0, vr_list(vr, nvr));
    py.PyTuple_SetItem(args, 1, vals);
    PyObject *r = call(c, "fmi2SetReal", "set_real", args);
    if (!r) s = failed_status(c);
    DECREF(r);
    GIL_LEAVE;
    return s;
}

static fmi2Status get_other(Instance *c, const char *function, const char *method, const fmi2ValueReference vr[],
                            size_t nvr, void (*conv)(PyObject *, void *, size_t), void *value)
{
    fmi2Status s = fmi2OK;
    GIL_ENTER;
    PyObject *args = py.PyTuple_New(1);
    py.PyTuple_SetItem(args, 0, vr_list(vr, nvr));
    PyObject *r = call(c, function, method, args);
    if (!r || !unpack(c, function, r, nvr, conv, value)) s = failed_status(c);
    DECREF(r);
    GIL_LEAVE;
    return s;
}

FMI2_Export fmi2Status fmi2GetInteger(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    CHECK(c, "fmi2GetInteger", FMI2_CAN_GET);
    if (!check_vrs(c, "fmi2GetInteger", vr, nvr)) return fmi2Error;
    return get_other(c, "fmi2GetInteger", "get_integer", vr, nvr, conv_int, value);
}

FMI2_Export fmi2Status fmi2GetBoolean(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    CHECK(c, "fmi2GetBoolean", FMI2_CAN_GET);
    if (!check_vrs(c, "fmi2GetBoolean", vr, nvr)) return fmi2Error;
    return get_other(c, "fmi2GetBoolean", "get_boolean", vr, nvr, conv_bool, value);
}

FMI2_Export fmi2Status fmi2GetString(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    CHECK(c, "fmi2GetString", FMI2_CAN_GET);
    if (!check_vrs(c, "fmi2GetString", vr, nvr)) return fmi2Error;
    fmi2Status s = fmi2OK;
    GIL_ENTER;
    py.PyList_SetSlice(c->strings, 0, py.PyList_Size(c->strings), NULL); /* release the previous call's strings */
    PyObject *args = py.PyTuple_New(1);
    py.PyTuple_SetItem(args, 0, vr_list(vr, nvr));
    PyObject *r = call(c, "fmi2GetString", "get_string", args);
    PyObject *seq = r ? py.PySequence_Fast(r, "the slave must return a list") : NULL;
    if (!seq || py.PySequence_Size(seq) != (Py_ssize_t_)nvr) {
        if (r) {
            if (py.PyErr_Occurred()) py.PyErr_Clear();
            LOG_ERROR(c, "fmi2GetString: the slave returned a wrong number of values for %zu value references", nvr);
        }
        s = fmi2Error;
    } else {
        for (size_t i = 0; i < nvr; i++) {
            PyObject *item = py.PySequence_GetItem(seq, (Py_ssize_t_)i);
            PyObject *str = item ? py.PyObject_Str(item) : NULL;
            PyObject *b = str ? py.PyUnicode_AsUTF8String(str) : NULL;
            if (!b) { s = py_failure(c, "fmi2GetString"); DECREF(item); DECREF(str); break; }
            py.PyList_Insert(c->strings, py.PyList_Size(c->strings), b);
            value[i] = py.PyBytes_AsString(b);
            DECREF(item); DECREF(str); DECREF(b);
        }
    }
    DECREF(seq);
    DECREF(r);
    GIL_LEAVE;
    return s;
}

static fmi2Status set_other(Instance *c, const char *function, const char *method, const fmi2ValueReference vr[],
                            size_t nvr, PyObject *(*make)(const void *, size_t), const void *value)
{
    fmi2Status s = fmi2OK;
    GIL_ENTER;
    if (!check_settable(c, function, vr, nvr)) { GIL_LEAVE; return fmi2Error; }
    PyObject *vals = py.PyList_New((Py_ssize_t_)nvr);
    for (size_t i = 0; vals && i < nvr; i++) py.PyList_SetItem(vals, (Py_ssize_t_)i, make(value, i));
    PyObject *args = py.PyTuple_New(2);
    py.PyTuple_SetItem(args, 0, vr_list(vr, nvr));
    py.PyTuple_SetItem(args, 1, vals);
    PyObject *r = call(c, function, method, args);
    if (!r) s = failed_status(c);
    DECREF(r);
    GIL_LEAVE;
    return s;
}

static PyObject *make_int(const void *v, size_t i) { return py.PyLong_FromLong(((const fmi2Integer *)v)[i]); }
static PyObject *make_bool(const void *v, size_t i) { return py.PyBool_FromLong(((const fmi2Boolean *)v)[i] != 0); }
static PyObject *make_str(const void *v, size_t i)
{
    const char *s = ((const fmi2String *)v)[i];
    return py.PyUnicode_FromString(s ? s : "");
}

FMI2_Export fmi2Status fmi2SetInteger(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Integer value[])
{
    CHECK(c, "fmi2SetInteger", FMI2_CAN_SET);
    if (!check_vrs(c, "fmi2SetInteger", vr, nvr)) return fmi2Error;
    return set_other(c, "fmi2SetInteger", "set_integer", vr, nvr, make_int, value);
}

FMI2_Export fmi2Status fmi2SetBoolean(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Boolean value[])
{
    CHECK(c, "fmi2SetBoolean", FMI2_CAN_SET);
    if (!check_vrs(c, "fmi2SetBoolean", vr, nvr)) return fmi2Error;
    return set_other(c, "fmi2SetBoolean", "set_boolean", vr, nvr, make_bool, value);
}

FMI2_Export fmi2Status fmi2SetString(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr,
                                     const fmi2String value[])
{
    CHECK(c, "fmi2SetString", FMI2_CAN_SET);
    if (!check_vrs(c, "fmi2SetString", vr, nvr)) return fmi2Error;
    return set_other(c, "fmi2SetString", "set_string", vr, nvr, make_str, value);
}

/* ------------------------------------------------------------------ FMU state */
FMI2_Export fmi2Status fmi2GetFMUstate(fmi2Component c_, fmi2FMUstate *FMUstate)
{
    CHECK(c, "fmi2GetFMUstate", FMI2_CAN_STATE & ~FMI2_MODE(ST_ERROR));
    if (!FMUstate) { LOG_ERROR(c, "fmi2GetFMUstate: FMUstate is NULL"); return fmi2Error; }
    State *st = *FMUstate ? (State *)*FMUstate : calloc(1, sizeof *st);
    if (!st) { LOG_ERROR(c, "fmi2GetFMUstate: out of memory"); return fmi2Error; }
    fmi2Status s = fmi2OK;
    GIL_ENTER;
    PyObject *r = call(c, "fmi2GetFMUstate", "_get_fmu_state", py.PyTuple_New(0));
    if (r) {
        DECREF(st->py);
        st->py = r;
        st->time = c->b.time;
        st->mode = c->b.mode;
        *FMUstate = st;
    } else {
        s = failed_status(c);
        if (!*FMUstate) free(st);
    }
    GIL_LEAVE;
    return s;
}

FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component c_, fmi2FMUstate FMUstate)
{
    CHECK(c, "fmi2SetFMUstate", FMI2_CAN_STATE);
    State *st = (State *)FMUstate;
    if (!st || !st->py) { LOG_ERROR(c, "fmi2SetFMUstate: not a state of this FMU (NULL or freed)"); return fmi2Error; }
    fmi2Status s = fmi2OK;
    GIL_ENTER;
    PyObject *args = py.PyTuple_New(1);
    py.Py_IncRef(st->py);
    py.PyTuple_SetItem(args, 0, st->py);
    Fmi2Mode before = c->b.mode;
    c->b.mode = st->mode; /* call() may set ST_ERROR */
    PyObject *r = call(c, "fmi2SetFMUstate", "_set_fmu_state", args);
    if (r) c->b.time = st->time;
    else { s = failed_status(c); if (c->b.mode != ST_ERROR && c->b.mode != ST_FATAL) c->b.mode = before; }
    DECREF(r);
    GIL_LEAVE;
    return s;
}

FMI2_Export fmi2Status fmi2FreeFMUstate(fmi2Component c_, fmi2FMUstate *FMUstate)
{
    Instance *c = (Instance *)c_;
    if (!c) return fmi2Error;
    if (!FMUstate || !*FMUstate) return fmi2OK;
    State *st = (State *)*FMUstate;
    if (python_alive()) {
        GIL_ENTER;
        DECREF(st->py);
        GIL_LEAVE;
    }
    free(st);
    *FMUstate = NULL;
    return fmi2OK;
}

/* serialized: "PYFMU2\0\0" | time (double) | mode (int32) | 0 (int32) | the slave's bytes */
#define SER_MAGIC "PYFMU2\0\0"
#define SER_HEAD 24

static PyObject *state_bytes(Instance *c, const char *function, State *st)
{
    PyObject *cls = py.PyObject_GetAttrString(c->inst, "_fmu_state_to_bytes");
    PyObject *args = py.PyTuple_New(1);
    py.Py_IncRef(st->py);
    py.PyTuple_SetItem(args, 0, st->py);
    PyObject *r = cls ? py.PyObject_CallObject(cls, args) : NULL;
    DECREF(cls);
    DECREF(args);
    if (!r) py_failure(c, function);
    return r;
}

FMI2_Export fmi2Status fmi2SerializedFMUstateSize(fmi2Component c_, fmi2FMUstate FMUstate, size_t *size)
{
    CHECK(c, "fmi2SerializedFMUstateSize", FMI2_CAN_STATE);
    State *st = (State *)FMUstate;
    if (!st || !st->py || !size) { LOG_ERROR(c, "fmi2SerializedFMUstateSize: NULL state or size"); return fmi2Error; }
    fmi2Status s = fmi2OK;
    GIL_ENTER;
    PyObject *b = state_bytes(c, "fmi2SerializedFMUstateSize", st);
    if (b) *size = SER_HEAD + (size_t)py.PyBytes_Size(b);
    else s = fmi2Error;
    DECREF(b);
    GIL_LEAVE;
    return s;
}

FMI2_Export fmi2Status fmi2SerializeFMUstate(fmi2Component c_, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                             size_t size)
{
    CHECK(c, "fmi2SerializeFMUstate", FMI2_CAN_STATE);
    State *st = (State *)FMUstate;
    if (!st || !st->py || !serializedState) { LOG_ERROR(c, "fmi2SerializeFMUstate: NULL state or buffer"); return fmi2Error; }
    fmi2Status s = fmi2OK;
    GIL_ENTER;
    PyObject *b = state_bytes(c, "fmi2SerializeFMUstate", st);
    if (!b) s = fmi2Error;
    else {
        size_t n = (size_t)py.PyBytes_Size(b);
        if (size < SER_HEAD + n) {
            LOG_ERROR(c, "fmi2SerializeFMUstate: buffer of %zu bytes, the state needs %zu (fmi2SerializedFMUstateSize)",
                      size, SER_HEAD + n);
            s = fmi2Error;
        } else {
            int32_t mode = (int32_t)st->mode, zero = 0;
            memcpy(serializedState, SER_MAGIC, 8);
            memcpy(serializedState + 8, &st->time, 8);
            memcpy(serializedState + 16, &mode, 4);
            memcpy(serializedState + 20, &zero, 4);
            memcpy(serializedState + SER_HEAD, py.PyBytes_AsString(b), n);
        }
    }
    DECREF(b);
    GIL_LEAVE;
    return s;
}

FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component c_, const fmi2Byte serializedState[], size_t size,
                                               fmi2FMUstate *FMUstate)
{
    CHECK(c, "fmi2DeSerializeFMUstate", FMI2_CAN_STATE);
    if (!serializedState || !FMUstate || size < SER_HEAD || memcmp(serializedState, SER_MAGIC, 8) != 0) {
        LOG_ERROR(c, "fmi2DeSerializeFMUstate: not a serialized state of this kind of FMU (%zu bytes)", size);
        return fmi2Error;
    }
    int32_t mode;
    double time;
    memcpy(&time, serializedState + 8, 8);
    memcpy(&mode, serializedState + 16, 4);
    if (mode < ST_INSTANTIATED || mode > ST_ERROR) {
        LOG_ERROR(c, "fmi2DeSerializeFMUstate: corrupt state (mode %d)", (int)mode);
        return fmi2Error;
    }
    fmi2Status s = fmi2OK;
    GIL_ENTER;
    PyObject *bytes = py.PyBytes_FromStringAndSize(serializedState + SER_HEAD, (Py_ssize_t_)(size - SER_HEAD));
    PyObject *m = py.PyObject_GetAttrString(c->inst, "_fmu_state_from_bytes");
    PyObject *args = py.PyTuple_New(1);
    py.PyTuple_SetItem(args, 0, bytes);
    PyObject *r = m ? py.PyObject_CallObject(m, args) : NULL;
    DECREF(m);
    DECREF(args);
    if (!r) s = py_failure(c, "fmi2DeSerializeFMUstate");
    else {
        State *st = *FMUstate ? (State *)*FMUstate : calloc(1, sizeof *st);
        if (!st) { DECREF(r); s = fmi2Error; }
        else {
            DECREF(st->py);
            st->py = r;
            st->time = time;
            st->mode = (Fmi2Mode)mode;
            *FMUstate = st;
        }
    }
    GIL_LEAVE;
    return s;
}

/* ------------------------------------------------------------------ stepping */
FMI2_Export fmi2Status fmi2DoStep(fmi2Component c_, fmi2Real currentCommunicationPoint,
                                  fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK(c, "fmi2DoStep", FMI2_MODE(ST_STEP) | FMI2_MODE(ST_STEP_FAILED));
    const double t = currentCommunicationPoint, h = communicationStepSize;
    if (!fmi2_step_arguments_ok(&c->b, t, h)) return fmi2Error;
    fmi2Status s;
    GIL_ENTER;
    PyObject *args = py.PyTuple_New(2);
    py.PyTuple_SetItem(args, 0, py.PyFloat_FromDouble(t));
    py.PyTuple_SetItem(args, 1, py.PyFloat_FromDouble(h));
    PyObject *r = py.PyObject_CallObject(c->m_do_step, args);
    DECREF(args);
    if (!r) {
        s = py_failure(c, "fmi2DoStep");
    } else {
        int ok = py.PyObject_IsTrue(r);
        DECREF(r);
        drain_log(c);
        if (ok == 1) {
            c->b.time = t + h;
            c->b.mode = ST_STEP;
            s = fmi2OK;
        } else { /* the slave refused the step (and said why in its log) */
            c->b.mode = ST_STEP_FAILED;
            s = fmi2Discard;
        }
    }
    GIL_LEAVE;
    return s;
}
