/* solve.c -- the constrained forward dynamics, dense, one environment.
 *
 * With M = L L^T (Cholesky), Y = L^-1 A^T and S = Y^T Y = A M^-1 A^T:
 *   S lam = -Adot qd - Y^T z,  z = L^-1 (Q - h),  qdd = L^-T (z + Y lam),
 * the Schur-complement form of the KKT system
 *   [M  -A^T] [qdd]   [Q - h    ]
 *   [A    0 ] [lam] = [-Adot qd ].
 * Both M (11) and S (6) are symmetric positive definite away from
 * |gamma| = pi/2, so no pivoting is needed.
 *
 * The sizes are compile-time constants so the loops unroll, and the seven
 * right-hand sides (A^T and Q - h) are forward-substituted together, one
 * row of L at a time, as rows of eight: the inner loop runs across the
 * right-hand sides and vectorizes. This is the hot path of every step. */
#include "internal.h"

#include <math.h>
#include <string.h>

enum { N = UC_NQ, C = UC_NC, R = 8 }; /* R: A^T's six columns, Q - h, one pad */

/* a = L L^T in place (lower triangle), dinv[j] = 1 / L[j][j]; 0 if SPD */
static int cholesky11(double a[N][N], double dinv[N])
{
  for (int j = 0; j < N; j++) {
    double d = a[j][j];
    for (int k = 0; k < j; k++) d -= a[j][k] * a[j][k];
    if (!(d > 0)) return 1; /* also rejects NaN */
    d = sqrt(d);
    a[j][j] = d;
    double inv = 1.0 / d;
    dinv[j] = inv;
    for (int i = j + 1; i < N; i++) {
      double s = a[i][j];
      for (int k = 0; k < j; k++) s -= a[i][k] * a[j][k];
      a[i][j] = s * inv;
    }
  }
  return 0;
}

static int cholesky6(double a[C][C], double dinv[C])
{
  for (int j = 0; j < C; j++) {
    double d = a[j][j];
    for (int k = 0; k < j; k++) d -= a[j][k] * a[j][k];
    if (!(d > 0)) return 1;
    d = sqrt(d);
    a[j][j] = d;
    double inv = 1.0 / d;
    dinv[j] = inv;
    for (int i = j + 1; i < C; i++) {
      double s = a[i][j];
      for (int k = 0; k < j; k++) s -= a[i][k] * a[j][k];
      a[i][j] = s * inv;
    }
  }
  return 0;
}

ucStatus uc_accelerations(const ucModel* m, const double* q, const double* qd,
                          const double* Q, double* qdd, double* lam)
{
  double M[N][N], h[N], A[C][N], b[C], dinv[N];
  double Y[N][R]; /* L^-1 [A^T | Q - h | 0] */
  double S[C][C], sinv[C], l[C], v[N];

  uc_mass_bias(m, q, qd, &M[0][0], h);
  uc_constraint_jacobian(m, q, &A[0][0]);
  uc_constraint_bias(m, q, qd, b);
  if (cholesky11(M, dinv)) return UC_ERR_SOLVE;

  for (int k = 0; k < N; k++) {
    for (int i = 0; i < C; i++) Y[k][i] = A[i][k];
    Y[k][C] = Q[k] - h[k];
    Y[k][C + 1] = 0;
  }
  for (int k = 0; k < N; k++) {
    double row[R];
    for (int r = 0; r < R; r++) row[r] = Y[k][r];
    for (int j = 0; j < k; j++) {
      double Lkj = M[k][j];
      for (int r = 0; r < R; r++) row[r] -= Lkj * Y[j][r];
    }
    for (int r = 0; r < R; r++) Y[k][r] = row[r] * dinv[k];
  }
  /* S = Y_A^T Y_A (lower) and its right-hand side -b - Y_A^T z */
  double acc[C][R];
  memset(acc, 0, sizeof acc);
  for (int k = 0; k < N; k++)
    for (int i = 0; i < C; i++) {
      double yi = Y[k][i];
      for (int r = 0; r < R; r++) acc[i][r] += yi * Y[k][r];
    }
  for (int i = 0; i < C; i++) {
    for (int j = 0; j <= i; j++) S[i][j] = acc[i][j];
    l[i] = -b[i] - acc[i][C];
  }
  if (cholesky6(S, sinv)) return UC_ERR_SOLVE;
  for (int i = 0; i < C; i++) {
    double s = l[i];
    for (int k = 0; k < i; k++) s -= S[i][k] * l[k];
    l[i] = s * sinv[i];
  }
  for (int i = C - 1; i >= 0; i--) {
    double s = l[i];
    for (int k = i + 1; k < C; k++) s -= S[k][i] * l[k];
    l[i] = s * sinv[i];
  }
  /* qdd = L^-T (z + Y_A lam) */
  for (int k = 0; k < N; k++) {
    double s = Y[k][C];
    for (int i = 0; i < C; i++) s += Y[k][i] * l[i];
    v[k] = s;
  }
  for (int i = N - 1; i >= 0; i--) {
    double s = v[i];
    for (int k = i + 1; k < N; k++) s -= M[k][i] * v[k];
    v[i] = s * dinv[i];
  }
  memcpy(qdd, v, sizeof v);
  if (lam) memcpy(lam, l, sizeof l);
  return ucu_all_finite(qdd, N) ? UC_OK : UC_ERR_NONFINITE;
}
