/* lanes_neon.c -- lanes/step.inl and lanes/jacobian.inl at 2 lanes of NEON: one
 * 128-bit register of two doubles, the width of the unit. Advanced SIMD is
 * part of every AArch64 CPU, so no target pragma and no run-time test:
 * lanes.c makes it the default there. */
#if defined(__aarch64__) && (defined(__GNUC__) || defined(__clang__))
#define UCL_W 2
#define UCL_FN(name) ucl2_##name
#include "lanes/all.inl"
#else
typedef int uci_no_neon; /* ISO C: a translation unit is not empty */
#endif
