/* A pass-through: y = u (Float64, direct feedthrough), and Int32 and Boolean
 * ports copied the same way (left unconnected in the tests). */
#include "frame_types.h"
#define TOKEN "{f0000000-0000-4000-8000-000000000007}"
struct Model { double u, y; int32_t ki, ko; bool bi, bo; };
#define V(vr, T, f) {vr, T, offsetof(struct Model, f), 1}
static const Var VARS[] = { V(1, T_F64, u), V(2, T_F64, y), V(3, T_I32, ki), V(4, T_I32, ko),
                            V(5, T_BOOL, bi), V(6, T_BOOL, bo) };
#include "frame3.h"
static size_t model_n(const Model *m) { (void)m; return 1; }
static void model_defaults(Model *m) { (void)m; }
static void model_outputs(Model *m, double t) {
    (void)t; m->y = m->u; m->ko = m->ki; m->bo = m->bi;
}
static fmi3Status model_step(Model *m, double t, double h, bool *terminate, double *last) {
    (void)m; (void)t; (void)h; (void)terminate; (void)last; return fmi3OK;
}
