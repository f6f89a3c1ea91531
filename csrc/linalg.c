/* linalg.c -- dense Cholesky and triangular solves for the small KKT blocks. */
#include "internal.h"

#include <math.h>

int ucu_cholesky(double* a, int n)
{
  for (int j = 0; j < n; j++) {
    double ajj = a[j * n + j], d = ajj;
    for (int k = 0; k < j; k++) d -= a[j * n + k] * a[j * n + k];
    /* a pivot lost to rounding means a numerically singular matrix (M at
     * |gamma| = pi/2): refuse it rather than return noise; !(..) catches NaN */
    if (!(d > 1e-12 * ajj)) return 1;
    d = sqrt(d);
    a[j * n + j] = d;
    double inv = 1.0 / d;
    for (int i = j + 1; i < n; i++) {
      double s = a[i * n + j];
      for (int k = 0; k < j; k++) s -= a[i * n + k] * a[j * n + k];
      a[i * n + j] = s * inv;
    }
  }
  return 0;
}

void ucu_forward(const double* L, int n, double* b)
{
  for (int i = 0; i < n; i++) {
    double s = b[i];
    for (int k = 0; k < i; k++) s -= L[i * n + k] * b[k];
    b[i] = s / L[i * n + i];
  }
}

void ucu_backward(const double* L, int n, double* b)
{
  for (int i = n - 1; i >= 0; i--) {
    double s = b[i];
    for (int k = i + 1; k < n; k++) s -= L[k * n + i] * b[k];
    b[i] = s / L[i * n + i];
  }
}

int ucu_all_finite(const double* x, int n)
{
  /* x - x is 0 for finite x and NaN otherwise: one branch for the array */
  double acc = 0;
  for (int i = 0; i < n; i++) acc += x[i] - x[i];
  return acc == 0;
}
