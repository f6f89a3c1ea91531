/* jacobian.c -- exact Jacobians of the accelerations and of one control
 * step in the independent states z = (psi, alpha, gamma, beta, eta, rates).
 *
 * Forward mode: a tangent X (22 x nd) of the state is seeded with one
 * column per independent state and torque, put on the constraint manifold
 * (uci_manifold_tangent), and carried through each RKG stage by the exact
 * derivative of the constrained accelerations (uci_accel_tangent, from the
 * generated partials of csrc/gen/jacobian_lanes_gen.h) and through each
 * projection by the implicit function theorem. docs/dynamics.md derives it.
 * The step Jacobians are lanes/jacobian.inl's, at one lane for one env and at
 * the step's lane width (lanes.c) for many; the accelerations' too, at one lane. */
#include "groups.h"

#include <string.h>

const int uci_z_row[UC_NZ] = {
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
  memset(X, 0, sizeof(double) * UC_NX * ND);
  for (int j = 0; j < UC_NZ; j++) X[uci_z_row[j] * ND + j] = 1;
  uci_torque_columns(act, nu, dQ, ND, UC_NZ);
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
    const double* row = D + uci_z_row[i] * ND; /* psi..eta rows of qdd */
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
  if (!A || !B) return UC_ERR_ARGUMENT;
  uciJacOut out = {x_next, A, B, P, NULL};
  uci_step_jacobians_lanes(1, act, &m, &x, &u, dt, substeps, &out, &st);
  return (ucStatus)st;
}

ucStatus uc_step_param_jacobian(const ucModel* m, ucActuation act, const double* x,
                                const double* u, double dt, int substeps, double* x_next,
                                double* S)
{
  int32_t st;
  if (!m || !x || !u || !S) return UC_ERR_ARGUMENT;
  uciJacOut out = {x_next, NULL, NULL, NULL, S};
  uci_step_jacobians_lanes(1, act, &m, &x, &u, dt, substeps, &out, &st);
  return (ucStatus)st;
}

/* the envs of uci_step_jacobians_lanes and the group being packed */
typedef struct {
  ucActuation act;
  const ucModel* const* ms;
  const double *const *xs, *const *us;
  const uciJacOut* out;
  const double* dQ;
  int nu, substeps, want_ab, want_s;
  double dt;
  const ucModel* mp[UCI_MAX_LANES];
  const double *xp[UCI_MAX_LANES], *Qp[UCI_MAX_LANES];
  double Q[UCI_MAX_LANES][UC_NQ], pad_A[UC_NZ * UC_NZ], pad_B[UC_NZ * (ND - UC_NZ)];
  double pad_S[UC_NS * UC_NPARAM];
  uciJacOut op[UCI_MAX_LANES];
} jac_groups;

static int32_t jac_pack(void* ctx, size_t i, int l, int pad)
{
  jac_groups* c = ctx;
  int nu;
  if (!pad) {
    ucStatus st = check(c->act, c->xs[i], c->us[i], &nu);
    if (st != UC_OK) return st;
  }
  c->mp[l] = c->ms[i];
  c->xp[l] = c->xs[i];
  uc_actuate(c->act, c->us[i], c->Q[l]);
  c->Qp[l] = c->Q[l];
  c->op[l] = pad ? (uciJacOut){NULL, c->pad_A, c->pad_B, NULL, c->pad_S} : c->out[i];
  return UC_OK;
}

static void jac_run(void* ctx, const uciLanes* p, int32_t* st)
{
  jac_groups* c = ctx;
  if (c->want_ab) p->jacobian(c->mp, c->xp, c->Qp, c->dQ, c->nu, c->dt, c->substeps, c->op, st);
  if (!c->want_s) return;
  /* the parameters' columns in a pass of their own: the state's Jacobians keep
   * their bits and their cost when S is not wanted */
  int32_t sts[UCI_MAX_LANES];
  p->param_jacobian(c->mp, c->xp, c->Qp, c->dQ, c->nu, c->dt, c->substeps, c->op,
                    c->want_ab ? sts : st);
  for (int l = 0; c->want_ab && l < p->width; l++)
    if (st[l] == UC_OK) st[l] = sts[l];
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
  uci_torque_columns(act, nu, dQ, ND, UC_NZ);
  jac_groups c; /* the lane arrays are the packer's to fill */
  c.act = act, c.ms = ms, c.xs = xs, c.us = us, c.out = out, c.dQ = dQ;
  c.nu = nu, c.substeps = substeps, c.dt = dt;
  c.want_ab = k > 0 && out[0].A != NULL, c.want_s = k > 0 && out[0].S != NULL;
  uci_groups(uci_lanes(), (size_t)(k < 0 ? 0 : k), jac_pack, jac_run, &c, st);
}
