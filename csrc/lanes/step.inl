/* lanes/step.inl -- the dense step of UCL_W environments in lock step, and the
 * one copy of its stages' arithmetic.
 *
 * One Runge-Kutta-Gill step per substep, each followed by the projection,
 * as integrate.c, solve.c and constraint.c describe it for one env, written
 * once on lane.h's types. At UCL_W = 1 it is all the scalar arithmetic: the
 * scalar uc_step (lanes_scalar.c), and uc_accelerations, uc_project,
 * uc_complete_velocity, the loop kernels and the KLU path's RKG, which
 * solve.c, constraint.c and integrate.c take from here (they define
 * UCL_STAGES_ONLY: the stages without the group step). The batch runs it at
 * 4 (AVX2) or 8 (AVX-512) lanes (lanes_avx2.c, lanes_avx512.c), on aarch64
 * at 2 (NEON, lanes_neon.c). Data inside a group are structure
 * of arrays (x[i] holds coordinate i of every lane). Control flow that
 * differs between envs is masks: every lane runs every operation, a lane's
 * status keeps its first failure, and its state is written back only when
 * it is UC_OK, so a failing lane (NaN, singular solve) changes nothing in
 * another lane. The Newton projection runs while any lane still iterates;
 * a lane stops moving when it has converged, so the sines and cosines of its
 * last evaluation are those of its converged q, as in the scalar loop.
 *
 * The includer defines UCL_W and UCL_FN (lane.h). */
#include "internal.h"
#include "lane.h"

#include <string.h>

typedef struct {
  ucl_d p[UC_NPARAM]; /* ucParams as its packed doubles */
  ucl_d friction[UC_NQ];
  ucl_d proj_tol, proj_iter;
} UCL_FN(model);

#include "gen/lanes_gen.h"

/* a status update: the lanes in m that are still UC_OK get `code` */
static inline void UCL_FN(fail)(ucl_i* st, ucl_i m, int64_t code)
{
  ucl_i hit = m & UCL_TRUE(*st == 0);
  *st = UCL_SELI(hit, code, *st);
}
#define UCL_FAIL(m, code) UCL_FN(fail)(st, (m), (code))

static inline ucl_i UCL_FN(finite)(const ucl_d* x, int n)
{
  ucl_d acc = x[0] - x[0];
  UCL_UNROLL for (int i = 1; i < n; i++) acc += x[i] - x[i];
  return UCL_TRUE(acc == 0);
}

/* the sines and cosines of ANGLES (derive.py) k in [lo, hi): 0..4 are psi,
 * alpha, gamma, beta, eta, 5..8 the four leg angles */
static inline void UCL_FN(trig_range)(const ucl_d* q, ucl_d* sc, int lo, int hi)
{
  const ucl_d a[9] = {
    q[UC_PSI], q[UC_ALPHA], q[UC_GAMMA], q[UC_BETA], q[UC_ETA],
    q[UC_BETA] + q[UC_TH1], q[UC_PSI] + q[UC_TH2], q[UC_BETA] + q[UC_TH3], q[UC_PSI] + q[UC_TH4],
  };
  for (int k = lo; k < hi; k++) UCL_FN(sincos)(a[k], &sc[2 * k], &sc[2 * k + 1]);
}

static inline void UCL_FN(trig)(const ucl_d* q, ucl_d* sc)
{
  UCL_FN(trig_range)(q, sc, 0, 9);
}

static inline void UCL_FN(block)(const ucl_d* J, int k, ucl_d* B)
{
  int r = 2 * k, a = k ? UC_TH3 : UC_TH1, b = k ? UC_TH4 : UC_TH2;
  B[0] = J[r * UC_NQ + a];
  B[1] = J[r * UC_NQ + b];
  B[2] = J[(r + 1) * UC_NQ + a];
  B[3] = J[(r + 1) * UC_NQ + b];
}

/* x = B^-1 y; the mask of the lanes where B is singular */
static inline ucl_i UCL_FN(solve2)(const ucl_d* B, const ucl_d* y, ucl_d* x)
{
  ucl_d det = B[0] * B[3] - B[1] * B[2];
  x[0] = (B[3] * y[0] - B[1] * y[1]) / det;
  x[1] = (B[0] * y[1] - B[2] * y[0]) / det;
  return ~UCL_TRUE(UCL_FABS(det) > 0);
}

enum { UCL_NSPEED = UC_NSPEED, UCL_NF = UC_NFREE };

/* acc + a[4] b[4] + ... + a[7] b[7], in that order: the legs' terms of a dot
 * product over the 9 speeds */
static inline ucl_d UCL_FN(dot_legs)(ucl_d acc, const ucl_d* a, const ucl_d* b)
{
  UCL_UNROLL for (int k = 4; k < 8; k++) acc += a[k] * b[k];
  return acc;
}

/* a = L L^T in place, 5x5 (linalg.h's ucu_cholesky), inv[j] = 1 / L[j][j];
 * the failing lanes */
static inline ucl_i UCL_FN(cholesky)(ucl_d* a, ucl_d* invd)
{
  const int n = UCL_NF;
  ucl_i bad = {0};
  UCL_UNROLL for (int j = 0; j < n; j++) {
    ucl_d ajj = a[j * n + j], d = ajj;
    UCL_UNROLL for (int k = 0; k < j; k++) d -= a[j * n + k] * a[j * n + k];
    bad |= ~UCL_TRUE(d > 1e-12 * ajj);
    d = UCL_SQRT(d);
    a[j * n + j] = d;
    ucl_d inv = 1.0 / d;
    invd[j] = inv;
    UCL_UNROLL for (int i = j + 1; i < n; i++) {
      ucl_d s = a[i * n + j];
      UCL_UNROLL for (int k = 0; k < j; k++) s -= a[i * n + k] * a[j * n + k];
      a[i * n + j] = s * inv;
    }
  }
  return bad;
}

/* what an evaluation's elimination leaves for the multipliers (solve.c) and
 * the tangent solves (lanes/jacobian.inl); bad: the lanes whose
 * loop blocks or reduced matrix are singular */
typedef struct {
  ucl_d sc[UC_NTRIG], M9[UCL_NSPEED * UCL_NSPEED], h9[UCL_NSPEED], B[2][4];
  ucl_d gp[UCL_NSPEED], gb[UCL_NSPEED], Q9[UCL_NSPEED], R[UCL_NF * UCL_NF], Rinv[UCL_NF];
  ucl_d u1[UCL_NSPEED];
  ucl_i bad;
} UCL_FN(elim);

/* The elimination in two halves. What depends on the position only (the
 * trigonometry, M9, the null-space basis G, the reduced matrix G^T M9 G and
 * its Cholesky factor) is the first; the rates, forces and the solves are
 * the second. A Runge-Kutta stage's position is known one stage before its
 * rates, so rkg runs the first half of stage s + 1 before the second half
 * of stage s: the same operations on the same values (the same bits), but
 * two independent chains of dependent operations for the CPU to overlap.
 *
 * Products with structural zeros are left out: gp is 1 at psi and non-zero
 * at the legs (4..7), gb likewise at beta, a0 at the legs only; in M9 the
 * leg block is diagonal and the rows of gamma and eta have no leg entries
 * (derive.py asserts it). A sum that starts at +0 is never -0, so leaving
 * out its exact +-0 terms (and multiplying by 1) changes none of its bits:
 * every sum below is the full one's. */
UCL_INLINE void UCL_FN(elim_position)(const UCL_FN(model) * m, const ucl_d* q,
                                         UCL_FN(elim) * e)
{
  enum { NS = UCL_NSPEED, NF = UCL_NF };
  ucl_d *sc = e->sc, *M9 = e->M9;
  ucl_d J[UC_NLOOP * UC_NQ] = {0};
  UCL_FN(trig)(q, sc);
  UCL_FN(mass9)(m->p, sc, M9);
  UCL_FN(loop_jacobian)(m->p, sc, J);

  ucl_d *gp = e->gp, *gb = e->gb, (*B)[4] = e->B;
  ucl_i bad = {0};
  for (int i = 0; i < NS; i++) gp[i] = gb[i] = UCL_SPLAT(0.0);
  for (int k = 0; k < 2; k++) {
    const ucl_d* r0 = J + 2 * k * UC_NQ;
    const ucl_d* r1 = r0 + UC_NQ;
    ucl_d ypsi[2] = {-r0[UC_PSI], -r1[UC_PSI]}, ybeta[2] = {-r0[UC_BETA], -r1[UC_BETA]};
    int d = 4 + 2 * k;
    UCL_FN(block)(J, k, B[k]);
    bad |= UCL_FN(solve2)(B[k], ypsi, gp + d);
    UCL_FN(solve2)(B[k], ybeta, gb + d);
  }
  gp[0] = UCL_SPLAT(1.0);
  gb[3] = UCL_SPLAT(1.0);

  /* MG = M9 G: the unit columns pick columns of M9, psi's and beta's dot */
  ucl_d MG[NF][NS];
  for (int i = 0; i < NS; i++) {
    const ucl_d* Mi = M9 + i * NS;
    MG[0][i] = 0.0 + Mi[0];
    MG[1][i] = Mi[1];
    MG[2][i] = Mi[2];
    MG[3][i] = 0.0 + Mi[3];
    MG[4][i] = Mi[8];
  }
  static const int WITH_LEGS[3] = {0, 1, 3}; /* psi, alpha, beta */
  for (int r = 0; r < 3; r++) {
    int i = WITH_LEGS[r];
    MG[0][i] = UCL_FN(dot_legs)(MG[0][i], M9 + i * NS, gp);
    MG[3][i] = UCL_FN(dot_legs)(MG[3][i], M9 + i * NS, gb);
  }
  for (int i = 4; i < 8; i++) { /* the legs: M9's diagonal */
    MG[0][i] += M9[i * NS + i] * gp[i];
    MG[3][i] += M9[i * NS + i] * gb[i];
  }
  /* R = G^T M9 G (lower triangle); G's columns psi and beta are gp and gb
   * (their unit entry first, then the legs), the others unit */
  ucl_d* R = e->R;
  const ucl_d* g[NF] = {gp, NULL, NULL, gb, NULL};
  static const int UNIT[NF] = {0, 1, 2, 3, 8};
  UCL_UNROLL for (int i = 0; i < NF; i++)
    UCL_UNROLL for (int j = 0; j <= i; j++)
      R[i * NF + j] = g[i] ? UCL_FN(dot_legs)(0.0 + MG[j][UNIT[i]], g[i], MG[j]) : MG[j][UNIT[i]];
  e->bad = bad | UCL_FN(cholesky)(R, e->Rinv);
}

/* the second half: a0 = the loops' -B^-1 (Adot qd), f from
 * (G^T M9 G) f = G^T (Q9 - h9 - M9 a0), u1 = a0 + G f; qdd (11) */
UCL_INLINE void UCL_FN(elim_rate)(const UCL_FN(model) * m, const ucl_d* qd, const ucl_d* Q,
                                     UCL_FN(elim) * e, ucl_d* qdd, ucl_i* st)
{
  enum { NS = UCL_NSPEED, NF = UCL_NF };
  const ucl_d *sc = e->sc, *M9 = e->M9, *gp = e->gp, *gb = e->gb, *R = e->R;
  ucl_d* h9 = e->h9;
  UCL_FAIL(e->bad, UC_ERR_SOLVE);
  UCL_FN(bias9)(m->p, sc, qd, h9);
  for (int i = 0; i < NS; i++) h9[i] += m->friction[i + 2] * qd[i + 2];
  ucl_d bl[UC_NLOOP], a0[NS] = {0};
  UCL_FN(loop_bias)(m->p, sc, qd, bl);
  for (int k = 0; k < 2; k++) {
    ucl_d yb[2] = {-bl[2 * k], -bl[2 * k + 1]};
    UCL_FN(solve2)(e->B[k], yb, a0 + 4 + 2 * k);
  }

  ucl_d r = m->p[UCI_P_R_W], sa = sc[2], ca = sc[3];
  ucl_d* Q9 = e->Q9;
  for (int i = 0; i < NS; i++) Q9[i] = Q[i + 2];
  Q9[0] += r * (ca * Q[UC_X0] + sa * Q[UC_Y0]);

  /* rhs = Q9 - h9 - M9 a0, f = G^T rhs */
  ucl_d rhs[NS], f[NF];
  for (int i = 0; i < NS; i++) rhs[i] = Q9[i] - h9[i];
  rhs[0] -= UCL_FN(dot_legs)(UCL_SPLAT(0.0), M9, a0);
  rhs[1] -= UCL_FN(dot_legs)(UCL_SPLAT(0.0), M9 + NS, a0);
  rhs[3] -= UCL_FN(dot_legs)(UCL_SPLAT(0.0), M9 + 3 * NS, a0);
  for (int i = 4; i < 8; i++) rhs[i] -= 0.0 + M9[i * NS + i] * a0[i];
  f[0] = UCL_FN(dot_legs)(0.0 + rhs[0], gp, rhs);
  f[1] = rhs[1];
  f[2] = rhs[2];
  f[3] = UCL_FN(dot_legs)(0.0 + rhs[3], gb, rhs);
  f[4] = rhs[8];
  /* f <- (L L^T)^-1 f with the factor's reciprocals: products, not
   * divisions, so no division stands in the chain of dependent operations */
  UCL_UNROLL for (int i = 0; i < NF; i++) {
    ucl_d s = f[i];
    UCL_UNROLL for (int k = 0; k < i; k++) s -= R[i * NF + k] * f[k];
    f[i] = s * e->Rinv[i];
  }
  UCL_UNROLL for (int i = NF - 1; i >= 0; i--) {
    ucl_d s = f[i];
    UCL_UNROLL for (int k = i + 1; k < NF; k++) s -= R[k * NF + i] * f[k];
    f[i] = s * e->Rinv[i];
  }

  /* u1 = a0 + G f, the zero products left out as above */
  ucl_d* u1 = e->u1;
  u1[0] = 0.0 + f[0];
  u1[1] = f[1];
  u1[2] = f[2];
  u1[3] = 0.0 + f[3];
  for (int i = 4; i < 8; i++) u1[i] = a0[i] + gp[i] * f[0] + gb[i] * f[3];
  u1[8] = f[4];
  for (int i = 0; i < NS; i++) qdd[2 + i] = u1[i];
  ucl_d w = r * qd[UC_PSI] * qd[UC_ALPHA];
  qdd[UC_X0] = r * ca * u1[0] - w * sa;
  qdd[UC_Y0] = r * sa * u1[0] + w * ca;
  UCL_FAIL(~UCL_FN(finite)(qdd, UC_NQ), UC_ERR_NONFINITE);
}

/* uc_accelerations without the multipliers (solve.c has the derivation and
 * calls this at one lane), its intermediates in e */
UCL_INLINE void UCL_FN(eliminate)(const UCL_FN(model) * m, const ucl_d* q, const ucl_d* qd,
                                     const ucl_d* Q, UCL_FN(elim) * e, ucl_d* qdd, ucl_i* st)
{
  UCL_FN(elim_position)(m, q, e);
  UCL_FN(elim_rate)(m, qd, Q, e, qdd, st);
}

/* the loop multipliers (4) of an elimination: loop k's are the only ones in
 * its thigh and shank rows, B_k^T lam_k = (M9 u1 + h9 - Q9) there */
static inline void UCL_FN(loop_multipliers)(const UCL_FN(elim) * e, ucl_d* lam)
{
  for (int k = 0; k < 2; k++) {
    ucl_d y[2], Bt[4] = {e->B[k][0], e->B[k][2], e->B[k][1], e->B[k][3]};
    for (int d = 0; d < 2; d++) {
      int i = 4 + 2 * k + d;
      ucl_d s = e->h9[i] - e->Q9[i];
      for (int j = 0; j < UCL_NSPEED; j++) s += e->M9[i * UCL_NSPEED + j] * e->u1[j];
      y[d] = s;
    }
    UCL_FN(solve2)(Bt, y, lam + 2 * k);
  }
}

/* the dependent rates at q whose sines and cosines sc are known
 * (uc_complete_velocity at one lane, constraint.c) */
static inline void UCL_FN(complete_velocity)(const UCL_FN(model) * m, const ucl_d* sc, ucl_d* qd,
                                             ucl_i* st)
{
  ucl_d J[UC_NLOOP * UC_NQ] = {0}, B[4];
  UCL_FN(loop_jacobian)(m->p, sc, J);
  ucl_d r = m->p[UCI_P_R_W];
  qd[UC_X0] = r * qd[UC_PSI] * sc[3];
  qd[UC_Y0] = r * qd[UC_PSI] * sc[2];
  for (int k = 0; k < 2; k++) {
    int a = k ? UC_TH3 : UC_TH1, b = k ? UC_TH4 : UC_TH2;
    ucl_d y[2], x[2];
    for (int i = 0; i < 2; i++) {
      const ucl_d* row = J + (2 * k + i) * UC_NQ;
      y[i] = -(row[UC_PSI] * qd[UC_PSI] + row[UC_BETA] * qd[UC_BETA]);
    }
    UCL_FN(block)(J, k, B);
    UCL_FAIL(UCL_FN(solve2)(B, y, x), UC_ERR_PROJECTION);
    qd[a] = x[0];
    qd[b] = x[1];
  }
  UCL_FAIL(~UCL_FN(finite)(qd, UC_NQ), UC_ERR_NONFINITE);
}

/* uc_project (constraint.c, at one lane): Newton on each loop's (thigh,
 * shank), masks per lane */
UCL_INLINE void UCL_FN(project)(const UCL_FN(model) * m, ucl_d* x, ucl_i* st)
{
  ucl_d* q = x;
  ucl_d c[UC_NLOOP], J[UC_NLOOP * UC_NQ] = {0}, B[4], sc[UC_NTRIG];
  UCL_FAIL(~UCL_FN(finite)(x, UC_NX), UC_ERR_NONFINITE);
  ucl_i active = UCL_TRUE(*st == 0);
  /* the loops and complete_velocity read the trigonometry of psi, alpha, beta
   * and the legs, and Newton moves the legs only */
  UCL_FN(trig_range)(q, sc, 0, 2);
  UCL_FN(sincos)(q[UC_BETA], &sc[6], &sc[7]);
  for (double it = 0;; it++) {
    UCL_FN(trig_range)(q, sc, 5, 9);
    UCL_FN(loop)(m->p, sc, c);
    ucl_d err = {0};
    for (int i = 0; i < UC_NLOOP; i++) {
      ucl_d a = UCL_FABS(c[i]);
      err = UCL_SEL(UCL_TRUE(a > err), a, err); /* fmax: a NaN residual is passed over */
    }
    ucl_i nan = active & ~UCL_TRUE(err == err);
    UCL_FAIL(nan, UC_ERR_NONFINITE);
    active &= ~nan & ~UCL_TRUE(err <= m->proj_tol);
    ucl_i out = active & UCL_TRUE(UCL_SPLAT(it) == m->proj_iter);
    UCL_FAIL(out, UC_ERR_PROJECTION);
    active &= ~out;
    if (!UCL_ANY(active)) break;
    UCL_FN(loop_jacobian)(m->p, sc, J);
    ucl_i moving = active;
    for (int k = 0; k < 2; k++) {
      ucl_d dx[2];
      UCL_FN(block)(J, k, B);
      ucl_i bad = active & UCL_FN(solve2)(B, c + 2 * k, dx);
      UCL_FAIL(bad, UC_ERR_PROJECTION);
      active &= ~bad;
      int a = k ? UC_TH3 : UC_TH1, b = k ? UC_TH4 : UC_TH2;
      q[a] = UCL_SEL(moving, q[a] - dx[0], q[a]);
      q[b] = UCL_SEL(moving, q[b] - dx[1], q[b]);
    }
  }
  UCL_FN(complete_velocity)(m, sc, x + UC_NQ, st);
}

/* Gill's method in Butcher form: a = the stage weights, b = the step's
 * (docs/dynamics.md, "Numerics"); the time nodes are unused because Q is
 * held over the step */
#define UCL_SQRT1_2 0.70710678118654752440
static const double UCL_FN(RKG_A)[4][3] = {
  {0, 0, 0},
  {0.5, 0, 0},
  {-0.5 + UCL_SQRT1_2, 1 - UCL_SQRT1_2, 0},
  {0, -UCL_SQRT1_2, 1 + UCL_SQRT1_2},
};
static const double UCL_FN(RKG_B)[4] = {
  1.0 / 6, (2 - 2 * UCL_SQRT1_2) / 6, (2 + 2 * UCL_SQRT1_2) / 6, 1.0 / 6,
};

/* stage t's point of `rows` rows of `cols` values, rs apart, whose stage
 * derivatives stand ks apart from k: y = x + h sum_{j<t} a_tj k_j. The
 * state (rkg_point: one value a row) and the step Jacobians' tangent rows
 * (lanes/jacobian.inl: a value per direction) */
static inline void UCL_FN(rkg_point_rows)(const ucl_d* x, const ucl_d* k, int ks, int t, double h,
                                          ucl_d* y, int rows, int cols, int rs)
{
  const double* a = UCL_FN(RKG_A)[t];
  for (int i = 0; i < rows; i++)
    for (int c = 0; c < cols; c++) y[i * rs + c] = x[i * rs + c];
  for (int j = 0; j < t; j++)
    if (h * a[j] != 0)
      for (int i = 0; i < rows; i++)
        for (int c = 0; c < cols; c++) y[i * rs + c] += h * a[j] * k[j * ks + i * rs + c];
}

/* stage t's point over the state's components [lo, hi): rkg_point_rows at
 * one value a row, written out for the step's hot loop */
static inline void UCL_FN(rkg_point)(const ucl_d* x, ucl_d (*k)[UC_NX], int t, double h, ucl_d* y,
                                     int lo, int hi)
{
  const double* a = UCL_FN(RKG_A)[t];
  for (int i = lo; i < hi; i++) y[i] = x[i];
  for (int j = 0; j < t; j++)
    if (h * a[j] != 0)
      for (int i = lo; i < hi; i++) y[i] += h * a[j] * k[j][i];
}

/* the step of `rows` rows of `cols` values, rs apart, from their four stage
 * derivatives, ks apart from k: x += h sum_s b_s k_s */
static inline void UCL_FN(rkg_sum_rows)(ucl_d* x, const ucl_d* k, int ks, double h, int rows,
                                        int cols, int rs)
{
  const double* b = UCL_FN(RKG_B);
  for (int i = 0; i < rows; i++)
    for (int c = 0; c < cols; c++) {
      int o = i * rs + c;
      x[o] += h * (b[0] * k[o] + b[1] * k[ks + o] + b[2] * k[2 * ks + o] + b[3] * k[3 * ks + o]);
    }
}

/* the state's step from the four stages' derivatives k: rkg_sum_rows at one
 * value a row, written out for the step's hot loop */
static inline void UCL_FN(rkg_sum)(ucl_d* x, ucl_d (*k)[UC_NX], double h)
{
  const double* b = UCL_FN(RKG_B);
  for (int i = 0; i < UC_NX; i++)
    x[i] += h * (b[0] * k[0][i] + b[1] * k[1][i] + b[2] * k[2][i] + b[3] * k[3][i]);
}

/* one RKG step. Stage s's positions are x + h sum_j a_sj k_j over the
 * positions, whose k_j are stage j's rates, known one stage before stage s's
 * own rates (x + h sum_j a_sj k_j over the rates, k_j = stage j's
 * accelerations): the position half of stage s + 1's elimination runs
 * before the rate half of stage s (elim_position) */
static inline void UCL_FN(rkg)(const UCL_FN(model) * m, ucl_d* x, const ucl_d* Q, double h,
                               ucl_i* st)
{
  enum { NQ = UC_NQ };
  ucl_d k[4][UC_NX], y[4][UC_NX];
  UCL_FN(elim) e[2];
  /* round t: stage t's positions and the position half of its elimination,
   * then the rate half of stage t - 1 and stage t's rates */
  for (int t = 0; t <= 4; t++) {
    if (t < 4) {
      UCL_FN(rkg_point)(x, k, t, h, y[t], 0, NQ);
      UCL_FN(elim_position)(m, y[t], &e[t & 1]);
    }
    if (t > 0) UCL_FN(elim_rate)(m, y[t - 1] + NQ, Q, &e[(t - 1) & 1], k[t - 1] + NQ, st);
    if (t < 4) {
      UCL_FN(rkg_point)(x, k, t, h, y[t], NQ, UC_NX);
      for (int i = 0; i < NQ; i++) k[t][i] = y[t][NQ + i];
    }
  }
  UCL_FN(rkg_sum)(x, k, h);
}

/* the models of W envs: ms[l] into lane l; one model for the group (a batch
 * of Table 1) a splat each, not W lane inserts */
static inline void UCL_FN(load_model)(const ucModel* const* ms, UCL_FN(model) * m)
{
  int shared = 1;
  for (int l = 1; l < UCL_W; l++) shared &= ms[l] == ms[0];
  if (shared) {
    const double* pv = (const double*)&ms[0]->p;
    for (int i = 0; i < UC_NPARAM; i++) m->p[i] = UCL_SPLAT(pv[i]);
    for (int i = 0; i < UC_NQ; i++) m->friction[i] = UCL_SPLAT(ms[0]->friction[i]);
    m->proj_tol = UCL_SPLAT(ms[0]->proj_tol);
    m->proj_iter = UCL_SPLAT((double)ms[0]->proj_iter);
    return;
  }
  for (int l = 0; l < UCL_W; l++) {
    const double* pv = (const double*)&ms[l]->p;
    for (int i = 0; i < UC_NPARAM; i++) UCL_LANE_SET(m->p[i], l, pv[i]);
    for (int i = 0; i < UC_NQ; i++) UCL_LANE_SET(m->friction[i], l, ms[l]->friction[i]);
    UCL_LANE_SET(m->proj_tol, l, ms[l]->proj_tol);
    UCL_LANE_SET(m->proj_iter, l, (double)ms[l]->proj_iter);
  }
}

/* the lanes of W envs: model ms[l], state xs[l] (22), forces Qs[l] (11) */
static inline void UCL_FN(load)(const ucModel* const* ms, const double* const* xs,
                                const double* const* Qs, UCL_FN(model) * m, ucl_d* x, ucl_d* Q)
{
  UCL_FN(load_model)(ms, m);
  for (int l = 0; l < UCL_W; l++) {
    for (int i = 0; i < UC_NX; i++) UCL_LANE_SET(x[i], l, xs[l][i]);
    for (int i = 0; i < UC_NQ; i++) UCL_LANE_SET(Q[i], l, Qs[l][i]);
  }
}

/* what follows every RKG step of every path (the step, its Jacobians, its
 * VJP, integrate.c's pluggable solve): the projection, then the test that
 * the state is finite */
UCL_INLINE void UCL_FN(settle)(const UCL_FN(model) * m, ucl_d* x, ucl_i* st)
{
  UCL_FN(project)(m, x, st);
  UCL_FAIL(~UCL_FN(finite)(x, UC_NX), UC_ERR_NONFINITE);
}

/* one substep of the primal: an RKG step of h with Q held, settled */
UCL_INLINE void UCL_FN(substep)(const UCL_FN(model) * m, ucl_d* x, const ucl_d* Q, double h,
                                   ucl_i* st)
{
  UCL_FN(rkg)(m, x, Q, h, st);
  UCL_FN(settle)(m, x, st);
}

/* the end of every path's control step from the thighs' and shanks' angles
 * th0 (4) at its start to x: a thigh or shank turning by more than half a
 * revolution in one step is no motion of the robot but an integration that
 * diverged, its projection closing the loops on a far branch (dt = 1 s from
 * rest ends at +-180 rad): UC_ERR_PROJECTION */
UCL_INLINE void UCL_FN(turn_check)(const ucl_d* th0, const ucl_d* x, ucl_i* st)
{
  ucl_i far = {0};
  for (int i = 0; i < 4; i++) far |= ~UCL_TRUE(UCL_FABS(x[UC_TH1 + i] - th0[i]) <= UC_PI);
  UCL_FAIL(far, UC_ERR_PROJECTION);
}

/* the lanes' control step from x under Q held, in place: the checks, then
 * `substeps` substeps of dt / substeps, then the turn check (step_group and
 * lanes/assemble.inl's diff_step_group) */
static inline void UCL_FN(advance)(const UCL_FN(model) * m, ucl_d* x, const ucl_d* Q, double dt,
                                   int substeps, ucl_i* st)
{
  UCL_FAIL(~UCL_FN(finite)(x, UC_NX) | ~UCL_FN(finite)(Q, UC_NQ), UC_ERR_NONFINITE);
  ucl_d th0[4];
  for (int i = 0; i < 4; i++) th0[i] = x[UC_TH1 + i];
  double h = dt / substeps;
  for (int s = 0; s < substeps; s++) UCL_FN(substep)(m, x, Q, h, st);
  UCL_FN(turn_check)(th0, x, st);
}

/* lane l's status out of stv into *status, and its 22-state x into xo when
 * it is UC_OK and xo is not NULL: whether lane l's outputs are to be written
 * (every group function's write-back: a failed lane writes nothing) */
static inline int UCL_FN(store_lane)(ucl_i stv, int l, int32_t* status, const ucl_d* x, double* xo)
{
  (void)l; /* one lane: UCL_LANE reads no index */
  int32_t code = (int32_t)UCL_LANE(stv, l);
  *status = code;
  if (code != UC_OK) return 0;
  if (xo)
    for (int i = 0; i < UC_NX; i++) xo[i] = UCL_LANE(x[i], l);
  return 1;
}

#ifndef UCL_STAGES_ONLY /* the scalar stage files take the stages, not the group step */
/* W envs, one step of dt in `substeps` RKG steps with Q held: env l's model
 * ms[l], state xs[l] (22; written only when status[l] comes back UC_OK),
 * forces Qs[l] (11). dt > 0 and substeps >= 1 are the caller's to check.
 * Pointers may repeat (a group padded with copies of one env). */
void UCL_FN(step_group)(const ucModel* const* ms, double* const* xs, const double* const* Qs,
                            double dt, int substeps, int32_t* status)
{
  UCL_FN(model) m;
  ucl_d x[UC_NX], Q[UC_NQ];
  UCL_FN(load)(ms, (const double* const*)xs, Qs, &m, x, Q);
  ucl_i stv = {0};
  UCL_FN(advance)(&m, x, Q, dt, substeps, &stv);
  for (int l = 0; l < UCL_W; l++) UCL_FN(store_lane)(stv, l, status + l, x, xs[l]);
}
#endif
