/*
 * slave.c - one instance of a pythonfmu slave (see slave.h).
 */
#define _POSIX_C_SOURCE 200809L
#include "slave.h"

#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAGIC 0x6d6f746fu       /* 'moto' */
#define STATE_MAGIC 0x73746174u /* 'stat' */

/* ---------------------------------------------------------------- registry */

/* The live instances and saved states of this binary: a pointer a host
 * passes is looked up here before it is dereferenced, so a call on a freed
 * or unknown instance (or state) is refused, never a crash. */
typedef struct {
    void **items;
    size_t n, cap;
} PtrSet;

static pthread_mutex_t registry_lock = PTHREAD_MUTEX_INITIALIZER;
static PtrSet live_slaves, live_states;

static int registry_add(PtrSet *set, void *p)
{
    int ok = 1;
    pthread_mutex_lock(&registry_lock);
    if (set->n == set->cap) {
        size_t cap = set->cap ? 2 * set->cap : 16;
        void **items = (void **)realloc(set->items, cap * sizeof *items);
        if (items) {
            set->items = items;
            set->cap = cap;
        } else {
            ok = 0;
        }
    }
    if (ok) set->items[set->n++] = p;
    pthread_mutex_unlock(&registry_lock);
    return ok;
}

static void registry_remove(PtrSet *set, void *p)
{
    size_t i;
    pthread_mutex_lock(&registry_lock);
    for (i = 0; i < set->n; i++) {
        if (set->items[i] == p) {
            set->items[i] = set->items[--set->n];
            break;
        }
    }
    if (set->n == 0) { /* nothing left behind at exit */
        free(set->items);
        set->items = NULL;
        set->cap = 0;
    }
    pthread_mutex_unlock(&registry_lock);
}

static int registry_has(PtrSet *set, const void *p)
{
    size_t i;
    int found = 0;
    if (!p) return 0;
    pthread_mutex_lock(&registry_lock);
    for (i = 0; i < set->n && !found; i++) found = set->items[i] == p;
    pthread_mutex_unlock(&registry_lock);
    return found;
}

void slave_unknown(const void *p, const char *function)
{
    /* no instance, so no logger of the host's: stderr is all there is */
    fprintf(stderr, "moto_cosim FMU: %s called on %s instance (%p): refused\n", function,
            p ? "an unknown or freed" : "a NULL", p);
}

static char *copy_string(const char *s)
{
    size_t n = strlen(s) + 1;
    char *d = (char *)malloc(n);
    if (d) memcpy(d, s, n);
    return d;
}

/* Call `callable` with `args` (a tuple, stolen; NULL for none). */
static PyObject *call_with(PyObject *callable, PyObject *args)
{
    PyObject *r = py.CallObject(callable, args);
    if (args) py.DecRef(args);
    return r;
}

static PyObject *call(Slave *s, int method, PyObject *args)
{
    return call_with(s->method[method], args);
}

static PyObject *single(PyObject *a)
{
    PyObject *t = py.Tuple_New(1);
    if (!t) return NULL;
    py.Tuple_SetItem(t, 0, a);
    return t;
}

static PyObject *pair(PyObject *a, PyObject *b)
{
    PyObject *t = py.Tuple_New(2);
    if (!t) return NULL;
    py.Tuple_SetItem(t, 0, a);
    py.Tuple_SetItem(t, 1, b);
    return t;
}

/* ----------------------------------------------------------------- logging */

static int category_on(const Slave *s, const char *category)
{
    int i;
    if (s->n_categories == 0) return 1;
    for (i = 0; i < s->n_categories; i++)
        if (strcmp(s->categories[i], category) == 0 || strcmp(s->categories[i], "logAll") == 0)
            return 1;
    return 0;
}

void slave_emit(Slave *s, int status, const char *category, const char *text)
{
    if (status == ST_WARNING) s->warned = 1;
    if (status != ST_WARNING && status != ST_ERROR && status != ST_FATAL &&
        (!s->logging_on || !category_on(s, category)))
        return;
    if (s->sink) s->sink(s, status, category, text);
}

void slave_emitf(Slave *s, int status, const char *category, const char *fmt, ...)
{
    char text[1024];
    va_list args;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    slave_emit(s, status, category, text);
}

int slave_set_logging(Slave *s, int on, size_t n, const char *const categories[])
{
    size_t i;
    for (i = 0; i < (size_t)s->n_categories; i++) free(s->categories[i]);
    s->n_categories = 0;
    s->logging_on = on ? 1 : 0;
    if (n > SLAVE_MAX_CATEGORIES) {
        slave_emitf(s, ST_ERROR, "logStatusError",
                    "%lu log categories given, at most %d are supported", (unsigned long)n,
                    SLAVE_MAX_CATEGORIES);
        return ST_ERROR;
    }
    for (i = 0; i < n; i++) {
        if (!categories || !categories[i]) continue;
        s->categories[s->n_categories] = copy_string(categories[i]);
        if (s->categories[s->n_categories]) s->n_categories++;
    }
    return ST_OK;
}

static const char *status_category(long status)
{
    switch (status) {
    case ST_WARNING: return "logStatusWarning";
    case ST_DISCARD: return "logStatusDiscard";
    case ST_ERROR: return "logStatusError";
    case ST_FATAL: return "logStatusFatal";
    default: return "logAll";
    }
}

/* Pass on what the slave put in its log queue (GIL held). */
static void flush_log(Slave *s)
{
    PyObject *drain, *args, *messages;
    Py_ssize_t i, n;
    if (!s->queue || py.List_Size(s->queue) <= 0) return;
    drain = pyr_function("drain");
    args = py.Tuple_New(1);
    if (!drain || !args) {
        py.Err_Clear();
        return;
    }
    py.IncRef(s->queue);
    py.Tuple_SetItem(args, 0, s->queue);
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
        if (status < ST_OK || status > ST_FATAL) status = ST_OK;
        slave_emit(s, (int)status, category[0] ? category : status_category(status), text);
        py.DecRef(m);
    }
    py.DecRef(messages);
    py.Err_Clear();
}

/* The pending Python exception of a call: log it, enter the error state (GIL held). */
static int failed(Slave *s, const char *function)
{
    char trace[8192], line[2048];
    int interrupt = pyr_take_exception(line, sizeof line, trace, sizeof trace);
    flush_log(s);
    if (s->logging_on && trace[0]) slave_emit(s, ST_ERROR, "logStatusError", trace);
    slave_emitf(s, ST_ERROR, "logStatusError", "%s raised %s", function, line);
    s->state = s->error_state;
    /* Ctrl-C of a Python host landed in the FMU: hand it back to the host. */
    if (interrupt) py.Err_SetInterrupt();
    return ST_ERROR;
}

int slave_refuse(Slave *s, const char *fmt, ...)
{
    char text[1024];
    va_list args;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    slave_emit(s, ST_ERROR, "logStatusError", text);
    s->state = s->error_state;
    return ST_ERROR;
}

int slave_illegal(Slave *s, const char *function, const char *state)
{
    slave_emitf(s, ST_ERROR, "logStatusError", "%s called in state %s", function, state);
    return ST_ERROR;
}

/* A call that returned: pass the log on (GIL held). */
static int done(Slave *s)
{
    flush_log(s);
    return s->warned ? ST_WARNING : ST_OK;
}

/* ------------------------------------------------------------- life cycle */

Slave *slave_new(const char *name, SlaveSink sink, void *host, int logging_on, int state,
                 int error_state)
{
    Slave *s = (Slave *)calloc(1, sizeof *s);
    if (!s) return NULL;
    s->name = copy_string(name ? name : "");
    if (!s->name) {
        free(s);
        return NULL;
    }
    s->magic = MAGIC;
    s->sink = sink;
    s->host = host;
    s->logging_on = logging_on ? 1 : 0;
    s->state = state;
    s->error_state = error_state;
    if (!registry_add(&live_slaves, s)) {
        free(s->name);
        free(s);
        return NULL;
    }
    return s;
}

Slave *slave_check(void *p)
{
    Slave *s = (Slave *)p;
    if (!registry_has(&live_slaves, s) || s->magic != MAGIC) return NULL;
    s->warned = 0;
    return s;
}

static void free_strings(Slave *s)
{
    size_t i;
    for (i = 0; i < s->n_strings; i++) free(s->strings[i]);
    free(s->strings);
    s->strings = NULL;
    s->n_strings = 0;
}

static void release_handles(Slave *s)
{
    if (s->handles) py.DecRef(s->handles);
    s->handles = s->object = s->queue = NULL;
    free(s->kind);
    free(s->getter);
    free(s->setter);
    s->kind = NULL;
    s->getter = s->setter = NULL;
    s->n_vars = 0;
    memset(s->method, 0, sizeof s->method);
}

/* Take over what runtime.instantiate/reset returned (a new reference). */
static int adopt_handles(Slave *s, PyObject *handles)
{
    PyObject *kinds, *getters, *setters, *methods;
    Py_ssize_t i;
    release_handles(s);
    s->handles = handles;
    s->object = py.Tuple_GetItem(handles, 0);
    s->queue = py.Tuple_GetItem(handles, 1);
    kinds = py.Tuple_GetItem(handles, 2);
    getters = py.Tuple_GetItem(handles, 3);
    setters = py.Tuple_GetItem(handles, 4);
    methods = py.Tuple_GetItem(handles, 5);
    if (!s->object || !kinds || !methods || py.Tuple_Size(methods) != N_METHODS) return -1;
    s->n_vars = py.Tuple_Size(kinds);
    s->kind = (signed char *)calloc((size_t)s->n_vars + 1, 1);
    if (!s->kind) return -1;
    for (i = 0; i < s->n_vars; i++)
        s->kind[i] = (signed char)py.Long_AsLong(py.Tuple_GetItem(kinds, i));
    if (getters != py.none) {
        s->getter = (PyObject **)calloc((size_t)s->n_vars + 1, sizeof(PyObject *));
        if (!s->getter) return -1;
        for (i = 0; i < s->n_vars; i++) s->getter[i] = py.Tuple_GetItem(getters, i);
    }
    if (setters != py.none) {
        s->setter = (PyObject **)calloc((size_t)s->n_vars + 1, sizeof(PyObject *));
        if (!s->setter) return -1;
        for (i = 0; i < s->n_vars; i++) s->setter[i] = py.Tuple_GetItem(setters, i);
    }
    for (i = 0; i < N_METHODS; i++) s->method[i] = py.Tuple_GetItem(methods, i);
    return 0;
}

int slave_create(Slave *s, const char *function, const char *location, int visible,
                 const char *guid)
{
    char why[1024];
    PyObject *instantiate, *args, *handles = NULL;
    int gil;

    if (pyr_start(why, sizeof why) != 0) {
        slave_emitf(s, ST_FATAL, "logStatusFatal", "%s: %s", function, why);
        return -1;
    }
    if (pyr_python()[0]) slave_emitf(s, ST_OK, "logAll", "%s: %s", function, pyr_python());
    gil = pyr_enter();
    instantiate = pyr_function("instantiate");
    args = py.Tuple_New(4);
    if (instantiate && args) {
        py.Tuple_SetItem(args, 0, py.Unicode_FromString(location ? location : ""));
        py.Tuple_SetItem(args, 1, py.Unicode_FromString(s->name));
        py.Tuple_SetItem(args, 2, py.Bool_FromLong(visible));
        py.Tuple_SetItem(args, 3, py.Unicode_FromString(guid ? guid : ""));
        handles = call_with(instantiate, args);
    } else if (args) {
        py.DecRef(args);
    }
    if (!handles || adopt_handles(s, handles) != 0) {
        if (py.Err_Occurred()) failed(s, function);
        else slave_emitf(s, ST_ERROR, "logStatusError", "%s: the runtime gave no slave", function);
        release_handles(s);
        pyr_leave(gil);
        return -1;
    }
    flush_log(s);
    pyr_leave(gil);
    free(s->guid);
    s->guid = copy_string(guid ? guid : "");
    return 0;
}

void slave_free(Slave *s)
{
    int i;
    if (s->handles) {
        int gil = pyr_enter();
        PyObject *release = pyr_function("free");
        if (release && s->object) {
            PyObject *r;
            py.IncRef(s->object);
            r = call_with(release, single(s->object));
            if (r) py.DecRef(r);
            else py.Err_Clear();
        }
        release_handles(s);
        pyr_leave(gil);
    }
    free_strings(s);
    for (i = 0; i < s->n_categories; i++) free(s->categories[i]);
    free(s->name);
    free(s->guid);
    s->magic = 0;
    registry_remove(&live_slaves, s);
    free(s);
}

/* ------------------------------------------------------------ method calls */

static PyObject *float_or_none(int has, double value)
{
    if (has) return py.Float_FromDouble(value);
    py.IncRef(py.none);
    return py.none;
}

int slave_setup(Slave *s, const char *function, double start, int has_stop, double stop,
                int has_tolerance, double tolerance)
{
    PyObject *args, *r;
    int status, gil = pyr_enter();
    args = py.Tuple_New(3);
    if (args) {
        py.Tuple_SetItem(args, 0, py.Float_FromDouble(start));
        py.Tuple_SetItem(args, 1, float_or_none(has_stop, stop));
        py.Tuple_SetItem(args, 2, float_or_none(has_tolerance, tolerance));
    }
    r = args ? call(s, M_SETUP_EXPERIMENT, args) : NULL;
    if (!r) status = failed(s, function);
    else {
        py.DecRef(r);
        s->time = start;
        status = done(s);
    }
    pyr_leave(gil);
    return status;
}

int slave_call(Slave *s, int method, const char *function)
{
    PyObject *r;
    int status, gil = pyr_enter();
    r = call(s, method, NULL);
    if (!r) status = failed(s, function);
    else {
        py.DecRef(r);
        status = done(s);
    }
    pyr_leave(gil);
    return status;
}

/* Does a step from t start at the last communication point (within round-off)? */
static int at_communication_point(const Slave *s, double t)
{
    double scale = s->time < 0.0 ? -s->time : s->time, d = t - s->time;
    if (scale < 1.0) scale = 1.0;
    return (d < 0.0 ? -d : d) <= 1e-12 * scale;
}

int slave_do_step(Slave *s, const char *function, double t, double h)
{
    PyObject *r;
    int status, ok, gil;
    if (!at_communication_point(s, t))
        return slave_refuse(s, "%s: the step starts at %.17g, not at the last communication "
                            "point %.17g (the end of the previous step, or the start time)",
                            function, t, s->time);
    gil = pyr_enter();
    r = call(s, M_DO_STEP, pair(py.Float_FromDouble(t), py.Float_FromDouble(h)));
    if (!r) {
        status = failed(s, function);
    } else {
        ok = py.IsTrue(r);
        py.DecRef(r);
        if (ok < 0) status = failed(s, function);
        else if (ok) {
            s->time = t + h;
            status = done(s);
        } else {
            flush_log(s);
            status = ST_DISCARD;
        }
    }
    pyr_leave(gil);
    return status;
}

int slave_reset(Slave *s, const char *function)
{
    PyObject *reset, *handles;
    int status, gil = pyr_enter();
    reset = pyr_function("reset");
    py.IncRef(s->object);
    handles = reset ? call_with(reset, single(s->object)) : NULL;
    if (!handles) {
        status = failed(s, function); /* the old slave is still there: it can be freed */
    } else if (adopt_handles(s, handles) != 0) {
        status = slave_refuse(s, "%s: the runtime gave no slave", function);
    } else {
        free_strings(s);
        s->time = 0.0;
        status = done(s);
    }
    pyr_leave(gil);
    return status;
}

/* ------------------------------------------------------------------ values */

int slave_kind(const Slave *s, unsigned vr)
{
    return (Py_ssize_t)vr < s->n_vars ? s->kind[vr] : -1;
}

static int check_vrs(Slave *s, const char *function, const unsigned vr[], size_t n,
                     const void *values, int kind)
{
    static const char *names[] = {"Real", "Integer", "Boolean", "String"};
    size_t i;
    if (n && (!vr || !values)) return slave_refuse(s, "%s: NULL array", function);
    for (i = 0; i < n; i++) {
        int k = slave_kind(s, vr[i]);
        if (k == kind) continue;
        if (k < 0)
            return slave_refuse(s, "%s: value reference %lu does not exist", function,
                                (unsigned long)vr[i]);
        return slave_refuse(s, "%s: value reference %lu is not of type %s", function,
                            (unsigned long)vr[i], names[kind]);
    }
    return ST_OK;
}

static PyObject *vr_list(const unsigned vr[], size_t n)
{
    PyObject *list = py.List_New((Py_ssize_t)n);
    size_t i;
    if (!list) return NULL;
    for (i = 0; i < n; i++) py.List_SetItem(list, (Py_ssize_t)i, py.Long_FromLong((long)vr[i]));
    return list;
}

/* Values of a get_* method (the slow path): the returned sequence, or NULL. */
static PyObject *get_values(Slave *s, int method, const unsigned vr[], size_t n)
{
    PyObject *vrs = vr_list(vr, n), *r;
    if (!vrs) return NULL;
    r = call(s, method, single(vrs));
    if (r && py.Sequence_Size(r) != (Py_ssize_t)n) {
        py.DecRef(r);
        return NULL;
    }
    return r;
}

/* The slow path of the set_* methods: values (a list, stolen). */
static int set_values(Slave *s, int method, const char *function, const unsigned vr[],
                      size_t n, PyObject *values)
{
    PyObject *r = values ? call(s, method, pair(vr_list(vr, n), values)) : NULL;
    if (!r) return failed(s, function);
    py.DecRef(r);
    return done(s);
}

int slave_get_real(Slave *s, const char *function, const unsigned vr[], size_t n, double v[])
{
    size_t i;
    int status, gil;
    if (check_vrs(s, function, vr, n, v, T_REAL) != ST_OK) return ST_ERROR;
    gil = pyr_enter();
    if (s->getter) {
        for (i = 0; i < n; i++) {
            PyObject *r = py.CallNoArgs(s->getter[vr[i]]);
            double d;
            if (!r) break;
            d = py.Float_AsDouble(r);
            py.DecRef(r);
            if (d == -1.0 && py.Err_Occurred()) break;
            v[i] = d;
        }
        status = i == n ? done(s) : failed(s, function);
    } else {
        PyObject *r = get_values(s, M_GET_REAL, vr, n);
        if (!r) status = failed(s, function);
        else {
            for (i = 0; i < n; i++) {
                PyObject *x = py.Sequence_GetItem(r, (Py_ssize_t)i);
                v[i] = x ? py.Float_AsDouble(x) : 0.0;
                if (x) py.DecRef(x);
            }
            py.DecRef(r);
            status = py.Err_Occurred() ? failed(s, function) : done(s);
        }
    }
    pyr_leave(gil);
    return status;
}

int slave_set_real(Slave *s, const char *function, const unsigned vr[], size_t n,
                   const double v[])
{
    size_t i;
    int status, gil;
    if (check_vrs(s, function, vr, n, v, T_REAL) != ST_OK) return ST_ERROR;
    if (s->setter) {
        for (i = 0; i < n; i++)
            if (s->setter[vr[i]] == py.none)
                return slave_refuse(s, "%s: value reference %lu cannot be set", function,
                                    (unsigned long)vr[i]);
    }
    gil = pyr_enter();
    if (s->setter) {
        for (i = 0; i < n; i++) {
            PyObject *x = py.Float_FromDouble(v[i]), *r;
            if (!x) break;
            r = py.CallOneArg(s->setter[vr[i]], x);
            py.DecRef(x);
            if (!r) break;
            py.DecRef(r);
        }
        status = i == n ? done(s) : failed(s, function);
    } else {
        PyObject *values = py.List_New((Py_ssize_t)n);
        for (i = 0; values && i < n; i++)
            py.List_SetItem(values, (Py_ssize_t)i, py.Float_FromDouble(v[i]));
        status = set_values(s, M_SET_REAL, function, vr, n, values);
    }
    pyr_leave(gil);
    return status;
}

int slave_get_int(Slave *s, const char *function, const unsigned vr[], size_t n, int v[])
{
    size_t i;
    int status, gil;
    PyObject *r;
    if (check_vrs(s, function, vr, n, v, T_INTEGER) != ST_OK) return ST_ERROR;
    gil = pyr_enter();
    r = get_values(s, M_GET_INTEGER, vr, n);
    if (!r) status = failed(s, function);
    else {
        for (i = 0; i < n; i++) {
            PyObject *x = py.Sequence_GetItem(r, (Py_ssize_t)i);
            v[i] = x ? (int)py.Long_AsLong(x) : 0;
            if (x) py.DecRef(x);
        }
        py.DecRef(r);
        status = py.Err_Occurred() ? failed(s, function) : done(s);
    }
    pyr_leave(gil);
    return status;
}

int slave_set_int(Slave *s, const char *function, const unsigned vr[], size_t n, const int v[])
{
    size_t i;
    int status, gil;
    PyObject *values;
    if (check_vrs(s, function, vr, n, v, T_INTEGER) != ST_OK) return ST_ERROR;
    gil = pyr_enter();
    values = py.List_New((Py_ssize_t)n);
    for (i = 0; values && i < n; i++) py.List_SetItem(values, (Py_ssize_t)i, py.Long_FromLong(v[i]));
    status = set_values(s, M_SET_INTEGER, function, vr, n, values);
    pyr_leave(gil);
    return status;
}

int slave_get_bool(Slave *s, const char *function, const unsigned vr[], size_t n, int v[])
{
    size_t i;
    int status, gil, bad = 0;
    PyObject *r;
    if (check_vrs(s, function, vr, n, v, T_BOOLEAN) != ST_OK) return ST_ERROR;
    gil = pyr_enter();
    r = get_values(s, M_GET_BOOLEAN, vr, n);
    if (!r) status = failed(s, function);
    else {
        for (i = 0; i < n; i++) {
            PyObject *x = py.Sequence_GetItem(r, (Py_ssize_t)i);
            int t = x ? py.IsTrue(x) : -1;
            if (x) py.DecRef(x);
            if (t < 0) bad = 1;
            v[i] = t > 0;
        }
        py.DecRef(r);
        status = bad ? failed(s, function) : done(s);
    }
    pyr_leave(gil);
    return status;
}

int slave_set_bool(Slave *s, const char *function, const unsigned vr[], size_t n, const int v[])
{
    size_t i;
    int status, gil;
    PyObject *values;
    if (check_vrs(s, function, vr, n, v, T_BOOLEAN) != ST_OK) return ST_ERROR;
    gil = pyr_enter();
    values = py.List_New((Py_ssize_t)n);
    for (i = 0; values && i < n; i++)
        py.List_SetItem(values, (Py_ssize_t)i, py.Bool_FromLong(v[i] != 0));
    status = set_values(s, M_SET_BOOLEAN, function, vr, n, values);
    pyr_leave(gil);
    return status;
}

int slave_get_string(Slave *s, const char *function, const unsigned vr[], size_t n,
                     const char *v[])
{
    size_t i;
    int status, gil;
    PyObject *r;
    if (check_vrs(s, function, vr, n, v, T_STRING) != ST_OK) return ST_ERROR;
    gil = pyr_enter();
    free_strings(s);
    r = get_values(s, M_GET_STRING, vr, n);
    if (!r) status = failed(s, function);
    else {
        s->strings = (char **)calloc(n + 1, sizeof(char *));
        for (i = 0; s->strings && i < n; i++) {
            PyObject *x = py.Sequence_GetItem(r, (Py_ssize_t)i);
            Py_ssize_t len = 0;
            const char *text = x ? py.Unicode_AsUTF8AndSize(x, &len) : NULL;
            s->strings[i] = copy_string(text ? text : "");
            s->n_strings = i + 1;
            v[i] = s->strings[i];
            if (x) py.DecRef(x);
        }
        py.DecRef(r);
        status = py.Err_Occurred() ? failed(s, function) : done(s);
    }
    pyr_leave(gil);
    return status;
}

int slave_set_string(Slave *s, const char *function, const unsigned vr[], size_t n,
                     const char *const v[])
{
    size_t i;
    int status, gil;
    PyObject *values;
    if (check_vrs(s, function, vr, n, v, T_STRING) != ST_OK) return ST_ERROR;
    for (i = 0; i < n; i++)
        if (!v[i])
            return slave_refuse(s, "%s: NULL string for value reference %lu", function,
                                (unsigned long)vr[i]);
    gil = pyr_enter();
    values = py.List_New((Py_ssize_t)n);
    for (i = 0; values && i < n; i++)
        py.List_SetItem(values, (Py_ssize_t)i, py.Unicode_FromString(v[i]));
    status = py.Err_Occurred() ? failed(s, function)
                               : set_values(s, M_SET_STRING, function, vr, n, values);
    pyr_leave(gil);
    return status;
}

/* ------------------------------------------------------------ saved states */

static SlaveState *saved(void *state)
{
    SlaveState *st = (SlaveState *)state;
    return registry_has(&live_states, st) && st->magic == STATE_MAGIC ? st : NULL;
}

static void own_guid(const Slave *s, char *buf, size_t size)
{
    snprintf(buf, size, "%s", s->guid ? s->guid : "");
}

/* Store value (a new reference) in *state: reuse it when it is one of ours. */
static int keep_state(Slave *s, const char *function, void **state, PyObject *value,
                      int machine, double time)
{
    SlaveState *st = saved(*state);
    if (st) {
        if (st->value) py.DecRef(st->value);
        if (st->bytes) py.DecRef(st->bytes);
    } else {
        st = (SlaveState *)calloc(1, sizeof *st);
        if (!st || !registry_add(&live_states, st)) {
            free(st);
            py.DecRef(value);
            return slave_refuse(s, "%s: out of memory", function);
        }
        st->magic = STATE_MAGIC;
    }
    own_guid(s, st->guid, sizeof st->guid);
    st->value = value;
    st->bytes = NULL;
    st->state = machine;
    st->time = time;
    *state = st;
    return done(s);
}

int slave_get_state(Slave *s, const char *function, void **state)
{
    PyObject *value;
    int status, gil;
    if (!state) return slave_refuse(s, "%s: NULL FMU state pointer", function);
    gil = pyr_enter();
    value = call(s, M_GET_STATE, NULL);
    status = value ? keep_state(s, function, state, value, s->state, s->time)
                   : failed(s, function);
    pyr_leave(gil);
    return status;
}

int slave_set_state(Slave *s, const char *function, void *state)
{
    SlaveState *st = saved(state);
    PyObject *r;
    int status, gil;
    char mine[sizeof st->guid];
    if (!st)
        return slave_refuse(s, "%s: not a state of this FMU (a state of another FMU or "
                            "another build of it, or one already freed)", function);
    own_guid(s, mine, sizeof mine);
    if (strcmp(st->guid, mine) != 0)
        return slave_refuse(s, "%s: the FMU state is of another FMU or another build of it "
                            "(GUID %s), not of this FMU (GUID %s)", function, st->guid, mine);
    gil = pyr_enter();
    py.IncRef(st->value);
    r = call(s, M_SET_STATE, single(st->value));
    if (!r) status = failed(s, function);
    else {
        py.DecRef(r);
        s->state = st->state;
        s->time = st->time;
        status = done(s);
    }
    pyr_leave(gil);
    return status;
}

int slave_free_state(Slave *s, const char *function, void **state)
{
    SlaveState *st;
    int gil;
    if (!state || !*state) return ST_OK;
    st = saved(*state);
    if (!st) return slave_refuse(s, "%s: not a state of this FMU", function);
    gil = pyr_enter();
    if (st->value) py.DecRef(st->value);
    if (st->bytes) py.DecRef(st->bytes);
    pyr_leave(gil);
    st->magic = 0;
    registry_remove(&live_states, st);
    free(st);
    *state = NULL;
    return ST_OK;
}

/* Serialized: a header (magic, API state, time, the GUID of the FMU whose
 * state it is), then the bytes of _fmu_state_to_bytes. */
typedef struct {
    char magic[8];
    int state;
    double time;
    char guid[SLAVE_GUID_SIZE];
} Header;

static const char HEADER_MAGIC[8] = {'M', 'O', 'T', 'O', 'S', 'T', '2', '\0'};

static PyObject *state_bytes(Slave *s, SlaveState *st)
{
    if (!st->bytes) {
        py.IncRef(st->value);
        st->bytes = call(s, M_STATE_TO_BYTES, single(st->value));
    }
    return st->bytes;
}

int slave_state_size(Slave *s, const char *function, void *state, size_t *size)
{
    SlaveState *st = saved(state);
    PyObject *b;
    int status, gil;
    if (!st || !size) return slave_refuse(s, "%s: not a state of this FMU", function);
    gil = pyr_enter();
    b = state_bytes(s, st);
    if (!b) status = failed(s, function);
    else {
        *size = sizeof(Header) + (size_t)py.Bytes_Size(b);
        status = done(s);
    }
    pyr_leave(gil);
    return status;
}

int slave_serialize(Slave *s, const char *function, void *state, unsigned char *buf,
                    size_t size)
{
    SlaveState *st = saved(state);
    PyObject *b;
    int status, gil;
    if (!st || !buf) return slave_refuse(s, "%s: not a state of this FMU", function);
    gil = pyr_enter();
    b = state_bytes(s, st);
    if (!b) status = failed(s, function);
    else {
        size_t n = (size_t)py.Bytes_Size(b);
        if (size < sizeof(Header) + n) {
            status = slave_refuse(s, "%s: the buffer has %lu bytes, the state needs %lu",
                                  function, (unsigned long)size,
                                  (unsigned long)(sizeof(Header) + n));
        } else {
            Header h;
            memset(&h, 0, sizeof h);
            memcpy(h.magic, HEADER_MAGIC, sizeof h.magic);
            h.state = st->state;
            h.time = st->time;
            memcpy(h.guid, st->guid, sizeof h.guid);
            memcpy(buf, &h, sizeof h);
            memcpy(buf + sizeof h, py.Bytes_AsString(b), n);
            status = done(s);
        }
    }
    pyr_leave(gil);
    return status;
}

int slave_deserialize(Slave *s, const char *function, const unsigned char *buf, size_t size,
                      int valid, void **state)
{
    Header h;
    PyObject *bytes, *value;
    int status, gil;
    if (!buf || !state || size < sizeof h)
        return slave_refuse(s, "%s: %lu bytes are not a serialized state of this FMU",
                            function, (unsigned long)size);
    memcpy(&h, buf, sizeof h);
    if (memcmp(h.magic, HEADER_MAGIC, sizeof h.magic) != 0 || !(h.state & valid))
        return slave_refuse(s, "%s: the bytes are not a serialized state of this FMU", function);
    {
        char mine[SLAVE_GUID_SIZE];
        own_guid(s, mine, sizeof mine);
        h.guid[sizeof h.guid - 1] = '\0';
        if (strcmp(h.guid, mine) != 0)
            return slave_refuse(s, "%s: the serialized FMU state is of another FMU or another "
                                "build of it (GUID %s), not of this FMU (GUID %s)", function,
                                h.guid, mine);
    }
    gil = pyr_enter();
    bytes = py.Bytes_FromStringAndSize((const char *)buf + sizeof h,
                                       (Py_ssize_t)(size - sizeof h));
    value = bytes ? call(s, M_STATE_FROM_BYTES, single(bytes)) : NULL;
    status = value ? keep_state(s, function, state, value, h.state, h.time)
                   : failed(s, function);
    pyr_leave(gil);
    return status;
}

/* ---------------------------------------------------------- model exchange */

static int me_call(Slave *s, const char *function, int op, const double in[], size_t nin,
                   double out[], size_t nout)
{
    PyObject *f = pyr_function("me_call"), *args, *values, *r;
    size_t i;
    int status = ST_OK;
    if (!f) return slave_refuse(s, "%s: the runtime has no model exchange", function);
    values = py.List_New((Py_ssize_t)nin);
    args = py.Tuple_New(3);
    if (!values || !args) {
        if (values) py.DecRef(values);
        if (args) py.DecRef(args);
        return failed(s, function);
    }
    for (i = 0; i < nin; i++) py.List_SetItem(values, (Py_ssize_t)i, py.Float_FromDouble(in[i]));
    py.IncRef(s->object);
    py.Tuple_SetItem(args, 0, s->object);
    py.Tuple_SetItem(args, 1, py.Long_FromLong(op));
    py.Tuple_SetItem(args, 2, values);
    r = call_with(f, args);
    if (!r) return failed(s, function);
    if (py.Sequence_Size(r) != (Py_ssize_t)nout) {
        py.DecRef(r);
        flush_log(s);
        return slave_refuse(s, "%s: the slave gave a result of the wrong size", function);
    }
    for (i = 0; i < nout; i++) {
        PyObject *x = py.Sequence_GetItem(r, (Py_ssize_t)i);
        out[i] = x ? py.Float_AsDouble(x) : 0.0;
        if (x) py.DecRef(x);
    }
    py.DecRef(r);
    if (py.Err_Occurred()) return failed(s, function);
    status = done(s);
    return status;
}

int slave_me(Slave *s, const char *function, int op, const double in[], size_t nin,
             double out[], size_t nout)
{
    int status, gil;
    if ((nin && !in) || (nout && !out)) return slave_refuse(s, "%s: NULL array", function);
    gil = pyr_enter();
    status = me_call(s, function, op, in, nin, out, nout);
    pyr_leave(gil);
    return status;
}

int slave_me_start(Slave *s, const char *function)
{
    double info[3];
    int status = slave_me(s, function, ME_INFO, NULL, 0, info, 3);
    if (status > ST_WARNING) return status;
    s->me = 1;
    s->n_states = (size_t)info[0];
    s->n_indicators = (size_t)info[1];
    s->directional = info[2] != 0.0;
    return slave_me(s, function, ME_START, NULL, 0, NULL, 0);
}

int slave_me_start_new(Slave *s, const char *function, int refused_state)
{
    int error_state = s->error_state, status;
    s->error_state = refused_state; /* for slave_me_start's refusal only */
    status = slave_me_start(s, function);
    if (status <= ST_WARNING) s->error_state = error_state;
    return status;
}

int slave_check_size(Slave *s, const char *function, const char *what, size_t given,
                     size_t expected, const void *array)
{
    if (given != expected)
        return slave_refuse(s, "%s: %s = %lu, the FMU has %lu", function, what,
                            (unsigned long)given, (unsigned long)expected);
    if (given && !array) return slave_refuse(s, "%s: NULL array", function);
    return ST_OK;
}

int slave_me_get(Slave *s, const char *function, const char *what, int op, double out[],
                 size_t n)
{
    size_t expected = op == ME_INDICATORS ? s->n_indicators : s->n_states;
    if (slave_check_size(s, function, what, n, expected, out) != ST_OK) return ST_ERROR;
    return slave_me(s, function, op, NULL, 0, out, n);
}

int slave_directional(Slave *s, const char *function, const unsigned unknown[], size_t nu,
                      const unsigned known[], size_t nk, const double seed[], double out[])
{
    double *in;
    size_t i, n = 2 + nu + 2 * nk;
    int status;
    if ((nu && (!unknown || !out)) || (nk && (!known || !seed)))
        return slave_refuse(s, "%s: NULL array", function);
    in = (double *)malloc(n * sizeof *in);
    if (!in) return slave_refuse(s, "%s: out of memory", function);
    in[0] = (double)nu;
    for (i = 0; i < nu; i++) in[1 + i] = (double)unknown[i];
    in[1 + nu] = (double)nk;
    for (i = 0; i < nk; i++) in[2 + nu + i] = (double)known[i];
    for (i = 0; i < nk; i++) in[2 + nu + nk + i] = seed[i];
    status = slave_me(s, function, ME_DIRECTIONAL, in, n, out, nu);
    free(in);
    return status;
}
