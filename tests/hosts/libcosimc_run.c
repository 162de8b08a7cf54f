/*
 * libcosimc_run: run an SSP in libcosim (OSP) through its C library, libcosimc,
 * stepping one communication step at a time, and write the values of some Real
 * variables after every step to a CSV file.
 *
 *     libcosimc_run SSP OUT.csv [STEPS [STEP_NS [comp.var ...]]]
 *
 *   SSP       an .ssp archive, an SSP folder or an .ssd file
 *   OUT.csv   written: "time,<var>,...", one row per step, values with %.17g
 *   STEPS     number of steps (default 4000)
 *   STEP_NS   the step in nanoseconds (default 500000: 0.5 ms, 2 kHz)
 *   comp.var  the Real variables to record, "component.variable" (the first dot
 *             ends the component name); default plant.payload.pose[1] to [6]
 *
 * What libcosim does with the SSP (libcosimc's cosim_ssp_fixed_step_execution_create):
 * it loads the SSD, instantiates the FMUs, applies the parameter bindings of the
 * components (its C API has no way to name a parameter set: libcosim applies its
 * default one, which is each component's first binding; our SSD has exactly one per
 * component), makes the connections and uses a fixed-step Jacobi algorithm with the
 * step given here (the SSD's own osp:FixedStepAlgorithm is overridden).
 * The first cosim_execution_step call initializes the execution (initialization mode,
 * start values, connections resolved) and then takes the first step.
 *
 * Time alignment: a row holds the values the last-value observer saw after the step
 * that ended at "time" (libcosim's integer time in ns, printed in seconds: ns / 1e9).
 * The first row is t = STEP_NS (no row for t = 0: the execution is initialized by
 * the first step, so nothing can be read before it).
 *
 * The declarations below are our own minimal ones. They follow libcosimc's public C
 * API (include/cosim.h of open-simulation-platform/libcosimc: the types, enum values,
 * struct layouts and prototypes of the functions called here) and must match the
 * libcosimc.so this is linked with (the one in the libcosimpy 0.0.6 wheel).
 *
 * Exit status: 0 on success, 1 on a libcosim error (cosim_last_error_message() is
 * printed), 2 on a usage or I/O error.
 */
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---------------------------------------------------------------- libcosimc's C API */
typedef int64_t cosim_time_point; /* ns */
typedef int64_t cosim_duration;   /* ns */
typedef uint32_t cosim_value_reference;
typedef int cosim_slave_index;

typedef struct cosim_execution_s cosim_execution;
typedef struct cosim_observer_s cosim_observer;

typedef enum { /* cosim_variable_type */
    COSIM_VARIABLE_TYPE_REAL = 0,
    COSIM_VARIABLE_TYPE_INTEGER = 1,
    COSIM_VARIABLE_TYPE_STRING = 2,
    COSIM_VARIABLE_TYPE_BOOLEAN = 3
} cosim_variable_type;

typedef enum { /* cosim_execution_state */
    COSIM_EXECUTION_STOPPED = 0,
    COSIM_EXECUTION_RUNNING = 1,
    COSIM_EXECUTION_ERROR = 2
} cosim_execution_state;

typedef enum { /* cosim_log_severity_level */
    COSIM_LOG_SEVERITY_TRACE = 0,
    COSIM_LOG_SEVERITY_DEBUG = 1,
    COSIM_LOG_SEVERITY_INFO = 2,
    COSIM_LOG_SEVERITY_WARNING = 3,
    COSIM_LOG_SEVERITY_ERROR = 4,
    COSIM_LOG_SEVERITY_FATAL = 5
} cosim_log_severity_level;

#define COSIM_NAME_MAX_SIZE 1024 /* SLAVE_NAME_MAX_SIZE */

typedef struct {
    char name[COSIM_NAME_MAX_SIZE];
    cosim_value_reference reference;
    int type;        /* cosim_variable_type */
    int causality;   /* cosim_variable_causality */
    int variability; /* cosim_variable_variability */
} cosim_variable_description;

typedef struct {
    char name[COSIM_NAME_MAX_SIZE];
    cosim_slave_index index;
} cosim_slave_info;

typedef struct {
    cosim_time_point current_time;
    int state; /* cosim_execution_state */
    int error_code;
    double total_average_real_time_factor;
    double rolling_average_real_time_factor;
    double real_time_factor_target;
    int is_real_time_simulation;
    int steps_to_monitor;
} cosim_execution_status;

typedef struct {
    int major;
    int minor;
    int patch;
} cosim_version;

const char* cosim_last_error_message(void);
int cosim_last_error_code(void); /* cosim_errc */
void cosim_log_set_output_level(cosim_log_severity_level level);
cosim_version cosim_libcosim_version(void);
cosim_version cosim_libcosimc_version(void);

cosim_execution* cosim_ssp_fixed_step_execution_create(const char* sspDir, bool startTimeDefined,
                                                       cosim_time_point startTime, cosim_duration stepSize);
int cosim_execution_destroy(cosim_execution* execution);
size_t cosim_execution_get_num_slaves(cosim_execution* execution);
int cosim_execution_get_slave_infos(cosim_execution* execution, cosim_slave_info infos[], size_t numSlaves);
int cosim_slave_get_num_variables(cosim_execution* execution, cosim_slave_index slave);
int cosim_slave_get_variables(cosim_execution* execution, cosim_slave_index slave,
                              cosim_variable_description variables[], size_t numVariables);
int cosim_execution_step(cosim_execution* execution, size_t numSteps);
int cosim_execution_get_status(cosim_execution* execution, cosim_execution_status* status);

cosim_observer* cosim_last_value_observer_create(void);
int cosim_execution_add_observer(cosim_execution* execution, cosim_observer* observer);
int cosim_observer_slave_get_real(cosim_observer* observer, cosim_slave_index slave,
                                  const cosim_value_reference variables[], size_t nv, double values[]);
int cosim_observer_destroy(cosim_observer* observer);
/* ---------------------------------------------------------------- end of libcosimc's C API */

static const char* const DEFAULT_VARIABLES[] = {
    "plant.payload.pose[1]", "plant.payload.pose[2]", "plant.payload.pose[3]",
    "plant.payload.pose[4]", "plant.payload.pose[5]", "plant.payload.pose[6]",
};

typedef struct {
    const char* name; /* "component.variable" */
    cosim_slave_index slave;
    cosim_value_reference ref;
} variable;

static int fail(const char* what)
{
    fprintf(stderr, "libcosimc_run: %s failed (cosim error %d): %s\n", what, cosim_last_error_code(),
            cosim_last_error_message());
    return 1;
}

/* Find "component.variable" among the execution's slaves; 0 on success. */
static int look_up(cosim_execution* ex, const cosim_slave_info* slaves, size_t n_slaves, variable* v)
{
    const char* dot = strchr(v->name, '.');
    if (dot == NULL) {
        fprintf(stderr, "libcosimc_run: %s: expected component.variable\n", v->name);
        return 2;
    }
    size_t comp_len = (size_t)(dot - v->name);
    for (size_t i = 0; i < n_slaves; ++i) {
        if (strlen(slaves[i].name) != comp_len || strncmp(slaves[i].name, v->name, comp_len) != 0) continue;
        int n = cosim_slave_get_num_variables(ex, slaves[i].index);
        if (n < 0) return fail("cosim_slave_get_num_variables");
        cosim_variable_description* vars = calloc((size_t)n + 1, sizeof *vars);
        if (vars == NULL) {
            fprintf(stderr, "libcosimc_run: out of memory\n");
            return 2;
        }
        int got = cosim_slave_get_variables(ex, slaves[i].index, vars, (size_t)n);
        if (got < 0) {
            free(vars);
            return fail("cosim_slave_get_variables");
        }
        for (int k = 0; k < got; ++k) {
            if (strcmp(vars[k].name, dot + 1) != 0) continue;
            if (vars[k].type != COSIM_VARIABLE_TYPE_REAL) {
                fprintf(stderr, "libcosimc_run: %s is not a Real variable (type %d)\n", v->name, vars[k].type);
                free(vars);
                return 2;
            }
            v->slave = slaves[i].index;
            v->ref = vars[k].reference;
            free(vars);
            return 0;
        }
        free(vars);
        fprintf(stderr, "libcosimc_run: component %.*s has no variable %s\n", (int)comp_len, v->name, dot + 1);
        return 2;
    }
    fprintf(stderr, "libcosimc_run: no component %.*s in the system\n", (int)comp_len, v->name);
    return 2;
}

int main(int argc, char** argv)
{
    if (argc < 3) {
        fprintf(stderr, "usage: %s SSP OUT.csv [STEPS [STEP_NS [comp.var ...]]]\n", argv[0]);
        return 2;
    }
    const char* ssp = argv[1];
    const char* out_path = argv[2];
    long long steps = argc > 3 ? strtoll(argv[3], NULL, 10) : 4000;
    long long step_ns = argc > 4 ? strtoll(argv[4], NULL, 10) : 500000;
    if (steps <= 0 || step_ns <= 0) {
        fprintf(stderr, "libcosimc_run: STEPS and STEP_NS must be positive integers\n");
        return 2;
    }
    size_t n_vars = argc > 5 ? (size_t)(argc - 5) : sizeof DEFAULT_VARIABLES / sizeof DEFAULT_VARIABLES[0];
    variable* vars = calloc(n_vars, sizeof *vars);
    cosim_value_reference* refs = calloc(n_vars, sizeof *refs);
    double* values = calloc(n_vars, sizeof *values);
    if (vars == NULL || refs == NULL || values == NULL) {
        fprintf(stderr, "libcosimc_run: out of memory\n");
        return 2;
    }
    for (size_t i = 0; i < n_vars; ++i) vars[i].name = argc > 5 ? argv[5 + i] : DEFAULT_VARIABLES[i];

    cosim_log_set_output_level(COSIM_LOG_SEVERITY_ERROR);
    cosim_version lib = cosim_libcosim_version(), libc = cosim_libcosimc_version();
    fprintf(stderr, "libcosimc_run: libcosim %d.%d.%d, libcosimc %d.%d.%d\n", lib.major, lib.minor, lib.patch,
            libc.major, libc.minor, libc.patch);

    cosim_execution* ex = cosim_ssp_fixed_step_execution_create(ssp, false, 0, (cosim_duration)step_ns);
    if (ex == NULL) return fail("cosim_ssp_fixed_step_execution_create");

    size_t n_slaves = cosim_execution_get_num_slaves(ex);
    cosim_slave_info* slaves = calloc(n_slaves + 1, sizeof *slaves);
    if (slaves == NULL) {
        fprintf(stderr, "libcosimc_run: out of memory\n");
        return 2;
    }
    if (cosim_execution_get_slave_infos(ex, slaves, n_slaves) != 0) return fail("cosim_execution_get_slave_infos");
    for (size_t i = 0; i < n_vars; ++i) {
        int rc = look_up(ex, slaves, n_slaves, &vars[i]);
        if (rc != 0) return rc;
    }

    cosim_observer* obs = cosim_last_value_observer_create();
    if (obs == NULL) return fail("cosim_last_value_observer_create");
    if (cosim_execution_add_observer(ex, obs) != 0) return fail("cosim_execution_add_observer");

    FILE* out = fopen(out_path, "w");
    if (out == NULL) {
        perror(out_path);
        return 2;
    }
    fprintf(out, "time");
    for (size_t i = 0; i < n_vars; ++i) fprintf(out, ",%s", vars[i].name);
    fprintf(out, "\n");

    cosim_time_point previous = INT64_MIN;
    for (long long k = 0; k < steps; ++k) {
        if (cosim_execution_step(ex, 1) != 0) {
            fprintf(stderr, "libcosimc_run: at step %lld of %lld:\n", k + 1, steps);
            return fail("cosim_execution_step");
        }
        cosim_execution_status status;
        if (cosim_execution_get_status(ex, &status) != 0) return fail("cosim_execution_get_status");
        if (status.state == COSIM_EXECUTION_ERROR) {
            fprintf(stderr, "libcosimc_run: execution in error state (code %d) after step %lld\n",
                    status.error_code, k + 1);
            return 1;
        }
        if (status.current_time <= previous) {
            fprintf(stderr, "libcosimc_run: time did not advance at step %lld\n", k + 1);
            return 1;
        }
        previous = status.current_time;
        fprintf(out, "%.17g", (double)status.current_time / 1e9);
        /* one call per slave would do; one per variable keeps the bookkeeping trivial */
        for (size_t i = 0; i < n_vars; ++i) {
            refs[0] = vars[i].ref;
            if (cosim_observer_slave_get_real(obs, vars[i].slave, refs, 1, &values[i]) != 0)
                return fail("cosim_observer_slave_get_real");
            fprintf(out, ",%.17g", values[i]);
        }
        fprintf(out, "\n");
    }
    if (fclose(out) != 0) {
        perror(out_path);
        return 2;
    }
    if (cosim_execution_destroy(ex) != 0) return fail("cosim_execution_destroy");
    if (cosim_observer_destroy(obs) != 0) return fail("cosim_observer_destroy");
    free(slaves);
    free(values);
    free(refs);
    free(vars);
    fprintf(stderr, "libcosimc_run: %lld steps, t = %.17g s\n", steps, (double)previous / 1e9);
    return 0;
}
