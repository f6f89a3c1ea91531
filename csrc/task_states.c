/* task_states.c -- the RL task of n envs given as differentiable states s = (x0, y0, z)
 * (UC_NS) and their parameters, without a batch: what the functional faces (unicycle.jax's
 * env, through csrc/python/jax_ffi.c) compute, each env by the one-env entries of task.c
 * and task_grad.c, so their values and gradients are the batch's. */
#include "internal.h"

#include <math.h>
#include <string.h>

ucStatus uc_task_from_vector(ucTask* t, const double* v, int nu)
{
  if (!(v[0] == 0 || v[0] == 1 || v[0] == 2 || v[0] == 3)) return UC_ERR_ARGUMENT;
  /* RideCommands' schedule options and Path's path options: valid, and unread until
   * uc_task_path_options sets Path's (the schedule's are uc_task_schedules_of's input) */
  *t = uc_task_default((ucTaskKind)v[0]);
  t->normalized = v[1] != 0;
  memcpy(t->limit, v + 2, sizeof t->limit);
  memcpy(t->obs_high, v + 8, sizeof t->obs_high);
  t->fall_roll = v[21], t->fall_pitch = v[22], t->effort_weight = v[23];
  t->speed_scale = v[24], t->heading_scale = v[25];
  if (t->kind == UC_TASK_PATH) uci_task_path_defaults(t);
  return uc_task_check(t, nu);
}

/* the 22-state the task reads of a 12-state: the coordinates and rates it observes (the
 * legs' angles, which it does not read, zero) */
static void state_of(const double* s, double* x)
{
  memset(x, 0, sizeof(double) * UC_NX);
  double* qd = x + UC_NQ;
  for (int k = 0; k < 6; k++) x[k] = s[k]; /* x0, y0, psi, alpha, gamma, beta */
  x[UC_ETA] = s[6];
  qd[UC_PSI] = s[7], qd[UC_ALPHA] = s[8], qd[UC_GAMMA] = s[9], qd[UC_BETA] = s[10];
  qd[UC_ETA] = s[11];
}

/* state_of's transpose: the 12-state's cotangent of a 22-state's */
static void state_vjp(const double* gx, double* gs)
{
  const double* gqd = gx + UC_NQ;
  for (int k = 0; k < 6; k++) gs[k] = gx[k];
  gs[6] = gx[UC_ETA];
  gs[7] = gqd[UC_PSI], gs[8] = gqd[UC_ALPHA], gs[9] = gqd[UC_GAMMA], gs[10] = gqd[UC_BETA];
  gs[11] = gqd[UC_ETA];
}

void uc_task_states(const ucTask* t, size_t n, const double* s, const double* u, int nu,
                    const double* command, const double* params, const int32_t* status,
                    float* obs, double* reward, int32_t* fallen)
{
  ucModel m;
  memset(&m, 0, sizeof m);
  for (size_t i = 0; i < n; i++) {
    double x[UC_NX];
    uci_task_env_of(s, params, i, &m, x);
    const double* ci = command + i * UC_TASK_NCMD;
    uc_task_observe(t, &m, x, ci, NULL, obs + i * (size_t)t->nobs);
    reward[i] = uc_task_reward(t, &m, x, u + i * (size_t)nu, nu, ci);
    fallen[i] = uc_task_fallen(t, x, status[i]);
  }
}

void uc_task_states_vjp(const ucTask* t, size_t n, const double* s, const double* u, int nu,
                        const double* command, const double* params, const float* g_obs,
                        const double* g_reward, double* gs, double* gu)
{
  ucModel m;
  memset(&m, 0, sizeof m);
  for (size_t i = 0; i < n; i++) {
    double x[UC_NX], gx[UC_NX], go[UC_TASK_MAX_OBS];
    uci_task_vjp_inputs(t, s, params, g_obs, i, &m, x, go);
    uc_task_vjp(t, &m, x, u + i * (size_t)nu, nu, command + i * UC_TASK_NCMD, go, g_reward[i],
                gx, gu + i * (size_t)nu);
    uci_task_state_vjp(gx, gs + i * UC_NS);
  }
}

void uc_task_torques_n(const ucTask* t, size_t n, int nu, const double* action, double* u)
{
  for (size_t i = 0; i < n; i++) {
    double* ui = u + i * (size_t)nu;
    if (uc_task_torques(t, nu, action + i * (size_t)nu, ui) != UC_OK)
      for (int k = 0; k < nu; k++) ui[k] = NAN; /* its step then fails alone: "nonfinite" */
  }
}

void uc_task_torques_vjp_n(const ucTask* t, size_t n, int nu, const double* action,
                           const double* gu, double* ga)
{
  for (size_t i = 0; i < n; i++)
    uc_task_torques_vjp(t, nu, action + i * (size_t)nu, gu + i * (size_t)nu, ga + i * (size_t)nu);
}

/* the path task's states (task_path_states.c) are these states too */
void uci_task_env_of(const double* s, const double* params, size_t i, ucModel* m, double* x)
{
  state_of(s + i * UC_NS, x);
  memcpy(&m->p, params + i * UC_NPARAM, sizeof m->p); /* all the task reads of a model */
}

void uci_task_vjp_inputs(const ucTask* t, const double* s, const double* params,
                         const float* g_obs, size_t i, ucModel* m, double* x, double* go)
{
  uci_task_env_of(s, params, i, m, x);
  for (int k = 0; k < t->nobs; k++) go[k] = g_obs[i * (size_t)t->nobs + (size_t)k];
}

void uci_task_state_vjp(const double* gx, double* gs)
{
  state_vjp(gx, gs);
}
