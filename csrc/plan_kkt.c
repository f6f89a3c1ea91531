/* plan_kkt.c -- the Newton step of the trajectory optimizer: the
 * whole-horizon KKT system, assembled sparse and factored by SuiteSparse
 * (LDL or KLU, symbolic analysis once), or the Riccati recursion of the
 * same equality-constrained QP.
 *
 * Unknowns per stage k = 0..N-1, in this order (block base b_k = k (nu+20)):
 * du_k (nu), dz_{k+1} (10), lam_k (10); dz_0 = 0 (the current state). With
 * Hessian diagonals hz, hu and gradients gz, gu the system is
 *   hu du_k + gu_k - B_k^T lam_k = 0
 *   hz dz_{k+1} + gz_{k+1} + lam_k - A_{k+1}^T lam_{k+1} = 0
 *   dz_{k+1} - A_k dz_k - B_k du_k = f_k - z_{k+1}.
 * LDL (no pivoting) factors it in the Riccati order, backwards in time:
 * every pivot is then definite (the primal ones positive, each lam_k's
 * Schur complement negative) and the fill is a band: O(N) work. */
#define _POSIX_C_SOURCE 200809L
#include "internal.h"

#include <errno.h>
#include <klu.h>
#include <ldl.h>
#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

/* the Newton step's accuracy (every solver): a componentwise backward error above
 * UC_PLAN_REFINE_FROM gets up to UC_PLAN_REFINE_STEPS steps of iterative refinement
 * (LDL, KLU), and one still above UC_PLAN_KKT_TOL is a failed solve (UC_ERR_SOLVE,
 * d->report.kkt_error says by how much). KLU refactors with the old pivots while its
 * reciprocal condition estimate stays above UC_PLAN_KLU_RCOND, and a fresh
 * factorization below UC_PLAN_KLU_RCOND_MIN is singular. */
#define UC_PLAN_KKT_TOL 1e-8
#define UC_PLAN_REFINE_FROM 1e-13
#define UC_PLAN_REFINE_STEPS 3
#define UC_PLAN_KLU_RCOND 1e-13
#define UC_PLAN_KLU_RCOND_MIN 1e-300
/* an interruptible solve of at least this many stages factors on a helper thread
 * (factor_interruptibly): one SuiteSparse call, about 20-35 us a stage (LDL, KLU), would
 * otherwise hold Ctrl-C for up to a second at MAX_STEPS; below it the factorization takes
 * milliseconds and a thread's creation (tens of us) is not worth it */
#define UC_PLAN_BACKGROUND_FROM 1000
/* the Riccati recursion polls its ucInterrupt every this many stages */
#define UC_PLAN_RICCATI_POLL 16

struct ucPlanKKT {
  int n, nnz;
  int *Ap, *Ai;
  double *Ax, *x;
  double *b, *r, *w; /* the right-hand side, the residual b - K x, |K| |x| + |b| */
  /* LDL */
  int *Lp, *Parent, *Lnz, *Flag, *Pattern, *Li, *P, *Pinv;
  double *Lx, *D, *Y;
  /* KLU */
  klu_common common;
  klu_symbolic* sym;
  klu_numeric* num;
  /* the sparse Newton step running on a helper thread (sparse_step_interruptibly): while
   * `live` it owns this workspace's values, factors, x, b, r, w (the symbolic analyses
   * and the pattern it only reads) and reads d's stage blocks; uci_plan_kkt_join ends it */
  struct {
    pthread_t tid;
    pthread_mutex_t mu;
    pthread_cond_t cv;
    pid_t pid; /* the process that started it: a child forked since has no such thread */
    const ucPlan* d;
    int live, done, klu;
    ucStatus status;
    double err;
  } bg;
};

static int block(int nu, int k) { return k * (nu + 2 * UC_NZ); }

/* uc_plan_kkt_export's work (the helper thread's too: it reads d's stage blocks, which
 * every writer of them joins it before writing) */
static int export(const ucPlan* d, int* Ap, int* Ai, double* Ax, double* rhs)
{
  const int N = d->N, nu = d->nu;
  int nz = 0, col = 0;
#define ENTRY(row, val)             \
  do {                              \
    if (Ai) Ai[nz] = (row);         \
    if (Ax) Ax[nz] = (val);         \
    nz++;                           \
  } while (0)
  for (int k = 0; k < N; k++) {
    const int b = block(nu, k), bl = b + nu + UC_NZ;
    const double *A = d->A + (size_t)k * UCI_NZZ, *B = d->B + (size_t)k * UC_NZ * nu;
    /* du_k */
    for (int j = 0; j < nu; j++, col++) {
      if (Ap) Ap[col] = nz;
      ENTRY(b + j, d->hu[k * nu + j]);
      for (int i = 0; i < UC_NZ; i++) ENTRY(bl + i, -B[i * nu + j]);
      if (rhs) rhs[b + j] = -d->gu[k * nu + j];
    }
    /* dz_{k+1} */
    for (int j = 0; j < UC_NZ; j++, col++) {
      if (Ap) Ap[col] = nz;
      ENTRY(b + nu + j, d->hz[(k + 1) * UC_NZ + j]);
      ENTRY(bl + j, 1.0);
      if (k + 1 < N) {
        const double* A1 = d->A + (size_t)(k + 1) * UCI_NZZ;
        for (int i = 0; i < UC_NZ; i++) ENTRY(block(nu, k + 1) + nu + UC_NZ + i, -A1[i * 10 + j]);
      }
      if (rhs) rhs[b + nu + j] = -d->gz[(k + 1) * UC_NZ + j];
    }
    /* lam_k */
    for (int i = 0; i < UC_NZ; i++, col++) {
      if (Ap) Ap[col] = nz;
      if (k > 0)
        for (int j = 0; j < UC_NZ; j++) ENTRY(block(nu, k - 1) + nu + j, -A[i * 10 + j]);
      for (int j = 0; j < nu; j++) ENTRY(b + j, -B[i * nu + j]);
      ENTRY(b + nu + i, 1.0);
      ENTRY(bl + i, 0.0);
      if (rhs) rhs[bl + i] = d->f[k * UC_NZ + i] - d->z[(k + 1) * UC_NZ + i];
    }
  }
  if (Ap) Ap[col] = nz;
#undef ENTRY
  return nz;
}

int uc_plan_kkt_export(const ucPlanProblem* p, ucPlan* d, int* Ap, int* Ai, double* Ax,
                       double* rhs)
{
  (void)p;
  uci_plan_kkt_join(d->kkt); /* as every entry point */
  return export(d, Ap, Ai, Ax, rhs);
}

static void kkt_free(ucPlanKKT* s)
{
  if (!s) return;
  uci_plan_kkt_join(s);
  free(s->Ap), free(s->Ai), free(s->Ax), free(s->x), free(s->b), free(s->r), free(s->w);
  free(s->Lp), free(s->Parent), free(s->Lnz), free(s->Flag), free(s->Pattern), free(s->Li);
  free(s->P), free(s->Pinv);
  free(s->Lx), free(s->D), free(s->Y);
  if (s->num) klu_free_numeric(&s->num, &s->common);
  if (s->sym) klu_free_symbolic(&s->sym, &s->common);
  free(s);
}

/* the KKT pattern (values do not matter for it) and both symbolic analyses */
static ucPlanKKT* kkt_new(const ucPlanProblem* p, ucPlan* d)
{
  (void)p; /* the pattern is d's (its N and nu) */
  ucPlanKKT* s = calloc(1, sizeof *s);
  if (!s) return NULL;
  const int n = d->nkkt, nnz = export(d, NULL, NULL, NULL, NULL);
  s->n = n, s->nnz = nnz;
  s->Ap = malloc(sizeof(int) * (size_t)(n + 1));
  s->Ai = malloc(sizeof(int) * (size_t)nnz);
  s->Ax = calloc((size_t)nnz, sizeof(double));
  s->x = malloc(sizeof(double) * (size_t)n);
  s->b = malloc(sizeof(double) * (size_t)n);
  s->r = malloc(sizeof(double) * (size_t)n);
  s->w = malloc(sizeof(double) * (size_t)n);
  s->Lp = malloc(sizeof(int) * (size_t)(n + 1));
  s->Parent = malloc(sizeof(int) * (size_t)n);
  s->Lnz = malloc(sizeof(int) * (size_t)n);
  s->Flag = malloc(sizeof(int) * (size_t)n);
  s->Pattern = malloc(sizeof(int) * (size_t)n);
  s->P = malloc(sizeof(int) * (size_t)n);
  s->Pinv = malloc(sizeof(int) * (size_t)n);
  s->D = malloc(sizeof(double) * (size_t)n);
  s->Y = malloc(sizeof(double) * (size_t)n);
  if (!s->Ap || !s->Ai || !s->Ax || !s->x || !s->b || !s->r || !s->w || !s->Lp || !s->Parent || !s->Lnz || !s->Flag ||
      !s->Pattern || !s->D || !s->Y || !s->P || !s->Pinv) {
    kkt_free(s);
    return NULL;
  }
  export(d, s->Ap, s->Ai, NULL, NULL);
  /* elimination backwards in time, stage by stage dz_{k+1}, lam_k, du_k:
   * the order of the Riccati recursion, whose pivots are the definite
   * blocks of the cost-to-go */
  const int nu = d->nu, nb = nu + 2 * UC_NZ;
  int c = 0;
  for (int k = d->N - 1; k >= 0; k--) {
    for (int i = 0; i < UC_NZ; i++) s->P[c++] = k * nb + nu + i;
    for (int i = 0; i < UC_NZ; i++) s->P[c++] = k * nb + nu + UC_NZ + i;
    for (int i = 0; i < nu; i++) s->P[c++] = k * nb + i;
  }
  ldl_symbolic(n, s->Ap, s->Ai, s->Lp, s->Parent, s->Lnz, s->Flag, s->P, s->Pinv);
  int lnz = s->Lp[n];
  s->Li = malloc(sizeof(int) * (size_t)(lnz > 0 ? lnz : 1));
  s->Lx = malloc(sizeof(double) * (size_t)(lnz > 0 ? lnz : 1));
  klu_defaults(&s->common);
  s->sym = klu_analyze(n, s->Ap, s->Ai, &s->common);
  if (!s->Li || !s->Lx || !s->sym) {
    kkt_free(s);
    return NULL;
  }
  return s;
}

ucPlanKKT* uci_plan_kkt_new(const ucPlanProblem* p, ucPlan* d) { return kkt_new(p, d); }
void uci_plan_kkt_free(ucPlanKKT* s) { kkt_free(s); }

/* the solution vector back into dz, du, dlam */
static void scatter(ucPlan* d, const double* x)
{
  const int nu = d->nu;
  memset(d->dz, 0, sizeof(double) * UC_NZ);
  for (int k = 0; k < d->N; k++) {
    const int b = block(nu, k);
    memcpy(d->du + k * nu, x + b, sizeof(double) * (size_t)nu);
    memcpy(d->dz + (k + 1) * UC_NZ, x + b + nu, sizeof(double) * UC_NZ);
    memcpy(d->dlam + k * UC_NZ, x + b + nu + UC_NZ, sizeof(double) * UC_NZ);
  }
}

/* the componentwise backward error of x as a solution of K x = b (Oettli-Prager):
 * max_i |b - K x|_i / (|K| |x| + |b|)_i, the smallest relative change of K's
 * entries and b's that makes x exact; s->r gets b - K x. A row whose
 * denominator is 0 counts 0 if its residual is, else inf; NaN counts inf. */
static double backward_error(ucPlanKKT* s, const double* x)
{
  const int n = s->n;
  memcpy(s->r, s->b, sizeof(double) * (size_t)n);
  for (int i = 0; i < n; i++) s->w[i] = fabs(s->b[i]);
  for (int j = 0; j < n; j++)
    for (int p = s->Ap[j]; p < s->Ap[j + 1]; p++) {
      s->r[s->Ai[p]] -= s->Ax[p] * x[j];
      s->w[s->Ai[p]] += fabs(s->Ax[p] * x[j]);
    }
  double e = 0;
  for (int i = 0; i < n; i++) {
    double ri = fabs(s->r[i]), ei = s->w[i] > 0 ? ri / s->w[i] : (ri == 0 ? 0 : INFINITY);
    if (!(ei <= e)) e = isnan(ei) ? INFINITY : ei;
  }
  return e;
}

/* y <- K^-1 y through the LDL factors (in the elimination order P) */
static void ldl_apply(ucPlanKKT* s, double* y)
{
  const int n = s->n;
  double* t = s->Y; /* free after ldl_numeric */
  for (int i = 0; i < n; i++) t[i] = y[s->P[i]];
  ldl_lsolve(n, t, s->Lp, s->Li, s->Lx);
  ldl_dsolve(n, t, s->D);
  ldl_ltsolve(n, t, s->Lp, s->Li, s->Lx);
  for (int i = 0; i < n; i++) y[s->P[i]] = t[i];
}

/* s->x (the right-hand side on entry) <- K^-1 x by the factors, checked: the
 * backward error of the result, after up to UC_PLAN_REFINE_STEPS steps of
 * iterative refinement when it exceeds UC_PLAN_REFINE_FROM, into *err;
 * UC_ERR_SOLVE when it stays above UC_PLAN_KKT_TOL (or is not finite): a
 * singular or too ill-conditioned Newton system is a failure, not a step. */
static ucStatus checked_solve(ucPlanKKT* s, int klu, double* err)
{
  const int n = s->n;
  memcpy(s->b, s->x, sizeof(double) * (size_t)n);
  if (klu) {
    if (!klu_solve(s->sym, s->num, n, 1, s->x, &s->common)) return UC_ERR_SOLVE;
  } else {
    ldl_apply(s, s->x);
  }
  double e = backward_error(s, s->x);
  for (int it = 0; it < UC_PLAN_REFINE_STEPS && e > UC_PLAN_REFINE_FROM; it++) {
    if (klu) {
      if (!klu_solve(s->sym, s->num, n, 1, s->r, &s->common)) break;
    } else {
      ldl_apply(s, s->r);
    }
    for (int i = 0; i < n; i++) s->x[i] += s->r[i];
    e = backward_error(s, s->x);
  }
  *err = e;
  return e <= UC_PLAN_KKT_TOL && ucu_all_finite(s->x, n) ? UC_OK : UC_ERR_SOLVE;
}

/* the numeric factorization of s->Ax: LDL, or KLU (the first one chooses the pivots,
 * later ones reuse them unless the reciprocal condition estimate says they went bad) */
static ucStatus factor(ucPlanKKT* s, int klu)
{
  if (!klu)
    return ldl_numeric(s->n, s->Ap, s->Ai, s->Ax, s->Lp, s->Parent, s->Lnz, s->Li, s->Lx, s->D,
                       s->Y, s->Pattern, s->Flag, s->P, s->Pinv) == s->n
               ? UC_OK
               : UC_ERR_SOLVE;
  int ok = 0;
  if (s->num) {
    ok = klu_refactor(s->Ap, s->Ai, s->Ax, s->sym, s->num, &s->common);
    if (ok) ok = klu_rcond(s->sym, s->num, &s->common) && s->common.rcond > UC_PLAN_KLU_RCOND;
  }
  if (!ok) {
    if (s->num) klu_free_numeric(&s->num, &s->common);
    s->num = klu_factor(s->Ap, s->Ai, s->Ax, s->sym, &s->common);
    if (!s->num) return UC_ERR_SOLVE;
    /* fresh pivots and still no condition to speak of: numerically singular (KLU
     * factors a singular matrix without complaint, with a zero or tiny pivot) */
    if (!klu_rcond(s->sym, s->num, &s->common) || !(s->common.rcond > UC_PLAN_KLU_RCOND_MIN))
      return UC_ERR_SOLVE;
  }
  return UC_OK;
}

/* the sparse Newton step up to its solution s->x: the KKT values of d's linearization,
 * the factorization, the checked solve (its backward error into *err, inf before).
 * It touches only s and reads d's stage blocks: the helper thread's share. */
static ucStatus sparse_step(ucPlanKKT* s, const ucPlan* d, int klu, double* err)
{
  *err = INFINITY;
  export(d, NULL, NULL, s->Ax, s->x);
  ucStatus st = factor(s, klu);
  return st == UC_OK ? checked_solve(s, klu, err) : st;
}

/* The helper threads of all plans, counted: fork() waits until none runs (pthread_atfork),
 * so a child never holds a half-made step -- a child has none of its parent's threads, and
 * a KLU numeric object half built by one could be neither used nor freed. The wait is at
 * most the rest of one Newton step. */
static pthread_mutex_t bg_mu = PTHREAD_MUTEX_INITIALIZER;
static pthread_cond_t bg_idle = PTHREAD_COND_INITIALIZER;
static int bg_running;
static pthread_once_t bg_once = PTHREAD_ONCE_INIT;
static void bg_prepare(void)
{
  pthread_mutex_lock(&bg_mu);
  while (bg_running > 0) pthread_cond_wait(&bg_idle, &bg_mu);
}
static void bg_release(void) { pthread_mutex_unlock(&bg_mu); }
static void bg_register(void) { pthread_atfork(bg_prepare, bg_release, bg_release); }

static void* sparse_step_thread(void* arg)
{
  ucPlanKKT* s = arg;
  double err;
  ucStatus st = sparse_step(s, s->bg.d, s->bg.klu, &err);
  pthread_mutex_lock(&s->bg.mu);
  s->bg.status = st, s->bg.err = err, s->bg.done = 1;
  pthread_cond_signal(&s->bg.cv);
  pthread_mutex_unlock(&s->bg.mu);
  /* last: from here on the thread touches nothing of s, and a fork may proceed */
  pthread_mutex_lock(&bg_mu);
  if (--bg_running == 0) pthread_cond_broadcast(&bg_idle);
  pthread_mutex_unlock(&bg_mu);
  return NULL;
}

int uci_plan_kkt_busy(const ucPlanKKT* s) { return s && s->bg.live; }

void uci_plan_kkt_forget(ucPlanKKT* s)
{
  if (!s) return;
  uci_plan_kkt_join(s);
  if (s->num) klu_free_numeric(&s->num, &s->common);
}

void uci_plan_kkt_join(ucPlanKKT* s)
{
  if (!s || !s->bg.live) return;
  s->bg.live = 0;
  /* in a child forked since, the thread is not there to join, but it had finished (the fork
   * waited for it, bg_prepare): its step is whole, its mutex free */
  if (s->bg.pid == getpid()) pthread_join(s->bg.tid, NULL);
  pthread_cond_destroy(&s->bg.cv);
  pthread_mutex_destroy(&s->bg.mu);
}

/* sparse_step(s, d, klu, err), heard by the ucInterrupt of stop: for a large horizon (N >=
 * UC_PLAN_BACKGROUND_FROM stages) it runs on a helper thread while this one waits in slices
 * of UC_INTERRUPT_PERIOD_MS and polls. Interrupted, it returns UC_ERR_INTERRUPTED at once
 * and leaves the thread running (s->bg.live): every later entry point first joins it
 * (uci_plan_kkt_join), so nothing reads or frees what the thread still uses, and nothing
 * writes what it reads. Without a poll, for a small horizon, or when no thread can be had,
 * it runs here. The same code either way: the same bits. */
static ucStatus sparse_step_interruptibly(ucPlanKKT* s, const ucPlan* d, int klu, uciStop* stop,
                                          double* err)
{
  if (!stop || !stop->in || d->N < UC_PLAN_BACKGROUND_FROM) return sparse_step(s, d, klu, err);
  if (pthread_mutex_init(&s->bg.mu, NULL)) return sparse_step(s, d, klu, err);
  if (pthread_cond_init(&s->bg.cv, NULL)) {
    pthread_mutex_destroy(&s->bg.mu);
    return sparse_step(s, d, klu, err);
  }
  s->bg.d = d, s->bg.klu = klu, s->bg.done = 0, s->bg.status = UC_ERR_SOLVE;
  s->bg.err = INFINITY, s->bg.pid = getpid();
  pthread_once(&bg_once, bg_register);
  pthread_mutex_lock(&bg_mu); /* not while a fork is under way (bg_prepare holds it) */
  int failed = pthread_create(&s->bg.tid, NULL, sparse_step_thread, s);
  if (!failed) bg_running++;
  pthread_mutex_unlock(&bg_mu);
  if (failed) {
    pthread_cond_destroy(&s->bg.cv);
    pthread_mutex_destroy(&s->bg.mu);
    return sparse_step(s, d, klu, err);
  }
  s->bg.live = 1;
  /* one poll at once, whatever the period (a Ctrl-C during the linearization is seen before
   * the wait), so that a step shorter than one period is interruptible inside too */
  stop->next_ns = 0;
  if (uci_stopped(stop)) return UC_ERR_INTERRUPTED; /* the thread finishes alone */
  pthread_mutex_lock(&s->bg.mu);
  while (!s->bg.done) {
    struct timespec until;
    clock_gettime(CLOCK_REALTIME, &until);
    long long ns = until.tv_nsec + UC_INTERRUPT_PERIOD_MS * 1000000LL;
    until.tv_sec += (time_t)(ns / 1000000000LL), until.tv_nsec = (long)(ns % 1000000000LL);
    if (pthread_cond_timedwait(&s->bg.cv, &s->bg.mu, &until) == ETIMEDOUT && !s->bg.done) {
      pthread_mutex_unlock(&s->bg.mu);
      if (uci_stopped(stop)) return UC_ERR_INTERRUPTED; /* the thread finishes alone */
      pthread_mutex_lock(&s->bg.mu);
    }
  }
  pthread_mutex_unlock(&s->bg.mu);
  uci_plan_kkt_join(s);
  *err = s->bg.err;
  return s->bg.status;
}

/* LDL or KLU: the step into d's dz, du, dlam only when it passed its check (an interrupted
 * one, still computing, writes nothing of d) */
static ucStatus solve_sparse(ucPlan* d, int klu, uciStop* stop)
{
  d->report.kkt_error = INFINITY;
  double err = INFINITY;
  ucStatus st = sparse_step_interruptibly(d->kkt, d, klu, stop, &err);
  if (st == UC_ERR_INTERRUPTED) return st;
  d->report.kkt_error = err;
  if (st == UC_OK) scatter(d, d->kkt->x);
  return st;
}

/* one row of the backward error: |residual| / (|K| |x| + |b|), 0/0 = 0, NaN = inf */
static double row_error(double r, double w)
{
  double e = w > 0 ? fabs(r) / w : (r == 0 ? 0 : INFINITY);
  return isnan(e) ? INFINITY : e;
}

/* the backward error of the Riccati step (dz, du, dlam) in the KKT system of the
 * header comment, row by row as K's stage blocks hold it (the matrix not formed) */
static double riccati_backward_error(const ucPlan* d)
{
  const int N = d->N, nu = d->nu;
  double e = 0;
  for (int k = 0; k < N; k++) {
    const double *A = d->A + (size_t)k * 100, *B = d->B + (size_t)k * UC_NZ * nu;
    const double *lam = d->dlam + k * UC_NZ, *du = d->du + k * nu;
    const double *dz0 = d->dz + k * UC_NZ, *dz1 = dz0 + UC_NZ;
    /* du_k: hu du + gu - B^T lam = 0 */
    for (int j = 0; j < nu; j++) {
      double b = -d->gu[k * nu + j], v = d->hu[k * nu + j] * du[j], r = b - v, w = fabs(b) + fabs(v);
      for (int i = 0; i < UC_NZ; i++) r += B[i * nu + j] * lam[i], w += fabs(B[i * nu + j] * lam[i]);
      e = fmax(e, row_error(r, w));
    }
    /* dz_{k+1}: hz dz + gz + lam_k - A_{k+1}^T lam_{k+1} = 0 */
    for (int j = 0; j < UC_NZ; j++) {
      double b = -d->gz[(k + 1) * UC_NZ + j], v = d->hz[(k + 1) * UC_NZ + j] * dz1[j];
      double r = b - v - lam[j], w = fabs(b) + fabs(v) + fabs(lam[j]);
      if (k + 1 < N) {
        const double *A1 = d->A + (size_t)(k + 1) * 100, *lam1 = lam + UC_NZ;
        for (int i = 0; i < UC_NZ; i++)
          r += A1[i * 10 + j] * lam1[i], w += fabs(A1[i * 10 + j] * lam1[i]);
      }
      e = fmax(e, row_error(r, w));
    }
    /* lam_k: dz_{k+1} - A_k dz_k - B_k du_k = f_k - z_{k+1} (dz_0 = 0) */
    for (int i = 0; i < UC_NZ; i++) {
      double b = d->f[k * UC_NZ + i] - d->z[(k + 1) * UC_NZ + i], r = b - dz1[i];
      double w = fabs(b) + fabs(dz1[i]);
      if (k > 0)
        for (int j = 0; j < UC_NZ; j++) r += A[i * 10 + j] * dz0[j], w += fabs(A[i * 10 + j] * dz0[j]);
      for (int j = 0; j < nu; j++) r += B[i * nu + j] * du[j], w += fabs(B[i * nu + j] * du[j]);
      e = fmax(e, row_error(r, w));
    }
  }
  return e;
}

/* Riccati: the value function 1/2 dz'P dz + p'dz of dz_k, backwards */
static ucStatus solve_riccati(ucPlan* d, uciStop* stop)
{
  d->report.kkt_error = INFINITY;
  const int N = d->N, nu = d->nu;
  double* P = d->work;                        /* (N+1) x UCI_NZZ (uci_riccati_size) */
  double* pv = P + (size_t)(N + 1) * UCI_NZZ; /* (N+1) x UC_NZ */
  double* K = pv + (size_t)(N + 1) * UC_NZ;   /* N x nu x UC_NZ */
  double* kf = K + (size_t)N * nu * UC_NZ;    /* N x nu */
  double* PN = P + (size_t)N * UCI_NZZ;
  memset(PN, 0, sizeof(double) * UCI_NZZ);
  for (int i = 0; i < UC_NZ; i++) PN[i * (UC_NZ + 1)] = d->hz[N * UC_NZ + i];
  memcpy(pv + N * 10, d->gz + N * UC_NZ, sizeof(double) * UC_NZ);
  for (int k = N - 1; k >= 0; k--) {
    if (k % UC_PLAN_RICCATI_POLL == 0 && uci_stopped(stop)) return UC_ERR_INTERRUPTED;
    const double *A = d->A + (size_t)k * UCI_NZZ, *B = d->B + (size_t)k * UC_NZ * nu;
    const double *Pn = P + (size_t)(k + 1) * UCI_NZZ, *pn = pv + (k + 1) * 10;
    double PA[UCI_NZZ], PB[UC_NZ * 6], s[UC_NZ], Quu[36], Qux[6 * UC_NZ], qu[6];
    /* s = p + P d, the value gradient at the defect */
    for (int i = 0; i < 10; i++) {
      double acc = pn[i];
      for (int j = 0; j < 10; j++)
        acc += Pn[i * 10 + j] * (d->f[k * 10 + j] - d->z[(k + 1) * 10 + j]);
      s[i] = acc;
    }
    for (int i = 0; i < 10; i++) {
      for (int j = 0; j < 10; j++) {
        double acc = 0;
        for (int l = 0; l < 10; l++) acc += Pn[i * 10 + l] * A[l * 10 + j];
        PA[i * 10 + j] = acc;
      }
      for (int j = 0; j < nu; j++) {
        double acc = 0;
        for (int l = 0; l < 10; l++) acc += Pn[i * 10 + l] * B[l * nu + j];
        PB[i * nu + j] = acc;
      }
    }
    for (int a = 0; a < nu; a++) {
      double acc = d->gu[k * nu + a];
      for (int l = 0; l < 10; l++) acc += B[l * nu + a] * s[l];
      qu[a] = acc;
      for (int b = 0; b < nu; b++) {
        double q = a == b ? d->hu[k * nu + a] : 0;
        for (int l = 0; l < 10; l++) q += B[l * nu + a] * PB[l * nu + b];
        Quu[a * nu + b] = q;
      }
      for (int j = 0; j < 10; j++) {
        double q = 0;
        for (int l = 0; l < 10; l++) q += B[l * nu + a] * PA[l * 10 + j];
        Qux[a * 10 + j] = q;
      }
    }
    if (ucu_cholesky(Quu, nu)) return UC_ERR_SOLVE;
    /* K = -Quu^-1 Qux, kf = -Quu^-1 qu */
    double* Kk = K + (size_t)k * nu * 10;
    double col[6];
    for (int j = 0; j < 10; j++) {
      for (int a = 0; a < nu; a++) col[a] = -Qux[a * 10 + j];
      ucu_forward(Quu, nu, col), ucu_backward(Quu, nu, col);
      for (int a = 0; a < nu; a++) Kk[a * 10 + j] = col[a];
    }
    for (int a = 0; a < nu; a++) col[a] = -qu[a];
    ucu_forward(Quu, nu, col), ucu_backward(Quu, nu, col);
    memcpy(kf + k * nu, col, sizeof(double) * (size_t)nu);
    /* P_k = hz + A'PA + Qux' K, p_k = gz + A's + Qux' kf (z_0's are unused) */
    double* Pk = P + (size_t)k * UCI_NZZ;
    double* pk = pv + k * 10;
    for (int i = 0; i < 10; i++) {
      for (int j = 0; j < 10; j++) {
        double acc = i == j ? d->hz[k * UC_NZ + i] : 0;
        for (int l = 0; l < 10; l++) acc += A[l * 10 + i] * PA[l * 10 + j];
        for (int a = 0; a < nu; a++) acc += Qux[a * 10 + i] * Kk[a * 10 + j];
        Pk[i * 10 + j] = acc;
      }
      double acc = d->gz[k * UC_NZ + i];
      for (int l = 0; l < 10; l++) acc += A[l * 10 + i] * s[l];
      for (int a = 0; a < nu; a++) acc += Qux[a * 10 + i] * col[a];
      pk[i] = acc;
    }
    /* symmetrize against rounding drift */
    for (int i = 0; i < 10; i++)
      for (int j = 0; j < i; j++)
        Pk[i * 10 + j] = Pk[j * 10 + i] = 0.5 * (Pk[i * 10 + j] + Pk[j * 10 + i]);
  }
  /* forward: dz_0 = 0 */
  memset(d->dz, 0, sizeof(double) * UC_NZ);
  for (int k = 0; k < N; k++) {
    const double *A = d->A + (size_t)k * UCI_NZZ, *B = d->B + (size_t)k * UC_NZ * nu;
    const double *Kk = K + (size_t)k * nu * 10, *dz = d->dz + k * 10;
    double* du = d->du + k * nu;
    for (int a = 0; a < nu; a++) {
      double acc = kf[k * nu + a];
      for (int j = 0; j < 10; j++) acc += Kk[a * 10 + j] * dz[j];
      du[a] = acc;
    }
    double* dn = d->dz + (k + 1) * 10;
    for (int i = 0; i < 10; i++) {
      double acc = d->f[k * 10 + i] - d->z[(k + 1) * 10 + i];
      for (int j = 0; j < 10; j++) acc += A[i * 10 + j] * dz[j];
      for (int a = 0; a < nu; a++) acc += B[i * nu + a] * du[a];
      dn[i] = acc;
    }
    /* lam_k = -(P_{k+1} dz_{k+1} + p_{k+1}) */
    const double *Pn = P + (size_t)(k + 1) * UCI_NZZ, *pn = pv + (k + 1) * 10;
    for (int i = 0; i < 10; i++) {
      double acc = pn[i];
      for (int j = 0; j < 10; j++) acc += Pn[i * 10 + j] * dn[j];
      d->dlam[k * 10 + i] = -acc;
    }
  }
  if (!ucu_all_finite(d->dz, (N + 1) * UC_NZ) || !ucu_all_finite(d->du, N * nu))
    return UC_ERR_SOLVE;
  d->report.kkt_error = riccati_backward_error(d);
  return d->report.kkt_error <= UC_PLAN_KKT_TOL ? UC_OK : UC_ERR_SOLVE;
}

ucStatus uci_plan_newton_step(const ucPlanProblem* p, ucPlan* d, ucPlanSolver solver,
                              uciStop* stop)
{
  uci_plan_kkt_join(d->kkt);
  switch (solver) {
  case UC_PLAN_LDL:
  case UC_PLAN_KLU:
    (void)p;
    return d->kkt ? solve_sparse(d, solver == UC_PLAN_KLU, stop) : UC_ERR_ARGUMENT;
  case UC_PLAN_RICCATI:
    return solve_riccati(d, stop);
  }
  return UC_ERR_ARGUMENT;
}

ucStatus uc_plan_newton_step(const ucPlanProblem* p, ucPlan* d, ucPlanSolver solver)
{
  uciStop stop;
  return uci_plan_newton_step(p, d, solver, uci_stop_begin(&stop, d->interrupt));
}
