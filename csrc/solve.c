/* solve.c -- the constrained forward dynamics, dense, one environment.
 *
 * With M = L L^T (Cholesky), Y = L^-1 A^T and S = Y^T Y = A M^-1 A^T:
 *   S lam = -Adot qd - Y^T z,  z = L^-1 (Q - h),  qdd = L^-T (z + Y lam),
 * the Schur-complement form of the KKT system
 *   [M  -A^T] [qdd]   [Q - h    ]
 *   [A    0 ] [lam] = [-Adot qd ].
 * Both M (11) and S (6) are symmetric positive definite away from
 * |gamma| = pi/2, so no pivoting is needed. */
#include "internal.h"

#include <string.h>

ucStatus uc_accelerations(const ucModel* m, const double* q, const double* qd,
                          const double* Q, double* qdd, double* lam)
{
  enum { N = UC_NQ, C = UC_NC };
  double M[N * N], h[N], A[C * N], b[C];
  double Y[C * N]; /* row i is L^-1 (A^T)_i, i.e. Y^T stored row-major */
  double S[C * C], z[N], l[C];

  uc_mass_bias(m, q, qd, M, h);
  uc_constraint_jacobian(m, q, A);
  uc_constraint_bias(m, q, qd, b);
  if (ucu_cholesky(M, N)) return UC_ERR_SOLVE;

  memcpy(Y, A, sizeof Y);
  for (int i = 0; i < C; i++) ucu_forward(M, N, Y + i * N);
  for (int i = 0; i < C; i++)
    for (int j = 0; j <= i; j++) {
      double s = 0;
      for (int k = 0; k < N; k++) s += Y[i * N + k] * Y[j * N + k];
      S[i * C + j] = s;
    }
  if (ucu_cholesky(S, C)) return UC_ERR_SOLVE;

  for (int k = 0; k < N; k++) z[k] = Q[k] - h[k];
  ucu_forward(M, N, z);
  for (int i = 0; i < C; i++) {
    double s = -b[i];
    for (int k = 0; k < N; k++) s -= Y[i * N + k] * z[k];
    l[i] = s;
  }
  ucu_forward(S, C, l);
  ucu_backward(S, C, l);
  for (int k = 0; k < N; k++) {
    double s = z[k];
    for (int i = 0; i < C; i++) s += Y[i * N + k] * l[i];
    qdd[k] = s;
  }
  ucu_backward(M, N, qdd);
  if (lam) memcpy(lam, l, sizeof l);
  return ucu_all_finite(qdd, N) ? UC_OK : UC_ERR_NONFINITE;
}
