/* lanes/task.inl -- the RL task's observation, reward and end flags of UCL_W
 * envs at once, on lane.h's types: the formulas of task.c's documentation
 * (docs/rl.md), the same IEEE operations in the same order at every width,
 * so a lane gives the bits of one env at UCL_W = 1 (lanes_scalar.c, which
 * also holds the one-env entry uci_task_env that uc_task_observe and
 * uc_task_reward are). The sine and cosine of psi are lane.h's sincos, the
 * step's own. Lanes are gathered from the envs' states (structure of arrays
 * inside a group) and scattered back; a lane's NaN stays in its lane.
 *
 * The includer defines UCL_W and UCL_FN and includes lane.h first. */
#include "internal.h"
#include "lane.h"

#include <string.h>

/* a group's inputs, one vector each (lane l: env l) */
enum {
  UCL_T_GAMMA, UCL_T_BETA, UCL_T_DGAMMA, UCL_T_DBETA, UCL_T_DALPHA, UCL_T_DPSI, UCL_T_ETA,
  UCL_T_DETA, UCL_T_PSI, UCL_T_ALPHA, UCL_T_V_CMD, UCL_T_ALPHA_CMD, UCL_T_RW, UCL_T_N,
  UCL_T_BALANCE_N = UCL_T_ALPHA /* what Balance reads: the state up to psi */
};

/* env state x (22) and, for Ride, its command (2) and wheel radius into lane l of in */
static inline void UCL_FN(task_gather)(ucl_d* in, int l, int ride, const double* x,
                                       const double* command, double r_w)
{
  const double* qd = x + UC_NQ;
  (void)l; /* one lane: no index */
  UCL_LANE_SET(in[UCL_T_GAMMA], l, x[UC_GAMMA]);
  UCL_LANE_SET(in[UCL_T_BETA], l, x[UC_BETA]);
  UCL_LANE_SET(in[UCL_T_DGAMMA], l, qd[UC_GAMMA]);
  UCL_LANE_SET(in[UCL_T_DBETA], l, qd[UC_BETA]);
  UCL_LANE_SET(in[UCL_T_DALPHA], l, qd[UC_ALPHA]);
  UCL_LANE_SET(in[UCL_T_DPSI], l, qd[UC_PSI]);
  UCL_LANE_SET(in[UCL_T_ETA], l, x[UC_ETA]);
  UCL_LANE_SET(in[UCL_T_DETA], l, qd[UC_ETA]);
  UCL_LANE_SET(in[UCL_T_PSI], l, x[UC_PSI]);
  if (ride) {
    UCL_LANE_SET(in[UCL_T_ALPHA], l, x[UC_ALPHA]);
    UCL_LANE_SET(in[UCL_T_V_CMD], l, command[0]);
    UCL_LANE_SET(in[UCL_T_ALPHA_CMD], l, command[1]);
    UCL_LANE_SET(in[UCL_T_RW], l, r_w);
  }
}

/* NumPy's remainder, so angles wrap to [-pi, pi) as np.remainder(a + pi,
 * 2 pi) - pi: fmod (exact) only in the lanes beyond (-2 pi, 2 pi), where it
 * is not r itself */
static inline ucl_d UCL_FN(task_wrap)(ucl_d a)
{
  ucl_d r = a + UC_PI;
  ucl_i far = ~UCL_TRUE(UCL_FABS(r) < UC_TWO_PI); /* NaN too, as the scalar test */
  if (UCL_ANY(far))
    for (int l = 0; l < UCL_W; l++)
      if (UCL_LANE(far, l)) UCL_LANE_SET(r, l, fmod(UCL_LANE(r, l), UC_TWO_PI));
  r = UCL_SEL(UCL_TRUE(r < 0.0), r + UC_TWO_PI, r);
  return r - UC_PI;
}

/* np.minimum(np.maximum(v, lo), hi), NaN passing */
static inline ucl_d UCL_FN(task_clip)(ucl_d v, double lo, double hi)
{
  v = UCL_SEL(UCL_TRUE(v < lo), UCL_SPLAT(lo), v);
  return UCL_SEL(UCL_TRUE(v > hi), UCL_SPLAT(hi), v);
}

/* the observation before noise and clip (o: nobs), and Ride's two errors */
static inline void UCL_FN(task_obs)(const ucTask* t, const ucl_d* in, ucl_d* o, ucl_d* v_err,
                                    ucl_d* h_err)
{
  o[0] = in[UCL_T_GAMMA], o[1] = in[UCL_T_BETA], o[2] = in[UCL_T_DGAMMA];
  o[3] = in[UCL_T_DBETA], o[4] = in[UCL_T_DALPHA], o[5] = in[UCL_T_DPSI];
  o[6] = UCL_FN(task_wrap)(in[UCL_T_ETA]), o[7] = in[UCL_T_DETA];
  UCL_FN(sincos)(in[UCL_T_PSI], &o[8], &o[9]);
  if (t->kind != UC_TASK_BALANCE) {
    *v_err = in[UCL_T_V_CMD] - in[UCL_T_RW] * in[UCL_T_DPSI];
    *h_err = UCL_FN(task_wrap)(in[UCL_T_ALPHA_CMD] - in[UCL_T_ALPHA]);
    o[10] = in[UCL_T_V_CMD], o[11] = *v_err, o[12] = *h_err;
  }
}

/* a tracking penalty, linear up to its cap (NaN stays NaN) */
static inline ucl_d UCL_FN(task_capped)(ucl_d err, double scale)
{
  ucl_d f = UCL_FABS(err) / scale;
  return UCL_SEL(UCL_TRUE(f > 1.0), UCL_SPLAT(1.0), f);
}

/* the reward under torques u (nu): 1 - tilt - effort (Balance), 1 - tilt/2 -
 * the tracking penalties / 4 - effort (Ride); tilt 0 upright, 1 at the fall
 * limits (the ratios first: a tiny limit gives inf, never 0 * inf); effort
 * the mean squared torque as a fraction of the limits */
static inline ucl_d UCL_FN(task_reward)(const ucTask* t, const ucl_d* in, const ucl_d* u, int nu,
                                        ucl_d v_err, ucl_d h_err)
{
  ucl_d g = in[UCL_T_GAMMA] / t->fall_roll, b = in[UCL_T_BETA] / t->fall_pitch;
  ucl_d tilt = 0.5 * (g * g) + 0.5 * (b * b);
  ucl_d s = UCL_SPLAT(0.0);
  for (int k = 0; k < nu; k++) {
    ucl_d f = u[k] / t->limit[k];
    s += f * f;
  }
  ucl_d effort = s / (double)nu;
  if (t->kind == UC_TASK_BALANCE) return 1.0 - tilt - t->effort_weight * effort;
  return 1.0 - 0.5 * tilt - 0.25 * UCL_FN(task_capped)(v_err, t->speed_scale) -
         0.25 * UCL_FN(task_capped)(h_err, t->heading_scale) - t->effort_weight * effort;
}

/* the observations these formulas make: the path task's four others are task_path.c's */
static inline int UCL_FN(task_nbase)(const ucTask* t)
{
  return t->nobs > UC_TASK_NOBS_RIDE ? UC_TASK_NOBS_RIDE : t->nobs;
}

/* the observation o with noise (nobs, or none) added, clipped to +-obs_high */
static inline void UCL_FN(task_finish_obs)(const ucTask* t, ucl_d* o, const ucl_d* nz)
{
  for (int k = 0; k < UCL_FN(task_nbase)(t); k++) {
    ucl_d v = o[k];
    if (nz) v += nz[k];
    o[k] = UCL_FN(task_clip)(v, -t->obs_high[k], t->obs_high[k]);
  }
}

/* loads of lane l from p[l * stride] (a whole group of consecutive envs):
 * one gather instruction on AVX2 and AVX-512 */
#if defined(__x86_64__) && UCL_W == 8
typedef __m512i UCL_FN(task_ix);
static inline __m512i UCL_FN(task_index)(long long s)
{
  return _mm512_set_epi64(7 * s, 6 * s, 5 * s, 4 * s, 3 * s, 2 * s, s, 0);
}
#define UCL_T_GATHER(p, ix) ((ucl_d)_mm512_i64gather_pd((ix), (p), 8))
#elif defined(__x86_64__) && UCL_W == 4
typedef __m256i UCL_FN(task_ix);
static inline __m256i UCL_FN(task_index)(long long s)
{
  return _mm256_set_epi64x(3 * s, 2 * s, s, 0);
}
#define UCL_T_GATHER(p, ix) ((ucl_d)_mm256_i64gather_pd((p), (ix), 8))
#else
typedef long long UCL_FN(task_ix);
static inline long long UCL_FN(task_index)(long long s) { return s; }
static inline ucl_d UCL_FN(task_gather_lanes)(const double* p, long long s)
{
  ucl_d v;
  for (int l = 0; l < UCL_W; l++) UCL_LANE_SET(v, l, p[l * s]);
  return v;
}
#define UCL_T_GATHER(p, ix) UCL_FN(task_gather_lanes)((p), (ix))
#endif

/* the inputs of a whole group of consecutive envs i0 .. i0 + UCL_W - 1 */
static inline void UCL_FN(task_gather_group)(const uciTaskOut* o, size_t i0, int ride, ucl_d* in,
                                             ucl_d* u, ucl_d* nz)
{
  const ucBatch* b = o->b;
  const int nu = b->nu, nobs = o->t->nobs;
  const double* x = b->x + i0 * UC_NX;
  const UCL_FN(task_ix) ix = UCL_FN(task_index)(UC_NX);
  in[UCL_T_GAMMA] = UCL_T_GATHER(x + UC_GAMMA, ix);
  in[UCL_T_BETA] = UCL_T_GATHER(x + UC_BETA, ix);
  in[UCL_T_DGAMMA] = UCL_T_GATHER(x + UC_NQ + UC_GAMMA, ix);
  in[UCL_T_DBETA] = UCL_T_GATHER(x + UC_NQ + UC_BETA, ix);
  in[UCL_T_DALPHA] = UCL_T_GATHER(x + UC_NQ + UC_ALPHA, ix);
  in[UCL_T_DPSI] = UCL_T_GATHER(x + UC_NQ + UC_PSI, ix);
  in[UCL_T_ETA] = UCL_T_GATHER(x + UC_ETA, ix);
  in[UCL_T_DETA] = UCL_T_GATHER(x + UC_NQ + UC_ETA, ix);
  in[UCL_T_PSI] = UCL_T_GATHER(x + UC_PSI, ix);
  if (ride) {
    const double* c = o->d->command + i0 * UC_TASK_NCMD;
    const UCL_FN(task_ix) ic = UCL_FN(task_index)(UC_TASK_NCMD);
    in[UCL_T_ALPHA] = UCL_T_GATHER(x + UC_ALPHA, ix);
    in[UCL_T_V_CMD] = UCL_T_GATHER(c, ic);
    in[UCL_T_ALPHA_CMD] = UCL_T_GATHER(c + 1, ic);
    for (int l = 0; l < UCL_W; l++)
      UCL_LANE_SET(in[UCL_T_RW], l, uci_model_of(b, i0 + (size_t)l)->p.r_w);
  }
  const double* ub = b->u_last + i0 * (size_t)nu;
  const UCL_FN(task_ix) iu = UCL_FN(task_index)(nu);
  for (int j = 0; j < nu; j++) u[j] = UCL_T_GATHER(ub + j, iu);
  if (o->noise && o->t->kind != UC_TASK_PATH) {
    const double* nb = o->noise + i0 * (size_t)nobs;
    const UCL_FN(task_ix) in_ = UCL_FN(task_index)(nobs);
    for (int j = 0; j < nobs; j++) nz[j] = UCL_T_GATHER(nb + j, in_);
  }
}

/* the observation of lanes 0 .. k-1 as float32 into envs i0 .. i0 + k - 1 */
static inline void UCL_FN(task_store_obs)(float* obs, int nobs, int k, const ucl_d* ov)
{
#if defined(__x86_64__) && UCL_W == 8
  if (k == UCL_W) { /* one scatter per component; the conversion rounds as (float) does */
    const __m512i ix = UCL_FN(task_index)(nobs);
    for (int j = 0; j < nobs; j++)
      _mm512_i64scatter_ps(obs + j, ix, _mm512_cvtpd_ps((__m512d)ov[j]), 4);
    return;
  }
#endif
  for (int l = 0; l < k; l++)
    for (int j = 0; j < nobs; j++)
      obs[(size_t)l * (size_t)nobs + (size_t)j] = (float)UCL_LANE(ov[j], l);
}

/* the rewards, steps and end flags of UCL_W lanes, env l's at [l] of each array: reset
 * (NULL: none), the batch's status, steps (in place) and r the rewards in; reward,
 * terminated, truncated out. A reset env: steps 0, reward 0, neither flag; else a fall is
 * a nonzero status (the batch's step tested the tilt, step.c, with the task's limits:
 * uc_task_step sets them) and a time-out steps >= max_steps */
static inline void UCL_FN(task_flags)(const ucTask* t, const uint8_t* reset, const int32_t* status,
                                      int64_t* steps_io, ucl_d r, double* reward,
                                      uint8_t* terminated, uint8_t* truncated)
{
  const ucl_i none = (ucl_i){0}, all = none - 1;
  ucl_i keep = all, st = none, steps;
  if (reset) { /* all ones unless reset; the flags compared as doubles (exact): clang 14
                * cannot select the 8-lane integer compare it makes of the bytes */
    ucl_d z = UCL_SPLAT(0.0);
    for (int l = 0; l < UCL_W; l++) UCL_LANE_SET(z, l, (double)reset[l]);
    keep = UCL_TRUE(z == 0.0);
  }
  for (int l = 0; l < UCL_W; l++) UCL_LANE_SET(st, l, status[l]);
  memcpy(&steps, steps_io, sizeof steps);
  steps = UCL_SELI(keep, steps + 1, none);
  memcpy(steps_io, &steps, sizeof steps);
  r = UCL_SEL(keep, r, UCL_SPLAT(0.0));
  memcpy(reward, &r, sizeof r);
  ucl_i term = keep & UCL_TRUE(st != UC_OK);
  ucl_i trunc = keep & (t->max_steps > 0 ? UCL_TRUE(steps >= t->max_steps) : none);
  for (int l = 0; l < UCL_W; l++) {
    terminated[l] = (uint8_t)(UCL_LANE(term, l) & 1);
    truncated[l] = (uint8_t)(UCL_LANE(trunc, l) & 1);
  }
}

/* task_flags of envs i0 .. i0 + k - 1: a whole group in place, a partial one (k < UCL_W)
 * through copies (its lanes beyond k zero, their outputs dropped), so that the rule is
 * written once: a dozen instructions more than a scalar loop of its own, once a step */
static inline void UCL_FN(task_group_flags)(const uciTaskOut* o, size_t i0, int k, ucl_d r)
{
  const uint8_t* reset = o->reset ? o->reset + i0 : NULL;
  const int32_t* status = o->b->status + i0;
  if (UCL_W == 1 || k == UCL_W) {
    UCL_FN(task_flags)(o->t, reset, status, o->d->steps + i0, r, o->reward + i0,
                       o->terminated + i0, o->truncated + i0);
    return;
  }
  uint8_t rs[UCL_W] = {0}, te[UCL_W], tr[UCL_W];
  int32_t st[UCL_W] = {0};
  int64_t steps[UCL_W] = {0};
  double rw[UCL_W];
  for (int l = 0; l < k; l++) {
    if (reset) rs[l] = reset[l];
    st[l] = status[l], steps[l] = o->d->steps[i0 + (size_t)l];
  }
  UCL_FN(task_flags)(o->t, reset ? rs : NULL, st, steps, r, rw, te, tr);
  for (int l = 0; l < k; l++) {
    size_t i = i0 + (size_t)l;
    o->d->steps[i] = steps[l], o->reward[i] = rw[l];
    o->terminated[i] = te[l], o->truncated[i] = tr[l];
  }
}

/* envs [lo, hi) of a fused step, just stepped (reset, frozen or not), UCL_W
 * at a time, a last partial group padded with its first env: the
 * observation, and unless the env was reset, the reward, the fall and the
 * time-out (task.c's finish: o->b's states, o->d's commands and steps) */
void UCL_FN(task_finish)(const uciTaskOut* o, size_t lo, size_t hi)
{
  const ucTask* t = o->t;
  const ucBatch* b = o->b;
  const int nu = b->nu, nobs = t->nobs, ride = t->kind != UC_TASK_BALANCE;
  /* the path task observes after its closest points (task_path.c), with its own noise */
  const int observe = t->kind != UC_TASK_PATH;
  for (size_t i0 = lo; i0 < hi; i0 += UCL_W) {
    const int k = hi - i0 < UCL_W ? (int)(hi - i0) : UCL_W;
    ucl_d in[UCL_T_N], u[6], nz[UC_TASK_MAX_OBS], ov[UC_TASK_MAX_OBS];
    if (!ride)
      for (int j = UCL_T_BALANCE_N; j < UCL_T_N; j++) in[j] = UCL_SPLAT(0.0);
    if (k == UCL_W) {
      UCL_FN(task_gather_group)(o, i0, ride, in, u, nz);
    } else {
      for (int l = 0; l < UCL_W; l++) {
        size_t i = i0 + (size_t)(l < k ? l : 0);
        const double* ui = b->u_last + i * (size_t)nu;
        UCL_FN(task_gather)(in, l, ride, b->x + i * UC_NX, o->d->command + i * UC_TASK_NCMD,
                            ride ? uci_model_of(b, i)->p.r_w : 0.0);
        for (int j = 0; j < nu; j++) UCL_LANE_SET(u[j], l, ui[j]);
        if (o->noise && observe)
          for (int j = 0; j < nobs; j++)
            UCL_LANE_SET(nz[j], l, o->noise[i * (size_t)nobs + (size_t)j]);
      }
    }
    ucl_d v_err = UCL_SPLAT(0.0), h_err = v_err;
    UCL_FN(task_obs)(t, in, ov, &v_err, &h_err);
    ucl_d r = UCL_FN(task_reward)(t, in, u, nu, v_err, h_err);
    if (observe) {
      UCL_FN(task_finish_obs)(t, ov, o->noise ? nz : NULL);
      UCL_FN(task_store_obs)(o->obs + i0 * (size_t)nobs, nobs, k, ov);
    }
    UCL_FN(task_group_flags)(o, i0, k, r);
  }
}

/* uc_task_load at this target's vector width (plain loops the compiler
 * vectorizes), of float64 or (f32, a constant once inlined) float32 actions,
 * widened exactly: every action checked before any torque is written, so a
 * bad one changes nothing; then clip(a, -hi, hi) * s into b->u_last, s = 1
 * (exact) unless normalized (hi = 1, s = the limit) */
UCL_INLINE ucStatus UCL_FN(task_load_as)(const ucTask* t, ucBatch* b, const void* actions,
                                         int f32, size_t* bad)
{
  const double* restrict a64 = actions;
  const float* restrict a32 = actions;
#define UCL_T_ACTION(k) (f32 ? (double)a32[k] : a64[k])
  const int nu = b->nu;
  const size_t len = b->n * (size_t)nu;
  double* restrict u = b->u_last;
  if (len <= 12) { /* a few envs (the single env's step): checked element by element */
    for (size_t k = 0; k < len; k++)
      if (!isfinite(UCL_T_ACTION(k))) {
        if (bad) *bad = k;
        return UC_ERR_NONFINITE;
      }
  } else {
    /* v * 0 is 0 for finite v and NaN for NaN or inf: blocks of 1024 summed
     * in 32 independent sums, the culprit looked for only in a block that fails */
    enum { BLOCK = 1024, NZ = 32 };
    for (size_t k0 = 0; k0 < len; k0 += BLOCK) {
      size_t k1 = len - k0 < BLOCK ? len : k0 + BLOCK, k = k0;
      double z[NZ] = {0}, zs = 0;
      for (; k + NZ <= k1; k += NZ)
        for (int l = 0; l < NZ; l++) z[l] += UCL_T_ACTION(k + l) * 0.0;
      for (; k < k1; k++) zs += UCL_T_ACTION(k) * 0.0;
      for (int l = 0; l < NZ; l++) zs += z[l];
      if (zs == 0) continue;
      for (k = k0; k < k1; k++)
        if (!isfinite(UCL_T_ACTION(k))) {
          if (bad) *bad = k;
          return UC_ERR_NONFINITE;
        }
    }
  }
  /* the bounds laid out for a period of 120 elements (a multiple of every
   * nu in 1 .. 6), so the clip is one flat loop over the (n, nu) block */
  enum { P = 120 };
  double hi[P], sc[P];
  const int np = len < P ? (int)len : P;
  for (int j = 0, k = 0; j < np; j++, k = k + 1 == nu ? 0 : k + 1) {
    hi[j] = t->normalized ? 1.0 : t->limit[k];
    sc[j] = t->normalized ? t->limit[k] : 1.0;
  }
  size_t k0 = 0;
  for (; k0 + P <= len; k0 += P)
    for (int j = 0; j < P; j++)
      u[k0 + (size_t)j] = uci_torque(UCL_T_ACTION(k0 + (size_t)j), hi[j], sc[j]);
  for (int j = 0; k0 + (size_t)j < len; j++) /* the last part period (all of a few envs) */
    u[k0 + (size_t)j] = uci_torque(UCL_T_ACTION(k0 + (size_t)j), hi[j], sc[j]);
#undef UCL_T_ACTION
  return UC_OK;
}

ucStatus UCL_FN(task_load)(const ucTask* t, ucBatch* b, const void* actions, int f32, size_t* bad)
{
  return f32 ? UCL_FN(task_load_as)(t, b, actions, 1, bad)
             : UCL_FN(task_load_as)(t, b, actions, 0, bad);
}

#if UCL_W == 1
void uci_task_env(const ucTask* t, const ucModel* m, const double* x, const double* command,
                  const double* noise, float* obs, const double* u, int nu, double* reward)
{
  ucl_d in[UCL_T_N], ov[UC_TASK_MAX_OBS], v_err = 0.0, h_err = 0.0;
  UCL_FN(task_gather)(in, 0, t->kind != UC_TASK_BALANCE, x, command, m->p.r_w);
  UCL_FN(task_obs)(t, in, ov, &v_err, &h_err);
  if (obs) {
    UCL_FN(task_finish_obs)(t, ov, noise);
    for (int j = 0; j < UCL_FN(task_nbase)(t); j++) obs[j] = (float)ov[j];
  }
  if (reward) *reward = UCL_FN(task_reward)(t, in, u, nu, v_err, h_err);
}
#endif
