/* jacobian_lanes_scalar.c -- jacobian_lanes.h at one lane: uc_step_jacobians
 * of one env, and the batch's Jacobians where no vector path is chosen. */
#define UCL_W 1
#define UCL_FN(name) ucj1_##name
#include "jacobian_lanes.h"
