/* batch_params.c -- what lets one batch serve calls that bring their own
 * operands (the XLA FFI handlers behind unicycle.jax): each env's parameters
 * set per call, without rebuilding the batch, and views of a contiguous range
 * of its envs, so a long call can be cut into pieces with a poll between
 * them. */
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

ucStatus uc_batch_view(ucBatch* b, size_t lo, size_t hi, ucBatch* view)
{
  if (!b || !b->x || !view || lo >= hi || hi > b->n) return UC_ERR_ARGUMENT;
  /* the workers made now, on b, so that every view steps on b's pool (a
   * view's own would never be freed) */
  int nw = b->threads < b->max_threads ? b->threads : b->max_threads;
  if (nw > 1 && !uci_pool_usable(b->pool)) b->pool = uci_pool_new(b->max_threads);
  *view = *b;
  if (nw > 1 && !uci_pool_usable(b->pool)) view->threads = 1; /* no threads to be had */
  const size_t nu = (size_t)b->nu;
  view->n = hi - lo;
  if (b->nmodels != 1) view->models = b->models + lo, view->nmodels = hi - lo;
  view->x = b->x + lo * UC_NX;
  view->t = b->t + lo;
  view->status = b->status + lo;
  view->x_reset = b->x_reset + lo * UC_NX;
  view->u_last = b->u_last + lo * nu;
  return UC_OK;
}
