/* step.c -- one env step, the one path from state to next state: controller
 * or given torques -> actuation -> RKG substeps with projection -> fall test.
 * The batch (batch.c), the task kernel (task.c, through the batch) and the
 * rollout (rollout.c) all step an env here. */
#include "internal.h"

#include <math.h>

int uc_tilted(const double* x, double gamma_max, double beta_max)
{
  return fabs(x[UC_GAMMA]) > gamma_max || fabs(x[UC_BETA]) > beta_max;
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
  /* integration and projection; x is written only on success */
  ucStatus st = s->sparse ? uc_step_klu(m, s->sparse, w, x, Q, s->dt, s->substeps)
                          : uc_step(m, x, Q, s->dt, s->substeps);
  if (st != UC_OK) return st;
  /* a successful step leaves x finite, so the test sees numbers */
  return uc_tilted(x, s->gamma_max, s->beta_max) ? UC_ERR_FALL : UC_OK;
}
