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
#include "driver_fmi2.h"

/* Event iteration: fmi2NewDiscreteStates until no new discrete states are
 * needed or the FMU asks to terminate. */
static void iterate_events(fmi2NewDiscreteStatesTYPE *new_discrete, fmi2Component c,
                           fmi2EventInfo *info)
{
    info->newDiscreteStatesNeeded = fmi2True;
    info->terminateSimulation = fmi2False;
    while (info->newDiscreteStatesNeeded && !info->terminateSimulation)
        CHECK(new_discrete(c, info), "fmi2NewDiscreteStates");
}

int main(int argc, char **argv)
{
    struct options o;
    struct fmi2_api fmi;
    double t0, h, t;
    long k;
    size_t nx, nz, i;
    fmi2Real out_values[MAX_VARS];
    fmi2Real x[MAX_VARS], dx[MAX_VARS], z[MAX_VARS], z_prev[MAX_VARS];
    void *lib;
    fmi2Component c;
    fmi2EventInfo info;
    int terminated = 0;

    parse_options(argc, argv, "--guid", OPT_STATES, &o);
    t0 = o.t0;
    h = o.h;
    nx = (size_t)o.nx;
    nz = (size_t)o.nz;
    lib = open_binary(o.binary, 0);
    load_fmi2(lib, &fmi);
    {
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

        c = fmi.instantiate(o.name, fmi2ModelExchange, o.id, o.resources, &driver_callbacks,
                            fmi2False, fmi2False);
        require_instance(c, "fmi2Instantiate");
        CHECK(fmi.setup(c, fmi2False, 0.0, t0, fmi2False, 0.0), "fmi2SetupExperiment");
        if (o.n_par) CHECK(fmi.set_real(c, o.par_vrs, o.n_par, o.par_values), "fmi2SetReal");
        CHECK(fmi.enter(c), "fmi2EnterInitializationMode");
        CHECK(fmi.exit_init(c), "fmi2ExitInitializationMode");
        iterate_events(new_discrete, c, &info);
        terminated = info.terminateSimulation != fmi2False;
        CHECK(enter_ct(c), "fmi2EnterContinuousTimeMode");
        CHECK(get_x(c, x, nx), "fmi2GetContinuousStates");
        CHECK(get_z(c, z_prev, nz), "fmi2GetEventIndicators");

        print_header(o.out_vrs, o.n_out);
        CHECK(fmi.get_real(c, o.out_vrs, o.n_out, out_values), "fmi2GetReal");
        print_row(t0, out_values, o.n_out);

        for (k = 0; k < o.steps && !terminated; k++) {
            fmi2Boolean step_event = fmi2False, stop = fmi2False;
            int crossed = 0;
            t = t0 + (double)k * h;
            CHECK(set_time(c, t), "fmi2SetTime");
            CHECK(set_x(c, x, nx), "fmi2SetContinuousStates");
            CHECK(get_dx(c, dx, nx), "fmi2GetDerivatives");
            for (i = 0; i < nx; i++) x[i] = x[i] + h * dx[i];
            t = t0 + (double)(k + 1) * h; /* never accumulated */
            CHECK(set_time(c, t), "fmi2SetTime");
            CHECK(set_x(c, x, nx), "fmi2SetContinuousStates");
            CHECK(completed(c, fmi2True, &step_event, &stop), "fmi2CompletedIntegratorStep");
            CHECK(get_z(c, z, nz), "fmi2GetEventIndicators");
            for (i = 0; i < nz; i++) {
                if ((z_prev[i] > 0.0) != (z[i] > 0.0)) crossed = 1;
                z_prev[i] = z[i];
            }
            if (stop) terminated = 1;
            if (!terminated && (crossed || step_event)) {
                CHECK(enter_event(c), "fmi2EnterEventMode");
                iterate_events(new_discrete, c, &info);
                if (info.terminateSimulation) terminated = 1;
                else {
                    CHECK(enter_ct(c), "fmi2EnterContinuousTimeMode");
                    if (info.valuesOfContinuousStatesChanged)
                        CHECK(get_x(c, x, nx), "fmi2GetContinuousStates");
                }
            }
            CHECK(fmi.get_real(c, o.out_vrs, o.n_out, out_values), "fmi2GetReal");
            print_row(t, out_values, o.n_out);
        }
        if (terminated) fprintf(stderr, DRIVER ": the FMU asked to terminate the simulation\n");
        CHECK(fmi.terminate(c), "fmi2Terminate");
        fmi.free_instance(c);
    }
    dlclose(lib);
    return 0;
}
