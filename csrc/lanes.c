/* lanes.c -- which lane width the batch runs: the widest this CPU has, or
 * the one UNICYCLE_ISA (scalar; avx2, avx512 on x86-64; neon on aarch64)
 * names. Chosen once. */
#define _POSIX_C_SOURCE 200809L
#include "internal.h"

#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* a path of width w: its name, the next narrower path and UCI_LANE_FAMILY(w) */
#define UCI_PATH(name, w, narrower)                                                           \
  {name, w, ucl##w##_step_group, ucl##w##_task_finish, ucl##w##_task_load, narrower,          \
   ucl##w##_assemble_group, ucl##w##_jacobian_group, ucl##w##_vjp_group,                      \
   ucl##w##_diff_step_group, ucl##w##_param_jacobian_group, ucl##w##_vjp_params_group}

/* this build's paths, narrowest first (the order uci_lanes_for walks down) */
static const uciLanes LANES[] = {
  UCI_PATH("scalar", 1, NULL),
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
  UCI_PATH("avx2", 4, &LANES[0]),
  UCI_PATH("avx512", 8, &LANES[1]),
#elif defined(__aarch64__) && (defined(__GNUC__) || defined(__clang__))
  UCI_PATH("neon", 2, &LANES[0]),
#endif
};
enum { NLANES = sizeof LANES / sizeof LANES[0] };

/* whether this CPU runs the path named `name` (by name: the table's order says
 * nothing about it) */
static int supported(const char* name)
{
  if (!strcmp(name, "scalar")) return 1;
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
  __builtin_cpu_init();
  if (!strcmp(name, "avx2")) return __builtin_cpu_supports("avx2");
  if (!strcmp(name, "avx512"))
    return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq");
#elif defined(__aarch64__) && (defined(__GNUC__) || defined(__clang__))
  if (!strcmp(name, "neon")) return 1; /* Advanced SIMD: every AArch64 CPU has it */
#endif
  return 0;
}

static const uciLanes* chosen;
static pthread_once_t once = PTHREAD_ONCE_INIT;

static void choose(void)
{
  int best = 0; /* the widest this CPU runs */
  for (int k = 0; k < NLANES; k++)
    if (supported(LANES[k].name) && LANES[k].width > LANES[best].width) best = k;
  /* a forced path this build or CPU lacks falls back to the best it has,
   * and says so once: a run meant for another path is not silently this one */
  const char* want = getenv("UNICYCLE_ISA");
  if (want && *want) {
    int k = 0;
    while (k < NLANES && !(strcmp(want, LANES[k].name) == 0 && supported(want))) k++;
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
    if (!strcmp(name, LANES[k].name)) return supported(name);
  return 0;
}
