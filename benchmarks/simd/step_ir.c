/* step_ir.c -- fixed inputs for callgrind's instruction count of one step.
 *
 *   make build/step_ir   (the core's C files with the wheel's flags, -O3)
 *   UNICYCLE_ISA=scalar valgrind --tool=callgrind build/step_ir MODE N STEPS
 *
 * MODE batch: uc_batch_step of N envs (one thread), STEPS times; env: uc_env_step
 * of one env (dense, torques given); step: uc_step of one env. The hanging
 * unicycle (g = -9.81), torques of 0.2 N m drawn once, dt = 1e-3. Instructions
 * per env-step are the difference of two run lengths over N times their step
 * difference, so the set-up cancels (docs/performance_history.md). Prints the
 * states' sum, which two builds that keep the step's bits print alike. */
#include "unicycle.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

int main(int argc, char** argv)
{
  if (argc != 4) return fprintf(stderr, "usage: step_ir batch|env|step N STEPS\n"), 2;
  const char* mode = argv[1];
  size_t n = (size_t)atol(argv[2]);
  int steps = atoi(argv[3]);
  ucParams p = uc_default_params();
  p.g = -9.81;
  ucBatch b;
  ucBatchDef def = uc_default_batch_def(); /* PATTERN2, dt 1e-3, one substep, dense */
  def.n = n, def.params = &p, def.threads = 1;
  if (n < 1 || uc_batch_init(&b, &def, NULL)) return 1;
  double* u = malloc(sizeof(double) * n * 4);
  if (!u) return 1;
  srand(1);
  for (size_t i = 0; i < n * 4; i++) u[i] = 0.2 * (2.0 * rand() / RAND_MAX - 1);
  double sum = 0;
  if (!strcmp(mode, "batch")) {
    for (int k = 0; k < steps; k++) uc_batch_step(&b, u, NULL);
    for (size_t i = 0; i < n * UC_NX; i++) sum += b.x[i];
  } else {
    ucModel m;
    uc_model_init(&m, &p);
    double x[UC_NX], Q[UC_NQ], uu[4];
    memcpy(x, b.x, sizeof x); /* the batch's start state */
    memcpy(uu, u, sizeof uu);
    uc_actuate(UC_ACT_PATTERN2, uu, Q);
    ucStepSpec s = {UC_ACT_PATTERN2, 1e-3, 1, 1e9, 1e9, NULL}; /* no fall */
    int env = !strcmp(mode, "env");
    for (int k = 0; k < steps; k++) {
      if (env) {
        memcpy(uu, u, sizeof uu);
        uc_env_step(&m, &s, NULL, 0, 0.0, x, uu);
      } else {
        uc_step(&m, x, Q, 1e-3, 1);
      }
    }
    for (int i = 0; i < UC_NX; i++) sum += x[i];
  }
  printf("%s %s: states' sum %.17g\n", uc_isa(), mode, sum);
  uc_batch_free(&b);
  free(u);
  return 0;
}
