/* integrate.c -- Runge-Kutta-Gill, 4th order, from one coefficient table. */
#include "internal.h"

#include <string.h>

/* Gill's method in Butcher form (DESIGN.md sect. 2); the time nodes are
 * unused because Q is held over the step. */
#define UC_SQRT1_2 0.70710678118654752440
static const double RKG_A[4][3] = {
  {0, 0, 0},
  {0.5, 0, 0},
  {-0.5 + UC_SQRT1_2, 1 - UC_SQRT1_2, 0},
  {0, -UC_SQRT1_2, 1 + UC_SQRT1_2},
};
static const double RKG_B[4] = {
  1.0 / 6, (2 - 2 * UC_SQRT1_2) / 6, (2 + 2 * UC_SQRT1_2) / 6, 1.0 / 6,
};

ucStatus uc_derivative(const ucModel* m, const double* x, const double* Q, double* xdot)
{
  memcpy(xdot, x + UC_NQ, sizeof(double) * UC_NQ);
  ucStatus st = uc_accelerations(m, x, x + UC_NQ, Q, xdot + UC_NQ, NULL);
  /* the reduced solve never reads the rolling rates x0', y0': a NaN there
   * would come back as UC_OK in xdot */
  if (st == UC_OK && !ucu_all_finite(xdot, UC_NQ)) st = UC_ERR_NONFINITE;
  return st;
}

/* one RKG step of x, each stage's accelerations from accel */
static ucStatus rkg_step(const ucModel* m, double* x, const double* Q, double h,
                         uci_accel_fn accel, void* ctx)
{
  double k[4][UC_NX], y[UC_NX];
  for (int s = 0; s < 4; s++) {
    memcpy(y, x, sizeof y);
    for (int j = 0; j < s; j++) {
      double a = h * RKG_A[s][j];
      if (a != 0)
        for (int i = 0; i < UC_NX; i++) y[i] += a * k[j][i];
    }
    memcpy(k[s], y + UC_NQ, sizeof(double) * UC_NQ);
    ucStatus st = accel(m, ctx, y, y + UC_NQ, Q, k[s] + UC_NQ);
    if (st != UC_OK) return st;
  }
  for (int i = 0; i < UC_NX; i++)
    x[i] += h * (RKG_B[0] * k[0][i] + RKG_B[1] * k[1][i] + RKG_B[2] * k[2][i] + RKG_B[3] * k[3][i]);
  return UC_OK;
}

/* the dense step is lane_step.h at one lane (lanes_scalar.c): the same
 * arithmetic as every lane of the batch's vector paths */
ucStatus uc_step(const ucModel* m, double* x, const double* Q, double dt, int substeps)
{
  if (!(dt > 0) || substeps < 1) return UC_ERR_ARGUMENT;
  int32_t st;
  ucl1_step_group(&m, &x, &Q, dt, substeps, &st);
  return (ucStatus)st;
}

/* substeps of RKG + projection with Q held, the KKT solve pluggable (the
 * step Jacobians carry their tangents in jacobian_lanes.h) */
ucStatus uci_step(const ucModel* m, double* x, const double* Q, double dt, int substeps,
                  uci_accel_fn accel, void* ctx)
{
  if (!(dt > 0) || substeps < 1) return UC_ERR_ARGUMENT;
  if (!ucu_all_finite(x, UC_NX) || !ucu_all_finite(Q, UC_NQ)) return UC_ERR_NONFINITE;
  double work[UC_NX];
  memcpy(work, x, sizeof work);
  double h = dt / substeps;
  for (int s = 0; s < substeps; s++) {
    ucStatus st = rkg_step(m, work, Q, h, accel, ctx);
    if (st == UC_OK) st = uc_project(m, work);
    if (st == UC_OK && !ucu_all_finite(work, UC_NX)) st = UC_ERR_NONFINITE;
    if (st != UC_OK) return st;
  }
  memcpy(x, work, sizeof work);
  return UC_OK;
}
