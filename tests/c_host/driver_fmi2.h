/*
 * driver_fmi2.h - what the FMI 2.0 C hosts (fmu_driver.c, fmu_me_driver.c,
 * misuse_driver.c) share on top of driver_common.h: the logger, the callback
 * functions and the calls every one of them makes. Define DRIVER first.
 */
#ifndef DRIVER_FMI2_H
#define DRIVER_FMI2_H

#include <stdarg.h>

#include "fmi2FunctionTypes.h"
#include "driver_common.h"

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    va_list args;
    (void)env;
    fprintf(stderr, "[%s] %s (status %d): ", category ? category : "",
            instance ? instance : "", (int)status);
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fputc('\n', stderr);
}

/* Static: it outlives every instance that keeps a pointer to it. */
static const fmi2CallbackFunctions driver_callbacks = {
    logger, calloc, free, NULL, NULL /* stepFinished, componentEnvironment */
};

/* The FMI 2.0 functions all the drivers call (each looks up its others). */
struct fmi2_api {
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2TerminateTYPE *terminate;
    fmi2FreeInstanceTYPE *free_instance;
};

static inline void load_fmi2(void *lib, struct fmi2_api *f)
{
    f->instantiate = (fmi2InstantiateTYPE *)symbol(lib, "fmi2Instantiate");
    f->setup = (fmi2SetupExperimentTYPE *)symbol(lib, "fmi2SetupExperiment");
    f->enter = (fmi2EnterInitializationModeTYPE *)symbol(lib, "fmi2EnterInitializationMode");
    f->exit_init = (fmi2ExitInitializationModeTYPE *)symbol(lib, "fmi2ExitInitializationMode");
    f->set_real = (fmi2SetRealTYPE *)symbol(lib, "fmi2SetReal");
    f->get_real = (fmi2GetRealTYPE *)symbol(lib, "fmi2GetReal");
    f->terminate = (fmi2TerminateTYPE *)symbol(lib, "fmi2Terminate");
    f->free_instance = (fmi2FreeInstanceTYPE *)symbol(lib, "fmi2FreeInstance");
}

#endif
