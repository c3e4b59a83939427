/*
 * fmu_driver: a minimal FMI 2.0 co-simulation host written in C.
 *
 * It loads the shared library of an (unzipped) FMU with dlopen, instantiates
 * it, sets parameters, runs fixed communication steps t0 + k*h and prints the
 * requested outputs as CSV on stdout. It exists to show that the moto_cosim
 * FMUs run in a host that is not a Python process (tests/test_interop.py).
 *
 * The FMI 2.0 types come from the standard headers that fmpy ships in its
 * package directory (fmpy/c-code): compile with
 *
 *     cc -std=c99 -I<site-packages>/fmpy/c-code fmu_driver.c -o fmu_driver -ldl
 *
 * Usage:
 *
 *     fmu_driver --binary SO --resources URI --guid GUID --step H --steps N
 *                [--start T0] [--name INSTANCE] [--logging 0|1]
 *                [--real VR=VALUE]...          parameters, set before initialization
 *                [--inputs FILE VR,VR,...]     inputs, one CSV row per step (see below)
 *                --outputs VR,VR,...
 *
 * FILE has a header line, then rows "time,v1,...,vm" for k = 0..N-1: row k is
 * set before the step from t_k (row 0 also in initialization mode). The
 * output has the header "time,<vr>,..." and N+1 rows: after
 * fmi2ExitInitializationMode and after every fmi2DoStep. Exit status 0 on
 * success, 1 on an FMI error (message on stderr), 2 on a usage error.
 *
 * The moto_cosim FMUs carry their own native runtime: in a process without
 * Python (this one) the FMU binary loads the shared libpython recorded when
 * it was built and starts the interpreter itself, so this program runs them
 * with an empty environment (env -i): no LD_PRELOAD, PATH, PYTHONHOME or
 * PYTHONPATH. MOTO_COSIM_LIBPYTHON (and MOTO_COSIM_PYTHONHOME) name another
 * Python installation. Only an FMU built with pythonfmu's stock wrapper
 * ('moto-cosim build --runtime pythonfmu') still needs
 * LD_PRELOAD=<prefix>/lib/libpython3.X.so and the wanted python3 first on
 * PATH (or PYTHONHOME set).
 */
#define DRIVER "fmu_driver"
#include <stdarg.h>

#include "fmi2FunctionTypes.h"
#include "driver_common.h"

static void logger(fmi2ComponentEnvironment env, fmi2String instance,
                   fmi2Status status, fmi2String category, fmi2String message, ...)
{
    va_list args;
    (void)env;
    fprintf(stderr, "[%s] %s (status %d): ", category ? category : "",
            instance ? instance : "", (int)status);
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fputc('\n', stderr);
}

int main(int argc, char **argv)
{
    const char *binary = NULL, *resources = NULL, *guid = NULL, *name = "instance";
    const char *input_file = NULL;
    double t0 = 0.0, h = 0.0;
    long steps = -1, k;
    fmi2ValueReference par_vrs[MAX_VARS], in_vrs[MAX_VARS], out_vrs[MAX_VARS];
    fmi2Real par_values[MAX_VARS], in_values[MAX_VARS], out_values[MAX_VARS];
    size_t n_par = 0, n_in = 0, n_out = 0, i;
    FILE *inputs = NULL;
    void *lib;
    fmi2Component c;
    fmi2CallbackFunctions callbacks;
    int a;
    fmi2Boolean logging = fmi2False;

    for (a = 1; a < argc; a++) {
        const char *opt = argv[a];
        if (a + 1 >= argc) usage("every option takes a value");
        if (!strcmp(opt, "--binary")) binary = argv[++a];
        else if (!strcmp(opt, "--resources")) resources = argv[++a];
        else if (!strcmp(opt, "--guid")) guid = argv[++a];
        else if (!strcmp(opt, "--name")) name = argv[++a];
        else if (!strcmp(opt, "--logging")) logging = atoi(argv[++a]) ? fmi2True : fmi2False;
        else if (!strcmp(opt, "--start")) t0 = strtod(argv[++a], NULL);
        else if (!strcmp(opt, "--step")) h = strtod(argv[++a], NULL);
        else if (!strcmp(opt, "--steps")) steps = strtol(argv[++a], NULL, 10);
        else if (!strcmp(opt, "--outputs")) n_out = parse_vrs(argv[++a], out_vrs);
        else if (!strcmp(opt, "--real")) {
            char *end;
            const char *text = argv[++a];
            if (n_par == MAX_VARS) usage("too many --real options");
            par_vrs[n_par] = (fmi2ValueReference)strtoul(text, &end, 10);
            if (end == text || *end != '=') usage("--real takes VR=VALUE");
            par_values[n_par] = strtod(end + 1, NULL);
            n_par++;
        } else if (!strcmp(opt, "--inputs")) {
            if (a + 2 >= argc) usage("--inputs takes FILE and VR,VR,...");
            input_file = argv[++a];
            n_in = parse_vrs(argv[++a], in_vrs);
        } else usage("unknown option");
    }
    if (!binary || !resources || !guid) usage("--binary, --resources and --guid are required");
    if (!(h > 0.0) || steps < 0) usage("--step must be > 0 and --steps >= 0");
    if (n_out == 0) usage("--outputs is required");

    if (input_file) {
        static char header[MAX_LINE];
        inputs = fopen(input_file, "r");
        if (!inputs || !fgets(header, sizeof header, inputs)) usage("cannot read the input file");
    }

    lib = dlopen(binary, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        const char *why = dlerror();
        fprintf(stderr, "fmu_driver: error: dlopen failed: %s\n", why);
        if (strstr(why, "undefined symbol: _Py") || strstr(why, "undefined symbol: Py"))
            fprintf(stderr, "fmu_driver: hint: an FMU with pythonfmu's stock wrapper needs "
                            "the Python C-API: run with LD_PRELOAD=<prefix>/lib/libpython3.X.so\n");
        return 1;
    }
    {
        fmi2InstantiateTYPE *instantiate = (fmi2InstantiateTYPE *)symbol(lib, "fmi2Instantiate");
        fmi2SetupExperimentTYPE *setup = (fmi2SetupExperimentTYPE *)symbol(lib, "fmi2SetupExperiment");
        fmi2EnterInitializationModeTYPE *enter =
            (fmi2EnterInitializationModeTYPE *)symbol(lib, "fmi2EnterInitializationMode");
        fmi2ExitInitializationModeTYPE *exit_init =
            (fmi2ExitInitializationModeTYPE *)symbol(lib, "fmi2ExitInitializationMode");
        fmi2SetRealTYPE *set_real = (fmi2SetRealTYPE *)symbol(lib, "fmi2SetReal");
        fmi2GetRealTYPE *get_real = (fmi2GetRealTYPE *)symbol(lib, "fmi2GetReal");
        fmi2DoStepTYPE *do_step = (fmi2DoStepTYPE *)symbol(lib, "fmi2DoStep");
        fmi2TerminateTYPE *terminate = (fmi2TerminateTYPE *)symbol(lib, "fmi2Terminate");
        fmi2FreeInstanceTYPE *free_instance = (fmi2FreeInstanceTYPE *)symbol(lib, "fmi2FreeInstance");

        callbacks.logger = logger;
        callbacks.allocateMemory = calloc;
        callbacks.freeMemory = free;
        callbacks.stepFinished = NULL;
        callbacks.componentEnvironment = NULL;

        c = instantiate(name, fmi2CoSimulation, guid, resources, &callbacks, fmi2False, logging);
        if (!c) {
            fprintf(stderr, "fmu_driver: error: fmi2Instantiate returned NULL (the FMU's "
                            "log above says why)\n");
            return 1;
        }
        CHECK(setup(c, fmi2False, 0.0, t0, fmi2True, t0 + steps * h), "fmi2SetupExperiment");
        if (n_par) CHECK(set_real(c, par_vrs, n_par, par_values), "fmi2SetReal (parameters)");
        CHECK(enter(c), "fmi2EnterInitializationMode");
        if (inputs) {
            if (!read_row(inputs, n_in, in_values)) usage("input file: no rows");
            CHECK(set_real(c, in_vrs, n_in, in_values), "fmi2SetReal (inputs)");
        }
        CHECK(exit_init(c), "fmi2ExitInitializationMode");

        printf("time");
        for (i = 0; i < n_out; i++) printf(",%u", (unsigned)out_vrs[i]);
        printf("\n");
        for (k = 0;; k++) {
            double t = t0 + k * h;
            CHECK(get_real(c, out_vrs, n_out, out_values), "fmi2GetReal");
            printf("%.17g", t);
            for (i = 0; i < n_out; i++) printf(",%.17g", out_values[i]);
            printf("\n");
            if (k == steps) break;
            if (inputs) {
                if (k > 0 && !read_row(inputs, n_in, in_values)) usage("input file: too few rows");
                CHECK(set_real(c, in_vrs, n_in, in_values), "fmi2SetReal (inputs)");
            }
            CHECK(do_step(c, t, h, fmi2True), "fmi2DoStep");
        }
        CHECK(terminate(c), "fmi2Terminate");
        free_instance(c);
    }
    if (inputs) fclose(inputs);
    /* The FMU's embedded Python interpreter is not unloaded: no dlclose. */
    return 0;
}
