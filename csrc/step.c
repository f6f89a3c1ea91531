/* step.c -- one env step, the one path from state to next state: controller
 * or given torques -> actuation -> RKG substeps with projection -> fall test.
 * The batch (batch.c), the task kernel (task.c, through the batch) and the
 * rollout (rollout.c) all step an env here: uc_env_step one env (dense: the
 * lane step at one lane, or KLU), uci_env_step_lanes W dense envs at once,
 * the same bits; one fall test (tilt_status) for both. */
#include "internal.h"

#include <math.h>
#include <string.h>

int uc_tilted(const double* x, double gamma_max, double beta_max)
{
  return fabs(x[UC_GAMMA]) > gamma_max || fabs(x[UC_BETA]) > beta_max;
}

/* a stepped env's status: UC_ERR_FALL past the tilt limits (a successful
 * step leaves x finite, so the test sees numbers) */
static int32_t tilt_status(const ucStepSpec* s, const double* x, int32_t st)
{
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
  double Q[UC_NQ];
  uc_actuate(s->actuation, u, Q);
  /* integration and projection (the dense step: the batch's lane step at one
   * lane); x is written only on success */
  ucStatus st = s->sparse ? uc_step_klu(m, s->sparse, w, x, Q, s->dt, s->substeps)
                          : uc_step(m, x, Q, s->dt, s->substeps);
  return (ucStatus)tilt_status(s, x, st);
}

void uci_env_step_lanes(const uciLanes* lanes, const ucStepSpec* s, int k, const ucModel* const* ms,
                        double* const* xs, const double* const* us, int32_t* st)
{
  const ucModel* mp[UCI_MAX_LANES];
  double* xp[UCI_MAX_LANES];
  const double* Qp[UCI_MAX_LANES];
  double Q[UCI_MAX_LANES][UC_NQ], pad[UC_NX];
  int32_t stl[UCI_MAX_LANES];
  if (k < lanes->width) lanes = uci_lanes_for(lanes, k);
  for (int l = 0; l < k; l++) {
    uc_actuate(s->actuation, us[l], Q[l]);
    mp[l] = ms[l];
    xp[l] = xs[l];
    Qp[l] = Q[l];
  }
  /* a partial group: copies of its first env, whose results go to scratch */
  if (k < lanes->width) memcpy(pad, xs[0], sizeof pad);
  for (int l = k; l < lanes->width; l++) {
    mp[l] = ms[0];
    xp[l] = pad;
    Qp[l] = Q[0];
  }
  if (!(s->dt > 0) || s->substeps < 1) {
    for (int l = 0; l < k; l++) st[l] = UC_ERR_ARGUMENT;
    return;
  }
  lanes->step(mp, xp, Qp, s->dt, s->substeps, stl);
  for (int l = 0; l < k; l++) st[l] = tilt_status(s, xs[l], stl[l]);
}
