/* solve.c -- the constrained forward dynamics of one environment, dense.
 *
 * The KKT system  M qdd + h = Q + A^T lam,  A qdd = -Adot qd  is solved by
 * eliminating the constraints instead of factoring its 17x17 matrix:
 *  - rolling is built into the generator's 9-speed form u = (psi' .. eta'),
 *    M9 = T^T M T, h9 = T^T (h + M Tdot u) with T the rolling map, so its
 *    two rows and multipliers drop out;
 *  - each loop's two rows are solved for its (thigh, shank) accelerations,
 *    a 2x2 block B_k that is invertible because the knee is never straight:
 *    u' = G f' + a0, with f = (psi, alpha, gamma, beta, eta) the free speeds,
 *    G (9x5) the null-space basis and a0 = the loop's -B^-1 (Adot qd);
 *  - the 5x5 reduced system (G^T M9 G) f' = G^T (Q9 - h9 - M9 a0) is
 *    symmetric positive definite away from |gamma| = pi/2: Cholesky.
 * This is the same solution as the KKT solve (tests check it against the
 * full 17x17 system factored by KLU and against an independent NumPy
 * formulation) at a tenth of the work. */
#include "internal.h"

#include <math.h>
#include <string.h>

enum { NU = UC_NU, NF = UC_NFREE };

/* rows of u for the free speeds f and the loops' dependent (thigh, shank) */
static const int FREE_ROW[NF] = {0, 1, 2, 3, 8};     /* psi alpha gamma beta eta */
static const int DEP_ROW[2][2] = {{4, 5}, {6, 7}};  /* (th1, th2), (th3, th4) */

/* the elimination of one evaluation, kept for the multipliers */
typedef struct Elim {
  double sc[UC_NTRIG], M9[NU * NU], h9[NU], J[UC_NLOOP * UC_NQ], bl[UC_NLOOP];
  double gp[NU], gb[NU], B[2][4], Q9[NU], R[NF * NF], u1[NU];
} Elim;

static ucStatus eliminate(const ucModel* m, const double* q, const double* qd, const double* Q,
                          Elim* e, double* qdd)
{
  double* sc = e->sc;
  double* M9 = e->M9;
  double* h9 = e->h9;
  double* J = e->J;
  double* bl = e->bl;
  memset(J, 0, sizeof e->J);
  uci_trig(q, sc);
  uci_mass_bias9(m, sc, qd, M9, h9);
  ucg_loop_jacobian(&m->p, sc, J);
  ucg_loop_bias(&m->p, sc, qd, bl);

  /* the null-space basis: f = (psi, alpha, gamma, beta, eta); alpha, gamma
   * and eta are free rows only, psi and beta also move the four loop rows:
   * g_psi, g_beta = -B^-1 (dc/dpsi, dc/dbeta); a0 = -B^-1 (Adot qd)_loops */
  double* gp = e->gp;
  double* gb = e->gb;
  double a0[NU] = {0};
  double (*B)[4] = e->B;
  memset(gp, 0, sizeof e->gp);
  memset(gb, 0, sizeof e->gb);
  for (int k = 0; k < 2; k++) {
    const double* r0 = J + 2 * k * UC_NQ;
    const double* r1 = r0 + UC_NQ;
    double ypsi[2] = {-r0[UC_PSI], -r1[UC_PSI]}, ybeta[2] = {-r0[UC_BETA], -r1[UC_BETA]};
    double yb[2] = {-bl[2 * k], -bl[2 * k + 1]};
    int d = 4 + 2 * k; /* (th1, th2) or (th3, th4) */
    uci_loop_block(J, k, B[k]);
    if (uci_solve2(B[k], ypsi, gp + d)) return UC_ERR_SOLVE;
    uci_solve2(B[k], ybeta, gb + d);
    uci_solve2(B[k], yb, a0 + d);
  }
  gp[0] = 1;
  gb[3] = 1;

  /* the rolling map carries the contact point's forces to psi */
  double r = m->p.r_w, sa = sc[2], ca = sc[3];
  double* Q9 = e->Q9;
  for (int i = 0; i < NU; i++) Q9[i] = Q[i + 2];
  Q9[0] += r * (ca * Q[UC_X0] + sa * Q[UC_Y0]);

  /* MG = M9 G column by column, rhs = Q9 - h9 - M9 a0 (a0 lives in rows 4..7) */
  double MG[NF][NU], rhs[NU];
  for (int i = 0; i < NU; i++) {
    const double* Mi = M9 + i * NU;
    double mp = 0, mb = 0, ma = 0;
    for (int k = 0; k < NU; k++) {
      mp += Mi[k] * gp[k];
      mb += Mi[k] * gb[k];
    }
    for (int k = 4; k < 8; k++) ma += Mi[k] * a0[k];
    MG[0][i] = mp;
    MG[1][i] = Mi[1];
    MG[2][i] = Mi[2];
    MG[3][i] = mb;
    MG[4][i] = Mi[8];
    rhs[i] = Q9[i] - h9[i] - ma;
  }
  /* R = G^T M G and f = G^T rhs: unit columns pick rows, psi and beta dot */
  double* R = e->R;
  double f[NF];
  const double* g[NF] = {gp, NULL, NULL, gb, NULL};
  for (int i = 0; i < NF; i++) {
    for (int j = 0; j <= i; j++) {
      double t;
      if (g[i]) {
        t = 0;
        for (int k = 0; k < NU; k++) t += g[i][k] * MG[j][k];
      } else {
        t = MG[j][FREE_ROW[i]];
      }
      R[i * NF + j] = t;
    }
    if (g[i]) {
      double t = 0;
      for (int k = 0; k < NU; k++) t += g[i][k] * rhs[k];
      f[i] = t;
    } else {
      f[i] = rhs[FREE_ROW[i]];
    }
  }
  if (ucu_cholesky(R, NF)) return UC_ERR_SOLVE;
  double inv[NF];
  for (int i = 0; i < NF; i++) inv[i] = 1.0 / R[i * NF + i];
  ucu_llt_solve_inv(R, inv, NF, f);

  double* u1 = e->u1;
  for (int i = 0; i < NU; i++) u1[i] = a0[i] + gp[i] * f[0] + gb[i] * f[3];
  u1[1] = f[1];
  u1[2] = f[2];
  u1[8] = f[4];
  memcpy(qdd + 2, u1, sizeof e->u1);
  double w = r * qd[UC_PSI] * qd[UC_ALPHA];
  qdd[UC_X0] = r * ca * u1[0] - w * sa;
  qdd[UC_Y0] = r * sa * u1[0] + w * ca;
  return ucu_all_finite(qdd, UC_NQ) ? UC_OK : UC_ERR_NONFINITE;
}

/* the loop multipliers of an elimination whose accelerations are u1 */
static void loop_multipliers(const Elim* e, double* lam)
{
  const double *M9 = e->M9, *h9 = e->h9, *Q9 = e->Q9, *u1 = e->u1;
  for (int k = 0; k < 2; k++) {
    double y[2], Bt[4] = {e->B[k][0], e->B[k][2], e->B[k][1], e->B[k][3]};
    for (int d = 0; d < 2; d++) {
      int i = DEP_ROW[k][d];
      double s = h9[i] - Q9[i];
      for (int j = 0; j < NU; j++) s += M9[i * NU + j] * u1[j];
      y[d] = s;
    }
    uci_solve2(Bt, y, lam + 2 * k);
  }
}

ucStatus uc_accelerations(const ucModel* m, const double* q, const double* qd,
                          const double* Q, double* qdd, double* lam)
{
  Elim e;
  ucStatus st = eliminate(m, q, qd, Q, &e, qdd);
  if (st != UC_OK || !lam) return st;

  /* multipliers: A^T lam = M qdd + h - Q. Loop k's are the only ones in
   * its thigh and shank rows (B_k^T lam_k), the rolling ones the only ones
   * in the x0, y0 rows of the full form */
  loop_multipliers(&e, lam);
  double M[UC_NQ * UC_NQ], h[UC_NQ];
  uc_mass_bias(m, q, qd, M, h);
  for (int r2 = 0; r2 < 2; r2++) {
    double s = h[r2] - Q[r2];
    for (int j = 0; j < UC_NQ; j++) s += M[r2 * UC_NQ + j] * qdd[j];
    lam[4 + r2] = s;
  }
  return ucu_all_finite(lam, UC_NC) ? UC_OK : UC_ERR_NONFINITE;
}
