/* task_path.c -- the path task: a path drawn at each reset from the env's stream (the draws
 * and their order NumPy's, so the paths are the bits the env layer drew when it did this in
 * Python), and after every step the closest point, the path-relative heading, the four path
 * observations, the cross-track penalty and the off-path end. tests/path_task_reference.py
 * restates it in NumPy over Ride's kernel. */
#include "internal.h"

#include <math.h>
#include <string.h>

/* the lane change's spline: the origin (put first), 3 points along the first straight, 31
 * along the second (knots there keep the spline straight) */
enum { LANE_POINTS = 34, LANE_TAIL = 27 };

int uci_task_path_ok(const ucTask* t)
{
  const double *r = t->radius_range, *s = t->lane_shift, *p = t->preview, *c = t->command_range;
  return r[0] > 0 && r[0] <= r[1] && r[1] <= 1000.0 && s[0] >= 0 && s[0] <= s[1] &&
         s[1] <= 10.0 && t->off_path > 0 && t->off_path <= 100.0 && t->cross_track_weight >= 0 &&
         isfinite(t->cross_track_weight) && p[0] >= 0 && p[0] <= 100.0 && p[1] >= 0 &&
         p[1] <= 100.0 && c[0] <= c[1];
}

/* Generator.integers(3): NumPy's Lemire draw of [0, rng] on 32 bits (random_bounded_uint64
 * for a range below 2^32, buffered_bounded_lemire_uint32), so the same stream position. A
 * draw is rejected with probability below 2^-31 (for 3: only a low half of 0); after 64 in a
 * row the source is broken (all zeros), not unlucky, and the last one is kept rather than
 * looping for ever */
static uint32_t bounded(ucUniform g, uint32_t rng)
{
  const uint32_t excl = rng + 1;
  uint64_t m = (uint64_t)g.next32(g.state) * excl;
  uint32_t left = (uint32_t)m;
  if (left < excl) {
    const uint32_t threshold = (UINT32_MAX - rng) % excl;
    for (int tries = 0; left < threshold && tries < 64; tries++) {
      m = (uint64_t)g.next32(g.state) * excl;
      left = (uint32_t)m;
    }
  }
  return (uint32_t)(m >> 32);
}

static double uniform(ucUniform g, const double* ab)
{
  return ab[0] + (ab[1] - ab[0]) * g.next(g.state);
}

/* a bound on |kappa| for uc_path_near: a circle's and a figure-eight's 1 / R; a spline's
 * 1.25 times the largest at its table's points and midpoints, 1 cm or less apart on a lane
 * change whose curvature changes over tens of cm */
static double curvature_bound(const ucPath* p)
{
  if (p->kind == UC_PATH_LINE) return 0.0;
  if (p->kind != UC_PATH_SPLINE) return 1.0 / p->radius;
  double kmax = 0.0, k;
  for (size_t j = 0; j <= p->pieces; j++) {
    uc_path_eval(p, p->ts[j], NULL, NULL, &k);
    kmax = fmax(kmax, fabs(k));
    if (j < p->pieces) {
      uc_path_eval(p, 0.5 * (p->ts[j] + p->ts[j + 1]), NULL, NULL, &k);
      kmax = fmax(kmax, fabs(k));
    }
  }
  return 1.25 * kmax;
}

ucStatus uci_task_path_build(const double* q, double stop, ucPath* fresh)
{
  ucStatus st = UC_ERR_ARGUMENT;
  const int side = q[2] == 1.0 ? 1 : q[2] == -1.0 ? -1 : 0;
  if (q[0] == -1.0) {
    st = uc_path_line(fresh, 0.0, 0.0, 0.0, NULL);
  } else if (side && q[0] == 0.0) {
    st = uc_path_circle(fresh, q[1], side, NULL);
  } else if (side && q[0] == 1.0) {
    st = uc_path_eight(fresh, q[1], NULL);
  } else if (side && q[0] == 2.0 && isfinite(q[3]) && isfinite(q[4])) {
    /* Python's expressions, left to right: the same points */
    const double shift = q[3], len = q[4];
    double pts[2 * LANE_POINTS] = {1.0, 0.0, 2.0, 0.0, 3.0, 0.0, 3.0 + len, shift,
                                   4.0 + len, shift, 5.0 + len, shift, 6.0 + len, shift};
    for (int k = 1; k <= LANE_TAIL; k++) {
      pts[2 * (6 + k)] = 6.0 + len + 2.0 * k;
      pts[2 * (6 + k) + 1] = shift;
    }
    st = uci_path_spline_upto(fresh, pts, LANE_POINTS, 0.0, 1, stop);
  }
  return st;
}

double uci_task_path_kmax(const ucPath* p)
{
  return curvature_bound(p);
}

ucStatus uc_task_set_path(const ucTask* t, ucTaskData* d, size_t i, const double* q)
{
  if (!t || !d || !d->paths || i >= d->n || !q) return UC_ERR_ARGUMENT;
  ucPath* p = d->paths + i;
  ucPath fresh;
  ucStatus st = uci_task_path_build(q, INFINITY, &fresh);
  if (st != UC_OK) return st;
  uc_path_free(p);
  *p = fresh;
  d->kmax[i] = curvature_bound(p);
  memmove(d->path_params + i * UC_TASK_PATH_PARAMS, q, UC_TASK_PATH_PARAMS * sizeof *q);
  return UC_OK;
}

ucStatus uc_task_set_paths(const ucTask* t, ucTaskData* d, const double* params, size_t* bad)
{
  *bad = 0;
  if (!t || !d || !d->paths || !params) return UC_ERR_ARGUMENT;
  for (size_t i = 0; i < d->n; i++) {
    ucStatus st = uc_task_set_path(t, d, i, params + i * UC_TASK_PATH_PARAMS);
    if (st != UC_OK) return *bad = i, st;
  }
  return UC_OK;
}

void uci_task_path_draw(const ucTask* t, ucUniform g, double* q, double* speed)
{
  const double one[2] = {0.0, 1.0};
  const uint32_t kind = bounded(g, 2);
  q[0] = (double)kind;
  q[1] = uniform(g, t->radius_range);
  q[2] = g.next(g.state) < 0.5 ? 1.0 : -1.0;
  q[3] = q[4] = 0.0;
  if (kind == 2) {
    q[3] = q[2] * uniform(g, t->lane_shift);
    q[4] = 2.0 + 2.0 * uniform(g, one);
  }
  *speed = uniform(g, t->command_range);
}

ucStatus uci_task_draw_path(const ucTask* t, ucTaskData* d, size_t i, ucUniform g)
{
  if (!g.next32) return UC_ERR_ARGUMENT;
  double q[UC_TASK_PATH_PARAMS];
  double* command = d->command + i * UC_TASK_NCMD;
  uci_task_path_draw(t, g, q, &command[0]);
  command[1] = 0.0;
  d->arc[i] = d->lateral[i] = 0.0;
  return uc_task_set_path(t, d, i, q);
}

/* np.clip(v, -hi, hi), NaN passing */
static double clip(double v, double hi)
{
  v = v < -hi ? -hi : v;
  return v > hi ? hi : v;
}

void uci_task_path_observe(const ucTask* t, const ucPath* p, double s, double lateral,
                           float* obs)
{
  const double* hi = t->obs_high + UC_TASK_NOBS_RIDE;
  double k[3];
  uc_path_eval(p, s, NULL, NULL, &k[0]);
  uc_path_eval(p, s + t->preview[0], NULL, NULL, &k[1]);
  uc_path_eval(p, s + t->preview[1], NULL, NULL, &k[2]);
  obs[0] = (float)clip(lateral, hi[0]);
  for (int j = 0; j < 3; j++) obs[1 + j] = (float)clip(k[j], hi[1 + j]);
}

void uci_task_path_obs(const ucTask* t, const ucTaskData* d, size_t i, float* obs)
{
  uci_task_path_observe(t, d->paths + i, d->arc[i], d->lateral[i], obs);
}

void uci_task_path_follow(const ucTask* t, const ucPath* p, double kmax, const ucModel* m,
                          const double* x, double hint, const double* noise, double* command,
                          double* arc, double* lateral, float* obs)
{
  double e[3];
  if (uc_path_near(p, x, hint, UC_PATH_WINDOW, kmax, e, NULL) == UC_OK) {
    *arc = e[0], *lateral = e[1], command[1] = e[2];
  } else {
    *lateral = NAN;
  }
  uc_task_observe(t, m, x, command, noise, obs);
  uci_task_path_observe(t, p, *arc, *lateral, obs + UC_TASK_NOBS_RIDE);
}

double uci_task_cross_track(const ucTask* t, double lateral)
{
  /* min(1, |e| / off_path), NaN staying NaN as np.minimum's */
  double f = fabs(lateral) / t->off_path;
  f = f > 1.0 ? 1.0 : f;
  return t->cross_track_weight * f;
}

void uci_task_path_finish(const uciTaskOut* o, size_t lo, size_t hi)
{
  const ucTask* t = o->t;
  const ucBatch* b = o->b;
  ucTaskData* d = o->d;
  for (size_t i = lo; i < hi; i++) {
    const int fresh = o->reset && o->reset[i];
    uci_task_path_follow(t, d->paths + i, d->kmax[i], uci_model_of(b, i), b->x + i * UC_NX,
                         fresh ? 0.0 : d->arc[i],
                         o->noise ? o->noise + i * (size_t)UC_TASK_NOBS_RIDE : NULL,
                         d->command + i * UC_TASK_NCMD, &d->arc[i], &d->lateral[i],
                         o->obs + i * (size_t)UC_TASK_NOBS_PATH);
    if (fresh) continue;
    o->reward[i] -= uci_task_cross_track(t, d->lateral[i]);
    if (fabs(d->lateral[i]) > t->off_path) o->terminated[i] = 1;
  }
}
