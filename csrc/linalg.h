/* linalg.h -- dense Cholesky and triangular solves for the small systems of
 * the planner's Riccati recursion (plan_kkt.c), row-major, no allocation;
 * the step's 5x5 reduced system has its lane form in lanes/step.inl. */
#ifndef UNICYCLE_LINALG_H
#define UNICYCLE_LINALG_H

#include <math.h>

/* a = L L^T in place (lower triangle); 0 when positive definite */
static inline int ucu_cholesky(double* a, int n)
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

/* b <- L^-1 b */
static inline void ucu_forward(const double* L, int n, double* b)
{
  for (int i = 0; i < n; i++) {
    double s = b[i];
    for (int k = 0; k < i; k++) s -= L[i * n + k] * b[k];
    b[i] = s / L[i * n + i];
  }
}

/* b <- L^-T b */
static inline void ucu_backward(const double* L, int n, double* b)
{
  for (int i = n - 1; i >= 0; i--) {
    double s = b[i];
    for (int k = i + 1; k < n; k++) s -= L[k * n + i] * b[k];
    b[i] = s / L[i * n + i];
  }
}

/* 1 when no element is NaN or infinite */
static inline int ucu_all_finite(const double* x, int n)
{
  /* x - x is 0 for finite x and NaN otherwise: one branch for the array */
  double acc = 0;
  for (int i = 0; i < n; i++) acc += x[i] - x[i];
  return acc == 0;
}

#endif
