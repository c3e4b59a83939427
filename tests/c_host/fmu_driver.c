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
#include "driver_fmi2.h"

int main(int argc, char **argv)
{
    struct options o;
    struct fmi2_api fmi;
    fmi2DoStepTYPE *do_step;
    fmi2Real in_values[MAX_VARS], out_values[MAX_VARS];
    fmi2Component c;
    double t0, h;
    long k;

    parse_options(argc, argv, "--guid", OPT_LOGGING | OPT_INPUTS, &o);
    t0 = o.t0;
    h = o.h;
    {
        void *lib = open_binary(o.binary, 1);
        load_fmi2(lib, &fmi);
        do_step = (fmi2DoStepTYPE *)symbol(lib, "fmi2DoStep");
    }
    c = fmi.instantiate(o.name, fmi2CoSimulation, o.id, o.resources, &driver_callbacks,
                        fmi2False, o.logging ? fmi2True : fmi2False);
    require_instance(c, "fmi2Instantiate");
    CHECK(fmi.setup(c, fmi2False, 0.0, t0, fmi2True, t0 + o.steps * h), "fmi2SetupExperiment");
    if (o.n_par) CHECK(fmi.set_real(c, o.par_vrs, o.n_par, o.par_values), "fmi2SetReal (parameters)");
    CHECK(fmi.enter(c), "fmi2EnterInitializationMode");
    if (o.inputs) {
        if (!read_row(o.inputs, o.n_in, in_values)) usage("input file: no rows");
        CHECK(fmi.set_real(c, o.in_vrs, o.n_in, in_values), "fmi2SetReal (inputs)");
    }
    CHECK(fmi.exit_init(c), "fmi2ExitInitializationMode");

    print_header(o.out_vrs, o.n_out);
    for (k = 0;; k++) {
        double t = t0 + k * h;
        CHECK(fmi.get_real(c, o.out_vrs, o.n_out, out_values), "fmi2GetReal");
        print_row(t, out_values, o.n_out);
        if (k == o.steps) break;
        if (o.inputs) {
            if (k > 0 && !read_row(o.inputs, o.n_in, in_values)) usage("input file: too few rows");
            CHECK(fmi.set_real(c, o.in_vrs, o.n_in, in_values), "fmi2SetReal (inputs)");
        }
        CHECK(do_step(c, t, h, fmi2True), "fmi2DoStep");
    }
    CHECK(fmi.terminate(c), "fmi2Terminate");
    fmi.free_instance(c);
    if (o.inputs) fclose(o.inputs);
    /* The FMU's embedded Python interpreter is not unloaded: no dlclose. */
    return 0;
}
