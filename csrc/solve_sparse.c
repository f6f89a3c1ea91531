/* solve_sparse.c -- the KKT solve through SuiteSparse KLU, for the batch.
 *
 * Each env's system is the 17x17 quasi-definite KKT matrix
 *   K = [M  -A^T]   (M 11x11 SPD, A 6x11 of full rank)
 *       [A    0 ]
 * whose pattern never changes, so klu_analyze runs once per batch and
 * every evaluation is a klu_refactor + klu_solve.
 *
 * Why KLU and this ordering: klu_refactor reuses the pivot sequence of the
 * first klu_factor. A sequence chosen by partial pivoting at one state
 * could pivot on a Jacobian entry that passes through zero at another.
 * Instead we analyse in natural order without BTF and factor once with a
 * tiny diagonal-preference tolerance, so every pivot is a diagonal one:
 * the first 11 are those of M (SPD), the last 6 those of -A M^-1 A^T
 * (negative definite) -- non-zero at every state where the dense path
 * works, so one fixed sequence is valid everywhere. Every worker's numeric
 * object is factored from the same reference matrix, so all workers use
 * the same sequence and results do not depend on which thread ran an env.
 * (CHOLMOD's LDL^T would need the same quasi-definite argument, and its
 * supernodal module is GPL; KLU is LGPL and linked dynamically.)
 *
 * The projection's Newton systems are two closed-form 2x2 solves per loop
 * (constraint.c): no sparse solver can beat that, so they stay dense. */
#include "internal.h"

#include <klu.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

enum { KN = UC_NQ + UC_NC }; /* 17 */

struct ucSparse {
  int workers;
  int nnz;
  int Ap[KN + 1];
  int Ai[KN * KN];
  int slot[KN * KN]; /* K row-major index of each CSC entry */
  klu_common common[UC_BATCH_MAX_THREADS];
  klu_symbolic* symbolic; /* shared, read-only after analysis */
  klu_numeric* numeric[UC_BATCH_MAX_THREADS];
};

/* K (17x17 row-major) at state (q, qd) */
static void kkt_matrix(const ucModel* m, const double* q, const double* qd, double* K, double* h,
                       double* b)
{
  double M[UC_NQ * UC_NQ], A[UC_NC * UC_NQ];
  uc_mass_bias(m, q, qd, M, h);
  uc_constraint_jacobian(m, q, A);
  if (b) uc_constraint_bias(m, q, qd, b);
  memset(K, 0, sizeof(double) * KN * KN);
  for (int i = 0; i < UC_NQ; i++)
    for (int j = 0; j < UC_NQ; j++) K[i * KN + j] = M[i * UC_NQ + j];
  for (int r = 0; r < UC_NC; r++)
    for (int j = 0; j < UC_NQ; j++) {
      K[(UC_NQ + r) * KN + j] = A[r * UC_NQ + j];
      K[j * KN + UC_NQ + r] = -A[r * UC_NQ + j];
    }
}

ucSparse* uc_sparse_new(const ucModel* m, int workers)
{
  if (workers < 1 || workers > UC_BATCH_MAX_THREADS) return NULL;
  ucSparse* s = calloc(1, sizeof *s);
  if (!s) return NULL;
  s->workers = workers;
  /* the pattern: M dense (entries vanish only for special parameters) and
   * the structural non-zeros of A, read at a generic state */
  double q[UC_NQ], qd[UC_NQ] = {0}, K[KN * KN], h[UC_NQ];
  if (uc_assemble(m, 0.7316, 0.1234, 0.4321, 0.0567, 0.3, 0, 0, q) != UC_OK) goto fail;
  kkt_matrix(m, q, qd, K, h, NULL);
  int nz = 0;
  for (int j = 0; j < KN; j++) {
    s->Ap[j] = nz;
    for (int i = 0; i < KN; i++)
      if ((i < UC_NQ && j < UC_NQ) || K[i * KN + j] != 0) {
        s->Ai[nz] = i;
        s->slot[nz] = i * KN + j;
        nz++;
      }
  }
  s->Ap[KN] = nz;
  s->nnz = nz;
  for (int w = 0; w < workers; w++) {
    klu_defaults(&s->common[w]);
    s->common[w].btf = 0;
    s->common[w].ordering = 2; /* given: natural order (see the header comment) */
    s->common[w].scale = 0;
    s->common[w].tol = 1e-12;
  }
  s->symbolic = klu_analyze_given(KN, s->Ap, s->Ai, NULL, NULL, &s->common[0]);
  if (!s->symbolic) goto fail;
  /* the reference matrix: upright at rest */
  if (uc_assemble(m, 0, 0, 0, 0, 0, 0, 0, q) != UC_OK) goto fail;
  kkt_matrix(m, q, qd, K, h, NULL);
  double Ax[KN * KN];
  for (int k = 0; k < nz; k++) Ax[k] = K[s->slot[k]];
  for (int w = 0; w < workers; w++) {
    s->numeric[w] = klu_factor(s->Ap, s->Ai, Ax, s->symbolic, &s->common[w]);
    if (!s->numeric[w]) goto fail;
  }
  for (int w = 0; w < workers; w++) {
    /* the diagonal pivot sequence is what makes refactoring safe */
    for (int k = 0; k < KN; k++)
      if (s->numeric[w]->Pnum[k] != k) goto fail;
  }
  return s;
fail:
  uc_sparse_free(s);
  return NULL;
}

void uc_sparse_free(ucSparse* s)
{
  if (!s) return;
  for (int w = 0; w < s->workers; w++)
    if (s->numeric[w]) klu_free_numeric(&s->numeric[w], &s->common[w]);
  if (s->symbolic) klu_free_symbolic(&s->symbolic, &s->common[0]);
  free(s);
}

ucStatus uc_accelerations_klu(const ucModel* m, ucSparse* s, int w, const double* q,
                              const double* qd, const double* Q, double* qdd, double* lam)
{
  double K[KN * KN], h[UC_NQ], b[UC_NC], Ax[KN * KN], rhs[KN];
  klu_common* c = &s->common[w];
  kkt_matrix(m, q, qd, K, h, b);
  for (int k = 0; k < s->nnz; k++) Ax[k] = K[s->slot[k]];
  if (!klu_refactor(s->Ap, s->Ai, Ax, s->symbolic, s->numeric[w], c)) return UC_ERR_SOLVE;
  /* a pivot of M or of the Schur complement near zero: |gamma| -> pi/2 */
  if (!klu_rcond(s->symbolic, s->numeric[w], c) || !(c->rcond > 1e-14)) return UC_ERR_SOLVE;
  for (int i = 0; i < UC_NQ; i++) rhs[i] = Q[i] - h[i];
  for (int r = 0; r < UC_NC; r++) rhs[UC_NQ + r] = -b[r];
  if (!klu_solve(s->symbolic, s->numeric[w], KN, 1, rhs, c)) return UC_ERR_SOLVE;
  memcpy(qdd, rhs, sizeof(double) * UC_NQ);
  if (lam) memcpy(lam, rhs + UC_NQ, sizeof(double) * UC_NC);
  return ucu_all_finite(rhs, KN) ? UC_OK : UC_ERR_NONFINITE;
}

typedef struct {
  ucSparse* s;
  int w;
} klu_ctx;

static ucStatus klu_accel(const ucModel* m, void* ctx, const double* q, const double* qd,
                          const double* Q, double* qdd)
{
  klu_ctx* k = ctx;
  return uc_accelerations_klu(m, k->s, k->w, q, qd, Q, qdd, NULL);
}

ucStatus uc_step_klu(const ucModel* m, ucSparse* s, int w, double* x, const double* Q, double dt,
                     int substeps)
{
  if (!s || w < 0 || w >= s->workers) return UC_ERR_ARGUMENT;
  klu_ctx ctx = {s, w};
  return uci_step(m, x, Q, dt, substeps, klu_accel, &ctx);
}
