/* A stair: counter = floor(time) (Int32) and y = time (Float64); at t =
 * stop_at the FMU ends the simulation itself: terminateSimulation = true with
 * lastSuccessfulTime = stop_at (the step's end, or a time inside the step). */
#include "frame_types.h"
#include <math.h>
#define TOKEN "{f0000000-0000-4000-8000-000000000005}"
struct Model { double stop_at, y; int32_t counter; };
#define V(vr, T, f) {vr, T, offsetof(struct Model, f), 1}
static const Var VARS[] = { V(1, T_F64, stop_at), V(2, T_F64, y), V(3, T_I32, counter) };
#include "frame3.h"
static size_t model_n(const Model *m) { (void)m; return 1; }
static void model_defaults(Model *m) { m->stop_at = 5.0; }
static void model_outputs(Model *m, double t) { (void)m; (void)t; }
static fmi3Status model_step(Model *m, double t, double h, bool *terminate, double *last) {
    double end = t + h;
    if (end >= m->stop_at - 1e-9 * (1.0 + fabs(m->stop_at))) {
        end = m->stop_at;
        *terminate = true;
    }
    *last = end;
    m->y = end;
    m->counter = (int32_t)floor(end + 1e-9);
    return fmi3OK;
}
