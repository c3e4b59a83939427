/*
 * driver_common.h - what the C hosts in tests/c_host share, whichever FMI
 * version they drive: option parsing, the input file, loading the binary,
 * symbol lookup, status checks, the CSV output. Define DRIVER before including
 * it (the program's name in messages); driver_fmi2.h and driver_fmi3.h add
 * the logger and the calls of each standard. The functions are static inline:
 * a driver that does not use one gets no warning.
 */
#ifndef DRIVER_COMMON_H
#define DRIVER_COMMON_H

#include <dlfcn.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_VARS 64
#define MAX_LINE 65536

static inline void usage(const char *message)
{
    fprintf(stderr, DRIVER ": error: %s\n", message);
    exit(2);
}

/* Parse "1,2,3" into vrs; returns the count. */
static inline size_t parse_vrs(const char *text, unsigned int *vrs)
{
    size_t n = 0;
    const char *p = text;
    while (*p) {
        char *end;
        unsigned long v;
        if (n == MAX_VARS) usage("too many value references");
        errno = 0;
        v = strtoul(p, &end, 10);
        if (end == p || errno) usage("bad value reference list");
        vrs[n++] = (unsigned int)v;
        p = end;
        if (*p == ',') p++;
        else if (*p) usage("bad value reference list");
    }
    return n;
}

static inline void *symbol(void *lib, const char *name)
{
    void *f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, DRIVER ": error: symbol %s not found: %s\n", name, dlerror());
        exit(1);
    }
    return f;
}

/* An FMI call whose status must be OK or Warning (both standards: 0 and 1). */
#define CHECK(call, what)                                                   \
    do {                                                                    \
        int s_ = (int)(call);                                               \
        if (s_ > 1) {                                                       \
            fprintf(stderr, DRIVER ": error: %s returned status %d\n",      \
                    what, s_);                                              \
            exit(1);                                                        \
        }                                                                   \
    } while (0)

/* Read row k of the input file into values (m numbers after the time, which
 * is ignored: the driver's grid is t0 + k*h). */
static inline int read_row(FILE *f, size_t m, double *values)
{
    static char line[MAX_LINE];
    char *p, *end;
    size_t i;
    if (!fgets(line, sizeof line, f)) return 0;
    p = line;
    strtod(p, &end);
    if (end == p) usage("input file: a row does not start with a number");
    p = end;
    for (i = 0; i < m; i++) {
        if (*p != ',') usage("input file: too few columns");
        p++;
        values[i] = strtod(p, &end);
        if (end == p) usage("input file: not a number");
        p = end;
    }
    return 1;
}

/* dlopen the FMU's shared library, or exit 1 with dlopen's reason; with
 * python_hint, an undefined Python C-API symbol also prints how to run an FMU
 * built with pythonfmu's stock wrapper. */
static inline void *open_binary(const char *path, int python_hint)
{
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        const char *why = dlerror();
        fprintf(stderr, DRIVER ": error: dlopen failed: %s\n", why);
        if (python_hint && (strstr(why, "undefined symbol: _Py") ||
                            strstr(why, "undefined symbol: Py")))
            fprintf(stderr, DRIVER ": hint: an FMU with pythonfmu's stock wrapper needs "
                            "the Python C-API: run with LD_PRELOAD=<prefix>/lib/libpython3.X.so\n");
        exit(1);
    }
    return lib;
}

/* An instantiate call's result, or exit 1 when it is NULL. */
static inline void require_instance(const void *instance, const char *call)
{
    if (!instance) {
        fprintf(stderr, DRIVER ": error: %s returned NULL (the FMU's log above says why)\n",
                call);
        exit(1);
    }
}

/* The options of the simulating drivers (fmu_driver, fmu3_driver,
 * fmu_me_driver, fmu3_me_driver). Every driver takes --binary, --resources,
 * the instance's id option (--guid or --token), --step, --steps, [--start],
 * [--name], [--real VR=VALUE]... and --outputs; the flags add the others. */
#define OPT_LOGGING 1 /* --logging 0|1 */
#define OPT_INPUTS 2  /* --inputs FILE VR,VR,... (opened, header line read) */
#define OPT_STATES 4  /* --states NX --indicators NZ (Model Exchange) */

struct options {
    const char *binary, *resources, *id, *name, *input_file;
    double t0, h;
    long steps, nx, nz;
    int logging;
    unsigned int par_vrs[MAX_VARS], in_vrs[MAX_VARS], out_vrs[MAX_VARS];
    double par_values[MAX_VARS];
    size_t n_par, n_in, n_out;
    FILE *inputs; /* NULL without --inputs */
};

static inline void parse_options(int argc, char **argv, const char *id_option, int accepted,
                                 struct options *o)
{
    int a;
    o->binary = o->resources = o->id = o->input_file = NULL;
    o->name = "instance";
    o->t0 = o->h = 0.0;
    o->steps = o->nx = o->nz = -1;
    o->logging = 0;
    o->n_par = o->n_in = o->n_out = 0;
    o->inputs = NULL;
    for (a = 1; a < argc; a++) {
        const char *opt = argv[a];
        if (a + 1 >= argc) usage("every option takes a value");
        if (!strcmp(opt, "--binary")) o->binary = argv[++a];
        else if (!strcmp(opt, "--resources")) o->resources = argv[++a];
        else if (!strcmp(opt, id_option)) o->id = argv[++a];
        else if (!strcmp(opt, "--name")) o->name = argv[++a];
        else if ((accepted & OPT_LOGGING) && !strcmp(opt, "--logging"))
            o->logging = atoi(argv[++a]) != 0;
        else if (!strcmp(opt, "--start")) o->t0 = strtod(argv[++a], NULL);
        else if (!strcmp(opt, "--step")) o->h = strtod(argv[++a], NULL);
        else if (!strcmp(opt, "--steps")) o->steps = strtol(argv[++a], NULL, 10);
        else if ((accepted & OPT_STATES) && !strcmp(opt, "--states"))
            o->nx = strtol(argv[++a], NULL, 10);
        else if ((accepted & OPT_STATES) && !strcmp(opt, "--indicators"))
            o->nz = strtol(argv[++a], NULL, 10);
        else if (!strcmp(opt, "--outputs")) o->n_out = parse_vrs(argv[++a], o->out_vrs);
        else if (!strcmp(opt, "--real")) {
            char *end;
            const char *text = argv[++a];
            if (o->n_par == MAX_VARS) usage("too many --real options");
            o->par_vrs[o->n_par] = (unsigned int)strtoul(text, &end, 10);
            if (end == text || *end != '=') usage("--real takes VR=VALUE");
            o->par_values[o->n_par] = strtod(end + 1, NULL);
            o->n_par++;
        } else if ((accepted & OPT_INPUTS) && !strcmp(opt, "--inputs")) {
            if (a + 2 >= argc) usage("--inputs takes FILE and VR,VR,...");
            o->input_file = argv[++a];
            o->n_in = parse_vrs(argv[++a], o->in_vrs);
        } else usage("unknown option");
    }
    if (!o->binary || !o->resources || !o->id) {
        static char message[64];
        snprintf(message, sizeof message, "--binary, --resources and %s are required",
                 id_option);
        usage(message);
    }
    if (!(o->h > 0.0) || o->steps < 0) usage("--step must be > 0 and --steps >= 0");
    if ((accepted & OPT_STATES) && (o->nx < 0 || o->nx > MAX_VARS || o->nz < 0 ||
                                    o->nz > MAX_VARS))
        usage("--states and --indicators must be in 0..64");
    if (o->n_out == 0) usage("--outputs is required");
    if (o->input_file) {
        static char header[MAX_LINE];
        o->inputs = fopen(o->input_file, "r");
        if (!o->inputs || !fgets(header, sizeof header, o->inputs))
            usage("cannot read the input file");
    }
}

/* The CSV output: the header "time,<vr>,..." and one row per time. */
static inline void print_header(const unsigned int *vrs, size_t n)
{
    size_t i;
    printf("time");
    for (i = 0; i < n; i++) printf(",%u", vrs[i]);
    printf("\n");
}

static inline void print_row(double t, const double *values, size_t n)
{
    size_t i;
    printf("%.17g", t);
    for (i = 0; i < n; i++) printf(",%.17g", values[i]);
    printf("\n");
}

/* The misuse drivers' output: one line "<call> <status>" per call. */
static inline void report(const char *call, int status)
{
    printf("%s %d\n", call, status);
    fflush(stdout);
}

#endif
