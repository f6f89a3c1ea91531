/* batch.c -- the batch loop: many envs stepped together, split over threads,
 * each env with its own status so one failure never touches another. */
#define _POSIX_C_SOURCE 200809L
#include "groups.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

/* below this many steps' work per worker a thread costs more than it saves:
 * waking a worker costs about 32 steps here (a lane group costs about one) */
enum { UC_BATCH_MIN_CHUNK = 32 };

/* the envs one step of the batch runs together on `lanes`: a group, or one (KLU) */
static size_t group_of(const ucBatch* b, const uciLanes* lanes)
{
  return b->spec.sparse ? 1 : (size_t)lanes->width;
}

static size_t min_chunk(size_t group, int gradient)
{
  /* a gradient (a Jacobian, a VJP) costs four to ten steps and more: a lane
   * group of them, 4 envs at least, is worth a thread */
  if (gradient) return group > 4 ? group : 4;
  return UC_BATCH_MIN_CHUNK * group;
}

size_t uci_batch_min_chunk(const ucBatch* b, int gradient)
{
  return min_chunk(group_of(b, uci_lanes()), gradient);
}

static size_t stop_block(const ucBatch* b, size_t group)
{
  size_t envs = UC_BATCH_STOP_WORK / (size_t)(b->spec.substeps < 1 ? 1 : b->spec.substeps);
  if (envs < 1) envs = 1;
  return (envs + group - 1) / group * group;
}

size_t uc_batch_stop_block(const ucBatch* b)
{
  return stop_block(b, group_of(b, uci_lanes()));
}

/* count x per zeroed elements of `size` bytes, NULL when they cannot be had */
static void* alloc_zero(size_t count, size_t per, size_t size)
{
  if (count == 0 || per == 0) count = per = 1;
  if (count > SIZE_MAX / per) return NULL;
  return calloc(count * per, size);
}

static ucStatus assemble_rest(const ucModel* m, double* x)
{
  memset(x, 0, sizeof(double) * UC_NX);
  return uc_assemble(m, 0, 0, 0, 0, 0, 0, 0, x);
}

ucBatchDef uc_default_batch_def(void)
{
  ucBatchDef d = {1, NULL, 1, UC_ACT_PATTERN2, 1e-3, 1, 1.0, 1.0, UC_SOLVER_DENSE, 0};
  return d;
}

ucStatus uc_batch_init(ucBatch* b, const ucBatchDef* def, size_t* bad)
{
  memset(b, 0, sizeof *b);
  if (!def) return UC_ERR_ARGUMENT;
  size_t n = def->n, nparams = def->nparams;
  ucParams table1 = uc_default_params();
  const ucParams* params = def->params ? def->params : &table1;
  int threads = def->threads;
  if (n == 0 || !(nparams == 1 || (def->params && nparams == n)) || !(def->dt > 0) ||
      !isfinite(def->dt) || def->substeps < 1 || uc_actuation_size(def->actuation) == 0 ||
      !(def->gamma_max > 0) || !(def->beta_max > 0) ||
      !(def->solver == UC_SOLVER_DENSE || def->solver == UC_SOLVER_KLU) ||
      threads > UC_BATCH_MAX_THREADS)
    return UC_ERR_ARGUMENT;
  if (threads <= 0) {
    long c = sysconf(_SC_NPROCESSORS_ONLN);
    threads = c < 1 ? 1 : (c > UC_BATCH_MAX_THREADS ? UC_BATCH_MAX_THREADS : (int)c);
  }
  b->n = n;
  b->nmodels = nparams;
  b->spec = (ucStepSpec){def->actuation, def->dt, def->substeps, def->gamma_max, def->beta_max,
                         NULL};
  b->nu = uc_actuation_size(def->actuation);
  b->solver = def->solver;
  b->threads = b->max_threads = threads;
  b->models = alloc_zero(nparams, 1, sizeof(ucModel));
  b->x = alloc_zero(n, UC_NX, sizeof(double));
  b->t = alloc_zero(n, 1, sizeof(double));
  b->status = alloc_zero(n, 1, sizeof(int32_t));
  b->x_reset = alloc_zero(n, UC_NX, sizeof(double));
  b->u_last = alloc_zero(n, (size_t)b->nu, sizeof(double));
  ucStatus st = UC_OK;
  if (!b->models || !b->x || !b->t || !b->status || !b->x_reset || !b->u_last) {
    st = UC_ERR_MEMORY;
    goto fail;
  }
  for (size_t i = 0; i < nparams; i++) {
    st = uc_model_init(&b->models[i], &params[i]);
    if (st != UC_OK) {
      if (bad) *bad = i;
      goto fail;
    }
  }
  for (size_t i = 0; i < n; i++) {
    st = assemble_rest(uci_model_of(b, i), b->x_reset + i * UC_NX);
    if (st != UC_OK) {
      if (bad) *bad = i;
      goto fail;
    }
  }
  memcpy(b->x, b->x_reset, sizeof(double) * n * UC_NX);
  if (b->solver == UC_SOLVER_KLU) {
    /* one symbolic analysis for the batch: every env's KKT has the pattern
     * of env 0's (structural, parameter-independent) */
    b->spec.sparse = uc_sparse_new(&b->models[0], threads);
    if (!b->spec.sparse) {
      st = UC_ERR_SOLVE;
      goto fail;
    }
  }
  return UC_OK;
fail:
  uc_batch_free(b);
  return st;
}

void uc_batch_free(ucBatch* b)
{
  uci_pool_free(b->pool);
  uc_sparse_free(b->spec.sparse);
  free(b->models);
  free(b->x);
  free(b->t);
  free(b->status);
  free(b->x_reset);
  free(b->u_last);
  memset(b, 0, sizeof *b);
}

/* env i before its step: a reset (its x_reset row, time 0, status 0) or a
 * frozen env is not stepped (0); else 1, with its torques in u_last (u's,
 * or the controller's computed here, a failure frozen) */
static int prepare_env(const ucBatch* b, size_t i, const double* u, const uint8_t* reset)
{
  double* x = b->x + i * UC_NX;
  if (reset && reset[i]) {
    memcpy(x, b->x_reset + i * UC_NX, sizeof(double) * UC_NX);
    b->t[i] = 0;
    b->status[i] = UC_OK;
    return 0;
  }
  if (b->status[i] != UC_OK) return 0;
  double* ui = b->u_last + i * (size_t)b->nu;
  if (u && u != b->u_last) memcpy(ui, u + i * (size_t)b->nu, sizeof(double) * (size_t)b->nu);
  if (!u) {
    ucStatus st = uc_control(uci_model_of(b, i), b->controller, b->t[i], x, ui);
    if (st != UC_OK) {
      b->status[i] = st;
      return 0;
    }
  }
  return 1;
}

/* env i after its step of status st: stepped (its time advanced) unless it failed */
static void finish_env(const ucBatch* b, size_t i, int32_t st)
{
  if (st == UC_OK || st == UC_ERR_FALL) b->t[i] += b->spec.dt;
  b->status[i] = st;
}

typedef struct {
  const ucBatch* b;
  const ucStepSpec* spec;
  const double* u;
  const uint8_t* reset;
  int chunks;
  const uciLanes* lanes;
  size_t block; /* uc_batch_stop_block: the envs between two polls of the interrupt, 0: none */
  uci_after_fn after; /* may be NULL: run on each worker's envs after they step */
  void* ctx;
  uciStop* stop;
} job;

/* the dense path: the group step of uc_env_step (step.c: torques -> uc_actuate ->
 * the lanes' advance -> the fall test) for the envs that step, through the group
 * driver (groups.h); which path, group or lane an env lands in changes nothing in it */
enum { AFTER_ENVS = 64 }; /* 64 states: 11 kB, in L1 */
enum { NOT_STEPPED = -1 }; /* pack's mark of an env reset or frozen (no ucStatus) */
typedef struct {
  const job* j;
  size_t lo; /* env lo + i is the driver's env i */
  const ucModel* mp[UCI_MAX_LANES];
  double* xp[UCI_MAX_LANES];
  const double* Qp[UCI_MAX_LANES];
  double Q[UCI_MAX_LANES][UC_NQ], pad[UC_NX];
} step_groups;

static int32_t step_pack(void* ctx, size_t i, int l, int pad)
{
  step_groups* c = ctx;
  const ucBatch* b = c->j->b;
  size_t e = c->lo + i;
  if (!pad && !prepare_env(b, e, c->j->u, c->j->reset)) return NOT_STEPPED;
  uc_actuate(b->spec.actuation, b->u_last + e * (size_t)b->nu, c->Q[l]);
  c->mp[l] = uci_model_of(b, e);
  c->Qp[l] = c->Q[l];
  c->xp[l] = b->x + e * UC_NX;
  if (pad) { /* the step writes x in place: a copy, whose result is scratch */
    memcpy(c->pad, c->xp[l], sizeof c->pad);
    c->xp[l] = c->pad;
  }
  return UC_OK;
}

static void step_run(void* ctx, const uciLanes* p, int32_t* st)
{
  step_groups* c = ctx;
  const ucStepSpec* s = c->j->spec;
  if (!(s->dt > 0) || s->substeps < 1) {
    for (int l = 0; l < p->width; l++) st[l] = UC_ERR_ARGUMENT;
    return;
  }
  p->step(c->mp, c->xp, c->Qp, s->dt, s->substeps, st);
  for (int l = 0; l < p->width; l++) st[l] = uci_fall_status(s, c->xp[l], st[l]);
}

static void run_lanes(const job* j, size_t lo, size_t hi)
{
  step_groups c; /* the lane arrays are the packer's to fill */
  int32_t st[AFTER_ENVS];
  c.j = j;
  /* AFTER_ENVS at a time, handed to `after` while in cache (8, 64 and 512 measured alike) */
  for (c.lo = lo; c.lo < hi; c.lo += AFTER_ENVS) {
    size_t k = hi - c.lo < AFTER_ENVS ? hi - c.lo : AFTER_ENVS;
    uci_groups(j->lanes, k, step_pack, step_run, &c, st);
    for (size_t i = 0; i < k; i++)
      if (st[i] != NOT_STEPPED) finish_env(j->b, c.lo + i, st[i]);
    if (j->after) j->after(j->ctx, c.lo, c.lo + k);
  }
}

/* worker w's contiguous share, uc_batch_stop_block envs at a time, each
 * block whole unless the call is interrupted before it; which worker or
 * block runs an env changes nothing in it */
static void run_chunk(void* arg, int w)
{
  const job* j = arg;
  size_t lo, hi;
  uci_share(j->b->n, w, j->chunks, &lo, &hi);
  size_t block = j->block ? j->block : hi - lo; /* hi = lo: no block */
  for (size_t b0 = lo; b0 < hi; b0 += block) {
    size_t b1 = hi - b0 < block ? hi : b0 + block;
    if (uci_stopped(j->stop)) return;
    if (j->spec->sparse) {
      const ucBatch* b = j->b;
      for (size_t i = b0; i < b1; i++) {
        if (prepare_env(b, i, j->u, j->reset))
          finish_env(b, i, uc_env_step(uci_model_of(b, i), j->spec, NULL, w, b->t[i],
                                       b->x + i * UC_NX, b->u_last + i * (size_t)b->nu));
        if (j->after) j->after(j->ctx, i, i + 1);
      }
    } else {
      run_lanes(j, b0, b1);
    }
  }
}

/* runs fn(arg, w) for the batch's workers w = 0 .. nw-1 (nw for n envs in
 * chunks of at least `chunk`) on its pool, made on first use */
static void run_workers(ucBatch* b, size_t chunk, void (*fn)(void*, int), void* arg, int* chunks,
                        uciStop* stop)
{
  int nw = b->threads < 1 ? 1 : (b->threads > b->max_threads ? b->max_threads : b->threads);
  size_t by_size = (b->n + chunk - 1) / chunk;
  if ((size_t)nw > by_size) nw = (int)by_size;
  if (nw < 1) nw = 1; /* n = 0: one empty chunk */
  *chunks = nw;
  if (nw > 1 && !uci_pool_usable(b->pool)) b->pool = uci_pool_new(b->max_threads);
  if (nw > 1 && b->pool) {
    uci_pool_run(b->pool, nw, fn, arg, stop);
  } else {
    /* one worker, or no threads to be had: every share on this thread */
    for (int w = 0; w < nw; w++) fn(arg, w);
  }
}

void uci_batch_run(ucBatch* b, size_t chunk, void (*fn)(void*, int), void* arg, int* chunks,
                   uciStop* stop)
{
  run_workers(b, chunk, fn, arg, chunks, stop);
}

size_t uci_stop_block(const uciStop* stop, size_t block)
{
  return stop && stop->in ? (size_t)uci_lanes()->width : block;
}

ucStatus uci_batch_step_then(ucBatch* b, const double* u, const uint8_t* reset,
                             uci_after_fn after, void* ctx)
{
  if (!b || !b->x) return UC_ERR_ARGUMENT;
  if (!u && !b->controller) return UC_ERR_ARGUMENT;
  uciStop stop;
  /* the path and sizes once per call (uci_lanes' pthread_once: 20 instructions) */
  const uciLanes* lanes = uci_lanes();
  size_t group = group_of(b, lanes);
  job j = {b, &b->spec, u, reset, 0, lanes, 0, after, ctx, uci_stop_begin(&stop, b->interrupt)};
  if (j.stop->in) j.block = stop_block(b, group); /* else no poll: each share one block (0) */
  run_workers(b, min_chunk(group, 0), run_chunk, &j, &j.chunks, &stop);
  return stop.stop ? UC_ERR_INTERRUPTED : UC_OK;
}

ucStatus uc_batch_step(ucBatch* b, const double* u, const uint8_t* reset)
{
  return uci_batch_step_then(b, u, reset, NULL, NULL);
}

/* uc_batch_step_jacobians (A != NULL) or uc_batch_step_vjp: one loop */
typedef struct {
  const ucBatch* b;
  const double *u, *g;
  double *x_next, *A, *B, *P, *gs, *gu;
  int32_t* status;
  int chunks;
  uciStop* stop;
  double *S, *gp; /* the parameters' outputs, NULL when not wanted */
} grad_job;

/* worker w's share, a block of envs at a time through the Jacobian or the
 * VJP lanes (jacobian.c, vjp.c); which worker, block or lane an env lands in
 * changes nothing */
static void run_gradients(void* arg, int w)
{
  enum { BLOCK = 64 };
  const grad_job* j = arg;
  const ucBatch* b = j->b;
  size_t lo, hi, nu = (size_t)b->nu;
  uci_share(b->n, w, j->chunks, &lo, &hi);
  const ucModel* ms[BLOCK];
  const double *xs[BLOCK], *us[BLOCK], *gs[BLOCK];
  uciJacOut jac[BLOCK];
  uciVjpOut vjp[BLOCK];
  const size_t block = uci_stop_block(j->stop, BLOCK);
  for (size_t i0 = lo; i0 < hi; i0 += block) {
    if (uci_stopped(j->stop)) return;
    int k = hi - i0 < block ? (int)(hi - i0) : (int)block;
    for (int l = 0; l < k; l++) {
      size_t i = i0 + (size_t)l;
      double* x_next = j->x_next ? j->x_next + i * UC_NX : NULL;
      ms[l] = uci_model_of(b, i);
      xs[l] = b->x + i * UC_NX;
      us[l] = j->u + i * nu;
      if (j->A) {
        jac[l] = (uciJacOut){x_next, j->A + i * UC_NZ * UC_NZ, j->B + i * UC_NZ * nu,
                             j->P ? j->P + i * 2 * (UC_NZ + nu) : NULL,
                             j->S ? j->S + i * UC_NS * UC_NPARAM : NULL};
      } else {
        gs[l] = j->g + i * UC_NS;
        vjp[l] = (uciVjpOut){x_next, j->gs + i * UC_NS, j->gu + i * nu,
                             j->gp ? j->gp + i * UC_NPARAM : NULL};
      }
    }
    if (j->A)
      uci_step_jacobians_lanes(k, b->spec.actuation, ms, xs, us, b->spec.dt, b->spec.substeps,
                               jac, j->status + i0);
    else
      uci_step_vjp_lanes(k, b->spec.actuation, ms, xs, us, gs, b->spec.dt, b->spec.substeps, vjp,
                         j->status + i0);
  }
}

ucStatus uc_batch_step_jacobians(ucBatch* b, const double* u, double* x_next, double* A,
                                 double* B, double* P, int32_t* status)
{
  return uc_batch_step_jacobians_params(b, u, x_next, A, B, P, NULL, status);
}

ucStatus uc_batch_step_jacobians_params(ucBatch* b, const double* u, double* x_next, double* A,
                                        double* B, double* P, double* S, int32_t* status)
{
  if (!b || !b->x || !u || !A || !B || !status) return UC_ERR_ARGUMENT;
  uciStop stop;
  grad_job j = {b, u, NULL, x_next, A, B, P, NULL, NULL, status, 0,
                uci_stop_begin(&stop, b->interrupt), S, NULL};
  run_workers(b, uci_batch_min_chunk(b, 1), run_gradients, &j, &j.chunks, &stop);
  return stop.stop ? UC_ERR_INTERRUPTED : UC_OK;
}

ucStatus uc_batch_step_vjp(ucBatch* b, const double* u, const double* g, double* x_next,
                           double* gs, double* gu, int32_t* status)
{
  return uc_batch_step_vjp_params(b, u, g, x_next, gs, gu, NULL, status);
}

ucStatus uc_batch_step_vjp_params(ucBatch* b, const double* u, const double* g, double* x_next,
                                  double* gs, double* gu, double* gp, int32_t* status)
{
  if (!b || !b->x || !u || !g || !gs || !gu || !status) return UC_ERR_ARGUMENT;
  uciStop stop;
  grad_job j = {b, u, g, x_next, NULL, NULL, NULL, gs, gu, status, 0,
                uci_stop_begin(&stop, b->interrupt), NULL, gp};
  run_workers(b, uci_batch_min_chunk(b, 1), run_gradients, &j, &j.chunks, &stop);
  return stop.stop ? UC_ERR_INTERRUPTED : UC_OK;
}

ucStatus uc_batch_reset(ucBatch* b, const int64_t* idx, size_t k, const double* x, size_t nx)
{
  if (!b || !b->x || (x && !(nx == 1 || nx == k))) return UC_ERR_ARGUMENT;
  for (size_t j = 0; j < k; j++) {
    int64_t i = idx ? idx[j] : (int64_t)j;
    if (i < 0 || (size_t)i >= b->n) return UC_ERR_ARGUMENT;
  }
  for (size_t j = 0; j < k; j++) {
    size_t i = idx ? (size_t)idx[j] : j;
    double* xi = b->x + i * UC_NX;
    if (x)
      memcpy(xi, x + (nx == 1 ? 0 : j) * UC_NX, sizeof(double) * UC_NX);
    else if (assemble_rest(uci_model_of(b, i), xi) != UC_OK)
      return UC_ERR_ASSEMBLY; /* cannot happen: init assembled this model */
    b->t[i] = 0;
    b->status[i] = ucu_all_finite(xi, UC_NX) ? UC_OK : UC_ERR_NONFINITE;
  }
  return UC_OK;
}

/* the envs of uci_assemble_lanes and the group being packed */
typedef struct {
  const ucModel* const* ms;
  const double* const* ss;
  double* const* xs;
  const ucModel* mp[UCI_MAX_LANES];
  const double* sp[UCI_MAX_LANES];
  double* xp[UCI_MAX_LANES];
  double pad[UC_NX];
} assemble_groups;

static int32_t assemble_pack(void* ctx, size_t i, int l, int pad)
{
  assemble_groups* c = ctx;
  c->mp[l] = c->ms[i];
  c->sp[l] = c->ss[i];
  c->xp[l] = pad ? c->pad : c->xs[i];
  return UC_OK;
}

static void assemble_run(void* ctx, const uciLanes* p, int32_t* st)
{
  assemble_groups* c = ctx;
  p->assemble(c->mp, c->sp, c->xp, st);
}

void uci_assemble_lanes(const uciLanes* lanes, size_t k, const ucModel* const* ms,
                        const double* const* ss, double* const* xs, int32_t* st)
{
  assemble_groups c; /* the lane arrays are the packer's to fill */
  c.ms = ms, c.ss = ss, c.xs = xs;
  uci_groups(lanes, k, assemble_pack, assemble_run, &c, st);
}

ucStatus uc_batch_assemble(const ucBatch* b, const int64_t* idx, size_t k, const double* f,
                           double* x, size_t* bad)
{
  if (!b || !b->x || (k && (!f || !x))) return UC_ERR_ARGUMENT;
  for (size_t j = 0; j < k; j++)
    if (idx && (idx[j] < 0 || (size_t)idx[j] >= b->n)) return UC_ERR_ARGUMENT;
  /* lanes/assemble.inl's, the batch's lane width at a time, in blocks */
  enum { BLOCK = 64 };
  const uciLanes* lanes = uci_lanes();
  for (size_t j0 = 0; j0 < k; j0 += BLOCK) {
    size_t g = k - j0 < BLOCK ? k - j0 : BLOCK;
    const ucModel* ms[BLOCK];
    const double* ss[BLOCK];
    double* xs[BLOCK];
    double s[BLOCK][UC_NS];
    int32_t st[BLOCK];
    for (size_t l = 0; l < g; l++) {
      size_t j = j0 + l;
      ms[l] = uci_model_of(b, idx ? (size_t)idx[j] : j);
      s[l][0] = s[l][1] = 0;
      memcpy(s[l] + 2, f + UC_NZ * j, sizeof(double) * UC_NZ);
      ss[l] = s[l];
      xs[l] = x + UC_NX * j;
    }
    uci_assemble_lanes(lanes, g, ms, ss, xs, st);
    for (size_t l = 0; l < g; l++)
      if (st[l] != UC_OK) {
        if (bad) *bad = j0 + l;
        return (ucStatus)st[l];
      }
  }
  return UC_OK;
}
