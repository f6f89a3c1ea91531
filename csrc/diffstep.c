/* diffstep.c -- the differentiable step on the 12-state s = (x0, y0, z) of n
 * envs, for the PyTorch and JAX faces (unicycle/_diffstep.py, the FFI
 * handlers): each env's 22-state assembled from s (lanes/assemble.inl, in
 * lanes: the knees closed in front, the dependent rates completed), then the step
 * (the batch step's lanes, fused with the assembly: diff_step_group) or the
 * VJP (uci_step_vjp_lanes, from states assembled into the batch), a block of
 * envs at a time on each of the batch's workers, so one wake-up of the pool
 * does it all (a second one costs a scheduling slice on a busy machine). The
 * VJP's workspace is the batch: its states, times and statuses are
 * overwritten; the forward touches none of them. */
#include "groups.h"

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
  double* gp; /* the parameters' cotangents, NULL when not wanted */
  int chunks;
  uciStop* stop; /* ucBatch.interrupt's, looked at between blocks */
} diff_job;

/* envs i0 .. i0 + k - 1 assembled into b->x from their 12-states, the
 * path's width at a time (lanes/assemble.inl, the bits of uc_full_state with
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
  size_t lo, hi, block = uci_stop_block(j->stop, BLOCK);
  uci_share(j->b->n, w, j->chunks, &lo, &hi);
  for (size_t i0 = lo; i0 < hi && !uci_stopped(j->stop); i0 += block)
    fn(j, lanes, i0, hi - i0 < block ? hi - i0 : block);
}

/* a block's envs and the group being packed (step_block) */
typedef struct {
  const diff_job* j;
  size_t i0;
  const ucModel* mp[UCI_MAX_LANES];
  const double *sp[UCI_MAX_LANES], *Qp[UCI_MAX_LANES];
  double Q[UCI_MAX_LANES][UC_NQ], pad[UC_NS], *op[UCI_MAX_LANES];
} step_groups;

static int32_t step_pack(void* ctx, size_t l0, int l, int pad)
{
  step_groups* c = ctx;
  const ucBatch* b = c->j->b;
  size_t i = c->i0 + l0;
  uc_actuate(b->spec.actuation, c->j->u + i * (size_t)b->nu, c->Q[l]);
  c->mp[l] = uci_model_of(b, i);
  c->sp[l] = c->j->s + i * UC_NS;
  c->Qp[l] = c->Q[l];
  c->op[l] = pad ? c->pad : c->j->s_next + i * UC_NS;
  return UC_OK;
}

static void step_run(void* ctx, const uciLanes* p, int32_t* st)
{
  step_groups* c = ctx;
  const ucStepSpec* spec = &c->j->b->spec;
  p->diff_step(c->mp, c->sp, c->Qp, spec->dt, spec->substeps, c->op, st);
}

/* a block's step, each group assembled and stepped in its lanes
 * (diff_step_group: the 22-states never reach the batch); then the batch
 * step's fall test (step.c), a failed env's row NaN */
static void step_block(const diff_job* j, const uciLanes* lanes, size_t i0, size_t k)
{
  const ucStepSpec* spec = &j->b->spec;
  int32_t* st = j->status + i0;
  if (spec->dt > 0 && spec->substeps >= 1) {
    step_groups c; /* the lane arrays are the packer's to fill */
    c.j = j, c.i0 = i0;
    uci_groups(lanes, k, step_pack, step_run, &c, st);
  } else {
    for (size_t l = 0; l < k; l++) st[l] = UC_ERR_ARGUMENT;
  }
  for (size_t l = 0; l < k; l++) {
    double* o = j->s_next + (i0 + l) * UC_NS; /* the 12-state's first 6 rows are the 22-state's */
    int32_t code = uci_fall_status(spec, o, st[l]);
    if (code != st[l] || code == UC_ERR_ARGUMENT)
      for (int r = 0; r < UC_NS; r++) o[r] = NAN;
    st[l] = code;
  }
}

/* an assembled block's VJP: uci_step_vjp_lanes on the envs the assembly
 * left healthy, then the forward's fall test on their end states, so that an
 * env's status is the forward's (or the VJP's own: a non-finite cotangent);
 * a failed env's rows by uci_vjp_failed_rows */
static void vjp_block(const diff_job* j, const uciLanes* lanes, size_t i0, size_t k)
{
  ucBatch* b = j->b;
  assemble_block(j, lanes, i0, k); /* uci_step_vjp_lanes picks its own groups */
  const size_t nu = (size_t)b->nu;
  const ucModel* ms[BLOCK];
  const double *xs[BLOCK], *us[BLOCK], *gp[BLOCK];
  double xn[BLOCK][UC_NX];
  uciVjpOut out[BLOCK];
  size_t idx[BLOCK];
  int32_t st[BLOCK];
  int g = 0;
  for (size_t l = 0; l < k; l++) {
    size_t i = i0 + l;
    j->status[i] = b->status[i];
    if (b->status[i] != UC_OK) continue;
    idx[g] = i;
    ms[g] = uci_model_of(b, i);
    xs[g] = b->x + i * UC_NX;
    us[g] = j->u + i * nu;
    gp[g] = j->g + i * UC_NS;
    out[g] = (uciVjpOut){xn[g], j->gs + i * UC_NS, j->gu + i * nu,
                         j->gp ? j->gp + i * UC_NPARAM : NULL};
    g++;
  }
  if (g > 0)
    uci_step_vjp_lanes(g, b->spec.actuation, ms, xs, us, gp, b->spec.dt, b->spec.substeps, out,
                       st);
  for (int q = 0; q < g; q++) j->status[idx[q]] = uci_fall_status(&b->spec, xn[q], st[q]);
  for (size_t l = 0; l < k; l++) {
    size_t i = i0 + l;
    if (j->status[i] != UC_OK)
      uci_vjp_failed_rows(j->g + i * UC_NS, (int)nu, j->gs + i * UC_NS, j->gu + i * nu,
                          j->gp ? j->gp + i * UC_NPARAM : NULL);
  }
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
  diff_job j = {b, s, u, NULL, s_next, NULL, NULL, status, NULL, 0,
                uci_stop_begin(&stop, b->interrupt)};
  uci_batch_run(b, uci_batch_min_chunk(b, 0), run_step, &j, &j.chunks, &stop);
  return stop.stop ? UC_ERR_INTERRUPTED : UC_OK;
}

ucStatus uc_batch_step_diff_vjp(ucBatch* b, const double* s, const double* u, const double* g,
                                double* gs, double* gu, int32_t* status)
{
  return uc_batch_step_diff_vjp_params(b, s, u, g, gs, gu, NULL, status);
}

ucStatus uc_batch_step_diff_vjp_params(ucBatch* b, const double* s, const double* u,
                                       const double* g, double* gs, double* gu, double* gp,
                                       int32_t* status)
{
  if (!b || !b->x || !s || !u || !g || !gs || !gu || !status) return UC_ERR_ARGUMENT;
  uciStop stop;
  diff_job j = {b, s, u, g, NULL, gs, gu, status, gp, 0, uci_stop_begin(&stop, b->interrupt)};
  uci_batch_run(b, uci_batch_min_chunk(b, 1), run_vjp, &j, &j.chunks, &stop);
  return stop.stop ? UC_ERR_INTERRUPTED : UC_OK;
}
