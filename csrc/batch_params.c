/* batch_params.c -- what lets one batch serve calls that bring their own
 * operands (the XLA FFI handlers behind unicycle.jax): each env's parameters
 * set per call, without rebuilding the batch. */
#include "internal.h"

#include <string.h>

ucStatus uc_batch_set_params(ucBatch* b, const ucParams* p, int32_t* status)
{
  if (!b || !b->x || !p || !status || b->nmodels != b->n || b->spec.sparse)
    return UC_ERR_ARGUMENT;
  for (size_t i = 0; i < b->n; i++) {
    /* the same parameters as the model has (the common case: a rollout's
     * every step): nothing to derive again */
    if (!memcmp(&b->models[i].p, &p[i], sizeof(ucParams))) {
      status[i] = UC_OK;
      continue;
    }
    ucModel m;
    ucStatus st = uc_model_init(&m, &p[i]);
    if (st == UC_OK) b->models[i] = m;
    status[i] = st;
  }
  return UC_OK;
}
