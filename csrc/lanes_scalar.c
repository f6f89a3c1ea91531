/* lanes_scalar.c -- lanes/step.inl at one lane: the scalar step (uc_step's dense
 * path) and the sines and cosines every scalar function uses (uci_trig),
 * the same arithmetic as every lane of the vector builds; and the step
 * Jacobians (lanes/jacobian.inl) at one lane. */
/* GCC's SLP vectorizer packs pairs of the one-lane step's independent
 * operations into SSE2 registers and pays more in shuffles than it saves:
 * without it the scalar step is 2.7 % faster (step_cost). It changes no
 * value (it never reassociates), only the instructions. */
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("no-tree-slp-vectorize")
#endif
#define UCL_W 1
#define UCL_FN(name) ucl1_##name
#include "lanes/all.inl"

void uci_trig(const double* q, double* sc)
{
  ucl1_trig(q, sc);
}

void ucu_sincos(double x, double* s, double* c)
{
  ucl1_sincos(x, s, c);
}

double ucu_atan2(double y, double x)
{
  return ucl1_atan2(y, x);
}

/* uc_acceleration_jacobians' tangents (jacobian.c): lanes/jacobian.inl's at
 * one lane, so the accelerations' derivatives are the step Jacobians' own
 * arithmetic */
ucStatus uci_manifold_tangent(const ucModel* m, const double* x, double* X)
{
  ucl1_model lm;
  double xl[UC_NX], Q[UC_NQ] = {0};
  const double* Qp = Q;
  ucl_i st = 0;
  ucl1_load(&m, &x, &Qp, &lm, xl, Q);
  ucl1_manifold_tangent(&lm, xl, (double(*)[UCI_ND])X, UCI_ND, -1, &st);
  return (ucStatus)st;
}

ucStatus uci_accel_tangent(const ucModel* m, const double* x, const double* Q, const double* dx,
                           const double* dQ, double* qdd, double* dqdd)
{
  ucl1_model lm;
  double xl[UC_NX], Ql[UC_NQ];
  ucl_i st = 0;
  ucl1_load(&m, &x, &Q, &lm, xl, Ql);
  ucl1_accel_tangent(&lm, xl, Ql, (const double(*)[UCI_ND])dx, dQ, UCI_ND, qdd,
                     (double(*)[UCI_ND])dqdd, &st);
  return (ucStatus)st;
}
