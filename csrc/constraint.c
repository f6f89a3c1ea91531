/* constraint.c -- loop closure and rolling: residuals, Jacobian, assembly,
 * and the projection that puts a state back on the constraint manifold. */
#define UCL_W 1
#define UCL_FN(name) ucl1_##name
#define UCL_STAGES_ONLY
#include "lanes/step.inl" /* the kernels and the projection, at one lane */
#include "lanes/assemble.inl" /* the assembly, at one lane */

#include <math.h>
#include <string.h>

/* ucParams as the lane kernels' packed doubles */
#define P(m) ((const double*)&(m)->p)

void uc_loop_residual(const ucModel* m, const double* q, double* c)
{
  double sc[UC_NTRIG];
  ucl1_trig(q, sc);
  ucl1_loop(P(m), sc, c);
}

void uc_constraint_jacobian(const ucModel* m, const double* q, double* A)
{
  double sc[UC_NTRIG];
  ucl1_trig(q, sc);
  memset(A, 0, sizeof(double) * UC_NC * UC_NQ);
  ucl1_loop_jacobian(P(m), sc, A);
  /* rolling: x0' - r psi' cos(alpha) = 0, y0' - r psi' sin(alpha) = 0 */
  double r = m->p.r_w, ca = sc[3], sa = sc[2];
  A[4 * UC_NQ + UC_X0] = 1;
  A[4 * UC_NQ + UC_PSI] = -r * ca;
  A[5 * UC_NQ + UC_Y0] = 1;
  A[5 * UC_NQ + UC_PSI] = -r * sa;
}

void uc_constraint_bias(const ucModel* m, const double* q, const double* qd, double* b)
{
  double sc[UC_NTRIG];
  ucl1_trig(q, sc);
  ucl1_loop_bias(P(m), sc, qd, b);
  double r = m->p.r_w, ca = sc[3], sa = sc[2];
  double w = r * qd[UC_PSI] * qd[UC_ALPHA];
  b[4] = w * sa;
  b[5] = -w * ca;
}

/* the assembly is lanes/assemble.inl's at one lane: the batch's lanes run the
 * same source, so Model.full_state, Batch.assemble and the differentiable
 * step give the same bits */
ucStatus uc_assemble(const ucModel* m, double psi, double beta, double alpha, double gamma,
                     double eta, double x0, double y0, double* q)
{
  double ql[UC_NQ];
  ucl_i st = UC_OK;
  ucl1_assemble_q(P(m), psi, beta, alpha, gamma, eta, x0, y0, ql, &st);
  if (st == UC_OK) memcpy(q, ql, sizeof ql);
  return (ucStatus)st;
}

ucStatus uc_full_state(const ucModel* m, const double* z, double* x)
{
  ucl1_model lm;
  double s[UC_NS] = {0, 0};
  ucl_i st = UC_OK;
  ucl1_load_model(&m, &lm);
  memcpy(s + 2, z, sizeof(double) * UC_NZ);
  ucl1_full_state(&lm, s, x, &st);
  if (st != UC_OK) memset(x, 0, sizeof(double) * UC_NX);
  return (ucStatus)st;
}

ucStatus uc_complete_velocity(const ucModel* m, const double* q, double* qd)
{
  ucl1_model lm;
  double sc[UC_NTRIG];
  ucl_i st = UC_OK;
  ucl1_load_model(&m, &lm);
  ucl1_trig(q, sc);
  ucl1_complete_velocity(&lm, sc, qd, &st);
  return (ucStatus)st;
}

/* Newton on each loop's (thigh, shank) with psi, beta held: a
 * coordinate-partitioned projection. It converges quadratically from the
 * O(dt^5) drift a step leaves, since the knee is never straight. */
ucStatus uc_project(const ucModel* m, double* x)
{
  /* a non-finite state is refused before the projection touches it */
  if (!ucu_all_finite(x, UC_NX)) return UC_ERR_NONFINITE;
  ucl1_model lm;
  ucl_i st = UC_OK;
  ucl1_load_model(&m, &lm);
  ucl1_project(&lm, x, &st);
  return (ucStatus)st;
}
