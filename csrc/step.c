/* step.c -- the env step: torques (a controller's, held over the step, or
 * given) -> uc_actuate -> lanes/step.inl's advance (substeps of RKG, each
 * settled by the projection) -> the fall test. The batch's dense envs (and
 * the task kernel's through them) run it a group of envs at a time in a SIMD
 * path's lanes (batch.c's step_pack and step_run, through groups.h);
 * uc_env_step's dense env (the rollout's) runs the same group step at one
 * lane through uc_step. The KLU branch of uc_env_step has the same stages with
 * its own solve (integrate.c's uci_step); the differentiable forward
 * (diffstep.c) fuses the assembly into the lanes and ends with the same
 * fall test (uci_fall_status). */
#include "internal.h"

int uc_tilted(const double* x, double gamma_max, double beta_max)
{
  return uci_tilted(x, gamma_max, beta_max);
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
  /* the dense step is uc_step, the group step at one lane (called directly: the
   * group driver's packing costs 100 instructions a step at one env); x is
   * written only on success */
  ucStatus st = s->sparse ? uc_step_klu(m, s->sparse, w, x, Q, s->dt, s->substeps)
                          : uc_step(m, x, Q, s->dt, s->substeps);
  return (ucStatus)uci_fall_status(s, x, st);
}
