/* jacobian_cost.c -- CPU time of one exact step Jacobian against the 2 (10 + nu) = 28
 * env-steps of central differences through the batch, per SIMD path.
 *
 *   make build/jacobian_cost   (the core's C files with the wheel's flags, -O3)
 *   UNICYCLE_ISA=avx2 build/jacobian_cost [n] [dt] [repeats] [mode]
 *
 * One thread, PATTERN 2, n random consistent states (the same recipe as
 * benchmarks/bench_jacobians.py: angles uniform, rates normal). `exact`:
 * uc_batch_step_jacobians over the n states; `fd`: uc_batch_step over 28 n
 * envs (the perturbed start states, assembled once outside the timing, as
 * the differencing itself is not counted either; their assembly,
 * uc_batch_assemble, is timed apart). CPU time of the thread
 * (CLOCK_THREAD_CPUTIME_ID), the least of the repeats, per Jacobian. mode
 * `exact` or `fd` runs one side only (with repeats 1: for valgrind
 * --tool=callgrind, the setup counted apart by --toggle-collect). */
#define _POSIX_C_SOURCE 200809L
#include "unicycle.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define UCB_PI 3.14159265358979323846

static double clock_s(void)
{
  struct timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static double uniform(double a, double b)
{
  return a + (b - a) * rand() / (double)RAND_MAX;
}

static double normal(void)
{
  double u1 = (rand() + 1.0) / (RAND_MAX + 2.0), u2 = rand() / (double)RAND_MAX;
  return sqrt(-2 * log(u1)) * cos(6.283185307179586 * u2);
}

int main(int argc, char** argv)
{
  size_t n = argc > 1 ? (size_t)atol(argv[1]) : 256;
  double dt = argc > 2 ? atof(argv[2]) : 1e-2;
  int reps = argc > 3 ? atoi(argv[3]) : 7;
  const char* mode = argc > 4 ? argv[4] : "both";
  enum { NZ = UC_NZ, NU = 4, ND = 2 * (NZ + NU) };
  ucParams p = uc_default_params();
  ucBatch bj, bf;
  ucBatchDef def = uc_default_batch_def(); /* PATTERN2, one substep, dense */
  def.params = &p, def.dt = dt, def.threads = 1, def.n = n;
  if (uc_batch_init(&bj, &def, NULL)) return 1;
  def.n = ND * n;
  if (uc_batch_init(&bf, &def, NULL)) return 1;
  double *f = malloc(sizeof(double) * ND * n * NZ), *u = malloc(sizeof(double) * n * NU);
  double *uf = malloc(sizeof(double) * ND * n * NU), *xf = malloc(sizeof(double) * ND * n * UC_NX);
  double *A = malloc(sizeof(double) * n * NZ * NZ), *B = malloc(sizeof(double) * n * NZ * NU);
  int32_t* st = malloc(sizeof(int32_t) * n);
  srand(1);
  const double sd[5] = {5, 1, 1, 1, 2};
  for (size_t i = 0; i < n; i++) {
    double z[NZ] = {uniform(-UCB_PI, UCB_PI), uniform(-UCB_PI, UCB_PI), uniform(-0.3, 0.3),
                    uniform(-0.3, 0.3), uniform(-UCB_PI, UCB_PI)};
    for (int k = 0; k < 5; k++) z[5 + k] = sd[k] * normal();
    for (int k = 0; k < NU; k++) u[i * NU + k] = 2 * normal();
    if (uc_batch_assemble(&bj, NULL, 1, z, bj.x + i * UC_NX, NULL)) return 2;
    for (int d = 0; d < ND; d++) { /* the perturbed start states of FD */
      double* fd = f + (i * ND + d) * NZ;
      memcpy(fd, z, sizeof z);
      memcpy(uf + (i * ND + d) * NU, u + i * NU, sizeof(double) * NU);
      int j = d % (NZ + NU);
      double h = d < NZ + NU ? 1e-6 : -1e-6;
      if (j < NZ) fd[j] += h; else uf[(i * ND + d) * NU + j - NZ] += h;
    }
  }
  if (uc_batch_assemble(&bf, NULL, ND * n, f, xf, NULL)) return 3;
  double te = 1e30, tf = 1e30, ta = 1e30;
  int do_e = strcmp(mode, "fd") != 0, do_f = strcmp(mode, "exact") != 0;
  for (int r = 0; r < reps; r++) {
    if (do_e) {
      double t0 = clock_s();
      uc_batch_step_jacobians(&bj, u, NULL, A, B, NULL, st);
      double t = clock_s() - t0;
      if (t < te) te = t;
    }
    if (do_f) {
      memcpy(bf.x, xf, sizeof(double) * ND * n * UC_NX);
      double t0 = clock_s();
      uc_batch_step(&bf, uf, NULL);
      double t = clock_s() - t0;
      if (t < tf) tf = t;
      t0 = clock_s();
      uc_batch_assemble(&bf, NULL, ND * n, f, bf.x, NULL);
      t = clock_s() - t0;
      if (t < ta) ta = t;
    }
  }
  size_t bad = 0;
  for (size_t i = 0; do_e && i < n; i++) bad += st[i] != 0;
  for (size_t i = 0; do_f && i < ND * n; i++) bad += bf.status[i] != 0;
  if (do_e && do_f)
    printf("%-6s n=%zu dt=%g: exact %.2f us, central FD (%d env-steps) %.2f us per Jacobian"
           " (CPU, 1 thread): FD/exact %.2fx; with the perturbed states' assembly (+%.2f us)"
           " %.2fx; %zu failed\n", uc_isa(), n, dt, te / n * 1e6, ND, tf / n * 1e6, tf / te,
           ta / n * 1e6, (tf + ta) / te, bad);
  else
    printf("%-6s n=%zu dt=%g: %s %.2f us per Jacobian (CPU, 1 thread), %zu failed\n", uc_isa(), n,
           dt, mode, (do_e ? te : tf) / n * 1e6, bad);
  uc_batch_free(&bj);
  uc_batch_free(&bf);
  free(f); free(u); free(uf); free(xf); free(A); free(B); free(st);
  return bad != 0;
}
