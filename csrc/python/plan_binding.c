/* plan_binding.c -- the trajectory optimizer (plan.c) as _core.plan_* functions
 * on a capsule that owns model, problem and workspace (unicycle/plan.py is the face). */
#include "binding.h"

typedef struct {
  ucModel m;
  ucPlanProblem p;
  ucPlan* d;
  double* zs; /* the per-stage reference p.zref_stages points at, when set */
  int busy;
} PlanBox;

/* SQP iterations one solve may be asked for */
#define UCP_PLAN_MAX_ITER 1000000

static void box_free(PyObject* cap)
{
  PlanBox* b = PyCapsule_GetPointer(cap, "unicycle.plan");
  if (b) uc_plan_delete(b->d), free(b->zs), free(b);
}

/* a solver code as the core's enum (anything else -1, which the core refuses) */
static ucPlanSolver solver_of(double v)
{
  return (ucPlanSolver)(v >= 0 && v <= UC_PLAN_RICCATI && v == (int)v ? (int)v : -1);
}

/* the capsule's box, its horizon N (the size n) and actuation, when no other thread uses it */
static int bind(ucpCall* c, PyObject* cap)
{
  PlanBox* b = PyCapsule_GetPointer(cap, "unicycle.plan");
  if (b && b->busy) PyErr_SetString(PyExc_RuntimeError, "plan: in use by another thread");
  if (!b || b->busy) return -1;
  c->obj = b;
  c->n = uc_plan_view(b->d).N;
  c->act = b->p.actuation;
  c->busy = &b->busy;
  return 0;
}
#define BOX PlanBox* b = c->obj

/* a capsule owning a copy of the model, the problem (checked by uc_plan_init) and its
 * workspace; the arguments by position as plan_new's row names them */
static ucStatus f_new(ucpCall* c)
{
  PlanBox* b = calloc(1, sizeof *b);
  if (!b) return UC_ERR_MEMORY;
  size_t nu = sizeof(double) * (size_t)uc_actuation_size(c->act);
  b->m = c->model;
  b->p = (ucPlanProblem){.actuation = c->act, .N = (int)c->n, .dt = c->dt,
                         .substeps = c->substeps, .w_terminal = c->t[8], .tilt_max = c->t[10],
                         .mu = c->t[11], .reg = c->t[12], .tol = 1e-6,
                         .solver = solver_of(c->t[13])};
  memcpy(b->p.zref, c->in[5], sizeof b->p.zref);
  memcpy(b->p.wz, c->in[6], sizeof b->p.wz);
  memcpy(b->p.wu, c->in[7], nu);
  memcpy(b->p.u_max, c->in[9], nu);
  ucStatus st;
  if ((b->d = uc_plan_new(&b->p, &st)) && (c->res = PyCapsule_New(b, "unicycle.plan", box_free)))
    return UC_OK;
  uc_plan_delete(b->d);
  free(b);
  if (st == UC_ERR_ARGUMENT)
    c->err = PyExc_ValueError, c->why = "plan problem: expected N in 1..1e6, dt > 0, "
        "substeps >= 1, finite zref, finite weights >= 0 (wu > 0), u_max > 0, "
        "0 < tilt_max < pi/2, mu > 0, reg >= 0, a known solver";
  return st == UC_OK ? UC_ERR_MEMORY : st;
}

/* zref NULL: the problem's; o: (status, iter, converged, cost, defect, step, alpha,
 * kkt_error); max_iter an integer in 0..UCP_PLAN_MAX_ITER (unicycle/plan.py names it) */
static ucStatus f_solve(ucpCall* c)
{
  BOX;
  double* o = c->o[0];
  if (!(c->t[2] >= 0 && c->t[2] <= UCP_PLAN_MAX_ITER && c->t[2] == floor(c->t[2]))) {
    c->err = PyExc_ValueError;
    c->why = "max_iter: expected an integer in 0..1000000";
    return UC_ERR_ARGUMENT;
  }
  if (c->in[4]) memcpy(b->p.zref, c->in[4], sizeof b->p.zref);
  uc_plan_interrupt(b->d, ucp_interrupt(c));
  o[0] = uc_plan_solve(&b->m, &b->p, b->d, c->in[1], (int)c->t[2], c->t[3] != 0);
  uc_plan_interrupt(b->d, NULL);
  if (o[0] == UC_ERR_INTERRUPTED) return UC_ERR_INTERRUPTED; /* KeyboardInterrupt raised */
  ucPlanView d = uc_plan_view(b->d);
  const ucPlanReport* r = &d.report;
  double info[] = {r->iter, r->converged, r->cost, r->defect, r->step, r->alpha, r->kkt_error};
  memcpy(c->o[1], d.u, sizeof(double) * (size_t)d.nu); /* the torque an MPC applies */
  return memcpy(o + 1, info, sizeof info), UC_OK;
}
/* a reference per stage ((N+1) x 10), or None: the problem's one zref again */
static ucStatus f_reference(ucpCall* c)
{
  BOX;
  if (!c->in[1]) {
    b->p.zref_stages = NULL;
    return UC_OK;
  }
  size_t n = sizeof(double) * (size_t)(uc_plan_view(b->d).N + 1) * UC_NZ;
  if (!b->zs && !(b->zs = malloc(n))) return UC_ERR_MEMORY;
  memcpy(b->zs, c->in[1], n);
  b->p.zref_stages = b->zs;
  return UC_OK;
}
/* the iterate z, u, lam, x and the last Newton step dz, du, dlam */
static ucStatus f_arrays(ucpCall* c)
{
  BOX;
  ucPlanView d = uc_plan_view(b->d);
  const double* from[] = {d.z, d.u, d.lam, d.x, d.dz, d.du, d.dlam};
  size_t nz = (size_t)(d.N + 1) * UC_NZ, nu = (size_t)(d.N * d.nu), nl = (size_t)d.N * UC_NZ;
  size_t size[] = {nz, nu, nl, (size_t)(d.N + 1) * UC_NX, nz, nu, nl};
  for (int i = 0; i < 7; i++) memcpy(c->o[i], from[i], sizeof(double) * size[i]);
  return UC_OK;
}
/* the KKT of the last linearization (plan_newton) as CSC: its size (n) and nonzeros (k) */
static int bind_kkt(ucpCall* c, PyObject* cap)
{
  if (bind(c, cap)) return -1;
  BOX;
  c->n = uc_plan_view(b->d).nkkt;
  c->k = uc_plan_kkt_export(&b->p, b->d, NULL, NULL, NULL, NULL);
  return 0;
}
static ucStatus f_kkt(ucpCall* c)
{
  BOX;
  return uc_plan_kkt_export(&b->p, b->d, c->o[0], c->o[1], c->o[2], c->o[3]), UC_OK;
}
/* z, u None: the next solve starts from the constant state again */
static ucStatus f_guess(ucpCall* c) { return uc_plan_guess(((PlanBox*)c->obj)->d, c->in[1], c->in[2]); }
static ucStatus f_shift(ucpCall* c) { return uc_plan_shift(((PlanBox*)c->obj)->d), UC_OK; }
/* the Newton step alone (for timing; Planner.kkt), after a solve; interruptible */
static ucStatus f_newton(ucpCall* c)
{
  BOX;
  ucStatus st = UC_OK;
  if (uc_plan_view(b->d).report.iter < 0) {
    c->err = PyExc_RuntimeError;
    c->why = "plan_newton: solve first";
    return UC_ERR_ARGUMENT;
  }
  uc_plan_interrupt(b->d, ucp_interrupt(c)); /* Ctrl-C: KeyboardInterrupt, as in a solve */
  if (c->t[2] != 0) st = uc_plan_linearize(&b->m, &b->p, b->d);
  if (st == UC_OK) st = uc_plan_newton_step(&b->p, b->d, solver_of(c->t[1]));
  uc_plan_interrupt(b->d, NULL);
  return st;
}

static const ucpFn fns[] = {
  {"plan_solve", "$Att|A", {"cap", "x0", "max_iter", "line_search", "zref"}, "x z", f_solve, "8 u",
   'o', 1, bind},
  {"plan_arrays", "$", {"cap"}, NULL, f_arrays, "Nz nu nz Nx Nz nu nz", 'o', 0, bind},
  {"plan_guess", "$|RR", {"cap", "z", "u"}, "Nz nu", f_guess, NULL, 'n', 0, bind},
  {"plan_shift", "$", {"cap"}, NULL, f_shift, NULL, 'n', 0, bind},
  {"plan_newton", "$tt", {"cap", "solver", "linearize"}, NULL, f_newton, NULL, 'n', 1, bind},
  {"plan_kkt", "$", {"cap"}, NULL, f_kkt, "IN Ik k n", 'o', 0, bind_kkt},
  {"plan_new", "PandsAAAtAtttt", {"params", "actuation", "N", "dt", "substeps", "zref", "wz", "wu",
   "w_terminal", "u_max", "tilt_max", "mu", "reg", "solver"}, "z z u u", f_new, NULL, 'O', 0, NULL},
  {"plan_reference", "$|A", {"cap", "zref"}, "Nz", f_reference, NULL, 'n', 0, bind},
};
UCP_WRAP(0) UCP_WRAP(1) UCP_WRAP(2) UCP_WRAP(3) UCP_WRAP(4) UCP_WRAP(5) UCP_WRAP(6)
UCP_WRAP(7)

static PyMethodDef plan_methods[] = {
  UCP_METHOD(6, "plan_new(params, actuation, N, dt, substeps, zref, wz, wu, w_terminal, u_max, "
             "tilt_max, mu, reg, solver) -> capsule"),
  UCP_METHOD(0, "plan_solve(cap, x0, max_iter, line_search, zref=None) -> ((status, iter, ...), u0)"),
  UCP_METHOD(1, "plan_arrays(cap) -> (z, u, lam, x, dz, du, dlam): copies of the iterate and step"),
  UCP_METHOD(2, "plan_guess(cap, z, u): the next solve's start (None, None: cold)"),
  UCP_METHOD(3, "plan_shift(cap): the iterate one step earlier"),
  UCP_METHOD(5, "plan_kkt(cap) -> (indptr, indices, data, rhs): plan_newton's KKT"),
  UCP_METHOD(4, "plan_newton(cap, solver, linearize): linearize (if asked), then the Newton step"),
  UCP_METHOD(7, "plan_reference(cap, zref=None): a reference per stage ((N+1, 10)), or None"),
  {NULL, NULL, 0, NULL},
};

int ucp_add_plan(PyObject* module) { return PyModule_AddFunctions(module, plan_methods); }
