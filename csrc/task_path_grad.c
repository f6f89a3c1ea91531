/* task_path_grad.c -- the reverse mode of the path task's outputs after a step (task_path.c's
 * uci_task_path_follow and cross-track penalty, uc_task_path_states), one env: Ride's part
 * through uc_task_vjp (the reward under the command stepped with, the observation under the
 * new one) and the path's through the closest point. At the closest point s of xy,
 * (xy - P(s)) . t(s) = 0 with t the unit tangent, so the lateral error e = n . (xy - P(s))
 * moves as d e = n . d xy, and s as d s = t . d xy / (|P'(s)| (1 - kappa e)), P(s) the point
 * the path evaluates at arc s (|P'| is 1 but for a spline's arc-length table's error); the
 * heading h(s) with it (d h / d s = kappa |P'|), the curvatures observed at s and ahead
 * (their slopes d kappa / d s). Where a formula is not differentiable (a clip at its bound,
 * |e| at 0 or off_path, the figure-eight's change of lobe) the slope is that of the branch
 * the forward takes, as task_grad.c's. tests/test_jax_env.py holds it to central
 * differences. */
#include "internal.h"

#include <math.h>

/* the clip's derivative: 1 on the branch that passes v through, else 0 */
static double passes(double v, double hi)
{
  return v < -hi || v > hi ? 0.0 : 1.0;
}

/* d min(1, |e| / scale) / d e, the cap's branch flat */
static double capped_slope(double e, double scale)
{
  double sign = (e > 0) - (e < 0);
  return fabs(e) / scale > 1.0 ? 0.0 : sign / scale;
}

void uci_task_path_vjp(const ucTask* t, const ucPath* p, double kmax, const ucModel* m,
                       const double* x, const double* u, int nu, const double* command,
                       const double* path, const double* g_obs, double g_reward,
                       const double* g_command, double g_arc, double* gx, double* gu,
                       double* gc)
{
  /* the forward's closest point again */
  double c[UC_TASK_NCMD] = {command[0], command[1]}, arc = path[UC_TASK_PATH_PARAMS], lateral;
  float obs[UC_TASK_MAX_OBS];
  uci_task_path_follow(t, p, kmax, m, x, arc, NULL, c, &arc, &lateral, obs);
  /* Ride's: the reward under the command stepped with, the observation under c */
  double gx_obs[UC_NX], gu_obs[6], gc_reward[UC_TASK_NCMD], gc_obs[UC_TASK_NCMD];
  uc_task_vjp(t, m, x, u, nu, command, NULL, g_reward, gx, gu);
  uc_task_vjp(t, m, x, u, nu, c, g_obs, 0.0, gx_obs, gu_obs);
  for (int k = 0; k < UC_NX; k++) gx[k] += gx_obs[k];
  uci_task_vjp_command(t, m, x, command, NULL, g_reward, gc_reward);
  uci_task_vjp_command(t, m, x, c, g_obs, 0.0, gc_obs);
  /* c's speed is the command's, passed on; its heading is the path's at the closest point */
  const double g_heading = g_command[1] + gc_obs[1];
  gc[0] = gc_reward[0] + g_command[0] + gc_obs[0];
  gc[1] = gc_reward[1];
  if (!isfinite(lateral)) return;
  /* the path's: the lateral error's cotangent, then the closest arc's */
  const double* hi = t->obs_high + UC_TASK_NOBS_RIDE;
  const double g_lateral = g_obs[UC_TASK_NOBS_RIDE] * passes(lateral, hi[0]) -
                           g_reward * t->cross_track_weight * capped_slope(lateral, t->off_path);
  const double ahead[3] = {0.0, t->preview[0], t->preview[1]};
  double g_s = g_arc, speed, dkappa, kappa, h;
  for (int j = 0; j < 3; j++) {
    uc_path_eval(p, arc + ahead[j], NULL, NULL, &kappa);
    uci_path_slopes(p, arc + ahead[j], &speed, &dkappa);
    g_s += g_obs[UC_TASK_NOBS_RIDE + 1 + j] * passes(kappa, hi[1 + j]) * dkappa;
  }
  uc_path_eval(p, arc, NULL, &h, &kappa);
  uci_path_slopes(p, arc, &speed, &dkappa);
  /* along the tangent: the heading's share (kappa |P'| d s) and the arc's */
  const double g_t = (g_heading * kappa * speed + g_s) / (speed * (1.0 - kappa * lateral));
  const double ch = cos(h), sh = sin(h);
  gx[0] += -g_lateral * sh + g_t * ch;
  gx[1] += g_lateral * ch + g_t * sh;
}
