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
#include "driver_fmi3.h"

/* The outputs of fmi3UpdateDiscreteStates. */
struct discrete {
    fmi3Boolean need, terminate_now, nominals, values_changed, next_defined;
    fmi3Float64 next_time;
};

/* Event iteration: fmi3UpdateDiscreteStates until no new discrete states
 * are needed or the FMU asks to terminate. */
static void iterate_events(fmi3UpdateDiscreteStatesTYPE *update, fmi3Instance c,
                           struct discrete *d)
{
    d->need = fmi3True;
    d->terminate_now = fmi3False;
    while (d->need && !d->terminate_now)
        CHECK(update(c, &d->need, &d->terminate_now, &d->nominals, &d->values_changed,
                     &d->next_defined, &d->next_time), "fmi3UpdateDiscreteStates");
}

int main(int argc, char **argv)
{
    struct options o;
    struct fmi3_api fmi;
    double t0, h, t;
    long k;
    size_t nx, nz, i;
    fmi3Float64 out_values[MAX_VARS];
    fmi3Float64 x[MAX_VARS], dx[MAX_VARS], z[MAX_VARS], z_prev[MAX_VARS];
    void *lib;
    fmi3Instance c;
    struct discrete d;
    int terminated = 0;

    parse_options(argc, argv, "--token", OPT_STATES, &o);
    t0 = o.t0;
    h = o.h;
    nx = (size_t)o.nx;
    nz = (size_t)o.nz;
    lib = open_binary(o.binary, 0);
    {
        fmi3InstantiateModelExchangeTYPE *instantiate =
            (fmi3InstantiateModelExchangeTYPE *)symbol(lib, "fmi3InstantiateModelExchange");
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
        load_fmi3(lib, &fmi);

        c = instantiate(o.name, o.id, o.resources, fmi3False, fmi3False, NULL, log_message);
        require_instance(c, "fmi3InstantiateModelExchange");
        if (o.n_par)
            CHECK(fmi.set_f64(c, o.par_vrs, o.n_par, o.par_values, o.n_par), "fmi3SetFloat64");
        CHECK(fmi.enter(c, fmi3False, 0.0, t0, fmi3False, 0.0), "fmi3EnterInitializationMode");
        CHECK(fmi.exit_init(c), "fmi3ExitInitializationMode");
        iterate_events(update, c, &d);
        terminated = d.terminate_now != fmi3False;
        CHECK(enter_ct(c), "fmi3EnterContinuousTimeMode");
        CHECK(get_x(c, x, nx), "fmi3GetContinuousStates");
        CHECK(get_z(c, z_prev, nz), "fmi3GetEventIndicators");

        print_header(o.out_vrs, o.n_out);
        CHECK(fmi.get_f64(c, o.out_vrs, o.n_out, out_values, o.n_out), "fmi3GetFloat64");
        print_row(t0, out_values, o.n_out);

        for (k = 0; k < o.steps && !terminated; k++) {
            fmi3Boolean step_event = fmi3False, stop = fmi3False;
            int crossed = 0;
            t = t0 + (double)k * h;
            CHECK(set_time(c, t), "fmi3SetTime");
            CHECK(set_x(c, x, nx), "fmi3SetContinuousStates");
            CHECK(get_dx(c, dx, nx), "fmi3GetContinuousStateDerivatives");
            for (i = 0; i < nx; i++) x[i] = x[i] + h * dx[i];
            t = t0 + (double)(k + 1) * h; /* never accumulated */
            CHECK(set_time(c, t), "fmi3SetTime");
            CHECK(set_x(c, x, nx), "fmi3SetContinuousStates");
            CHECK(completed(c, fmi3True, &step_event, &stop), "fmi3CompletedIntegratorStep");
            CHECK(get_z(c, z, nz), "fmi3GetEventIndicators");
            for (i = 0; i < nz; i++) {
                if ((z_prev[i] > 0.0) != (z[i] > 0.0)) crossed = 1;
                z_prev[i] = z[i];
            }
            if (stop) terminated = 1;
            if (!terminated && (crossed || step_event)) {
                CHECK(enter_event(c), "fmi3EnterEventMode");
                iterate_events(update, c, &d);
                if (d.terminate_now) terminated = 1;
                else {
                    CHECK(enter_ct(c), "fmi3EnterContinuousTimeMode");
                    if (d.values_changed) CHECK(get_x(c, x, nx), "fmi3GetContinuousStates");
                }
            }
            CHECK(fmi.get_f64(c, o.out_vrs, o.n_out, out_values, o.n_out), "fmi3GetFloat64");
            print_row(t, out_values, o.n_out);
        }
        if (terminated) fprintf(stderr, DRIVER ": the FMU asked to terminate the simulation\n");
        CHECK(fmi.terminate(c), "fmi3Terminate");
        fmi.free_instance(c);
    }
    dlclose(lib);
    return 0;
}
