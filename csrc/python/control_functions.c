/* control_functions.c -- the paper's controllers (control.c) and the recorded
 * rollout (rollout.c) as module functions: marshalling only. */
#include "binding.h"

#include <math.h>
#include <string.h>

static PyObject* py_control(PyObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"params", "controller", "t", "q", "qd", NULL};
  PyObject *oparams, *octrl, *oq, *oqd;
  double t, x[UC_NX];
  ucModel m;
  ucController c;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "OOdOO:control", kwlist, &oparams, &octrl, &t, &oq,
                                   &oqd))
    return NULL;
  if (!isfinite(t)) return PyErr_Format(PyExc_ValueError, "t: expected a finite time");
  if (ucp_model_from_params(oparams, &m) || ucp_controller_from_object(octrl, &c) ||
      ucp_state(oq, oqd, x))
    return NULL;
  PyArrayObject* u = ucp_zeros(uc_actuation_size(c.actuation));
  ucStatus st = u ? uc_control(&m, &c, t, x, PyArray_DATA(u)) : UC_OK;
  if (st == UC_OK) return (PyObject*)u;
  Py_DECREF(u);
  return ucp_raise(st, "control");
}

static PyObject* py_pattern1_right(PyObject* self, PyObject* args)
{
  PyObject* oparams;
  double psi;
  ucModel m;
  if (!PyArg_ParseTuple(args, "Od:pattern1_right", &oparams, &psi)) return NULL;
  if (!isfinite(psi)) return PyErr_Format(PyExc_ValueError, "psi: expected a finite angle");
  if (ucp_model_from_params(oparams, &m)) return NULL;
  return PyBool_FromLong(uc_pattern1_right(&m, psi));
}

static PyObject* py_default_controller(PyObject* self, PyObject* arg)
{
  long k = PyLong_AsLong(arg);
  if (k == -1 && PyErr_Occurred()) return NULL;
  if (k < UC_CTRL_NONE || k > UC_CTRL_LINEAR)
    return PyErr_Format(PyExc_ValueError, "kind: expected 0..3 (ucControlKind), got %ld", k);
  ucController c = uc_default_controller((ucControlKind)k);
  return Py_BuildValue("{s:i,s:d,s:d,s:d,s:d,s:d,s:d}", "actuation", (int)c.actuation, "A", c.A,
                       "w", c.w, "kp1", c.kp1, "ki1", c.ki1, "kp2", c.kp2, "ki2", c.ki2);
}

static PyObject* py_rollout(PyObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"params", "controller", "q", "qd", "dt", "steps", "substeps", "k0",
                           "tilt_limit", "actuation", "u", NULL};
  PyObject *oparams, *octrl, *oq, *oqd, *ou = Py_None, *res = NULL;
  double dt, tilt = 1.0, x[UC_NX];
  long long steps, substeps = 1, k0 = 0;
  int act = UC_ACT_ALL;
  ucModel m;
  ucController c;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "OOOOdL|LLdiO:rollout", kwlist, &oparams, &octrl,
                                   &oq, &oqd, &dt, &steps, &substeps, &k0, &tilt, &act, &ou))
    return NULL;
  if (!(dt > 0) || !isfinite(dt))
    return PyErr_Format(PyExc_ValueError, "dt: expected a finite time step > 0");
  if (steps < 0 || steps > 100000000)
    return PyErr_Format(PyExc_ValueError, "steps: expected 0 <= steps <= 1e8, got %lld", steps);
  if (substeps < 1 || substeps > 1000000)
    return PyErr_Format(PyExc_ValueError,
                        "substeps: expected 1 <= substeps <= 1000000, got %lld", substeps);
  if (k0 < 0) return PyErr_Format(PyExc_ValueError, "k0: expected a first step index >= 0");
  if (!(tilt > 0)) return PyErr_Format(PyExc_ValueError, "tilt_limit: expected an angle > 0 (rad)");
  if (act < 0 || uc_actuation_size((ucActuation)act) == 0)
    return PyErr_Format(PyExc_ValueError, "actuation: unknown code %d", act);
  c.actuation = (ucActuation)act; /* controller None: the torques u (steps, nu) are given */
  if (ucp_model_from_params(oparams, &m) ||
      (octrl != Py_None && ucp_controller_from_object(octrl, &c)) || ucp_state(oq, oqd, x))
    return NULL;
  npy_intp n1 = steps + 1, dx[2] = {n1, UC_NX}, du[2] = {steps, uc_actuation_size(c.actuation)},
           dr[2] = {n1, 2};
  PyArrayObject* au = octrl == Py_None ? ucp_array(ou, du[0], du[1], "u", UCP_FINITE)
                                       : (PyArrayObject*)PyArray_ZEROS(2, du, NPY_FLOAT64, 0);
  PyArrayObject *at = ucp_zeros(n1), *ae = ucp_zeros(n1);
  PyArrayObject* ax = (PyArrayObject*)PyArray_ZEROS(2, dx, NPY_FLOAT64, 0);
  PyArrayObject* ares = (PyArrayObject*)PyArray_ZEROS(2, dr, NPY_FLOAT64, 0);
  if (at && ae && ax && au && ares) {
    ucRecord r = {PyArray_DATA(at), PyArray_DATA(ax), PyArray_DATA(au), PyArray_DATA(ares),
                  PyArray_DATA(ae)};
    int64_t taken = 0;
    ucStatus st;
    Py_BEGIN_ALLOW_THREADS
    st = uc_rollout(&m, octrl == Py_None ? NULL : &c, c.actuation, x, k0, dt, steps,
                    (int)substeps, tilt, &r, &taken);
    Py_END_ALLOW_THREADS
    res = Py_BuildValue("{s:O,s:O,s:O,s:O,s:O,s:i,s:L}", "t", at, "x", ax, "u", au, "residual",
                        ares, "energy", ae, "status", (int)st, "steps", (long long)taken);
  }
  Py_XDECREF(at);
  Py_XDECREF(ax);
  Py_XDECREF(au);
  Py_XDECREF(ares);
  Py_XDECREF(ae);
  return res;
}

static PyMethodDef control_functions[] = {
  {"control", (PyCFunction)(void (*)(void))py_control, METH_VARARGS | METH_KEYWORDS,
   "control(params, controller, t, q, qd) -> u: the controller's motor torques (uc_control)."},
  {"pattern1_right", py_pattern1_right, METH_VARARGS,
   "pattern1_right(params, psi) -> True when eq. (20) drives link 1 (right thigh)."},
  {"default_controller", py_default_controller, METH_O,
   "default_controller(kind) -> dict of the C defaults (uc_default_controller)."},
  {"rollout", (PyCFunction)(void (*)(void))py_rollout, METH_VARARGS | METH_KEYWORDS,
   "rollout(params, controller, q, qd, dt, steps, substeps=1, k0=0, tilt_limit=1,\n"
   "actuation=ALL, u=None) -> dict (uc_rollout) from time k0 dt: t (n+1), x (n+1, 22),\n"
   "u (n, nu) held over each step (controller None: the given u of `actuation`),\n"
   "residual (n+1, 2): max |c| and max |A qd|, energy (n+1), status (ucStatus of the last\n"
   "step: _core.STATUS) and steps (how many were taken). Rows past `steps` are zeros."},
  {NULL, NULL, 0, NULL},
};

int ucp_add_control(PyObject* module)
{
  return PyModule_AddFunctions(module, control_functions);
}
