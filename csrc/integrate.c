/* integrate.c -- Runge-Kutta-Gill, 4th order, from lanes/step.inl's one
 * coefficient table: the dense step and the step with a pluggable solve. */
#define UCL_W 1
#define UCL_FN(name) ucl1_##name
#define UCL_STAGES_ONLY
#include "lanes/step.inl" /* the table, the stage points and the projection, at one lane */

#include <string.h>

ucStatus uc_derivative(const ucModel* m, const double* x, const double* Q, double* xdot)
{
  memcpy(xdot, x + UC_NQ, sizeof(double) * UC_NQ);
  ucStatus st = uc_accelerations(m, x, x + UC_NQ, Q, xdot + UC_NQ, NULL);
  /* the reduced solve never reads the rolling rates x0', y0': a NaN there
   * would come back as UC_OK in xdot */
  if (st == UC_OK && !ucu_all_finite(xdot, UC_NQ)) st = UC_ERR_NONFINITE;
  return st;
}

/* one RKG step of x (lanes/step.inl's table and stage points), each stage's
 * accelerations from accel */
static ucStatus rkg_step(const ucModel* m, double* x, const double* Q, double h,
                         uci_accel_fn accel, void* ctx)
{
  double k[4][UC_NX], y[UC_NX];
  for (int s = 0; s < 4; s++) {
    ucl1_rkg_point(x, k, s, h, y, 0, UC_NX);
    memcpy(k[s], y + UC_NQ, sizeof(double) * UC_NQ);
    ucStatus st = accel(m, ctx, y, y + UC_NQ, Q, k[s] + UC_NQ);
    if (st != UC_OK) return st;
  }
  ucl1_rkg_sum(x, k, h);
  return UC_OK;
}

/* the dense step is lanes/step.inl at one lane (lanes_scalar.c): the same
 * arithmetic as every lane of the batch's vector paths */
ucStatus uc_step(const ucModel* m, double* x, const double* Q, double dt, int substeps)
{
  if (!(dt > 0) || substeps < 1) return UC_ERR_ARGUMENT;
  int32_t st;
  ucl1_step_group(&m, &x, &Q, dt, substeps, &st);
  return (ucStatus)st;
}

/* substeps of RKG + projection with Q held, the KKT solve pluggable (the
 * step Jacobians carry their tangents in lanes/jacobian.inl) */
ucStatus uci_step(const ucModel* m, double* x, const double* Q, double dt, int substeps,
                  uci_accel_fn accel, void* ctx)
{
  if (!(dt > 0) || substeps < 1) return UC_ERR_ARGUMENT;
  if (!ucu_all_finite(x, UC_NX) || !ucu_all_finite(Q, UC_NQ)) return UC_ERR_NONFINITE;
  double work[UC_NX];
  memcpy(work, x, sizeof work);
  double h = dt / substeps;
  ucl1_model lm;
  ucl1_load_model(&m, &lm);
  for (int s = 0; s < substeps; s++) {
    ucl_i pst = UC_OK;
    ucStatus st = rkg_step(m, work, Q, h, accel, ctx);
    if (st == UC_OK) {
      ucl1_settle(&lm, work, &pst); /* the lane step's projection and finite test */
      st = (ucStatus)pst;
    }
    if (st != UC_OK) return st;
  }
  ucl_i pst = UC_OK;
  ucl1_turn_check(x + UC_TH1, work, &pst); /* the lane step's end */
  if (pst != UC_OK) return (ucStatus)pst;
  memcpy(x, work, sizeof work);
  return UC_OK;
}
