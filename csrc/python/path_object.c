/* path_object.c -- unicycle._core.Path: one constant ucPath (path.c, path_spline.c), built
 * by its four constructors, evaluated over float64 arrays of any shape (the GIL released
 * for large ones), its closest point and errors; unicycle/paths.py is the face. Argument
 * errors name the argument as paths.py's do. */
#include "binding.h"

typedef struct {
  PyObject_HEAD
  ucPath p;
  long long evaluations; /* path evaluations of this object's searches: their cost */
} PathObject;

/* arrays at least this long are evaluated with the GIL released */
enum { UCP_PATH_NOGIL = 4096 };

static void Path_dealloc(PathObject* self)
{
  uc_path_free(&self->p);
  Py_TYPE(self)->tp_free((PyObject*)self);
}

static PyObject* new_path(PyTypeObject* type, ucStatus st, const ucPath* p, const char* why)
{
  if (st != UC_OK) {
    if (st == UC_ERR_MEMORY) return PyErr_NoMemory();
    return PyErr_SetString(PyExc_ValueError, why ? why : "path: refused"), NULL;
  }
  PathObject* self = (PathObject*)type->tp_alloc(type, 0);
  if (!self) {
    ucPath q = *p;
    uc_path_free(&q);
    return NULL;
  }
  self->p = *p;
  return (PyObject*)self;
}

/* a finite float (Python's float(v), bools and strings refused), else -1 with the error */
static int finite_number(PyObject* v, const char* name, const char* what, double* out)
{
  if (PyBool_Check(v) || PyArray_IsScalar(v, Bool) || PyUnicode_Check(v) || PyBytes_Check(v))
    return PyErr_Format(PyExc_TypeError, "%s: expected %s, got %R", name, what, v), -1;
  double d = PyFloat_AsDouble(v);
  if (d == -1.0 && PyErr_Occurred()) {
    if (!PyErr_ExceptionMatches(PyExc_TypeError) && !PyErr_ExceptionMatches(PyExc_ValueError))
      return -1;
    PyErr_Clear();
    return PyErr_Format(PyExc_TypeError, "%s: expected %s, got %R", name, what, v), -1;
  }
  if (!isfinite(d)) return PyErr_Format(PyExc_ValueError, "%s: expected %s, got %R", name, what, v), -1;
  return *out = d, 0;
}

/* ---- constructors ---- */
enum { LINE, CIRCLE, EIGHT, SPLINE };

/* Path.line(heading, x, y), .circle(radius, direction), .eight(radius), .spline(points,
 * start_heading, through_origin): the core's refusal (why) a ValueError */
static PyObject* construct(PyObject* cls, PyObject* args, int kind)
{
  double v[3];
  int i = 0;
  PyObject* obj = NULL;
  PyArrayObject* a = NULL;
  ucPath p;
  const char* why = NULL;
  ucStatus st;
  switch (kind) {
  case LINE:
    if (!PyArg_ParseTuple(args, "ddd:line", v, v + 1, v + 2)) return NULL;
    st = uc_path_line(&p, v[0], v[1], v[2], &why);
    break;
  case CIRCLE:
    if (!PyArg_ParseTuple(args, "di:circle", v, &i)) return NULL;
    st = uc_path_circle(&p, v[0], i, &why);
    break;
  case EIGHT:
    if (!PyArg_ParseTuple(args, "d:eight", v)) return NULL;
    st = uc_path_eight(&p, v[0], &why);
    break;
  default:
    if (!PyArg_ParseTuple(args, "Odp:spline", &obj, v, &i) ||
        !(a = ucp_array(obj, -1, 2, "points", 0)))
      return NULL;
    size_t k = (size_t)PyArray_DIM(a, 0);
    const double* pts = PyArray_DATA(a);
    Py_BEGIN_ALLOW_THREADS /* a long path's table: milliseconds */
    st = uc_path_spline(&p, pts, k, v[0], i, &why);
    Py_END_ALLOW_THREADS
    Py_DECREF(a);
  }
  return new_path((PyTypeObject*)cls, st, &p, why);
}

static PyObject* Path_line(PyObject* cls, PyObject* args) { return construct(cls, args, LINE); }
static PyObject* Path_circle(PyObject* cls, PyObject* args) { return construct(cls, args, CIRCLE); }
static PyObject* Path_eight(PyObject* cls, PyObject* args) { return construct(cls, args, EIGHT); }
static PyObject* Path_spline(PyObject* cls, PyObject* args) { return construct(cls, args, SPLINE); }

/* ---- evaluation ---- */
enum { WANT_XY = 1, WANT_H = 2, WANT_K = 4, WANT_ALL = 7 };

/* the wanted outputs at the arc lengths s (any shape): a point adds a last axis of 2; a
 * 0-d s gives numpy scalars (a (2,) point); one output alone, else the tuple */
static PyObject* evaluate(PathObject* self, PyObject* arg, int want)
{
  PyArrayObject* s = ucp_array(arg, 0, 0, "s", UCP_ANYSHAPE);
  if (!s) return NULL;
  int nd = PyArray_NDIM(s);
  npy_intp dims[NPY_MAXDIMS + 1], n = PyArray_SIZE(s);
  if (nd) memcpy(dims, PyArray_DIMS(s), sizeof(npy_intp) * (size_t)nd); /* a 0-d s: no dims */
  dims[nd] = 2;
  PyArrayObject* out[3] = {NULL, NULL, NULL};
  for (int j = 0; j < 3; j++)
    if (want & (1 << j) && !(out[j] = (PyArrayObject*)PyArray_SimpleNew(nd + (j == 0), dims,
                                                                          NPY_FLOAT64)))
      goto fail;
  double* o[3];
  for (int j = 0; j < 3; j++) o[j] = out[j] ? PyArray_DATA(out[j]) : NULL;
  /* a long array's evaluation without the GIL: milliseconds */
  PyThreadState* ts = n >= UCP_PATH_NOGIL ? PyEval_SaveThread() : NULL;
  ucStatus st = uc_path_eval_n(&self->p, (size_t)n, PyArray_DATA(s), o[0], o[1], o[2], NULL);
  if (ts) PyEval_RestoreThread(ts);
  if (st != UC_OK) {
    PyErr_SetString(PyExc_ValueError, "s: expected finite arc lengths (m) at which the "
                    "path is finite, got NaN, inf or one whose heading or point overflows");
    goto fail;
  }
  Py_DECREF(s);
  if (want != WANT_ALL) return PyArray_Return(out[want == WANT_XY ? 0 : want == WANT_H ? 1 : 2]);
  return Py_BuildValue("(NNN)", PyArray_Return(out[0]), PyArray_Return(out[1]),
                       PyArray_Return(out[2]));
fail:
  Py_DECREF(s);
  for (int j = 0; j < 3; j++) Py_XDECREF(out[j]);
  return NULL;
}

static PyObject* Path_eval(PathObject* self, PyObject* s) { return evaluate(self, s, WANT_ALL); }
static PyObject* Path_point(PathObject* self, PyObject* s) { return evaluate(self, s, WANT_XY); }
static PyObject* Path_heading(PathObject* self, PyObject* s) { return evaluate(self, s, WANT_H); }
static PyObject* Path_curvature(PathObject* self, PyObject* s) { return evaluate(self, s, WANT_K); }

/* spline_at(u, der=0) -> (2, ...) the spline or its derivative at parameters u */
static PyObject* Path_spline_at(PathObject* self, PyObject* args)
{
  PyObject* obj;
  int der = 0;
  if (!PyArg_ParseTuple(args, "O|i:spline_at", &obj, &der)) return NULL;
  PyArrayObject* u = ucp_array(obj, 0, 0, "u", UCP_ANYSHAPE);
  if (!u) return NULL;
  int nd = PyArray_NDIM(u);
  npy_intp dims[NPY_MAXDIMS + 1], n = PyArray_SIZE(u);
  dims[0] = 2;
  if (nd) memcpy(dims + 1, PyArray_DIMS(u), sizeof(npy_intp) * (size_t)nd);
  PyArrayObject* out = (PyArrayObject*)PyArray_SimpleNew(nd + 1, dims, NPY_FLOAT64);
  if (out && uc_path_spline_at_n(&self->p, (size_t)n, PyArray_DATA(u), der, PyArray_DATA(out))) {
    PyErr_SetString(PyExc_ValueError, "der: expected 0, 1 or 2 on a spline path");
    Py_CLEAR(out);
  }
  Py_DECREF(u);
  return (PyObject*)out;
}

/* ---- projection ---- */
/* xy as paths.py's _point takes it: (2,), (1, 2) or (2, 1), finite */
static int point_of(PyObject* obj, double* xy)
{
  PyArrayObject* a = ucp_array(obj, 0, 0, "xy", UCP_ANYSHAPE);
  if (!a) return -1;
  int nd = PyArray_NDIM(a);
  const npy_intp* d = PyArray_DIMS(a);
  if (!((nd == 1 && d[0] == 2) || (nd == 2 && ((d[0] == 1 && d[1] == 2) || (d[0] == 2 && d[1] == 1))))) {
    PyObject* shape = PyObject_GetAttrString((PyObject*)a, "shape");
    PyErr_Format(PyExc_ValueError, "xy: expected a point (x, y), got shape %R", shape);
    Py_XDECREF(shape);
    Py_DECREF(a);
    return -1;
  }
  memcpy(xy, PyArray_DATA(a), 2 * sizeof(double));
  Py_DECREF(a);
  if (isfinite(xy[0]) && isfinite(xy[1])) return 0;
  PyObject* got = Py_BuildValue("(dd)", xy[0], xy[1]);
  if (got) PyErr_Format(PyExc_ValueError, "xy: expected a finite point, got %R", got);
  Py_XDECREF(got);
  return -1;
}

/* (xy, s_hint=None, window=1.0) parsed; -1 with the error */
static int projection_args(PyObject* args, PyObject* kw, double* xy, int* hinted, double* hint,
                           double* window)
{
  static char* kwlist[] = {"xy", "s_hint", "window", NULL};
  PyObject *o = NULL, *h = Py_None, *w = NULL;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "O|OO", kwlist, &o, &h, &w)) return -1;
  if (point_of(o, xy)) return -1;
  *hinted = h != Py_None;
  if (*hinted && finite_number(h, "s_hint", "a finite arc length (m) or None", hint)) return -1;
  *window = UC_PATH_WINDOW;
  if (w && finite_number(w, "window", "a finite window > 0 m", window)) return -1;
  if (!(*window > 0))
    return PyErr_Format(PyExc_ValueError, "window: expected a finite window > 0 m, got %R", w), -1;
  return 0;
}

/* closest (all 0: s) or errors (all 1: (s, lateral error, heading)) of (xy, s_hint=None,
 * window=1.0); self->evaluations counts the search's cost */
static PyObject* project(PathObject* self, PyObject* args, PyObject* kw, int all)
{
  double xy[2], hint = 0, window, out[3];
  int hinted;
  if (projection_args(args, kw, xy, &hinted, &hint, &window)) return NULL;
  int64_t evals = 0;
  ucStatus st = uc_path_errors(&self->p, xy, hinted ? &hint : NULL, window, out, &evals);
  self->evaluations += evals;
  if (st != UC_OK)
    return PyErr_SetString(PyExc_ValueError, "window: expected a search span s_hint +- window "
                           "of finite ends (m)"), NULL;
  return all ? Py_BuildValue("(ddd)", out[0], out[1], out[2]) : PyFloat_FromDouble(out[0]);
}

static PyObject* Path_closest(PathObject* self, PyObject* args, PyObject* kw)
{
  return project(self, args, kw, 0);
}

static PyObject* Path_errors(PathObject* self, PyObject* args, PyObject* kw)
{
  return project(self, args, kw, 1);
}

/* ---- the spline's arrays (read-only views kept alive by the path; None for the others) ---- */
enum { POINTS, KNOTS, COEF, TABLE };
static PyObject* get_array(PathObject* self, void* which)
{
  const ucPath* p = &self->p;
  npy_intp k = (npy_intp)p->k, d[][3] = {{k, 2}, {k}, {2, 4, k - 1}, {4, (npy_intp)p->pieces + 1}};
  static const int nd[] = {2, 1, 3, 2};
  double* data[] = {p->points, p->knots, p->coef, p->tu};
  int w = (int)(intptr_t)which;
  if (p->kind != UC_PATH_SPLINE) Py_RETURN_NONE;
  return ucp_view((PyObject*)self, nd[w], d[w], NULL, NPY_FLOAT64, data[w], 0);
}
static PyObject* get_nbytes(PathObject* self, void* c)
{
  size_t b = self->p.kind == UC_PATH_SPLINE ? uc_path_bytes(self->p.k, self->p.pieces) : 0;
  return PyLong_FromSize_t(sizeof(ucPath) + b);
}

#define ARRAY(name, which, doc) {name, (getter)get_array, NULL, doc, (void*)(intptr_t)(which)}
static PyGetSetDef Path_getset[] = {
  ARRAY("points", POINTS, "a spline's points (k, 2), the origin first if put there"),
  ARRAY("knots", KNOTS, "a spline's knots (k,): cumulative chord lengths, m"),
  ARRAY("coef", COEF, "a spline's pieces (2, 4, k-1): x and y, powers 0..3"),
  ARRAY("table", TABLE, "a spline's arc-length table (4, pieces+1): u, s, du/ds, unwrapped heading"),
  {"nbytes", (getter)get_nbytes, NULL, "the memory the path holds (ucPath and its arrays), bytes", NULL},
  {NULL, NULL, NULL, NULL, NULL},
};

#define MEMBER(name, type, field, doc) \
  {name, type, offsetof(PathObject, p) + offsetof(ucPath, field), READONLY, doc}
static PyMemberDef Path_members[] = {
  MEMBER("kind", T_INT, kind, "0 line, 1 circle, 2 figure-eight, 3 spline"),
  MEMBER("length", T_DOUBLE, length, "of a lap, m (inf for a line)"),
  MEMBER("closed", T_INT, closed, "1 for a circle or figure-eight: s beyond length is the next lap"),
  MEMBER("lap_turn", T_DOUBLE, lap_turn, "heading gained over one lap, rad"),
  MEMBER("pieces", T_PYSSIZET, pieces, "a spline's arc-length table pieces"),
  {"evaluations", T_LONGLONG, offsetof(PathObject, evaluations), READONLY,
   "path evaluations made by this object's closest and errors searches so far"},
  {NULL, 0, 0, 0, NULL},
};

static PyMethodDef Path_methods[] = {
  {"line", (PyCFunction)Path_line, METH_VARARGS | METH_CLASS,
   "line(heading, x, y) -> Path: the line through (x, y) at heading"},
  {"circle", (PyCFunction)Path_circle, METH_VARARGS | METH_CLASS,
   "circle(radius, direction) -> Path through the origin tangent to +x (+1 left, -1 right)"},
  {"eight", (PyCFunction)Path_eight, METH_VARARGS | METH_CLASS,
   "eight(radius) -> Path: the figure-eight of two lobes meeting at the origin"},
  {"spline", (PyCFunction)Path_spline, METH_VARARGS | METH_CLASS,
   "spline(points (k, 2), start_heading, through_origin) -> Path: the waypoint spline"},
  {"eval", (PyCFunction)Path_eval, METH_O, "eval(s) -> (point (..., 2), heading, curvature)"},
  {"point", (PyCFunction)Path_point, METH_O, "point(s) -> (..., 2)"},
  {"heading", (PyCFunction)Path_heading, METH_O, "heading(s) -> the tangent's angle, continuous"},
  {"curvature", (PyCFunction)Path_curvature, METH_O, "curvature(s) -> signed, 1/m"},
  {"spline_at", (PyCFunction)Path_spline_at, METH_VARARGS,
   "spline_at(u, der=0) -> (2, ...): a spline at its parameters u (or a derivative)"},
  {"closest", (PyCFunction)(void (*)(void))Path_closest, METH_VARARGS | METH_KEYWORDS,
   "closest(xy, s_hint=None, window=1.0) -> s of the closest point (uc_path_closest)"},
  {"errors", (PyCFunction)(void (*)(void))Path_errors, METH_VARARGS | METH_KEYWORDS,
   "errors(xy, s_hint=None, window=1.0) -> (s, lateral error, heading) (uc_path_errors)"},
  {NULL, NULL, 0, NULL},
};

static PyTypeObject PathType = {
  PyVarObject_HEAD_INIT(NULL, 0)
  .tp_name = "unicycle._core.Path",
  .tp_basicsize = sizeof(PathObject),
  .tp_flags = Py_TPFLAGS_DEFAULT,
  .tp_doc = "Path: a constant path of the C core (Path.line, .circle, .eight, .spline); "
            "unicycle.paths is its face.",
  .tp_dealloc = (destructor)Path_dealloc,
  .tp_methods = Path_methods,
  .tp_members = Path_members,
  .tp_getset = Path_getset,
};

/* a float constant of the module; -1 with the error */
static int add_float(PyObject* module, const char* name, double v)
{
  PyObject* f = PyFloat_FromDouble(v);
  int r = f ? PyModule_AddObjectRef(module, name, f) : -1;
  Py_XDECREF(f);
  return r;
}

int ucp_add_path(PyObject* module)
{
  return PyModule_AddType(module, &PathType) ||
         PyModule_AddIntConstant(module, "PATH_MAX_POINTS", UC_PATH_MAX_POINTS) ||
         PyModule_AddIntConstant(module, "PATH_MAX_TABLE", UC_PATH_MAX_TABLE) ||
         PyModule_AddIntConstant(module, "PATH_CLOSEST_SAMPLES", UC_PATH_CLOSEST_SAMPLES) ||
         add_float(module, "PATH_MAX_RADIUS", UC_PATH_MAX_RADIUS) ||
         add_float(module, "PATH_WINDOW", UC_PATH_WINDOW);
}
