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
 * formulation) at a tenth of the work. The arithmetic is lanes/step.inl's
 * eliminate at one lane, the one copy every step path runs. */
#define UCL_W 1
#define UCL_FN(name) ucl1_##name
#define UCL_STAGES_ONLY
#include "lanes/step.inl"

ucStatus uc_accelerations(const ucModel* m, const double* q, const double* qd,
                          const double* Q, double* qdd, double* lam)
{
  ucl1_model lm;
  ucl1_elim e;
  ucl_i st = UC_OK;
  ucl1_load_model(&m, &lm);
  ucl1_eliminate(&lm, q, qd, Q, &e, qdd, &st);
  if (st != UC_OK || !lam) return (ucStatus)st;

  /* multipliers: A^T lam = M qdd + h - Q. Loop k's are the only ones in
   * its thigh and shank rows (B_k^T lam_k), the rolling ones the only ones
   * in the x0, y0 rows of the full form */
  ucl1_loop_multipliers(&e, lam);
  double M[UC_NQ * UC_NQ], h[UC_NQ];
  uc_mass_bias(m, q, qd, M, h);
  for (int r2 = 0; r2 < 2; r2++) {
    double s = h[r2] - Q[r2];
    for (int j = 0; j < UC_NQ; j++) s += M[r2 * UC_NQ + j] * qdd[j];
    lam[4 + r2] = s;
  }
  return ucu_all_finite(lam, UC_NC) ? UC_OK : UC_ERR_NONFINITE;
}
