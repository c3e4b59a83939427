/*
 * driver_common.h - what the C hosts fmu_driver.c (FMI 2.0) and fmu3_driver.c
 * (FMI 3.0) share: argument parsing, the input file, symbol lookup, status
 * checks. Define DRIVER before including it (the program's name in messages).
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

static void usage(const char *message)
{
    fprintf(stderr, DRIVER ": error: %s\n", message);
    exit(2);
}

/* Parse "1,2,3" into vrs; returns the count. */
static size_t parse_vrs(const char *text, unsigned int *vrs)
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

static void *symbol(void *lib, const char *name)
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
static int read_row(FILE *f, size_t m, double *values)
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

#endif
