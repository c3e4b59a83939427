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
#include "driver_fmi2.h"

int main(int argc, char **argv)
{
    struct fmi2_api fmi;
    fmi2DoStepTYPE *do_step;
    fmi2SetDebugLoggingTYPE *set_logging;
    fmi2Component c;
    fmi2ValueReference vr = 0;
    fmi2Real value = 0.0;
    const char *what;
    int k;

    if (argc < 5) usage("misuse_driver SO RESOURCE_URI GUID CASE [VR]");
    what = argv[4];
    if (argc > 5) vr = (fmi2ValueReference)strtoul(argv[5], NULL, 10);
    {
        void *lib = open_binary(argv[1], 0);
        load_fmi2(lib, &fmi);
        do_step = (fmi2DoStepTYPE *)symbol(lib, "fmi2DoStep");
        set_logging = (fmi2SetDebugLoggingTYPE *)symbol(lib, "fmi2SetDebugLogging");
    }
    if (!strcmp(what, "empty-guid")) {
        c = fmi.instantiate("misuse", fmi2CoSimulation, "", argv[2], &driver_callbacks,
                            fmi2False, fmi2False);
        report("fmi2Instantiate", c ? 0 : -1);
        if (c) fmi.free_instance(c);
        return 0;
    }
    c = fmi.instantiate("misuse", fmi2CoSimulation, argv[3], argv[2], &driver_callbacks,
                        fmi2False, fmi2True);
    report("fmi2Instantiate", c ? 0 : -1);
    if (!c) return 1;
    report("fmi2SetupExperiment", fmi.setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    report("fmi2EnterInitializationMode", fmi.enter(c));
    report("fmi2ExitInitializationMode", fmi.exit_init(c));

    if (!strcmp(what, "free-twice")) {
        report("fmi2DoStep", do_step(c, 0.0, 0.01, fmi2True));
        fmi.free_instance(c);
        report("fmi2FreeInstance", 0);
        fmi.free_instance(c); /* again: refused, not a crash */
        report("fmi2FreeInstance (again)", 0);
        report("fmi2DoStep (freed)", do_step(c, 0.01, 0.01, fmi2True));
        report("fmi2GetReal (freed)", fmi.get_real(c, &vr, 1, &value));
        report("fmi2SetReal (freed)", fmi.set_real(c, &vr, 1, &value));
        report("fmi2SetDebugLogging (freed)", set_logging(c, fmi2True, 0, NULL));
        report("fmi2Terminate (freed)", fmi.terminate(c));
        return 0;
    } else if (!strcmp(what, "unknown-instance")) {
        char junk[256];
        memset(junk, 0x55, sizeof junk);
        report("fmi2DoStep (unknown)", do_step((fmi2Component)junk, 0.0, 0.01, fmi2True));
        report("fmi2GetReal (unknown)", fmi.get_real((fmi2Component)junk, &vr, 1, &value));
        fmi.free_instance((fmi2Component)junk);
        report("fmi2FreeInstance (unknown)", 0);
        report("fmi2DoStep (NULL)", do_step(NULL, 0.0, 0.01, fmi2True));
        fmi.free_instance(NULL);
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
        report("fmi2SetReal 1e308", fmi.set_real(c, &vr, 1, &value));
        report("fmi2DoStep", do_step(c, 0.0, 0.01, fmi2True));
    } else {
        usage("unknown CASE");
    }
    report("fmi2Terminate", fmi.terminate(c));
    fmi.free_instance(c);
    return 0;
}
