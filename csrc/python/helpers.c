/* helpers.c -- what every binding file uses: one array conversion, one
 * status -> exception map, views, models and controllers from Python. */
#include "binding.h"

#include <math.h>
#include <string.h>

PyTypeObject *ucp_batch_type, *ucp_model_type;

const ucModel* ucp_model_of(PyObject* obj)
{
  if (ucp_model_type && PyObject_TypeCheck(obj, ucp_model_type))
    return &((ModelObject*)obj)->model;
  PyErr_Format(PyExc_TypeError, "model: expected unicycle.Model, got %s", Py_TYPE(obj)->tp_name);
  return NULL;
}

static PyArrayObject* as_real_array(PyObject* obj, const char* name, int flags)
{
  PyObject* type_error = flags & UCP_ACTIONS ? PyExc_ValueError : PyExc_TypeError;
  PyArrayObject* raw = (PyArrayObject*)PyArray_FROM_O(obj);
  if (!raw) {
    PyErr_Clear();
    PyErr_Format(type_error, "%s: expected an array of real numbers, got %s", name,
                 Py_TYPE(obj)->tp_name);
    return NULL;
  }
  int t = PyArray_TYPE(raw);
  if (!(PyTypeNum_ISINTEGER(t) || PyTypeNum_ISFLOAT(t) ||
        (flags & UCP_ACTIONS && PyTypeNum_ISBOOL(t))) || PyTypeNum_ISCOMPLEX(t)) {
    PyErr_Format(type_error, "%s: expected real numbers (int or float), got dtype %s", name,
                 PyArray_DESCR(raw)->typeobj->tp_name);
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

PyArrayObject* ucp_array(PyObject* obj, npy_intp rows, npy_intp cols, const char* name,
                         int flags)
{
  PyArrayObject* arr;
  if (PyArray_CheckExact(obj) && PyArray_TYPE((PyArrayObject*)obj) == NPY_FLOAT64 &&
      PyArray_ISCARRAY_RO((PyArrayObject*)obj)) { /* already what the core wants */
    Py_INCREF(obj);
    arr = (PyArrayObject*)obj;
  } else if (!(arr = as_real_array(obj, name, flags))) {
    return NULL;
  }
  int ok = cols ? PyArray_NDIM(arr) == 2 && (rows < 0 || PyArray_DIM(arr, 0) == rows) &&
                      PyArray_DIM(arr, 1) == cols
                : PyArray_NDIM(arr) == 1 && PyArray_DIM(arr, 0) == rows;
  if (!ok) {
    PyObject* shape = PyObject_GetAttrString((PyObject*)arr, "shape");
    if (!cols)
      PyErr_Format(PyExc_ValueError, "%s: expected shape (%zd,), got %R", name,
                   (Py_ssize_t)rows, shape);
    else if (rows >= 0)
      PyErr_Format(PyExc_ValueError, "%s: expected shape (%zd, %zd), got %R", name,
                   (Py_ssize_t)rows, (Py_ssize_t)cols, shape);
    else
      PyErr_Format(PyExc_ValueError, "%s: expected shape (n, %zd), got %R", name,
                   (Py_ssize_t)cols, shape);
    Py_XDECREF(shape);
    Py_DECREF(arr);
    return NULL;
  }
  const double* d = PyArray_DATA(arr);
  for (npy_intp i = 0; flags & UCP_FINITE && i < PyArray_SIZE(arr); i++)
    if (!isfinite(d[i])) {
      PyObject* v = PyFloat_FromDouble(d[i]); /* %R borrows: released after formatting */
      if (v)
        PyErr_Format(PyExc_ValueError, "%s: expected finite values, element %zd is %R", name,
                     (Py_ssize_t)i, v);
      Py_XDECREF(v);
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
  PyObject* type = PyExc_ValueError; /* params, assembly, argument */
  if (st == UC_ERR_NONFINITE || st == UC_ERR_SOLVE || st == UC_ERR_PROJECTION)
    type = PyExc_FloatingPointError;
  else if (st == UC_ERR_MEMORY)
    type = PyExc_MemoryError;
  const char* what = uc_status_meaning(st);
  PyErr_Format(type, "%s: %s", where, what ? what : "unknown status");
  return NULL;
}

int ucp_model_from_params(PyObject* params, ucModel* m)
{
  PyArrayObject* p = ucp_vector(params, UC_NPARAM, "params", 0);
  if (!p) return -1;
  ucStatus st = uc_model_init(m, (const ucParams*)PyArray_DATA(p));
  Py_DECREF(p);
  return st == UC_OK ? 0 : (ucp_raise(st, "params"), -1);
}

PyObject* ucp_view(PyObject* owner, int nd, npy_intp* dims, npy_intp* strides, int type,
                   void* data, int writable)
{
  PyObject* a = PyArray_New(&PyArray_Type, nd, dims, type, strides, data, 0,
                            NPY_ARRAY_ALIGNED | (writable ? NPY_ARRAY_WRITEABLE : 0), NULL);
  if (!a) return NULL;
  Py_INCREF(owner);
  if (PyArray_SetBaseObject((PyArrayObject*)a, owner) < 0) {
    Py_DECREF(a);
    return NULL;
  }
  return a;
}

PyArrayObject* ucp_reset_mask(PyObject* obj, size_t n)
{
  PyArrayObject* mask = (PyArrayObject*)PyArray_FROM_O(obj);
  if (!mask) return NULL;
  if (PyArray_TYPE(mask) != NPY_BOOL) {
    PyErr_Format(PyExc_TypeError, "reset_mask: expected a bool array, got dtype %s",
                 PyArray_DESCR(mask)->typeobj->tp_name);
    Py_DECREF(mask);
    return NULL;
  }
  if (PyArray_NDIM(mask) != 1 || PyArray_DIM(mask, 0) != (npy_intp)n) {
    PyErr_Format(PyExc_ValueError, "reset_mask: expected shape (%zu,)", n);
    Py_DECREF(mask);
    return NULL;
  }
  Py_SETREF(mask, (PyArrayObject*)PyArray_FROM_OTF((PyObject*)mask, NPY_BOOL,
                                                   NPY_ARRAY_IN_ARRAY));
  return mask;
}

int ucp_batch_ready(BatchObject* self)
{
  if (!self->b.x || self->busy)
    return PyErr_SetString(PyExc_RuntimeError, self->b.x
                                          ? "Batch: another thread is stepping this batch"
                                          : "Batch: not initialized"), -1;
  return 0;
}

/* controller.<name> as rows x cols doubles (rows = 0: one number) */
static int get_doubles(PyObject* obj, const char* name, npy_intp rows, npy_intp cols, double* out)
{
  char what[64];
  snprintf(what, sizeof what, "controller.%s", name);
  PyObject* v = PyObject_GetAttrString(obj, name);
  if (v && !rows && ((*out = PyFloat_AsDouble(v)) != -1.0 || !PyErr_Occurred()))
    return Py_DECREF(v), 0;
  if (!rows) {
    if (v) PyErr_Format(PyExc_TypeError, "%s: expected a number", what);
    Py_XDECREF(v);
    return -1;
  }
  PyArrayObject* a = v ? ucp_array(v, rows, cols, what, UCP_FINITE) : NULL;
  if (a) memcpy(out, PyArray_DATA(a), sizeof(double) * (size_t)PyArray_SIZE(a));
  Py_XDECREF(v);
  Py_XDECREF(a);
  return a ? 0 : -1;
}

int ucp_controller_from_object(PyObject* obj, ucController* c)
{
  static const char* kinds[] = {"none", "pattern1", "pattern2", "linear"};
  memset(c, 0, sizeof *c);
  PyObject* kind = PyObject_GetAttrString(obj, "kind");
  if (!kind) return -1;
  const char* k = PyUnicode_Check(kind) ? PyUnicode_AsUTF8(kind) : NULL;
  for (int i = 0; k && i < 4; i++)
    if (!strcmp(k, kinds[i])) c->kind = (ucControlKind)(i + 10); /* found: 10 + kind */
  Py_DECREF(kind);
  if (c->kind < 10)
    return PyErr_SetString(PyExc_ValueError,
                  "controller.kind: expected 'none', 'pattern1', 'pattern2' or 'linear'"), -1;
  c->kind = (ucControlKind)(c->kind - 10);
  PyObject* act = PyObject_GetAttrString(obj, "actuation_code");
  long a = act ? PyLong_AsLong(act) : -1;
  Py_XDECREF(act);
  if (a < 0 || uc_actuation_size((ucActuation)a) == 0) {
    PyErr_Clear();
    PyErr_SetString(PyExc_ValueError, "controller.actuation_code: unknown actuation");
    return -1;
  }
  c->actuation = (ucActuation)a;
  npy_intp nu = uc_actuation_size(c->actuation);
  if (c->kind == UC_CTRL_LINEAR)
    return get_doubles(obj, "u0", nu, 0, c->u0) || get_doubles(obj, "xref", UC_NX, 0, c->xref) ||
                   get_doubles(obj, "K", nu, UC_NX, c->K) ? -1 : 0;
  static const char* gains[] = {"A", "w", "kp1", "ki1", "kp2", "ki2"};
  double* g[] = {&c->A, &c->w, &c->kp1, &c->ki1, &c->kp2, &c->ki2};
  for (int i = 0; c->kind != UC_CTRL_NONE && i < 6; i++)
    if (get_doubles(obj, gains[i], 0, 0, g[i])) return -1;
  return 0;
}

int ucp_args(PyObject* const* args, Py_ssize_t nargs, PyObject* kwnames, const char* fn,
             const char* const* names, int n, int required, PyObject** out)
{
  if (nargs > n) return PyErr_Format(PyExc_TypeError, "%s() takes at most %d arguments", fn, n), -1;
  for (int i = 0; i < n; i++) out[i] = i < nargs ? args[i] : NULL;
  for (Py_ssize_t k = 0; kwnames && k < PyTuple_GET_SIZE(kwnames); k++) {
    const char* key = PyUnicode_AsUTF8(PyTuple_GET_ITEM(kwnames, k));
    int i = 0;
    while (key && i < n && strcmp(key, names[i])) i++;
    if (!key || i == n)
      return PyErr_Format(PyExc_TypeError, "%s() got an unexpected keyword argument '%s'", fn,
                          key ? key : "?"), -1;
    if (out[i])
      return PyErr_Format(PyExc_TypeError, "%s() got multiple values for argument '%s'", fn,
                          key), -1;
    out[i] = args[nargs + k];
  }
  for (int i = 0; i < required; i++)
    if (!out[i])
      return PyErr_Format(PyExc_TypeError, "%s() missing required argument '%s'", fn, names[i]), -1;
  return 0;
}

int ucp_state(PyObject* oq, PyObject* oqd, double* x)
{
  PyArrayObject* q = ucp_vector(oq, UC_NQ, "q", 1);
  PyArrayObject* qd = q ? ucp_vector(oqd, UC_NQ, "qd", 1) : NULL;
  if (qd) {
    memcpy(x, PyArray_DATA(q), sizeof(double) * UC_NQ);
    memcpy(x + UC_NQ, PyArray_DATA(qd), sizeof(double) * UC_NQ);
  }
  Py_XDECREF(q);
  Py_XDECREF(qd);
  return qd ? 0 : -1;
}

PyObject* ucp_state_tuple(const double* x)
{
  PyArrayObject *q = ucp_zeros(UC_NQ), *qd = ucp_zeros(UC_NQ);
  if (q && qd) {
    memcpy(PyArray_DATA(q), x, sizeof(double) * UC_NQ);
    memcpy(PyArray_DATA(qd), x + UC_NQ, sizeof(double) * UC_NQ);
  }
  PyObject* res = q && qd ? PyTuple_Pack(2, q, qd) : NULL;
  Py_XDECREF(q);
  Py_XDECREF(qd);
  return res;
}
