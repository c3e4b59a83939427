#ifndef FRAME_TYPES_H
#define FRAME_TYPES_H
/* A small FMI 3.0 co-simulation frame for the test suite's foreign-style FMUs.
 *
 * The model file defines `Model` (its variables), the table `VARS` (value
 * reference, type, offset in Model, element count), `model_defaults`,
 * `model_outputs` (outputs from the inputs, called before every get) and
 * `model_step`, then includes this file. Every FMI 3.0 function is exported;
 * what the frame does not do (Model Exchange, Scheduled Execution, clocks,
 * serialization, derivatives) returns fmi3Error. C99, no dependencies. */
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"


enum { T_F32, T_F64, T_I8, T_U8, T_I16, T_U16, T_I32, T_U32, T_I64, T_U64, T_BOOL, T_STR, T_BIN };
static const size_t T_SIZE[] = {4, 8, 1, 1, 2, 2, 4, 4, 8, 8, sizeof(bool), 0, 0};

#define STR_MAX 64
#define BIN_MAX 32
typedef struct { char s[STR_MAX]; } Str;
typedef struct { unsigned char b[BIN_MAX]; size_t n; } Bin;

typedef struct Model Model;
/* count: >0 fixed, 0 from Model.n (the structural parameter), -1 n*n */
typedef struct { fmi3ValueReference vr; int type; size_t offset; int count; } Var;
#endif
