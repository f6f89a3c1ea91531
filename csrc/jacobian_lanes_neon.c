/* jacobian_lanes_neon.c -- jacobian_lanes.h at 2 lanes of Advanced SIMD
 * (NEON), the step's path on every AArch64 CPU (lanes_neon.c; jacobian.c
 * dispatches). No target pragma: AArch64 always has it. */
#if defined(__aarch64__) && (defined(__GNUC__) || defined(__clang__))
#define UCL_W 2
#define UCL_FN(name) ucj2_##name
#include "jacobian_lanes.h"
#else
typedef int uci_no_jacobian_neon; /* ISO C: a translation unit is not empty */
#endif
