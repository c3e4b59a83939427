#include "frame_types.h"


static void model_defaults(Model *m);
static void model_outputs(Model *m, double t);
/* one step from t over h; set *terminate and *last to end the run */
static fmi3Status model_step(Model *m, double t, double h, bool *terminate, double *last);
static size_t model_n(const Model *m);

typedef struct {
    Model m;
    double time;
    int state; /* 0 instantiated, 1 initialization, 2 step, 3 terminated */
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    char name[64];
} Inst;

static void say(Inst *x, fmi3Status st, const char *msg) {
    if (x->log) x->log(x->env, st, "logStatusError", msg);
}

static const Var *find(fmi3ValueReference vr) {
    size_t i;
    for (i = 0; i < sizeof(VARS) / sizeof(VARS[0]); i++)
        if (VARS[i].vr == vr) return &VARS[i];
    return NULL;
}

static size_t count_of(const Inst *x, const Var *v) {
    size_t n = model_n(&x->m);
    return v->count > 0 ? (size_t)v->count : (v->count == 0 ? n : n * n);
}

static fmi3Status access(Inst *x, const fmi3ValueReference vrs[], size_t nvr, void *values,
                         size_t nValues, int type, bool set, size_t *sizes) {
    size_t i, j, k = 0;
    if (!set) model_outputs(&x->m, x->time);
    for (i = 0; i < nvr; i++) {
        const Var *v = find(vrs[i]);
        size_t n;
        char *p;
        if (v == NULL || v->type != type) {
            say(x, fmi3Error, "unknown value reference or wrong type");
            return fmi3Error;
        }
        n = count_of(x, v);
        if (k + n > nValues) {
            say(x, fmi3Error, "too few values");
            return fmi3Error;
        }
        p = (char *)&x->m + v->offset;
        for (j = 0; j < n; j++, k++) {
            if (type == T_STR) {
                Str *s = (Str *)p + j;
                if (set) {
                    const char *in = ((const fmi3String *)values)[k];
                    strncpy(s->s, in ? in : "", STR_MAX - 1);
                    s->s[STR_MAX - 1] = 0;
                } else {
                    ((fmi3String *)values)[k] = s->s;
                }
            } else if (type == T_BIN) {
                Bin *b = (Bin *)p + j;
                if (set) {
                    size_t len = sizes[k] < BIN_MAX ? sizes[k] : BIN_MAX;
                    memcpy(b->b, ((const fmi3Binary *)values)[k], len);
                    b->n = len;
                } else {
                    ((fmi3Binary *)values)[k] = b->b;
                    sizes[k] = b->n;
                }
            } else {
                size_t sz = T_SIZE[type];
                if (set) memcpy(p + j * sz, (const char *)values + k * sz, sz);
                else memcpy((char *)values + k * sz, p + j * sz, sz);
            }
        }
    }
    if (k != nValues) {
        say(x, fmi3Error, "nValues does not match the variables");
        return fmi3Error;
    }
    return fmi3OK;
}

const char *fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance i, fmi3Boolean on, size_t n, const fmi3String c[]) {
    (void)i; (void)on; (void)n; (void)c; return fmi3OK;
}
fmi3Instance fmi3InstantiateModelExchange(fmi3String a, fmi3String b, fmi3String c, fmi3Boolean d,
                                          fmi3Boolean e, fmi3InstanceEnvironment f,
                                          fmi3LogMessageCallback g) {
    (void)a; (void)b; (void)c; (void)d; (void)e; (void)f; (void)g; return NULL;
}
fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res,
                                         fmi3Boolean visible, fmi3Boolean logging,
                                         fmi3Boolean eventMode, fmi3Boolean early,
                                         const fmi3ValueReference req[], size_t nreq,
                                         fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                         fmi3IntermediateUpdateCallback upd) {
    Inst *x;
    (void)res; (void)visible; (void)logging; (void)early; (void)req; (void)nreq; (void)upd;
    if (eventMode || strcmp(token, TOKEN) != 0) return NULL;
    x = (Inst *)calloc(1, sizeof(Inst));
    if (x == NULL) return NULL;
    x->env = env;
    x->log = log;
    strncpy(x->name, name ? name : "", sizeof(x->name) - 1);
    model_defaults(&x->m);
    return x;
}
fmi3Instance fmi3InstantiateScheduledExecution(fmi3String a, fmi3String b, fmi3String c,
                                               fmi3Boolean d, fmi3Boolean e,
                                               fmi3InstanceEnvironment f, fmi3LogMessageCallback g,
                                               fmi3ClockUpdateCallback h,
                                               fmi3LockPreemptionCallback i,
                                               fmi3UnlockPreemptionCallback j) {
    (void)a; (void)b; (void)c; (void)d; (void)e; (void)f; (void)g; (void)h; (void)i; (void)j;
    return NULL;
}
void fmi3FreeInstance(fmi3Instance i) { free(i); }
fmi3Status fmi3EnterInitializationMode(fmi3Instance i, fmi3Boolean td, fmi3Float64 tol,
                                       fmi3Float64 start, fmi3Boolean sd, fmi3Float64 stop) {
    Inst *x = (Inst *)i;
    (void)td; (void)tol; (void)sd; (void)stop;
    x->time = start;
    x->state = 1;
    return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance i) { ((Inst *)i)->state = 2; return fmi3OK; }
fmi3Status fmi3EnterEventMode(fmi3Instance i) { (void)i; return fmi3Error; }
fmi3Status fmi3Terminate(fmi3Instance i) { ((Inst *)i)->state = 3; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance i) {
    Inst *x = (Inst *)i;
    memset(&x->m, 0, sizeof(Model));
    model_defaults(&x->m);
    x->time = 0.0;
    x->state = 0;
    return fmi3OK;
}

#define GETSET(NAME, CT, T)                                                                    \
    fmi3Status fmi3Get##NAME(fmi3Instance i, const fmi3ValueReference v[], size_t nv, CT vals[], \
                             size_t n) {                                                       \
        return access((Inst *)i, v, nv, (void *)vals, n, T, false, NULL);                      \
    }                                                                                          \
    fmi3Status fmi3Set##NAME(fmi3Instance i, const fmi3ValueReference v[], size_t nv,          \
                             const CT vals[], size_t n) {                                      \
        return access((Inst *)i, v, nv, (void *)vals, n, T, true, NULL);                       \
    }
GETSET(Float32, fmi3Float32, T_F32)
GETSET(Float64, fmi3Float64, T_F64)
GETSET(Int8, fmi3Int8, T_I8)
GETSET(UInt8, fmi3UInt8, T_U8)
GETSET(Int16, fmi3Int16, T_I16)
GETSET(UInt16, fmi3UInt16, T_U16)
GETSET(Int32, fmi3Int32, T_I32)
GETSET(UInt32, fmi3UInt32, T_U32)
GETSET(Int64, fmi3Int64, T_I64)
GETSET(UInt64, fmi3UInt64, T_U64)
GETSET(Boolean, fmi3Boolean, T_BOOL)
GETSET(String, fmi3String, T_STR)

fmi3Status fmi3GetBinary(fmi3Instance i, const fmi3ValueReference v[], size_t nv, size_t sizes[],
                         fmi3Binary vals[], size_t n) {
    return access((Inst *)i, v, nv, (void *)vals, n, T_BIN, false, sizes);
}
fmi3Status fmi3SetBinary(fmi3Instance i, const fmi3ValueReference v[], size_t nv,
                         const size_t sizes[], const fmi3Binary vals[], size_t n) {
    return access((Inst *)i, v, nv, (void *)vals, n, T_BIN, true, (size_t *)sizes);
}
fmi3Status fmi3GetClock(fmi3Instance i, const fmi3ValueReference v[], size_t n, fmi3Clock c[]) {
    (void)i; (void)v; (void)n; (void)c; return fmi3Error;
}
fmi3Status fmi3SetClock(fmi3Instance i, const fmi3ValueReference v[], size_t n,
                        const fmi3Clock c[]) {
    (void)i; (void)v; (void)n; (void)c; return fmi3Error;
}
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance i, fmi3ValueReference v, size_t *n) {
    (void)i; (void)v; (void)n; return fmi3Error;
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance i, fmi3ValueReference d, size_t a[],
                                       fmi3ValueReference b[], size_t c[], fmi3DependencyKind k[],
                                       size_t n) {
    (void)i; (void)d; (void)a; (void)b; (void)c; (void)k; (void)n; return fmi3Error;
}
fmi3Status fmi3GetFMUState(fmi3Instance i, fmi3FMUState *s) {
    Inst *copy = (Inst *)malloc(sizeof(Inst));
    if (copy == NULL) return fmi3Error;
    memcpy(copy, i, sizeof(Inst));
    if (*s) free(*s);
    *s = copy;
    return fmi3OK;
}
fmi3Status fmi3SetFMUState(fmi3Instance i, fmi3FMUState s) {
    memcpy(i, s, sizeof(Inst));
    return fmi3OK;
}
fmi3Status fmi3FreeFMUState(fmi3Instance i, fmi3FMUState *s) {
    (void)i;
    free(*s);
    *s = NULL;
    return fmi3OK;
}
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance i, fmi3FMUState s, size_t *n) {
    (void)i; (void)s; (void)n; return fmi3Error;
}
fmi3Status fmi3SerializeFMUState(fmi3Instance i, fmi3FMUState s, fmi3Byte b[], size_t n) {
    (void)i; (void)s; (void)b; (void)n; return fmi3Error;
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance i, const fmi3Byte b[], size_t n,
                                   fmi3FMUState *s) {
    (void)i; (void)b; (void)n; (void)s; return fmi3Error;
}
#define DERIV(NAME)                                                                            \
    fmi3Status NAME(fmi3Instance i, const fmi3ValueReference u[], size_t nu,                   \
                    const fmi3ValueReference k[], size_t nk, const fmi3Float64 s[], size_t ns, \
                    fmi3Float64 r[], size_t nr) {                                              \
        (void)i; (void)u; (void)nu; (void)k; (void)nk; (void)s; (void)ns; (void)r; (void)nr;   \
        return fmi3Error;                                                                      \
    }
DERIV(fmi3GetDirectionalDerivative)
DERIV(fmi3GetAdjointDerivative)
fmi3Status fmi3EnterConfigurationMode(fmi3Instance i) {
    Inst *x = (Inst *)i;
    if (x->state != 0) return fmi3Error;
    x->state = 4; /* structural parameters may be set */
    return fmi3OK;
}
fmi3Status fmi3ExitConfigurationMode(fmi3Instance i) {
    Inst *x = (Inst *)i;
    if (x->state != 4) return fmi3Error;
    x->state = 0;
    return fmi3OK;
}
fmi3Status fmi3GetIntervalDecimal(fmi3Instance i, const fmi3ValueReference v[], size_t n,
                                  fmi3Float64 a[], fmi3IntervalQualifier q[]) {
    (void)i; (void)v; (void)n; (void)a; (void)q; return fmi3Error;
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance i, const fmi3ValueReference v[], size_t n,
                                   fmi3UInt64 a[], fmi3UInt64 b[], fmi3IntervalQualifier q[]) {
    (void)i; (void)v; (void)n; (void)a; (void)b; (void)q; return fmi3Error;
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance i, const fmi3ValueReference v[], size_t n,
                               fmi3Float64 a[]) {
    (void)i; (void)v; (void)n; (void)a; return fmi3Error;
}
fmi3Status fmi3GetShiftFraction(fmi3Instance i, const fmi3ValueReference v[], size_t n,
                                fmi3UInt64 a[], fmi3UInt64 b[]) {
    (void)i; (void)v; (void)n; (void)a; (void)b; return fmi3Error;
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance i, const fmi3ValueReference v[], size_t n,
                                  const fmi3Float64 a[]) {
    (void)i; (void)v; (void)n; (void)a; return fmi3Error;
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance i, const fmi3ValueReference v[], size_t n,
                                   const fmi3UInt64 a[], const fmi3UInt64 b[]) {
    (void)i; (void)v; (void)n; (void)a; (void)b; return fmi3Error;
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance i, const fmi3ValueReference v[], size_t n,
                               const fmi3Float64 a[]) {
    (void)i; (void)v; (void)n; (void)a; return fmi3Error;
}
fmi3Status fmi3SetShiftFraction(fmi3Instance i, const fmi3ValueReference v[], size_t n,
                                const fmi3UInt64 a[], const fmi3UInt64 b[]) {
    (void)i; (void)v; (void)n; (void)a; (void)b; return fmi3Error;
}
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance i) { (void)i; return fmi3Error; }
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance i, fmi3Boolean *a, fmi3Boolean *b,
                                    fmi3Boolean *c, fmi3Boolean *d, fmi3Boolean *e,
                                    fmi3Float64 *f) {
    (void)i; (void)a; (void)b; (void)c; (void)d; (void)e; (void)f; return fmi3Error;
}
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance i) { (void)i; return fmi3Error; }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance i, fmi3Boolean a, fmi3Boolean *b,
                                       fmi3Boolean *c) {
    (void)i; (void)a; (void)b; (void)c; return fmi3Error;
}
fmi3Status fmi3SetTime(fmi3Instance i, fmi3Float64 t) { (void)i; (void)t; return fmi3Error; }
fmi3Status fmi3SetContinuousStates(fmi3Instance i, const fmi3Float64 x[], size_t n) {
    (void)i; (void)x; (void)n; return fmi3Error;
}
#define VEC(NAME)                                                                              \
    fmi3Status NAME(fmi3Instance i, fmi3Float64 x[], size_t n) {                               \
        (void)i; (void)x; (void)n; return fmi3Error;                                           \
    }
VEC(fmi3GetContinuousStateDerivatives)
VEC(fmi3GetEventIndicators)
VEC(fmi3GetContinuousStates)
VEC(fmi3GetNominalsOfContinuousStates)
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance i, size_t *n) {
    (void)i; *n = 0; return fmi3OK;
}
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance i, size_t *n) {
    (void)i; *n = 0; return fmi3OK;
}
fmi3Status fmi3EnterStepMode(fmi3Instance i) { (void)i; return fmi3Error; }
fmi3Status fmi3GetOutputDerivatives(fmi3Instance i, const fmi3ValueReference v[], size_t nv,
                                    const fmi3Int32 o[], fmi3Float64 x[], size_t n) {
    (void)i; (void)v; (void)nv; (void)o; (void)x; (void)n; return fmi3Error;
}
fmi3Status fmi3DoStep(fmi3Instance i, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSet,
                      fmi3Boolean *event, fmi3Boolean *terminate, fmi3Boolean *early,
                      fmi3Float64 *last) {
    Inst *x = (Inst *)i;
    bool term = false;
    double end = t + h;
    fmi3Status st;
    (void)noSet;
    if (x->state != 2) {
        say(x, fmi3Error, "fmi3DoStep outside Step Mode");
        return fmi3Error;
    }
    st = model_step(&x->m, t, h, &term, &end);
    *event = false;
    *early = false;
    *terminate = term;
    *last = end;
    x->time = end;
    return st;
}
fmi3Status fmi3ActivateModelPartition(fmi3Instance i, fmi3ValueReference c, fmi3Float64 t) {
    (void)i; (void)c; (void)t; return fmi3Error;
}
