/*
 * misuse3_driver: the FMI 3.0 counterpart of misuse_driver.c
 * (tests/test_fmi_misuse.py): calls on freed and unknown instances, a step
 * that does not start at the last communication point, an empty
 * instantiation token. One line "<call> <status>" per call (status -1: the
 * call returned NULL); exit 0 when it got through (no crash).
 *
 *     cc -std=c99 -I<site-packages>/fmpy/c-code misuse3_driver.c -o misuse3_driver -ldl
 *     misuse3_driver SO RESOURCE_DIR TOKEN CASE
 *
 * CASE: free-twice, unknown-instance, step-not-at-last-point, empty-token.
 */
#define DRIVER "misuse3_driver"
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

static void report(const char *call, int status)
{
    printf("%s %d\n", call, status);
    fflush(stdout);
}

int main(int argc, char **argv)
{
    fmi3Instance c;
    fmi3ValueReference vr = 0;
    fmi3Float64 value = 0.0, last = 0.0;
    fmi3Boolean event, stop, early;
    const char *what;
    void *lib;

    (void)read_row; /* driver_common.h's, not needed here */
    (void)parse_vrs;
    if (argc < 5) usage("misuse3_driver SO RESOURCE_DIR TOKEN CASE");
    what = argv[4];
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, DRIVER ": error: dlopen failed: %s\n", dlerror());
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
        fmi3FreeInstanceTYPE *free_instance =
            (fmi3FreeInstanceTYPE *)symbol(lib, "fmi3FreeInstance");
        fmi3ResetTYPE *reset = (fmi3ResetTYPE *)symbol(lib, "fmi3Reset");

#define STEP(inst, t) do_step(inst, t, 0.01, fmi3True, &event, &stop, &early, &last)
        if (!strcmp(what, "empty-token")) {
            c = instantiate("misuse", "", argv[2], fmi3False, fmi3False, fmi3False, fmi3False,
                            NULL, 0, NULL, log_message, NULL);
            report("fmi3InstantiateCoSimulation", c ? 0 : -1);
            if (c) free_instance(c);
            return 0;
        }
        c = instantiate("misuse", argv[3], argv[2], fmi3False, fmi3False, fmi3False, fmi3False,
                        NULL, 0, NULL, log_message, NULL);
        report("fmi3InstantiateCoSimulation", c ? 0 : -1);
        if (!c) return 1;
        report("fmi3EnterInitializationMode", enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0));
        report("fmi3ExitInitializationMode", exit_init(c));

        if (!strcmp(what, "free-twice")) {
            report("fmi3DoStep", STEP(c, 0.0));
            free_instance(c);
            report("fmi3FreeInstance", 0);
            free_instance(c); /* again: refused, not a crash */
            report("fmi3FreeInstance (again)", 0);
            report("fmi3DoStep (freed)", STEP(c, 0.01));
            report("fmi3GetFloat64 (freed)", get_real(c, &vr, 1, &value, 1));
            report("fmi3SetFloat64 (freed)", set_real(c, &vr, 1, &value, 1));
            report("fmi3Reset (freed)", reset(c));
            report("fmi3Terminate (freed)", terminate(c));
            return 0;
        } else if (!strcmp(what, "unknown-instance")) {
            char junk[256];
            memset(junk, 0x55, sizeof junk);
            report("fmi3DoStep (unknown)", STEP((fmi3Instance)junk, 0.0));
            report("fmi3GetFloat64 (unknown)", get_real((fmi3Instance)junk, &vr, 1, &value, 1));
            free_instance((fmi3Instance)junk);
            report("fmi3FreeInstance (unknown)", 0);
            report("fmi3DoStep (NULL)", STEP(NULL, 0.0));
            free_instance(NULL);
            report("fmi3FreeInstance (NULL)", 0);
            report("fmi3DoStep (the live one)", STEP(c, 0.0));
        } else if (!strcmp(what, "step-not-at-last-point")) {
            report("fmi3DoStep 0", STEP(c, 0.0));
            report("fmi3DoStep 0.5", STEP(c, 0.5));
        } else {
            usage("unknown CASE");
        }
#undef STEP
        report("fmi3Terminate", terminate(c));
        free_instance(c);
    }
    return 0;
}
