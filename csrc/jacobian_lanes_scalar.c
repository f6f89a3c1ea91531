/* jacobian_lanes_scalar.c -- jacobian_lanes.h at one lane: uc_step_jacobians
 * of one env, and the batch's Jacobians where no vector path is chosen. */
#define UCL_W 1
#define UCL_FN(name) ucj1_##name
#include "jacobian_lanes.h"

/* uc_acceleration_jacobians' tangent (jacobian.c): accel_tangent at one lane,
 * so the accelerations' derivatives are the step Jacobians' own arithmetic */
ucStatus uci_accel_tangent(const ucModel* m, const double* x, const double* Q, const double* dx,
                           const double* dQ, double* qdd, double* dqdd)
{
  ucj1_model lm;
  double xl[UC_NX], Ql[UC_NQ];
  ucl_i st = 0;
  ucj1_load(&m, &x, &Q, &lm, xl, Ql);
  ucj1_accel_tangent(&lm, xl, Ql, (const double(*)[UCI_ND])dx, dQ, UCI_ND, qdd,
                     (double(*)[UCI_ND])dqdd, &st);
  return (ucStatus)st;
}
