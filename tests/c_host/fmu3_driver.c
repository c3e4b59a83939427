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
#include "driver_fmi3.h"

int main(int argc, char **argv)
{
    struct options o;
    struct fmi3_api fmi;
    fmi3InstantiateCoSimulationTYPE *instantiate;
    fmi3DoStepTYPE *do_step;
    fmi3Float64 in_values[MAX_VARS], out_values[MAX_VARS];
    fmi3Instance c;
    double t0, h;
    long k;

    parse_options(argc, argv, "--token", OPT_INPUTS, &o);
    t0 = o.t0;
    h = o.h;
    {
        void *lib = open_binary(o.binary, 0);
        instantiate =
            (fmi3InstantiateCoSimulationTYPE *)symbol(lib, "fmi3InstantiateCoSimulation");
        load_fmi3(lib, &fmi);
        do_step = (fmi3DoStepTYPE *)symbol(lib, "fmi3DoStep");
    }
    c = instantiate(o.name, o.id, o.resources, fmi3False, fmi3False, fmi3False, fmi3False,
                    NULL, 0, NULL, log_message, NULL);
    require_instance(c, "fmi3InstantiateCoSimulation");
    CHECK(fmi.enter(c, fmi3False, 0.0, t0, fmi3True, t0 + o.steps * h),
          "fmi3EnterInitializationMode");
    if (o.n_par)
        CHECK(fmi.set_f64(c, o.par_vrs, o.n_par, o.par_values, o.n_par),
              "fmi3SetFloat64 (parameters)");
    if (o.inputs) {
        if (!read_row(o.inputs, o.n_in, in_values)) usage("input file: no rows");
        CHECK(fmi.set_f64(c, o.in_vrs, o.n_in, in_values, o.n_in), "fmi3SetFloat64 (inputs)");
    }
    CHECK(fmi.exit_init(c), "fmi3ExitInitializationMode");

    print_header(o.out_vrs, o.n_out);
    for (k = 0;; k++) {
        double t = t0 + k * h, last;
        fmi3Boolean event = fmi3False, stop = fmi3False, early = fmi3False;
        CHECK(fmi.get_f64(c, o.out_vrs, o.n_out, out_values, o.n_out), "fmi3GetFloat64");
        print_row(t, out_values, o.n_out);
        if (k == o.steps) break;
        if (o.inputs) {
            if (k > 0 && !read_row(o.inputs, o.n_in, in_values)) usage("input file: too few rows");
            CHECK(fmi.set_f64(c, o.in_vrs, o.n_in, in_values, o.n_in), "fmi3SetFloat64 (inputs)");
        }
        CHECK(do_step(c, t, h, fmi3True, &event, &stop, &early, &last), "fmi3DoStep");
        if (stop) {
            fprintf(stderr, DRIVER ": the FMU asked to terminate at t = %.17g s\n", last);
            break;
        }
    }
    CHECK(fmi.terminate(c), "fmi3Terminate");
    fmi.free_instance(c);
    if (o.inputs) fclose(o.inputs);
    return 0;
}
