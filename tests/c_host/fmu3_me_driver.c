/*
 * fmu3_me_driver: a minimal FMI 3.0 Model Exchange host written in C.
 *
 * The FMI 3.0 counterpart of fmu_me_driver.c (same options, same output):
 * fmi3InstantiateModelExchange, Float64 parameters set before
 * initialization, event iteration with fmi3UpdateDiscreteStates, then the
 * explicit Euler method on t_k = t0 + k*h with fmi3SetTime,
 * fmi3SetContinuousStates, fmi3CompletedIntegratorStep and the event
 * indicators' sign changes; terminateSimulation ends the run.
 *
 *     cc -std=c99 -I<site-packages>/fmpy/c-code fmu3_me_driver.c -o fmu3_me_driver -ldl
 *
 * Usage:
 *
 *     fmu3_me_driver --binary SO --resources DIR --token TOKEN --step H --steps N
 *                    --states NX --indicators NZ [--start T0] [--name INSTANCE]
 *                    [--real VR=VALUE]... --outputs VR,VR,...
 */
#define DRIVER "fmu3_me_driver"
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
    double t0 = 0.0, h = 0.0, t;
    long steps = -1, k, nx = -1, nz = -1;
    fmi3ValueReference par_vrs[MAX_VARS], out_vrs[MAX_VARS];
    fmi3Float64 par_values[MAX_VARS], out_values[MAX_VARS];
    fmi3Float64 x[MAX_VARS], dx[MAX_VARS], z[MAX_VARS], z_prev[MAX_VARS];
    size_t n_par = 0, n_out = 0, i;
    void *lib;
    fmi3Instance c;
    fmi3Boolean need, terminate_now, nominals, values_changed, next_defined;
    fmi3Float64 next_time;
    int a, terminated = 0;

    (void)read_row; /* driver_common.h: inputs are not read by this driver */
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
        else if (!strcmp(opt, "--states")) nx = strtol(argv[++a], NULL, 10);
        else if (!strcmp(opt, "--indicators")) nz = strtol(argv[++a], NULL, 10);
        else if (!strcmp(opt, "--outputs")) n_out = parse_vrs(argv[++a], out_vrs);
        else if (!strcmp(opt, "--real")) {
            char *end;
            const char *text = argv[++a];
            if (n_par == MAX_VARS) usage("too many --real options");
            par_vrs[n_par] = (fmi3ValueReference)strtoul(text, &end, 10);
            if (end == text || *end != '=') usage("--real takes VR=VALUE");
            par_values[n_par] = strtod(end + 1, NULL);
            n_par++;
        } else usage("unknown option");
    }
    if (!binary || !resources || !token) usage("--binary, --resources and --token are required");
    if (!(h > 0.0) || steps < 0) usage("--step must be > 0 and --steps >= 0");
    if (nx < 0 || nx > MAX_VARS || nz < 0 || nz > MAX_VARS)
        usage("--states and --indicators must be in 0..64");
    if (n_out == 0) usage("--outputs is required");

    lib = dlopen(binary, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, DRIVER ": error: dlopen failed: %s\n", dlerror());
        return 1;
    }
    {
        fmi3InstantiateModelExchangeTYPE *instantiate =
            (fmi3InstantiateModelExchangeTYPE *)symbol(lib, "fmi3InstantiateModelExchange");
        fmi3EnterInitializationModeTYPE *enter =
            (fmi3EnterInitializationModeTYPE *)symbol(lib, "fmi3EnterInitializationMode");
        fmi3ExitInitializationModeTYPE *exit_init =
            (fmi3ExitInitializationModeTYPE *)symbol(lib, "fmi3ExitInitializationMode");
        fmi3SetFloat64TYPE *set_f64 = (fmi3SetFloat64TYPE *)symbol(lib, "fmi3SetFloat64");
        fmi3GetFloat64TYPE *get_f64 = (fmi3GetFloat64TYPE *)symbol(lib, "fmi3GetFloat64");
        fmi3UpdateDiscreteStatesTYPE *update =
            (fmi3UpdateDiscreteStatesTYPE *)symbol(lib, "fmi3UpdateDiscreteStates");
        fmi3EnterContinuousTimeModeTYPE *enter_ct =
            (fmi3EnterContinuousTimeModeTYPE *)symbol(lib, "fmi3EnterContinuousTimeMode");
        fmi3EnterEventModeTYPE *enter_event =
            (fmi3EnterEventModeTYPE *)symbol(lib, "fmi3EnterEventMode");
        fmi3SetTimeTYPE *set_time = (fmi3SetTimeTYPE *)symbol(lib, "fmi3SetTime");
        fmi3GetContinuousStatesTYPE *get_x =
            (fmi3GetContinuousStatesTYPE *)symbol(lib, "fmi3GetContinuousStates");
        fmi3SetContinuousStatesTYPE *set_x =
            (fmi3SetContinuousStatesTYPE *)symbol(lib, "fmi3SetContinuousStates");
        fmi3GetContinuousStateDerivativesTYPE *get_dx =
            (fmi3GetContinuousStateDerivativesTYPE *)symbol(lib,
                                                            "fmi3GetContinuousStateDerivatives");
        fmi3GetEventIndicatorsTYPE *get_z =
            (fmi3GetEventIndicatorsTYPE *)symbol(lib, "fmi3GetEventIndicators");
        fmi3CompletedIntegratorStepTYPE *completed =
            (fmi3CompletedIntegratorStepTYPE *)symbol(lib, "fmi3CompletedIntegratorStep");
        fmi3TerminateTYPE *terminate = (fmi3TerminateTYPE *)symbol(lib, "fmi3Terminate");
        fmi3FreeInstanceTYPE *free_instance = (fmi3FreeInstanceTYPE *)symbol(lib, "fmi3FreeInstance");

        c = instantiate(name, token, resources, fmi3False, fmi3False, NULL, log_message);
        if (!c) {
            fprintf(stderr, DRIVER ": error: fmi3InstantiateModelExchange returned NULL (the "
                            "FMU's log above says why)\n");
            return 1;
        }
        if (n_par) CHECK(set_f64(c, par_vrs, n_par, par_values, n_par), "fmi3SetFloat64");
        CHECK(enter(c, fmi3False, 0.0, t0, fmi3False, 0.0), "fmi3EnterInitializationMode");
        CHECK(exit_init(c), "fmi3ExitInitializationMode");
        need = fmi3True;
        terminate_now = fmi3False;
        while (need && !terminate_now)
            CHECK(update(c, &need, &terminate_now, &nominals, &values_changed, &next_defined,
                         &next_time), "fmi3UpdateDiscreteStates");
        terminated = terminate_now != fmi3False;
        CHECK(enter_ct(c), "fmi3EnterContinuousTimeMode");
        CHECK(get_x(c, x, (size_t)nx), "fmi3GetContinuousStates");
        CHECK(get_z(c, z_prev, (size_t)nz), "fmi3GetEventIndicators");

        printf("time");
        for (i = 0; i < n_out; i++) printf(",%u", (unsigned)out_vrs[i]);
        printf("\n");
        CHECK(get_f64(c, out_vrs, n_out, out_values, n_out), "fmi3GetFloat64");
        printf("%.17g", t0);
        for (i = 0; i < n_out; i++) printf(",%.17g", out_values[i]);
        printf("\n");

        for (k = 0; k < steps && !terminated; k++) {
            fmi3Boolean step_event = fmi3False, stop = fmi3False;
            int crossed = 0;
            t = t0 + (double)k * h;
            CHECK(set_time(c, t), "fmi3SetTime");
            CHECK(set_x(c, x, (size_t)nx), "fmi3SetContinuousStates");
            CHECK(get_dx(c, dx, (size_t)nx), "fmi3GetContinuousStateDerivatives");
            for (i = 0; i < (size_t)nx; i++) x[i] = x[i] + h * dx[i];
            t = t0 + (double)(k + 1) * h; /* never accumulated */
            CHECK(set_time(c, t), "fmi3SetTime");
            CHECK(set_x(c, x, (size_t)nx), "fmi3SetContinuousStates");
            CHECK(completed(c, fmi3True, &step_event, &stop), "fmi3CompletedIntegratorStep");
            CHECK(get_z(c, z, (size_t)nz), "fmi3GetEventIndicators");
            for (i = 0; i < (size_t)nz; i++) {
                if ((z_prev[i] > 0.0) != (z[i] > 0.0)) crossed = 1;
                z_prev[i] = z[i];
            }
            if (stop) terminated = 1;
            if (!terminated && (crossed || step_event)) {
                CHECK(enter_event(c), "fmi3EnterEventMode");
                need = fmi3True;
                terminate_now = fmi3False;
                while (need && !terminate_now)
                    CHECK(update(c, &need, &terminate_now, &nominals, &values_changed,
                                 &next_defined, &next_time), "fmi3UpdateDiscreteStates");
                if (terminate_now) terminated = 1;
                else {
                    CHECK(enter_ct(c), "fmi3EnterContinuousTimeMode");
                    if (values_changed) CHECK(get_x(c, x, (size_t)nx), "fmi3GetContinuousStates");
                }
            }
            CHECK(get_f64(c, out_vrs, n_out, out_values, n_out), "fmi3GetFloat64");
            printf("%.17g", t);
            for (i = 0; i < n_out; i++) printf(",%.17g", out_values[i]);
            printf("\n");
        }
        if (terminated) fprintf(stderr, DRIVER ": the FMU asked to terminate the simulation\n");
        CHECK(terminate(c), "fmi3Terminate");
        free_instance(c);
    }
    dlclose(lib);
    return 0;
}
