/* jacobian_lanes_avx512.c -- jacobian_lanes.h at 8 lanes of AVX-512F (chosen
 * at run time with the step's path, lanes.c; jacobian.c dispatches). */
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#ifdef __clang__
#pragma clang attribute push(__attribute__((target("avx512f,avx512dq"))), apply_to = function)
#else
#pragma GCC target("avx512f,avx512dq")
#endif
#define UCL_W 8
#define UCL_FN(name) ucj8_##name
#include "jacobian_lanes.h"
#ifdef __clang__
#pragma clang attribute pop
#endif
#else
typedef int uci_no_jacobian_avx512; /* ISO C: a translation unit is not empty */
#endif
