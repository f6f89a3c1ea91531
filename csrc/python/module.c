/* module.c -- unicycle._core: argument checking and array views over the C
 * core. Nothing here computes physics. */
#define UC_BINDING_MAIN
#include "binding.h"

#include <math.h>
#include <string.h>

/* ------------------------------------------------------------ helpers */

static PyArrayObject* as_real_array(PyObject* obj, const char* name)
{
  PyArrayObject* raw = (PyArrayObject*)PyArray_FROM_O(obj);
  if (!raw) {
    PyErr_Clear();
    PyErr_Format(PyExc_TypeError, "%s: expected an array of real numbers, got %s", name,
                 Py_TYPE(obj)->tp_name);
    return NULL;
  }
  int t = PyArray_TYPE(raw);
  if (!(PyTypeNum_ISINTEGER(t) || PyTypeNum_ISFLOAT(t)) || PyTypeNum_ISCOMPLEX(t)) {
    PyErr_Format(PyExc_TypeError, "%s: expected real numbers (int or float), got dtype %s",
                 name, PyArray_DESCR(raw)->typeobj->tp_name);
    Py_DECREF(raw);
    return NULL;
  }
  /* FORCECAST: the dtype is known real, and long double (not 'safe' to cast
   * to double) must be converted like float32 is, not refused by NumPy */
  PyArrayObject* arr = (PyArrayObject*)PyArray_FROM_OTF((PyObject*)raw, NPY_FLOAT64,
                                                        NPY_ARRAY_IN_ARRAY | NPY_ARRAY_FORCECAST);
  Py_DECREF(raw);
  return arr;
}

static int check_finite(PyArrayObject* arr, const char* name)
{
  const double* d = (const double*)PyArray_DATA(arr);
  npy_intp n = PyArray_SIZE(arr);
  for (npy_intp i = 0; i < n; i++)
    if (!isfinite(d[i])) {
      /* %R borrows: the float must be released after formatting */
      PyObject* v = PyFloat_FromDouble(d[i]);
      if (v) {
        PyErr_Format(PyExc_ValueError, "%s: expected finite values, element %zd is %R", name,
                     (Py_ssize_t)i, v);
        Py_DECREF(v);
      }
      return -1;
    }
  return 0;
}

PyArrayObject* ucp_vector(PyObject* obj, npy_intp n, const char* name, int finite)
{
  /* the fast path: already what the core wants */
  PyArrayObject* arr;
  if (PyArray_CheckExact(obj) && PyArray_TYPE((PyArrayObject*)obj) == NPY_FLOAT64 &&
      PyArray_ISCARRAY_RO((PyArrayObject*)obj)) {
    Py_INCREF(obj);
    arr = (PyArrayObject*)obj;
  } else {
    arr = as_real_array(obj, name);
    if (!arr) return NULL;
  }
  if (PyArray_NDIM(arr) != 1 || PyArray_DIM(arr, 0) != n) {
    PyObject* shape = PyObject_GetAttrString((PyObject*)arr, "shape");
    PyErr_Format(PyExc_ValueError, "%s: expected shape (%zd,), got %R", name, (Py_ssize_t)n,
                 shape);
    Py_XDECREF(shape);
    Py_DECREF(arr);
    return NULL;
  }
  if (finite && check_finite(arr, name)) {
    Py_DECREF(arr);
    return NULL;
  }
  return arr;
}

PyArrayObject* ucp_matrix(PyObject* obj, npy_intp rows, npy_intp cols, const char* name,
                          int finite)
{
  PyArrayObject* arr = as_real_array(obj, name);
  if (!arr) return NULL;
  if (PyArray_NDIM(arr) != 2 || (rows >= 0 && PyArray_DIM(arr, 0) != rows) ||
      PyArray_DIM(arr, 1) != cols) {
    PyObject* shape = PyObject_GetAttrString((PyObject*)arr, "shape");
    if (rows >= 0)
      PyErr_Format(PyExc_ValueError, "%s: expected shape (%zd, %zd), got %R", name,
                   (Py_ssize_t)rows, (Py_ssize_t)cols, shape);
    else
      PyErr_Format(PyExc_ValueError, "%s: expected shape (n, %zd), got %R", name,
                   (Py_ssize_t)cols, shape);
    Py_XDECREF(shape);
    Py_DECREF(arr);
    return NULL;
  }
  if (finite && check_finite(arr, name)) {
    Py_DECREF(arr);
    return NULL;
  }
  return arr;
}

PyArrayObject* ucp_zeros(npy_intp n)
{
  return (PyArrayObject*)PyArray_ZEROS(1, &n, NPY_FLOAT64, 0);
}

PyObject* ucp_raise(ucStatus st, const char* where)
{
  switch (st) {
  case UC_ERR_NONFINITE:
    PyErr_Format(PyExc_FloatingPointError, "%s: the state became non-finite (NaN or inf)", where);
    break;
  case UC_ERR_SOLVE:
    PyErr_Format(PyExc_FloatingPointError,
                 "%s: the mass matrix or constraint Schur complement is not positive definite "
                 "(the coordinates are singular at |gamma| = pi/2)", where);
    break;
  case UC_ERR_PROJECTION:
    PyErr_Format(PyExc_FloatingPointError, "%s: loop closure could not be restored", where);
    break;
  case UC_ERR_FALL:
    PyErr_Format(PyExc_RuntimeError, "%s: the unicycle fell past the tilt limit", where);
    break;
  case UC_ERR_PARAM:
    PyErr_Format(PyExc_ValueError,
                 "%s: params out of range (masses and lengths must be > 0; inertias and "
                 "friction >= 0; all finite)", where);
    break;
  case UC_ERR_ASSEMBLY:
    PyErr_Format(PyExc_ValueError,
                 "%s: the leg loops cannot close (need |2 e2 - 2 e4| < e1 - e3 and "
                 "e1 + e3 < 2 e2 + 2 e4)", where);
    break;
  default:
    PyErr_Format(PyExc_ValueError, "%s: invalid argument", where);
  }
  return NULL;
}

int ucp_model_from_params(PyObject* params, ucModel* m)
{
  PyArrayObject* p = ucp_vector(params, UC_NPARAM, "params", 0);
  if (!p) return -1;
  ucStatus st = uc_model_init(m, (const ucParams*)PyArray_DATA(p));
  Py_DECREF(p);
  if (st != UC_OK) {
    ucp_raise(st, "params");
    return -1;
  }
  return 0;
}

/* ------------------------------------------------------------ Model */

typedef struct {
  PyObject_HEAD
  ucModel model;
} ModelObject;

static int Model_init(ModelObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"params", NULL};
  PyObject* params = NULL;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "O:Model", kwlist, &params)) return -1;
  return ucp_model_from_params(params, &self->model);
}

#define DEF_VEC(var, obj, n, name)                        \
  var = ucp_vector(obj, n, name, 1);                      \
  if (!var) goto done

static PyObject* Model_accelerations(ModelObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"q", "qd", "Q", NULL};
  PyObject *oq, *oqd, *oQ, *res = NULL;
  PyArrayObject *q = NULL, *qd = NULL, *Q = NULL, *qdd = NULL, *lam = NULL;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "OOO:accelerations", kwlist, &oq, &oqd, &oQ))
    return NULL;
  DEF_VEC(q, oq, UC_NQ, "q");
  DEF_VEC(qd, oqd, UC_NQ, "qd");
  DEF_VEC(Q, oQ, UC_NQ, "Q");
  qdd = ucp_zeros(UC_NQ);
  lam = ucp_zeros(UC_NC);
  if (!qdd || !lam) goto done;
  ucStatus st;
  Py_BEGIN_ALLOW_THREADS
  st = uc_accelerations(&self->model, PyArray_DATA(q), PyArray_DATA(qd), PyArray_DATA(Q),
                        PyArray_DATA(qdd), PyArray_DATA(lam));
  Py_END_ALLOW_THREADS
  if (st != UC_OK) {
    ucp_raise(st, "accelerations");
    goto done;
  }
  res = PyTuple_Pack(2, qdd, lam);
done:
  Py_XDECREF(q);
  Py_XDECREF(qd);
  Py_XDECREF(Q);
  Py_XDECREF(qdd);
  Py_XDECREF(lam);
  return res;
}

static PyObject* Model_step(ModelObject* self, PyObject* const* args, Py_ssize_t nargs,
                            PyObject* kwnames)
{
  /* vectorcall-style parsing by hand: this is the per-call hot path */
  PyObject* a[5] = {NULL, NULL, NULL, NULL, NULL};
  static const char* names[5] = {"q", "qd", "Q", "dt", "substeps"};
  PyObject* res = NULL;
  PyArrayObject *q = NULL, *qd = NULL, *Q = NULL, *xq = NULL, *xqd = NULL;
  Py_ssize_t nkw = kwnames ? PyTuple_GET_SIZE(kwnames) : 0;
  if (nargs > 5) {
    PyErr_SetString(PyExc_TypeError, "step() takes at most 5 arguments (q, qd, Q, dt, substeps)");
    return NULL;
  }
  for (Py_ssize_t i = 0; i < nargs; i++) a[i] = args[i];
  for (Py_ssize_t k = 0; k < nkw; k++) {
    const char* key = PyUnicode_AsUTF8(PyTuple_GET_ITEM(kwnames, k));
    int found = 0;
    for (int i = 0; key && i < 5; i++)
      if (!strcmp(key, names[i])) {
        if (a[i]) {
          PyErr_Format(PyExc_TypeError, "step() got multiple values for argument '%s'", key);
          return NULL;
        }
        a[i] = args[nargs + k];
        found = 1;
      }
    if (!found) {
      PyErr_Format(PyExc_TypeError, "step() got an unexpected keyword argument '%s'", key);
      return NULL;
    }
  }
  for (int i = 0; i < 4; i++)
    if (!a[i]) {
      PyErr_Format(PyExc_TypeError, "step() missing required argument '%s'", names[i]);
      return NULL;
    }
  double dt = PyFloat_AsDouble(a[3]);
  if (dt == -1.0 && PyErr_Occurred()) {
    PyErr_Clear();
    PyErr_SetString(PyExc_TypeError, "dt: expected a number");
    return NULL;
  }
  if (!(dt > 0) || !isfinite(dt)) {
    PyErr_Format(PyExc_ValueError, "dt: expected a finite time step > 0, got %R", a[3]);
    return NULL;
  }
  long substeps = 1;
  if (a[4]) {
    if (!PyLong_Check(a[4])) {
      PyErr_SetString(PyExc_TypeError, "substeps: expected an int");
      return NULL;
    }
    substeps = PyLong_AsLong(a[4]);
    if (substeps < 1 || substeps > 1000000) {
      if (!PyErr_Occurred())
        PyErr_Format(PyExc_ValueError, "substeps: expected 1 <= substeps <= 1000000, got %ld",
                     substeps);
      return NULL;
    }
  }
  DEF_VEC(q, a[0], UC_NQ, "q");
  DEF_VEC(qd, a[1], UC_NQ, "qd");
  DEF_VEC(Q, a[2], UC_NQ, "Q");
  xq = ucp_zeros(UC_NQ);
  xqd = ucp_zeros(UC_NQ);
  if (!xq || !xqd) goto done;
  double x[UC_NX];
  memcpy(x, PyArray_DATA(q), sizeof(double) * UC_NQ);
  memcpy(x + UC_NQ, PyArray_DATA(qd), sizeof(double) * UC_NQ);
  ucStatus st;
  Py_BEGIN_ALLOW_THREADS
  st = uc_step(&self->model, x, PyArray_DATA(Q), dt, (int)substeps);
  Py_END_ALLOW_THREADS
  if (st != UC_OK) {
    ucp_raise(st, "step");
    goto done;
  }
  memcpy(PyArray_DATA(xq), x, sizeof(double) * UC_NQ);
  memcpy(PyArray_DATA(xqd), x + UC_NQ, sizeof(double) * UC_NQ);
  res = PyTuple_Pack(2, xq, xqd);
done:
  Py_XDECREF(q);
  Py_XDECREF(qd);
  Py_XDECREF(Q);
  Py_XDECREF(xq);
  Py_XDECREF(xqd);
  return res;
}

/* methods of the form f(q) -> array and f(q, qd) -> array */
typedef void (*q_fn)(const ucModel*, const double*, double*);
typedef void (*qqd_fn)(const ucModel*, const double*, const double*, double*);

static PyObject* call_q(ModelObject* self, PyObject* oq, q_fn f, npy_intp rows, npy_intp cols)
{
  PyArrayObject* q = ucp_vector(oq, UC_NQ, "q", 1);
  if (!q) return NULL;
  npy_intp dims[2] = {rows, cols};
  PyArrayObject* out = (PyArrayObject*)PyArray_ZEROS(cols ? 2 : 1, dims, NPY_FLOAT64, 0);
  if (out) f(&self->model, PyArray_DATA(q), PyArray_DATA(out));
  Py_DECREF(q);
  return (PyObject*)out;
}

static PyObject* call_qqd(ModelObject* self, PyObject* args, const char* fmt, qqd_fn f,
                          npy_intp n)
{
  PyObject *oq, *oqd;
  if (!PyArg_ParseTuple(args, fmt, &oq, &oqd)) return NULL;
  PyArrayObject *q = NULL, *qd = NULL, *out = NULL;
  DEF_VEC(q, oq, UC_NQ, "q");
  DEF_VEC(qd, oqd, UC_NQ, "qd");
  out = ucp_zeros(n);
  if (out) f(&self->model, PyArray_DATA(q), PyArray_DATA(qd), PyArray_DATA(out));
done:
  Py_XDECREF(q);
  Py_XDECREF(qd);
  return (PyObject*)out;
}

static PyObject* Model_mass_matrix(ModelObject* self, PyObject* oq)
{
  return call_q(self, oq, uc_mass_matrix, UC_NQ, UC_NQ);
}

static PyObject* Model_constraint_jacobian(ModelObject* self, PyObject* oq)
{
  return call_q(self, oq, uc_constraint_jacobian, UC_NC, UC_NQ);
}

static PyObject* Model_loop_residual(ModelObject* self, PyObject* oq)
{
  return call_q(self, oq, uc_loop_residual, UC_NLOOP, 0);
}

static PyObject* Model_bias(ModelObject* self, PyObject* args)
{
  return call_qqd(self, args, "OO:bias", uc_bias, UC_NQ);
}

static PyObject* Model_constraint_bias(ModelObject* self, PyObject* args)
{
  return call_qqd(self, args, "OO:constraint_bias", uc_constraint_bias, UC_NC);
}

static PyObject* Model_energy(ModelObject* self, PyObject* args)
{
  PyObject *oq, *oqd, *res = NULL;
  if (!PyArg_ParseTuple(args, "OO:energy", &oq, &oqd)) return NULL;
  PyArrayObject *q = NULL, *qd = NULL;
  DEF_VEC(q, oq, UC_NQ, "q");
  DEF_VEC(qd, oqd, UC_NQ, "qd");
  res = PyFloat_FromDouble(uc_energy(&self->model, PyArray_DATA(q), PyArray_DATA(qd)));
done:
  Py_XDECREF(q);
  Py_XDECREF(qd);
  return res;
}

static PyObject* Model_assemble(ModelObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"psi", "beta", "alpha", "gamma", "eta", "x0", "y0", NULL};
  double v[7] = {0, 0, 0, 0, 0, 0, 0};
  if (!PyArg_ParseTupleAndKeywords(args, kw, "|ddddddd:assemble", kwlist, &v[0], &v[1], &v[2],
                                   &v[3], &v[4], &v[5], &v[6]))
    return NULL;
  for (int i = 0; i < 7; i++)
    if (!isfinite(v[i])) {
      PyErr_Format(PyExc_ValueError, "%s: expected a finite angle or position", kwlist[i]);
      return NULL;
    }
  PyArrayObject* q = ucp_zeros(UC_NQ);
  if (!q) return NULL;
  ucStatus st = uc_assemble(&self->model, v[0], v[1], v[2], v[3], v[4], v[5], v[6],
                            PyArray_DATA(q));
  if (st != UC_OK) {
    Py_DECREF(q);
    return ucp_raise(st, "assemble");
  }
  return (PyObject*)q;
}

static PyObject* Model_complete_velocity(ModelObject* self, PyObject* args)
{
  PyObject *oq, *oqd;
  if (!PyArg_ParseTuple(args, "OO:complete_velocity", &oq, &oqd)) return NULL;
  PyArrayObject *q = NULL, *qd = NULL, *out = NULL;
  DEF_VEC(q, oq, UC_NQ, "q");
  DEF_VEC(qd, oqd, UC_NQ, "qd");
  out = (PyArrayObject*)PyArray_NewCopy(qd, NPY_CORDER);
  if (!out) goto done;
  ucStatus st = uc_complete_velocity(&self->model, PyArray_DATA(q), PyArray_DATA(out));
  if (st != UC_OK) {
    Py_CLEAR(out);
    ucp_raise(st, "complete_velocity");
  }
done:
  Py_XDECREF(q);
  Py_XDECREF(qd);
  return (PyObject*)out;
}

static PyObject* Model_project(ModelObject* self, PyObject* args)
{
  PyObject *oq, *oqd, *res = NULL;
  if (!PyArg_ParseTuple(args, "OO:project", &oq, &oqd)) return NULL;
  PyArrayObject *q = NULL, *qd = NULL, *xq = NULL, *xqd = NULL;
  DEF_VEC(q, oq, UC_NQ, "q");
  DEF_VEC(qd, oqd, UC_NQ, "qd");
  double x[UC_NX];
  memcpy(x, PyArray_DATA(q), sizeof(double) * UC_NQ);
  memcpy(x + UC_NQ, PyArray_DATA(qd), sizeof(double) * UC_NQ);
  ucStatus st = uc_project(&self->model, x);
  if (st != UC_OK) {
    ucp_raise(st, "project");
    goto done;
  }
  xq = ucp_zeros(UC_NQ);
  xqd = ucp_zeros(UC_NQ);
  if (!xq || !xqd) goto done;
  memcpy(PyArray_DATA(xq), x, sizeof(double) * UC_NQ);
  memcpy(PyArray_DATA(xqd), x + UC_NQ, sizeof(double) * UC_NQ);
  res = PyTuple_Pack(2, xq, xqd);
done:
  Py_XDECREF(q);
  Py_XDECREF(qd);
  Py_XDECREF(xq);
  Py_XDECREF(xqd);
  return res;
}

static PyObject* Model_get_rho0(ModelObject* self, void* closure)
{
  (void)closure;
  return PyFloat_FromDouble(self->model.rho0);
}

static PyMethodDef Model_methods[] = {
  {"accelerations", (PyCFunction)(void (*)(void))Model_accelerations,
   METH_VARARGS | METH_KEYWORDS,
   "accelerations(q, qd, Q) -> (qdd, lam): constrained forward dynamics,\n"
   "M qdd + h = Q + A^T lam, A qdd = -Adot qd."},
  {"step", (PyCFunction)(void (*)(void))Model_step, METH_FASTCALL | METH_KEYWORDS,
   "step(q, qd, Q, dt, substeps=1) -> (q, qd): Runge-Kutta-Gill with Q held,\n"
   "each substep followed by constraint projection."},
  {"energy", (PyCFunction)Model_energy, METH_VARARGS, "energy(q, qd) -> kinetic + potential"},
  {"mass_matrix", (PyCFunction)Model_mass_matrix, METH_O, "mass_matrix(q) -> M (11, 11)"},
  {"bias", (PyCFunction)Model_bias, METH_VARARGS,
   "bias(q, qd) -> h (11): Coriolis, centrifugal, gravity, friction"},
  {"constraint_jacobian", (PyCFunction)Model_constraint_jacobian, METH_O,
   "constraint_jacobian(q) -> A (6, 11): loop rows c1..c4, then x and y rolling"},
  {"constraint_bias", (PyCFunction)Model_constraint_bias, METH_VARARGS,
   "constraint_bias(q, qd) -> Adot qd (6)"},
  {"loop_residual", (PyCFunction)Model_loop_residual, METH_O, "loop_residual(q) -> c (4)"},
  {"assemble", (PyCFunction)(void (*)(void))Model_assemble, METH_VARARGS | METH_KEYWORDS,
   "assemble(psi=0, beta=0, alpha=0, gamma=0, eta=0, x0=0, y0=0) -> q with both loops\n"
   "closed, knees in front."},
  {"complete_velocity", (PyCFunction)Model_complete_velocity, METH_VARARGS,
   "complete_velocity(q, qd) -> qd with x0', y0', th1'..th4' solved from the free rates."},
  {"project", (PyCFunction)Model_project, METH_VARARGS,
   "project(q, qd) -> (q, qd) back on c(q) = 0 and A(q) qd = 0."},
  {NULL, NULL, 0, NULL},
};

static PyGetSetDef Model_getset[] = {
  {"rho0", (getter)Model_get_rho0, NULL, "PATTERN 1 geometry angle rho0 of eq. (20)", NULL},
  {NULL, NULL, NULL, NULL, NULL},
};

static PyTypeObject ModelType = {
  PyVarObject_HEAD_INIT(NULL, 0)
  .tp_name = "unicycle._core.Model",
  .tp_basicsize = sizeof(ModelObject),
  .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_BASETYPE,
  .tp_doc = "Model(params): the constant model of one unicycle (params: 37 float64).",
  .tp_new = PyType_GenericNew,
  .tp_init = (initproc)Model_init,
  .tp_methods = Model_methods,
  .tp_getset = Model_getset,
};

const ucModel* ucp_model_of(PyObject* obj)
{
  if (PyObject_TypeCheck(obj, &ModelType)) return &((ModelObject*)obj)->model;
  PyErr_Format(PyExc_TypeError, "model: expected unicycle.Model, got %s", Py_TYPE(obj)->tp_name);
  return NULL;
}

/* ------------------------------------------------------------ module */

static PyObject* mod_default_params(PyObject* self, PyObject* noargs)
{
  (void)self;
  (void)noargs;
  PyArrayObject* out = ucp_zeros(UC_NPARAM);
  if (!out) return NULL;
  ucParams p = uc_default_params();
  memcpy(PyArray_DATA(out), &p, sizeof p);
  return (PyObject*)out;
}

static int parse_actuation(PyObject* o, ucActuation* act)
{
  long v = PyLong_AsLong(o);
  if (v == -1 && PyErr_Occurred()) return -1;
  if (uc_actuation_size((ucActuation)v) == 0 || v < 0) {
    PyErr_Format(PyExc_ValueError, "actuation: unknown code %ld", v);
    return -1;
  }
  *act = (ucActuation)v;
  return 0;
}

static PyObject* mod_actuate(PyObject* self, PyObject* args)
{
  (void)self;
  PyObject *oact, *ou;
  ucActuation act;
  if (!PyArg_ParseTuple(args, "OO:actuate", &oact, &ou)) return NULL;
  if (parse_actuation(oact, &act)) return NULL;
  PyArrayObject* u = ucp_vector(ou, uc_actuation_size(act), "u", 1);
  if (!u) return NULL;
  PyArrayObject* Q = ucp_zeros(UC_NQ);
  if (Q) uc_actuate(act, PyArray_DATA(u), PyArray_DATA(Q));
  Py_DECREF(u);
  return (PyObject*)Q;
}

static PyMethodDef module_methods[] = {
  {"default_params", mod_default_params, METH_NOARGS, "Table 1 as 37 float64."},
  {"actuate", mod_actuate, METH_VARARGS,
   "actuate(actuation, u) -> Q (11): generalized forces of motor torques."},
  {NULL, NULL, 0, NULL},
};

static struct PyModuleDef moduledef = {
  PyModuleDef_HEAD_INIT, "_core", "The unicycle C core (see unicycle.Model).", -1,
  module_methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__core(void);
PyMODINIT_FUNC PyInit__core(void)
{
  import_array();
  if (PyType_Ready(&ModelType) < 0) return NULL;
  PyObject* m = PyModule_Create(&moduledef);
  if (!m) return NULL;
  Py_INCREF(&ModelType);
  if (PyModule_AddObject(m, "Model", (PyObject*)&ModelType) < 0) goto fail;
  if (PyModule_AddIntConstant(m, "NQ", UC_NQ) || PyModule_AddIntConstant(m, "NC", UC_NC) ||
      PyModule_AddIntConstant(m, "NX", UC_NX) || PyModule_AddIntConstant(m, "NPARAM", UC_NPARAM) ||
      PyModule_AddIntConstant(m, "PATTERN1", UC_ACT_PATTERN1) ||
      PyModule_AddIntConstant(m, "PATTERN2", UC_ACT_PATTERN2) ||
      PyModule_AddIntConstant(m, "ALL", UC_ACT_ALL))
    goto fail;
  if (ucp_add_batch_type(m) < 0 || ucp_add_control(m) < 0 || ucp_add_task_type(m) < 0 ||
      ucp_add_jacobian(m) < 0 || ucp_add_plan(m) < 0)
    goto fail;
  return m;
fail:
  Py_DECREF(m);
  return NULL;
}
