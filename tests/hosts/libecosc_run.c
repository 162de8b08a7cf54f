/*
 * libecosc_run: run an SSP in ecos (Ecos-platform) through its C library, libecosc,
 * stepping one communication step at a time, and write the values of some Real
 * variables after every step to a CSV file.
 *
 *     libecosc_run SSP OUT.csv [STEPS [STEP [PARAMETER_SET [comp.var ...]]]]
 *
 *   SSP            an .ssp archive or an SSP folder
 *   OUT.csv        written: "time,<var>,...", one row per step, values with %.17g
 *   STEPS          number of steps (default 4000)
 *   STEP           the step in seconds, a double (default 0.0005: 2 kHz)
 *   PARAMETER_SET  the name of the SSD's parameter sets to apply at initialization
 *                  (default "default", the name of every binding of our SSD); "-"
 *                  applies none
 *   comp.var       the Real variables to record, "component.variable" (the first dot
 *                  ends the component name; ecos's own identifier is
 *                  "component::variable"); default plant.payload.pose[1] to [6]
 *
 * What ecos does with the SSP (libecosc's ecos_simulation_create_from_ssp and
 * ecos_simulation_init): it loads the SSD, instantiates the FMUs and makes the
 * connections; at initialization it applies only the parameter bindings whose
 * ParameterSet has the name given (none without a name); it steps with a fixed-step
 * Jacobi algorithm (all FMUs step, in parallel on TBB, then the connections are
 * transferred).
 *
 * Time: ecos keeps time as a double and adds the step to it each step (so after
 * 4000 steps of 0.5 ms it is 2 - 1e-13 or so, not 2); a row's "time" is that time,
 * as ecos_simulation_get_time returns it after the step (no row for t = 0).
 *
 * Error reporting: libecosc reports errors of creation, initialization and variable
 * access (false or NULL, then ecos_last_error_msg()); ecos_simulation_step returns
 * no status (an FMU failing inside a step cannot be reported through the C API).
 * ecos 0.7.2 crashes (SIGSEGV in fmi2_freeInstance, inside
 * ecos_simulation_create_from_ssp) instead of reporting an FMU whose binary cannot
 * be loaded; a failed instantiation therefore shows as the signal, not a message.
 *
 * The declarations below are our own minimal ones. They follow libecosc's public C
 * API (include/ecos/ecos.h of Ecos-platform/ecos: the opaque types and the
 * prototypes of the functions called here) and must match the libecosc.so this is
 * linked with (the one in the ecospy 0.7.2 wheel; its libtbb.so.12 comes from the
 * tbb wheel and is found through this program's DT_RPATH).
 *
 * Exit status: 0 on success, 1 on an ecos error (ecos_last_error_msg() is printed),
 * 2 on a usage or I/O error.
 */
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---------------------------------------------------------------- libecosc's C API */
typedef struct ecos_simulation ecos_simulation_t;

typedef struct {
    int major;
    int minor;
    int patch;
} ecos_version;

const char* ecos_last_error_msg(void);
void ecos_set_log_level(const char* level); /* "trace", "debug", "info", "warn", "err", "off" */
ecos_version ecos_library_version(void);

ecos_simulation_t* ecos_simulation_create_from_ssp(const char* sspPath, double stepSize);
bool ecos_simulation_init(ecos_simulation_t* sim, double startTime, const char* parameterSet);
double ecos_simulation_step(ecos_simulation_t* sim, size_t numSteps); /* the time after the steps */
double ecos_simulation_get_time(ecos_simulation_t* sim);
bool ecos_simulation_get_real(ecos_simulation_t* sim, const char* identifier, double* value);
bool ecos_simulation_terminate(ecos_simulation_t* sim);
void ecos_simulation_destroy(ecos_simulation_t* sim);
/* ---------------------------------------------------------------- end of libecosc's C API */

static const char* const DEFAULT_VARIABLES[] = {
    "plant.payload.pose[1]", "plant.payload.pose[2]", "plant.payload.pose[3]",
    "plant.payload.pose[4]", "plant.payload.pose[5]", "plant.payload.pose[6]",
};

static int fail(const char* what)
{
    fprintf(stderr, "libecosc_run: %s failed: %s\n", what, ecos_last_error_msg());
    return 1;
}

/* "comp.var" -> "comp::var" (malloc'ed), NULL if there is no dot */
static char* ecos_identifier(const char* name)
{
    const char* dot = strchr(name, '.');
    if (dot == NULL) return NULL;
    size_t n = strlen(name);
    char* id = malloc(n + 2);
    if (id == NULL) return NULL;
    size_t c = (size_t)(dot - name);
    memcpy(id, name, c);
    id[c] = ':';
    id[c + 1] = ':';
    memcpy(id + c + 2, dot + 1, n - c); /* with the terminating NUL */
    return id;
}

int main(int argc, char** argv)
{
    if (argc < 3) {
        fprintf(stderr, "usage: %s SSP OUT.csv [STEPS [STEP [PARAMETER_SET [comp.var ...]]]]\n", argv[0]);
        return 2;
    }
    const char* ssp = argv[1];
    const char* out_path = argv[2];
    long long steps = argc > 3 ? strtoll(argv[3], NULL, 10) : 4000;
    double h = argc > 4 ? strtod(argv[4], NULL) : 0.0005;
    const char* pset = argc > 5 ? argv[5] : "default";
    if (strcmp(pset, "-") == 0) pset = NULL;
    if (steps <= 0 || !(h > 0.0) || !isfinite(h)) {
        fprintf(stderr, "libecosc_run: STEPS and STEP must be positive\n");
        return 2;
    }
    size_t n_vars = argc > 6 ? (size_t)(argc - 6) : sizeof DEFAULT_VARIABLES / sizeof DEFAULT_VARIABLES[0];
    const char** names = calloc(n_vars, sizeof *names);
    char** ids = calloc(n_vars, sizeof *ids);
    double* values = calloc(n_vars, sizeof *values);
    if (names == NULL || ids == NULL || values == NULL) {
        fprintf(stderr, "libecosc_run: out of memory\n");
        return 2;
    }
    for (size_t i = 0; i < n_vars; ++i) {
        names[i] = argc > 6 ? argv[6 + i] : DEFAULT_VARIABLES[i];
        ids[i] = ecos_identifier(names[i]);
        if (ids[i] == NULL) {
            fprintf(stderr, "libecosc_run: %s: expected component.variable\n", names[i]);
            return 2;
        }
    }

    ecos_set_log_level("err");
    ecos_version v = ecos_library_version();
    fprintf(stderr, "libecosc_run: ecos %d.%d.%d\n", v.major, v.minor, v.patch);

    ecos_simulation_t* sim = ecos_simulation_create_from_ssp(ssp, h);
    if (sim == NULL) return fail("ecos_simulation_create_from_ssp");
    if (!ecos_simulation_init(sim, 0.0, pset)) return fail("ecos_simulation_init");
    for (size_t i = 0; i < n_vars; ++i) { /* every name resolves before the first step */
        if (!ecos_simulation_get_real(sim, ids[i], &values[i])) return fail("ecos_simulation_get_real");
    }

    FILE* out = fopen(out_path, "w");
    if (out == NULL) {
        perror(out_path);
        return 2;
    }
    fprintf(out, "time");
    for (size_t i = 0; i < n_vars; ++i) fprintf(out, ",%s", names[i]);
    fprintf(out, "\n");

    double previous = -INFINITY;
    for (long long k = 0; k < steps; ++k) {
        double t_step = ecos_simulation_step(sim, 1);
        double t = ecos_simulation_get_time(sim);
        if (!(t > previous) || t != t_step) {
            fprintf(stderr, "libecosc_run: inconsistent time after step %lld: %.17g (step returned %.17g)\n",
                    k + 1, t, t_step);
            return 1;
        }
        previous = t;
        fprintf(out, "%.17g", t);
        for (size_t i = 0; i < n_vars; ++i) {
            if (!ecos_simulation_get_real(sim, ids[i], &values[i])) {
                fprintf(stderr, "libecosc_run: after step %lld:\n", k + 1);
                return fail("ecos_simulation_get_real");
            }
            fprintf(out, ",%.17g", values[i]);
        }
        fprintf(out, "\n");
    }
    if (fclose(out) != 0) {
        perror(out_path);
        return 2;
    }
    if (!ecos_simulation_terminate(sim)) return fail("ecos_simulation_terminate");
    ecos_simulation_destroy(sim);
    for (size_t i = 0; i < n_vars; ++i) free(ids[i]);
    free(values);
    free(ids);
    free(names);
    fprintf(stderr, "libecosc_run: %lld steps, t = %.17g s\n", steps, previous);
    return 0;
}
