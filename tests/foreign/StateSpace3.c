/* x' = A x + B u, y = x (arrays of size n, the structural parameter), P = x x^T
 * (an n x n output), w[3] = (1, 2, 3) * sum(x) (a fixed-size output);
 * classical RK4 with 10 substeps per communication step. */
#include "frame_types.h"
#define NMAX 4
#define TOKEN "{f0000000-0000-4000-8000-000000000004}"
struct Model {
    uint64_t n;
    double A[NMAX * NMAX], B[NMAX * NMAX], x0[NMAX], u[NMAX], x[NMAX], P[NMAX * NMAX], w[3];
    int started;
};
#define V(vr, T, f, c) {vr, T, offsetof(struct Model, f), c}
static const Var VARS[] = {
    V(1, T_U64, n, 1), V(2, T_F64, A, -1), V(3, T_F64, B, -1), V(4, T_F64, x0, 0),
    V(5, T_F64, u, 0), V(6, T_F64, x, 0), V(7, T_F64, P, -1), V(8, T_F64, w, 3),
};
#include "frame3.h"
static size_t model_n(const Model *m) { return m->n <= NMAX ? (size_t)m->n : NMAX; }
static void model_defaults(Model *m) {
    m->n = 2;
    m->A[0] = -1.0; m->A[1] = 2.0; m->A[2] = -2.0; m->A[3] = -1.0;
    m->B[0] = 1.0; m->B[1] = 0.0; m->B[2] = 0.0; m->B[3] = 1.0;
    m->x0[0] = 1.0; m->x0[1] = 0.0;
}
static void model_outputs(Model *m, double t) {
    size_t i, j, n = m->n;
    double s = 0.0;
    (void)t;
    if (!m->started) { /* initialization: the state is x0 */
        for (i = 0; i < n; i++) m->x[i] = m->x0[i];
    }
    for (i = 0; i < n; i++) {
        s += m->x[i];
        for (j = 0; j < n; j++) m->P[i * n + j] = m->x[i] * m->x[j];
    }
    for (i = 0; i < 3; i++) m->w[i] = (double)(i + 1) * s;
}
static void f(const Model *m, const double *x, double *dx) {
    size_t i, j, n = m->n;
    for (i = 0; i < n; i++) {
        dx[i] = 0.0;
        for (j = 0; j < n; j++) dx[i] += m->A[i * n + j] * x[j] + m->B[i * n + j] * m->u[j];
    }
}
static fmi3Status model_step(Model *m, double t, double h, bool *terminate, double *last) {
    size_t i, k, n = m->n;
    double k1[NMAX], k2[NMAX], k3[NMAX], k4[NMAX], y[NMAX], dt = h / 10.0;
    (void)t; (void)terminate; (void)last;
    if (!m->started) {
        for (i = 0; i < n; i++) m->x[i] = m->x0[i];
        m->started = 1;
    }
    for (k = 0; k < 10; k++) {
        f(m, m->x, k1);
        for (i = 0; i < n; i++) y[i] = m->x[i] + 0.5 * dt * k1[i];
        f(m, y, k2);
        for (i = 0; i < n; i++) y[i] = m->x[i] + 0.5 * dt * k2[i];
        f(m, y, k3);
        for (i = 0; i < n; i++) y[i] = m->x[i] + dt * k3[i];
        f(m, y, k4);
        for (i = 0; i < n; i++) m->x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    return fmi3OK;
}
