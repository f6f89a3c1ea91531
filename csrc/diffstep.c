/* diffstep.c -- the differentiable step on the 12-state s = (x0, y0, z) of n
 * envs, for the PyTorch and JAX faces (unicycle/_diffstep.py, the FFI
 * handlers): each env's 22-state assembled from s (assemble_lanes.h, in
 * lanes: the knees closed in front, the dependent rates completed), then the step
 * (the batch step's lanes, fused with the assembly: diff_step_group) or the
 * VJP (uci_step_vjp_lanes, from states assembled into the batch), a block of
 * envs at a time on each of the batch's workers, so one wake-up of the pool
 * does it all (a second one costs a scheduling slice on a busy machine). The
 * VJP's workspace is the batch: its states, times and statuses are
 * overwritten; the forward touches none of them. */
#include "internal.h"

#include <math.h>
#include <string.h>

enum { BLOCK = 64 };
_Static_assert(UC_X0 == 0 && UC_Y0 == 1 && UC_PSI == 2 && UC_ALPHA == 3 && UC_GAMMA == 4 &&
                 UC_BETA == 5,
               "the 12-state begins with the 22-state's first 6 rows");

typedef struct {
  ucBatch* b;
  const double *s, *u, *g;
  double *s_next, *gs, *gu;
  int32_t* status;
  int chunks;
  uciStop* stop; /* ucBatch.interrupt's, looked at between blocks */
} diff_job;

/* envs i0 .. i0 + k - 1 assembled into b->x from their 12-states, the
 * path's width at a time (assemble_lanes.h, the bits of uc_full_state with
 * x0, y0 set); an env that cannot be (a non-finite number, a loop that does
 * not close) gets its status and a zero state */
static void assemble_block(const diff_job* j, const uciLanes* lanes, size_t i0, size_t k)
{
  ucBatch* b = j->b;
  const ucModel* ms[BLOCK] = {0}; /* k >= 1, which GCC cannot see through vjp_block */
  const double* ss[BLOCK] = {0};
  double* xs[BLOCK] = {0};
  for (size_t l = 0; l < k; l++) {
    size_t i = i0 + l;
    ms[l] = uci_model_of(b, i);
    ss[l] = j->s + i * UC_NS;
    xs[l] = b->x + i * UC_NX;
    b->t[i] = 0;
  }
  uci_assemble_lanes(lanes, k, ms, ss, xs, b->status + i0);
}

/* worker w's share of the envs, a block at a time (stopped between blocks) */
typedef void (*block_fn)(const diff_job* j, const uciLanes* lanes, size_t i0, size_t k);
static void each_block(const diff_job* j, int w, block_fn fn)
{
  const uciLanes* lanes = uci_lanes();
  size_t n = j->b->n, block = uci_stop_block(j->stop, BLOCK);
  size_t lo = n * (size_t)w / (size_t)j->chunks, hi = n * (size_t)(w + 1) / (size_t)j->chunks;
  for (size_t i0 = lo; i0 < hi && !uci_stopped(j->stop); i0 += block)
    fn(j, lanes, i0, hi - i0 < block ? hi - i0 : block);
}

/* a block's step, W envs at a time, each group assembled and stepped in
 * its lanes (diff_step_group: the 22-states never reach the batch), a last
 * partial group on the narrowest path that holds it, padded with copies of
 * its first env (results to scratch); then the batch step's fall test (step.c) */
static void step_block(const diff_job* j, const uciLanes* lanes, size_t i0, size_t k)
{
  const ucBatch* b = j->b;
  const ucStepSpec* spec = &b->spec;
  const size_t nu = (size_t)b->nu;
  const ucModel* ms[UCI_MAX_LANES];
  const double *ss[UCI_MAX_LANES], *Qs[UCI_MAX_LANES];
  double Q[UCI_MAX_LANES][UC_NQ], pad[UC_NS], *outs[UCI_MAX_LANES];
  int32_t st[UCI_MAX_LANES];
  for (size_t g0 = i0; g0 < i0 + k; g0 += (size_t)lanes->width) {
    int kk = (int)(i0 + k - g0 < (size_t)lanes->width ? i0 + k - g0 : (size_t)lanes->width);
    const uciLanes* path = uci_lanes_for(lanes, kk);
    for (int l = 0; l < path->width; l++) {
      size_t i = g0 + (size_t)(l < kk ? l : 0);
      uc_actuate(spec->actuation, j->u + i * nu, Q[l]);
      ms[l] = uci_model_of(b, i);
      ss[l] = j->s + i * UC_NS;
      Qs[l] = Q[l];
      outs[l] = l < kk ? j->s_next + i * UC_NS : pad;
    }
    if (spec->dt > 0 && spec->substeps >= 1)
      path->diff_step(ms, ss, Qs, spec->dt, spec->substeps, outs, st);
    else
      for (int l = 0; l < kk; l++) st[l] = UC_ERR_ARGUMENT;
    for (int l = 0; l < kk; l++) {
      double* o = outs[l]; /* the 12-state's first 6 rows are the 22-state's (uc_tilted) */
      int32_t code = st[l] == UC_OK && uc_tilted(o, spec->gamma_max, spec->beta_max)
                       ? UC_ERR_FALL : st[l];
      if (code != st[l] || code == UC_ERR_ARGUMENT)
        for (int r = 0; r < UC_NS; r++) o[r] = NAN;
      j->status[g0 + (size_t)l] = code;
    }
  }
}

/* an assembled block's VJP: uci_step_vjp_lanes on its healthy envs (zero
 * cotangents for the failed) */
static void vjp_block(const diff_job* j, const uciLanes* lanes, size_t i0, size_t k)
{
  ucBatch* b = j->b;
  assemble_block(j, lanes, i0, k); /* uci_step_vjp_lanes picks its own groups */
  const size_t nu = (size_t)b->nu;
  const ucModel* ms[BLOCK];
  const double *xs[BLOCK], *us[BLOCK], *gp[BLOCK];
  uciVjpOut out[BLOCK];
  size_t idx[BLOCK];
  int32_t st[BLOCK];
  int g = 0;
  for (size_t l = 0; l < k; l++) {
    size_t i = i0 + l;
    memset(j->gs + i * UC_NS, 0, sizeof(double) * UC_NS);
    memset(j->gu + i * nu, 0, sizeof(double) * nu);
    j->status[i] = b->status[i];
    if (b->status[i] != UC_OK) continue;
    idx[g] = i;
    ms[g] = uci_model_of(b, i);
    xs[g] = b->x + i * UC_NX;
    us[g] = j->u + i * nu;
    gp[g] = j->g + i * UC_NS;
    out[g] = (uciVjpOut){NULL, j->gs + i * UC_NS, j->gu + i * nu};
    g++;
  }
  if (g > 0)
    uci_step_vjp_lanes(g, b->spec.actuation, ms, xs, us, gp, b->spec.dt, b->spec.substeps, out,
                       st);
  for (int q = 0; q < g; q++) j->status[idx[q]] = st[q];
}

static void run_step(void* arg, int w)
{
  each_block(arg, w, step_block);
}

static void run_vjp(void* arg, int w)
{
  each_block(arg, w, vjp_block);
}

ucStatus uc_batch_step_diff(ucBatch* b, const double* s, const double* u, double* s_next,
                            int32_t* status)
{
  if (!b || !b->x || !s || !u || !s_next || !status) return UC_ERR_ARGUMENT;
  uciStop stop;
  diff_job j = {b, s, u, NULL, s_next, NULL, NULL, status, 0, uci_stop_begin(&stop, b->interrupt)};
  /* the batch step's chunking (batch.c: 32 lane groups at least per worker) */
  uci_batch_run(b, 32 * (size_t)uci_lanes()->width, run_step, &j, &j.chunks, &stop);
  return stop.stop ? UC_ERR_INTERRUPTED : UC_OK;
}

ucStatus uc_batch_step_diff_vjp(ucBatch* b, const double* s, const double* u, const double* g,
                                double* gs, double* gu, int32_t* status)
{
  if (!b || !b->x || !s || !u || !g || !gs || !gu || !status) return UC_ERR_ARGUMENT;
  uciStop stop;
  diff_job j = {b, s, u, g, NULL, gs, gu, status, 0, uci_stop_begin(&stop, b->interrupt)};
  size_t group = (size_t)uci_lanes()->width;
  uci_batch_run(b, group > 4 ? group : 4, run_vjp, &j, &j.chunks, &stop);
  return stop.stop ? UC_ERR_INTERRUPTED : UC_OK;
}
