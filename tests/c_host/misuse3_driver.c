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
#include "driver_fmi3.h"

int main(int argc, char **argv)
{
    struct fmi3_api fmi;
    fmi3InstantiateCoSimulationTYPE *instantiate;
    fmi3DoStepTYPE *do_step;
    fmi3ResetTYPE *reset;
    fmi3Instance c;
    fmi3ValueReference vr = 0;
    fmi3Float64 value = 0.0, last = 0.0;
    fmi3Boolean event, stop, early;
    const char *what;

    if (argc < 5) usage("misuse3_driver SO RESOURCE_DIR TOKEN CASE");
    what = argv[4];
    {
        void *lib = open_binary(argv[1], 0);
        instantiate =
            (fmi3InstantiateCoSimulationTYPE *)symbol(lib, "fmi3InstantiateCoSimulation");
        load_fmi3(lib, &fmi);
        do_step = (fmi3DoStepTYPE *)symbol(lib, "fmi3DoStep");
        reset = (fmi3ResetTYPE *)symbol(lib, "fmi3Reset");
    }
#define STEP(inst, t) do_step(inst, t, 0.01, fmi3True, &event, &stop, &early, &last)
    if (!strcmp(what, "empty-token")) {
        c = instantiate("misuse", "", argv[2], fmi3False, fmi3False, fmi3False, fmi3False,
                        NULL, 0, NULL, log_message, NULL);
        report("fmi3InstantiateCoSimulation", c ? 0 : -1);
        if (c) fmi.free_instance(c);
        return 0;
    }
    c = instantiate("misuse", argv[3], argv[2], fmi3False, fmi3False, fmi3False, fmi3False,
                    NULL, 0, NULL, log_message, NULL);
    report("fmi3InstantiateCoSimulation", c ? 0 : -1);
    if (!c) return 1;
    report("fmi3EnterInitializationMode", fmi.enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0));
    report("fmi3ExitInitializationMode", fmi.exit_init(c));

    if (!strcmp(what, "free-twice")) {
        report("fmi3DoStep", STEP(c, 0.0));
        fmi.free_instance(c);
        report("fmi3FreeInstance", 0);
        fmi.free_instance(c); /* again: refused, not a crash */
        report("fmi3FreeInstance (again)", 0);
        report("fmi3DoStep (freed)", STEP(c, 0.01));
        report("fmi3GetFloat64 (freed)", fmi.get_f64(c, &vr, 1, &value, 1));
        report("fmi3SetFloat64 (freed)", fmi.set_f64(c, &vr, 1, &value, 1));
        report("fmi3Reset (freed)", reset(c));
        report("fmi3Terminate (freed)", fmi.terminate(c));
        return 0;
    } else if (!strcmp(what, "unknown-instance")) {
        char junk[256];
        memset(junk, 0x55, sizeof junk);
        report("fmi3DoStep (unknown)", STEP((fmi3Instance)junk, 0.0));
        report("fmi3GetFloat64 (unknown)", fmi.get_f64((fmi3Instance)junk, &vr, 1, &value, 1));
        fmi.free_instance((fmi3Instance)junk);
        report("fmi3FreeInstance (unknown)", 0);
        report("fmi3DoStep (NULL)", STEP(NULL, 0.0));
        fmi.free_instance(NULL);
        report("fmi3FreeInstance (NULL)", 0);
        report("fmi3DoStep (the live one)", STEP(c, 0.0));
    } else if (!strcmp(what, "step-not-at-last-point")) {
        report("fmi3DoStep 0", STEP(c, 0.0));
        report("fmi3DoStep 0.5", STEP(c, 0.5));
    } else {
        usage("unknown CASE");
    }
#undef STEP
    report("fmi3Terminate", fmi.terminate(c));
    fmi.free_instance(c);
    return 0;
}
