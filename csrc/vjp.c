/* vjp.c -- reverse mode of one control step: the exact vector-Jacobian
 * product in the differentiable state s = (x0, y0, z) (UC_NS = 12), for one
 * env (uc_step_vjp) and for many at the step's lane width (the batch's
 * uc_batch_step_vjp). The adjoint itself is lanes/vjp.inl's, built with the
 * step in each lanes_*.c; this file checks, pads and dispatches, as
 * jacobian.c does for the forward mode. docs/gradients.md derives it. */
#include "groups.h"

#include <math.h>
#include <string.h>

void uci_vjp_failed_rows(const double* g, int nu, double* gs, double* gu, double* gp)
{
  /* the cotangent's NaN propagates as the arithmetic would; a finite one
   * meets no step to go through */
  double fill = ucu_all_finite(g, UC_NS) ? 0.0 : NAN;
  for (int r = 0; r < UC_NS; r++) gs[r] = fill;
  for (int j = 0; j < nu; j++) gu[j] = fill;
  for (int k = 0; gp && k < UC_NPARAM; k++) gp[k] = fill;
}

ucStatus uc_step_vjp(const ucModel* m, ucActuation act, const double* x, const double* u,
                     double dt, int substeps, const double* g, double* x_next, double* gs,
                     double* gu)
{
  if (!m || !x || !u || !g || !gs || !gu) return UC_ERR_ARGUMENT;
  int32_t st;
  uciVjpOut out = {x_next, gs, gu, NULL};
  uci_step_vjp_lanes(1, act, &m, &x, &u, &g, dt, substeps, &out, &st);
  return (ucStatus)st;
}

ucStatus uc_step_vjp_params(const ucModel* m, ucActuation act, const double* x, const double* u,
                            double dt, int substeps, const double* g, double* x_next, double* gs,
                            double* gu, double* gp)
{
  if (!m || !x || !u || !g || !gs || !gu) return UC_ERR_ARGUMENT;
  int32_t st;
  uciVjpOut out = {x_next, gs, gu, gp};
  uci_step_vjp_lanes(1, act, &m, &x, &u, &g, dt, substeps, &out, &st);
  return (ucStatus)st;
}

/* the envs of uci_step_vjp_lanes and the group being packed */
typedef struct {
  ucActuation act;
  const ucModel* const* ms;
  const double *const *xs, *const *us, *const *gs;
  const uciVjpOut* out;
  const double* Qu;
  int nu, substeps, wrt_p;
  double dt;
  const ucModel* mp[UCI_MAX_LANES];
  const double *xp[UCI_MAX_LANES], *Qp[UCI_MAX_LANES], *gp[UCI_MAX_LANES];
  double Q[UCI_MAX_LANES][UC_NQ], pad_gs[UC_NS], pad_gu[6], pad_gp[UC_NPARAM];
  uciVjpOut op[UCI_MAX_LANES];
} vjp_groups;

static int32_t vjp_pack(void* ctx, size_t i, int l, int pad)
{
  vjp_groups* c = ctx;
  if (!pad && !(ucu_all_finite(c->xs[i], UC_NX) && ucu_all_finite(c->us[i], c->nu) &&
                ucu_all_finite(c->gs[i], UC_NS)))
    return UC_ERR_NONFINITE;
  c->mp[l] = c->ms[i];
  c->xp[l] = c->xs[i];
  c->gp[l] = c->gs[i];
  uc_actuate(c->act, c->us[i], c->Q[l]);
  c->Qp[l] = c->Q[l];
  c->op[l] = pad ? (uciVjpOut){NULL, c->pad_gs, c->pad_gu, c->pad_gp} : c->out[i];
  return UC_OK;
}

static void vjp_run(void* ctx, const uciLanes* p, int32_t* st)
{
  vjp_groups* c = ctx;
  (c->wrt_p ? p->vjp_params : p->vjp)(c->mp, c->xp, c->Qp, c->gp, c->Qu, c->nu, c->dt,
                                      c->substeps, c->op, st);
}

void uci_step_vjp_lanes(int k, ucActuation act, const ucModel* const* ms, const double* const* xs,
                        const double* const* us, const double* const* gs, double dt,
                        int substeps, const uciVjpOut* out, int32_t* st)
{
  int nu = uc_actuation_size(act);
  if (!(dt > 0) || substeps < 1 || nu == 0 || nu > 6) {
    for (int l = 0; l < k; l++) st[l] = UC_ERR_ARGUMENT;
    for (int l = 0; nu > 0 && nu <= 6 && l < k; l++)
      uci_vjp_failed_rows(gs[l], nu, out[l].gs, out[l].gu, out[l].gp);
    return;
  }
  double Qu[UC_NQ * 6];
  uci_torque_columns(act, nu, Qu, 6, 0);
  vjp_groups c; /* the lane arrays are the packer's to fill */
  c.act = act, c.ms = ms, c.xs = xs, c.us = us, c.gs = gs, c.out = out, c.Qu = Qu;
  c.nu = nu, c.substeps = substeps, c.dt = dt, c.wrt_p = k > 0 && out[0].gp != NULL;
  uci_groups(uci_lanes(), (size_t)(k < 0 ? 0 : k), vjp_pack, vjp_run, &c, st);
  for (int i = 0; i < k; i++)
    if (st[i] != UC_OK) uci_vjp_failed_rows(gs[i], nu, out[i].gs, out[i].gu, out[i].gp);
}
