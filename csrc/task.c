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
  double r = a + UC_PI;
  /* fmod is exact and returns r itself when |r| < 2 pi: only call it beyond */
  if (!(fabs(r) < UC_TWO_PI)) r = fmod(r, UC_TWO_PI);
  if (r < 0) r += UC_TWO_PI;
  return r - UC_PI;
}

/* clip that lets NaN through, as np.minimum(np.maximum(v, lo), hi) does (lo <
 * hi; in this order the two selects are maxsd and minsd) */
static double clip(double v, double lo, double hi)
{
  v = v < lo ? lo : v;
  return v > hi ? hi : v;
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
      !positive(t->heading_scale) || t->max_steps < 0 || !isfinite(t->init_noise) ||
      !isfinite(t->init_rate_noise))
    return UC_ERR_ARGUMENT;
  for (int k = 0; k < 4; k++)
    if (!isfinite(t->command_range[k])) return UC_ERR_ARGUMENT;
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
  if (t->normalized) {
    for (int k = 0; k < nu; k++) u[k] = clip(action[k], -1.0, 1.0) * t->limit[k];
  } else {
    for (int k = 0; k < nu; k++) u[k] = clip(action[k], -t->limit[k], t->limit[k]);
  }
}

/* clip_torques of n envs as one vectorizable loop: clip(a, -hi, hi) * s, s = 1
 * (exact) unless normalized; restrict: the actions, torques and limits apart */
static inline void clip_all(const ucTask* t, size_t n, int nu, const double* restrict actions,
                            double* restrict u)
{
  double hi[6], s[6];
  for (int k = 0; k < nu; k++) {
    hi[k] = t->normalized ? 1.0 : t->limit[k];
    s[k] = t->normalized ? t->limit[k] : 1.0;
  }
  for (size_t i = 0; i < n; i++)
    for (int k = 0; k < nu; k++) u[i * nu + k] = clip(actions[i * nu + k], -hi[k], hi[k]) * s[k];
}

ucStatus uc_task_torques(const ucTask* t, int nu, const double* action, double* u)
{
  for (int k = 0; k < nu; k++)
    if (!isfinite(action[k])) return UC_ERR_NONFINITE;
  clip_torques(t, nu, action, u);
  return UC_OK;
}

static inline void clip_obs(int nobs, const double* o, const double* high, float* obs)
{
  for (int k = 0; k < nobs; k++) obs[k] = (float)clip(o[k], -high[k], high[k]);
}

void uc_task_observe(const ucTask* t, const ucModel* m, const double* x, const double* command,
                     const double* noise, float* obs)
{
  const double* qd = x + UC_NQ;
  double o[UC_TASK_MAX_OBS] = {
    x[UC_GAMMA], x[UC_BETA], qd[UC_GAMMA], qd[UC_BETA], qd[UC_ALPHA], qd[UC_PSI],
    wrap(x[UC_ETA]), qd[UC_ETA],
  };
  /* the step's own sine and cosine (lane.h: within an ulp or two of libm's,
   * far below float32's resolution, and twice as fast) */
  ucu_sincos(x[UC_PSI], &o[8], &o[9]);
  if (t->kind == UC_TASK_RIDE) {
    o[10] = command[0];
    o[11] = command[0] - m->p.r_w * qd[UC_PSI];
    o[12] = wrap(command[1] - x[UC_ALPHA]);
  }
  if (noise)
    for (int k = 0; k < t->nobs; k++) o[k] += noise[k];
  /* the count known to the compiler: the clip loop unrolls */
  if (t->nobs == UC_TASK_NOBS_BALANCE)
    clip_obs(UC_TASK_NOBS_BALANCE, o, t->obs_high, obs);
  else
    clip_obs(UC_TASK_NOBS_RIDE, o, t->obs_high, obs);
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
  /* every action is checked before any torque is written: a bad one changes
   * nothing. v * 0 is 0 for finite v and NaN for NaN or inf: blocks of 64
   * summed in 8 independent lanes (so it vectorizes), the culprit found after */
  for (size_t k0 = 0; k0 < len; k0 += 64) {
    size_t k1 = len - k0 < 64 ? len : k0 + 64, k = k0;
    double z[8] = {0};
    for (; k + 8 <= k1; k += 8)
      for (int l = 0; l < 8; l++) z[l] += actions[k + l] * 0.0;
    for (; k < k1; k++) z[0] += actions[k] * 0.0;
    if (z[0] + z[1] + z[2] + z[3] + z[4] + z[5] + z[6] + z[7] == 0) continue;
    for (k = k0; k < k1; k++)
      if (!isfinite(actions[k])) {
        if (bad) *bad = k;
        return UC_ERR_NONFINITE;
      }
  }
  /* the actuator count known to the compiler: the clip loops unroll */
  switch (nu) {
  case 3: clip_all(t, b->n, 3, actions, b->u_last); break;
  case 4: clip_all(t, b->n, 4, actions, b->u_last); break;
  case 6: clip_all(t, b->n, 6, actions, b->u_last); break;
  default: clip_all(t, b->n, nu, actions, b->u_last);
  }
  return UC_OK;
}

/* what the fused step writes per env (uci_batch_step_then's `after`) */
typedef struct {
  const ucTask* t;
  const ucBatch* b;
  ucTaskData* d;
  const uint8_t* reset;
  const double* noise;
  float* obs;
  double* reward;
  uint8_t *terminated, *truncated;
} step_out;

/* envs [lo, hi) just stepped: observation, reward, fall, time-out */
static void finish(void* arg, size_t lo, size_t hi)
{
  const step_out* o = arg;
  const ucTask* t = o->t;
  const ucBatch* b = o->b;
  const int nu = b->nu;
  for (size_t i = lo; i < hi; i++) {
    const double* x = b->x + i * UC_NX;
    const ucModel* m = uci_model_of(b, i);
    const double* command = o->d->command + i * UC_TASK_NCMD;
    uc_task_observe(t, m, x, command, o->noise ? o->noise + i * (size_t)t->nobs : NULL,
                    o->obs + i * (size_t)t->nobs);
    if (o->reset && o->reset[i]) {
      o->d->steps[i] = 0;
      o->reward[i] = 0;
      o->terminated[i] = o->truncated[i] = 0;
      continue;
    }
    o->d->steps[i]++;
    o->reward[i] = uc_task_reward(t, m, x, b->u_last + i * (size_t)nu, nu, command);
    o->terminated[i] = (uint8_t)uc_task_fallen(t, x, b->status[i]);
    o->truncated[i] = t->max_steps > 0 && o->d->steps[i] >= t->max_steps;
  }
}

ucStatus uc_task_step(const ucTask* t, ucBatch* b, ucTaskData* d, const double* actions,
                      const uint8_t* reset, const double* noise, float* obs, double* reward,
                      uint8_t* terminated, uint8_t* truncated)
{
  if (!t || !b || !b->x || !d || d->n != b->n || !obs || !reward || !terminated || !truncated)
    return UC_ERR_ARGUMENT;
  if (actions) {
    ucStatus st = uc_task_load(t, b, actions, NULL);
    if (st != UC_OK) return st;
  }
  /* the torques are stepped in place (u_last is the one copy); each worker
   * finishes its own envs right after stepping them */
  step_out o = {t, b, d, reset, noise, obs, reward, terminated, truncated};
  return uci_batch_step_then(b, b->u_last, reset, finish, &o);
}

/* -1 + 2 u: a uniform draw in [-1, 1), as NumPy computes -1.0 + 2.0 * u */
static double symmetric(ucUniform g)
{
  return -1.0 + 2.0 * g.next(g.state);
}

ucStatus uc_task_reset(const ucTask* t, ucBatch* b, ucTaskData* d, size_t i, ucUniform g,
                       int next_step)
{
  if (!t || !b || !b->x || !d || d->n != b->n || i >= b->n || !g.next) return UC_ERR_ARGUMENT;
  /* the draws in their order: beta, gamma, alpha; the five free rates; psi;
   * the command (each product as NumPy's, so the same bits) */
  double beta = t->init_noise * symmetric(g), gamma = t->init_noise * symmetric(g);
  double alpha = t->init_noise * symmetric(g), rate[UC_NFREE];
  for (int r = 0; r < UC_NFREE; r++) rate[r] = t->init_rate_noise * symmetric(g);
  double psi = t->random_crank ? UC_TWO_PI * g.next(g.state) : 0.0;
  double* command = d->command + i * UC_TASK_NCMD;
  if (t->kind == UC_TASK_RIDE) {
    const double* c = t->command_range;
    double v = g.next(g.state), h = g.next(g.state);
    command[0] = c[0] + (c[1] - c[0]) * v;
    command[1] = c[2] + (c[3] - c[2]) * h;
  }
  /* the loops closed at the drawn coordinates, the dependent rates completed */
  const ucModel* m = uci_model_of(b, i);
  double x[UC_NX] = {0};
  ucStatus st = uc_assemble(m, psi, beta, alpha, gamma, 0.0, 0, 0, x);
  if (st != UC_OK) return st;
  static const int free_idx[UC_NFREE] = {UC_PSI, UC_ALPHA, UC_GAMMA, UC_BETA, UC_ETA};
  for (int r = 0; r < UC_NFREE; r++) x[UC_NQ + free_idx[r]] = rate[r];
  if ((st = uc_complete_velocity(m, x, x + UC_NQ)) != UC_OK) return st;
  if (next_step) {
    memcpy(b->x_reset + i * UC_NX, x, sizeof x);
    return UC_OK;
  }
  memcpy(b->x + i * UC_NX, x, sizeof x);
  b->t[i] = 0;
  b->status[i] = ucu_all_finite(x, UC_NX) ? UC_OK : UC_ERR_NONFINITE;
  d->steps[i] = 0;
  return UC_OK;
}
