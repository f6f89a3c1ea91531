/* lanes.c -- which lane width the batch runs: the widest this CPU has, or
 * the one UNICYCLE_ISA (scalar; avx2, avx512 on x86-64; neon on aarch64)
 * names. Chosen once. */
#define _POSIX_C_SOURCE 200809L
#include "internal.h"

#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const uciLanes LANES[] = {
  {"scalar", 1, ucl1_step_group, ucl1_task_finish, ucl1_task_load, NULL, ucl1_assemble_group,
   ucl1_jacobian_group, ucl1_vjp_group, ucl1_diff_step_group},
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
  {"avx2", 4, ucl4_step_group, ucl4_task_finish, ucl4_task_load, &LANES[0], ucl4_assemble_group,
   ucl4_jacobian_group, ucl4_vjp_group, ucl4_diff_step_group},
  {"avx512", 8, ucl8_step_group, ucl8_task_finish, ucl8_task_load, &LANES[1], ucl8_assemble_group,
   ucl8_jacobian_group, ucl8_vjp_group, ucl8_diff_step_group},
#elif defined(__aarch64__) && (defined(__GNUC__) || defined(__clang__))
  {"neon", 2, ucl2_step_group, ucl2_task_finish, ucl2_task_load, &LANES[0], ucl2_assemble_group,
   ucl2_jacobian_group, ucl2_vjp_group, ucl2_diff_step_group},
#endif
};
enum { NLANES = sizeof LANES / sizeof LANES[0] };

static int supported(int k)
{
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
  __builtin_cpu_init();
  if (k == 1) return __builtin_cpu_supports("avx2");
  if (k == 2) return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq");
#elif defined(__aarch64__) && (defined(__GNUC__) || defined(__clang__))
  if (k == 1) return 1; /* Advanced SIMD: every AArch64 CPU has it */
#endif
  return k == 0;
}

static const uciLanes* chosen;
static pthread_once_t once = PTHREAD_ONCE_INIT;

static void choose(void)
{
  int best = 0;
  for (int k = 0; k < NLANES; k++)
    if (supported(k)) best = k;
  /* a forced path this build or CPU lacks falls back to the best it has,
   * and says so once: a run meant for another path is not silently this one */
  const char* want = getenv("UNICYCLE_ISA");
  if (want && *want) {
    int k = 0;
    while (k < NLANES && !(strcmp(want, LANES[k].name) == 0 && supported(k))) k++;
    if (k < NLANES)
      best = k;
    else
      fprintf(stderr, "unicycle: UNICYCLE_ISA=%s is not a path of this build and CPU; using %s\n",
              want, LANES[best].name);
  }
  chosen = &LANES[best];
}

const uciLanes* uci_lanes(void)
{
  pthread_once(&once, choose);
  return chosen;
}

const uciLanes* uci_lanes_for(const uciLanes* lanes, int k)
{
  while (lanes->narrower && k <= lanes->narrower->width) lanes = lanes->narrower;
  return lanes;
}

const char* uc_isa(void)
{
  return uci_lanes()->name;
}

int uc_isa_lanes(void)
{
  return uci_lanes()->width;
}

int uc_isa_supported(const char* name)
{
  for (int k = 0; k < NLANES; k++)
    if (!strcmp(name, LANES[k].name)) return supported(k);
  return 0;
}
