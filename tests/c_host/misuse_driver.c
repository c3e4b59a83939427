/*
 * misuse_driver: an FMI 2.0 host that misuses an FMU on purpose
 * (tests/test_fmi_misuse.py): calls on freed and unknown instances, steps
 * that do not start at the last communication point, an empty GUID, a huge
 * input. It prints one line "<call> <status>" per call (status -1: the call
 * returned NULL) and exits 0 when it got through (no crash), 2 on a usage error.
 *
 *     cc -std=c99 -I<site-packages>/fmpy/c-code misuse_driver.c -o misuse_driver -ldl
 *     misuse_driver SO RESOURCE_URI GUID CASE [VR]
 *
 * CASE: free-twice, unknown-instance, step-not-at-last-point, step-repeated,
 * round-off, empty-guid, huge-input (VR: the value reference of the input set
 * to 1e308).
 */
#define DRIVER "misuse_driver"
#include <stdarg.h>

#include "fmi2FunctionTypes.h"
#include "driver_common.h"

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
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

static void report(const char *call, int status)
{
    printf("%s %d\n", call, status);
    fflush(stdout);
}

int main(int argc, char **argv)
{
    fmi2CallbackFunctions cb;
    fmi2Component c;
    fmi2ValueReference vr = 0;
    fmi2Real value = 0.0;
    const char *what;
    void *lib;
    int k;

    (void)read_row; /* driver_common.h's, not needed here */
    (void)parse_vrs;
    if (argc < 5) usage("misuse_driver SO RESOURCE_URI GUID CASE [VR]");
    what = argv[4];
    if (argc > 5) vr = (fmi2ValueReference)strtoul(argv[5], NULL, 10);
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, DRIVER ": error: dlopen failed: %s\n", dlerror());
        return 1;
    }
    {
        fmi2InstantiateTYPE *instantiate = (fmi2InstantiateTYPE *)symbol(lib, "fmi2Instantiate");
        fmi2SetupExperimentTYPE *setup =
            (fmi2SetupExperimentTYPE *)symbol(lib, "fmi2SetupExperiment");
        fmi2EnterInitializationModeTYPE *enter =
            (fmi2EnterInitializationModeTYPE *)symbol(lib, "fmi2EnterInitializationMode");
        fmi2ExitInitializationModeTYPE *exit_init =
            (fmi2ExitInitializationModeTYPE *)symbol(lib, "fmi2ExitInitializationMode");
        fmi2SetRealTYPE *set_real = (fmi2SetRealTYPE *)symbol(lib, "fmi2SetReal");
        fmi2GetRealTYPE *get_real = (fmi2GetRealTYPE *)symbol(lib, "fmi2GetReal");
        fmi2DoStepTYPE *do_step = (fmi2DoStepTYPE *)symbol(lib, "fmi2DoStep");
        fmi2TerminateTYPE *terminate = (fmi2TerminateTYPE *)symbol(lib, "fmi2Terminate");
        fmi2FreeInstanceTYPE *free_instance =
            (fmi2FreeInstanceTYPE *)symbol(lib, "fmi2FreeInstance");
        fmi2SetDebugLoggingTYPE *set_logging =
            (fmi2SetDebugLoggingTYPE *)symbol(lib, "fmi2SetDebugLogging");

        cb.logger = logger;
        cb.allocateMemory = calloc;
        cb.freeMemory = free;
        cb.stepFinished = NULL;
        cb.componentEnvironment = NULL;

        if (!strcmp(what, "empty-guid")) {
            c = instantiate("misuse", fmi2CoSimulation, "", argv[2], &cb, fmi2False, fmi2False);
            report("fmi2Instantiate", c ? 0 : -1);
            if (c) free_instance(c);
            return 0;
        }
        c = instantiate("misuse", fmi2CoSimulation, argv[3], argv[2], &cb, fmi2False, fmi2True);
        report("fmi2Instantiate", c ? 0 : -1);
        if (!c) return 1;
        report("fmi2SetupExperiment", setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
        report("fmi2EnterInitializationMode", enter(c));
        report("fmi2ExitInitializationMode", exit_init(c));

        if (!strcmp(what, "free-twice")) {
            report("fmi2DoStep", do_step(c, 0.0, 0.01, fmi2True));
            free_instance(c);
            report("fmi2FreeInstance", 0);
            free_instance(c); /* again: refused, not a crash */
            report("fmi2FreeInstance (again)", 0);
            report("fmi2DoStep (freed)", do_step(c, 0.01, 0.01, fmi2True));
            report("fmi2GetReal (freed)", get_real(c, &vr, 1, &value));
            report("fmi2SetReal (freed)", set_real(c, &vr, 1, &value));
            report("fmi2SetDebugLogging (freed)", set_logging(c, fmi2True, 0, NULL));
            report("fmi2Terminate (freed)", terminate(c));
            return 0;
        } else if (!strcmp(what, "unknown-instance")) {
            char junk[256];
            memset(junk, 0x55, sizeof junk);
            report("fmi2DoStep (unknown)", do_step((fmi2Component)junk, 0.0, 0.01, fmi2True));
            report("fmi2GetReal (unknown)", get_real((fmi2Component)junk, &vr, 1, &value));
            free_instance((fmi2Component)junk);
            report("fmi2FreeInstance (unknown)", 0);
            report("fmi2DoStep (NULL)", do_step(NULL, 0.0, 0.01, fmi2True));
            free_instance(NULL);
            report("fmi2FreeInstance (NULL)", 0);
            report("fmi2DoStep (the live one)", do_step(c, 0.0, 0.01, fmi2True));
        } else if (!strcmp(what, "step-not-at-last-point")) {
            report("fmi2DoStep 0", do_step(c, 0.0, 0.01, fmi2True));
            report("fmi2DoStep 0.5", do_step(c, 0.5, 0.01, fmi2True));
        } else if (!strcmp(what, "step-repeated")) {
            report("fmi2DoStep 0", do_step(c, 0.0, 0.01, fmi2True));
            report("fmi2DoStep 0 again", do_step(c, 0.0, 0.01, fmi2True));
        } else if (!strcmp(what, "round-off")) {
            /* t accumulated by the host (t += h) against the FMU's t_k + h */
            double t = 0.0;
            int worst = 0;
            for (k = 0; k < 1000; k++) {
                int s = do_step(c, t, 0.001, fmi2True);
                if (s > worst) worst = s;
                t += 0.001;
            }
            report("fmi2DoStep x1000 (t += h)", worst);
            for (k = 1000; k < 2000; k++) {
                int s = do_step(c, k * 0.001, 0.001, fmi2True);
                if (s > worst) worst = s;
            }
            report("fmi2DoStep x1000 (t = k h)", worst);
        } else if (!strcmp(what, "huge-input")) {
            value = 1e308;
            report("fmi2SetReal 1e308", set_real(c, &vr, 1, &value));
            report("fmi2DoStep", do_step(c, 0.0, 0.01, fmi2True));
        } else {
            usage("unknown CASE");
        }
        report("fmi2Terminate", terminate(c));
        free_instance(c);
    }
    return 0;
}
