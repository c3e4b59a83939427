/*
 * driver_fmi3.h - what the FMI 3.0 C hosts (fmu3_driver.c, fmu3_me_driver.c,
 * misuse3_driver.c) share on top of driver_common.h: the log callback and the
 * calls every one of them makes. Define DRIVER first.
 */
#ifndef DRIVER_FMI3_H
#define DRIVER_FMI3_H

#include "fmi3FunctionTypes.h"
#include "driver_common.h"

static void log_message(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                        fmi3String message)
{
    (void)env;
    fprintf(stderr, "[%s] (status %d): %s\n", category ? category : "", (int)status,
            message ? message : "");
}

/* The FMI 3.0 functions all the drivers call (each looks up its instantiate
 * and its others). */
struct fmi3_api {
    fmi3EnterInitializationModeTYPE *enter;
    fmi3ExitInitializationModeTYPE *exit_init;
    fmi3SetFloat64TYPE *set_f64;
    fmi3GetFloat64TYPE *get_f64;
    fmi3TerminateTYPE *terminate;
    fmi3FreeInstanceTYPE *free_instance;
};

static inline void load_fmi3(void *lib, struct fmi3_api *f)
{
    f->enter = (fmi3EnterInitializationModeTYPE *)symbol(lib, "fmi3EnterInitializationMode");
    f->exit_init = (fmi3ExitInitializationModeTYPE *)symbol(lib, "fmi3ExitInitializationMode");
    f->set_f64 = (fmi3SetFloat64TYPE *)symbol(lib, "fmi3SetFloat64");
    f->get_f64 = (fmi3GetFloat64TYPE *)symbol(lib, "fmi3GetFloat64");
    f->terminate = (fmi3TerminateTYPE *)symbol(lib, "fmi3Terminate");
    f->free_instance = (fmi3FreeInstanceTYPE *)symbol(lib, "fmi3FreeInstance");
}

#endif
