/* bench_plan_kkt.c -- the optimizer's Newton step alone, for instruction
 * counts that do not depend on the machine's load:
 *
 *   make build/bench_plan_kkt
 *   valgrind --tool=callgrind --toggle-collect=uc_plan_newton_step build/bench_plan_kkt N S
 *
 * N: horizon; S: 0 LDL, 1 KLU, 2 Riccati. One SQP iteration from the paper's start sets up a
 * real linearization (the Scenario A command), then `reps` (default 3) Newton steps. */
#define _POSIX_C_SOURCE 199309L
#include "unicycle.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

int main(int argc, char** argv)
{
  int N = argc > 1 ? atoi(argv[1]) : 100, solver = argc > 2 ? atoi(argv[2]) : 0;
  int reps = argc > 3 ? atoi(argv[3]) : 3;
  ucModel m;
  ucParams par = uc_default_params();
  if (uc_model_init(&m, &par) != UC_OK) return 1;
  ucPlanProblem p;
  memset(&p, 0, sizeof p);
  p.actuation = UC_ACT_PATTERN2, p.N = N, p.dt = 0.01, p.substeps = 1;
  const double scale[UC_NZ] = {0, 0.1, 0.02, 0.05, 0, 0.1, 1, 0.2, 0.5, 1};
  for (int i = 0; i < UC_NZ; i++) p.wz[i] = scale[i] > 0 ? 1 / (scale[i] * scale[i]) : 0;
  p.zref[1] = 0.5, p.zref[3] = -0.099, p.zref[5] = 2.5;
  const double umax[4] = {20, 30, 30, 20};
  for (int i = 0; i < 4; i++) p.wu[i] = 0.01, p.u_max[i] = umax[i];
  p.w_terminal = 10, p.tilt_max = 0.5, p.mu = 1e-3, p.reg = 1e-8, p.tol = 1e-6;
  p.solver = UC_PLAN_LDL;
  ucPlan* d = uc_plan_new(&p, NULL);
  if (!d) return 1;
  double x0[UC_NX];
  uc_assemble(&m, 0, 0.01, 0.01, 0.01, 0, 0, 0, x0);
  memset(x0 + UC_NQ, 0, sizeof(double) * UC_NQ);
  if (uc_plan_solve(&m, &p, d, x0, 1, 0) != UC_OK || uc_plan_linearize(&m, &p, d) != UC_OK)
    return 1;
  struct timespec t0, t1;
  clock_gettime(CLOCK_MONOTONIC, &t0);
  for (int r = 0; r < reps; r++)
    if (uc_plan_newton_step(&p, d, (ucPlanSolver)solver) != UC_OK) return 1;
  clock_gettime(CLOCK_MONOTONIC, &t1);
  printf("N=%d solver=%d %.3f ms per step\n", N, solver,
         1e3 * ((t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec)) / reps);
  uc_plan_delete(d);
  return 0;
}
