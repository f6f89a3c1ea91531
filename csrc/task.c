/* task.c -- the RL tasks (Balance, Ride) next to the batch step: actions to
 * torques, observations, rewards and falls. The formulas are the ones
 * documented in docs/rl.md; tests/env_reference.py restates them in NumPy
 * and the tests hold the two together. */
#include "internal.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* NumPy's remainder (the sign of the divisor), so wrap matches np.remainder
 * bit for bit: angles to [-pi, pi) */
static double wrap(double a)
{
  double r = fmod(a + UC_PI, UC_TWO_PI);
  if (r < 0) r += UC_TWO_PI;
  return r - UC_PI;
}

/* clip that lets NaN through, as np.minimum(np.maximum(v, lo), hi) does */
static double clip(double v, double lo, double hi)
{
  return v < lo ? lo : (v > hi ? hi : v);
}

static int positive(double v)
{
  return v > 0 && isfinite(v);
}

ucStatus uc_task_check(const ucTask* t, int nu)
{
  if (!t || nu < 1 || nu > 6) return UC_ERR_ARGUMENT;
  if (!((t->kind == UC_TASK_BALANCE && t->nobs == UC_TASK_NOBS_BALANCE) ||
        (t->kind == UC_TASK_RIDE && t->nobs == UC_TASK_NOBS_RIDE)))
    return UC_ERR_ARGUMENT;
  for (int k = 0; k < nu; k++)
    if (!positive(t->limit[k])) return UC_ERR_ARGUMENT;
  for (int k = 0; k < t->nobs; k++)
    if (!(t->obs_high[k] > 0)) return UC_ERR_ARGUMENT;
  /* the coordinates are singular at pi/2 */
  if (!(t->fall_roll > 0 && t->fall_roll < UC_PI / 2) ||
      !(t->fall_pitch > 0 && t->fall_pitch < UC_PI / 2))
    return UC_ERR_ARGUMENT;
  if (!(t->effort_weight >= 0 && isfinite(t->effort_weight)) || !positive(t->speed_scale) ||
      !positive(t->heading_scale) || t->max_steps < 0)
    return UC_ERR_ARGUMENT;
  return UC_OK;
}

ucStatus uc_task_data_init(ucTaskData* d, size_t n, int nu)
{
  memset(d, 0, sizeof *d);
  if (n == 0 || nu < 1 || nu > 6) return UC_ERR_ARGUMENT;
  d->command = calloc(n, UC_TASK_NCMD * sizeof(double));
  d->steps = calloc(n, sizeof(int64_t));
  if (!d->command || !d->steps) {
    uc_task_data_free(d);
    return UC_ERR_MEMORY;
  }
  d->n = n;
  return UC_OK;
}

void uc_task_data_free(ucTaskData* d)
{
  free(d->command);
  free(d->steps);
  memset(d, 0, sizeof *d);
}

/* finite actions to torques: clipped to the limits (or fractions of them) */
static void clip_torques(const ucTask* t, int nu, const double* action, double* u)
{
  for (int k = 0; k < nu; k++)
    u[k] = t->normalized ? clip(action[k], -1.0, 1.0) * t->limit[k]
                         : clip(action[k], -t->limit[k], t->limit[k]);
}

ucStatus uc_task_torques(const ucTask* t, int nu, const double* action, double* u)
{
  for (int k = 0; k < nu; k++)
    if (!isfinite(action[k])) return UC_ERR_NONFINITE;
  clip_torques(t, nu, action, u);
  return UC_OK;
}

void uc_task_observe(const ucTask* t, const ucModel* m, const double* x, const double* command,
                     const double* noise, float* obs)
{
  const double* qd = x + UC_NQ;
  double o[UC_TASK_MAX_OBS] = {
    x[UC_GAMMA], x[UC_BETA], qd[UC_GAMMA], qd[UC_BETA], qd[UC_ALPHA], qd[UC_PSI],
    wrap(x[UC_ETA]), qd[UC_ETA], sin(x[UC_PSI]), cos(x[UC_PSI]),
  };
  if (t->kind == UC_TASK_RIDE) {
    o[10] = command[0];
    o[11] = command[0] - m->p.r_w * qd[UC_PSI];
    o[12] = wrap(command[1] - x[UC_ALPHA]);
  }
  for (int k = 0; k < t->nobs; k++) {
    double v = noise ? o[k] + noise[k] : o[k];
    obs[k] = (float)clip(v, -t->obs_high[k], t->obs_high[k]);
  }
}

/* 0 upright, 1 at the fall limits; the ratios first, so a tiny limit gives
 * inf, never 0 * inf */
static double tilt_cost(const ucTask* t, const double* x)
{
  double g = x[UC_GAMMA] / t->fall_roll, b = x[UC_BETA] / t->fall_pitch;
  return 0.5 * (g * g) + 0.5 * (b * b);
}

/* mean squared torque as a fraction of the limits, 0 .. 1 */
static double effort_cost(const ucTask* t, const double* u, int nu)
{
  double s = 0;
  for (int k = 0; k < nu; k++) {
    double f = u[k] / t->limit[k];
    s += f * f;
  }
  return s / nu;
}

/* a tracking penalty, linear up to its cap (NaN stays NaN) */
static double capped(double err, double scale)
{
  double f = fabs(err) / scale;
  return f > 1.0 ? 1.0 : f;
}

double uc_task_reward(const ucTask* t, const ucModel* m, const double* x, const double* u,
                      int nu, const double* command)
{
  if (t->kind == UC_TASK_BALANCE)
    return 1.0 - tilt_cost(t, x) - t->effort_weight * effort_cost(t, u, nu);
  double v_err = command[0] - m->p.r_w * x[UC_NQ + UC_PSI];
  double h_err = wrap(command[1] - x[UC_ALPHA]);
  return 1.0 - 0.5 * tilt_cost(t, x) - 0.25 * capped(v_err, t->speed_scale) -
         0.25 * capped(h_err, t->heading_scale) - t->effort_weight * effort_cost(t, u, nu);
}

int uc_task_fallen(const ucTask* t, const double* x, int32_t status)
{
  return status != UC_OK || uc_tilted(x, t->fall_roll, t->fall_pitch);
}

void uc_task_observe_all(const ucTask* t, const ucBatch* b, const ucTaskData* d,
                         const double* noise, float* obs)
{
  for (size_t i = 0; i < b->n; i++)
    uc_task_observe(t, uci_model_of(b, i), b->x + i * UC_NX, d->command + i * UC_TASK_NCMD,
                    noise ? noise + i * (size_t)t->nobs : NULL, obs + i * (size_t)t->nobs);
}

void uc_task_reward_all(const ucTask* t, const ucBatch* b, const ucTaskData* d, const double* u,
                        double* reward)
{
  for (size_t i = 0; i < b->n; i++)
    reward[i] = uc_task_reward(t, uci_model_of(b, i), b->x + i * UC_NX, u + i * (size_t)b->nu,
                               b->nu, d->command + i * UC_TASK_NCMD);
}

void uc_task_fallen_all(const ucTask* t, const ucBatch* b, uint8_t* fallen)
{
  for (size_t i = 0; i < b->n; i++)
    fallen[i] = (uint8_t)uc_task_fallen(t, b->x + i * UC_NX, b->status[i]);
}

ucStatus uc_task_load(const ucTask* t, ucBatch* b, const double* actions, size_t* bad)
{
  if (!t || !b || !b->x || !actions) return UC_ERR_ARGUMENT;
  const int nu = b->nu;
  const size_t len = b->n * (size_t)nu;
  /* every action is checked before any torque is written: a bad one changes nothing */
  for (size_t k = 0; k < len; k++)
    if (!isfinite(actions[k])) {
      if (bad) *bad = k;
      return UC_ERR_NONFINITE;
    }
  for (size_t i = 0; i < b->n; i++)
    clip_torques(t, nu, actions + i * (size_t)nu, b->u_last + i * (size_t)nu);
  return UC_OK;
}

ucStatus uc_task_step(const ucTask* t, ucBatch* b, ucTaskData* d, const double* actions,
                      const uint8_t* reset, const double* noise, float* obs, double* reward,
                      uint8_t* terminated, uint8_t* truncated)
{
  if (!t || !b || !b->x || !d || d->n != b->n || !obs || !reward || !terminated || !truncated)
    return UC_ERR_ARGUMENT;
  const int nu = b->nu;
  if (actions) {
    ucStatus st = uc_task_load(t, b, actions, NULL);
    if (st != UC_OK) return st;
  }
  /* the torques are stepped in place: u_last is the one copy */
  ucStatus st = uc_batch_step(b, b->u_last, reset);
  if (st != UC_OK) return st;
  uc_task_observe_all(t, b, d, noise, obs);
  for (size_t i = 0; i < b->n; i++) {
    const double* x = b->x + i * UC_NX;
    if (reset && reset[i]) {
      d->steps[i] = 0;
      reward[i] = 0;
      terminated[i] = truncated[i] = 0;
      continue;
    }
    d->steps[i]++;
    reward[i] = uc_task_reward(t, uci_model_of(b, i), x, b->u_last + i * (size_t)nu, nu,
                               d->command + i * UC_TASK_NCMD);
    terminated[i] = (uint8_t)uc_task_fallen(t, x, b->status[i]);
    truncated[i] = t->max_steps > 0 && d->steps[i] >= t->max_steps;
  }
  return UC_OK;
}
