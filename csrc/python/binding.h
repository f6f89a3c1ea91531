/* binding.h -- what the binding's type files share: the helpers of helpers.c
 * (array conversion, status -> exception, views, models, controllers, the
 * batch's busy flag). A type file includes this and nothing of another. */
#ifndef UNICYCLE_BINDING_H
#define UNICYCLE_BINDING_H

#define PY_SSIZE_T_CLEAN
#include <Python.h>

#define NPY_NO_DEPRECATED_API NPY_1_20_API_VERSION
#ifndef UC_BINDING_MAIN
#define NO_IMPORT_ARRAY
#endif
#define PY_ARRAY_UNIQUE_SYMBOL uc_ARRAY_API
#include <numpy/arrayobject.h>

#include "../unicycle.h"

/* The one conversion: obj as a float64 C array (new reference) of shape (rows,)
 * (cols 0) or (rows, cols) (rows < 0: any), else NULL with TypeError (not real
 * numbers) or ValueError (shape; NaN/inf with UCP_FINITE) naming `name`.
 * UCP_ACTIONS: the envs' convention, bools accepted, every refusal a ValueError. */
enum { UCP_FINITE = 1, UCP_ACTIONS = 2 };
PyArrayObject* ucp_array(PyObject* obj, npy_intp rows, npy_intp cols, const char* name,
                         int flags);
#define ucp_vector(obj, n, name, finite) ucp_array(obj, n, 0, name, (finite) ? UCP_FINITE : 0)
#define ucp_matrix(obj, r, c, name, finite) ucp_array(obj, r, c, name, (finite) ? UCP_FINITE : 0)
PyArrayObject* ucp_zeros(npy_intp n); /* a new (n,) float64 array of zeros */

/* the exception of a status (ValueError, FloatingPointError, MemoryError, ...)
 * with `where` and the status's meaning (uc_status_meaning); returns NULL */
PyObject* ucp_raise(ucStatus st, const char* where);

/* the 22-state x from q and qd (finite, 11 each); -1 with the exception */
int ucp_state(PyObject* oq, PyObject* oqd, double* x);
/* (q, qd) as two new arrays from x (22), or NULL */
PyObject* ucp_state_tuple(const double* x);

/* a model from a 37-element parameter array; -1 with ValueError */
int ucp_model_from_params(PyObject* params, ucModel* m);

/* an array over C memory (strides NULL: C order) keeping `owner` alive */
PyObject* ucp_view(PyObject* owner, int nd, npy_intp* dims, npy_intp* strides, int type,
                   void* data, int writable);

/* a reset mask: n bools, C-contiguous (new reference), or NULL naming reset_mask */
PyArrayObject* ucp_reset_mask(PyObject* obj, size_t n);

/* a controller from the attributes of the classes in unicycle/control.py (kind,
 * actuation_code, the gains of its kind); -1 with an exception naming the attribute */
int ucp_controller_from_object(PyObject* obj, ucController* c);

/* METH_FASTCALL | METH_KEYWORDS arguments: out[n] by position or name (NULL when
 * absent), the first `required` present; -1 with TypeError naming fn and the argument */
int ucp_args(PyObject* const* args, Py_ssize_t nargs, PyObject* kwnames, const char* fn,
             const char* const* names, int n, int required, PyObject** out);

/* unicycle._core.Batch's layout; batch_object.c sets ucp_batch_type, the task file
 * checks its argument against it */
typedef struct {
  PyObject_HEAD
  ucBatch b;
  ucController controller;
  int busy; /* a step or reset is running with the GIL released */
} BatchObject;
extern PyTypeObject* ucp_batch_type;

/* 0 when initialized and not being stepped by another thread, else -1 (RuntimeError) */
int ucp_batch_ready(BatchObject* self);

/* unicycle._core.Model's layout; model_object.c sets ucp_model_type */
typedef struct {
  PyObject_HEAD
  ucModel model;
} ModelObject;
extern PyTypeObject* ucp_model_type;

/* the ucModel of a unicycle._core.Model, or NULL with TypeError */
const ucModel* ucp_model_of(PyObject* obj);

/* each type file's registration (module.c calls them); 0 on success */
int ucp_add_model(PyObject* module);    /* model_object.c: Model, params, actuate */
int ucp_add_batch(PyObject* module);    /* batch_object.c: Batch */
int ucp_add_task(PyObject* module);     /* task_object.c: Task */
int ucp_add_control(PyObject* module);  /* control_functions.c: control, rollout */
int ucp_add_jacobian(PyObject* module); /* jacobian_binding.c: step Jacobians */
int ucp_add_plan(PyObject* module);     /* plan_binding.c: the trajectory optimizer */
int ucp_add_build_info(PyObject* module); /* build_info.c: build_info() */

#endif
