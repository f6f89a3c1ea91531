/* step.c -- the env step: torques (a controller's, held over the step, or
 * given) -> uc_actuate -> lanes/step.inl's advance (substeps of RKG, each
 * settled by the projection) -> the fall test. uci_env_step_lanes runs it for
 * a group of envs in a SIMD path's lanes: the batch's dense envs (batch.c,
 * and the task kernel through it) and, at one lane, uc_env_step's dense env
 * (the rollout's). The KLU branch of uc_env_step has the same stages with
 * its own solve (integrate.c's uci_step); the differentiable forward
 * (diffstep.c) fuses the assembly into the lanes and ends with the same
 * fall test (uci_fall_status). */
#include "groups.h"

#include <math.h>
#include <string.h>

int uc_tilted(const double* x, double gamma_max, double beta_max)
{
  return fabs(x[UC_GAMMA]) > gamma_max || fabs(x[UC_BETA]) > beta_max;
}

int32_t uci_fall_status(const ucStepSpec* s, const double* x, int32_t st)
{
  /* a successful step leaves x finite, so the test sees numbers */
  return st == UC_OK && uc_tilted(x, s->gamma_max, s->beta_max) ? UC_ERR_FALL : st;
}

ucStatus uc_env_step(const ucModel* m, const ucStepSpec* s, const ucController* c, int w,
                     double t, double* x, double* u)
{
  /* torques: the controller's at the start of the step, held over it */
  if (c) {
    ucStatus st = uc_control(m, c, t, x, u);
    if (st != UC_OK) return st;
  }
  if (!s->sparse) { /* the dense step: the batch's group step at one lane */
    int32_t st;
    const double* up = u;
    uci_env_step_lanes(uci_lanes_for(uci_lanes(), 1), s, 1, &m, &x, &up, &st);
    return (ucStatus)st;
  }
  double Q[UC_NQ];
  uc_actuate(s->actuation, u, Q);
  /* x is written only on success */
  return (ucStatus)uci_fall_status(s, x, uc_step_klu(m, s->sparse, w, x, Q, s->dt, s->substeps));
}

/* the envs of uci_env_step_lanes and the group being packed */
typedef struct {
  const ucStepSpec* s;
  const ucModel* const* ms;
  double* const* xs;
  const double* const* us;
  const ucModel* mp[UCI_MAX_LANES];
  double* xp[UCI_MAX_LANES];
  const double* Qp[UCI_MAX_LANES];
  double Q[UCI_MAX_LANES][UC_NQ], pad[UC_NX];
} step_groups;

static int32_t step_pack(void* ctx, size_t i, int l, int pad)
{
  step_groups* c = ctx;
  uc_actuate(c->s->actuation, c->us[i], c->Q[l]);
  c->mp[l] = c->ms[i];
  c->Qp[l] = c->Q[l];
  c->xp[l] = c->xs[i];
  if (pad) { /* the step writes x in place: a copy, whose result is scratch */
    memcpy(c->pad, c->xs[i], sizeof c->pad);
    c->xp[l] = c->pad;
  }
  return UC_OK;
}

static void step_run(void* ctx, const uciLanes* p, int32_t* st)
{
  step_groups* c = ctx;
  p->step(c->mp, c->xp, c->Qp, c->s->dt, c->s->substeps, st);
  for (int l = 0; l < p->width; l++) st[l] = uci_fall_status(c->s, c->xp[l], st[l]);
}

void uci_env_step_lanes(const uciLanes* lanes, const ucStepSpec* s, int k, const ucModel* const* ms,
                        double* const* xs, const double* const* us, int32_t* st)
{
  if (!(s->dt > 0) || s->substeps < 1) {
    for (int l = 0; l < k; l++) st[l] = UC_ERR_ARGUMENT;
    return;
  }
  step_groups c; /* the lane arrays are the packer's to fill */
  c.s = s, c.ms = ms, c.xs = xs, c.us = us;
  uci_groups(lanes, (size_t)(k < 0 ? 0 : k), step_pack, step_run, &c, st);
}
