/* helpers.c -- what every binding file uses: one array conversion, one
 * status -> exception map, views, models and controllers from Python, and
 * the table-driven call (ucp_call). */
#include "binding.h"

#include <math.h>
#include <stddef.h>
#include <string.h>

PyTypeObject *ucp_batch_type, *ucp_model_type;

const ucModel* ucp_model_of(PyObject* obj)
{
  if (ucp_model_type && PyObject_TypeCheck(obj, ucp_model_type))
    return &((ModelObject*)obj)->model;
  PyErr_Format(PyExc_TypeError, "model: expected unicycle.Model, got %s", Py_TYPE(obj)->tp_name);
  return NULL;
}

PyArrayObject* ucp_array(PyObject* obj, npy_intp rows, npy_intp cols, const char* name,
                         int flags)
{
  PyArrayObject *arr = (PyArrayObject*)obj, *raw;
  PyObject* type_error = flags & UCP_ACTIONS ? PyExc_ValueError : PyExc_TypeError;
  if (PyArray_CheckExact(obj) && PyArray_TYPE(arr) == NPY_FLOAT64 && PyArray_ISCARRAY_RO(arr)) {
    Py_INCREF(obj); /* already what the core wants */
  } else if (!(raw = (PyArrayObject*)PyArray_FROM_O(obj))) {
    PyErr_Clear();
    return PyErr_Format(type_error, "%s: expected an array of real numbers, got %s", name,
                        Py_TYPE(obj)->tp_name), NULL;
  } else {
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
    arr = (PyArrayObject*)PyArray_FROM_OTF((PyObject*)raw, NPY_FLOAT64,
                                           NPY_ARRAY_IN_ARRAY | NPY_ARRAY_FORCECAST);
    Py_DECREF(raw);
    if (!arr) return NULL;
  }
  if (cols ? PyArray_NDIM(arr) != 2 || (rows >= 0 && PyArray_DIM(arr, 0) != rows) ||
                 PyArray_DIM(arr, 1) != cols
           : PyArray_NDIM(arr) != 1 || PyArray_DIM(arr, 0) != rows) {
    char want[64];
    if (!cols) snprintf(want, sizeof want, "(%zd,)", (Py_ssize_t)rows);
    else if (rows >= 0) snprintf(want, sizeof want, "(%zd, %zd)", (Py_ssize_t)rows, (Py_ssize_t)cols);
    else snprintf(want, sizeof want, "(n, %zd)", (Py_ssize_t)cols);
    PyObject* shape = PyObject_GetAttrString((PyObject*)arr, "shape");
    PyErr_Format(PyExc_ValueError, "%s: expected shape %s, got %R", name, want, shape);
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

int ucp_read(PyObject* obj, npy_intp n, const char* name, double* out, int finite)
{
  PyArrayObject* a = ucp_vector(obj, n, name, finite);
  if (a) memcpy(out, PyArray_DATA(a), sizeof(double) * (size_t)n);
  Py_XDECREF(a);
  return a ? 0 : -1;
}

PyObject* ucp_new(npy_intp d0, npy_intp d1, int type)
{
  npy_intp d[2] = {d0, d1};
  return PyArray_SimpleNew(d1 ? 2 : 1, d, type);
}

PyObject* ucp_raise(ucStatus st, const char* where)
{
  PyObject* type = PyExc_ValueError; /* params, assembly, argument */
  if (st == UC_ERR_NONFINITE || st == UC_ERR_SOLVE || st == UC_ERR_PROJECTION)
    type = PyExc_FloatingPointError;
  else if (st == UC_ERR_MEMORY)
    type = PyExc_MemoryError;
  const char* what = uc_status_meaning(st);
  return PyErr_Format(type, "%s: %s", where, what ? what : "unknown status");
}

int ucp_model_from_params(PyObject* params, ucModel* m)
{
  ucParams p; /* 37 doubles (csrc/model.c asserts the layout) */
  if (ucp_read(params, UC_NPARAM, "params", (double*)&p, 0)) return -1;
  ucStatus st = uc_model_init(m, &p);
  return st == UC_OK ? 0 : (ucp_raise(st, "params"), -1);
}

PyObject* ucp_view(PyObject* owner, int nd, npy_intp* dims, npy_intp* strides, int type,
                   void* data, int writable)
{
  PyObject* a = PyArray_New(&PyArray_Type, nd, dims, type, strides, data, 0,
                            NPY_ARRAY_ALIGNED | (writable ? NPY_ARRAY_WRITEABLE : 0), NULL);
  if (a && PyArray_SetBaseObject((PyArrayObject*)a, Py_NewRef(owner)) < 0) Py_CLEAR(a);
  return a;
}

PyArrayObject* ucp_reset_mask(PyObject* obj, size_t n)
{
  PyArrayObject* mask = (PyArrayObject*)PyArray_FROM_O(obj);
  if (mask && PyArray_TYPE(mask) != NPY_BOOL)
    PyErr_Format(PyExc_TypeError, "reset_mask: expected a bool array, got dtype %s",
                 PyArray_DESCR(mask)->typeobj->tp_name);
  else if (mask && (PyArray_NDIM(mask) != 1 || PyArray_DIM(mask, 0) != (npy_intp)n))
    PyErr_Format(PyExc_ValueError, "reset_mask: expected shape (%zu,)", n);
  else if (mask) {
    Py_SETREF(mask, (PyArrayObject*)PyArray_FROM_OTF((PyObject*)mask, NPY_BOOL,
                                                     NPY_ARRAY_IN_ARRAY));
    return mask;
  }
  Py_XDECREF(mask);
  return NULL;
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
  PyArrayObject* a = NULL;
  if (v && !rows && ((*out = PyFloat_AsDouble(v)) != -1.0 || !PyErr_Occurred()))
    return Py_DECREF(v), 0;
  if (v && !rows) PyErr_Format(PyExc_TypeError, "%s: expected a number", what);
  else if (v && (a = ucp_array(v, rows, cols, what, UCP_FINITE)))
    memcpy(out, PyArray_DATA(a), sizeof(double) * (size_t)PyArray_SIZE(a));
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
  int found = -1;
  for (int i = 0; k && i < 4; i++)
    if (!strcmp(k, kinds[i])) found = i;
  Py_DECREF(kind);
  if (found < 0)
    return PyErr_SetString(PyExc_ValueError,
                  "controller.kind: expected 'none', 'pattern1', 'pattern2' or 'linear'"), -1;
  c->kind = (ucControlKind)found;
  PyObject* act = PyObject_GetAttrString(obj, "actuation_code");
  long a = act ? PyLong_AsLong(act) : -1;
  Py_XDECREF(act);
  if (a < 0 || uc_actuation_size((ucActuation)a) == 0) {
    PyErr_Clear();
    return PyErr_SetString(PyExc_ValueError, "controller.actuation_code: unknown actuation"), -1;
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

PyObject* ucp_state_tuple(const double* x)
{
  PyObject *q = ucp_new(UC_NQ, 0, NPY_FLOAT64), *qd = ucp_new(UC_NQ, 0, NPY_FLOAT64);
  PyObject* res = q && qd ? PyTuple_Pack(2, q, qd) : NULL; /* not Py_BuildValue: hot path */
  if (res) {
    memcpy(UCP_DATA(q), x, sizeof(double) * UC_NQ);
    memcpy(UCP_DATA(qd), x + UC_NQ, sizeof(double) * UC_NQ);
  }
  Py_XDECREF(q);
  Py_XDECREF(qd);
  return res;
}

/* a finite double (step: also > 0) from obj, named in the errors */
static int real(PyObject* obj, const char* name, int step, double* out)
{
  double v = PyFloat_AsDouble(obj);
  if (v == -1.0 && PyErr_Occurred())
    return PyErr_Clear(), PyErr_Format(PyExc_TypeError, "%s: expected a number", name), -1;
  if (!isfinite(v) || (step && !(v > 0)))
    return PyErr_Format(PyExc_ValueError, step ? "%s: expected a finite time step > 0, got %R"
                                               : "%s: expected a finite number, got %R",
                        name, obj), -1;
  return *out = v, 0;
}

/* obj as a finite (n,) vector kept in *keep, copied to `to` when not NULL */
static int vec(PyObject* obj, npy_intp n, const char* name, PyArrayObject** keep, double* to)
{
  PyArrayObject* a = *keep = ucp_vector(obj, n, name, 1);
  if (a && to) memcpy(to, PyArray_DATA(a), sizeof(double) * (size_t)n);
  return a ? 0 : -1;
}

int ucp_state(PyObject* oq, PyObject* oqd, double* x)
{
  return ucp_read(oq, UC_NQ, "q", x, 1) || ucp_read(oqd, UC_NQ, "qd", x + UC_NQ, 1) ? -1 : 0;
}

/* one argument of ucp_call by its kind; -1 with the exception */
static int arg(ucpCall* c, char kind, PyObject* o, const char* name, PyArrayObject** keep,
               double* t)
{
  long v = 0;
  switch (kind) {
  case 'M': return (c->m = ucp_model_of(o)) ? 0 : -1;
  case 'P': return c->m = &c->model, ucp_model_from_params(o, &c->model);
  case 'c': return ucp_controller_from_object(o, &c->ctrl) ? -1 : (c->act = c->ctrl.actuation, 0);
  case 'q': return vec(o, UC_NQ, name, keep, c->x);
  case 'v': return vec(o, UC_NQ, name, keep, c->x + UC_NQ);
  case 'Q': return vec(o, UC_NQ, name, keep, NULL) ? -1 : (c->Q = PyArray_DATA(*keep), 0);
  case 'u':
    return vec(o, uc_actuation_size(c->act), name, keep, NULL) ? -1
                                                                : (c->u = PyArray_DATA(*keep), 0);
  case 't': return real(o, name, 0, t);
  case 'd': return real(o, name, 1, &c->dt);
  case 'a':
    if ((v = PyLong_AsLong(o)) == -1 && PyErr_Occurred()) return -1;
    c->act = (ucActuation)v;
    if (v >= 0 && uc_actuation_size(c->act) > 0) return 0;
    return PyErr_Format(PyExc_ValueError, "actuation: unknown code %ld", v), -1;
  default: /* 's' */
    if (!PyLong_Check(o))
      return PyErr_SetString(PyExc_TypeError, "substeps: expected an int"), -1;
    if ((v = PyLong_AsLong(o)) >= 1 && v <= 1000000) return c->substeps = (int)v, 0;
    if (!PyErr_Occurred())
      PyErr_Format(PyExc_ValueError, "substeps: expected 1 <= substeps <= 1000000, got %ld", v);
    return -1;
  }
}

PyObject* ucp_call(PyObject* self, PyObject* const* args, Py_ssize_t nargs, PyObject* kwnames,
                   const ucpFn* fn)
{
  PyObject *a[UCP_MAXARGS], *res = NULL, *out[4] = {NULL, NULL, NULL, NULL};
  PyArrayObject* keep[UCP_MAXARGS] = {NULL};
  char kinds[UCP_MAXARGS + 1];
  int n = 0, required = -1;
  for (const char* p = fn->kinds + (fn->kinds[0] == '@'); *p; p++)
    if (*p == '|') required = n;
    else kinds[n++] = *p;
  ucpCall c;
  memset(&c, 0, offsetof(ucpCall, model));
  c.substeps = 1;
  if (ucp_args(args, nargs, kwnames, fn->name, fn->names, n, required < 0 ? n : required, a) ||
      (fn->kinds[0] == '@' && !(c.m = ucp_model_of(self))))
    return NULL;
  for (int i = 0; i < n; i++)
    if (a[i] && arg(&c, kinds[i], a[i], fn->names[i], &keep[i], &c.t[i])) goto done;
  npy_intp nu = uc_actuation_size(c.act);
  for (int j = 0; j < 4 && fn->out[j][0]; j++) {
    npy_intp d[2];
    for (int e = 0; e < 2; e++)
      d[e] = fn->out[j][e] == -1 ? nu : fn->out[j][e] == -2 ? UC_NZ + nu : fn->out[j][e];
    if (!(out[j] = PyArray_ZEROS(d[1] ? 2 : 1, d, NPY_FLOAT64, 0))) goto done;
    c.o[j] = PyArray_DATA((PyArrayObject*)out[j]);
  }
  PyThreadState* ts = fn->nogil ? PyEval_SaveThread() : NULL; /* the GIL released */
  ucStatus st = fn->f(&c);
  if (ts) PyEval_RestoreThread(ts);
  if (st != UC_OK) ucp_raise(st, fn->name);
  else if (fn->ret == 'x') res = ucp_state_tuple(c.x);
  else if (fn->ret == 'e') res = PyFloat_FromDouble(c.e);
  else if (fn->ret == 'b') res = PyBool_FromLong(c.e != 0);
  else if (!fn->out[1][0]) res = Py_NewRef(out[0]);
  else res = PyTuple_Pack(fn->out[2][0] ? fn->out[3][0] ? 4 : 3 : 2, out[0], out[1], out[2], out[3]);
done:
  for (int j = 0; j < 4; j++) Py_XDECREF(out[j]);
  for (int j = 0; j < UCP_MAXARGS; j++) Py_XDECREF(keep[j]);
  return res;
}
