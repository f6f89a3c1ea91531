/* helpers.c -- what every binding file uses: one array conversion, one
 * status -> exception map, views, models and controllers from Python, and
 * the table-driven call (ucp_call). */
#include "binding.h"

PyTypeObject *ucp_batch_type, *ucp_model_type;

static unsigned long main_thread;
void ucp_note_main_thread(void) { main_thread = PyThread_get_thread_ident(); }

static int poll_signals(void* ctx)
{
  ucpCall* c = ctx;
  if (c->ts) PyEval_RestoreThread(c->ts);
  int r = PyErr_CheckSignals();
  if (c->ts) c->ts = PyEval_SaveThread();
  return r < 0;
}

const ucInterrupt* ucp_interrupt(ucpCall* c)
{
  if (PyThread_get_thread_ident() != main_thread) return NULL;
  c->intr = (ucInterrupt){poll_signals, c};
  return &c->intr;
}

PyArrayObject* ucp_array(PyObject* obj, npy_intp rows, npy_intp cols, const char* name,
                         int flags)
{
  PyArrayObject *arr = (PyArrayObject*)obj, *raw;
  PyObject* type_error = flags & UCP_ACTIONS ? PyExc_ValueError : PyExc_TypeError;
  int to = flags & UCP_BOOL ? NPY_BOOL : flags & UCP_INDEX ? NPY_INT64 : NPY_FLOAT64;
  if (flags & UCP_KEEP32 && PyArray_Check(obj) && PyArray_TYPE(arr) == NPY_FLOAT32)
    to = NPY_FLOAT32;
  if (PyArray_CheckExact(obj) && PyArray_TYPE(arr) == to && PyArray_ISCARRAY_RO(arr)) {
    Py_INCREF(obj); /* already what the core wants */
  } else if (!(raw = (PyArrayObject*)PyArray_FROM_O(obj))) {
    PyErr_Clear();
    return PyErr_Format(type_error, "%s: expected an array of real numbers, got %s", name,
                        Py_TYPE(obj)->tp_name), NULL;
  } else {
    int t = PyArray_TYPE(raw);
    int real = (PyTypeNum_ISINTEGER(t) || PyTypeNum_ISFLOAT(t) ||
                (flags & (UCP_ACTIONS | UCP_ANYSHAPE) && PyTypeNum_ISBOOL(t))) &&
               !PyTypeNum_ISCOMPLEX(t);
    if (to == NPY_BOOL ? !PyTypeNum_ISBOOL(t) : to == NPY_INT64 ? !PyTypeNum_ISINTEGER(t) : !real) {
      PyErr_Format(type_error, "%s: expected %s, got dtype %s", name,
                   to == NPY_BOOL ? "a bool array" : to == NPY_INT64 ? "integer indices"
                                                                     : "real numbers (int or float)",
                   PyArray_DESCR(raw)->typeobj->tp_name);
      Py_DECREF(raw);
      return NULL;
    }
    /* FORCECAST: the dtype is known real, and long double (not 'safe' to cast
     * to double) must be converted like float32 is, not refused by NumPy */
    arr = (PyArrayObject*)PyArray_FROM_OTF((PyObject*)raw, to,
                                           NPY_ARRAY_IN_ARRAY | NPY_ARRAY_FORCECAST);
    Py_DECREF(raw);
    if (!arr) return NULL;
  }
  if (!(flags & UCP_ANYSHAPE) &&
      (cols ? PyArray_NDIM(arr) != 2 || (rows >= 0 && PyArray_DIM(arr, 0) != rows) ||
                  PyArray_DIM(arr, 1) != cols
            : PyArray_NDIM(arr) != 1 || (rows >= 0 && PyArray_DIM(arr, 0) != rows))) {
    char want[24] = "n", tail[24] = ","; /* (rows, cols) or (rows,); rows < 0: n */
    if (rows >= 0) snprintf(want, sizeof want, "%zd", (Py_ssize_t)rows);
    if (cols) snprintf(tail, sizeof tail, ", %zd", (Py_ssize_t)cols);
    PyObject* shape = PyObject_GetAttrString((PyObject*)arr, "shape");
    PyErr_Format(PyExc_ValueError, "%s: expected shape (%s%s), got %R", name, want, tail, shape);
    Py_XDECREF(shape);
    Py_DECREF(arr);
    return NULL;
  }
  const double* d = PyArray_DATA(arr);
  npy_intp size = flags & UCP_FINITE && to == NPY_FLOAT64 ? PyArray_SIZE(arr) : 0; /* once */
  for (npy_intp i = 0; i < size; i++)
    if (!isfinite(d[i])) {
      char env[32] = ""; /* the envs' actions (n, nu): which env, then which torque */
      if (flags & UCP_ACTIONS && cols) snprintf(env, sizeof env, "env %zd ", (Py_ssize_t)(i / cols));
      PyErr_Format(PyExc_ValueError, "%s: expected finite values, %selement %zd is NaN or inf",
                   name, env, (Py_ssize_t)(env[0] ? i % cols : i));
      Py_DECREF(arr);
      return NULL;
    }
  return arr;
}

int ucp_read(PyObject* obj, npy_intp n, const char* name, double* out, int flags)
{
  PyArrayObject* a = (PyArrayObject*)obj;
  int ty = PyArray_Check(obj) ? PyArray_TYPE(a) : -1, ok = 1;
  if ((ty == NPY_FLOAT32 || ty == NPY_FLOAT64) && PyArray_NDIM(a) == 1 && PyArray_DIM(a, 0) == n &&
      PyArray_ISALIGNED(a) && PyArray_ISNOTSWAPPED(a)) { /* read in place: a policy's actions */
    const char* p = PyArray_BYTES(a);
    for (npy_intp k = 0; k < n; k++, p += PyArray_STRIDE(a, 0))
      ok &= isfinite(out[k] = ty == NPY_FLOAT32 ? *(const float*)p : *(const double*)p) != 0;
    if (ok || !(flags & UCP_FINITE)) return 0;
  }
  if ((a = ucp_array(obj, n, 0, name, flags)))
    memcpy(out, PyArray_DATA(a), sizeof(double) * (size_t)n);
  Py_XDECREF(a);
  return a ? 0 : -1;
}

PyObject* ucp_raise(ucStatus st, const char* where)
{
  PyObject* type = PyExc_ValueError; /* params, assembly, argument */
  if (st == UC_ERR_NONFINITE || st == UC_ERR_SOLVE || st == UC_ERR_PROJECTION)
    type = PyExc_FloatingPointError;
  else if (st == UC_ERR_MEMORY)
    type = PyExc_MemoryError;
  else if (st == UC_ERR_INTERRUPTED)
    type = PyExc_KeyboardInterrupt;
  const char* what = uc_status_meaning(st);
  /* e.status, the status's name (None outside the table): what callers tell failures apart by */
  PyObject* e = PyObject_CallFunction(type, "N", PyUnicode_FromFormat("%s: %s", where,
                                                                      what ? what : "unknown status"));
  PyObject* name = Py_BuildValue("s", uc_status_name(st));
  if (e && name && !PyObject_SetAttrString(e, "status", name)) PyErr_SetObject(type, e);
  return Py_XDECREF(e), Py_XDECREF(name), NULL;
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

int ucp_batch_ready(BatchObject* self)
{
  if (!self->b.x || self->busy)
    return PyErr_SetString(PyExc_RuntimeError, self->b.x
                                          ? "Batch: another thread is stepping this batch"
                                          : "Batch: not initialized"), -1;
  return 0;
}

int ucp_bind_batch(ucpCall* c, PyObject* obj)
{
  BatchObject* b = (BatchObject*)obj;
  if (ucp_batch_ready(b)) return -1;
  c->obj = &b->b;
  c->n = c->k = (npy_intp)b->b.n;
  c->act = b->b.spec.actuation;
  c->busy = &b->busy;
  c->poll = &b->b.interrupt;
  return 0;
}

int ucp_controller_from_object(PyObject* obj, ucController* c)
{
  static const char* kinds[] = {"none", "pattern1", "pattern2", "linear"};
  /* spec (unicycle/control.py): the actuation code, then ucController's doubles
   * from A on (A, w, kp1, ki1, kp2, ki2, u0, K, xref), zero-padded */
  enum { NSPEC = 1 + (sizeof(ucController) - offsetof(ucController, A)) / sizeof(double) };
  _Static_assert(offsetof(ucController, A) + (NSPEC - 1) * sizeof(double) == sizeof(ucController),
                 "ucController is doubles from A on");
  double spec[NSPEC];
  PyObject *kind = PyObject_GetAttrString(obj, "kind"), *s = NULL;
  int found = -1;
  for (int i = 0; kind && PyUnicode_Check(kind) && i < 4; i++)
    if (!PyUnicode_CompareWithASCIIString(kind, kinds[i])) found = i;
  Py_XDECREF(kind);
  if (found < 0 && !PyErr_Occurred())
    PyErr_SetString(PyExc_ValueError,
                    "controller.kind: expected 'none', 'pattern1', 'pattern2' or 'linear'");
  int bad = found < 0 || !(s = PyObject_GetAttrString(obj, "spec")) ||
            ucp_read(s, NSPEC, "controller.spec", spec, UCP_FINITE);
  Py_XDECREF(s);
  if (bad) return -1;
  if (!(spec[0] >= 0 && spec[0] <= UC_ACT_ALL && spec[0] == (int)spec[0]))
    return PyErr_SetString(PyExc_ValueError, "controller.spec: [0] is not an actuation code"), -1;
  c->kind = (ucControlKind)found;
  c->actuation = (ucActuation)spec[0];
  memcpy(&c->A, spec + 1, sizeof(double) * (NSPEC - 1));
  return 0;
}

/* METH_FASTCALL | METH_KEYWORDS arguments: out[n] by position or name (NULL when
 * absent), the first `required` present; -1 with TypeError naming fn and the argument */
static int parse(PyObject* const* args, Py_ssize_t nargs, PyObject* kwnames, const char* fn,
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

/* the size a dim letter stands for (binding.h; a digit itself; -1: any) */
static npy_intp dim(const ucpCall* c, char d)
{
  switch (d) {
  case 'q': return UC_NQ;
  case 'c': return UC_NC;
  case 'l': return UC_NLOOP;
  case 'z': return UC_NZ;
  case 'x': return UC_NX;
  case 'e': return UC_NFREE;
  case 'p': return UC_NPARAM;
  case 'P': return c->flag ? UC_NPARAM : 0;
  case 'u': return uc_actuation_size(c->act);
  case 'w': return UC_NZ + uc_actuation_size(c->act);
  case 'y': return UC_NS;
  case 'n': return c->n;
  case 'N': return c->n + 1;
  case 'k': return c->k;
  case 'o': return c->nobs;
  case 'j': return c->nnoise;
  default: return d >= '1' && d <= '9' ? d - '0' : -1;
  }
}

/* the next shape of a space-separated list at *s: its dtype, dims d, their count */
static int shape(const ucpCall* c, const char** s, int* type, npy_intp* d)
{
  const char* p = *s;
  while (*p == ' ') p++;
  *type = *p == 'I' ? NPY_INT32 : *p == 'B' ? NPY_BOOL : *p == 'F' ? NPY_FLOAT32 : NPY_FLOAT64;
  p += *type != NPY_FLOAT64;
  int nd = 0;
  while (*p && *p != ' ' && nd < 3) d[nd++] = dim(c, *p++);
  *s = p;
  return nd;
}

/* one argument of ucp_call by its kind (its shape, for arrays, at *shapes) */
static int arg(ucpCall* c, const ucpFn* fn, char kind, PyObject* o, const char* name,
               PyArrayObject** keep, double* t, const double** in, const char** shapes)
{
  long v = 0;
  npy_intp d[3] = {0, 0, 0};
  int type;
  switch (kind) {
  case '$': return fn->bind(c, o);
  case 'M': return ucp_bind_model(c, o);
  case 'P': return c->m = &c->model, ucp_model_from_params(o, &c->model);
  case 'p': return ucp_read(o, UC_NPARAM, name, (double*)&c->model.p, 0);
  case 'c':
    if (ucp_controller_from_object(o, &c->ctrl)) return -1;
    return c->ctl = &c->ctrl, c->act = c->ctrl.actuation, 0;
  case 'q': return ucp_read(o, UC_NQ, name, c->x, UCP_FINITE);
  case 'v': return ucp_read(o, UC_NQ, name, c->x + UC_NQ, UCP_FINITE);
  case 'A':
  case 'R':
  case 'L':
  case 'l':
    shape(c, shapes, &type, d);
    if (!o) return 0; /* absent: its shape skipped */
    *keep = ucp_array(o, d[0], d[1], name, kind == 'R' ? 0 : kind == 'A' ? UCP_FINITE
                                           : UCP_ACTIONS | (kind == 'l' ? UCP_KEEP32 : 0));
    if (*keep && kind == 'l') c->f32 = PyArray_TYPE(*keep) == NPY_FLOAT32;
    return *keep ? (*in = PyArray_DATA(*keep), 0) : -1;
  case 'i': /* indices (unicycle/batch.py makes and checks them) */
    if (!(*keep = ucp_array(o, -1, 0, name, UCP_INDEX))) return -1;
    return c->idx = PyArray_DATA(*keep), c->k = PyArray_DIM(*keep, 0), 0;
  case 'm':
    if (!(*keep = ucp_array(o, c->n, 0, name, UCP_BOOL))) return -1;
    return c->mask = PyArray_DATA(*keep), 0;
  case 't': /* a finite number; 'd' a time step: also > 0 */
  case 'd':
    if ((*t = PyFloat_AsDouble(o)) == -1.0 && PyErr_Occurred())
      return PyErr_Clear(), PyErr_Format(PyExc_TypeError, "%s: expected a number", name), -1;
    if (kind == 'd') c->dt = *t;
    if (isfinite(*t) && (kind == 't' || *t > 0)) return 0;
    return PyErr_Format(PyExc_ValueError, kind == 'd' ? "%s: expected a finite time step > 0, got %R"
                                                      : "%s: expected a finite number, got %R",
                        name, o), -1;
  case 'b': return (c->flag = PyObject_IsTrue(o)) < 0 ? -1 : 0;
  case 'G': /* a sequence (any iterable), held as a tuple while f runs */
    if ((*keep = (PyArrayObject*)PySequence_Tuple(o))) return c->seq = (PyObject*)*keep, 0;
    return PyErr_Clear(), PyErr_Format(PyExc_TypeError, "%s: expected a sequence", name), -1;
  case 'a':
    if ((v = PyLong_AsLong(o)) == -1 && PyErr_Occurred()) return -1;
    c->act = (ucActuation)v;
    if (v >= 0 && uc_actuation_size(c->act) > 0) return 0;
    return PyErr_Format(PyExc_ValueError, "actuation: unknown code %ld", v), -1;
  default: /* 's' substeps, 'n' a count: an int or a NumPy integer (not a bool) */
    if (PyBool_Check(o) || !PyIndex_Check(o) || PyFloat_Check(o))
      return PyErr_Format(PyExc_TypeError, "%s: expected an int, got %s", name,
                          Py_TYPE(o)->tp_name), -1;
    {
      PyObject* i = PyNumber_Index(o);
      if (!i) return -1;
      v = PyLong_AsLong(i);
      Py_DECREF(i);
    }
    if (kind == 'n' && v >= 0 && v <= 100000000) return c->n = v, 0;
    if (kind == 's' && v >= 1 && v <= 1000000) return c->substeps = (int)v, 0;
    if (!PyErr_Occurred())
      PyErr_Format(PyExc_ValueError, "%s: expected %d <= %s <= %d, got %ld", name, kind == 's',
                   name, kind == 's' ? 1000000 : 100000000, v);
    return -1;
  }
}

int ucp_bind_model(ucpCall* c, PyObject* obj)
{
  if (ucp_model_type && PyObject_TypeCheck(obj, ucp_model_type))
    return c->m = &((ModelObject*)obj)->model, 0;
  PyErr_Format(PyExc_TypeError, "model: expected unicycle.Model, got %s", Py_TYPE(obj)->tp_name);
  return -1;
}

PyObject* ucp_call(PyObject* self, PyObject* const* args, Py_ssize_t nargs, PyObject* kwnames,
                   const ucpFn* fn)
{
  PyObject *a[UCP_MAXARGS], *res = NULL, *out[UCP_MAXOUT]; /* out: the first nout made */
  PyArrayObject* keep[UCP_MAXARGS] = {NULL};
  char kinds[UCP_MAXARGS + 1];
  int n = 0, required = -1, nout = 0;
  for (const char* p = fn->kinds; *p; p++)
    if (*p == '|') required = n;
    else kinds[n++] = *p;
  ucpCall c;
  memset(&c, 0, offsetof(ucpCall, x));
  c.substeps = 1;
  if (parse(args, nargs, kwnames, fn->name, fn->names, n, required < 0 ? n : required, a) ||
      (fn->bind && fn->kinds[0] != '$' && fn->bind(&c, self)))
    return NULL;
  const char* shapes = fn->shapes;
  for (int i = 0; i < n; i++) { /* None: no controller, all envs, or an optional array absent */
    int optional = required >= 0 && i >= required, k = kinds[i];
    int none = a[i] == Py_None &&
               (k == 'c' || k == 'i' || (optional && (k == 'A' || k == 'R' || k == 'm')));
    PyObject* o = none ? NULL : a[i];
    if ((o || k == 'A' || k == 'R' || k == 'L' || k == 'l') &&
        arg(&c, fn, kinds[i], o, fn->names[i], &keep[i], &c.t[i], &c.in[i], &shapes))
      goto done;
  }
  if (c.busy && *c.busy) { /* converting ran Python code, another thread took the object */
    PyErr_Format(PyExc_RuntimeError, "%s: in use by another thread", fn->name);
    goto done;
  }
  for (const char* s = fn->out; s && *s; nout++) {
    npy_intp d[3];
    int type, nd = shape(&c, &s, &type, d);
    if (!(out[nout] = PyArray_SimpleNew(nd, d, type))) goto done;
    c.o[nout] = PyArray_DATA((PyArrayObject*)out[nout]); /* zeroed: cheaper than PyArray_ZEROS */
    if (fn->ret != 'f') memset(c.o[nout], 0, PyArray_NBYTES((PyArrayObject*)out[nout]));
  }
  int released = 0, nogil = fn->nogil & ~UCP_POLL;
  if (nogil == 1 || (nogil == 2 && c.n > 1)) { /* the GIL released, the object busy */
    if (c.busy) *c.busy = 1;
    c.ts = PyEval_SaveThread(), released = 1;
  }
  const ucInterrupt** poll = fn->nogil & UCP_POLL ? c.poll : NULL;
  if (poll) *poll = ucp_interrupt(&c);
  ucStatus st = fn->f(&c);
  if (poll) *poll = NULL;
  if (released) PyEval_RestoreThread(c.ts); /* c.ts: poll_signals may have renewed it */
  if (released && c.busy) *c.busy = 0;
  if (st != UC_OK) { /* f's exception, else the status's */
    if (c.err) PyErr_SetString(c.err, c.why);
    else if (!PyErr_Occurred()) ucp_raise(st, fn->name);
    goto done;
  }
  if (fn->ret == 'e') res = PyFloat_FromDouble(c.e);
  else if (fn->ret == 'n') res = Py_NewRef(Py_None);
  else if (fn->ret == 'a') res = Py_NewRef((PyObject*)keep[0]);
  else if (fn->ret == 'O') res = c.res;
  else if (fn->ret == 'o' && nout == 1) res = Py_NewRef(out[0]);
  else if ((res = PyTuple_New(nout))) {
    for (int j = 0; j < nout; j++) PyTuple_SET_ITEM(res, j, Py_NewRef(out[j]));
    if (fn->ret == 'r') res = Py_BuildValue("(NiL)", res, (int)c.e, (long long)c.count);
  }
done:
  for (int j = 0; j < nout; j++) Py_DECREF(out[j]); /* out[nout] NULL: it failed */
  for (int j = 0; j < n; j++) Py_XDECREF(keep[j]);
  return res;
}
