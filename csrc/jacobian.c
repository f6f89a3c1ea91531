/* jacobian.c -- exact Jacobians of the accelerations and of one control
 * step in the independent states z = (psi, alpha, gamma, beta, eta, rates).
 *
 * Forward mode: a tangent X (22 x nd) of the state is seeded with one
 * column per independent state and torque, put on the constraint manifold
 * (uci_manifold_tangent), and carried through each RKG stage by the exact
 * derivative of the constrained accelerations (uci_accel_tangent, from the
 * generated partials of csrc/gen/jacobian_lanes_gen.h) and through each
 * projection by the implicit function theorem. docs/dynamics.md derives it.
 * The step Jacobians are jacobian_lanes.h's, at one lane for one env and at
 * the step's lane width (lanes.c) for many; the accelerations' too, at one lane. */
#include "internal.h"

#include <string.h>

/* rows of the 22-state that make up z */
static const int Z_ROW[UC_NZ] = {
  UC_PSI, UC_ALPHA, UC_GAMMA, UC_BETA, UC_ETA,
  UC_NQ + UC_PSI, UC_NQ + UC_ALPHA, UC_NQ + UC_GAMMA, UC_NQ + UC_BETA, UC_NQ + UC_ETA,
};

enum { ND = UCI_ND };

/* the torques' generalized forces: dQ (11 x ND), column 10 + j for torque j */
static void torque_directions(ucActuation act, int nu, double* dQ)
{
  memset(dQ, 0, sizeof(double) * UC_NQ * ND);
  for (int j = 0; j < nu; j++) {
    double e[6] = {0}, Qj[UC_NQ];
    e[j] = 1;
    uc_actuate(act, e, Qj);
    for (int i = 0; i < UC_NQ; i++) dQ[i * ND + UC_NZ + j] = Qj[i];
  }
}

/* the seed: X (22 x ND) with column j < 10 along z_j on the manifold at x,
 * columns 10 .. 10 + nu zero in x; dQ (11 x ND) the torques' generalized
 * forces; the columns after them zero */
static ucStatus seed(const ucModel* m, ucActuation act, const double* x, int nu, double* X,
                     double* dQ)
{
  memset(X, 0, sizeof(double) * UC_NX * ND);
  for (int j = 0; j < UC_NZ; j++) X[Z_ROW[j] * ND + j] = 1;
  torque_directions(act, nu, dQ);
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

/* the Jacobian paths, one per lane width of lanes.c, the step's */

ucStatus uc_step_jacobians(const ucModel* m, ucActuation act, const double* x, const double* u,
                           double dt, int substeps, double* x_next, double* A, double* B,
                           double* P)
{
  int32_t st;
  uciJacOut out = {x_next, A, B, P};
  uci_step_jacobians_lanes(1, act, &m, &x, &u, dt, substeps, &out, &st);
  return (ucStatus)st;
}

void uci_step_jacobians_lanes(int k, ucActuation act, const ucModel* const* ms,
                              const double* const* xs, const double* const* us, double dt,
                              int substeps, const uciJacOut* out, int32_t* st)
{
  int nu = uc_actuation_size(act);
  if (!(dt > 0) || substeps < 1 || nu == 0 || nu > ND - UC_NZ) {
    for (int l = 0; l < k; l++) st[l] = UC_ERR_ARGUMENT;
    return;
  }
  double dQ[UC_NQ * ND];
  torque_directions(act, nu, dQ);
  /* the step's path (uci_lanes): the same group functions at every width */
  const uciLanes* top = uci_lanes();
  const ucModel* mp[UCI_MAX_LANES];
  const double* xp[UCI_MAX_LANES];
  const double* Qp[UCI_MAX_LANES];
  double Q[UCI_MAX_LANES][UC_NQ], pad_A[UC_NZ * UC_NZ], pad_B[UC_NZ * (ND - UC_NZ)];
  uciJacOut op[UCI_MAX_LANES];
  int idx[UCI_MAX_LANES], g = 0;
  int32_t stl[UCI_MAX_LANES];
  for (int i = 0; i <= k; i++) {
    if (i < k) {
      int nu_ok;
      st[i] = check(act, xs[i], us[i], &nu_ok);
      if (st[i] == UC_OK) {
        idx[g] = i;
        mp[g] = ms[i];
        xp[g] = xs[i];
        uc_actuate(act, us[i], Q[g]);
        Qp[g] = Q[g];
        op[g] = out[i];
        g++;
      }
    }
    if (g == top->width || (i == k && g > 0)) {
      /* a partial group: the narrowest path that holds it, padded with
       * copies of its first env whose results go to scratch */
      const uciLanes* p = uci_lanes_for(top, g);
      for (int l = g; l < p->width; l++) {
        mp[l] = mp[0];
        xp[l] = xp[0];
        Qp[l] = Qp[0];
        op[l] = (uciJacOut){NULL, pad_A, pad_B, NULL};
      }
      p->jacobian(mp, xp, Qp, dQ, nu, dt, substeps, op, stl);
      for (int l = 0; l < g; l++) st[idx[l]] = stl[l];
      g = 0;
    }
  }
}
