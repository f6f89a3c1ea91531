/* lanes_avx2.c -- lanes/step.inl and lanes/jacobian.inl at 4 lanes of AVX2 (chosen at run time by
 * lanes.c; the rest of the core stays x86-64 baseline). */
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#ifdef __clang__
#pragma clang attribute push(__attribute__((target("avx2"))), apply_to = function)
#else
#pragma GCC target("avx2")
#endif
#define UCL_W 4
#define UCL_FN(name) ucl4_##name
#include "lanes/all.inl"
#ifdef __clang__
#pragma clang attribute pop
#endif
#else
typedef int uci_no_avx2; /* ISO C: a translation unit is not empty */
#endif
