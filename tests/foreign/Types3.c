/* Every FMI 3.0 scalar type: each input is copied to its output (direct
 * feedthrough), plus a Float32 ramp (= time) and a UInt64 step counter. */
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#define TOKEN "{f0000000-0000-4000-8000-000000000003}"
#include "frame_types.h"
struct Model {
    float f32_in, f32_out; double f64_in, f64_out;
    int8_t i8_in, i8_out; uint8_t u8_in, u8_out;
    int16_t i16_in, i16_out; uint16_t u16_in, u16_out;
    int32_t i32_in, i32_out; uint32_t u32_in, u32_out;
    int64_t i64_in, i64_out; uint64_t u64_in, u64_out;
    bool b_in, b_out; Str s_in, s_out; Bin bin_in, bin_out;
    int64_t e_in, e_out; float ramp; uint64_t count;
};
#define V(vr, T, f) {vr, T, offsetof(struct Model, f), 1}
static const Var VARS[] = {
    V(1, T_F32, f32_in), V(2, T_F32, f32_out), V(3, T_F64, f64_in), V(4, T_F64, f64_out),
    V(5, T_I8, i8_in), V(6, T_I8, i8_out), V(7, T_U8, u8_in), V(8, T_U8, u8_out),
    V(9, T_I16, i16_in), V(10, T_I16, i16_out), V(11, T_U16, u16_in), V(12, T_U16, u16_out),
    V(13, T_I32, i32_in), V(14, T_I32, i32_out), V(15, T_U32, u32_in), V(16, T_U32, u32_out),
    V(17, T_I64, i64_in), V(18, T_I64, i64_out), V(19, T_U64, u64_in), V(20, T_U64, u64_out),
    V(21, T_BOOL, b_in), V(22, T_BOOL, b_out), V(23, T_STR, s_in), V(24, T_STR, s_out),
    V(25, T_BIN, bin_in), V(26, T_BIN, bin_out), V(27, T_I64, e_in), V(28, T_I64, e_out),
    V(29, T_F32, ramp), V(30, T_U64, count),
};
#include "frame3.h"
static size_t model_n(const Model *m) { (void)m; return 1; }
static void model_defaults(Model *m) {
    m->f32_in = 0.1f; m->f64_in = 1.0 / 3.0; m->i8_in = -128; m->u8_in = 255;
    m->i16_in = -32768; m->u16_in = 65535; m->i32_in = -2147483647 - 1; m->u32_in = 4294967295u;
    m->i64_in = INT64_MIN + 1; m->u64_in = UINT64_MAX; m->b_in = true;
    strcpy(m->s_in.s, "hello, world");
    m->bin_in.b[0] = 0x0a; m->bin_in.b[1] = 0x0b; m->bin_in.b[2] = 0xff; m->bin_in.n = 3;
    m->e_in = 2;
}
static void model_outputs(Model *m, double t) {
    m->f32_out = m->f32_in; m->f64_out = m->f64_in; m->i8_out = m->i8_in; m->u8_out = m->u8_in;
    m->i16_out = m->i16_in; m->u16_out = m->u16_in; m->i32_out = m->i32_in;
    m->u32_out = m->u32_in; m->i64_out = m->i64_in; m->u64_out = m->u64_in; m->b_out = m->b_in;
    m->s_out = m->s_in; m->bin_out = m->bin_in; m->e_out = m->e_in; m->ramp = (float)t;
}
static fmi3Status model_step(Model *m, double t, double h, bool *terminate, double *last) {
    (void)t; (void)h; (void)terminate; (void)last;
    m->count++;
    return fmi3OK;
}
