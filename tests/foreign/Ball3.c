/* A bouncing ball with its events inside the step: free fall solved exactly,
 * each impact time from the quadratic, v -> -e v at the impact, at rest once
 * the rebound speed is below v_min. Outputs h (m), v (m/s), bounces (Int32). */
#include "frame_types.h"
#include <math.h>
#define TOKEN "{f0000000-0000-4000-8000-000000000006}"
struct Model { double h, v, g, e, h0, v_min; int32_t bounces; int rest; };
#define V(vr, T, f) {vr, T, offsetof(struct Model, f), 1}
static const Var VARS[] = { V(1, T_F64, h), V(2, T_F64, v), V(3, T_F64, g), V(4, T_F64, e),
                            V(5, T_F64, h0), V(6, T_I32, bounces) };
#include "frame3.h"
static size_t model_n(const Model *m) { (void)m; return 1; }
static void model_defaults(Model *m) {
    m->g = 9.81; m->e = 0.7; m->h0 = 1.0; m->h = 1.0; m->v_min = 0.1;
}
static void model_outputs(Model *m, double t) { (void)m; (void)t; }
static fmi3Status model_step(Model *m, double t, double h, bool *terminate, double *last) {
    double left = h;
    (void)t; (void)terminate; (void)last;
    if (t == 0.0 && m->bounces == 0 && m->v == 0.0) m->h = m->h0;
    while (left > 0.0 && !m->rest) {
        /* time to impact: h + v s - g s^2 / 2 = 0, s > 0 */
        double s = (m->v + sqrt(m->v * m->v + 2.0 * m->g * m->h)) / m->g;
        if (s > left) {
            m->h += m->v * left - 0.5 * m->g * left * left;
            m->v -= m->g * left;
            left = 0.0;
        } else {
            m->v = -m->e * (m->v - m->g * s);
            m->h = 0.0;
            m->bounces++;
            left -= s;
            if (m->v < m->v_min) { m->v = 0.0; m->rest = 1; }
        }
    }
    return fmi3OK;
}
