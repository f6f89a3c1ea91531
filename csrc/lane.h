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
#define UCL_FROM_BITS(i) ucl_from_bits1(i)
#define UCL_LANE(v, l) (v)
#define UCL_LANE_SET(v, l, s) ((v) = (s))
#define UCL_SPLAT(s) ((double)(s))
static inline int64_t ucl_bits1(double x)
{
  union { double d; int64_t i; } u = {x};
  return u.i;
}
static inline double ucl_from_bits1(int64_t i)
{
  union { int64_t i; double d; } u = {i};
  return u.d;
}
#else
typedef double ucl_d __attribute__((vector_size(8 * UCL_W)));
typedef int64_t ucl_i __attribute__((vector_size(8 * UCL_W)));
#define UCL_TRUE(e) ((ucl_i)(e))
#define UCL_SEL(m, a, b) ((ucl_d)(((ucl_i)(a) & (m)) | ((ucl_i)(b) & ~(m))))
#define UCL_SELI(m, a, b) (((a) & (m)) | ((b) & ~(m)))
#define UCL_FABS(x) ((ucl_d)((ucl_i)(x) & (int64_t)0x7fffffffffffffffLL))
#define UCL_BITS(x) ((ucl_i)(x))
#define UCL_FROM_BITS(i) ((ucl_d)(i))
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

/* ---- atan2 with libm's bits, mostly without libm ----
 * The exact value to about 2^-60 relative in double-double: with num, den
 * the smaller and the larger of |y|, |x|, the table point c = k/8 nearest
 * num/den, atan(num/den) = atan c + atan u with u = (num - c den) / (den +
 * c num) in double-double (Dekker's exact product, Knuth's exact sum, no
 * FMA; |u| <= 1/16: the series to u^15), then the quadrant (pi/2, pi as
 * hi + lo). Rounded to double it is the correctly rounded atan2, except
 * where the exact value lies within UCL_ATAN2_TIE ulp of a midpoint
 * between two doubles: there (10 % of the arguments) and for zeros,
 * non-finite numbers and magnitudes beyond 2^+-400, libm is called lane by
 * lane. So the result is libm's wherever libm is within 1/2 + UCL_ATAN2_TIE
 * of the exact value, less this value's own error: glibc 2.36's atan2 was
 * measured at most 0.5227 ulp from it over 10^8 arguments, and gave the
 * same bits for all of them (benchmarks/simd/atan2_error.py, which also
 * puts both within 0.51 ulp of mpmath's value). On glibc the assembly thus
 * keeps the bits it had with libm's atan2 (the recorded trajectories start
 * from them); on any libm every lane width gives the same bits. */
#define UCL_ATAN2_TIE 0.05

/* s + e = a + b exactly (Knuth) */
static inline void UCL_FN(two_sum)(ucl_d a, ucl_d b, ucl_d* s, ucl_d* e)
{
  ucl_d x = a + b, bv = x - a, av = x - bv;
  *s = x;
  *e = (a - av) + (b - bv);
}

/* p + e = a b exactly (Dekker: Veltkamp's split, |a|, |b| < 2^996) */
static inline void UCL_FN(two_prod)(ucl_d a, ucl_d b, ucl_d* p, ucl_d* e)
{
  const double split = 134217729.0; /* 2^27 + 1 */
  ucl_d ca = split * a, cb = split * b;
  ucl_d ah = ca - (ca - a), bh = cb - (cb - b), al = a - ah, bl = b - bh;
  ucl_d x = a * b;
  *p = x;
  *e = ((ah * bh - x) + ah * bl + al * bh) + al * bl;
}

/* h[j] + e[j], |e| <= ulp(h) / 2: atan2(y[j], x[j]) in double-double for j < n
 * (n <= 4, a constant: the n evaluations' statements interleaved, so their
 * chains of dependent operations overlap), and the lanes whose rounding h is
 * not safe (or whose arguments are out of range) */
enum { UCL_ATAN2_MAXN = 4 };
UCL_INLINE void UCL_FN(atan2_dd)(int n, const ucl_d* y, const ucl_d* x, ucl_d* h, ucl_d* e,
                                   ucl_i* slow)
{
  static const double AH[9] = {
    0.0, 0.12435499454676144, 0.24497866312686414, 0.35877067027057225, 0.4636476090008061,
    0.5585993153435624, 0.6435011087932844, 0.7188299996216245, 0.7853981633974483,
  };
  static const double AL[9] = {
    0.0, -3.1253241424539383e-18, 1.0698755618734451e-17, -2.4623815582638635e-17,
    2.2698777452961687e-17, -5.4556305485916264e-18, 1.5834785051444286e-17,
    -2.1478388444456983e-17, 3.061616997868383e-17,
  };
  const double pio2_h = 1.5707963267948966, pio2_l = 6.123233995736766e-17;
  const double pi_h = 3.141592653589793, pi_l = 1.2246467991473532e-16;
  const double shift = 6755399441055744.0; /* 1.5 * 2^52: rounds to an integer */
  enum { N = UCL_ATAN2_MAXN };
  ucl_i swap[N], sl[N];
  ucl_d num[N], den[N], kf[N], c[N], Nh[N], Nl[N], Mh[N], Ml[N], uh[N], lo[N];
  UCL_UNROLL for (int j = 0; j < n; j++) {
    ucl_d ax = UCL_FABS(x[j]), ay = UCL_FABS(y[j]);
    swap[j] = UCL_TRUE(ay > ax);
    num[j] = UCL_SEL(swap[j], ax, ay);
    den[j] = UCL_SEL(swap[j], ay, ax);
    sl[j] = ~(UCL_TRUE(num[j] >= 0x1p-400) & UCL_TRUE(den[j] <= 0x1p400));
    num[j] = UCL_SEL(sl[j], UCL_SPLAT(0.5), num[j]); /* harmless numbers where libm does it */
    den[j] = UCL_SEL(sl[j], UCL_SPLAT(1.0), den[j]);
  }
  /* c = k / 8 nearest num / den; atan(num / den) = atan c + atan u with
   * u = (num - c den) / (den + c num), numerator and denominator as hi + lo
   * (num - c den cancels: computed exactly) */
  UCL_UNROLL for (int j = 0; j < n; j++) {
    ucl_d t = num[j] / den[j];
    kf[j] = (8.0 * t + shift) - shift;
    c[j] = 0.125 * kf[j];
  }
  UCL_UNROLL for (int j = 0; j < n; j++) {
    ucl_d p, pe, n1, n1e, m, me;
    UCL_FN(two_prod)(c[j], den[j], &p, &pe);
    UCL_FN(two_sum)(num[j], -p, &n1, &n1e);
    UCL_FN(two_sum)(n1, n1e - pe, &Nh[j], &Nl[j]);
    UCL_FN(two_prod)(c[j], num[j], &m, &me);
    UCL_FN(two_sum)(den[j], m, &Mh[j], &Ml[j]);
    Ml[j] = Ml[j] + me;
  }
  /* u = uh + ul: uh need not be correctly rounded, ul takes its error;
   * atan(uh + ul) = uh + ul / (1 + uh^2) + uh z P(z), z = uh^2 (|u| <= 1/16:
   * the series to u^15 leaves 2^-64 / 17 of u) */
  UCL_UNROLL for (int j = 0; j < n; j++) {
    ucl_d rM = 1.0 / Mh[j], q, qe;
    uh[j] = Nh[j] * rM;
    UCL_FN(two_prod)(uh[j], Mh[j], &q, &qe);
    ucl_d ul = ((((Nh[j] - q) - qe) + Nl[j]) - uh[j] * Ml[j]) * rM;
    ucl_d z = uh[j] * uh[j];
    ucl_d P = -1.0 / 3 + z * (1.0 / 5 + z * (-1.0 / 7 + z * (1.0 / 9 + z * (-1.0 / 11 + z * (
              1.0 / 13 + z * (-1.0 / 15))))));
    lo[j] = (ul - ul * z) + uh[j] * (z * P);
  }
  UCL_UNROLL for (int j = 0; j < n; j++) {
    ucl_d ah = UCL_SPLAT(0.0), al = ah; /* atan c as hi + lo: selects, not a gather */
    for (int k = 1; k < 9; k++) {
      ucl_i at = UCL_TRUE(kf[j] == (double)k);
      ah = UCL_SEL(at, UCL_SPLAT(AH[k]), ah);
      al = UCL_SEL(at, UCL_SPLAT(AL[k]), al);
    }
    ucl_d s, se;
    UCL_FN(two_sum)(ah, uh[j], &s, &se);
    ucl_d l = se + (al + lo[j]); /* atan(num / den) = s + l */
    /* the quadrant: C + sg atan t, (C, sg) = (0, +), (pi/2, -) when swapped,
     * (pi, -) for x < 0, (pi/2, +) for both */
    ucl_i xneg = UCL_TRUE(x[j] < 0);
    ucl_i neg = swap[j] ^ xneg;
    ucl_d zero = UCL_SPLAT(0.0);
    ucl_d ch = UCL_SEL(swap[j], UCL_SPLAT(pio2_h), UCL_SEL(xneg, UCL_SPLAT(pi_h), zero));
    ucl_d cl = UCL_SEL(swap[j], UCL_SPLAT(pio2_l), UCL_SEL(xneg, UCL_SPLAT(pi_l), zero));
    s = UCL_SEL(neg, -s, s);
    l = UCL_SEL(neg, -l, l);
    ucl_d r, re;
    UCL_FN(two_sum)(ch, s, &r, &re);
    re = re + (cl + l);
    ucl_d hj = r + re, ej = re - (hj - r); /* |r| >= |re| */
    /* the rounding is safe unless hj + ej is within UCL_ATAN2_TIE ulp of a
     * midpoint, or hj a power of two (the spacing below it halves) */
    ucl_i hb = UCL_BITS(hj);
    ucl_d ulp = UCL_FROM_BITS(hb & 0x7ff0000000000000LL) * 0x1p-52;
    sl[j] |= ~UCL_TRUE(UCL_FABS(ej) < (0.5 - UCL_ATAN2_TIE) * ulp);
    sl[j] |= UCL_TRUE((hb & 0x000fffffffffffffLL) == 0);
    ucl_i yneg = UCL_TRUE(y[j] < 0);
    h[j] = UCL_SEL(yneg, -hj, hj);
    e[j] = UCL_SEL(yneg, -ej, ej);
    slow[j] = sl[j];
  }
}

/* out[j] = atan2(y[j], x[j]) for j < n (n <= 4, a constant) */
UCL_INLINE void UCL_FN(atan2_n)(int n, const ucl_d* y, const ucl_d* x, ucl_d* out)
{
  ucl_d e[UCL_ATAN2_MAXN];
  ucl_i slow[UCL_ATAN2_MAXN], any = {0};
  UCL_FN(atan2_dd)(n, y, x, out, e, slow);
  for (int j = 0; j < n; j++) any |= slow[j];
  if (UCL_ANY(any))
    for (int j = 0; j < n; j++)
      for (int l = 0; l < UCL_W; l++)
        if (UCL_LANE(slow[j], l))
          UCL_LANE_SET(out[j], l, atan2(UCL_LANE(y[j], l), UCL_LANE(x[j], l)));
}

static inline ucl_d UCL_FN(atan2)(ucl_d y, ucl_d x)
{
  ucl_d out;
  UCL_FN(atan2_n)(1, &y, &x, &out);
  return out;
}

#endif
