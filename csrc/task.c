/* task.c -- the RL tasks (Balance, Ride, RideCommands) next to the batch step: actions to
 * torques, observations, rewards and falls. The formulas are the ones
 * documented in docs/rl.md, written once on the lanes' types in
 * lanes/task.inl (W envs at a time in the batch, one lane for one env);
 * tests/env_reference.py restates them in NumPy and the tests hold the two
 * together. RideCommands' schedule is task_schedule.c's. */
#include "internal.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

static int positive(double v)
{
  return v > 0 && isfinite(v);
}

ucStatus uc_task_check(const ucTask* t, int nu)
{
  if (!t || nu < 1 || nu > 6) return UC_ERR_ARGUMENT;
  if (!((t->kind == UC_TASK_BALANCE && t->nobs == UC_TASK_NOBS_BALANCE) ||
        (t->kind == UC_TASK_RIDE && t->nobs == UC_TASK_NOBS_RIDE) ||
        (t->kind == UC_TASK_RIDE_COMMANDS && t->nobs == UC_TASK_NOBS_RIDE) ||
        (t->kind == UC_TASK_PATH && t->nobs == UC_TASK_NOBS_PATH)))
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
  if (t->kind == UC_TASK_RIDE_COMMANDS && !uci_task_schedule_ok(t)) return UC_ERR_ARGUMENT;
  if (t->kind == UC_TASK_PATH && !uci_task_path_ok(t)) return UC_ERR_ARGUMENT;
  return UC_OK;
}

ucTask uc_task_default(ucTaskKind kind)
{
  ucTask t = {.kind = kind, .effort_weight = 0.05, .speed_scale = 2.0, .heading_scale = 1.0,
              .segment = {2.0, 4.0}, .ramp = {1.0, 3.0}, .ramp_probability = 0.5,
              .radius_range = {1.5, 3.0}, .lane_shift = {0.5, 1.0}, .off_path = 1.0,
              .cross_track_weight = 0.25, .preview = {0.5, 1.0}};
  t.nobs = uc_task_nobs(kind);
  return t;
}

int uc_task_nobs(ucTaskKind kind)
{
  return kind == UC_TASK_BALANCE ? UC_TASK_NOBS_BALANCE
         : kind == UC_TASK_RIDE || kind == UC_TASK_RIDE_COMMANDS ? UC_TASK_NOBS_RIDE
         : kind == UC_TASK_PATH ? UC_TASK_NOBS_PATH : 0;
}

int uc_task_noise_size(const ucTask* t)
{
  return t->kind == UC_TASK_PATH ? UC_TASK_NOBS_RIDE : t->nobs;
}

ucStatus uc_task_data_init(ucTaskData* d, const ucTask* t, size_t n, int nu)
{
  memset(d, 0, sizeof *d);
  if (!t || n == 0 || nu < 1 || nu > 6) return UC_ERR_ARGUMENT;
  const int scheduled = t->kind == UC_TASK_RIDE_COMMANDS;
  d->command = calloc(n, UC_TASK_NCMD * sizeof(double));
  d->steps = calloc(n, sizeof(int64_t));
  if (scheduled) d->schedule = calloc(n, UC_TASK_SCHEDULE * sizeof(double));
  if (!d->command || !d->steps || (scheduled && !d->schedule)) {
    uc_task_data_free(d);
    return UC_ERR_MEMORY;
  }
  d->n = n;
  if (t->kind == UC_TASK_PATH) {
    /* one block for the per-env numbers: path_params, then arc, lateral and kmax */
    d->paths = calloc(n, sizeof *d->paths);
    d->path_params = calloc(n, (UC_TASK_PATH_PARAMS + 3) * sizeof(double));
    if (!d->paths || !d->path_params) {
      uc_task_data_free(d);
      return UC_ERR_MEMORY;
    }
    d->arc = d->path_params + n * UC_TASK_PATH_PARAMS;
    d->lateral = d->arc + n;
    d->kmax = d->lateral + n;
    /* until its first reset, an env follows the line along +x (it owns nothing) */
    const double line[UC_TASK_PATH_PARAMS] = {-1.0, 0.0, 0.0, 0.0, 0.0};
    for (size_t i = 0; i < n; i++) uc_task_set_path(t, d, i, line);
  }
  return UC_OK;
}

void uc_task_data_free(ucTaskData* d)
{
  free(d->command);
  free(d->steps);
  free(d->schedule);
  if (d->paths)
    for (size_t i = 0; i < d->n; i++) uc_path_free(d->paths + i);
  free(d->paths);
  free(d->path_params); /* and arc, lateral, kmax: one block */
  memset(d, 0, sizeof *d);
}

/* finite actions to torques: clipped to the limits (or fractions of them) */
static void clip_torques(const ucTask* t, int nu, const double* action, double* u)
{
  for (int k = 0; k < nu; k++)
    u[k] = t->normalized ? uci_torque(action[k], 1.0, t->limit[k])
                         : uci_torque(action[k], t->limit[k], 1.0);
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
  uci_task_env(t, m, x, command, noise, obs, NULL, 0, NULL);
}

double uc_task_reward(const ucTask* t, const ucModel* m, const double* x, const double* u,
                      int nu, const double* command)
{
  double r;
  uci_task_env(t, m, x, command, NULL, NULL, u, nu, &r);
  return r;
}

int uc_task_fallen(const ucTask* t, const double* x, int32_t status)
{
  return status != UC_OK || uc_tilted(x, t->fall_roll, t->fall_pitch);
}

void uc_task_observe_all(const ucTask* t, const ucBatch* b, const ucTaskData* d,
                         const double* noise, float* obs)
{
  const int path = t->kind == UC_TASK_PATH && d->paths;
  const size_t nz = (size_t)uc_task_noise_size(t);
  for (size_t i = 0; i < b->n; i++) {
    float* o = obs + i * (size_t)t->nobs;
    uc_task_observe(t, uci_model_of(b, i), b->x + i * UC_NX, d->command + i * UC_TASK_NCMD,
                    noise ? noise + i * nz : NULL, o);
    if (path) uci_task_path_obs(t, d, i, o + UC_TASK_NOBS_RIDE);
  }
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
  /* the path's vector width: one pass to check, one to clip (lanes/task.inl) */
  return uci_lanes()->load(t, b, actions, 0, bad);
}

ucStatus uc_task_load_f32(const ucTask* t, ucBatch* b, const float* actions, size_t* bad)
{
  if (!t || !b || !b->x || !actions) return UC_ERR_ARGUMENT;
  return uci_lanes()->load(t, b, actions, 1, bad);
}

/* envs [lo, hi) just stepped: observation, reward, fall, time-out, whole
 * groups of the batch's lanes at a time, the rest on the narrowest path that
 * holds it (lanes/task.inl: the same bits on every path) */
static void finish(void* arg, size_t lo, size_t hi)
{
  const uciLanes* lanes = uci_lanes();
  size_t w = (size_t)lanes->width, full = lo + (hi - lo) / w * w;
  if (full > lo) lanes->task(arg, lo, full);
  if (full < hi) uci_lanes_for(lanes, (int)(hi - full))->task(arg, full, hi);
  const uciTaskOut* o = arg;
  if (o->t->kind == UC_TASK_PATH) uci_task_path_finish(o, lo, hi);
}

ucStatus uc_task_step(const ucTask* t, ucBatch* b, ucTaskData* d, const double* actions,
                      const uint8_t* reset, const double* noise, float* obs, double* reward,
                      uint8_t* terminated, uint8_t* truncated)
{
  const int scheduled = t && t->kind == UC_TASK_RIDE_COMMANDS;
  if (!t || !b || !b->x || !d || d->n != b->n || !obs || !reward || !terminated || !truncated ||
      (scheduled && !d->schedule) || (t->kind == UC_TASK_PATH && !d->paths))
    return UC_ERR_ARGUMENT;
  if (actions) {
    ucStatus st = uc_task_load(t, b, actions, NULL);
    if (st != UC_OK) return st;
  }
  if (scheduled) uci_task_follow_schedules(b, d, reset);
  /* the one fall test is the step's (step.c): with the task's limits */
  b->spec.gamma_max = t->fall_roll;
  b->spec.beta_max = t->fall_pitch;
  /* the torques are stepped in place (u_last is the one copy); each worker
   * finishes its own envs right after stepping them */
  uciTaskOut o = {t, b, d, reset, noise, obs, reward, terminated, truncated};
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
  const int scheduled = t && t->kind == UC_TASK_RIDE_COMMANDS;
  if (!t || !b || !b->x || !d || d->n != b->n || i >= b->n || !g.next ||
      (scheduled && !d->schedule) || (t->kind == UC_TASK_PATH && (!d->paths || !g.next32)))
    return UC_ERR_ARGUMENT;
  /* the draws in their order: beta, gamma, alpha; the five free rates; psi;
   * the command (each product as NumPy's, so the same bits) */
  double z[UC_NZ] = {0}; /* psi, alpha, gamma, beta, eta = 0, their rates */
  z[3] = t->init_noise * symmetric(g);
  z[2] = t->init_noise * symmetric(g);
  z[1] = t->init_noise * symmetric(g);
  for (int r = 0; r < UC_NFREE; r++) z[5 + r] = t->init_rate_noise * symmetric(g);
  z[0] = t->random_crank ? UC_TWO_PI * g.next(g.state) : 0.0;
  double* command = d->command + i * UC_TASK_NCMD;
  if (t->kind != UC_TASK_BALANCE) {
    const double* c = t->command_range;
    double v = g.next(g.state), h = g.next(g.state);
    command[0] = c[0] + (c[1] - c[0]) * v;
    command[1] = c[2] + (c[3] - c[2]) * h;
  }
  if (scheduled) uci_task_draw_schedule(t, command, g, d->schedule + i * UC_TASK_SCHEDULE);
  if (t->kind == UC_TASK_PATH) { /* after Ride's command, which it replaces */
    ucStatus st = uci_task_draw_path(t, d, i, g);
    if (st != UC_OK) return st;
  }
  /* the loops closed at the drawn coordinates, the dependent rates completed */
  const ucModel* m = uci_model_of(b, i);
  double x[UC_NX];
  ucStatus st = uc_full_state(m, z, x);
  if (st != UC_OK) return st;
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
