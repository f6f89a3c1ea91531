/* vjp_cost.c -- CPU time of the reverse mode against the forward step, per env, one thread.
 *
 *   make build/vjp_cost   (the core's C files with the wheel's flags, -O3)
 *   UNICYCLE_ISA=avx2 build/vjp_cost [n] [repeats] [threads]
 *
 * PATTERN 2, dt = 0.01, 1 substep, n envs at random moderate 12-states. Rows:
 * uc_batch_step; uc_batch_step_diff (the 12-state in: the assembly, the step, the
 * selection: what unicycle.torch.step and unicycle.jax.step run); uc_batch_step_vjp (the
 * VJP at the batch's states); uc_batch_step_diff_vjp (the assembly and the VJP: their
 * backward); the last two again with the parameters' cotangent gp (the _params forms,
 * docs/gradients.md "Parameter gradients"), each also as a ratio to its VJP without gp.
 * CPU time (CLOCK_PROCESS_CPUTIME_ID: a busy machine's preemption is not counted; with
 * threads > 1, every worker's), the least and the median of the repeats (all rows
 * interleaved in each repeat), and each row's ratio to the step; with threads > 1 also
 * the wall time's. */
#define _POSIX_C_SOURCE 200809L
#include "unicycle.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static int wall; /* measure the wall clock instead */

static double cpu(void)
{
  struct timespec t;
  clock_gettime(wall ? CLOCK_MONOTONIC : CLOCK_PROCESS_CPUTIME_ID, &t);
  return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

int main(int argc, char** argv)
{
  size_t n = argc > 1 ? (size_t)atol(argv[1]) : 4096;
  int repeats = argc > 2 ? atoi(argv[2]) : 20;
  int threads = argc > 3 ? atoi(argv[3]) : 1;
  ucBatch b;
  ucBatchDef def = uc_default_batch_def();
  def.n = n, def.dt = 1e-2, def.threads = threads, def.gamma_max = def.beta_max = INFINITY;
  if (uc_batch_init(&b, &def, NULL) != UC_OK) return 1;
  double *s = calloc(n * UC_NS, sizeof(double)), *u = calloc(n * 4, sizeof(double));
  double *sn = calloc(n * UC_NS, sizeof(double)), *x0 = calloc(n * UC_NX, sizeof(double));
  double *g = calloc(n * UC_NS, sizeof(double)), *gs = calloc(n * UC_NS, sizeof(double));
  double* gu = calloc(n * 4, sizeof(double));
  double* gp = calloc(n * UC_NPARAM, sizeof(double));
  int32_t* st = calloc(n, sizeof(int32_t));
  enum { ROWS = 6 };
  double* times = calloc((size_t)repeats * ROWS, sizeof(double));
  if (!s || !u || !sn || !x0 || !g || !gs || !gu || !gp || !st || !times) return 1;
  srand(1);
  for (size_t i = 0; i < n; i++) {
    for (int k = 2; k < UC_NS; k++) s[i * UC_NS + k] = 0.1 * (rand() / (double)RAND_MAX - 0.5);
    for (int k = 0; k < 4; k++) u[i * 4 + k] = 2 * (rand() / (double)RAND_MAX - 0.5);
    for (int k = 0; k < UC_NS; k++) g[i * UC_NS + k] = rand() / (double)RAND_MAX - 0.5;
  }
  uc_batch_step_diff(&b, s, u, sn, st); /* the start states, and warm */
  uc_batch_step_diff_vjp(&b, s, u, g, gs, gu, st);
  memcpy(x0, b.x, sizeof(double) * n * UC_NX);
  const char* names[ROWS] = {"step", "step_diff (12-state in and out)", "step_vjp",
                             "step_diff_vjp (12-state in)", "step_vjp + gp (wrt params)",
                             "step_diff_vjp + gp (wrt params)"};
  for (wall = 0; wall <= (threads > 1); wall++) {
    double best[ROWS], med[ROWS];
    for (int k = 0; k < ROWS; k++) best[k] = INFINITY;
    for (int r = 0; r < repeats; r++) {
      double t[7];
      memcpy(b.x, x0, sizeof(double) * n * UC_NX);
      memset(b.status, 0, sizeof(int32_t) * n);
      t[0] = cpu();
      uc_batch_step(&b, u, NULL);
      t[1] = cpu();
      uc_batch_step_diff(&b, s, u, sn, st);
      t[2] = cpu();
      memcpy(b.x, x0, sizeof(double) * n * UC_NX);
      memset(b.status, 0, sizeof(int32_t) * n);
      double t2b = cpu();
      uc_batch_step_vjp(&b, u, g, NULL, gs, gu, st);
      t[3] = cpu();
      uc_batch_step_diff_vjp(&b, s, u, g, gs, gu, st);
      t[4] = cpu();
      memcpy(b.x, x0, sizeof(double) * n * UC_NX);
      memset(b.status, 0, sizeof(int32_t) * n);
      double t4b = cpu();
      uc_batch_step_vjp_params(&b, u, g, NULL, gs, gu, gp, st);
      t[5] = cpu();
      uc_batch_step_diff_vjp_params(&b, s, u, g, gs, gu, gp, st);
      t[6] = cpu();
      double d[ROWS] = {t[1] - t[0], t[2] - t[1], t[3] - t2b, t[4] - t[3], t[5] - t4b,
                        t[6] - t[5]};
      for (int k = 0; k < ROWS; k++) {
        if (d[k] < best[k]) best[k] = d[k];
        times[k * repeats + r] = d[k];
      }
    }
    for (int k = 0; k < ROWS; k++) { /* the median: an insertion sort of the row */
      double* v = times + k * repeats;
      for (int i = 1; i < repeats; i++)
        for (int j = i; j > 0 && v[j - 1] > v[j]; j--) {
          double tmp = v[j];
          v[j] = v[j - 1], v[j - 1] = tmp;
        }
      med[k] = repeats % 2 ? v[repeats / 2] : 0.5 * (v[repeats / 2 - 1] + v[repeats / 2]);
    }
    printf("%s lanes, n = %zu, %d thread%s, least %s of %d\n", uc_isa(), n, threads,
           threads > 1 ? "s" : "", wall ? "wall time" : "CPU time", repeats);
    for (int k = 0; k < ROWS; k++) {
      printf("  %-34s %8.3f us/env  %5.2f x step   median %8.3f us/env  %5.2f x step",
             names[k], 1e6 * best[k] / (double)n, best[k] / best[0], 1e6 * med[k] / (double)n,
             med[k] / med[0]);
      if (k >= 4)
        printf("  %4.2f x its VJP (median; least %4.2f)", med[k] / med[k - 2],
               best[k] / best[k - 2]);
      printf("\n");
    }
  }
  uc_batch_free(&b);
  return 0;
}
