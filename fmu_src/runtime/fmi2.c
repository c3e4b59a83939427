/*
 * fmi2.c - the FMI 2.0 co-simulation interface of the moto_cosim FMUs.
 *
 * Every FMU of moto_cosim is a pythonfmu slave class (fmu_src/<Name>.py);
 * this file is the binary that hosts load (binaries/linux64/<Name>.so). It
 * checks every call against the FMI 2.0 co-simulation state machine, turns
 * each call into a call of the slave's method (through runtime.py, see
 * pyruntime.h), and maps the outcome to an FMI status:
 *
 *   the method returned             fmi2OK (fmi2Warning if it logged a warning)
 *   do_step returned False          fmi2Discard, state StepFailed
 *   the method raised an exception  fmi2Error, state Error; the exception's
 *                                   type and message are logged (always)
 *   a call the state forbids        fmi2Error, logged "<function> called in
 *                                   state <State>"; the state does not change
 *   no interpreter                  fmi2Instantiate returns NULL (logged with
 *                                   fmi2Fatal)
 */
#define _POSIX_C_SOURCE 200809L
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "pyruntime.h"

/* ------------------------------------------------------------------ states */

typedef enum {
    Instantiated = 1 << 0,
    InitializationMode = 1 << 1,
    StepComplete = 1 << 2,
    StepInProgress = 1 << 3,
    StepFailed = 1 << 4,
    StepCanceled = 1 << 5,
    Terminated = 1 << 6,
    Error = 1 << 7,
    Fatal = 1 << 8
} State;

static const char *state_name(State s)
{
    switch (s) {
    case Instantiated: return "Instantiated";
    case InitializationMode: return "InitializationMode";
    case StepComplete: return "StepComplete";
    case StepInProgress: return "StepInProgress";
    case StepFailed: return "StepFailed";
    case StepCanceled: return "StepCanceled";
    case Terminated: return "Terminated";
    case Error: return "Error";
    case Fatal: return "Fatal";
    }
    return "?";
}

/* The FMI 2.0 co-simulation calling sequence (section 4.2.4 of the standard):
 * in which states each function may be called. */
#define M_ALIVE (Instantiated | InitializationMode | StepComplete | StepInProgress | \
                 StepFailed | StepCanceled | Terminated | Error)
#define M_LIFE (Instantiated | InitializationMode | StepComplete | StepFailed | \
                StepCanceled | Terminated | Error)
#define M_GET (InitializationMode | StepComplete | StepFailed | StepCanceled | \
               Terminated | Error)
#define M_SET (Instantiated | InitializationMode | StepComplete)

#define M_fmi2SetDebugLogging M_ALIVE
#define M_fmi2FreeInstance M_LIFE
#define M_fmi2SetupExperiment Instantiated
#define M_fmi2EnterInitializationMode Instantiated
#define M_fmi2ExitInitializationMode InitializationMode
#define M_fmi2Terminate (StepComplete | StepFailed)
#define M_fmi2Reset M_LIFE
#define M_fmi2GetReal M_GET
#define M_fmi2GetInteger M_GET
#define M_fmi2GetBoolean M_GET
#define M_fmi2GetString M_GET
#define M_fmi2SetReal M_SET
#define M_fmi2SetInteger M_SET
#define M_fmi2SetBoolean M_SET
#define M_fmi2SetString M_SET
#define M_fmi2GetFMUstate M_LIFE
#define M_fmi2SetFMUstate M_LIFE
#define M_fmi2FreeFMUstate M_LIFE
#define M_fmi2SerializedFMUstateSize M_LIFE
#define M_fmi2SerializeFMUstate M_LIFE
#define M_fmi2DeSerializeFMUstate M_LIFE
#define M_fmi2GetDirectionalDerivative M_GET
#define M_fmi2SetRealInputDerivatives M_SET
#define M_fmi2GetRealOutputDerivatives (StepComplete | StepFailed | StepCanceled | \
                                        Terminated | Error)
#define M_fmi2DoStep StepComplete
#define M_fmi2CancelStep StepInProgress
#define M_fmi2GetStatus (StepComplete | StepInProgress | StepFailed | Terminated)
#define M_fmi2GetRealStatus M_fmi2GetStatus
#define M_fmi2GetIntegerStatus M_fmi2GetStatus
#define M_fmi2GetBooleanStatus M_fmi2GetStatus
#define M_fmi2GetStringStatus M_fmi2GetStatus

/* The slave methods runtime.py hands over, in the order of runtime.METHODS. */
enum {
    SETUP_EXPERIMENT, ENTER_INIT, EXIT_INIT, DO_STEP, TERMINATE,
    GET_INTEGER, GET_REAL, GET_BOOLEAN, GET_STRING,
    SET_INTEGER, SET_REAL, SET_BOOLEAN, SET_STRING,
    GET_STATE, SET_STATE, STATE_TO_BYTES, STATE_FROM_BYTES,
    N_METHODS
};

enum { T_REAL = 0, T_INTEGER = 1, T_BOOLEAN = 2, T_STRING = 3 };

#define MAX_CATEGORIES 32
#define MAGIC 0x6d6f746fu      /* 'moto' */
#define STATE_MAGIC 0x73746174u /* 'stat' */

typedef struct {
    unsigned magic;
    char *name;
    fmi2CallbackFunctions cb;
    int logging_on;
    int n_categories; /* 0: every category */
    char *categories[MAX_CATEGORIES];
    State state;
    double time;         /* end of the last successful step */
    int warned;          /* a warning was logged during the current call */
    /* from runtime.instantiate: (slave, log_queue, kinds, getters, setters, methods) */
    PyObject *handles;
    PyObject *slave, *queue;
    Py_ssize_t n_vars;
    signed char *kind;
    PyObject **getter; /* NULL when the class overrides get_real */
    PyObject **setter; /* NULL when the class overrides set_real */
    PyObject *method[N_METHODS];
    char **strings; /* the values of the last fmi2GetString */
    size_t n_strings;
} Instance;

typedef struct {
    unsigned magic;
    State state;
    double time;
    PyObject *value; /* what _get_fmu_state returned */
    PyObject *bytes; /* its serialization, once asked for */
} SavedState;

/* Call `callable` with `args` (a tuple, stolen; NULL for none). */
static PyObject *call_with(PyObject *callable, PyObject *args)
{
    PyObject *r = py.CallObject(callable, args);
    if (args) py.DecRef(args);
    return r;
}

/* ----------------------------------------------------------------- logging */

static int category_on(const Instance *inst, const char *category)
{
    int i;
    if (inst->n_categories == 0) return 1;
    for (i = 0; i < inst->n_categories; i++)
        if (strcmp(inst->categories[i], category) == 0 ||
            strcmp(inst->categories[i], "logAll") == 0)
            return 1;
    return 0;
}

/* Errors and warnings always reach the host; the rest only with logging on. */
static void emit(Instance *inst, fmi2Status status, const char *category, const char *text)
{
    if (status == fmi2Warning) inst->warned = 1;
    if (!inst->cb.logger) return;
    if (status < fmi2Warning || status == fmi2Discard || status == fmi2Pending) {
        if (!inst->logging_on || !category_on(inst, category)) return;
    }
    inst->cb.logger(inst->cb.componentEnvironment, inst->name, status, category, "%s", text);
}

static void emitf(Instance *inst, fmi2Status status, const char *category,
                  const char *fmt, ...)
{
    char text[1024];
    va_list args;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    emit(inst, status, category, text);
}

static const char *status_category(int status)
{
    switch (status) {
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    case fmi2Fatal: return "logStatusFatal";
    default: return "logAll";
    }
}

/* Pass on what the slave put in its log queue (GIL held). */
static void flush_log(Instance *inst)
{
    PyObject *drain, *args, *messages;
    Py_ssize_t i, n;
    if (!inst->queue || py.List_Size(inst->queue) <= 0) return;
    drain = pyr_function("drain");
    args = py.Tuple_New(1);
    if (!drain || !args) {
        py.Err_Clear();
        return;
    }
    py.IncRef(inst->queue);
    py.Tuple_SetItem(args, 0, inst->queue);
    messages = call_with(drain, args);
    if (!messages) {
        py.Err_Clear();
        return;
    }
    n = py.List_Size(messages);
    for (i = 0; i < n; i++) {
        PyObject *m = py.Sequence_GetItem(messages, i);
        char category[128], text[4096];
        long status;
        if (!m) break;
        status = py.Long_AsLong(py.Tuple_GetItem(m, 0));
        pyr_copy_str(py.Tuple_GetItem(m, 1), category, sizeof category);
        pyr_copy_str(py.Tuple_GetItem(m, 2), text, sizeof text);
        if (status < fmi2OK || status > fmi2Pending) status = fmi2OK;
        emit(inst, (fmi2Status)status, category[0] ? category : status_category((int)status),
             text);
        py.DecRef(m);
    }
    py.DecRef(messages);
    py.Err_Clear();
}

/* The pending Python exception of a call: log it, enter Error (GIL held). */
static fmi2Status failed(Instance *inst, const char *function)
{
    char trace[8192], line[2048];
    int interrupt = pyr_take_exception(line, sizeof line, trace, sizeof trace);
    flush_log(inst);
    if (inst->logging_on && trace[0]) emit(inst, fmi2Error, "logStatusError", trace);
    emitf(inst, fmi2Error, "logStatusError", "%s raised %s", function, line);
    inst->state = Error;
    /* Ctrl-C of a Python host landed in the FMU: hand it back to the host. */
    if (interrupt) py.Err_SetInterrupt();
    return fmi2Error;
}

/* An error found by the runtime itself (no Python exception). */
static fmi2Status refused(Instance *inst, const char *fmt, ...)
{
    char text[1024];
    va_list args;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    emit(inst, fmi2Error, "logStatusError", text);
    inst->state = Error;
    return fmi2Error;
}

static fmi2Status done(Instance *inst)
{
    flush_log(inst);
    return inst->warned ? fmi2Warning : fmi2OK;
}

/* Check the instance pointer and the state machine. */
static Instance *enter(fmi2Component c, const char *function, int mask)
{
    Instance *inst = (Instance *)c;
    if (!inst || inst->magic != MAGIC) return NULL;
    inst->warned = 0;
    if (!(inst->state & mask)) {
        emitf(inst, fmi2Error, "logStatusError", "%s called in state %s", function,
              state_name(inst->state));
        return NULL;
    }
    return inst;
}

#define ENTER(function)                                           \
    Instance *inst = enter(c, #function, M_##function);           \
    if (!inst) return fmi2Error

/* ----------------------------------------------------------- slave handles */

static void release_handles(Instance *inst)
{
    if (inst->handles) py.DecRef(inst->handles);
    inst->handles = inst->slave = inst->queue = NULL;
    free(inst->kind);
    free(inst->getter);
    free(inst->setter);
    inst->kind = NULL;
    inst->getter = inst->setter = NULL;
    inst->n_vars = 0;
    memset(inst->method, 0, sizeof inst->method);
}

/* Take over what runtime.instantiate/reset returned (a new reference). */
static int adopt_handles(Instance *inst, PyObject *handles)
{
    PyObject *kinds, *getters, *setters, *methods;
    Py_ssize_t i;
    release_handles(inst);
    inst->handles = handles;
    inst->slave = py.Tuple_GetItem(handles, 0);
    inst->queue = py.Tuple_GetItem(handles, 1);
    kinds = py.Tuple_GetItem(handles, 2);
    getters = py.Tuple_GetItem(handles, 3);
    setters = py.Tuple_GetItem(handles, 4);
    methods = py.Tuple_GetItem(handles, 5);
    if (!inst->slave || !kinds || !methods || py.Tuple_Size(methods) != N_METHODS) return -1;
    inst->n_vars = py.Tuple_Size(kinds);
    inst->kind = (signed char *)calloc((size_t)inst->n_vars + 1, 1);
    if (!inst->kind) return -1;
    for (i = 0; i < inst->n_vars; i++)
        inst->kind[i] = (signed char)py.Long_AsLong(py.Tuple_GetItem(kinds, i));
    if (getters != py.none) {
        inst->getter = (PyObject **)calloc((size_t)inst->n_vars + 1, sizeof(PyObject *));
        if (!inst->getter) return -1;
        for (i = 0; i < inst->n_vars; i++) inst->getter[i] = py.Tuple_GetItem(getters, i);
    }
    if (setters != py.none) {
        inst->setter = (PyObject **)calloc((size_t)inst->n_vars + 1, sizeof(PyObject *));
        if (!inst->setter) return -1;
        for (i = 0; i < inst->n_vars; i++) inst->setter[i] = py.Tuple_GetItem(setters, i);
    }
    for (i = 0; i < N_METHODS; i++) inst->method[i] = py.Tuple_GetItem(methods, i);
    return 0;
}

/* Call slave method `which` with `args` (stolen; NULL for none). */
static PyObject *call(Instance *inst, int which, PyObject *args)
{
    return call_with(inst->method[which], args);
}

/* A tuple of Python objects made by `make` from C values; NULL on failure. */
static PyObject *vr_list(const fmi2ValueReference vr[], size_t nvr)
{
    PyObject *list = py.List_New((Py_ssize_t)nvr);
    size_t i;
    if (!list) return NULL;
    for (i = 0; i < nvr; i++) py.List_SetItem(list, (Py_ssize_t)i, py.Long_FromLong((long)vr[i]));
    return list;
}

static PyObject *pair(PyObject *a, PyObject *b)
{
    PyObject *t = py.Tuple_New(2);
    if (!t) return NULL;
    py.Tuple_SetItem(t, 0, a);
    py.Tuple_SetItem(t, 1, b);
    return t;
}

static PyObject *single(PyObject *a)
{
    PyObject *t = py.Tuple_New(1);
    if (!t) return NULL;
    py.Tuple_SetItem(t, 0, a);
    return t;
}

static void free_strings(Instance *inst)
{
    size_t i;
    for (i = 0; i < inst->n_strings; i++) free(inst->strings[i]);
    free(inst->strings);
    inst->strings = NULL;
    inst->n_strings = 0;
}

static char *copy_string(const char *s)
{
    size_t n = strlen(s) + 1;
    char *d = (char *)malloc(n);
    if (d) memcpy(d, s, n);
    return d;
}

/* ------------------------------------------------ inquiry, logging, life */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    size_t i;
    ENTER(fmi2SetDebugLogging);
    for (i = 0; i < (size_t)inst->n_categories; i++) free(inst->categories[i]);
    inst->n_categories = 0;
    inst->logging_on = loggingOn ? 1 : 0;
    if (nCategories > MAX_CATEGORIES) {
        emitf(inst, fmi2Error, "logStatusError",
              "fmi2SetDebugLogging: %lu categories given, at most %d are supported",
              (unsigned long)nCategories, MAX_CATEGORIES);
        return fmi2Error;
    }
    for (i = 0; i < nCategories; i++) {
        if (!categories || !categories[i]) continue;
        inst->categories[inst->n_categories] = copy_string(categories[i]);
        if (inst->categories[inst->n_categories]) inst->n_categories++;
    }
    return fmi2OK;
}

static void destroy(Instance *inst)
{
    int i;
    free_strings(inst);
    for (i = 0; i < inst->n_categories; i++) free(inst->categories[i]);
    free(inst->kind);
    free(inst->getter);
    free(inst->setter);
    free(inst->name);
    inst->magic = 0;
    free(inst);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    char why[1024];
    Instance *inst;
    PyObject *instantiate, *args, *handles;
    int gil;

    if (!functions) return NULL;
    inst = (Instance *)calloc(1, sizeof *inst);
    if (!inst) return NULL;
    inst->magic = MAGIC;
    inst->cb = *functions;
    inst->logging_on = loggingOn ? 1 : 0;
    inst->state = Instantiated;
    inst->name = copy_string(instanceName ? instanceName : "");
    if (!inst->name) {
        free(inst);
        return NULL;
    }
    if (!instanceName || !instanceName[0]) {
        emit(inst, fmi2Error, "logStatusError", "fmi2Instantiate: no instance name given");
        destroy(inst);
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        emit(inst, fmi2Error, "logStatusError",
             "fmi2Instantiate: this FMU implements co-simulation only (fmi2CoSimulation)");
        destroy(inst);
        return NULL;
    }
    if (pyr_start(why, sizeof why) != 0) {
        emitf(inst, fmi2Fatal, "logStatusFatal", "fmi2Instantiate: %s", why);
        destroy(inst);
        return NULL;
    }
    gil = pyr_enter();
    instantiate = pyr_function("instantiate");
    args = py.Tuple_New(4);
    if (instantiate && args) {
        py.Tuple_SetItem(args, 0, py.Unicode_FromString(fmuResourceLocation ? fmuResourceLocation : ""));
        py.Tuple_SetItem(args, 1, py.Unicode_FromString(instanceName));
        py.Tuple_SetItem(args, 2, py.Bool_FromLong(visible));
        py.Tuple_SetItem(args, 3, py.Unicode_FromString(fmuGUID ? fmuGUID : ""));
        handles = py.CallObject(instantiate, args);
    } else {
        handles = NULL;
    }
    if (args) py.DecRef(args);
    if (!handles || adopt_handles(inst, handles) != 0) {
        if (py.Err_Occurred()) failed(inst, "fmi2Instantiate");
        else emit(inst, fmi2Error, "logStatusError", "fmi2Instantiate: the runtime gave no slave");
        release_handles(inst);
        pyr_leave(gil);
        destroy(inst);
        return NULL;
    }
    flush_log(inst);
    pyr_leave(gil);
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *inst = enter(c, "fmi2FreeInstance", M_fmi2FreeInstance);
    PyObject *release;
    int gil;
    if (!inst) return;
    gil = pyr_enter();
    release = pyr_function("free");
    if (release && inst->slave) {
        PyObject *r;
        py.IncRef(inst->slave);
        r = call_with(release, single(inst->slave));
        if (r) py.DecRef(r);
        else py.Err_Clear();
    }
    release_handles(inst);
    pyr_leave(gil);
    destroy(inst);
}

/* ------------------------------------------- initialization, termination */

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    PyObject *args, *r;
    int gil;
    ENTER(fmi2SetupExperiment);
    gil = pyr_enter();
    args = py.Tuple_New(3);
    py.Tuple_SetItem(args, 0, py.Float_FromDouble(startTime));
    if (stopTimeDefined) py.Tuple_SetItem(args, 1, py.Float_FromDouble(stopTime));
    else {
        py.IncRef(py.none);
        py.Tuple_SetItem(args, 1, py.none);
    }
    if (toleranceDefined) py.Tuple_SetItem(args, 2, py.Float_FromDouble(tolerance));
    else {
        py.IncRef(py.none);
        py.Tuple_SetItem(args, 2, py.none);
    }
    r = call(inst, SETUP_EXPERIMENT, args);
    if (!r) {
        fmi2Status s = failed(inst, "fmi2SetupExperiment");
        pyr_leave(gil);
        return s;
    }
    py.DecRef(r);
    inst->time = startTime;
    {
        fmi2Status s = done(inst);
        pyr_leave(gil);
        return s;
    }
}

/* A call of a method without arguments that moves to state `next`. */
static fmi2Status plain(Instance *inst, int which, const char *function, State next)
{
    PyObject *r;
    fmi2Status s;
    int gil = pyr_enter();
    r = call(inst, which, NULL);
    if (!r) s = failed(inst, function);
    else {
        py.DecRef(r);
        inst->state = next;
        s = done(inst);
    }
    pyr_leave(gil);
    return s;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    ENTER(fmi2EnterInitializationMode);
    return plain(inst, ENTER_INIT, "fmi2EnterInitializationMode", InitializationMode);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    ENTER(fmi2ExitInitializationMode);
    return plain(inst, EXIT_INIT, "fmi2ExitInitializationMode", StepComplete);
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    ENTER(fmi2Terminate);
    return plain(inst, TERMINATE, "fmi2Terminate", Terminated);
}

fmi2Status fmi2Reset(fmi2Component c)
{
    PyObject *reset, *handles;
    fmi2Status s;
    int gil;
    ENTER(fmi2Reset);
    gil = pyr_enter();
    reset = pyr_function("reset");
    py.IncRef(inst->slave);
    handles = reset ? call_with(reset, single(inst->slave)) : NULL;
    if (!handles) {
        /* the old slave is still there: the instance stays usable for free */
        s = failed(inst, "fmi2Reset");
    } else if (adopt_handles(inst, handles) != 0) {
        s = refused(inst, "fmi2Reset: the runtime gave no slave");
    } else {
        free_strings(inst);
        inst->state = Instantiated;
        inst->time = 0.0;
        s = done(inst);
    }
    pyr_leave(gil);
    return s;
}

/* ------------------------------------------------------ values: get / set */

static fmi2Status bad_vr(Instance *inst, const char *function, fmi2ValueReference vr,
                         int kind)
{
    static const char *names[] = {"Real", "Integer", "Boolean", "String"};
    if ((Py_ssize_t)vr >= inst->n_vars || inst->kind[vr] < 0)
        return refused(inst, "%s: value reference %lu does not exist", function,
                       (unsigned long)vr);
    return refused(inst, "%s: value reference %lu is not of type %s", function,
                   (unsigned long)vr, names[kind]);
}

static int valid_vr(const Instance *inst, fmi2ValueReference vr, int kind)
{
    return (Py_ssize_t)vr < inst->n_vars && inst->kind[vr] == kind;
}

/* Values of a get_* method (the slow path): the returned sequence, or NULL. */
static PyObject *get_values(Instance *inst, int which, const fmi2ValueReference vr[],
                            size_t nvr)
{
    PyObject *vrs = vr_list(vr, nvr), *r;
    if (!vrs) return NULL;
    r = call(inst, which, single(vrs));
    if (r && py.Sequence_Size(r) != (Py_ssize_t)nvr) {
        py.DecRef(r);
        return NULL;
    }
    return r;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    size_t i;
    fmi2Status s;
    int gil;
    ENTER(fmi2GetReal);
    if (nvr && (!vr || !value)) return refused(inst, "fmi2GetReal: NULL array");
    for (i = 0; i < nvr; i++)
        if (!valid_vr(inst, vr[i], T_REAL)) return bad_vr(inst, "fmi2GetReal", vr[i], T_REAL);
    gil = pyr_enter();
    if (inst->getter) {
        for (i = 0; i < nvr; i++) {
            PyObject *r = py.CallObject(inst->getter[vr[i]], NULL);
            double d;
            if (!r) break;
            d = py.Float_AsDouble(r);
            py.DecRef(r);
            if (d == -1.0 && py.Err_Occurred()) break;
            value[i] = d;
        }
        s = i == nvr ? done(inst) : failed(inst, "fmi2GetReal");
    } else {
        PyObject *r = get_values(inst, GET_REAL, vr, nvr);
        if (!r) s = failed(inst, "fmi2GetReal");
        else {
            for (i = 0; i < nvr; i++) {
                PyObject *x = py.Sequence_GetItem(r, (Py_ssize_t)i);
                value[i] = x ? py.Float_AsDouble(x) : 0.0;
                if (x) py.DecRef(x);
            }
            py.DecRef(r);
            s = py.Err_Occurred() ? failed(inst, "fmi2GetReal") : done(inst);
        }
    }
    pyr_leave(gil);
    return s;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    size_t i;
    fmi2Status s;
    int gil;
    ENTER(fmi2SetReal);
    if (nvr && (!vr || !value)) return refused(inst, "fmi2SetReal: NULL array");
    for (i = 0; i < nvr; i++)
        if (!valid_vr(inst, vr[i], T_REAL)) return bad_vr(inst, "fmi2SetReal", vr[i], T_REAL);
    gil = pyr_enter();
    if (inst->setter) {
        for (i = 0; i < nvr; i++) {
            PyObject *setter = inst->setter[vr[i]], *r;
            if (setter == py.none) {
                pyr_leave(gil);
                return refused(inst, "fmi2SetReal: value reference %lu cannot be set",
                               (unsigned long)vr[i]);
            }
            r = call_with(setter, single(py.Float_FromDouble(value[i])));
            if (!r) break;
            py.DecRef(r);
        }
        s = i == nvr ? done(inst) : failed(inst, "fmi2SetReal");
    } else {
        PyObject *values = py.List_New((Py_ssize_t)nvr), *r;
        for (i = 0; values && i < nvr; i++)
            py.List_SetItem(values, (Py_ssize_t)i, py.Float_FromDouble(value[i]));
        r = values ? call(inst, SET_REAL, pair(vr_list(vr, nvr), values)) : NULL;
        if (!r) s = failed(inst, "fmi2SetReal");
        else {
            py.DecRef(r);
            s = done(inst);
        }
    }
    pyr_leave(gil);
    return s;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    size_t i;
    fmi2Status s;
    PyObject *r;
    int gil;
    ENTER(fmi2GetInteger);
    if (nvr && (!vr || !value)) return refused(inst, "fmi2GetInteger: NULL array");
    for (i = 0; i < nvr; i++)
        if (!valid_vr(inst, vr[i], T_INTEGER))
            return bad_vr(inst, "fmi2GetInteger", vr[i], T_INTEGER);
    gil = pyr_enter();
    r = get_values(inst, GET_INTEGER, vr, nvr);
    if (!r) s = failed(inst, "fmi2GetInteger");
    else {
        for (i = 0; i < nvr; i++) {
            PyObject *x = py.Sequence_GetItem(r, (Py_ssize_t)i);
            value[i] = x ? (fmi2Integer)py.Long_AsLong(x) : 0;
            if (x) py.DecRef(x);
        }
        py.DecRef(r);
        s = py.Err_Occurred() ? failed(inst, "fmi2GetInteger") : done(inst);
    }
    pyr_leave(gil);
    return s;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    size_t i;
    fmi2Status s;
    PyObject *r;
    int gil;
    ENTER(fmi2GetBoolean);
    if (nvr && (!vr || !value)) return refused(inst, "fmi2GetBoolean: NULL array");
    for (i = 0; i < nvr; i++)
        if (!valid_vr(inst, vr[i], T_BOOLEAN))
            return bad_vr(inst, "fmi2GetBoolean", vr[i], T_BOOLEAN);
    gil = pyr_enter();
    r = get_values(inst, GET_BOOLEAN, vr, nvr);
    if (!r) s = failed(inst, "fmi2GetBoolean");
    else {
        int bad = 0;
        for (i = 0; i < nvr; i++) {
            PyObject *x = py.Sequence_GetItem(r, (Py_ssize_t)i);
            int t = x ? py.IsTrue(x) : -1;
            if (x) py.DecRef(x);
            if (t < 0) bad = 1;
            value[i] = t > 0 ? fmi2True : fmi2False;
        }
        py.DecRef(r);
        s = bad ? failed(inst, "fmi2GetBoolean") : done(inst);
    }
    pyr_leave(gil);
    return s;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    size_t i;
    fmi2Status s;
    PyObject *r;
    int gil;
    ENTER(fmi2GetString);
    if (nvr && (!vr || !value)) return refused(inst, "fmi2GetString: NULL array");
    for (i = 0; i < nvr; i++)
        if (!valid_vr(inst, vr[i], T_STRING))
            return bad_vr(inst, "fmi2GetString", vr[i], T_STRING);
    gil = pyr_enter();
    free_strings(inst);
    r = get_values(inst, GET_STRING, vr, nvr);
    if (!r) s = failed(inst, "fmi2GetString");
    else {
        inst->strings = (char **)calloc(nvr + 1, sizeof(char *));
        for (i = 0; inst->strings && i < nvr; i++) {
            PyObject *x = py.Sequence_GetItem(r, (Py_ssize_t)i);
            Py_ssize_t n = 0;
            const char *text = x ? py.Unicode_AsUTF8AndSize(x, &n) : NULL;
            inst->strings[i] = copy_string(text ? text : "");
            inst->n_strings = i + 1;
            value[i] = inst->strings[i];
            if (x) py.DecRef(x);
        }
        py.DecRef(r);
        s = py.Err_Occurred() ? failed(inst, "fmi2GetString") : done(inst);
    }
    pyr_leave(gil);
    return s;
}

/* The slow path of set_integer/set_boolean/set_string. */
static fmi2Status set_values(Instance *inst, int which, const char *function,
                             const fmi2ValueReference vr[], size_t nvr, PyObject *values)
{
    PyObject *r;
    fmi2Status s;
    r = values ? call(inst, which, pair(vr_list(vr, nvr), values)) : NULL;
    if (!r) s = failed(inst, function);
    else {
        py.DecRef(r);
        s = done(inst);
    }
    return s;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    size_t i;
    fmi2Status s;
    PyObject *values;
    int gil;
    ENTER(fmi2SetInteger);
    if (nvr && (!vr || !value)) return refused(inst, "fmi2SetInteger: NULL array");
    for (i = 0; i < nvr; i++)
        if (!valid_vr(inst, vr[i], T_INTEGER))
            return bad_vr(inst, "fmi2SetInteger", vr[i], T_INTEGER);
    gil = pyr_enter();
    values = py.List_New((Py_ssize_t)nvr);
    for (i = 0; values && i < nvr; i++)
        py.List_SetItem(values, (Py_ssize_t)i, py.Long_FromLong(value[i]));
    s = set_values(inst, SET_INTEGER, "fmi2SetInteger", vr, nvr, values);
    pyr_leave(gil);
    return s;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    size_t i;
    fmi2Status s;
    PyObject *values;
    int gil;
    ENTER(fmi2SetBoolean);
    if (nvr && (!vr || !value)) return refused(inst, "fmi2SetBoolean: NULL array");
    for (i = 0; i < nvr; i++)
        if (!valid_vr(inst, vr[i], T_BOOLEAN))
            return bad_vr(inst, "fmi2SetBoolean", vr[i], T_BOOLEAN);
    gil = pyr_enter();
    values = py.List_New((Py_ssize_t)nvr);
    for (i = 0; values && i < nvr; i++)
        py.List_SetItem(values, (Py_ssize_t)i, py.Bool_FromLong(value[i] != fmi2False));
    s = set_values(inst, SET_BOOLEAN, "fmi2SetBoolean", vr, nvr, values);
    pyr_leave(gil);
    return s;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    size_t i;
    fmi2Status s;
    PyObject *values;
    int gil;
    ENTER(fmi2SetString);
    if (nvr && (!vr || !value)) return refused(inst, "fmi2SetString: NULL array");
    for (i = 0; i < nvr; i++) {
        if (!valid_vr(inst, vr[i], T_STRING))
            return bad_vr(inst, "fmi2SetString", vr[i], T_STRING);
        if (!value[i]) return refused(inst, "fmi2SetString: NULL string for value reference %lu",
                                      (unsigned long)vr[i]);
    }
    gil = pyr_enter();
    values = py.List_New((Py_ssize_t)nvr);
    for (i = 0; values && i < nvr; i++)
        py.List_SetItem(values, (Py_ssize_t)i, py.Unicode_FromString(value[i]));
    s = py.Err_Occurred() ? failed(inst, "fmi2SetString")
                          : set_values(inst, SET_STRING, "fmi2SetString", vr, nvr, values);
    pyr_leave(gil);
    return s;
}

/* ------------------------------------------------------------- FMU state */

static SavedState *saved(fmi2FMUstate state)
{
    SavedState *s = (SavedState *)state;
    return s && s->magic == STATE_MAGIC ? s : NULL;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    PyObject *value;
    SavedState *s;
    fmi2Status status;
    int gil;
    ENTER(fmi2GetFMUstate);
    if (!FMUstate) return refused(inst, "fmi2GetFMUstate: NULL FMUstate pointer");
    gil = pyr_enter();
    value = call(inst, GET_STATE, NULL);
    if (!value) {
        status = failed(inst, "fmi2GetFMUstate");
        pyr_leave(gil);
        return status;
    }
    s = saved(*FMUstate);
    if (s) { /* FMI 2.0: a given state is overwritten */
        if (s->value) py.DecRef(s->value);
        if (s->bytes) py.DecRef(s->bytes);
    } else {
        s = (SavedState *)calloc(1, sizeof *s);
        if (!s) {
            py.DecRef(value);
            pyr_leave(gil);
            return refused(inst, "fmi2GetFMUstate: out of memory");
        }
        s->magic = STATE_MAGIC;
    }
    s->value = value;
    s->bytes = NULL;
    s->state = inst->state;
    s->time = inst->time;
    *FMUstate = s;
    status = done(inst);
    pyr_leave(gil);
    return status;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    SavedState *s;
    PyObject *r;
    fmi2Status status;
    int gil;
    ENTER(fmi2SetFMUstate);
    s = saved(FMUstate);
    if (!s) return refused(inst, "fmi2SetFMUstate: not a state of this FMU");
    gil = pyr_enter();
    py.IncRef(s->value);
    r = call(inst, SET_STATE, single(s->value));
    if (!r) status = failed(inst, "fmi2SetFMUstate");
    else {
        py.DecRef(r);
        inst->state = s->state;
        inst->time = s->time;
        status = done(inst);
    }
    pyr_leave(gil);
    return status;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    SavedState *s;
    int gil;
    ENTER(fmi2FreeFMUstate);
    if (!FMUstate || !*FMUstate) return fmi2OK;
    s = saved(*FMUstate);
    if (!s) return refused(inst, "fmi2FreeFMUstate: not a state of this FMU");
    gil = pyr_enter();
    if (s->value) py.DecRef(s->value);
    if (s->bytes) py.DecRef(s->bytes);
    pyr_leave(gil);
    s->magic = 0;
    free(s);
    *FMUstate = NULL;
    return fmi2OK;
}

/* Serialized: a header (magic, state, time) and the bytes of _fmu_state_to_bytes. */
typedef struct {
    char magic[8];
    int state;
    double time;
} Header;

static const char HEADER_MAGIC[8] = {'M', 'O', 'T', 'O', 'S', 'T', '2', '\0'};

/* The serialization of s (cached in s->bytes); GIL held. */
static PyObject *state_bytes(Instance *inst, SavedState *s)
{
    if (!s->bytes) {
        py.IncRef(s->value);
        s->bytes = call(inst, STATE_TO_BYTES, single(s->value));
    }
    return s->bytes;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    SavedState *s;
    PyObject *b;
    fmi2Status status;
    int gil;
    ENTER(fmi2SerializedFMUstateSize);
    s = saved(FMUstate);
    if (!s || !size) return refused(inst, "fmi2SerializedFMUstateSize: not a state of this FMU");
    gil = pyr_enter();
    b = state_bytes(inst, s);
    if (!b) status = failed(inst, "fmi2SerializedFMUstateSize");
    else {
        *size = sizeof(Header) + (size_t)py.Bytes_Size(b);
        status = done(inst);
    }
    pyr_leave(gil);
    return status;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size)
{
    SavedState *s;
    PyObject *b;
    fmi2Status status;
    int gil;
    ENTER(fmi2SerializeFMUstate);
    s = saved(FMUstate);
    if (!s || !serializedState) return refused(inst, "fmi2SerializeFMUstate: not a state of this FMU");
    gil = pyr_enter();
    b = state_bytes(inst, s);
    if (!b) status = failed(inst, "fmi2SerializeFMUstate");
    else {
        size_t n = (size_t)py.Bytes_Size(b);
        if (size < sizeof(Header) + n) {
            pyr_leave(gil);
            return refused(inst, "fmi2SerializeFMUstate: the buffer has %lu bytes, the state "
                           "needs %lu", (unsigned long)size,
                           (unsigned long)(sizeof(Header) + n));
        } else {
            Header h;
            memset(&h, 0, sizeof h);
            memcpy(h.magic, HEADER_MAGIC, sizeof h.magic);
            h.state = (int)s->state;
            h.time = s->time;
            memcpy(serializedState, &h, sizeof h);
            memcpy(serializedState + sizeof h, py.Bytes_AsString(b), n);
            status = done(inst);
        }
    }
    pyr_leave(gil);
    return status;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate)
{
    Header h;
    PyObject *bytes, *value;
    SavedState *s;
    fmi2Status status;
    int gil;
    ENTER(fmi2DeSerializeFMUstate);
    if (!serializedState || !FMUstate || size < sizeof h)
        return refused(inst, "fmi2DeSerializeFMUstate: %lu bytes are not a serialized state "
                       "of this FMU", (unsigned long)size);
    memcpy(&h, serializedState, sizeof h);
    if (memcmp(h.magic, HEADER_MAGIC, sizeof h.magic) != 0 ||
        !(h.state & (M_ALIVE | Fatal)))
        return refused(inst, "fmi2DeSerializeFMUstate: the bytes are not a serialized state "
                       "of this FMU");
    gil = pyr_enter();
    bytes = py.Bytes_FromStringAndSize(serializedState + sizeof h,
                                       (Py_ssize_t)(size - sizeof h));
    value = bytes ? call(inst, STATE_FROM_BYTES, single(bytes)) : NULL;
    if (!value) {
        status = failed(inst, "fmi2DeSerializeFMUstate");
        pyr_leave(gil);
        return status;
    }
    s = saved(*FMUstate);
    if (s) {
        if (s->value) py.DecRef(s->value);
        if (s->bytes) py.DecRef(s->bytes);
    } else {
        s = (SavedState *)calloc(1, sizeof *s);
        if (!s) {
            py.DecRef(value);
            pyr_leave(gil);
            return refused(inst, "fmi2DeSerializeFMUstate: out of memory");
        }
        s->magic = STATE_MAGIC;
    }
    s->value = value;
    s->bytes = NULL;
    s->state = (State)h.state;
    s->time = h.time;
    *FMUstate = s;
    status = done(inst);
    pyr_leave(gil);
    return status;
}

/* ------------------------------------------ derivatives (not provided) */

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    ENTER(fmi2GetDirectionalDerivative);
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown;
    (void)dvKnown; (void)dvUnknown;
    return refused(inst, "fmi2GetDirectionalDerivative: not provided by this FMU "
                   "(providesDirectionalDerivative is false)");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    ENTER(fmi2SetRealInputDerivatives);
    (void)vr; (void)nvr; (void)order; (void)value;
    return refused(inst, "fmi2SetRealInputDerivatives: not supported by this FMU "
                   "(canInterpolateInputs is false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[])
{
    ENTER(fmi2GetRealOutputDerivatives);
    (void)vr; (void)nvr; (void)order; (void)value;
    return refused(inst, "fmi2GetRealOutputDerivatives: not supported by this FMU "
                   "(maxOutputDerivativeOrder is 0)");
}

/* ------------------------------------------------------------------ steps */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    PyObject *r;
    fmi2Status s;
    int gil, ok;
    ENTER(fmi2DoStep);
    (void)noSetFMUStatePriorToCurrentPoint;
    gil = pyr_enter();
    r = call(inst, DO_STEP, pair(py.Float_FromDouble(currentCommunicationPoint),
                                 py.Float_FromDouble(communicationStepSize)));
    if (!r) {
        s = failed(inst, "fmi2DoStep");
        pyr_leave(gil);
        return s;
    }
    ok = py.IsTrue(r);
    py.DecRef(r);
    if (ok < 0) s = failed(inst, "fmi2DoStep");
    else if (ok) {
        inst->time = currentCommunicationPoint + communicationStepSize;
        s = done(inst);
    } else {
        flush_log(inst);
        inst->state = StepFailed;
        s = fmi2Discard;
    }
    pyr_leave(gil);
    return s;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    ENTER(fmi2CancelStep);
    /* unreachable: fmi2DoStep returns only when the step is done */
    return refused(inst, "fmi2CancelStep: no step is in progress");
}

/* Statuses of asynchronous steps: this FMU's steps are synchronous. */
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    ENTER(fmi2GetStatus);
    (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    ENTER(fmi2GetRealStatus);
    if (s != fmi2LastSuccessfulTime || !value) return fmi2Discard;
    *value = inst->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    ENTER(fmi2GetIntegerStatus);
    (void)s; (void)value;
    return fmi2Discard;
}

/* fmi2Terminated: after a discarded step the slave cannot go on (short of
 * fmi2SetFMUstate): it asks the master to end the simulation. */
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    ENTER(fmi2GetBooleanStatus);
    if (s != fmi2Terminated || !value) return fmi2Discard;
    *value = inst->state == StepFailed ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    ENTER(fmi2GetStringStatus);
    (void)s; (void)value;
    return fmi2Discard;
}
