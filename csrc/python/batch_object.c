/* batch_object.c -- unicycle._core.Batch: the batch engine (batch.c) with its
 * arrays exposed as NumPy views of C memory. Marshalling only: unicycle/batch.py
 * names the bad arguments, the core refuses what is left (UC_ERR_ARGUMENT). */
#include "binding.h"

#include <stddef.h>
#include <string.h>
#include <structmember.h>

static void Batch_dealloc(BatchObject* self)
{
  uc_batch_free(&self->b);
  Py_TYPE(self)->tp_free((PyObject*)self);
}

static int Batch_init(BatchObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"n", "params", "dt", "substeps", "actuation", "threads", "solver",
                           "gamma_max", "beta_max", "controller", NULL};
  Py_ssize_t n;
  PyObject *oparams, *octrl = Py_None;
  double dt = 1e-3, gmax = 1.0, bmax = 1.0;
  int substeps = 1, act = UC_ACT_PATTERN2, threads = 0, solver = UC_SOLVER_DENSE;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "nO|diiiiddO:Batch", kwlist, &n, &oparams, &dt,
                                   &substeps, &act, &threads, &solver, &gmax, &bmax, &octrl))
    return -1;
  if (self->b.x) return PyErr_SetString(PyExc_RuntimeError, "Batch: already initialized"), -1;
  if (n < 1) return PyErr_SetString(PyExc_ValueError, "n: expected >= 1 environments"), -1;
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
  st = uc_batch_init(&self->b, (size_t)n, (const ucParams*)PyArray_DATA(p), one ? 1 : (size_t)n,
                     (ucActuation)act, dt, substeps, (ucSolver)solver, threads, &bad);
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
  self->b.gamma_max = gmax;
  self->b.beta_max = bmax;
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

static PyObject* Batch_get_threads(BatchObject* self, void* c)
{
  return PyLong_FromLong(self->b.threads);
}

/* the range guards the pool's workers; unicycle/batch.py may say more */
static int Batch_set_threads(BatchObject* self, PyObject* v, void* c)
{
  long t = v ? PyLong_AsLong(v) : -1;
  if ((t == -1 && PyErr_Occurred()) || ucp_batch_ready(self)) return -1;
  if (t < 1 || t > self->b.max_threads)
    return PyErr_Format(PyExc_ValueError, "threads: expected 1 to %d (the count the batch was made "
               "for), got %ld", self->b.max_threads, t), -1;
  self->b.threads = (int)t;
  return 0;
}

#define MEMBER(name, type, field, doc) \
  {name, type, offsetof(BatchObject, b) + offsetof(ucBatch, field), READONLY, doc}
static PyMemberDef Batch_members[] = {
  MEMBER("n", T_PYSSIZET, n, "number of environments"),
  MEMBER("nu", T_INT, nu, "torques per environment"),
  MEMBER("dt", T_DOUBLE, dt, "step length, s"),
  MEMBER("substeps", T_INT, substeps, "RKG substeps per step"),
  MEMBER("actuation_code", T_INT, actuation, "ucActuation"),
  MEMBER("solver_code", T_INT, solver, "ucSolver: 0 dense, 1 KLU"),
  MEMBER("max_threads", T_INT, max_threads, "threads the batch was made for"),
  MEMBER("gamma_max", T_DOUBLE, gamma_max, "roll beyond which an env falls, rad"),
  MEMBER("beta_max", T_DOUBLE, beta_max, "pitch beyond which an env falls, rad"),
  {NULL, 0, 0, 0, NULL},
};

static PyObject* done(ucStatus st, const char* where)
{
  return st == UC_OK ? Py_NewRef(Py_None) : ucp_raise(st, where);
}

static PyObject* Batch_step(BatchObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"actions", "reset_mask", NULL};
  PyObject *oact = Py_None, *omask = Py_None, *res = NULL;
  PyArrayObject *u = NULL, *mask = NULL;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "|OO:step", kwlist, &oact, &omask) ||
      ucp_batch_ready(self))
    return NULL;
  if (oact == Py_None && !self->b.controller)
    return PyErr_Format(PyExc_TypeError, "actions: expected an (n, nu) float64 array (this batch "
                        "has no controller)");
  /* converting may run Python code: ready again before the C call */
  if ((oact == Py_None || (u = ucp_matrix(oact, (npy_intp)self->b.n, self->b.nu, "actions", 1))) &&
      (omask == Py_None || (mask = ucp_reset_mask(omask, self->b.n))) && !ucp_batch_ready(self)) {
    ucStatus st;
    UCP_BUSY(self, st = uc_batch_step(&self->b, u ? PyArray_DATA(u) : NULL,
                                      mask ? PyArray_DATA(mask) : NULL));
    res = done(st, "step");
  }
  Py_XDECREF(u);
  Py_XDECREF(mask);
  return res;
}

/* index: None (all envs) or 1-d int64 indices (unicycle/batch.py makes and checks them) */
static int index_of(BatchObject* self, PyObject* oidx, PyArrayObject** idx, size_t* k)
{
  *idx = oidx == Py_None ? NULL
                         : (PyArrayObject*)PyArray_FROM_OTF(oidx, NPY_INT64, NPY_ARRAY_IN_ARRAY |
                                                                              NPY_ARRAY_FORCECAST);
  if (*idx && PyArray_NDIM(*idx) != 1) {
    PyErr_SetString(PyExc_ValueError, "index: expected 1-d integer indices");
    Py_CLEAR(*idx);
  }
  *k = *idx ? (size_t)PyArray_SIZE(*idx) : self->b.n;
  return oidx == Py_None || *idx ? 0 : -1;
}

static PyObject* Batch_reset(BatchObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"index", "state", NULL};
  PyObject *oidx = Py_None, *ostate = Py_None, *res = NULL;
  PyArrayObject *idx = NULL, *x = NULL;
  size_t k;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "|OO:reset", kwlist, &oidx, &ostate) ||
      ucp_batch_ready(self) || index_of(self, oidx, &idx, &k))
    return NULL;
  /* one state (22,) for all k, or k states (k, 22) */
  PyArrayObject* s = ostate == Py_None ? NULL : (PyArrayObject*)PyArray_FROM_O(ostate);
  int one = s && PyArray_NDIM(s) == 1;
  Py_XDECREF(s);
  PyErr_Clear();
  if ((ostate == Py_None || (x = ucp_array(ostate, one ? UC_NX : (npy_intp)k, one ? 0 : UC_NX,
                                           "state", UCP_FINITE))) &&
      !ucp_batch_ready(self)) {
    ucStatus st;
    UCP_BUSY(self, st = uc_batch_reset(&self->b, idx ? PyArray_DATA(idx) : NULL, k,
                                       x ? PyArray_DATA(x) : NULL, one ? 1 : k));
    res = done(st, "reset");
  }
  Py_XDECREF(idx);
  Py_XDECREF(x);
  return res;
}

static PyObject* Batch_assemble(BatchObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"index", "free", NULL};
  PyObject *oidx, *ofree, *res = NULL;
  PyArrayObject *idx = NULL, *f = NULL, *x = NULL;
  size_t k, bad = 0;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "OO:assemble", kwlist, &oidx, &ofree) ||
      ucp_batch_ready(self) || index_of(self, oidx, &idx, &k))
    return NULL;
  npy_intp d[2] = {(npy_intp)k, UC_NX};
  if ((f = ucp_matrix(ofree, (npy_intp)k, 10, "free", 1)) &&
      (x = (PyArrayObject*)PyArray_SimpleNew(2, d, NPY_FLOAT64))) {
    ucStatus st = uc_batch_assemble(&self->b, idx ? PyArray_DATA(idx) : NULL, k, PyArray_DATA(f),
                                    PyArray_DATA(x), &bad);
    char where[64];
    snprintf(where, sizeof where, "assemble (row %zu)", bad);
    res = st == UC_OK ? Py_NewRef((PyObject*)x) : ucp_raise(st, where);
  }
  Py_XDECREF(idx);
  Py_XDECREF(f);
  Py_XDECREF(x);
  return res;
}

/* step_jacobians(u) -> (A, B, P, x_next, status); unicycle/batch.py documents it */
static PyObject* Batch_step_jacobians(BatchObject* self, PyObject* ou)
{
  if (ucp_batch_ready(self)) return NULL;
  ucBatch* b = &self->b;
  npy_intp n = (npy_intp)b->n, nu = b->nu;
  npy_intp d[5][3] = {{n, UC_NZ, UC_NZ}, {n, UC_NZ, nu}, {n, 2, UC_NZ + nu}, {n, UC_NX}, {n}};
  PyObject *o[5] = {NULL}, *res = NULL;
  PyArrayObject* u = ucp_matrix(ou, n, nu, "u", 1);
  for (int i = 0; u && i < 5; i++)
    if (!(o[i] = PyArray_ZEROS(i < 3 ? 3 : 4 - i + 1, d[i], i < 4 ? NPY_FLOAT64 : NPY_INT32, 0)))
      goto fail;
  if (u && !ucp_batch_ready(self)) {
    UCP_BUSY(self, uc_batch_step_jacobians(b, PyArray_DATA(u), UCP_DATA(o[3]), UCP_DATA(o[0]),
                                           UCP_DATA(o[1]), UCP_DATA(o[2]), UCP_DATA(o[4])));
    res = PyTuple_Pack(5, o[0], o[1], o[2], o[3], o[4]);
  }
fail:
  for (int i = 0; i < 5; i++) Py_XDECREF(o[i]);
  Py_XDECREF(u);
  return res;
}

/* the methods' full documentation: unicycle/batch.py and docs/api.md */
static PyMethodDef Batch_methods[] = {
  {"step", (PyCFunction)(void (*)(void))Batch_step, METH_VARARGS | METH_KEYWORDS,
   "step(actions=None, reset_mask=None): one dt for every healthy env, in place"},
  {"assemble", (PyCFunction)(void (*)(void))Batch_assemble, METH_VARARGS | METH_KEYWORDS,
   "assemble(index, free (k, 10)) -> (k, 22) consistent states; changes nothing"},
  {"reset", (PyCFunction)(void (*)(void))Batch_reset, METH_VARARGS | METH_KEYWORDS,
   "reset(index=None, state=None): envs to state, or upright at rest; time 0, status 0"},
  {"step_jacobians", (PyCFunction)Batch_step_jacobians, METH_O,
   "step_jacobians(u (n, nu)) -> (A, B, P, x_next, status): the batch unchanged"},
  {NULL, NULL, 0, NULL},
};

#define VIEW(name, which, doc) {name, (getter)Batch_view, NULL, doc, (void*)(intptr_t)(which)}
static PyGetSetDef Batch_getset[] = {
  VIEW("state", V_STATE, "(n, 22) float64 view: q then qd"),
  VIEW("reset_state", V_RESET, "(n, 22) float64 view: the states reset_mask puts envs back to"),
  VIEW("time", V_TIME, "(n,) float64 view: time per env, s"),
  VIEW("status", V_STATUS, "(n,) int32 view: ucStatus per env, 0 = healthy (_core.STATUS)"),
  VIEW("last_action", V_LAST, "(n, nu) read-only view: the torques of the last step"),
  VIEW("params_array", V_PARAMS, "(n, 37), or (37,) shared: read-only view of the parameters"),
  {"threads", (getter)Batch_get_threads, (setter)Batch_set_threads,
   "worker threads used by step (1..max_threads)", NULL},
  {NULL, NULL, NULL, NULL, NULL},
};

static PyTypeObject BatchType = {
  PyVarObject_HEAD_INIT(NULL, 0)
  .tp_name = "unicycle._core.Batch",
  .tp_basicsize = sizeof(BatchObject),
  .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_BASETYPE,
  .tp_doc = "Batch(n, params, dt=1e-3, substeps=1, actuation=1, threads=0, solver=0,\n"
            "gamma_max=1, beta_max=1, controller=None): n unicycles stepped in C.",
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
