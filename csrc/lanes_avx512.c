/* lanes_avx512.c -- lanes/step.inl and lanes/jacobian.inl at 8 lanes of AVX-512F (chosen at run time
 * by lanes.c; the rest of the core stays x86-64 baseline). */
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#ifdef __clang__
#pragma clang attribute push(__attribute__((target("avx512f,avx512dq"))), apply_to = function)
#else
#pragma GCC target("avx512f,avx512dq")
#endif
#define UCL_W 8
#define UCL_FN(name) ucl8_##name
#include "lanes/all.inl"
#ifdef __clang__
#pragma clang attribute pop
#endif
#else
typedef int uci_no_avx512;
#endif
