/* plan_data.c -- the planner's data behind the public header: ucPlan is opaque there
 * (its full layout, scratch included, is internal.h's), so callers get it from
 * uc_plan_new, read it through uc_plan_view and seed it with uc_plan_guess. */
#include "internal.h"

#include <stdlib.h>
#include <string.h>

ucPlan* uc_plan_new(const ucPlanProblem* p, ucStatus* status)
{
  ucPlan* d = malloc(sizeof *d);
  ucStatus st = d ? uc_plan_init(d, p) : UC_ERR_MEMORY;
  if (st != UC_OK) uc_plan_delete(d), d = NULL;
  if (status) *status = st;
  return d;
}

void uc_plan_delete(ucPlan* d)
{
  uc_plan_free(d);
  free(d);
}

ucPlanView uc_plan_view(const ucPlan* d)
{
  return (ucPlanView){.N = d->N, .nu = d->nu, .nkkt = d->nkkt, .z = d->z, .u = d->u,
                      .lam = d->lam, .x = d->x, .dz = d->dz, .du = d->du, .dlam = d->dlam,
                      .report = d->report};
}

ucStatus uc_plan_guess(ucPlan* d, const double* z, const double* u)
{
  if (!d || !d->z || !z != !u) return UC_ERR_ARGUMENT;
  if (z) uci_plan_kkt_join(d->kkt);
  else uci_plan_kkt_forget(d->kkt); /* cold: KLU's pivots too, as a new plan's */
  if (z) memcpy(d->z, z, sizeof(double) * (size_t)(d->N + 1) * UC_NZ);
  if (u) memcpy(d->u, u, sizeof(double) * (size_t)d->N * (size_t)d->nu);
  d->report.iter = z ? 0 : -1; /* -1: uc_plan_solve fills z, u, lam from its x0 */
  return UC_OK;
}

void uc_plan_interrupt(ucPlan* d, const ucInterrupt* it)
{
  d->interrupt = it; /* no join: a factorization left running never reads it */
}
