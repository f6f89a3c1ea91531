/* lanes/all.inl -- every lane template, in the one order they build on each other, for a
 * lanes_<isa>.c that has defined UCL_W and UCL_FN (lane.h). These files have no include
 * guards on purpose: each ISA's translation unit instantiates them once at its own width.
 *   step.inl      the primal step (stages, projection, RKG) every path runs
 *   assemble.inl  the 12-state -> 22-state assembly, on step.inl's loop closure
 *   jacobian.inl  forward mode, on step.inl's stages
 *   vjp.inl       reverse mode, the adjoint of jacobian.inl's tangents
 *   task.inl      the task kernel (observation, reward, end), on step.inl's step */
#include "lanes/step.inl"
#include "lanes/assemble.inl"
#include "lanes/jacobian.inl"
#include "lanes/vjp.inl"
#include "lanes/task.inl"
