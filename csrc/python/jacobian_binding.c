/* jacobian_binding.c -- the exact step Jacobians (csrc/jacobian.c) for
 * unicycle.Model and unicycle.Batch; the Python faces are in model.py and
 * batch.py. */
#include "binding.h"

#include <math.h>
#include <string.h>

static int parse_act(long code, ucActuation* act)
{
  if (code < 0 || uc_actuation_size((ucActuation)code) == 0) {
    PyErr_Format(PyExc_ValueError, "actuation: unknown code %ld", code);
    return -1;
  }
  *act = (ucActuation)code;
  return 0;
}

static PyObject* new_array(int nd, npy_intp d0, npy_intp d1, npy_intp d2, int type)
{
  npy_intp d[3] = {d0, d1, d2};
  return PyArray_ZEROS(nd, d, type, 0);
}

#define DATA(o) PyArray_DATA((PyArrayObject*)(o))

/* step_jacobians(model, actuation, q, qd, u, dt, substeps) -> (A, B, P, x_next) */
static PyObject* step_jacobians(PyObject* self, PyObject* args)
{
  PyObject *omodel, *oq, *oqd, *ou, *res = NULL, *A = NULL, *B = NULL, *P = NULL, *xn = NULL;
  long code, substeps;
  double dt, x[UC_NX];
  ucActuation act;
  PyArrayObject* u = NULL;
  if (!PyArg_ParseTuple(args, "OlOOOdl:step_jacobians", &omodel, &code, &oq, &oqd, &ou, &dt,
                        &substeps))
    return NULL;
  const ucModel* m = ucp_model_of(omodel);
  if (!m || parse_act(code, &act)) return NULL;
  if (!(dt > 0) || !isfinite(dt))
    return PyErr_Format(PyExc_ValueError, "dt: expected a finite time step > 0, got %g", dt);
  if (substeps < 1 || substeps > 1000000)
    return PyErr_Format(PyExc_ValueError, "substeps: expected 1 to 1000000, got %ld", substeps);
  int nu = uc_actuation_size(act);
  if (ucp_state(oq, oqd, x) || !(u = ucp_vector(ou, nu, "u", 1))) goto done;
  A = new_array(2, UC_NZ, UC_NZ, 0, NPY_FLOAT64);
  B = new_array(2, UC_NZ, nu, 0, NPY_FLOAT64);
  P = new_array(2, 2, UC_NZ + nu, 0, NPY_FLOAT64);
  xn = new_array(1, UC_NX, 0, 0, NPY_FLOAT64);
  if (!A || !B || !P || !xn) goto done;
  ucStatus st;
  Py_BEGIN_ALLOW_THREADS
  st = uc_step_jacobians(m, act, x, PyArray_DATA(u), dt, (int)substeps, DATA(xn), DATA(A),
                         DATA(B), DATA(P));
  Py_END_ALLOW_THREADS
  if (st != UC_OK)
    ucp_raise(st, "step_jacobians");
  else
    res = PyTuple_Pack(4, A, B, P, xn);
done:
  Py_XDECREF(u);
  Py_XDECREF(A);
  Py_XDECREF(B);
  Py_XDECREF(P);
  Py_XDECREF(xn);
  return res;
}

/* acceleration_jacobians(model, actuation, q, qd, u) -> (Az, Bu, qdd) */
static PyObject* acceleration_jacobians(PyObject* self, PyObject* args)
{
  PyObject *omodel, *oq, *oqd, *ou, *res = NULL, *Az = NULL, *Bu = NULL, *qdd = NULL;
  long code;
  double x[UC_NX];
  ucActuation act;
  PyArrayObject* u = NULL;
  if (!PyArg_ParseTuple(args, "OlOOO:acceleration_jacobians", &omodel, &code, &oq, &oqd, &ou))
    return NULL;
  const ucModel* m = ucp_model_of(omodel);
  if (!m || parse_act(code, &act)) return NULL;
  int nu = uc_actuation_size(act);
  if (ucp_state(oq, oqd, x) || !(u = ucp_vector(ou, nu, "u", 1))) goto done;
  Az = new_array(2, UC_NFREE, UC_NZ, 0, NPY_FLOAT64);
  Bu = new_array(2, UC_NFREE, nu, 0, NPY_FLOAT64);
  qdd = new_array(1, UC_NQ, 0, 0, NPY_FLOAT64);
  if (!Az || !Bu || !qdd) goto done;
  ucStatus st = uc_acceleration_jacobians(m, act, x, PyArray_DATA(u), DATA(qdd), DATA(Az),
                                          DATA(Bu));
  if (st != UC_OK)
    ucp_raise(st, "acceleration_jacobians");
  else
    res = PyTuple_Pack(3, Az, Bu, qdd);
done:
  Py_XDECREF(u);
  Py_XDECREF(Az);
  Py_XDECREF(Bu);
  Py_XDECREF(qdd);
  return res;
}

/* batch_step_jacobians(batch, u) -> (A, B, P, x_next, status) */
static PyObject* batch_step_jacobians(PyObject* self, PyObject* args)
{
  PyObject *ob, *ou, *res = NULL, *A = NULL, *B = NULL, *P = NULL, *xn = NULL, *status = NULL;
  PyArrayObject* u = NULL;
  if (!PyArg_ParseTuple(args, "O!O:step_jacobians", ucp_batch_type, &ob, &ou)) return NULL;
  BatchObject* bo = (BatchObject*)ob;
  if (ucp_batch_ready(bo)) return NULL;
  ucBatch* b = &bo->b;
  npy_intp n = (npy_intp)b->n, nu = b->nu;
  if (!(u = ucp_matrix(ou, n, nu, "u", 1))) return NULL;
  A = new_array(3, n, UC_NZ, UC_NZ, NPY_FLOAT64);
  B = new_array(3, n, UC_NZ, nu, NPY_FLOAT64);
  P = new_array(3, n, 2, UC_NZ + nu, NPY_FLOAT64);
  xn = new_array(2, n, UC_NX, 0, NPY_FLOAT64);
  status = new_array(1, n, 0, 0, NPY_INT32);
  /* converting u may have run Python code, and another thread */
  if (!A || !B || !P || !xn || !status || ucp_batch_ready(bo)) goto done;
  bo->busy = 1;
  Py_BEGIN_ALLOW_THREADS
  uc_batch_step_jacobians(b, PyArray_DATA(u), DATA(xn), DATA(A), DATA(B), DATA(P), DATA(status));
  Py_END_ALLOW_THREADS
  bo->busy = 0;
  res = PyTuple_Pack(5, A, B, P, xn, status);
done:
  Py_XDECREF(u);
  Py_XDECREF(A);
  Py_XDECREF(B);
  Py_XDECREF(P);
  Py_XDECREF(xn);
  Py_XDECREF(status);
  return res;
}

static PyMethodDef methods[] = {
  {"step_jacobians", step_jacobians, METH_VARARGS,
   "step_jacobians(model, actuation, q, qd, u, dt, substeps) -> (A, B, P, x_next)"},
  {"acceleration_jacobians", acceleration_jacobians, METH_VARARGS,
   "acceleration_jacobians(model, actuation, q, qd, u) -> (Az, Bu, qdd)"},
  {"batch_step_jacobians", batch_step_jacobians, METH_VARARGS,
   "batch_step_jacobians(batch, u) -> (A, B, P, x_next, status)"},
  {NULL, NULL, 0, NULL},
};

int ucp_add_jacobian(PyObject* module) { return PyModule_AddFunctions(module, methods); }
