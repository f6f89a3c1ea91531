/* jacobian_fd_tmp.c -- TEMPORARY central-difference uc_step_jacobians, so the
 * optimizer can be developed before the exact (forward-mode) version of the
 * `jac` branch lands; delete this file when it does. Same prototype and
 * meaning: the start state is moved along the constraint manifold (z
 * perturbed, the 22-state rebuilt by uc_assemble + uc_complete_velocity with
 * x0, y0 held). */
#include "internal.h"

#include <string.h>

/* the consistent 22-state of z (10) with the position (x0, y0) */
static ucStatus fd_full_state(const ucModel* m, const double* z, double x0, double y0,
                              double* x)
{
  ucStatus st = uc_assemble(m, z[0], z[3], z[1], z[2], z[4], x0, y0, x);
  if (st != UC_OK) return st;
  double* qd = x + UC_NQ;
  memset(qd, 0, sizeof(double) * UC_NQ);
  qd[UC_PSI] = z[5];
  qd[UC_ALPHA] = z[6];
  qd[UC_GAMMA] = z[7];
  qd[UC_BETA] = z[8];
  qd[UC_ETA] = z[9];
  return uc_complete_velocity(m, x, qd);
}

static const int FREE_IDX[5] = {UC_PSI, UC_ALPHA, UC_GAMMA, UC_BETA, UC_ETA};

static void fd_reduce(const double* x, double* z)
{
  for (int i = 0; i < 5; i++) {
    z[i] = x[FREE_IDX[i]];
    z[5 + i] = x[UC_NQ + FREE_IDX[i]];
  }
}

/* z+ (10) and x0+, y0+ (2) of one step from z, u */
static ucStatus fd_eval(const ucModel* m, ucActuation act, const double* z, double x0, double y0,
                        const double* u, double dt, int substeps, double* zp, double* pp)
{
  double x[UC_NX], Q[UC_NQ];
  ucStatus st = fd_full_state(m, z, x0, y0, x);
  if (st != UC_OK) return st;
  uc_actuate(act, u, Q);
  st = uc_step(m, x, Q, dt, substeps);
  if (st != UC_OK) return st;
  fd_reduce(x, zp);
  pp[0] = x[UC_X0];
  pp[1] = x[UC_Y0];
  return UC_OK;
}

ucStatus uc_step_jacobians(const ucModel* m, ucActuation act, const double* x, const double* u,
                           double dt, int substeps, double* x_next, double* A, double* B,
                           double* P)
{
  int nu = uc_actuation_size(act);
  if (nu == 0 || !(dt > 0) || substeps < 1) return UC_ERR_ARGUMENT;
  if (!ucu_all_finite(x, UC_NX) || !ucu_all_finite(u, nu)) return UC_ERR_NONFINITE;
  double Q[UC_NQ], xn[UC_NX];
  memcpy(xn, x, sizeof xn);
  uc_actuate(act, u, Q);
  ucStatus st = uc_step(m, xn, Q, dt, substeps);
  if (st != UC_OK) return st;
  if (x_next) memcpy(x_next, xn, sizeof xn);
  double z[10], up[6], zp[10], zm[10], pp[2], pm[2];
  fd_reduce(x, z);
  memcpy(up, u, sizeof(double) * (size_t)nu);
  int nw = 10 + nu;
  for (int j = 0; j < nw; j++) {
    double* v = j < 10 ? z + j : up + (j - 10);
    double v0 = *v, h = 1e-6 * (1 + (v0 < 0 ? -v0 : v0));
    *v = v0 + h;
    st = fd_eval(m, act, z, x[UC_X0], x[UC_Y0], up, dt, substeps, zp, pp);
    *v = v0 - h;
    if (st == UC_OK) st = fd_eval(m, act, z, x[UC_X0], x[UC_Y0], up, dt, substeps, zm, pm);
    *v = v0;
    if (st != UC_OK) return st;
    for (int i = 0; i < 10; i++) {
      double d = (zp[i] - zm[i]) / (2 * h);
      if (j < 10) A[i * 10 + j] = d;
      else B[i * nu + (j - 10)] = d;
    }
    if (P)
      for (int i = 0; i < 2; i++) P[i * nw + j] = (pp[i] - pm[i]) / (2 * h);
  }
  return UC_OK;
}
