/*
 * fmu3_driver: a minimal FMI 3.0 co-simulation host written in C.
 *
 * The FMI 3.0 counterpart of fmu_driver.c (same options, same output): it
 * loads the shared library of an unzipped FMI 3.0 FMU with dlopen,
 * instantiates it for co-simulation, sets Float64 parameters, runs fixed
 * communication steps t0 + k*h and prints the requested Float64 outputs as
 * CSV on stdout. It stops early when an fmi3DoStep sets terminateSimulation.
 * It shows that the moto_cosim FMI 3.0 FMUs run in a host that is not a
 * Python process (tests/test_fmi3.py), with an empty environment (env -i).
 *
 * The FMI 3.0 types come from the standard headers that fmpy ships (fmpy/c-code):
 *
 *     cc -std=c99 -I<site-packages>/fmpy/c-code fmu3_driver.c -o fmu3_driver -ldl
 *
 * Usage:
 *
 *     fmu3_driver --binary SO --resources DIR --token TOKEN --step H --steps N
 *                 [--start T0] [--name INSTANCE]
 *                 [--real VR=VALUE]...          parameters, set in initialization mode
 *                 [--inputs FILE VR,VR,...]     inputs, one CSV row per step
 *                 --outputs VR,VR,...
 *
 * FILE has a header line, then rows "time,v1,...,vm" for k = 0..N-1. Exit
 * status 0 on success, 1 on an FMI error (message on stderr), 2 on a usage
 * error.
 */
#define DRIVER "fmu3_driver"
#include <stdarg.h>

#include "fmi3FunctionTypes.h"
#include "driver_common.h"

static void log_message(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                        fmi3String message)
{
    (void)env;
    fprintf(stderr, "[%s] (status %d): %s\n", category ? category : "", (int)status,
            message ? message : "");
}

int main(int argc, char **argv)
{
    const char *binary = NULL, *resources = NULL, *token = NULL, *name = "instance";
    const char *input_file = NULL;
    double t0 = 0.0, h = 0.0;
    long steps = -1, k;
    fmi3ValueReference par_vrs[MAX_VARS], in_vrs[MAX_VARS], out_vrs[MAX_VARS];
    fmi3Float64 par_values[MAX_VARS], in_values[MAX_VARS], out_values[MAX_VARS];
    size_t n_par = 0, n_in = 0, n_out = 0, i;
    FILE *inputs = NULL;
    void *lib;
    fmi3Instance c;
    int a;

    for (a = 1; a < argc; a++) {
        const char *opt = argv[a];
        if (a + 1 >= argc) usage("every option takes a value");
        if (!strcmp(opt, "--binary")) binary = argv[++a];
        else if (!strcmp(opt, "--resources")) resources = argv[++a];
        else if (!strcmp(opt, "--token")) token = argv[++a];
        else if (!strcmp(opt, "--name")) name = argv[++a];
        else if (!strcmp(opt, "--start")) t0 = strtod(argv[++a], NULL);
        else if (!strcmp(opt, "--step")) h = strtod(argv[++a], NULL);
        else if (!strcmp(opt, "--steps")) steps = strtol(argv[++a], NULL, 10);
        else if (!strcmp(opt, "--outputs")) n_out = parse_vrs(argv[++a], out_vrs);
        else if (!strcmp(opt, "--real")) {
            char *end;
            const char *text = argv[++a];
            if (n_par == MAX_VARS) usage("too many --real options");
            par_vrs[n_par] = (fmi3ValueReference)strtoul(text, &end, 10);
            if (end == text || *end != '=') usage("--real takes VR=VALUE");
            par_values[n_par] = strtod(end + 1, NULL);
            n_par++;
        } else if (!strcmp(opt, "--inputs")) {
            if (a + 2 >= argc) usage("--inputs takes FILE and VR,VR,...");
            input_file = argv[++a];
            n_in = parse_vrs(argv[++a], in_vrs);
        } else usage("unknown option");
    }
    if (!binary || !resources || !token) usage("--binary, --resources and --token are required");
    if (!(h > 0.0) || steps < 0) usage("--step must be > 0 and --steps >= 0");
    if (n_out == 0) usage("--outputs is required");
    if (input_file) {
        static char header[MAX_LINE];
        inputs = fopen(input_file, "r");
        if (!inputs || !fgets(header, sizeof header, inputs)) usage("cannot read the input file");
    }

    lib = dlopen(binary, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "fmu3_driver: error: dlopen failed: %s\n", dlerror());
        return 1;
    }
    {
        fmi3InstantiateCoSimulationTYPE *instantiate =
            (fmi3InstantiateCoSimulationTYPE *)symbol(lib, "fmi3InstantiateCoSimulation");
        fmi3EnterInitializationModeTYPE *enter =
            (fmi3EnterInitializationModeTYPE *)symbol(lib, "fmi3EnterInitializationMode");
        fmi3ExitInitializationModeTYPE *exit_init =
            (fmi3ExitInitializationModeTYPE *)symbol(lib, "fmi3ExitInitializationMode");
        fmi3SetFloat64TYPE *set_real = (fmi3SetFloat64TYPE *)symbol(lib, "fmi3SetFloat64");
        fmi3GetFloat64TYPE *get_real = (fmi3GetFloat64TYPE *)symbol(lib, "fmi3GetFloat64");
        fmi3DoStepTYPE *do_step = (fmi3DoStepTYPE *)symbol(lib, "fmi3DoStep");
        fmi3TerminateTYPE *terminate = (fmi3TerminateTYPE *)symbol(lib, "fmi3Terminate");
        fmi3FreeInstanceTYPE *free_instance = (fmi3FreeInstanceTYPE *)symbol(lib, "fmi3FreeInstance");

        c = instantiate(name, token, resources, fmi3False, fmi3False, fmi3False, fmi3False,
                        NULL, 0, NULL, log_message, NULL);
        if (!c) {
            fprintf(stderr, "fmu3_driver: error: fmi3InstantiateCoSimulation returned NULL "
                            "(the FMU's log above says why)\n");
            return 1;
        }
        CHECK(enter(c, fmi3False, 0.0, t0, fmi3True, t0 + steps * h),
              "fmi3EnterInitializationMode");
        if (n_par) CHECK(set_real(c, par_vrs, n_par, par_values, n_par), "fmi3SetFloat64 (parameters)");
        if (inputs) {
            if (!read_row(inputs, n_in, in_values)) usage("input file: no rows");
            CHECK(set_real(c, in_vrs, n_in, in_values, n_in), "fmi3SetFloat64 (inputs)");
        }
        CHECK(exit_init(c), "fmi3ExitInitializationMode");

        printf("time");
        for (i = 0; i < n_out; i++) printf(",%u", (unsigned)out_vrs[i]);
        printf("\n");
        for (k = 0;; k++) {
            double t = t0 + k * h, last;
            fmi3Boolean event = fmi3False, stop = fmi3False, early = fmi3False;
            CHECK(get_real(c, out_vrs, n_out, out_values, n_out), "fmi3GetFloat64");
            printf("%.17g", t);
            for (i = 0; i < n_out; i++) printf(",%.17g", out_values[i]);
            printf("\n");
            if (k == steps) break;
            if (inputs) {
                if (k > 0 && !read_row(inputs, n_in, in_values)) usage("input file: too few rows");
                CHECK(set_real(c, in_vrs, n_in, in_values, n_in), "fmi3SetFloat64 (inputs)");
            }
            CHECK(do_step(c, t, h, fmi3True, &event, &stop, &early, &last), "fmi3DoStep");
            if (stop) {
                fprintf(stderr, "fmu3_driver: the FMU asked to terminate at t = %.17g s\n", last);
                break;
            }
        }
        CHECK(terminate(c), "fmi3Terminate");
        free_instance(c);
    }
    if (inputs) fclose(inputs);
    return 0;
}
