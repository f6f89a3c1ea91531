/* vjp.c -- reverse mode of one control step: the exact vector-Jacobian
 * product in the differentiable state s = (x0, y0, z) (UC_NS = 12), for one
 * env (uc_step_vjp) and for many at the step's lane width (the batch's
 * uc_batch_step_vjp). The adjoint itself is vjp_lanes.h's, built with the
 * step in each lanes_*.c; this file checks, pads and dispatches, as
 * jacobian.c does for the forward mode. docs/gradients.md derives it. */
#include "internal.h"

#include <string.h>

/* the torques' generalized forces, Qu (11 x 6, row-major): column j is
 * uc_actuate of the unit torque j */
static void torque_map(ucActuation act, int nu, double* Qu)
{
  memset(Qu, 0, sizeof(double) * UC_NQ * 6);
  for (int j = 0; j < nu; j++) {
    double e[6] = {0}, Qj[UC_NQ];
    e[j] = 1;
    uc_actuate(act, e, Qj);
    for (int i = 0; i < UC_NQ; i++) Qu[i * 6 + j] = Qj[i];
  }
}


ucStatus uc_step_vjp(const ucModel* m, ucActuation act, const double* x, const double* u,
                     double dt, int substeps, const double* g, double* x_next, double* gs,
                     double* gu)
{
  if (!m || !x || !u || !g || !gs || !gu) return UC_ERR_ARGUMENT;
  int32_t st;
  uciVjpOut out = {x_next, gs, gu};
  uci_step_vjp_lanes(1, act, &m, &x, &u, &g, dt, substeps, &out, &st);
  return (ucStatus)st;
}

void uci_step_vjp_lanes(int k, ucActuation act, const ucModel* const* ms, const double* const* xs,
                        const double* const* us, const double* const* gs, double dt,
                        int substeps, const uciVjpOut* out, int32_t* st)
{
  int nu = uc_actuation_size(act);
  if (!(dt > 0) || substeps < 1 || nu == 0 || nu > 6) {
    for (int l = 0; l < k; l++) st[l] = UC_ERR_ARGUMENT;
    return;
  }
  double Qu[UC_NQ * 6];
  torque_map(act, nu, Qu);
  /* the step's path (uci_lanes): the same group functions at every width */
  const uciLanes* top = uci_lanes();
  const ucModel* mp[UCI_MAX_LANES];
  const double *xp[UCI_MAX_LANES], *Qp[UCI_MAX_LANES], *gp[UCI_MAX_LANES];
  double Q[UCI_MAX_LANES][UC_NQ], pad_gs[UC_NS], pad_gu[6];
  uciVjpOut op[UCI_MAX_LANES];
  int idx[UCI_MAX_LANES], g = 0;
  int32_t stl[UCI_MAX_LANES];
  for (int i = 0; i <= k; i++) {
    if (i < k) {
      st[i] = ucu_all_finite(xs[i], UC_NX) && ucu_all_finite(us[i], nu) &&
                      ucu_all_finite(gs[i], UC_NS)
                  ? UC_OK
                  : UC_ERR_NONFINITE;
      if (st[i] == UC_OK) {
        idx[g] = i;
        mp[g] = ms[i];
        xp[g] = xs[i];
        gp[g] = gs[i];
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
        gp[l] = gp[0];
        op[l] = (uciVjpOut){NULL, pad_gs, pad_gu};
      }
      p->vjp(mp, xp, Qp, gp, Qu, nu, dt, substeps, op, stl);
      for (int l = 0; l < g; l++) st[idx[l]] = stl[l];
      g = 0;
    }
  }
}
