/* batch_object.c -- unicycle._core.Batch: the batch engine (batch.c) with its
 * arrays exposed as NumPy views of C memory. Marshalling only: unicycle/batch.py
 * names the bad arguments, the core refuses what is left (UC_ERR_ARGUMENT). */
#include "binding.h"

static void Batch_dealloc(BatchObject* self)
{
  uc_batch_free(&self->b);
  Py_TYPE(self)->tp_free((PyObject*)self);
}

static int Batch_init(BatchObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"n", "params", "dt", "substeps", "actuation", "threads", "solver",
                           "controller", NULL};
  Py_ssize_t n;
  PyObject *oparams, *octrl = Py_None;
  ucBatchDef def = uc_default_batch_def();
  int act = (int)def.actuation, solver = (int)def.solver;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "nO|diiiiO:Batch", kwlist, &n, &oparams, &def.dt,
                                   &def.substeps, &act, &def.threads, &solver, &octrl))
    return -1;
  if (self->b.x) return PyErr_SetString(PyExc_RuntimeError, "Batch: already initialized"), -1;
  if (octrl != Py_None && (ucp_controller_from_object(octrl, &self->controller) ||
                           self->controller.actuation != (ucActuation)act))
    return PyErr_Occurred() ? -1 : (PyErr_SetString(PyExc_ValueError,
                                    "controller: its actuation differs from the batch's"), -1);
  int one = PyArray_Check(oparams) && PyArray_NDIM((PyArrayObject*)oparams) == 1;
  PyArrayObject* p = ucp_array(oparams, one ? UC_NPARAM : n, one ? 0 : UC_NPARAM, "params", 0);
  if (!p) return -1;
  size_t bad = 0;
  ucStatus st;
  Py_BEGIN_ALLOW_THREADS
  def.n = (size_t)n, def.params = PyArray_DATA(p), def.nparams = one ? 1 : (size_t)n;
  def.actuation = (ucActuation)act, def.solver = (ucSolver)solver;
  st = uc_batch_init(&self->b, &def, &bad);
  Py_END_ALLOW_THREADS
  Py_DECREF(p);
  if (st == UC_ERR_SOLVE)
    return PyErr_SetString(PyExc_RuntimeError, "solver: KLU could not set up the KKT"), -1;
  if (st != UC_OK) {
    char where[64];
    int p = st == UC_ERR_PARAM || st == UC_ERR_ASSEMBLY;
    snprintf(where, sizeof where, p ? "params (env %zu)" : "Batch(n=%zu)", p ? bad : (size_t)n);
    return ucp_raise(st, where), -1;
  }
  if (octrl != Py_None) self->b.controller = &self->controller;
  return 0;
}

/* the views: which array the getter's closure names */
enum { V_STATE, V_RESET, V_TIME, V_STATUS, V_LAST, V_PARAMS };

static PyObject* Batch_view(BatchObject* self, void* which)
{
  ucBatch* b = &self->b;
  if (!b->x) return PyErr_Format(PyExc_RuntimeError, "Batch: not initialized");
  npy_intp d[2] = {(npy_intp)b->n, UC_NX}, d1 = (npy_intp)b->n, du[2] = {(npy_intp)b->n, b->nu};
  /* the parameters inside each ucModel: strided, read-only, no copy */
  npy_intp dp[2] = {(npy_intp)b->nmodels, UC_NPARAM}, sp[2] = {sizeof(ucModel), sizeof(double)};
  PyObject* o = (PyObject*)self;
  switch ((int)(intptr_t)which) {
  case V_STATE: return ucp_view(o, 2, d, NULL, NPY_FLOAT64, b->x, 1);
  case V_RESET: return ucp_view(o, 2, d, NULL, NPY_FLOAT64, b->x_reset, 1);
  case V_TIME: return ucp_view(o, 1, &d1, NULL, NPY_FLOAT64, b->t, 1);
  case V_STATUS: return ucp_view(o, 1, &d1, NULL, NPY_INT32, b->status, 1);
  case V_LAST: return ucp_view(o, 2, du, NULL, NPY_FLOAT64, b->u_last, 0);
  default:
    if (b->nmodels == 1) return ucp_view(o, 1, dp + 1, sp + 1, NPY_FLOAT64, &b->models[0].p, 0);
    return ucp_view(o, 2, dp, sp, NPY_FLOAT64, &b->models[0].p, 0);
  }
}

#define MEMBER(name, type, field, flags, doc) \
  {name, type, offsetof(BatchObject, b) + offsetof(ucBatch, field), flags, doc}
static PyMemberDef Batch_members[] = {
  MEMBER("n", T_PYSSIZET, n, READONLY, "number of environments"),
  MEMBER("nu", T_INT, nu, READONLY, "torques per environment"),
  MEMBER("dt", T_DOUBLE, spec.dt, READONLY, "step length, s"),
  MEMBER("substeps", T_INT, spec.substeps, READONLY, "RKG substeps per step"),
  MEMBER("max_threads", T_INT, max_threads, READONLY, "threads the batch was made for"),
  /* writable: the core clamps it to 1..max_threads; unicycle/batch.py checks and names it */
  MEMBER("_threads", T_INT, threads, 0, "worker threads used by step"),
  /* writable (unicycle/batch.py sets them from tilt_limit): past either, an env falls */
  MEMBER("gamma_max", T_DOUBLE, spec.gamma_max, 0, "roll, rad"),
  MEMBER("beta_max", T_DOUBLE, spec.beta_max, 0, "pitch, rad"),
  {NULL, 0, 0, 0, NULL},
};

/* the long calls poll Ctrl-C between blocks of envs (their rows' UCP_POLL: ucp_call
 * sets ucBatch.interrupt for the call) */
static ucStatus f_step(ucpCall* c)
{
  ucBatch* b = c->obj;
  if (c->in[0] || b->controller) return uc_batch_step(b, c->in[0], c->mask);
  c->err = PyExc_TypeError;
  c->why = "actions: expected an (n, nu) float64 array (this batch has no controller)";
  return UC_ERR_ARGUMENT;
}
static ucStatus f_reset(ucpCall* c)
{
  return uc_batch_reset(c->obj, c->idx, (size_t)c->k, c->in[1], (size_t)c->k);
}
static ucStatus f_assemble(ucpCall* c)
{
  size_t bad = 0;
  return uc_batch_assemble(c->obj, c->idx, (size_t)c->k, c->in[1], c->o[0], &bad);
}
static ucStatus f_jacobians(ucpCall* c)
{
  return uc_batch_step_jacobians_params(c->obj, c->in[0], c->o[3], c->o[0], c->o[1], c->o[2],
                                        c->flag ? c->o[5] : NULL, c->o[4]);
}
static ucStatus f_vjp(ucpCall* c)
{
  return uc_batch_step_vjp_params(c->obj, c->in[0], c->in[1], c->o[2], c->o[0], c->o[1],
                                  c->flag ? c->o[4] : NULL, c->o[3]);
}
static ucStatus f_diff(ucpCall* c)
{
  return uc_batch_step_diff(c->obj, c->in[0], c->in[1], c->o[0], c->o[1]);
}
static ucStatus f_diff_vjp(ucpCall* c)
{
  return uc_batch_step_diff_vjp_params(c->obj, c->in[0], c->in[1], c->in[2], c->o[0], c->o[1],
                                       c->flag ? c->o[3] : NULL, c->o[2]);
}
static ucStatus f_set_params(ucpCall* c)
{
  return uc_batch_set_params(c->obj, (const ucParams*)c->in[0], c->o[0]);
}

static const ucpFn fns[] = {
  {"step", "|Am", {"actions", "reset_mask"}, "nu", f_step, NULL, 'n', 1 | UCP_POLL, ucp_bind_batch},
  {"reset", "|iA", {"index", "state"}, "kx", f_reset, NULL, 'n', 1, ucp_bind_batch},
  {"assemble", "iA", {"index", "free"}, "kz", f_assemble, "kx", 'o', 0, ucp_bind_batch},
  {"step_jacobians", "A|b", {"u", "wrt_params"}, "nu", f_jacobians, "nzz nzu n2w nx In nyP", 'o',
   1 | UCP_POLL, ucp_bind_batch},
  {"step_vjp", "AR|b", {"u", "g", "wrt_params"}, "nu ny", f_vjp, "ny nu nx In nP", 'o',
   1 | UCP_POLL, ucp_bind_batch},
  {"_step_diff", "RR", {"s", "u"}, "ny nu", f_diff, "ny In", 'f', 1 | UCP_POLL, ucp_bind_batch},
  {"_step_diff_vjp", "RRR|b", {"s", "u", "g", "wrt_params"}, "ny nu ny", f_diff_vjp,
   "ny nu In nP", 'o', 1 | UCP_POLL, ucp_bind_batch},
  {"_set_params", "R", {"params"}, "np", f_set_params, "In", 'o', 0, ucp_bind_batch},
};
UCP_WRAP(0) UCP_WRAP(1) UCP_WRAP(2) UCP_WRAP(3) UCP_WRAP(4) UCP_WRAP(5) UCP_WRAP(6) UCP_WRAP(7)

/* the methods' full documentation: unicycle/batch.py and docs/api.md */
static PyMethodDef Batch_methods[] = {
  UCP_METHOD(0, "step(actions=None, reset_mask=None): one dt for every healthy env, in place"),
  UCP_METHOD(1, "reset(index=None, state=None (k, 22)): to state or upright; time, status 0"),
  UCP_METHOD(2, "assemble(index, free (k, 10)) -> (k, 22) consistent states; changes nothing"),
  UCP_METHOD(3, "step_jacobians(u (n, nu), wrt_params=False) -> (A, B, P, x_next, status, S): "
             "S (n, 12, 37) = ds+/dp, (n, 12, 0) unless wrt_params; the batch unchanged"),
  UCP_METHOD(4, "step_vjp(u (n, nu), g (n, 12), wrt_params=False) -> (gs, gu, x_next, status, "
             "gp): gp (n, 37) = (ds+/dp)^T g, (n, 0) unless wrt_params; the batch unchanged"),
  UCP_METHOD(5, "_step_diff(s (n, 12), u) -> (s_next, status): assembled from s, stepped; "
             "the batch unchanged"),
  UCP_METHOD(6, "_step_diff_vjp(s (n, 12), u (n, nu), g (n, 12), wrt_params=False) -> (gs, gu, "
             "status, gp): assembled from s in each env's parameters, reverse mode "
             "(uc_batch_step_diff_vjp_params); gp (n, 37) = (ds+/dp)^T g, the re-assembly "
             "included, (n, 0) unless wrt_params; a failed env's gp row as its gs row; the "
             "batch is the workspace"),
  UCP_METHOD(7, "_set_params(params (n, 37)) -> status (n,): each env's model, per call"),
  {NULL, NULL, 0, NULL},
};

/* the ucBatch's address: the workspace an XLA FFI call names (jax_ffi.c, unicycle/jax.py) */
static PyObject* Batch_address(BatchObject* self, void* unused)
{
  (void)unused;
  return PyLong_FromVoidPtr(&self->b);
}

#define VIEW(name, which, doc) {name, (getter)Batch_view, NULL, doc, (void*)(intptr_t)(which)}
static PyGetSetDef Batch_getset[] = {
  VIEW("state", V_STATE, "(n, 22) float64 view: q then qd"),
  VIEW("reset_state", V_RESET, "(n, 22) float64 view: the states reset_mask puts envs back to"),
  VIEW("time", V_TIME, "(n,) float64 view: time per env, s"),
  VIEW("status", V_STATUS, "(n,) int32 view: ucStatus per env, 0 = healthy (_core.STATUS)"),
  VIEW("last_action", V_LAST, "(n, nu) read-only view: the torques of the last step"),
  VIEW("params_array", V_PARAMS, "(n, 37), or (37,) shared: read-only view of the parameters"),
  {"_address", (getter)Batch_address, NULL, "the ucBatch's address (unicycle.jax)", NULL},
  {NULL, NULL, NULL, NULL, NULL},
};

static PyTypeObject BatchType = {
  PyVarObject_HEAD_INIT(NULL, 0)
  .tp_name = "unicycle._core.Batch",
  .tp_basicsize = sizeof(BatchObject),
  .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_BASETYPE,
  .tp_doc = "Batch(n, params, dt=1e-3, substeps=1, actuation=1, threads=0, solver=0,\n"
            "controller=None): n unicycles stepped in C (gamma_max = beta_max = 1 rad).",
  .tp_new = PyType_GenericNew,
  .tp_init = (initproc)Batch_init,
  .tp_dealloc = (destructor)Batch_dealloc,
  .tp_methods = Batch_methods,
  .tp_getset = Batch_getset,
  .tp_members = Batch_members,
};

int ucp_add_batch(PyObject* module)
{
  ucp_batch_type = &BatchType;
  return PyModule_AddType(module, &BatchType);
}
