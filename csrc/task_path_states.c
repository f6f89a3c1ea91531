/* task_path_states.c -- the path task of n differentiable states (unicycle.jax's Path env,
 * through csrc/python/jax_ffi.c): each env's path state is the caller's (its parameters and
 * the arc of its last closest point), its built path too, so a call changes nothing but its
 * outputs; the per-env work is task_path.c's, the one the batch's task step does, and the
 * reverse mode task_path_grad.c's. */
#include "internal.h"

#include <math.h>
#include <string.h>

void uci_task_path_defaults(ucTask* t)
{
  const ucTask d = uc_task_default(UC_TASK_PATH);
  memcpy(t->radius_range, d.radius_range, sizeof t->radius_range);
  memcpy(t->lane_shift, d.lane_shift, sizeof t->lane_shift);
  memcpy(t->preview, d.preview, sizeof t->preview);
  t->off_path = d.off_path, t->cross_track_weight = d.cross_track_weight;
  double* hi = t->obs_high + UC_TASK_NOBS_RIDE;
  hi[0] = 2.0 * d.off_path, hi[1] = hi[2] = hi[3] = 10.0; /* PathFollow.obs_high's */
}

ucStatus uc_task_path_options(ucTask* t, const double* v, int nu)
{
  if (!t || !v || t->kind != UC_TASK_PATH) return UC_ERR_ARGUMENT;
  memcpy(t->obs_high + UC_TASK_NOBS_RIDE, v, 4 * sizeof *v);
  t->command_range[0] = v[4], t->command_range[1] = v[5];
  t->radius_range[0] = v[6], t->radius_range[1] = v[7];
  t->lane_shift[0] = v[8], t->lane_shift[1] = v[9];
  t->off_path = v[10], t->cross_track_weight = v[11];
  t->preview[0] = v[12], t->preview[1] = v[13];
  return uc_task_check(t, nu);
}

ucStatus uc_task_path_build(const double* q, ucPath* p, double* kmax)
{
  ucStatus st = uci_task_path_build(q, INFINITY, p);
  if (st == UC_OK) *kmax = uci_task_path_kmax(p);
  return st;
}

/* the draws of one reset, given: the uniforms in order, then the last again; the 32-bit
 * draws likewise (a second one only after a rejection, probability 2^-32) */
typedef struct {
  const double* u;
  const uint32_t* b;
  int iu, ib;
} replay;

static double replay_next(void* state)
{
  replay* r = state;
  return r->u[r->iu < UC_TASK_PATH_DRAWS - 1 ? r->iu++ : r->iu];
}

static uint32_t replay_next32(void* state)
{
  replay* r = state;
  return r->b[r->ib < UC_TASK_PATH_BITS - 1 ? r->ib++ : r->ib];
}

ucStatus uc_task_path_start(const ucTask* t, size_t n, const double* s, const double* params,
                            const double* uniforms, const uint32_t* bits, float* obs,
                            double* command, double* path)
{
  ucModel m;
  memset(&m, 0, sizeof m);
  /* the curvatures observed at a reset are at most this far along: a lane change's table
   * built a little beyond (5 cm: uci_path_spline_upto's numbers hold up to the stop) */
  const double stop = fmax(t->preview[0], t->preview[1]) + 0.05;
  for (size_t i = 0; i < n; i++) {
    replay r = {uniforms + i * UC_TASK_PATH_DRAWS, bits + i * UC_TASK_PATH_BITS, 0, 0};
    ucUniform g = {replay_next, &r, replay_next32};
    double* q = path + i * UC_TASK_PATH_STATE;
    double* c = command + i * UC_TASK_NCMD;
    uci_task_path_draw(t, g, q, &c[0]);
    c[1] = 0.0;
    q[UC_TASK_PATH_PARAMS] = 0.0;
    double x[UC_NX];
    uci_task_env_of(s, params, i, &m, x);
    float* o = obs + i * (size_t)UC_TASK_NOBS_PATH;
    uc_task_observe(t, &m, x, c, NULL, o);
    ucPath p;
    ucStatus st = uci_task_path_build(q, stop, &p);
    /* a table that came short of the stop (uci_path_spline_upto's rows): the whole one */
    if (st == UC_OK && p.kind == UC_PATH_SPLINE && !(p.length > stop)) {
      uc_path_free(&p);
      st = uci_task_path_build(q, INFINITY, &p);
    }
    if (st != UC_OK) return st;
    uci_task_path_observe(t, &p, 0.0, 0.0, o + UC_TASK_NOBS_RIDE);
    uc_path_free(&p);
  }
  return UC_OK;
}

void uc_task_path_states(const ucTask* t, size_t n, const ucPath* const* paths,
                         const double* kmax, const double* s, const double* u, int nu,
                         const double* command, const double* params, const int32_t* status,
                         const double* path, float* obs, double* reward, int32_t* fallen,
                         double* command_out, double* path_out)
{
  ucModel m;
  memset(&m, 0, sizeof m);
  for (size_t i = 0; i < n; i++) {
    double x[UC_NX], lateral;
    uci_task_env_of(s, params, i, &m, x);
    const double* q = path + i * UC_TASK_PATH_STATE;
    double* c = command_out + i * UC_TASK_NCMD;
    double* qo = path_out + i * UC_TASK_PATH_STATE;
    memmove(c, command + i * UC_TASK_NCMD, UC_TASK_NCMD * sizeof *c);
    memmove(qo, q, UC_TASK_PATH_STATE * sizeof *q);
    /* Ride's reward under the command the step was taken with, as the batch's lanes */
    double r = uc_task_reward(t, &m, x, u + i * (size_t)nu, nu, c);
    uci_task_path_follow(t, paths[i], kmax[i], &m, x, q[UC_TASK_PATH_PARAMS], NULL, c,
                         &qo[UC_TASK_PATH_PARAMS], &lateral, obs + i * (size_t)t->nobs);
    reward[i] = r - uci_task_cross_track(t, lateral);
    fallen[i] = uc_task_fallen(t, x, status[i]) || fabs(lateral) > t->off_path;
  }
}

void uc_task_path_states_vjp(const ucTask* t, size_t n, const ucPath* const* paths,
                             const double* kmax, const double* s, const double* u, int nu,
                             const double* command, const double* params, const double* path,
                             const float* g_obs, const double* g_reward,
                             const double* g_command, const double* g_path, double* gs,
                             double* gu, double* gc)
{
  ucModel m;
  memset(&m, 0, sizeof m);
  for (size_t i = 0; i < n; i++) {
    double x[UC_NX], gx[UC_NX], go[UC_TASK_MAX_OBS];
    uci_task_vjp_inputs(t, s, params, g_obs, i, &m, x, go);
    uci_task_path_vjp(t, paths[i], kmax[i], &m, x, u + i * (size_t)nu, nu,
                      command + i * UC_TASK_NCMD, path + i * UC_TASK_PATH_STATE, go,
                      g_reward[i], g_command + i * UC_TASK_NCMD,
                      g_path[i * UC_TASK_PATH_STATE + UC_TASK_PATH_PARAMS], gx,
                      gu + i * (size_t)nu, gc + i * UC_TASK_NCMD);
    uci_task_state_vjp(gx, gs + i * UC_NS);
  }
}
