/* model_object.c -- unicycle._core.Model (one constant ucModel and the core's
 * per-env functions on (q, qd)), and the parameter functions. */
#include "binding.h"

#include <math.h>
#include <stddef.h>
#include <string.h>
#include <structmember.h>

static int Model_init(ModelObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"params", NULL};
  PyObject* params = NULL;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "O:Model", kwlist, &params)) return -1;
  return ucp_model_from_params(params, &self->model);
}

/* a new (n,) or (rows, cols) float64 array of zeros */
static PyArrayObject* zeros(npy_intp rows, npy_intp cols)
{
  npy_intp d[2] = {rows, cols};
  return (PyArrayObject*)PyArray_ZEROS(cols ? 2 : 1, d, NPY_FLOAT64, 0);
}

static PyObject* Model_accelerations(ModelObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"q", "qd", "Q", NULL};
  PyObject *oq, *oqd, *oQ, *res = NULL;
  double x[UC_NX];
  if (!PyArg_ParseTupleAndKeywords(args, kw, "OOO:accelerations", kwlist, &oq, &oqd, &oQ) ||
      ucp_state(oq, oqd, x))
    return NULL;
  PyArrayObject *Q = ucp_vector(oQ, UC_NQ, "Q", 1), *qdd = zeros(UC_NQ, 0), *lam = zeros(UC_NC, 0);
  if (Q && qdd && lam) {
    ucStatus st;
    Py_BEGIN_ALLOW_THREADS
    st = uc_accelerations(&self->model, x, x + UC_NQ, PyArray_DATA(Q), PyArray_DATA(qdd),
                          PyArray_DATA(lam));
    Py_END_ALLOW_THREADS
    res = st == UC_OK ? PyTuple_Pack(2, qdd, lam) : ucp_raise(st, "accelerations");
  }
  Py_XDECREF(Q);
  Py_XDECREF(qdd);
  Py_XDECREF(lam);
  return res;
}

static PyObject* Model_step(ModelObject* self, PyObject* const* args, Py_ssize_t nargs,
                            PyObject* kwnames)
{
  /* vectorcall-style parsing: this is the per-call hot path */
  static const char* const names[] = {"q", "qd", "Q", "dt", "substeps"};
  PyObject* a[5];
  if (ucp_args(args, nargs, kwnames, "step", names, 5, 4, a)) return NULL;
  double dt = PyFloat_AsDouble(a[3]);
  if (dt == -1.0 && PyErr_Occurred()) {
    PyErr_Clear();
    PyErr_SetString(PyExc_TypeError, "dt: expected a number");
    return NULL;
  }
  if (!(dt > 0) || !isfinite(dt))
    return PyErr_Format(PyExc_ValueError, "dt: expected a finite time step > 0, got %R", a[3]);
  long substeps = 1;
  if (a[4]) {
    if (!PyLong_Check(a[4]))
      return PyErr_SetString(PyExc_TypeError, "substeps: expected an int"), NULL;
    substeps = PyLong_AsLong(a[4]);
    if (substeps < 1 || substeps > 1000000) {
      if (!PyErr_Occurred())
        PyErr_Format(PyExc_ValueError, "substeps: expected 1 <= substeps <= 1000000, got %ld",
                     substeps);
      return NULL;
    }
  }
  double x[UC_NX];
  if (ucp_state(a[0], a[1], x)) return NULL;
  PyArrayObject* Q = ucp_vector(a[2], UC_NQ, "Q", 1);
  if (!Q) return NULL;
  ucStatus st;
  Py_BEGIN_ALLOW_THREADS
  st = uc_step(&self->model, x, PyArray_DATA(Q), dt, (int)substeps);
  Py_END_ALLOW_THREADS
  Py_DECREF(Q);
  return st == UC_OK ? ucp_state_tuple(x) : ucp_raise(st, "step");
}

/* methods of the form f(q) -> array and f(q, qd) -> array */
typedef void (*q_fn)(const ucModel*, const double*, double*);
typedef void (*qqd_fn)(const ucModel*, const double*, const double*, double*);

static PyObject* call_q(ModelObject* self, PyObject* oq, q_fn f, npy_intp rows, npy_intp cols)
{
  PyArrayObject *q = ucp_vector(oq, UC_NQ, "q", 1), *out = q ? zeros(rows, cols) : NULL;
  if (out) f(&self->model, PyArray_DATA(q), PyArray_DATA(out));
  Py_XDECREF(q);
  return (PyObject*)out;
}

static PyObject* call_qqd(ModelObject* self, PyObject* args, const char* fmt, qqd_fn f,
                          npy_intp n)
{
  PyObject *oq, *oqd;
  double x[UC_NX];
  if (!PyArg_ParseTuple(args, fmt, &oq, &oqd) || ucp_state(oq, oqd, x)) return NULL;
  PyArrayObject* out = zeros(n, 0);
  if (out) f(&self->model, x, x + UC_NQ, PyArray_DATA(out));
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
  PyObject *oq, *oqd;
  double x[UC_NX];
  if (!PyArg_ParseTuple(args, "OO:energy", &oq, &oqd) || ucp_state(oq, oqd, x)) return NULL;
  return PyFloat_FromDouble(uc_energy(&self->model, x, x + UC_NQ));
}

static PyObject* Model_assemble(ModelObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"psi", "beta", "alpha", "gamma", "eta", "x0", "y0", NULL};
  double v[7] = {0, 0, 0, 0, 0, 0, 0};
  if (!PyArg_ParseTupleAndKeywords(args, kw, "|ddddddd:assemble", kwlist, &v[0], &v[1], &v[2],
                                   &v[3], &v[4], &v[5], &v[6]))
    return NULL;
  for (int i = 0; i < 7; i++)
    if (!isfinite(v[i]))
      return PyErr_Format(PyExc_ValueError, "%s: expected a finite angle or position", kwlist[i]);
  PyArrayObject* q = zeros(UC_NQ, 0);
  ucStatus st = q ? uc_assemble(&self->model, v[0], v[1], v[2], v[3], v[4], v[5], v[6],
                                PyArray_DATA(q))
                  : UC_OK;
  if (st == UC_OK) return (PyObject*)q;
  Py_DECREF(q);
  return ucp_raise(st, "assemble");
}

static PyObject* Model_complete_velocity(ModelObject* self, PyObject* args)
{
  PyObject *oq, *oqd;
  double x[UC_NX];
  if (!PyArg_ParseTuple(args, "OO:complete_velocity", &oq, &oqd) || ucp_state(oq, oqd, x))
    return NULL;
  ucStatus st = uc_complete_velocity(&self->model, x, x + UC_NQ);
  if (st != UC_OK) return ucp_raise(st, "complete_velocity");
  PyArrayObject* out = zeros(UC_NQ, 0);
  if (out) memcpy(PyArray_DATA(out), x + UC_NQ, sizeof(double) * UC_NQ);
  return (PyObject*)out;
}

static PyObject* Model_project(ModelObject* self, PyObject* args)
{
  PyObject *oq, *oqd;
  double x[UC_NX];
  if (!PyArg_ParseTuple(args, "OO:project", &oq, &oqd) || ucp_state(oq, oqd, x)) return NULL;
  ucStatus st = uc_project(&self->model, x);
  return st == UC_OK ? ucp_state_tuple(x) : ucp_raise(st, "project");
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

static PyMemberDef Model_members[] = {
  {"rho0", T_DOUBLE, offsetof(ModelObject, model) + offsetof(ucModel, rho0), READONLY,
   "PATTERN 1 geometry angle rho0 of eq. (20), rad (the core's, ucModel.rho0)"},
  {NULL, 0, 0, 0, NULL},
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
  .tp_members = Model_members,
};

static PyObject* mod_default_params(PyObject* self, PyObject* noargs)
{
  PyArrayObject* out = ucp_zeros(UC_NPARAM);
  ucParams p = uc_default_params();
  if (out) memcpy(PyArray_DATA(out), &p, sizeof p);
  return (PyObject*)out;
}

/* None when the parameters pass uc_params_check, else (status, slot) */
static PyObject* mod_check_params(PyObject* self, PyObject* arg)
{
  PyArrayObject* p = ucp_vector(arg, UC_NPARAM, "params", 0);
  if (!p) return NULL;
  int bad = -1;
  ucStatus st = uc_params_check((const ucParams*)PyArray_DATA(p), &bad);
  Py_DECREF(p);
  return st == UC_OK ? Py_NewRef(Py_None) : Py_BuildValue("(ii)", (int)st, bad);
}

static PyObject* mod_actuate(PyObject* self, PyObject* args)
{
  int act;
  PyObject* ou;
  if (!PyArg_ParseTuple(args, "iO:actuate", &act, &ou)) return NULL;
  if (act < 0 || uc_actuation_size((ucActuation)act) == 0)
    return PyErr_Format(PyExc_ValueError, "actuation: unknown code %d", act);
  PyArrayObject* u = ucp_vector(ou, uc_actuation_size((ucActuation)act), "u", 1);
  if (!u) return NULL;
  PyArrayObject* Q = ucp_zeros(UC_NQ);
  if (Q) uc_actuate((ucActuation)act, PyArray_DATA(u), PyArray_DATA(Q));
  Py_DECREF(u);
  return (PyObject*)Q;
}

static PyMethodDef model_functions[] = {
  {"default_params", mod_default_params, METH_NOARGS, "Table 1 as 37 float64 (ucParams)."},
  {"check_params", mod_check_params, METH_O,
   "check_params(params) -> None, or (status, slot) of the first failed check (uc_params_check)."},
  {"actuate", mod_actuate, METH_VARARGS,
   "actuate(actuation, u) -> Q (11): generalized forces of motor torques."},
  {NULL, NULL, 0, NULL},
};

int ucp_add_model(PyObject* module)
{
  /* the parameter layout: PARAMS = ((name, rule), ...) in ucParams order */
  PyObject* layout = PyTuple_New(UC_NPARAM);
  for (int k = 0; layout && k < UC_NPARAM; k++) {
    PyObject* row = Py_BuildValue("(ss)", uc_param_name(k), uc_param_rule(k));
    if (!row) Py_CLEAR(layout);
    else PyTuple_SET_ITEM(layout, k, row);
  }
  if (!layout || PyModule_AddObject(module, "PARAMS", layout) < 0) {
    Py_XDECREF(layout);
    return -1;
  }
  if (PyType_Ready(&ModelType) < 0 || PyModule_AddFunctions(module, model_functions) < 0)
    return -1;
  ucp_model_type = &ModelType;
  Py_INCREF(&ModelType);
  if (PyModule_AddObject(module, "Model", (PyObject*)&ModelType) < 0) {
    Py_DECREF(&ModelType);
    return -1;
  }
  return 0;
}
