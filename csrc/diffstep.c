/* diffstep.c -- the differentiable step on the 12-state s = (x0, y0, z) of n
 * envs, for the PyTorch and JAX faces (unicycle/_diffstep.py, the FFI
 * handlers): each env's 22-state assembled from s (uc_batch_assemble: the
 * knees closed in front, the dependent rates completed), then the batch step
 * or the batch VJP, all on the batch's worker threads. The batch is the
 * workspace: its states, times and statuses are overwritten. */
#include "internal.h"

#include <math.h>
#include <string.h>

typedef struct {
  ucBatch* b;
  const double* s;
  int32_t* status;
  int chunks;
} asm_job;

/* worker w's share: envs lo..hi assembled into b->x, a block at a time
 * through uc_batch_assemble; an env that cannot be (a non-finite number, a
 * loop that does not close) gets its status and a zero state, frozen */
static void run_assemble(void* arg, int w)
{
  enum { BLOCK = 64 };
  const asm_job* j = arg;
  ucBatch* b = j->b;
  size_t n = b->n, lo = n * (size_t)w / (size_t)j->chunks;
  size_t hi = n * (size_t)(w + 1) / (size_t)j->chunks;
  int64_t idx[BLOCK];
  double f[BLOCK * 10];
  for (size_t i0 = lo; i0 < hi; i0 += BLOCK) {
    size_t k = hi - i0 < BLOCK ? hi - i0 : BLOCK, done = 0;
    for (size_t l = 0; l < k; l++) {
      idx[l] = (int64_t)(i0 + l);
      memcpy(f + 10 * l, j->s + (i0 + l) * UC_NS + 2, sizeof(double) * 10);
    }
    while (done < k) {
      size_t bad = 0;
      double* x = b->x + (i0 + done) * UC_NX;
      ucStatus st = uc_batch_assemble(b, idx + done, k - done, f + 10 * done, x, &bad);
      size_t end = st == UC_OK ? k : done + bad;
      for (size_t l = done; l < end; l++) {
        size_t i = i0 + l;
        double* xi = b->x + i * UC_NX;
        xi[UC_X0] = j->s[i * UC_NS];
        xi[UC_Y0] = j->s[i * UC_NS + 1];
        b->status[i] = ucu_all_finite(xi, UC_NX) ? UC_OK : UC_ERR_NONFINITE;
        b->t[i] = 0;
      }
      if (st == UC_OK) break;
      size_t i = i0 + end; /* the env that failed */
      memset(b->x + i * UC_NX, 0, sizeof(double) * UC_NX);
      b->status[i] = st == UC_ERR_ARGUMENT ? UC_ERR_ASSEMBLY : st;
      b->t[i] = 0;
      done = end + 1;
    }
    for (size_t l = 0; l < k; l++) j->status[i0 + l] = b->status[i0 + l];
  }
}

static ucStatus assemble_all(ucBatch* b, const double* s, int32_t* status)
{
  asm_job j = {b, s, status, 0};
  uci_batch_run(b, 256, run_assemble, &j, &j.chunks);
  return UC_OK;
}

/* the 12-state of the stepped envs lo..hi (uci_batch_step_then's after) */
typedef struct {
  const ucBatch* b;
  double* s_next;
} sel_ctx;

static void select_after(void* arg, size_t lo, size_t hi)
{
  static const int ROW[UC_NS] = {
    UC_X0,          UC_Y0,           UC_PSI,          UC_ALPHA,         UC_GAMMA, UC_BETA,
    UC_ETA,         UC_NQ + UC_PSI,  UC_NQ + UC_ALPHA, UC_NQ + UC_GAMMA, UC_NQ + UC_BETA,
    UC_NQ + UC_ETA,
  };
  const sel_ctx* c = arg;
  for (size_t i = lo; i < hi; i++) {
    const double* x = c->b->x + i * UC_NX;
    double* o = c->s_next + i * UC_NS;
    if (c->b->status[i] == UC_OK)
      for (int r = 0; r < UC_NS; r++) o[r] = x[ROW[r]];
    else
      for (int r = 0; r < UC_NS; r++) o[r] = NAN;
  }
}

ucStatus uc_batch_step_diff(ucBatch* b, const double* s, const double* u, double* s_next,
                            int32_t* status)
{
  if (!b || !b->x || !s || !u || !s_next || !status) return UC_ERR_ARGUMENT;
  assemble_all(b, s, status);
  sel_ctx c = {b, s_next};
  ucStatus st = uci_batch_step_then(b, u, NULL, select_after, &c);
  if (st != UC_OK) return st;
  for (size_t i = 0; i < b->n; i++) status[i] = b->status[i];
  return UC_OK;
}

ucStatus uc_batch_step_diff_vjp(ucBatch* b, const double* s, const double* u, const double* g,
                                double* gs, double* gu, int32_t* status)
{
  if (!b || !b->x || !s || !u || !g || !gs || !gu || !status) return UC_ERR_ARGUMENT;
  assemble_all(b, s, status);
  int32_t* sv = b->status; /* the assembly's statuses are in status: the VJP's go here */
  ucStatus st = uc_batch_step_vjp(b, u, g, NULL, gs, gu, sv);
  if (st != UC_OK) return st;
  for (size_t i = 0; i < b->n; i++)
    if (status[i] == UC_OK) status[i] = sv[i];
  return UC_OK;
}
