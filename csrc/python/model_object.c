/* model_object.c -- unicycle._core.Model (one constant ucModel and the core's
 * per-env functions on (q, qd)) and the module functions on one model: the
 * parameters, actuate, the step Jacobians, the controllers (control.c) and the
 * recorded rollout (rollout.c). One table: ucp_call parses, allocates, calls, raises. */
#include "binding.h"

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

/* the calls: c->x = (q, qd), c->o the outputs of the table's shapes */
#define Q_ c->x
#define QD_ c->x + UC_NQ
static ucStatus f_acc(ucpCall* c) { return uc_accelerations(c->m, Q_, QD_, c->Q, c->o[0], c->o[1]); }
static ucStatus f_step(ucpCall* c) { return uc_step(c->m, c->x, c->Q, c->dt, c->substeps); }
static ucStatus f_energy(ucpCall* c) { return c->e = uc_energy(c->m, Q_, QD_), UC_OK; }
static ucStatus f_mass(ucpCall* c) { return uc_mass_matrix(c->m, Q_, c->o[0]), UC_OK; }
static ucStatus f_bias(ucpCall* c) { return uc_bias(c->m, Q_, QD_, c->o[0]), UC_OK; }
static ucStatus f_cjac(ucpCall* c) { return uc_constraint_jacobian(c->m, Q_, c->o[0]), UC_OK; }
static ucStatus f_cbias(ucpCall* c) { return uc_constraint_bias(c->m, Q_, QD_, c->o[0]), UC_OK; }
static ucStatus f_loop(ucpCall* c) { return uc_loop_residual(c->m, Q_, c->o[0]), UC_OK; }
static ucStatus f_assemble(ucpCall* c)
{
  const double* v = c->t;
  return uc_assemble(c->m, v[0], v[1], v[2], v[3], v[4], v[5], v[6], c->o[0]);
}
static ucStatus f_complete(ucpCall* c)
{
  ucStatus st = uc_complete_velocity(c->m, Q_, QD_);
  memcpy(c->o[0], QD_, sizeof(double) * UC_NQ);
  return st;
}
static ucStatus f_project(ucpCall* c) { return uc_project(c->m, c->x); }
static ucStatus f_actuate(ucpCall* c) { return uc_actuate(c->act, c->u, c->o[0]), UC_OK; }
static ucStatus f_sjac(ucpCall* c)
{
  return uc_step_jacobians(c->m, c->act, c->x, c->u, c->dt, c->substeps, c->o[3], c->o[0],
                           c->o[1], c->o[2]);
}
static ucStatus f_ajac(ucpCall* c)
{
  return uc_acceleration_jacobians(c->m, c->act, c->x, c->u, c->o[2], c->o[0], c->o[1]);
}
static ucStatus f_control(ucpCall* c) { return uc_control(c->m, &c->ctrl, c->t[2], c->x, c->o[0]); }
static ucStatus f_right(ucpCall* c) { return c->e = uc_pattern1_right(c->m, c->t[1]), UC_OK; }
static ucStatus f_defaults(ucpCall* c)
{
  ucParams p = uc_default_params();
  return memcpy(c->o[0], &p, sizeof p), UC_OK;
}

static const ucpFn fns[] = {
  {"accelerations", "@qvQ", {"q", "qd", "Q"}, f_acc, {{UC_NQ}, {UC_NC}}, 'o', 1},
  {"step", "@qvQd|s", {"q", "qd", "Q", "dt", "substeps"}, f_step, {{0}}, 'x', 1},
  {"energy", "@qv", {"q", "qd"}, f_energy, {{0}}, 'e', 0},
  {"mass_matrix", "@q", {"q"}, f_mass, {{UC_NQ, UC_NQ}}, 'o', 0},
  {"bias", "@qv", {"q", "qd"}, f_bias, {{UC_NQ}}, 'o', 0},
  {"constraint_jacobian", "@q", {"q"}, f_cjac, {{UC_NC, UC_NQ}}, 'o', 0},
  {"constraint_bias", "@qv", {"q", "qd"}, f_cbias, {{UC_NC}}, 'o', 0},
  {"loop_residual", "@q", {"q"}, f_loop, {{UC_NLOOP}}, 'o', 0},
  {"assemble", "@|ttttttt", {"psi", "beta", "alpha", "gamma", "eta", "x0", "y0"}, f_assemble,
   {{UC_NQ}}, 'o', 0},
  {"complete_velocity", "@qv", {"q", "qd"}, f_complete, {{UC_NQ}}, 'o', 0},
  {"project", "@qv", {"q", "qd"}, f_project, {{0}}, 'x', 0},
  {"actuate", "au", {"actuation", "u"}, f_actuate, {{UC_NQ}}, 'o', 0},
  {"step_jacobians", "Maqvuds", {"model", "actuation", "q", "qd", "u", "dt", "substeps"}, f_sjac,
   {{UC_NZ, UC_NZ}, {UC_NZ, -1}, {2, -2}, {UC_NX}}, 'o', 1},
  {"acceleration_jacobians", "Maqvu", {"model", "actuation", "q", "qd", "u"}, f_ajac,
   {{UC_NFREE, UC_NZ}, {UC_NFREE, -1}, {UC_NQ}}, 'o', 0},
  {"control", "Pctqv", {"params", "controller", "t", "q", "qd"}, f_control, {{-1}}, 'o', 0},
  {"pattern1_right", "Pt", {"params", "psi"}, f_right, {{0}}, 'b', 0},
  {"default_params", "", {NULL}, f_defaults, {{UC_NPARAM}}, 'o', 0},
};
UCP_WRAP(0) UCP_WRAP(1) UCP_WRAP(2) UCP_WRAP(3) UCP_WRAP(4) UCP_WRAP(5) UCP_WRAP(6) UCP_WRAP(7)
UCP_WRAP(8) UCP_WRAP(9) UCP_WRAP(10) UCP_WRAP(11) UCP_WRAP(12) UCP_WRAP(13) UCP_WRAP(14)
UCP_WRAP(15) UCP_WRAP(16)

/* the full documentation: unicycle/model.py and docs/api.md */
static PyMethodDef Model_methods[] = {
  UCP_METHOD(0, "accelerations(q, qd, Q) -> (qdd, lam): M qdd + h = Q + A^T lam, A qdd = -Adot qd"),
  UCP_METHOD(1, "step(q, qd, Q, dt, substeps=1) -> (q, qd): RKG with Q held, then projection"),
  UCP_METHOD(2, "energy(q, qd) -> kinetic + potential"),
  UCP_METHOD(3, "mass_matrix(q) -> M (11, 11)"),
  UCP_METHOD(4, "bias(q, qd) -> h (11): Coriolis, centrifugal, gravity, friction"),
  UCP_METHOD(5, "constraint_jacobian(q) -> A (6, 11): loop rows c1..c4, then x and y rolling"),
  UCP_METHOD(6, "constraint_bias(q, qd) -> Adot qd (6)"),
  UCP_METHOD(7, "loop_residual(q) -> c (4)"),
  UCP_METHOD(8, "assemble(psi=0, beta=0, alpha=0, gamma=0, eta=0, x0=0, y0=0) -> q, loops closed"),
  UCP_METHOD(9, "complete_velocity(q, qd) -> qd with x0', y0', th1'..th4' solved"),
  UCP_METHOD(10, "project(q, qd) -> (q, qd) back on c(q) = 0 and A(q) qd = 0"),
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

/* None when the parameters pass uc_params_check, else (status, slot) */
static PyObject* mod_check_params(PyObject* self, PyObject* arg)
{
  ucParams p;
  int bad = -1;
  if (ucp_read(arg, UC_NPARAM, "params", (double*)&p, 0)) return NULL;
  ucStatus st = uc_params_check(&p, &bad);
  return st == UC_OK ? Py_NewRef(Py_None) : Py_BuildValue("(ii)", (int)st, bad);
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

/* the arguments uc_rollout refuses (UC_ERR_ARGUMENT) raise; unicycle/simulate.py names them */
static PyObject* py_rollout(PyObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"params", "controller", "q", "qd", "dt", "steps", "substeps", "k0",
                           "tilt_limit", "actuation", "u", NULL};
  PyObject *oparams, *octrl, *oq, *oqd, *ou = Py_None, *res = NULL;
  double dt, tilt = 1.0, x[UC_NX];
  long long steps, k0 = 0;
  int substeps = 1, act = UC_ACT_ALL;
  ucModel m;
  ucController c;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "OOOOdL|iLdiO:rollout", kwlist, &oparams, &octrl,
                                   &oq, &oqd, &dt, &steps, &substeps, &k0, &tilt, &act, &ou))
    return NULL;
  if (steps < 0 || steps > 100000000)
    return PyErr_Format(PyExc_ValueError, "steps: expected 0 <= steps <= 1e8, got %lld", steps);
  c.actuation = (ucActuation)act; /* controller None: the torques u (steps, nu) are given */
  if (ucp_model_from_params(oparams, &m) ||
      (octrl != Py_None && ucp_controller_from_object(octrl, &c)) || ucp_state(oq, oqd, x))
    return NULL;
  npy_intp nu = uc_actuation_size(c.actuation);
  if (!nu) return ucp_raise(UC_ERR_ARGUMENT, "rollout");
  /* t (n+1), x (n+1, 22), u (n, nu), residual (n+1, 2), energy (n+1) */
  npy_intp d[5][2] = {{steps + 1}, {steps + 1, UC_NX}, {steps, nu}, {steps + 1, 2}, {steps + 1}};
  PyObject* a[5] = {NULL};
  for (int i = 0; i < 5; i++)
    if (!(a[i] = i == 2 && octrl == Py_None ? (PyObject*)ucp_array(ou, steps, nu, "u", UCP_FINITE)
                                            : PyArray_ZEROS(d[i][1] ? 2 : 1, d[i], NPY_FLOAT64, 0)))
      goto done;
  ucRecord r = {UCP_DATA(a[0]), UCP_DATA(a[1]), UCP_DATA(a[2]), UCP_DATA(a[3]), UCP_DATA(a[4])};
  int64_t taken = 0;
  ucStatus st;
  Py_BEGIN_ALLOW_THREADS
  st = uc_rollout(&m, octrl == Py_None ? NULL : &c, c.actuation, x, k0, dt, steps, substeps, tilt,
                  &r, &taken);
  Py_END_ALLOW_THREADS
  res = st == UC_ERR_ARGUMENT ? ucp_raise(st, "rollout")
                              : Py_BuildValue("{s:O,s:O,s:O,s:O,s:O,s:i,s:L}", "t", a[0], "x",
                                              a[1], "u", a[2], "residual", a[3], "energy", a[4],
                                              "status", (int)st, "steps", (long long)taken);
done:
  for (int i = 0; i < 5; i++) Py_XDECREF(a[i]);
  return res;
}

static PyMethodDef model_functions[] = {
  UCP_METHOD(16, "default_params() -> Table 1 as 37 float64 (ucParams)"),
  {"check_params", mod_check_params, METH_O,
   "check_params(params) -> None, or (status, slot) of the first failed check (uc_params_check)."},
  UCP_METHOD(11, "actuate(actuation, u) -> Q (11): generalized forces of motor torques"),
  UCP_METHOD(12, "step_jacobians(model, actuation, q, qd, u, dt, substeps) -> (A, B, P, x_next)"),
  UCP_METHOD(13, "acceleration_jacobians(model, actuation, q, qd, u) -> (Az, Bu, qdd)"),
  UCP_METHOD(14, "control(params, controller, t, q, qd) -> u: the controller's torques (uc_control)"),
  UCP_METHOD(15, "pattern1_right(params, psi) -> True when eq. (20) drives link 1 (right thigh)"),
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

int ucp_add_model(PyObject* module)
{
  ucp_model_type = &ModelType;
  return PyModule_AddFunctions(module, model_functions) || PyModule_AddType(module, &ModelType);
}
