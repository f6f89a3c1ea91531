/* jacobian.c -- exact Jacobians of the accelerations and of one control
 * step in the independent states z = (psi, alpha, gamma, beta, eta, rates).
 *
 * Forward mode: a tangent X (22 x nd) of the state is seeded with one
 * column per independent state and torque, put on the constraint manifold
 * (uci_manifold_tangent), and carried through each RKG stage by the exact
 * derivative of the constrained accelerations (uci_accel_tangent, from the
 * generated partials of csrc/gen/jacobian_gen.c) and through each
 * projection by the implicit function theorem. docs/dynamics.md derives it. */
#include "internal.h"

#include <string.h>

/* rows of the 22-state that make up z */
static const int Z_ROW[UC_NZ] = {
  UC_PSI, UC_ALPHA, UC_GAMMA, UC_BETA, UC_ETA,
  UC_NQ + UC_PSI, UC_NQ + UC_ALPHA, UC_NQ + UC_GAMMA, UC_NQ + UC_BETA, UC_NQ + UC_ETA,
};

enum { ND = UCI_ND };

/* the seed: X (22 x ND) with column j < 10 along z_j on the manifold at x,
 * columns 10 .. 10 + nu zero in x; dQ (11 x ND) the torques' generalized
 * forces; the columns after them zero */
static ucStatus seed(const ucModel* m, ucActuation act, const double* x, int nu, double* X,
                     double* dQ)
{
  enum { nd = ND };
  memset(X, 0, sizeof(double) * UC_NX * nd);
  memset(dQ, 0, sizeof(double) * UC_NQ * nd);
  for (int j = 0; j < UC_NZ; j++) X[Z_ROW[j] * nd + j] = 1;
  for (int j = 0; j < nu; j++) {
    double e[6] = {0}, Qj[UC_NQ];
    e[j] = 1;
    uc_actuate(act, e, Qj);
    for (int i = 0; i < UC_NQ; i++) dQ[i * nd + UC_NZ + j] = Qj[i];
  }
  return uci_manifold_tangent(m, x, X);
}

static ucStatus check(ucActuation act, const double* x, const double* u, int* nu)
{
  *nu = uc_actuation_size(act);
  if (*nu == 0) return UC_ERR_ARGUMENT;
  if (!ucu_all_finite(x, UC_NX) || !ucu_all_finite(u, *nu)) return UC_ERR_NONFINITE;
  return UC_OK;
}

ucStatus uc_acceleration_jacobians(const ucModel* m, ucActuation act, const double* x,
                                   const double* u, double* qdd, double* Az, double* Bu)
{
  int nu;
  ucStatus st = check(act, x, u, &nu);
  if (st != UC_OK) return st;
  double X[UC_NX * ND], dQ[UC_NQ * ND], Q[UC_NQ], a[UC_NQ], D[UC_NQ * ND];
  uc_actuate(act, u, Q);
  st = seed(m, act, x, nu, X, dQ);
  if (st == UC_OK) st = uci_accel_tangent(m, x, Q, X, dQ, a, D);
  if (st != UC_OK) return st;
  if (qdd) memcpy(qdd, a, sizeof a);
  for (int i = 0; i < UC_NFREE; i++) {
    const double* row = D + Z_ROW[i] * ND; /* psi..eta rows of qdd */
    for (int j = 0; j < UC_NZ; j++) Az[i * UC_NZ + j] = row[j];
    for (int j = 0; j < nu; j++) Bu[i * nu + j] = row[UC_NZ + j];
  }
  return UC_OK;
}

ucStatus uc_step_jacobians(const ucModel* m, ucActuation act, const double* x, const double* u,
                           double dt, int substeps, double* x_next, double* A, double* B,
                           double* P)
{
  int nu;
  if (!(dt > 0) || substeps < 1) return UC_ERR_ARGUMENT;
  ucStatus st = check(act, x, u, &nu);
  if (st != UC_OK) return st;
  double X[UC_NX * ND], dQ[UC_NQ * ND], Q[UC_NQ], w[UC_NX];
  uc_actuate(act, u, Q);
  st = seed(m, act, x, nu, X, dQ);
  memcpy(w, x, sizeof w);
  if (st == UC_OK) st = uci_step_tangent(m, w, Q, dt, substeps, X, dQ);
  if (st != UC_OK) return st;
  if (x_next) memcpy(x_next, w, sizeof w);
  for (int i = 0; i < UC_NZ; i++) {
    const double* row = X + Z_ROW[i] * ND;
    memcpy(A + i * UC_NZ, row, sizeof(double) * UC_NZ);
    memcpy(B + i * nu, row + UC_NZ, sizeof(double) * nu);
  }
  if (P) /* rows x0, y0 */
    for (int i = 0; i < 2; i++) memcpy(P + i * (UC_NZ + nu), X + i * ND, sizeof(double) * (UC_NZ + nu));
  return UC_OK;
}
