/*
 * ecos_driver: runs an SSP system with ecos's C++ co-simulation engine
 * (libecosc.so from the pip package ecospy) in a process without Python,
 * and prints chosen variables at full precision.
 *
 * The `ecos` command of the same package writes its CSV with
 * std::to_string (6 decimals); this program reads the same engine's values
 * through its C API (the functions ecospy calls with ctypes, whose signatures
 * are declared here), so tests/test_interop.py can compare them to 1e-9.
 * libecosc.so is opened with dlopen; it needs libtbb.so.12 (pip package
 * tbb): run with LD_LIBRARY_PATH=<folder of libtbb.so.12>. Compile with
 *
 *     cc -std=c99 ecos_driver.c -o ecos_driver -ldl
 *
 * Usage:
 *
 *     ecos_driver LIBECOSC SSP STEP STEPS PARAMETER_SET NAME [NAME...]
 *
 * SSP is an .ssp archive or a folder holding SystemStructure.ssd; NAME is
 * "component::variable". Output: a header "time,NAME,..." and STEPS+1 rows,
 * after ecos_simulation_init and after every step. Exit status 0 on
 * success, 1 on an ecos error (its message on stderr), 2 on a usage error.
 */
#include <dlfcn.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *(*create_fn)(const char *, double);
typedef bool (*init_fn)(void *, double, const char *);
typedef double (*step_fn)(void *, size_t);
typedef double (*time_fn)(void *);
typedef bool (*get_real_fn)(void *, const char *, double *);
typedef bool (*terminate_fn)(void *);
typedef void (*destroy_fn)(void *);
typedef const char *(*error_fn)(void);
typedef void (*log_level_fn)(const char *);

static void *lib;

static void *symbol(const char *name)
{
    void *f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, "ecos_driver: error: %s not found: %s\n", name, dlerror());
        exit(1);
    }
    return f;
}

#define SYMBOL(type, name) ((type)(size_t)symbol(name))

int main(int argc, char **argv)
{
    double h, value;
    long steps, k;
    int i, n_names;
    const char *parameter_set;
    void *sim;
    create_fn create;
    init_fn init;
    step_fn step;
    time_fn get_time;
    get_real_fn get_real;
    terminate_fn terminate;
    destroy_fn destroy;
    error_fn last_error;

    if (argc < 7) {
        fprintf(stderr, "usage: ecos_driver LIBECOSC SSP STEP STEPS PARAMETER_SET NAME...\n");
        return 2;
    }
    h = strtod(argv[3], NULL);
    steps = strtol(argv[4], NULL, 10);
    parameter_set = argv[5][0] ? argv[5] : NULL;
    n_names = argc - 6;
    if (!(h > 0.0) || steps < 0) {
        fprintf(stderr, "ecos_driver: error: STEP must be > 0 and STEPS >= 0\n");
        return 2;
    }
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "ecos_driver: error: dlopen failed: %s\n", dlerror());
        return 1;
    }
    create = SYMBOL(create_fn, "ecos_simulation_create_from_ssp");
    init = SYMBOL(init_fn, "ecos_simulation_init");
    step = SYMBOL(step_fn, "ecos_simulation_step");
    get_time = SYMBOL(time_fn, "ecos_simulation_get_time");
    get_real = SYMBOL(get_real_fn, "ecos_simulation_get_real");
    terminate = SYMBOL(terminate_fn, "ecos_simulation_terminate");
    destroy = SYMBOL(destroy_fn, "ecos_simulation_destroy");
    last_error = SYMBOL(error_fn, "ecos_last_error_msg");
    SYMBOL(log_level_fn, "ecos_set_log_level")("warn");

    sim = create(argv[2], h);
    if (!sim) {
        fprintf(stderr, "ecos_driver: error: cannot load %s: %s\n", argv[2], last_error());
        return 1;
    }
    if (!init(sim, 0.0, parameter_set)) {
        fprintf(stderr, "ecos_driver: error: init failed: %s\n", last_error());
        return 1;
    }
    printf("time");
    for (i = 0; i < n_names; i++) printf(",%s", argv[6 + i]);
    printf("\n");
    for (k = 0;; k++) {
        printf("%.17g", get_time(sim));
        for (i = 0; i < n_names; i++) {
            if (!get_real(sim, argv[6 + i], &value)) {
                fprintf(stderr, "ecos_driver: error: %s: %s\n", argv[6 + i], last_error());
                return 1;
            }
            printf(",%.17g", value);
        }
        printf("\n");
        if (k == steps) break;
        step(sim, 1);
    }
    if (!terminate(sim)) {
        fprintf(stderr, "ecos_driver: error: terminate failed: %s\n", last_error());
        return 1;
    }
    destroy(sim);
    /* libecosc and the FMUs' embedded interpreter stay loaded: no dlclose. */
    return 0;
}
