/* groups.h -- the one group driver: k envs into a SIMD path's lanes, W at a
 * time, a last partial group on the narrowest path that holds it, padded
 * with copies of its first env whose outputs go to scratch (which group or
 * lane an env lands in changes none of its bits). The dense step (step.c),
 * the assembly (batch.c), the Jacobians (jacobian.c), the VJP (vjp.c) and
 * the differentiable step (diffstep.c) run their groups here; each says
 * only how one env is packed and how a group runs. Inline, so that those
 * two calls are direct. */
#ifndef UNICYCLE_GROUPS_H
#define UNICYCLE_GROUPS_H

#include "internal.h"

/* env i into lane l of the group being packed: UC_OK, or the env's status
 * when it does not step (it is then left out). pad: lane l is a copy of env
 * i, the group's first, whose outputs must go to scratch (no check needed) */
typedef int32_t (*uci_pack_fn)(void* ctx, size_t i, int l, int pad);
/* the packed group on path p (p->width lanes): lane l's status into st[l] */
typedef void (*uci_run_fn)(void* ctx, const uciLanes* p, int32_t* st);

/* envs 0 .. k-1 through pack and run on top's path and those below it;
 * st[i] env i's status: pack's when it left the env out, else the run's */
static inline void uci_groups(const uciLanes* top, size_t k, uci_pack_fn pack, uci_run_fn run,
                              void* ctx, int32_t* st)
{
  size_t idx[UCI_MAX_LANES];
  int32_t stl[UCI_MAX_LANES];
  int g = 0;
  for (size_t i = 0; i < k; i++) {
    if ((st[i] = pack(ctx, i, g, 0)) != UC_OK) continue;
    idx[g++] = i;
    if (g < top->width && i + 1 < k) continue;
    const uciLanes* p = g < top->width ? uci_lanes_for(top, g) : top;
    for (int l = g; l < p->width; l++) pack(ctx, idx[0], l, 1);
    run(ctx, p, stl);
    for (int l = 0; l < g; l++) st[idx[l]] = stl[l];
    g = 0;
  }
  if (g > 0) { /* the last envs left out, the group before them not yet run */
    const uciLanes* p = uci_lanes_for(top, g);
    for (int l = g; l < p->width; l++) pack(ctx, idx[0], l, 1);
    run(ctx, p, stl);
    for (int l = 0; l < g; l++) st[idx[l]] = stl[l];
  }
}

#endif
