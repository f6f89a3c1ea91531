/* control_binding.c -- Python face of the paper's controllers (control.c). */
#include "binding.h"

#include <math.h>
#include <string.h>

static int get_double(PyObject* obj, const char* name, double* out)
{
  PyObject* v = PyObject_GetAttrString(obj, name);
  if (!v) return -1;
  *out = PyFloat_AsDouble(v);
  Py_DECREF(v);
  if (*out == -1.0 && PyErr_Occurred()) {
    PyErr_Format(PyExc_TypeError, "controller.%s: expected a number", name);
    return -1;
  }
  return 0;
}

static int get_array(PyObject* obj, const char* name, npy_intp n, double* out)
{
  PyObject* v = PyObject_GetAttrString(obj, name);
  if (!v) return -1;
  char what[64];
  snprintf(what, sizeof what, "controller.%s", name);
  PyArrayObject* a = ucp_vector(v, n, what, 1);
  Py_DECREF(v);
  if (!a) return -1;
  memcpy(out, PyArray_DATA(a), sizeof(double) * (size_t)n);
  Py_DECREF(a);
  return 0;
}

int ucp_controller_from_object(PyObject* obj, ucController* c)
{
  /* a controller is any object with: kind ("none", "pattern1", "pattern2",
   * "linear"), actuation code (int) and the gains of its kind (unicycle.control) */
  memset(c, 0, sizeof *c);
  PyObject* kind = PyObject_GetAttrString(obj, "kind");
  if (!kind) return -1;
  const char* k = PyUnicode_Check(kind) ? PyUnicode_AsUTF8(kind) : NULL;
  static const char* kinds[] = {"none", "pattern1", "pattern2", "linear"};
  int found = -1;
  for (int i = 0; k && i < 4; i++)
    if (!strcmp(k, kinds[i])) found = i;
  Py_DECREF(kind);
  if (found < 0) {
    PyErr_SetString(PyExc_ValueError,
                    "controller.kind: expected 'none', 'pattern1', 'pattern2' or 'linear'");
    return -1;
  }
  c->kind = (ucControlKind)found;
  PyObject* act = PyObject_GetAttrString(obj, "actuation_code");
  if (!act) return -1;
  long a = PyLong_AsLong(act);
  Py_DECREF(act);
  if ((a == -1 && PyErr_Occurred()) || a < 0 || uc_actuation_size((ucActuation)a) == 0) {
    PyErr_Clear();
    PyErr_SetString(PyExc_ValueError, "controller.actuation_code: unknown actuation");
    return -1;
  }
  c->actuation = (ucActuation)a;
  if (c->kind == UC_CTRL_PATTERN1 || c->kind == UC_CTRL_PATTERN2) {
    if (get_double(obj, "A", &c->A) || get_double(obj, "w", &c->w) ||
        get_double(obj, "kp1", &c->kp1) || get_double(obj, "ki1", &c->ki1) ||
        get_double(obj, "kp2", &c->kp2) || get_double(obj, "ki2", &c->ki2))
      return -1;
  } else if (c->kind == UC_CTRL_LINEAR) {
    npy_intp nu = uc_actuation_size(c->actuation);
    if (get_array(obj, "u0", nu, c->u0) || get_array(obj, "xref", UC_NX, c->xref)) return -1;
    PyObject* K = PyObject_GetAttrString(obj, "K");
    if (!K) return -1;
    PyArrayObject* Ka = ucp_matrix(K, nu, UC_NX, "controller.K", 1);
    Py_DECREF(K);
    if (!Ka) return -1;
    memcpy(c->K, PyArray_DATA(Ka), sizeof(double) * (size_t)(nu * UC_NX));
    Py_DECREF(Ka);
  }
  return 0;
}

/* ------------------------------------------------------------ functions */

static int parse_model(PyObject* params, ucModel* m) { return ucp_model_from_params(params, m); }

static PyObject* py_control(PyObject* self, PyObject* args, PyObject* kw)
{
  (void)self;
  static char* kwlist[] = {"params", "controller", "t", "q", "qd", NULL};
  PyObject *oparams, *octrl, *oq, *oqd, *res = NULL;
  double t;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "OOdOO:control", kwlist, &oparams, &octrl, &t, &oq,
                                   &oqd))
    return NULL;
  if (!isfinite(t)) {
    PyErr_SetString(PyExc_ValueError, "t: expected a finite time");
    return NULL;
  }
  ucModel m;
  ucController c;
  if (parse_model(oparams, &m) || ucp_controller_from_object(octrl, &c)) return NULL;
  PyArrayObject *q = ucp_vector(oq, UC_NQ, "q", 1), *qd = NULL, *u = NULL;
  if (!q) goto done;
  qd = ucp_vector(oqd, UC_NQ, "qd", 1);
  if (!qd) goto done;
  u = ucp_zeros(uc_actuation_size(c.actuation));
  if (!u) goto done;
  double x[UC_NX];
  memcpy(x, PyArray_DATA(q), sizeof(double) * UC_NQ);
  memcpy(x + UC_NQ, PyArray_DATA(qd), sizeof(double) * UC_NQ);
  ucStatus st = uc_control(&m, &c, t, x, PyArray_DATA(u));
  if (st != UC_OK) {
    ucp_raise(st, "control");
    goto done;
  }
  res = (PyObject*)u;
  u = NULL;
done:
  Py_XDECREF(q);
  Py_XDECREF(qd);
  Py_XDECREF(u);
  return res;
}

static PyObject* py_pattern1_right(PyObject* self, PyObject* args)
{
  (void)self;
  PyObject* oparams;
  double psi;
  if (!PyArg_ParseTuple(args, "Od:pattern1_right", &oparams, &psi)) return NULL;
  if (!isfinite(psi)) {
    PyErr_SetString(PyExc_ValueError, "psi: expected a finite angle");
    return NULL;
  }
  ucModel m;
  if (parse_model(oparams, &m)) return NULL;
  return PyBool_FromLong(uc_pattern1_right(&m, psi));
}

static PyObject* py_default_controller(PyObject* self, PyObject* arg)
{
  (void)self;
  long k = PyLong_AsLong(arg);
  if (k == -1 && PyErr_Occurred()) return NULL;
  if (k < UC_CTRL_NONE || k > UC_CTRL_LINEAR) {
    PyErr_Format(PyExc_ValueError, "kind: expected 0..3 (ucControlKind), got %ld", k);
    return NULL;
  }
  ucController c = uc_default_controller((ucControlKind)k);
  return Py_BuildValue("{s:i,s:d,s:d,s:d,s:d,s:d,s:d}", "actuation", (int)c.actuation, "A", c.A,
                       "w", c.w, "kp1", c.kp1, "ki1", c.ki1, "kp2", c.kp2, "ki2", c.ki2);
}

/* one closed-loop trajectory: the controller's torques are evaluated at the
 * start of each step and held over it (zero-order hold), then uc_step */
typedef struct {
  double *t, *x, *u, *res, *energy;
} Record;

static void record_state(const ucModel* m, const double* x, double t, long k, Record* r)
{
  double c[UC_NLOOP], A[UC_NC * UC_NQ];
  r->t[k] = t;
  memcpy(r->x + k * UC_NX, x, sizeof(double) * UC_NX);
  uc_loop_residual(m, x, c);
  uc_constraint_jacobian(m, x, A);
  double cmax = 0, vmax = 0;
  for (int i = 0; i < UC_NLOOP; i++) cmax = fmax(cmax, fabs(c[i]));
  for (int i = 0; i < UC_NC; i++) {
    double s = 0;
    for (int j = 0; j < UC_NQ; j++) s += A[i * UC_NQ + j] * x[UC_NQ + j];
    vmax = fmax(vmax, fabs(s));
  }
  r->res[2 * k] = cmax;
  r->res[2 * k + 1] = vmax;
  r->energy[k] = uc_energy(m, x, x + UC_NQ);
}

static ucStatus run_rollout(const ucModel* m, const ucController* c, double* x, long k0,
                            double dt, long steps, int substeps, double tilt, Record* r,
                            long* done)
{
  int nu = uc_actuation_size(c->actuation);
  double Q[UC_NQ];
  ucStatus st = UC_OK;
  long k = 0;
  /* t = (k0 + k) dt exactly, so a run split in chunks equals one call */
  record_state(m, x, (double)k0 * dt, 0, r);
  for (; k < steps; k++) {
    double t = (double)(k0 + k) * dt;
    double* u = r->u + k * nu;
    st = uc_control(m, c, t, x, u);
    if (st != UC_OK) break;
    uc_actuate(c->actuation, u, Q);
    st = uc_step(m, x, Q, dt, substeps);
    if (st != UC_OK) break;
    record_state(m, x, (double)(k0 + k + 1) * dt, k + 1, r);
    if (fabs(x[UC_GAMMA]) > tilt || fabs(x[UC_BETA]) > tilt) {
      st = UC_ERR_FALL;
      k++;
      break;
    }
  }
  *done = k;
  return st;
}

static PyObject* py_rollout(PyObject* self, PyObject* args, PyObject* kw)
{
  (void)self;
  static char* kwlist[] = {"params", "controller", "q", "qd", "dt", "steps", "substeps", "k0",
                           "tilt_limit", NULL};
  PyObject *oparams, *octrl, *oq, *oqd, *res = NULL;
  double dt, tilt = 1.0;
  long steps, substeps = 1, k0 = 0;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "OOOOdl|lld:rollout", kwlist, &oparams, &octrl, &oq,
                                   &oqd, &dt, &steps, &substeps, &k0, &tilt))
    return NULL;
  if (!(dt > 0) || !isfinite(dt)) {
    PyErr_SetString(PyExc_ValueError, "dt: expected a finite time step > 0");
    return NULL;
  }
  if (steps < 0 || steps > 100000000) {
    PyErr_Format(PyExc_ValueError, "steps: expected 0 <= steps <= 1e8, got %ld", steps);
    return NULL;
  }
  if (substeps < 1 || substeps > 1000000) {
    PyErr_Format(PyExc_ValueError, "substeps: expected 1 <= substeps <= 1000000, got %ld",
                 substeps);
    return NULL;
  }
  if (k0 < 0) {
    PyErr_SetString(PyExc_ValueError, "k0: expected a first step index >= 0");
    return NULL;
  }
  if (!(tilt > 0)) {
    PyErr_SetString(PyExc_ValueError, "tilt_limit: expected an angle > 0 (rad)");
    return NULL;
  }
  ucModel m;
  ucController c;
  if (parse_model(oparams, &m) || ucp_controller_from_object(octrl, &c)) return NULL;
  int nu = uc_actuation_size(c.actuation);
  PyArrayObject *q = NULL, *qd = NULL, *at = NULL, *ax = NULL, *au = NULL, *ares = NULL,
                *ae = NULL;
  q = ucp_vector(oq, UC_NQ, "q", 1);
  if (!q) goto done;
  qd = ucp_vector(oqd, UC_NQ, "qd", 1);
  if (!qd) goto done;
  npy_intp n1 = steps + 1, dx[2] = {n1, UC_NX}, du[2] = {steps, nu}, dr[2] = {n1, 2};
  at = ucp_zeros(n1);
  ae = ucp_zeros(n1);
  ax = (PyArrayObject*)PyArray_ZEROS(2, dx, NPY_FLOAT64, 0);
  au = (PyArrayObject*)PyArray_ZEROS(2, du, NPY_FLOAT64, 0);
  ares = (PyArrayObject*)PyArray_ZEROS(2, dr, NPY_FLOAT64, 0);
  if (!at || !ae || !ax || !au || !ares) goto done;
  double x[UC_NX];
  memcpy(x, PyArray_DATA(q), sizeof(double) * UC_NQ);
  memcpy(x + UC_NQ, PyArray_DATA(qd), sizeof(double) * UC_NQ);
  Record r = {PyArray_DATA(at), PyArray_DATA(ax), PyArray_DATA(au), PyArray_DATA(ares),
              PyArray_DATA(ae)};
  long n = 0;
  ucStatus st;
  Py_BEGIN_ALLOW_THREADS
  st = run_rollout(&m, &c, x, k0, dt, steps, (int)substeps, tilt, &r, &n);
  Py_END_ALLOW_THREADS
  res = Py_BuildValue("{s:O,s:O,s:O,s:O,s:O,s:i,s:l}", "t", at, "x", ax, "u", au, "residual",
                      ares, "energy", ae, "status", (int)st, "steps", n);
done:
  Py_XDECREF(q);
  Py_XDECREF(qd);
  Py_XDECREF(at);
  Py_XDECREF(ax);
  Py_XDECREF(au);
  Py_XDECREF(ares);
  Py_XDECREF(ae);
  return res;
}

static PyMethodDef control_methods[] = {
  {"control", (PyCFunction)(void (*)(void))py_control, METH_VARARGS | METH_KEYWORDS,
   "control(params, controller, t, q, qd) -> u: the controller's motor torques (uc_control)."},
  {"pattern1_right", py_pattern1_right, METH_VARARGS,
   "pattern1_right(params, psi) -> True when eq. (20) drives link 1 (right thigh)."},
  {"default_controller", py_default_controller, METH_O,
   "default_controller(kind) -> dict of the C defaults (uc_default_controller)."},
  {"rollout", (PyCFunction)(void (*)(void))py_rollout, METH_VARARGS | METH_KEYWORDS,
   "rollout(params, controller, q, qd, dt, steps, substeps=1, k0=0, tilt_limit=1) -> dict\n"
   "from time k0 dt: t (n+1), x (n+1, 22), u (n, nu) held over each step, residual (n+1, 2): max |c| and\n"
   "max |A qd|, energy (n+1), status (ucStatus of the last step; 4 = fell past tilt_limit)\n"
   "and steps (how many were taken). Rows past `steps` are zeros."},
  {NULL, NULL, 0, NULL},
};

int ucp_add_control(PyObject* module)
{
  if (PyModule_AddFunctions(module, control_methods) < 0) return -1;
  return PyModule_AddIntConstant(module, "ERR_FALL", UC_ERR_FALL);
}
