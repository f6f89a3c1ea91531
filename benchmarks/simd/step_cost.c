/* step_cost.c -- CPU time of one env-step of the batch, per SIMD path.
 *
 *   make build/step_cost   (the core's C files with the wheel's flags, -O3)
 *   UNICYCLE_ISA=avx2 build/step_cost [n] [steps] [repeats]
 *
 * One thread, the hanging unicycle (g = -9.81, no env falls), random torques
 * of 0.2 N m, RKG dt = 1e-3. Reports the thread's CPU time per env-step
 * (CLOCK_THREAD_CPUTIME_ID, the least of the repeats), which a loaded
 * machine inflates much less than wall-clock time, and the wall-clock rate. */
#define _POSIX_C_SOURCE 200809L
#include "unicycle.h"

#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static double clock_s(clockid_t id)
{
  struct timespec t;
  clock_gettime(id, &t);
  return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

int main(int argc, char** argv)
{
  size_t n = argc > 1 ? (size_t)atol(argv[1]) : 4096;
  int steps = argc > 2 ? atoi(argv[2]) : 20, reps = argc > 3 ? atoi(argv[3]) : 7;
  ucParams p = uc_default_params();
  p.g = -9.81;
  ucBatch b;
  ucBatchDef def = uc_default_batch_def(); /* PATTERN2, dt 1e-3, one substep, dense */
  def.n = n, def.params = &p, def.threads = 1;
  if (uc_batch_init(&b, &def, NULL)) return 1;
  double* u = malloc(sizeof(double) * n * 4);
  srand(1);
  for (size_t i = 0; i < n * 4; i++) u[i] = 0.2 * (2.0 * rand() / RAND_MAX - 1);
  uc_batch_step(&b, u, NULL);
  double cpu = 1e30, wall = 1e30;
  for (int r = 0; r < reps; r++) {
    double c0 = clock_s(CLOCK_THREAD_CPUTIME_ID), w0 = clock_s(CLOCK_MONOTONIC);
    for (int k = 0; k < steps; k++) uc_batch_step(&b, u, NULL);
    double c = clock_s(CLOCK_THREAD_CPUTIME_ID) - c0, w = clock_s(CLOCK_MONOTONIC) - w0;
    if (c < cpu) cpu = c;
    if (w < wall) wall = w;
  }
  size_t bad = 0;
  for (size_t i = 0; i < n; i++) bad += b.status[i] != 0;
  double es = (double)n * steps;
  printf("%-6s n=%zu: %.3f us CPU per env-step (%.0f env-steps/s per core), wall %.0f env-steps/s,"
         " %zu failed\n", uc_isa(), n, cpu / es * 1e6, es / cpu, es / wall, bad);
  uc_batch_free(&b);
  free(u);
  return bad != 0;
}
