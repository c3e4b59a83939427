/*
 * fmu_me_driver: a minimal FMI 2.0 Model Exchange host written in C.
 *
 * It loads the shared library of an (unzipped) FMU with dlopen,
 * instantiates it as fmi2ModelExchange, sets parameters, initializes it
 * (event iteration with fmi2NewDiscreteStates), then integrates its states
 * with the explicit Euler method on the grid t_k = t0 + k*h:
 *
 *     x_{k+1} = x_k + h * f(t_k, x_k)
 *
 * with fmi2SetTime, fmi2SetContinuousStates and fmi2CompletedIntegratorStep
 * at every step; a sign change of an event indicator (or a step event)
 * enters event mode, and terminateSimulation ends the run. It prints the
 * requested outputs as CSV on stdout: the header "time,<vr>,...", one row
 * after initialization and one after every step (and the last one at the
 * event that terminated the run). Exit status 0 on success, 1 on an FMI
 * error (message on stderr), 2 on a usage error. See fmu_driver.c for how
 * the moto_cosim FMUs find Python in a process without it (env -i).
 *
 *     cc -std=c99 -I<site-packages>/fmpy/c-code fmu_me_driver.c -o fmu_me_driver -ldl
 *
 * Usage:
 *
 *     fmu_me_driver --binary SO --resources URI --guid GUID --step H --steps N
 *                   --states NX --indicators NZ [--start T0] [--name INSTANCE]
 *                   [--real VR=VALUE]... --outputs VR,VR,...
 */
#define DRIVER "fmu_me_driver"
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
    double t0 = 0.0, h = 0.0, t;
    long steps = -1, k, nx = -1, nz = -1;
    fmi2ValueReference par_vrs[MAX_VARS], out_vrs[MAX_VARS];
    fmi2Real par_values[MAX_VARS], out_values[MAX_VARS];
    fmi2Real x[MAX_VARS], dx[MAX_VARS], z[MAX_VARS], z_prev[MAX_VARS];
    size_t n_par = 0, n_out = 0, i;
    void *lib;
    fmi2Component c;
    fmi2CallbackFunctions callbacks;
    fmi2EventInfo info;
    int a, terminated = 0;

    (void)read_row; /* driver_common.h: inputs are not read by this driver */
    for (a = 1; a < argc; a++) {
        const char *opt = argv[a];
        if (a + 1 >= argc) usage("every option takes a value");
        if (!strcmp(opt, "--binary")) binary = argv[++a];
        else if (!strcmp(opt, "--resources")) resources = argv[++a];
        else if (!strcmp(opt, "--guid")) guid = argv[++a];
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
            par_vrs[n_par] = (fmi2ValueReference)strtoul(text, &end, 10);
            if (end == text || *end != '=') usage("--real takes VR=VALUE");
            par_values[n_par] = strtod(end + 1, NULL);
            n_par++;
        } else usage("unknown option");
    }
    if (!binary || !resources || !guid) usage("--binary, --resources and --guid are required");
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
        fmi2InstantiateTYPE *instantiate = (fmi2InstantiateTYPE *)symbol(lib, "fmi2Instantiate");
        fmi2SetupExperimentTYPE *setup = (fmi2SetupExperimentTYPE *)symbol(lib, "fmi2SetupExperiment");
        fmi2EnterInitializationModeTYPE *enter =
            (fmi2EnterInitializationModeTYPE *)symbol(lib, "fmi2EnterInitializationMode");
        fmi2ExitInitializationModeTYPE *exit_init =
            (fmi2ExitInitializationModeTYPE *)symbol(lib, "fmi2ExitInitializationMode");
        fmi2SetRealTYPE *set_real = (fmi2SetRealTYPE *)symbol(lib, "fmi2SetReal");
        fmi2GetRealTYPE *get_real = (fmi2GetRealTYPE *)symbol(lib, "fmi2GetReal");
        fmi2NewDiscreteStatesTYPE *new_discrete =
            (fmi2NewDiscreteStatesTYPE *)symbol(lib, "fmi2NewDiscreteStates");
        fmi2EnterContinuousTimeModeTYPE *enter_ct =
            (fmi2EnterContinuousTimeModeTYPE *)symbol(lib, "fmi2EnterContinuousTimeMode");
        fmi2EnterEventModeTYPE *enter_event =
            (fmi2EnterEventModeTYPE *)symbol(lib, "fmi2EnterEventMode");
        fmi2SetTimeTYPE *set_time = (fmi2SetTimeTYPE *)symbol(lib, "fmi2SetTime");
        fmi2GetContinuousStatesTYPE *get_x =
            (fmi2GetContinuousStatesTYPE *)symbol(lib, "fmi2GetContinuousStates");
        fmi2SetContinuousStatesTYPE *set_x =
            (fmi2SetContinuousStatesTYPE *)symbol(lib, "fmi2SetContinuousStates");
        fmi2GetDerivativesTYPE *get_dx = (fmi2GetDerivativesTYPE *)symbol(lib, "fmi2GetDerivatives");
        fmi2GetEventIndicatorsTYPE *get_z =
            (fmi2GetEventIndicatorsTYPE *)symbol(lib, "fmi2GetEventIndicators");
        fmi2CompletedIntegratorStepTYPE *completed =
            (fmi2CompletedIntegratorStepTYPE *)symbol(lib, "fmi2CompletedIntegratorStep");
        fmi2TerminateTYPE *terminate = (fmi2TerminateTYPE *)symbol(lib, "fmi2Terminate");
        fmi2FreeInstanceTYPE *free_instance = (fmi2FreeInstanceTYPE *)symbol(lib, "fmi2FreeInstance");

        callbacks.logger = logger;
        callbacks.allocateMemory = calloc;
        callbacks.freeMemory = free;
        callbacks.stepFinished = NULL;
        callbacks.componentEnvironment = NULL;

        c = instantiate(name, fmi2ModelExchange, guid, resources, &callbacks, fmi2False,
                        fmi2False);
        if (!c) {
            fprintf(stderr, DRIVER ": error: fmi2Instantiate returned NULL (the FMU's log "
                            "above says why)\n");
            return 1;
        }
        CHECK(setup(c, fmi2False, 0.0, t0, fmi2False, 0.0), "fmi2SetupExperiment");
        if (n_par) CHECK(set_real(c, par_vrs, n_par, par_values), "fmi2SetReal");
        CHECK(enter(c), "fmi2EnterInitializationMode");
        CHECK(exit_init(c), "fmi2ExitInitializationMode");
        info.newDiscreteStatesNeeded = fmi2True;
        info.terminateSimulation = fmi2False;
        while (info.newDiscreteStatesNeeded && !info.terminateSimulation)
            CHECK(new_discrete(c, &info), "fmi2NewDiscreteStates");
        terminated = info.terminateSimulation != fmi2False;
        CHECK(enter_ct(c), "fmi2EnterContinuousTimeMode");
        CHECK(get_x(c, x, (size_t)nx), "fmi2GetContinuousStates");
        CHECK(get_z(c, z_prev, (size_t)nz), "fmi2GetEventIndicators");

        printf("time");
        for (i = 0; i < n_out; i++) printf(",%u", (unsigned)out_vrs[i]);
        printf("\n");
        CHECK(get_real(c, out_vrs, n_out, out_values), "fmi2GetReal");
        printf("%.17g", t0);
        for (i = 0; i < n_out; i++) printf(",%.17g", out_values[i]);
        printf("\n");

        for (k = 0; k < steps && !terminated; k++) {
            fmi2Boolean step_event = fmi2False, stop = fmi2False;
            int crossed = 0;
            t = t0 + (double)k * h;
            CHECK(set_time(c, t), "fmi2SetTime");
            CHECK(set_x(c, x, (size_t)nx), "fmi2SetContinuousStates");
            CHECK(get_dx(c, dx, (size_t)nx), "fmi2GetDerivatives");
            for (i = 0; i < (size_t)nx; i++) x[i] = x[i] + h * dx[i];
            t = t0 + (double)(k + 1) * h; /* never accumulated */
            CHECK(set_time(c, t), "fmi2SetTime");
            CHECK(set_x(c, x, (size_t)nx), "fmi2SetContinuousStates");
            CHECK(completed(c, fmi2True, &step_event, &stop), "fmi2CompletedIntegratorStep");
            CHECK(get_z(c, z, (size_t)nz), "fmi2GetEventIndicators");
            for (i = 0; i < (size_t)nz; i++) {
                if ((z_prev[i] > 0.0) != (z[i] > 0.0)) crossed = 1;
                z_prev[i] = z[i];
            }
            if (stop) terminated = 1;
            if (!terminated && (crossed || step_event)) {
                CHECK(enter_event(c), "fmi2EnterEventMode");
                info.newDiscreteStatesNeeded = fmi2True;
                info.terminateSimulation = fmi2False;
                while (info.newDiscreteStatesNeeded && !info.terminateSimulation)
                    CHECK(new_discrete(c, &info), "fmi2NewDiscreteStates");
                if (info.terminateSimulation) terminated = 1;
                else {
                    CHECK(enter_ct(c), "fmi2EnterContinuousTimeMode");
                    if (info.valuesOfContinuousStatesChanged)
                        CHECK(get_x(c, x, (size_t)nx), "fmi2GetContinuousStates");
                }
            }
            CHECK(get_real(c, out_vrs, n_out, out_values), "fmi2GetReal");
            printf("%.17g", t);
            for (i = 0; i < n_out; i++) printf(",%.17g", out_values[i]);
            printf("\n");
        }
        if (terminated) fprintf(stderr, DRIVER ": the FMU asked to terminate the simulation\n");
        CHECK(terminate(c), "fmi2Terminate");
        free_instance(c);
    }
    dlclose(lib);
    return 0;
}
