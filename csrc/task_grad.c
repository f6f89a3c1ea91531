/* task_grad.c -- the reverse mode of the RL task's formulas (lanes/task.inl,
 * docs/rl.md): the cotangents of the state, torques and actions given those
 * of the observation and the reward, derived here from the one statement of
 * the formulas, next to which they live, so that the differentiable faces
 * (unicycle.jax's env) take their gradients from C as they take the values.
 * Where a formula is not differentiable (a clip or a cap at its bound, |err|
 * at 0, the wrap at +-pi) the derivative is the one of the branch the forward
 * takes there. tests/test_jax_env.py holds them to central differences. */
#include "internal.h"

#include <math.h>

/* the clip's derivative: 1 on the branch that passes v through, else 0 */
static double passes(double v, double hi)
{
  return v < -hi || v > hi ? 0.0 : 1.0;
}

void uc_task_torques_vjp(const ucTask* t, int nu, const double* action, const double* gu,
                         double* ga)
{
  for (int k = 0; k < nu; k++) {
    double hi = t->normalized ? 1.0 : t->limit[k], sc = t->normalized ? t->limit[k] : 1.0;
    ga[k] = isfinite(action[k]) ? gu[k] * sc * passes(action[k], hi) : 0.0;
  }
}

/* wrap(a) = a + 2 pi k: its derivative is 1 */
static double wrap(double a)
{
  double r = fmod(a + UC_PI, UC_TWO_PI);
  return (r < 0 ? r + UC_TWO_PI : r) - UC_PI;
}

/* d min(1, |err| / scale) / d err, the cap's branch (f > 1) flat */
static double capped_slope(double err, double scale)
{
  double sign = (err > 0) - (err < 0);
  return fabs(err) / scale > 1.0 ? 0.0 : sign / scale;
}

void uc_task_vjp(const ucTask* t, const ucModel* m, const double* x, const double* u, int nu,
                 const double* command, const double* g_obs, double g_reward, double* gx,
                 double* gu)
{
  const double* qd = x + UC_NQ;
  double* gqd = gx + UC_NQ;
  for (int k = 0; k < UC_NX; k++) gx[k] = 0.0;
  /* the observation: o_k of its state coordinate, each through its clip */
  double v_err = 0, h_err = 0;
  const int ride = t->kind != UC_TASK_BALANCE;
  if (ride) {
    v_err = command[0] - m->p.r_w * qd[UC_PSI];
    h_err = wrap(command[1] - x[UC_ALPHA]);
  }
  if (g_obs) {
    double o[UC_TASK_MAX_OBS] = {x[UC_GAMMA], x[UC_BETA], qd[UC_GAMMA], qd[UC_BETA],
                                 qd[UC_ALPHA], qd[UC_PSI], wrap(x[UC_ETA]), qd[UC_ETA],
                                 sin(x[UC_PSI]), cos(x[UC_PSI]), command[0], v_err, h_err};
    double g[UC_TASK_MAX_OBS];
    for (int k = 0; k < t->nobs; k++) g[k] = g_obs[k] * passes(o[k], t->obs_high[k]);
    gx[UC_GAMMA] += g[0], gx[UC_BETA] += g[1], gqd[UC_GAMMA] += g[2], gqd[UC_BETA] += g[3];
    gqd[UC_ALPHA] += g[4], gqd[UC_PSI] += g[5], gx[UC_ETA] += g[6], gqd[UC_ETA] += g[7];
    gx[UC_PSI] += g[8] * cos(x[UC_PSI]) - g[9] * sin(x[UC_PSI]);
    if (ride) { /* o_10 is the command, a constant of the episode */
      gqd[UC_PSI] -= g[11] * m->p.r_w;
      gx[UC_ALPHA] -= g[12];
    }
  }
  /* the reward: tilt, the tracking penalties (Ride), effort */
  double wt = ride ? 0.5 : 1.0;
  gx[UC_GAMMA] -= g_reward * wt * x[UC_GAMMA] / (t->fall_roll * t->fall_roll);
  gx[UC_BETA] -= g_reward * wt * x[UC_BETA] / (t->fall_pitch * t->fall_pitch);
  if (ride) {
    gqd[UC_PSI] += g_reward * 0.25 * capped_slope(v_err, t->speed_scale) * m->p.r_w;
    gx[UC_ALPHA] += g_reward * 0.25 * capped_slope(h_err, t->heading_scale);
  }
  for (int k = 0; k < nu; k++)
    gu[k] = -g_reward * t->effort_weight * 2.0 * u[k] / (t->limit[k] * t->limit[k] * nu);
}

void uci_task_vjp_command(const ucTask* t, const ucModel* m, const double* x,
                          const double* command, const double* g_obs, double g_reward,
                          double* gc)
{
  gc[0] = gc[1] = 0.0;
  if (t->kind == UC_TASK_BALANCE) return;
  /* o_10 = v_cmd, o_11 = v_err, o_12 = h_err and the tracking penalties: v_err and h_err
   * rise with the command as they fall with r_w psi' and alpha */
  const double v_err = command[0] - m->p.r_w * x[UC_NQ + UC_PSI];
  const double h_err = wrap(command[1] - x[UC_ALPHA]);
  if (g_obs) {
    gc[0] += g_obs[10] * passes(command[0], t->obs_high[10]) +
             g_obs[11] * passes(v_err, t->obs_high[11]);
    gc[1] += g_obs[12] * passes(h_err, t->obs_high[12]);
  }
  gc[0] -= g_reward * 0.25 * capped_slope(v_err, t->speed_scale);
  gc[1] -= g_reward * 0.25 * capped_slope(h_err, t->heading_scale);
}
