/* plan_binding.c -- the trajectory optimizer (plan.c) as _core.plan_* functions
 * on a capsule that owns model, problem and workspace (unicycle/plan.py is the face). */
#include "binding.h"

#include <stdlib.h>
#include <string.h>

typedef struct {
  ucModel m;
  ucPlanProblem p;
  ucPlan d;
  int busy;
} PlanBox;

static void box_free(PyObject* cap)
{
  PlanBox* b = PyCapsule_GetPointer(cap, "unicycle.plan");
  if (b) uc_plan_free(&b->d), free(b);
}

/* the box of a capsule that no other thread is using (and, for `solved`, solved once) */
static PlanBox* box_of(PyObject* cap, const char* solved)
{
  PlanBox* b = PyCapsule_GetPointer(cap, "unicycle.plan");
  if (b && b->busy)
    return PyErr_SetString(PyExc_RuntimeError, "plan: in use by another thread"), NULL;
  if (b && solved && b->d.iter < 0)
    return PyErr_Format(PyExc_RuntimeError, "%s: solve first", solved), NULL;
  return b;
}

static PyObject* plan_new(PyObject* self, PyObject* args)
{
  PyObject *params, *zref, *wz, *wu, *umax, *cap;
  PlanBox* b = calloc(1, sizeof *b);
  if (!b) return PyErr_NoMemory();
  ucPlanProblem* p = &b->p;
  int act, solver, nu = 0;
  if (!PyArg_ParseTuple(args, "OiidiOOOdOdddi", &params, &act, &p->N, &p->dt, &p->substeps,
                        &zref, &wz, &wu, &p->w_terminal, &umax, &p->tilt_max, &p->mu, &p->reg,
                        &solver))
    goto fail;
  p->actuation = (ucActuation)act, p->solver = (ucPlanSolver)solver, p->tol = 1e-6;
  if (!(nu = uc_actuation_size(p->actuation)))
    PyErr_Format(PyExc_ValueError, "actuation: unknown code %d", act);
  else if (ucp_model_from_params(params, &b->m) || ucp_read(zref, UC_NZ, "zref", p->zref, 1) ||
           ucp_read(wz, UC_NZ, "wz", p->wz, 1) || ucp_read(wu, nu, "wu", p->wu, 1) ||
           ucp_read(umax, nu, "u_max", p->u_max, 1))
    ;
  else if (uc_plan_check(p) != UC_OK)
    PyErr_SetString(PyExc_ValueError,
                    "plan problem: expected N >= 1, dt > 0, substeps >= 1, finite zref, finite "
                    "weights >= 0 (wu > 0), u_max > 0, 0 < tilt_max < pi/2, mu > 0, reg >= 0");
  else if (uc_plan_init(&b->d, p) != UC_OK)
    PyErr_NoMemory();
  else if ((cap = PyCapsule_New(b, "unicycle.plan", box_free)))
    return cap;
  else
    uc_plan_free(&b->d);
fail:
  free(b);
  return NULL;
}

static PyObject* plan_solve(PyObject* self, PyObject* args)
{
  PyObject *cap, *x0, *zref = Py_None;
  int max_iter, line_search;
  double x[UC_NX];
  if (!PyArg_ParseTuple(args, "OOii|O", &cap, &x0, &max_iter, &line_search, &zref)) return NULL;
  PlanBox* b = box_of(cap, NULL);
  if (!b || ucp_read(x0, UC_NX, "x0", x, 1) ||
      (zref != Py_None && ucp_read(zref, UC_NZ, "zref", b->p.zref, 1)))
    return NULL;
  ucStatus st;
  UCP_BUSY(b, st = uc_plan_solve(&b->m, &b->p, &b->d, x, max_iter, line_search));
  const ucPlan* d = &b->d;
  return Py_BuildValue("iiiddddd", (int)st, d->iter, d->converged, d->cost, d->defect, d->step,
                       d->alpha, 0.0);
}

/* a new (r, c) float64 copy of src */
static PyObject* copy(const double* src, npy_intp r, npy_intp c)
{
  PyObject* a = ucp_new(r, c, NPY_FLOAT64);
  if (a) memcpy(UCP_DATA(a), src, sizeof(double) * (size_t)(r * c));
  return a;
}

static PyObject* plan_arrays(PyObject* self, PyObject* cap)
{
  PlanBox* b = box_of(cap, NULL);
  const ucPlan* d = b ? &b->d : NULL;
  return d ? Py_BuildValue("{sNsNsNsN}", "z", copy(d->z, d->N + 1, UC_NZ), "u",
                           copy(d->u, d->N, d->nu), "lam", copy(d->lam, d->N, UC_NZ), "x",
                           copy(d->x, d->N + 1, UC_NX))
           : NULL;
}

/* plan_guess(cap, z, u): the next solve starts from this iterate;
 * plan_guess(cap, None, None): from the constant state again */
static PyObject* plan_guess(PyObject* self, PyObject* args)
{
  PyObject *cap, *z, *u;
  PlanBox* b = PyArg_ParseTuple(args, "OOO", &cap, &z, &u) ? box_of(cap, NULL) : NULL;
  ucPlan* d = b ? &b->d : NULL;
  if (!d || (z != Py_None && (ucp_read(z, (npy_intp)(d->N + 1) * UC_NZ, "z", d->z, 0) ||
                              ucp_read(u, (npy_intp)d->N * d->nu, "u", d->u, 0))))
    return NULL;
  d->iter = z == Py_None ? -1 : 0;
  Py_RETURN_NONE;
}

static PyObject* plan_shift(PyObject* self, PyObject* cap)
{
  PlanBox* b = box_of(cap, NULL);
  if (!b) return NULL;
  uc_plan_shift(&b->d);
  Py_RETURN_NONE;
}

/* plan_kkt(cap, solver): the KKT of the linearization at the current
 * iterate (after a solve) and the Newton step `solver` gives for it */
static PyObject* plan_kkt(PyObject* self, PyObject* args)
{
  PyObject* cap;
  int solver;
  PlanBox* b = PyArg_ParseTuple(args, "Oi", &cap, &solver) ? box_of(cap, "plan_kkt") : NULL;
  if (!b) return NULL;
  ucPlan* d = &b->d;
  ucStatus st = uc_plan_linearize(&b->m, &b->p, d);
  if (st == UC_OK) st = uc_plan_newton_step(&b->p, d, (ucPlanSolver)solver);
  if (st != UC_OK) return ucp_raise(st, "plan_kkt");
  int n = d->nkkt, nnz = uc_plan_kkt_export(&b->p, d, NULL, NULL, NULL, NULL);
  PyObject *ap = ucp_new(n + 1, 0, NPY_INT32), *ai = ucp_new(nnz, 0, NPY_INT32),
           *ax = ucp_new(nnz, 0, NPY_FLOAT64), *rhs = ucp_new(n, 0, NPY_FLOAT64);
  if (!ap || !ai || !ax || !rhs) {
    Py_XDECREF(ap), Py_XDECREF(ai), Py_XDECREF(ax), Py_XDECREF(rhs);
    return NULL;
  }
  uc_plan_kkt_export(&b->p, d, UCP_DATA(ap), UCP_DATA(ai), UCP_DATA(ax), UCP_DATA(rhs));
  return Py_BuildValue("NNNNNNN", ap, ai, ax, rhs, copy(d->dz, d->N + 1, UC_NZ),
                       copy(d->du, d->N, d->nu), copy(d->dlam, d->N, UC_NZ));
}

/* plan_newton(cap, solver, linearize): the Newton step alone (for timing) */
static PyObject* plan_newton(PyObject* self, PyObject* args)
{
  PyObject* cap;
  int solver, lin;
  PlanBox* b = PyArg_ParseTuple(args, "Oip", &cap, &solver, &lin) ? box_of(cap, "plan_newton")
                                                                  : NULL;
  if (!b) return NULL;
  ucStatus st = UC_OK;
  UCP_BUSY(b, if (lin) st = uc_plan_linearize(&b->m, &b->p, &b->d);
           if (st == UC_OK) st = uc_plan_newton_step(&b->p, &b->d, (ucPlanSolver)solver));
  if (st != UC_OK) return ucp_raise(st, "plan_newton");
  Py_RETURN_NONE;
}

static PyMethodDef plan_methods[] = {
  {"plan_new", plan_new, METH_VARARGS, "plan_new(params, act, N, dt, substeps, zref, wz, wu, "
   "w_terminal, u_max, tilt_max, mu, reg, solver) -> capsule"},
  {"plan_solve", plan_solve, METH_VARARGS,
   "plan_solve(cap, x0, max_iter, line_search, zref=None) -> (status, iter, converged, cost, "
   "defect, step, alpha, 0)"},
  {"plan_arrays", plan_arrays, METH_O, "plan_arrays(cap) -> {z, u, lam, x} (copies)"},
  {"plan_guess", plan_guess, METH_VARARGS, "plan_guess(cap, z, u): the next solve's start"},
  {"plan_shift", plan_shift, METH_O, "plan_shift(cap): the iterate one step earlier"},
  {"plan_kkt", plan_kkt, METH_VARARGS,
   "plan_kkt(cap, solver) -> (indptr, indices, data, rhs, dz, du, dlam)"},
  {"plan_newton", plan_newton, METH_VARARGS,
   "plan_newton(cap, solver, linearize): linearize (if asked), then the Newton step"},
  {NULL, NULL, 0, NULL},
};

int ucp_add_plan(PyObject* module) { return PyModule_AddFunctions(module, plan_methods); }
