/* plan_binding.c -- the trajectory optimizer (plan.c) as _core.plan_*
 * functions on a capsule that owns model, problem and workspace. */
#include "binding.h"

#include <stdlib.h>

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

static PlanBox* box_of(PyObject* cap)
{
  PlanBox* b = PyCapsule_GetPointer(cap, "unicycle.plan");
  if (b && b->busy) {
    PyErr_SetString(PyExc_RuntimeError, "plan: in use by another thread");
    return NULL;
  }
  return b;
}

/* copies n doubles of obj (exactly n elements) into out; -1 with the error */
static int read_vec(PyObject* obj, npy_intp n, const char* name, double* out, int finite)
{
  PyArrayObject* a = ucp_vector(obj, n, name, finite);
  if (!a) return -1;
  memcpy(out, PyArray_DATA(a), sizeof(double) * (size_t)n);
  Py_DECREF(a);
  return 0;
}

static PyObject* plan_new(PyObject* self, PyObject* args)
{
  PyObject *params, *zref, *wz, *wu, *umax;
  PlanBox* b = calloc(1, sizeof *b);
  if (!b) return PyErr_NoMemory();
  ucPlanProblem* p = &b->p;
  int act, solver;
  if (!PyArg_ParseTuple(args, "OiidiOOOdOdddi", &params, &act, &p->N, &p->dt, &p->substeps,
                        &zref, &wz, &wu, &p->w_terminal, &umax, &p->tilt_max, &p->mu, &p->reg,
                        &solver))
    goto fail;
  p->actuation = (ucActuation)act, p->solver = (ucPlanSolver)solver, p->tol = 1e-6;
  int nu = uc_actuation_size(p->actuation);
  if (nu == 0) {
    PyErr_Format(PyExc_ValueError, "actuation: unknown code %d", act);
    goto fail;
  }
  if (ucp_model_from_params(params, &b->m) < 0 || read_vec(zref, UC_NZ, "zref", p->zref, 1) < 0 ||
      read_vec(wz, UC_NZ, "wz", p->wz, 1) < 0 || read_vec(wu, nu, "wu", p->wu, 1) < 0 ||
      read_vec(umax, nu, "u_max", p->u_max, 1) < 0)
    goto fail;
  if (uc_plan_check(p) != UC_OK) {
    PyErr_SetString(PyExc_ValueError,
                    "plan problem: expected N >= 1, dt > 0, substeps >= 1, finite zref, finite "
                    "weights >= 0 (wu > 0), u_max > 0, 0 < tilt_max < pi/2, mu > 0, reg >= 0");
    goto fail;
  }
  ucStatus st = uc_plan_init(&b->d, p);
  if (st != UC_OK) {
    PyErr_NoMemory();
    goto fail;
  }
  PyObject* cap = PyCapsule_New(b, "unicycle.plan", box_free);
  if (!cap) uc_plan_free(&b->d), free(b);
  return cap;
fail:
  free(b);
  return NULL;
}

static PyObject* plan_solve(PyObject* self, PyObject* args)
{
  PyObject *cap, *x0, *zref = Py_None;
  int max_iter, line_search;
  if (!PyArg_ParseTuple(args, "OOii|O", &cap, &x0, &max_iter, &line_search, &zref)) return NULL;
  PlanBox* b = box_of(cap);
  if (!b) return NULL;
  double x[UC_NX];
  if (read_vec(x0, UC_NX, "x0", x, 1) < 0) return NULL;
  if (zref != Py_None && read_vec(zref, UC_NZ, "zref", b->p.zref, 1) < 0) return NULL;
  b->busy = 1;
  ucStatus st;
  Py_BEGIN_ALLOW_THREADS
  st = uc_plan_solve(&b->m, &b->p, &b->d, x, max_iter, line_search);
  Py_END_ALLOW_THREADS
  b->busy = 0;
  const ucPlan* d = &b->d;
  return Py_BuildValue("iiiddddd", (int)st, d->iter, d->converged, d->cost, d->defect, d->step,
                       d->alpha, 0.0);
}

static PyObject* copy(const double* src, npy_intp r, npy_intp c)
{
  npy_intp dims[2] = {r, c};
  PyObject* a = PyArray_SimpleNew(2, dims, NPY_FLOAT64);
  if (a) memcpy(PyArray_DATA((PyArrayObject*)a), src, sizeof(double) * (size_t)(r * c));
  return a;
}

static PyObject* plan_arrays(PyObject* self, PyObject* cap)
{
  PlanBox* b = box_of(cap);
  if (!b) return NULL;
  const ucPlan* d = &b->d;
  return Py_BuildValue("{sNsNsNsN}", "z", copy(d->z, d->N + 1, UC_NZ), "u", copy(d->u, d->N, d->nu),
                       "lam", copy(d->lam, d->N, UC_NZ), "x", copy(d->x, d->N + 1, UC_NX));
}

/* plan_guess(cap, z, u): the next solve starts from this iterate;
 * plan_guess(cap, None, None): from the constant state again */
static PyObject* plan_guess(PyObject* self, PyObject* args)
{
  PyObject *cap, *z, *u;
  if (!PyArg_ParseTuple(args, "OOO", &cap, &z, &u)) return NULL;
  PlanBox* b = box_of(cap);
  if (!b) return NULL;
  ucPlan* d = &b->d;
  if (z == Py_None) {
    d->iter = -1;
    Py_RETURN_NONE;
  }
  if (read_vec(z, (npy_intp)(d->N + 1) * UC_NZ, "z", d->z, 0) < 0 ||
      read_vec(u, (npy_intp)d->N * d->nu, "u", d->u, 0) < 0)
    return NULL;
  d->iter = 0;
  Py_RETURN_NONE;
}

static PyObject* plan_shift(PyObject* self, PyObject* cap)
{
  PlanBox* b = box_of(cap);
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
  if (!PyArg_ParseTuple(args, "Oi", &cap, &solver)) return NULL;
  PlanBox* b = box_of(cap);
  if (!b) return NULL;
  ucPlan* d = &b->d;
  if (d->iter < 0) {
    PyErr_SetString(PyExc_RuntimeError, "plan_kkt: solve first");
    return NULL;
  }
  ucStatus st = uc_plan_linearize(&b->m, &b->p, d);
  if (st == UC_OK) st = uc_plan_newton_step(&b->p, d, (ucPlanSolver)solver);
  if (st != UC_OK) return ucp_raise(st, "plan_kkt");
  int n = d->nkkt, nnz = uc_plan_kkt_export(&b->p, d, NULL, NULL, NULL, NULL);
  npy_intp dp = n + 1, dn = nnz, dr = n;
  PyObject* ap = PyArray_SimpleNew(1, &dp, NPY_INT32);
  PyObject* ai = PyArray_SimpleNew(1, &dn, NPY_INT32);
  PyObject* ax = PyArray_SimpleNew(1, &dn, NPY_FLOAT64);
  PyObject* rhs = PyArray_SimpleNew(1, &dr, NPY_FLOAT64);
  if (!ap || !ai || !ax || !rhs) {
    Py_XDECREF(ap), Py_XDECREF(ai), Py_XDECREF(ax), Py_XDECREF(rhs);
    return NULL;
  }
  uc_plan_kkt_export(&b->p, d, PyArray_DATA((PyArrayObject*)ap), PyArray_DATA((PyArrayObject*)ai),
                     PyArray_DATA((PyArrayObject*)ax), PyArray_DATA((PyArrayObject*)rhs));
  return Py_BuildValue("NNNNNNN", ap, ai, ax, rhs, copy(d->dz, d->N + 1, UC_NZ),
                       copy(d->du, d->N, d->nu), copy(d->dlam, d->N, UC_NZ));
}

/* plan_newton(cap, solver, linearize): the Newton step alone (for timing) */
static PyObject* plan_newton(PyObject* self, PyObject* args)
{
  PyObject* cap;
  int solver, lin;
  if (!PyArg_ParseTuple(args, "Oip", &cap, &solver, &lin)) return NULL;
  PlanBox* b = box_of(cap);
  if (!b) return NULL;
  if (b->d.iter < 0) return PyErr_Format(PyExc_RuntimeError, "plan_newton: solve first");
  ucStatus st = UC_OK;
  b->busy = 1;
  Py_BEGIN_ALLOW_THREADS
  if (lin) st = uc_plan_linearize(&b->m, &b->p, &b->d);
  if (st == UC_OK) st = uc_plan_newton_step(&b->p, &b->d, (ucPlanSolver)solver);
  Py_END_ALLOW_THREADS
  b->busy = 0;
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

int ucp_add_plan(PyObject* module)
{
  return PyModule_AddFunctions(module, plan_methods);
}
