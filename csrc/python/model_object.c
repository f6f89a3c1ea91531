/* model_object.c -- unicycle._core.Model (one constant ucModel and the core's
 * per-env functions on (q, qd)) and the module functions on one model: the
 * parameters, actuate, the step Jacobians, the controllers (control.c) and the
 * recorded rollout (rollout.c). One table: ucp_call parses, allocates, calls, raises. */
#include "binding.h"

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
static ucStatus f_acc(ucpCall* c) { return uc_accelerations(c->m, Q_, QD_, c->in[2], c->o[0], c->o[1]); }
/* x = (q, qd) into the outputs "q q" */
static ucStatus state(ucpCall* c, ucStatus st)
{
  memcpy(c->o[0], Q_, sizeof(double) * UC_NQ);
  memcpy(c->o[1], QD_, sizeof(double) * UC_NQ);
  return st;
}
/* the core's step: a diverged one (a thigh or shank turned by more than pi) is its
 * UC_ERR_PROJECTION, as in every batch path (lanes/step.inl's turn_check) */
static ucStatus f_step(ucpCall* c)
{
  return state(c, uc_step(c->m, c->x, c->in[2], c->dt, c->substeps));
}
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
static ucStatus f_project(ucpCall* c) { return state(c, uc_project(c->m, c->x)); }
static ucStatus f_full(ucpCall* c) { return uc_full_state(c->m, c->in[0], c->o[0]); }
static ucStatus f_actuate(ucpCall* c) { return uc_actuate(c->act, c->in[1], c->o[0]), UC_OK; }
static ucStatus f_sjac(ucpCall* c)
{
  ucStatus st = uc_step_jacobians(c->m, c->act, c->x, c->in[4], c->dt, c->substeps, c->o[3],
                                  c->o[0], c->o[1], c->o[2]);
  if (st != UC_OK || !c->flag) return st;
  return uc_step_param_jacobian(c->m, c->act, c->x, c->in[4], c->dt, c->substeps, NULL, c->o[4]);
}
static ucStatus f_svjp(ucpCall* c)
{
  return uc_step_vjp_params(c->m, c->act, c->x, c->in[4], c->dt, c->substeps, c->in[5], c->o[2],
                            c->o[0], c->o[1], c->flag ? c->o[3] : NULL);
}
static ucStatus f_ajac(ucpCall* c)
{
  return uc_acceleration_jacobians(c->m, c->act, c->x, c->in[4], c->o[2], c->o[0], c->o[1]);
}
static ucStatus f_control(ucpCall* c) { return uc_control(c->m, &c->ctrl, c->t[2], c->x, c->o[0]); }
static ucStatus f_right(ucpCall* c) { return c->e = uc_pattern1_right(c->m, c->t[1]), UC_OK; }
static ucStatus f_defaults(ucpCall* c) { return *(ucParams*)c->o[0] = uc_default_params(), UC_OK; }

static ucStatus f_check(ucpCall* c)
{
  int32_t* o = c->o[0];
  int bad = -1;
  o[0] = (int32_t)uc_params_check(&c->model.p, &bad);
  return o[1] = bad, UC_OK;
}
/* a kind's uc_default_controller: its actuation and the paper's six gains (contiguous) */
static ucStatus f_default(ucpCall* c)
{
  double* o = c->o[0];
  if (!(c->t[0] >= UC_CTRL_NONE && c->t[0] <= UC_CTRL_LINEAR)) return UC_ERR_ARGUMENT;
  ucController d = uc_default_controller((ucControlKind)c->t[0]);
  return o[0] = d.actuation, memcpy(o + 1, &d.A, 6 * sizeof(double)), UC_OK;
}
/* controller NULL: the torques u (steps, nu) are given; a failed step is data (status) */
static ucStatus f_rollout(ucpCall* c)
{
  ucRecord r = {c->o[0], c->o[1], c->o[2], c->o[3], c->o[4]};
  if (!c->ctl && !c->in[10]) return UC_ERR_ARGUMENT;
  if (!c->ctl) memcpy(r.u, c->in[10], sizeof(double) * (size_t)(c->n * uc_actuation_size(c->act)));
  ucStatus st = uc_rollout(c->m, c->ctl, c->act, c->x, (int64_t)c->t[8], c->dt, c->n,
                           c->substeps, c->t[9], &r, &c->count);
  return c->e = st, st == UC_ERR_ARGUMENT ? st : UC_OK;
}

#define M ucp_bind_model /* self is a Model */
static const ucpFn fns[] = {
  {"accelerations", "qvA", {"q", "qd", "Q"}, "q", f_acc, "q c", 'o', 1, M},
  {"step", "qvAd|s", {"q", "qd", "Q", "dt", "substeps"}, "q", f_step, "q q", 'o', 1, M},
  {"energy", "qv", {"q", "qd"}, NULL, f_energy, NULL, 'e', 0, M},
  {"mass_matrix", "q", {"q"}, NULL, f_mass, "qq", 'o', 0, M},
  {"bias", "qv", {"q", "qd"}, NULL, f_bias, "q", 'o', 0, M},
  {"constraint_jacobian", "q", {"q"}, NULL, f_cjac, "cq", 'o', 0, M},
  {"constraint_bias", "qv", {"q", "qd"}, NULL, f_cbias, "c", 'o', 0, M},
  {"loop_residual", "q", {"q"}, NULL, f_loop, "l", 'o', 0, M},
  {"assemble", "|ttttttt", {"psi", "beta", "alpha", "gamma", "eta", "x0", "y0"}, NULL,
   f_assemble, "q", 'o', 0, M},
  {"complete_velocity", "qv", {"q", "qd"}, NULL, f_complete, "q", 'o', 0, M},
  {"project", "qv", {"q", "qd"}, NULL, f_project, "q q", 'o', 0, M},
  {"actuate", "aA", {"actuation", "u"}, "u", f_actuate, "q", 'o', 0, NULL},
  {"step_jacobians", "MaqvAds|b", {"model", "actuation", "q", "qd", "u", "dt", "substeps",
   "wrt_params"}, "u", f_sjac, "zz zu 2w x yP", 'o', 1, NULL},
  {"acceleration_jacobians", "MaqvA", {"model", "actuation", "q", "qd", "u"}, "u", f_ajac,
   "ez eu q", 'o', 0, NULL},
  {"control", "Pctqv", {"params", "controller", "t", "q", "qd"}, NULL, f_control, "u", 'o', 0, NULL},
  {"pattern1_right", "Pt", {"params", "psi"}, NULL, f_right, NULL, 'e', 0, NULL},
  {"default_params", "", {NULL}, NULL, f_defaults, "p", 'o', 0, NULL},
  {"check_params", "p", {"params"}, NULL, f_check, "I2", 'o', 0, NULL},
  {"rollout", "Pacqvdnstt|A", {"params", "actuation", "controller", "q", "qd", "dt", "steps",
   "substeps", "k0", "tilt_limit", "u"}, "nu", f_rollout, "N Nx nu N2 N", 'r', 1, NULL},
  {"default_controller", "t", {"kind"}, NULL, f_default, "7", 'o', 0, NULL},
  {"full_state", "A", {"z"}, "z", f_full, "x", 'o', 0, M},
  {"step_vjp", "MaqvARds|b", {"model", "actuation", "q", "qd", "u", "g", "dt", "substeps",
   "wrt_params"}, "u y", f_svjp, "y u x P", 'o', 1, NULL},
};
#undef M
UCP_WRAP(0) UCP_WRAP(1) UCP_WRAP(2) UCP_WRAP(3) UCP_WRAP(4) UCP_WRAP(5) UCP_WRAP(6) UCP_WRAP(7)
UCP_WRAP(8) UCP_WRAP(9) UCP_WRAP(10) UCP_WRAP(11) UCP_WRAP(12) UCP_WRAP(13) UCP_WRAP(14)
UCP_WRAP(15) UCP_WRAP(16) UCP_WRAP(17) UCP_WRAP(18) UCP_WRAP(19) UCP_WRAP(20)
UCP_WRAP(21)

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
  UCP_METHOD(20, "full_state(z (10)) -> x (22): loops closed, dependent rates completed"),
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

static PyMethodDef model_functions[] = {
  UCP_METHOD(16, "default_params() -> Table 1 as 37 float64 (ucParams)"),
  UCP_METHOD(17, "check_params(params) -> int32 (status, slot) of the first failed check, or 0"),
  UCP_METHOD(11, "actuate(actuation, u) -> Q (11): generalized forces of motor torques"),
  UCP_METHOD(12, "step_jacobians(model, actuation, q, qd, u, dt, substeps, wrt_params=False) -> "
             "(A, B, P, x_next, S): S (12, 37) = ds+/dp, (12, 0) unless wrt_params"),
  UCP_METHOD(21, "step_vjp(model, actuation, q, qd, u, g (12), dt, substeps, wrt_params=False) "
             "-> (gs, gu, x_next, gp): gp (37) = (ds+/dp)^T g, (0,) unless wrt_params"),
  UCP_METHOD(13, "acceleration_jacobians(model, actuation, q, qd, u) -> (Az, Bu, qdd)"),
  UCP_METHOD(14, "control(params, controller, t, q, qd) -> u: the controller's torques (uc_control)"),
  UCP_METHOD(15, "pattern1_right(params, psi) -> 1.0 when eq. (20) drives link 1 (right thigh)"),
  UCP_METHOD(19, "default_controller(kind) -> (actuation, A, w, kp1, ki1, kp2, ki2): the C's"),
  UCP_METHOD(18, "rollout(params, actuation, controller, q, qd, dt, steps, substeps, k0, "
             "tilt_limit, u) -> ((t, x, u, residual, energy), status, steps taken): uc_rollout"),
  {NULL, NULL, 0, NULL},
};

int ucp_add_model(PyObject* module)
{
  ucp_model_type = &ModelType;
  return PyModule_AddFunctions(module, model_functions) || PyModule_AddType(module, &ModelType);
}
