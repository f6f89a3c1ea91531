/* batch_object.c -- unicycle._core.Batch: the batch engine (batch.c) with its
 * arrays exposed as NumPy views of C memory. Argument checking only. */
#include "binding.h"

#include <math.h>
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
  if (self->b.x) {
    PyErr_SetString(PyExc_RuntimeError, "Batch: already initialized");
    return -1;
  }
  if (n < 1) {
    PyErr_Format(PyExc_ValueError, "n: expected >= 1 environments, got %zd", n);
    return -1;
  }
  if (!(dt > 0) || !isfinite(dt)) {
    /* PyErr_Format has no %g: format the number through a float object */
    PyObject* v = PyFloat_FromDouble(dt);
    PyErr_Format(PyExc_ValueError, "dt: expected a finite time step > 0, got %R", v);
    Py_XDECREF(v);
    return -1;
  }
  if (substeps < 1 || substeps > 1000000) {
    PyErr_Format(PyExc_ValueError, "substeps: expected 1 <= substeps <= 1000000, got %d",
                 substeps);
    return -1;
  }
  if (act < 0 || uc_actuation_size((ucActuation)act) == 0) {
    PyErr_Format(PyExc_ValueError, "actuation: unknown code %d", act);
    return -1;
  }
  if (solver != UC_SOLVER_DENSE && solver != UC_SOLVER_KLU) {
    PyErr_Format(PyExc_ValueError, "solver: unknown code %d", solver);
    return -1;
  }
  if (threads < 0 || threads > UC_BATCH_MAX_THREADS) {
    PyErr_Format(PyExc_ValueError, "threads: expected 0 (all cores) to %d, got %d",
                 UC_BATCH_MAX_THREADS, threads);
    return -1;
  }
  if (!(gmax > 0) || !(bmax > 0) || isnan(gmax) || isnan(bmax)) {
    PyErr_SetString(PyExc_ValueError, "tilt_limit: expected two angles > 0 (rad)");
    return -1;
  }
  if (octrl != Py_None) {
    if (ucp_controller_from_object(octrl, &self->controller)) return -1;
    if (self->controller.actuation != (ucActuation)act) {
      PyErr_SetString(PyExc_ValueError,
                      "controller: its actuation differs from the batch's actuation");
      return -1;
    }
  }
  PyArrayObject* p = (PyArrayObject*)PyArray_FROM_OTF(oparams, NPY_FLOAT64, NPY_ARRAY_IN_ARRAY);
  if (!p) return -1;
  size_t np;
  if (PyArray_NDIM(p) == 1 && PyArray_DIM(p, 0) == UC_NPARAM)
    np = 1;
  else if (PyArray_NDIM(p) == 2 && PyArray_DIM(p, 0) == n && PyArray_DIM(p, 1) == UC_NPARAM)
    np = (size_t)n;
  else {
    PyErr_Format(PyExc_ValueError, "params: expected shape (%d,) or (%zd, %d)", UC_NPARAM, n,
                 UC_NPARAM);
    Py_DECREF(p);
    return -1;
  }
  size_t bad = 0;
  ucStatus st;
  Py_BEGIN_ALLOW_THREADS
  st = uc_batch_init(&self->b, (size_t)n, (const ucParams*)PyArray_DATA(p), np,
                     (ucActuation)act, dt, substeps, (ucSolver)solver, threads, &bad);
  Py_END_ALLOW_THREADS
  Py_DECREF(p);
  if (st == UC_ERR_SOLVE) {
    PyErr_SetString(PyExc_RuntimeError, "solver: KLU could not set up the KKT factorization");
    return -1;
  }
  if (st != UC_OK) {
    char where[64];
    snprintf(where, sizeof where, st == UC_ERR_MEMORY ? "Batch(n=%zu)" : "params (env %zu)",
             st == UC_ERR_MEMORY ? (size_t)n : bad);
    ucp_raise(st, where);
    return -1;
  }
  self->b.gamma_max = gmax;
  self->b.beta_max = bmax;
  if (octrl != Py_None) self->b.controller = &self->controller;
  return 0;
}

static PyObject* view(BatchObject* self, int nd, npy_intp* dims, npy_intp* strides, int type,
                      void* data, int writable)
{
  if (!self->b.x) {
    PyErr_SetString(PyExc_RuntimeError, "Batch: not initialized");
    return NULL;
  }
  return ucp_view((PyObject*)self, nd, dims, strides, type, data, writable);
}

static PyObject* Batch_get_state(BatchObject* self, void* c)
{
  npy_intp d[2] = {(npy_intp)self->b.n, UC_NX};
  return view(self, 2, d, NULL, NPY_FLOAT64, self->b.x, 1);
}

static PyObject* Batch_get_reset_state(BatchObject* self, void* c)
{
  npy_intp d[2] = {(npy_intp)self->b.n, UC_NX};
  return view(self, 2, d, NULL, NPY_FLOAT64, self->b.x_reset, 1);
}

static PyObject* Batch_get_time(BatchObject* self, void* c)
{
  npy_intp d[1] = {(npy_intp)self->b.n};
  return view(self, 1, d, NULL, NPY_FLOAT64, self->b.t, 1);
}

static PyObject* Batch_get_status(BatchObject* self, void* c)
{
  npy_intp d[1] = {(npy_intp)self->b.n};
  return view(self, 1, d, NULL, NPY_INT32, self->b.status, 1);
}

static PyObject* Batch_get_last_action(BatchObject* self, void* c)
{
  npy_intp d[2] = {(npy_intp)self->b.n, self->b.nu};
  return view(self, 2, d, NULL, NPY_FLOAT64, self->b.u_last, 0);
}

static PyObject* Batch_get_params_array(BatchObject* self, void* c)
{
  /* the parameters inside each ucModel: strided, read-only, no copy */
  if (!self->b.x) return view(self, 0, NULL, NULL, NPY_FLOAT64, NULL, 0);
  npy_intp d[2] = {(npy_intp)self->b.nmodels, UC_NPARAM};
  npy_intp s[2] = {(npy_intp)sizeof(ucModel), (npy_intp)sizeof(double)};
  void* data = &self->b.models[0].p;
  if (self->b.nmodels == 1) return view(self, 1, d + 1, s + 1, NPY_FLOAT64, data, 0);
  return view(self, 2, d, s, NPY_FLOAT64, data, 0);
}

static PyObject* Batch_get_threads(BatchObject* self, void* c)
{
  return PyLong_FromLong(self->b.threads);
}

static int Batch_set_threads(BatchObject* self, PyObject* v, void* c)
{
  long t = v ? PyLong_AsLong(v) : -1;
  if (t == -1 && PyErr_Occurred()) return -1;
  if (ucp_batch_ready(self)) return -1;
  if (t < 1 || t > self->b.max_threads) {
    PyErr_Format(PyExc_ValueError, "threads: expected 1 to %d (the count the batch was made "
                 "for), got %ld", self->b.max_threads, t);
    return -1;
  }
  self->b.threads = (int)t;
  return 0;
}

static PyObject* Batch_get_tilt_limit(BatchObject* self, void* c)
{
  return Py_BuildValue("(dd)", self->b.gamma_max, self->b.beta_max);
}

static PyObject* Batch_get_has_controller(BatchObject* self, void* c)
{
  return PyBool_FromLong(self->b.controller != NULL);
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
  {NULL, 0, 0, 0, NULL},
};

static PyObject* Batch_step(BatchObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"actions", "reset_mask", NULL};
  PyObject *oact = Py_None, *omask = Py_None;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "|OO:step", kwlist, &oact, &omask)) return NULL;
  if (ucp_batch_ready(self)) return NULL;
  PyArrayObject *u = NULL, *mask = NULL;
  PyObject* res = NULL;
  if (oact != Py_None) {
    u = ucp_matrix(oact, (npy_intp)self->b.n, self->b.nu, "actions", 1);
    if (!u) goto done;
  } else if (!self->b.controller) {
    PyErr_SetString(PyExc_TypeError,
                    "actions: expected an (n, nu) float64 array (this batch has no controller)");
    goto done;
  }
  if (omask != Py_None && !(mask = ucp_reset_mask(omask, self->b.n))) goto done;
  /* converting the arguments may have run Python code, and another thread */
  if (ucp_batch_ready(self)) goto done;
  ucStatus st;
  const double* ud = u ? PyArray_DATA(u) : NULL;
  const uint8_t* md = mask ? PyArray_DATA(mask) : NULL;
  self->busy = 1;
  Py_BEGIN_ALLOW_THREADS
  st = uc_batch_step(&self->b, ud, md);
  Py_END_ALLOW_THREADS
  self->busy = 0;
  if (st != UC_OK) {
    ucp_raise(st, "step");
    goto done;
  }
  res = Py_NewRef(Py_None);
done:
  Py_XDECREF(u);
  Py_XDECREF(mask);
  return res;
}

/* index: None, a bool mask (n,) or integer indices -> int64 indices (new ref),
 * or NULL for all with *all set */
static PyArrayObject* parse_index(BatchObject* self, PyObject* oidx, int* all)
{
  *all = oidx == Py_None;
  if (*all) return NULL;
  PyArrayObject* a = (PyArrayObject*)PyArray_FROM_O(oidx);
  if (!a) return NULL;
  if (PyArray_NDIM(a) == 0) Py_SETREF(a, (PyArrayObject*)PyArray_Ravel(a, NPY_CORDER));
  if (!a) return NULL;
  if (PyArray_NDIM(a) != 1) {
    PyErr_SetString(PyExc_ValueError, "index: expected a 1-d bool mask or integer indices");
    Py_DECREF(a);
    return NULL;
  }
  if (PyArray_TYPE(a) == NPY_BOOL) {
    if (PyArray_DIM(a, 0) != (npy_intp)self->b.n) {
      PyErr_Format(PyExc_ValueError, "index: a bool mask must have shape (%zu,)", self->b.n);
      Py_DECREF(a);
      return NULL;
    }
    PyObject* nz = PyArray_Nonzero(a); /* a tuple of one index array */
    Py_DECREF(a);
    if (!nz) return NULL;
    a = (PyArrayObject*)PyTuple_GET_ITEM(nz, 0);
    Py_INCREF(a);
    Py_DECREF(nz);
  } else if (!PyTypeNum_ISINTEGER(PyArray_TYPE(a)) && PyArray_SIZE(a) > 0) {
    PyErr_SetString(PyExc_TypeError, "index: expected a bool mask or integer indices");
    Py_DECREF(a);
    return NULL;
  }
  Py_SETREF(a, (PyArrayObject*)PyArray_FROM_OTF((PyObject*)a, NPY_INT64,
                                                NPY_ARRAY_IN_ARRAY | NPY_ARRAY_FORCECAST));
  if (!a) return NULL;
  const int64_t* d = PyArray_DATA(a);
  for (npy_intp j = 0; j < PyArray_SIZE(a); j++)
    if (d[j] < 0 || d[j] >= (int64_t)self->b.n) {
      PyErr_Format(PyExc_IndexError, "index: %lld is out of range for %zu environments",
                   (long long)d[j], self->b.n);
      Py_DECREF(a);
      return NULL;
    }
  return a;
}

static PyObject* Batch_reset(BatchObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"index", "state", NULL};
  PyObject *oidx = Py_None, *ostate = Py_None, *res = NULL;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "|OO:reset", kwlist, &oidx, &ostate)) return NULL;
  if (ucp_batch_ready(self)) return NULL;
  int all;
  PyArrayObject *idx = parse_index(self, oidx, &all), *x = NULL;
  if (!idx && !all) return NULL;
  size_t k = all ? self->b.n : (size_t)PyArray_SIZE(idx), nx = 0;
  if (ostate != Py_None) {
    PyArrayObject* s = (PyArrayObject*)PyArray_FROM_O(ostate);
    if (!s) goto done;
    int one = PyArray_NDIM(s) == 1;
    Py_DECREF(s);
    x = one ? ucp_vector(ostate, UC_NX, "state", 1)
            : ucp_matrix(ostate, (npy_intp)k, UC_NX, "state", 1);
    if (!x) goto done;
    nx = one ? 1 : k;
  }
  if (ucp_batch_ready(self)) goto done; /* as in step */
  ucStatus st;
  self->busy = 1;
  Py_BEGIN_ALLOW_THREADS
  st = uc_batch_reset(&self->b, idx ? PyArray_DATA(idx) : NULL, k, x ? PyArray_DATA(x) : NULL,
                      nx);
  Py_END_ALLOW_THREADS
  self->busy = 0;
  if (st != UC_OK) {
    ucp_raise(st, "reset");
    goto done;
  }
  res = Py_NewRef(Py_None);
done:
  Py_XDECREF(idx);
  Py_XDECREF(x);
  return res;
}

static PyObject* Batch_assemble(BatchObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"index", "free", NULL};
  PyObject *oidx, *ofree, *res = NULL;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "OO:assemble", kwlist, &oidx, &ofree)) return NULL;
  if (ucp_batch_ready(self)) return NULL;
  int all;
  PyArrayObject *idx = parse_index(self, oidx, &all), *f = NULL, *x = NULL;
  if (!idx && !all) return NULL;
  npy_intp k = all ? (npy_intp)self->b.n : PyArray_SIZE(idx);
  if (!(f = ucp_matrix(ofree, k, 10, "free", 1))) goto done;
  npy_intp d[2] = {k, UC_NX};
  if (!(x = (PyArrayObject*)PyArray_SimpleNew(2, d, NPY_FLOAT64))) goto done;
  size_t bad = 0;
  ucStatus st = uc_batch_assemble(&self->b, idx ? PyArray_DATA(idx) : NULL, (size_t)k,
                                  PyArray_DATA(f), PyArray_DATA(x), &bad);
  if (st != UC_OK) {
    char where[64];
    snprintf(where, sizeof where, "assemble (row %zu)", bad);
    ucp_raise(st, where);
    goto done;
  }
  res = Py_NewRef((PyObject*)x);
done:
  Py_XDECREF(idx);
  Py_XDECREF(f);
  Py_XDECREF(x);
  return res;
}

static PyMethodDef Batch_methods[] = {
  {"step", (PyCFunction)(void (*)(void))Batch_step, METH_VARARGS | METH_KEYWORDS,
   "step(actions=None, reset_mask=None): one dt for every healthy env, in place.\n"
   "actions (n, nu) float64 torques (None: the controller's); envs where reset_mask\n"
   "is True are set to their reset_state row instead, time 0, status 0."},
  {"assemble", (PyCFunction)(void (*)(void))Batch_assemble, METH_VARARGS | METH_KEYWORDS,
   "assemble(index, free) -> (k, 22): states of envs index (None: all; a mask or indices),\n"
   "each with its own parameters, loops closed at free (k, 10): psi, alpha, gamma, beta,\n"
   "eta, then their rates (x0 = y0 = 0), dependent rates completed. Changes nothing."},
  {"reset", (PyCFunction)(void (*)(void))Batch_reset, METH_VARARGS | METH_KEYWORDS,
   "reset(index=None, state=None): envs (all, a bool mask or indices) to state\n"
   "((k, 22) or (22,); None: assembled upright at rest), time 0, status 0."},
  {NULL, NULL, 0, NULL},
};

static PyGetSetDef Batch_getset[] = {
  {"state", (getter)Batch_get_state, NULL, "(n, 22) float64 view: q then qd", NULL},
  {"reset_state", (getter)Batch_get_reset_state, NULL,
   "(n, 22) float64 view: the states reset_mask puts envs back to", NULL},
  {"time", (getter)Batch_get_time, NULL, "(n,) float64 view: time per env, s", NULL},
  {"status", (getter)Batch_get_status, NULL, "(n,) int32 view: ucStatus per env, 0 = healthy",
   NULL},
  {"last_action", (getter)Batch_get_last_action, NULL,
   "(n, nu) read-only view: the torques of the last step", NULL},
  {"params_array", (getter)Batch_get_params_array, NULL,
   "(n, 37), or (37,) when shared: read-only view of the parameters", NULL},
  {"threads", (getter)Batch_get_threads, (setter)Batch_set_threads,
   "worker threads used by step (1..max_threads)", NULL},
  {"tilt_limit", (getter)Batch_get_tilt_limit, NULL, "(gamma_max, beta_max), rad", NULL},
  {"has_controller", (getter)Batch_get_has_controller, NULL, "step() may omit actions", NULL},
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
  if (PyType_Ready(&BatchType) < 0) return -1;
  ucp_batch_type = &BatchType;
  Py_INCREF(&BatchType);
  if (PyModule_AddObject(module, "Batch", (PyObject*)&BatchType) == 0) return 0;
  Py_DECREF(&BatchType);
  return -1;
}
