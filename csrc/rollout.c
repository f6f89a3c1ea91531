/* rollout.c -- one env run for many steps with every state recorded: the
 * loop behind unicycle.simulate. Each step is uc_env_step (step.c). */
#include "internal.h"

#include <math.h>
#include <string.h>

/* row k of the record: time, state, constraint residuals, energy */
static void record_state(const ucModel* m, const double* x, double t, int64_t k, ucRecord* r)
{
  double c[UC_NLOOP], A[UC_NC * UC_NQ];
  r->t[k] = t;
  memcpy(r->x + k * UC_NX, x, sizeof(double) * UC_NX);
  uc_loop_residual(m, x, c);
  uc_constraint_jacobian(m, x, A);
  double cmax = 0, vmax = 0;
  for (int i = 0; i < UC_NLOOP; i++) cmax = fmax(cmax, fabs(c[i]));
  for (int i = 0; i < UC_NC; i++) {
    double s = 0;
    for (int j = 0; j < UC_NQ; j++) s += A[i * UC_NQ + j] * x[UC_NQ + j];
    vmax = fmax(vmax, fabs(s));
  }
  r->residual[2 * k] = cmax;
  r->residual[2 * k + 1] = vmax;
  r->energy[k] = uc_energy(m, x, x + UC_NQ);
}

ucStatus uc_rollout(const ucModel* m, const ucController* c, ucActuation act, const double* x0,
                    int64_t k0, double dt, int64_t steps, int substeps, double tilt, ucRecord* r,
                    int64_t* taken)
{
  *taken = 0;
  if (c) act = c->actuation;
  int nu = uc_actuation_size(act);
  if (nu == 0 || !(dt > 0) || !isfinite(dt) || substeps < 1 || steps < 0 || k0 < 0 ||
      !(tilt > 0))
    return UC_ERR_ARGUMENT;
  ucStepSpec s = {act, dt, substeps, tilt, tilt, NULL};
  double x[UC_NX];
  memcpy(x, x0, sizeof x);
  /* t = (k0 + k) dt exactly, so a run split in chunks equals one call */
  record_state(m, x, (double)k0 * dt, 0, r);
  ucStatus st = UC_OK;
  int64_t k = 0;
  for (; k < steps; k++) {
    st = uc_env_step(m, &s, c, 0, (double)(k0 + k) * dt, x, r->u + k * nu);
    if (st != UC_OK && st != UC_ERR_FALL) break;
    record_state(m, x, (double)(k0 + k + 1) * dt, k + 1, r);
    if (st == UC_ERR_FALL) {
      k++;
      break;
    }
  }
  *taken = k;
  return st;
}
