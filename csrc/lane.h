/* lane.h -- one arithmetic for every lane width: the type ucl_d holds UCL_W
 * environments' doubles (UCL_W = 1: a plain double), ucl_i as many 64-bit
 * masks (all ones = true). Code written on these types is the same IEEE
 * operations in the same order whatever the width, so a lane gives the
 * bits of the scalar path. No FMA contraction anywhere: the includer is
 * compiled with -ffp-contract=off (ISO C's default in GCC), and clang is
 * told here.
 *
 * The includer defines UCL_W (1, 2, 4 or 8) and UCL_FN(name), the suffixed
 * name of its functions, and includes this file once. */
#ifndef UNICYCLE_LANE_H
#define UNICYCLE_LANE_H

#include <math.h>
#include <stdint.h>

#ifdef __clang__
#pragma STDC FP_CONTRACT OFF
#endif

#if !defined(UCL_W) || !defined(UCL_FN)
#error "define UCL_W and UCL_FN before including lane.h"
#endif

/* for the stages the step calls once each: with the Jacobians beside them in
 * one translation unit they have a second caller, and GCC then keeps them out
 * of line, which costs the step 1-2 % */
#if defined(__GNUC__) || defined(__clang__)
#define UCL_INLINE static inline __attribute__((always_inline))
#else
#define UCL_INLINE static inline
#endif

/* before a loop of the lane step (all have compile-time trip counts): unroll
 * it completely. GCC keeps some of the step's small nested loops (the 5x5
 * Cholesky, the triangular solves, the dot products) rolled by default, and
 * the counters and branches cost 5-10 % of the step's instructions. */
#if defined(__GNUC__) && !defined(__clang__)
#define UCL_UNROLL _Pragma("GCC unroll 16")
#else
#define UCL_UNROLL
#endif

#if UCL_W == 1
typedef double ucl_d;
typedef int64_t ucl_i;
#define UCL_TRUE(e) (-(int64_t)(e))          /* a comparison as a mask */
#define UCL_SEL(m, a, b) ((m) ? (a) : (b))   /* m ? a : b, lane by lane */
#define UCL_SELI(m, a, b) ((m) ? (a) : (b))
#define UCL_ANY(m) ((m) != 0)
#define UCL_SQRT(x) sqrt(x)
#define UCL_FABS(x) fabs(x)
#define UCL_BITS(x) ucl_bits1(x)
#define UCL_LANE(v, l) (v)
#define UCL_LANE_SET(v, l, s) ((v) = (s))
#define UCL_SPLAT(s) ((double)(s))
static inline int64_t ucl_bits1(double x)
{
  union { double d; int64_t i; } u = {x};
  return u.i;
}
#else
typedef double ucl_d __attribute__((vector_size(8 * UCL_W)));
typedef int64_t ucl_i __attribute__((vector_size(8 * UCL_W)));
#define UCL_TRUE(e) ((ucl_i)(e))
#define UCL_SEL(m, a, b) ((ucl_d)(((ucl_i)(a) & (m)) | ((ucl_i)(b) & ~(m))))
#define UCL_SELI(m, a, b) (((a) & (m)) | ((b) & ~(m)))
#define UCL_FABS(x) ((ucl_d)((ucl_i)(x) & (int64_t)0x7fffffffffffffffLL))
#define UCL_BITS(x) ((ucl_i)(x))
#define UCL_LANE(v, l) ((v)[l])
#define UCL_LANE_SET(v, l, s) ((v)[l] = (s))
#define UCL_SPLAT(s) ((s) - (ucl_d){0}) /* s - (+0) is s, -0 too */
static inline int ucl_any(ucl_i m)
{
  int64_t acc = 0;
  for (int l = 0; l < UCL_W; l++) acc |= m[l];
  return acc != 0;
}
#define UCL_ANY(m) ucl_any(m)
#if defined(__x86_64__) && UCL_W == 8
#include <immintrin.h>
#define UCL_SQRT(x) ((ucl_d)_mm512_sqrt_pd((__m512d)(x)))
#elif defined(__x86_64__) && UCL_W == 4
#include <immintrin.h>
#define UCL_SQRT(x) ((ucl_d)_mm256_sqrt_pd((__m256d)(x)))
#elif defined(__x86_64__) && UCL_W == 2
#include <immintrin.h>
#define UCL_SQRT(x) ((ucl_d)_mm_sqrt_pd((__m128d)(x)))
#elif defined(__aarch64__) && UCL_W == 2
#include <arm_neon.h>
#define UCL_SQRT(x) ((ucl_d)vsqrtq_f64((float64x2_t)(x))) /* fsqrt: correctly rounded */
#else
static inline ucl_d ucl_sqrt(ucl_d x)
{
  for (int l = 0; l < UCL_W; l++) x[l] = sqrt(x[l]);
  return x;
}
#define UCL_SQRT(x) ucl_sqrt(x)
#endif
#endif

/* ---- sin and cos together ----
 * Reduction to r in [-pi/4, pi/4] by n = nearest(x 2/pi) and Cody-Waite
 * with fdlibm's 33-bit pieces of pi/2 (n pio2_1 and n pio2_2 are exact for
 * |n| < 2^20), then fdlibm's kernel polynomials (degree 13 and 14) on r,
 * without the tail correction. |x| >= UCL_TRIG_BIG (never in a sane run:
 * the wheel angle of a unicycle at 5 m/s reaches it after 11 hours) goes to
 * libm lane by lane, the same call in every path. Error against mpmath:
 * docs/performance_history.md (tests/test_lanes.py checks it against libm). */
#define UCL_TRIG_BIG 1.0e6

static inline void UCL_FN(sincos)(ucl_d x, ucl_d* s, ucl_d* c)
{
  const double invpio2 = 6.36619772367581382433e-01; /* 2/pi */
  const double pio2_1 = 1.57079632673412561417e+00;  /* first 33 bits of pi/2 */
  const double pio2_2 = 6.07710050630396597660e-11;  /* next 33 bits */
  const double pio2_2t = 2.02226624879595063154e-21; /* pi/2 - pio2_1 - pio2_2 */
  const double shift = 6755399441055744.0;          /* 1.5 * 2^52: rounds to an integer */
  const double S1 = -1.66666666666666324348e-01, S2 = 8.33333333332248946124e-03,
               S3 = -1.98412698298579493134e-04, S4 = 2.75573137070700676789e-06,
               S5 = -2.50507602534068634195e-08, S6 = 1.58969099521155010221e-10;
  const double C1 = 4.16666666666666019037e-02, C2 = -1.38888888888741095749e-03,
               C3 = 2.48015872894767294178e-05, C4 = -2.75573143513906633035e-07,
               C5 = 2.08757232129817482790e-09, C6 = -1.13596475577881948265e-11;
  ucl_d t = x * invpio2 + shift;
  ucl_i quad = UCL_BITS(t) & 3; /* n mod 4 from the last mantissa bits */
  ucl_d n = t - shift;
  ucl_d r = ((x - n * pio2_1) - n * pio2_2) - n * pio2_2t;
  ucl_d z = r * r;
  ucl_d v = z * r;
  ucl_d ps = S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)));
  ucl_d sr = r + v * (S1 + z * ps);
  ucl_d pc = z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))));
  ucl_d hz = 0.5 * z;
  ucl_d w = 1.0 - hz;
  ucl_d cr = w + (((1.0 - w) - hz) + z * pc);
  /* quadrant n: sin x = sr, cr, -sr, -cr and cos x = cr, -sr, -cr, sr */
  ucl_i swap = UCL_TRUE((quad & 1) != 0);
  ucl_i sneg = UCL_TRUE((quad & 2) != 0);
  ucl_i cneg = UCL_TRUE(((quad + 1) & 2) != 0);
  ucl_d so = UCL_SEL(swap, cr, sr), co = UCL_SEL(swap, sr, cr);
  so = UCL_SEL(sneg, -so, so);
  co = UCL_SEL(cneg, -co, co);
  ucl_i big = UCL_TRUE(UCL_FABS(x) >= UCL_TRIG_BIG);
  if (UCL_ANY(big)) {
    for (int l = 0; l < UCL_W; l++) {
      double xl = UCL_LANE(x, l);
      if (fabs(xl) >= UCL_TRIG_BIG) {
        UCL_LANE_SET(so, l, sin(xl));
        UCL_LANE_SET(co, l, cos(xl));
      }
    }
  }
  *s = so;
  *c = co;
}

#endif
