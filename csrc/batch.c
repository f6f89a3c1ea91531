/* batch.c -- the batch loop: many envs stepped together, split over threads,
 * each env with its own status so one failure never touches another. */
#define _POSIX_C_SOURCE 200809L
#include "internal.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

/* below this many envs per worker a thread costs more than it saves */
enum { UC_BATCH_MIN_CHUNK = 32 };

static void* alloc_zero(size_t count, size_t size)
{
  if (count == 0) count = 1;
  return calloc(count, size);
}

static ucStatus assemble_rest(const ucModel* m, double* x)
{
  memset(x, 0, sizeof(double) * UC_NX);
  return uc_assemble(m, 0, 0, 0, 0, 0, 0, 0, x);
}

ucStatus uc_batch_init(ucBatch* b, size_t n, const ucParams* params, size_t nparams,
                       ucActuation act, double dt, int substeps, ucSolver solver, int threads,
                       size_t* bad)
{
  memset(b, 0, sizeof *b);
  if (n == 0 || !params || !(nparams == 1 || nparams == n) || !(dt > 0) || !isfinite(dt) ||
      substeps < 1 || uc_actuation_size(act) == 0 ||
      !(solver == UC_SOLVER_DENSE || solver == UC_SOLVER_KLU) || threads > UC_BATCH_MAX_THREADS)
    return UC_ERR_ARGUMENT;
  if (threads <= 0) {
    long c = sysconf(_SC_NPROCESSORS_ONLN);
    threads = c < 1 ? 1 : (c > UC_BATCH_MAX_THREADS ? UC_BATCH_MAX_THREADS : (int)c);
  }
  b->n = n;
  b->nmodels = nparams;
  b->actuation = act;
  b->nu = uc_actuation_size(act);
  b->dt = dt;
  b->substeps = substeps;
  b->gamma_max = b->beta_max = 1.0;
  b->solver = solver;
  b->threads = b->max_threads = threads;
  b->models = alloc_zero(nparams, sizeof(ucModel));
  b->x = alloc_zero(n * UC_NX, sizeof(double));
  b->t = alloc_zero(n, sizeof(double));
  b->status = alloc_zero(n, sizeof(int32_t));
  b->x_reset = alloc_zero(n * UC_NX, sizeof(double));
  b->u_last = alloc_zero(n * (size_t)b->nu, sizeof(double));
  ucStatus st = UC_OK;
  if (!b->models || !b->x || !b->t || !b->status || !b->x_reset || !b->u_last) {
    st = UC_ERR_ARGUMENT;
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
  if (solver == UC_SOLVER_KLU) {
    /* one symbolic analysis for the batch: every env's KKT has the pattern
     * of env 0's (structural, parameter-independent) */
    b->sparse = uc_sparse_new(&b->models[0], threads);
    if (!b->sparse) {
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
  uc_sparse_free(b->sparse);
  free(b->models);
  free(b->x);
  free(b->t);
  free(b->status);
  free(b->x_reset);
  free(b->u_last);
  memset(b, 0, sizeof *b);
}

/* one env's step; the state is written only on success */
static void step_env(const ucBatch* b, size_t i, int worker, const double* u, const uint8_t* reset)
{
  double* x = b->x + i * UC_NX;
  if (reset && reset[i]) {
    memcpy(x, b->x_reset + i * UC_NX, sizeof(double) * UC_NX);
    b->t[i] = 0;
    b->status[i] = UC_OK;
    return;
  }
  if (b->status[i] != UC_OK) return;
  const ucModel* m = uci_model_of(b, i);
  double* ui = b->u_last + i * (size_t)b->nu;
  ucStatus st = UC_OK;
  if (u) {
    memcpy(ui, u + i * (size_t)b->nu, sizeof(double) * (size_t)b->nu);
  } else {
    st = uc_control(m, b->controller, b->t[i], x, ui);
  }
  double Q[UC_NQ];
  if (st == UC_OK) {
    uc_actuate(b->actuation, ui, Q);
    if (b->solver == UC_SOLVER_KLU)
      st = uc_step_klu(m, b->sparse, worker, x, Q, b->dt, b->substeps);
    else
      st = uc_step(m, x, Q, b->dt, b->substeps);
  }
  if (st != UC_OK) {
    b->status[i] = st;
    return;
  }
  b->t[i] += b->dt;
  if (!(fabs(x[UC_GAMMA]) <= b->gamma_max && fabs(x[UC_BETA]) <= b->beta_max))
    b->status[i] = UC_ERR_FALL;
}

typedef struct {
  const ucBatch* b;
  const double* u;
  const uint8_t* reset;
  int chunks;
} job;

/* worker w's contiguous share; which worker runs an env changes nothing in it */
static void run_chunk(void* arg, int w)
{
  const job* j = arg;
  size_t n = j->b->n, lo = n * (size_t)w / (size_t)j->chunks;
  size_t hi = n * (size_t)(w + 1) / (size_t)j->chunks;
  for (size_t i = lo; i < hi; i++) step_env(j->b, i, w, j->u, j->reset);
}

/* runs fn(arg, w) for the batch's workers w = 0 .. nw-1 (nw for n envs in
 * chunks of at least `chunk`) on its pool, made on first use */
static void run_workers(ucBatch* b, size_t chunk, void (*fn)(void*, int), void* arg, int* chunks)
{
  int nw = b->threads < 1 ? 1 : (b->threads > b->max_threads ? b->max_threads : b->threads);
  size_t by_size = (b->n + chunk - 1) / chunk;
  if ((size_t)nw > by_size) nw = (int)by_size;
  if (nw < 1) nw = 1; /* n = 0: one empty chunk */
  *chunks = nw;
  if (nw > 1 && !uci_pool_usable(b->pool)) b->pool = uci_pool_new(b->max_threads);
  if (nw > 1 && b->pool) {
    uci_pool_run(b->pool, nw, fn, arg);
  } else {
    /* one worker, or no threads to be had: every share on this thread */
    for (int w = 0; w < nw; w++) fn(arg, w);
  }
}

ucStatus uc_batch_step(ucBatch* b, const double* u, const uint8_t* reset)
{
  if (!b || !b->x) return UC_ERR_ARGUMENT;
  if (!u && !b->controller) return UC_ERR_ARGUMENT;
  job j = {b, u, reset, 0};
  run_workers(b, UC_BATCH_MIN_CHUNK, run_chunk, &j, &j.chunks);
  return UC_OK;
}

typedef struct {
  const ucBatch* b;
  const double* u;
  double *x_next, *A, *B, *P;
  int32_t* status;
  int chunks;
} jac_job;

static void run_jacobians(void* arg, int w)
{
  const jac_job* j = arg;
  const ucBatch* b = j->b;
  size_t n = b->n, lo = n * (size_t)w / (size_t)j->chunks;
  size_t hi = n * (size_t)(w + 1) / (size_t)j->chunks, nu = (size_t)b->nu;
  for (size_t i = lo; i < hi; i++)
    j->status[i] = uc_step_jacobians(uci_model_of(b, i), b->actuation, b->x + i * UC_NX,
                                     j->u + i * nu, b->dt, b->substeps,
                                     j->x_next ? j->x_next + i * UC_NX : NULL,
                                     j->A + i * UC_NZ * UC_NZ, j->B + i * UC_NZ * nu,
                                     j->P ? j->P + i * 2 * (UC_NZ + nu) : NULL);
}

ucStatus uc_batch_step_jacobians(ucBatch* b, const double* u, double* x_next, double* A,
                                 double* B, double* P, int32_t* status)
{
  if (!b || !b->x || !u || !A || !B || !status) return UC_ERR_ARGUMENT;
  jac_job j = {b, u, x_next, A, B, P, status, 0};
  /* a Jacobian costs about ten steps: smaller chunks are worth a thread */
  run_workers(b, (UC_BATCH_MIN_CHUNK + 7) / 8, run_jacobians, &j, &j.chunks);
  return UC_OK;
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

ucStatus uc_batch_assemble(const ucBatch* b, const int64_t* idx, size_t k, const double* f,
                           double* x, size_t* bad)
{
  if (!b || !b->x || (k && (!f || !x))) return UC_ERR_ARGUMENT;
  for (size_t j = 0; j < k; j++)
    if (idx && (idx[j] < 0 || (size_t)idx[j] >= b->n)) return UC_ERR_ARGUMENT;
  for (size_t j = 0; j < k; j++) {
    const ucModel* m = uci_model_of(b, idx ? (size_t)idx[j] : j);
    const double* fj = f + 10 * j;
    double* xj = x + UC_NX * j;
    memset(xj, 0, sizeof(double) * UC_NX);
    ucStatus st = uc_assemble(m, fj[0], fj[3], fj[1], fj[2], fj[4], 0, 0, xj);
    if (st == UC_OK) {
      static const int free_idx[UC_NFREE] = {UC_PSI, UC_ALPHA, UC_GAMMA, UC_BETA, UC_ETA};
      for (int r = 0; r < UC_NFREE; r++) xj[UC_NQ + free_idx[r]] = fj[5 + r];
      st = uc_complete_velocity(m, xj, xj + UC_NQ);
    }
    if (st != UC_OK) {
      if (bad) *bad = j;
      return st;
    }
  }
  return UC_OK;
}
