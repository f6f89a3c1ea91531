/* binding.h -- what the binding's files share: the helpers of helpers.c (array
 * conversion, status -> exception, views, models, controllers, the table-driven
 * call, the batch's busy flag). A file includes this and nothing of another. */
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
/* n doubles of obj (exactly n, finite when asked) copied to out; -1 with the error */
int ucp_read(PyObject* obj, npy_intp n, const char* name, double* out, int finite);
/* a new uninitialized (d0,) (d1 0) or (d0, d1) array of a dtype, or NULL */
PyObject* ucp_new(npy_intp d0, npy_intp d1, int type);
#define UCP_DATA(o) PyArray_DATA((PyArrayObject*)(o))
/* a reset mask: n bools, C-contiguous (new reference), or NULL naming reset_mask */
PyArrayObject* ucp_reset_mask(PyObject* obj, size_t n);
/* an array over C memory (strides NULL: C order) keeping `owner` alive */
PyObject* ucp_view(PyObject* owner, int nd, npy_intp* dims, npy_intp* strides, int type,
                   void* data, int writable);

/* the exception of a status (ValueError, FloatingPointError, MemoryError) with
 * `where` and the status's meaning (uc_status_meaning); returns NULL */
PyObject* ucp_raise(ucStatus st, const char* where);

/* the 22-state x from q and qd (finite, 11 each), -1 with the exception; (q, qd) of x */
int ucp_state(PyObject* oq, PyObject* oqd, double* x);
PyObject* ucp_state_tuple(const double* x);
/* a model from a 37-element parameter array; -1 with ValueError */
int ucp_model_from_params(PyObject* params, ucModel* m);
/* a controller from the attributes of unicycle/control.py's classes (kind,
 * actuation_code, its kind's gains); -1 with an exception naming the attribute */
int ucp_controller_from_object(PyObject* obj, ucController* c);

/* METH_FASTCALL | METH_KEYWORDS arguments: out[n] by position or name (NULL when
 * absent), the first `required` present; -1 with TypeError naming fn and the argument */
int ucp_args(PyObject* const* args, Py_ssize_t nargs, PyObject* kwnames, const char* fn,
             const char* const* names, int n, int required, PyObject** out);

/* A table-driven function: its arguments parsed by kind (one char each, '|' before
 * the optional ones; a leading '@': self is a Model): 'M' a Model, 'P' 37 params ->
 * a model, 'c' a controller, 'a' an actuation code, 'q'/'v' q/qd (11, finite) into x,
 * 'Q' (11) and 'u' (nu) finite vectors, 't' a finite number, 'd' a time step > 0,
 * 's' substeps 1..1e6. Then the outputs (shapes; -1 nu, -2 UC_NZ + nu) are zeroed,
 * f is called (the GIL released when nogil) and ret says what is returned: 'o' the
 * outputs (one, or a tuple), 'x' (q, qd) of x, 'e' the float e, 'b' e as a bool. */
enum { UCP_MAXARGS = 8 };
typedef struct {
  const ucModel* m;
  ucActuation act;
  double x[UC_NX], t[UCP_MAXARGS], dt, e; /* t: the 't' arguments by position */
  const double *Q, *u;
  int substeps;
  double* o[4];
  ucModel model; /* the large members last: ucp_call zeroes only what precedes them */
  ucController ctrl;
} ucpCall;
typedef struct {
  const char *name, *kinds, *names[UCP_MAXARGS];
  ucStatus (*f)(ucpCall* c);
  short out[4][2];
  char ret, nogil;
} ucpFn;
PyObject* ucp_call(PyObject* self, PyObject* const* args, Py_ssize_t nargs, PyObject* kwnames,
                   const ucpFn* fn);
/* call<i> and the PyMethodDef of a file's fns[i] */
#define UCP_WRAP(i) \
  static PyObject* call##i(PyObject* s, PyObject* const* a, Py_ssize_t n, PyObject* k) \
  { return ucp_call(s, a, n, k, &fns[i]); }
#define UCP_METHOD(i, doc) \
  {fns[i].name, (PyCFunction)(void (*)(void))call##i, METH_FASTCALL | METH_KEYWORDS, doc}

/* the types' layouts (the files that define them set ucp_*_type) */
typedef struct {
  PyObject_HEAD
  ucModel model;
} ModelObject;
typedef struct {
  PyObject_HEAD
  ucBatch b;
  ucController controller;
  int busy; /* a step or reset is running with the GIL released */
} BatchObject;
extern PyTypeObject *ucp_model_type, *ucp_batch_type;
/* the ucModel of a unicycle._core.Model, or NULL with TypeError */
const ucModel* ucp_model_of(PyObject* obj);
/* 0 when initialized and not being stepped by another thread, else -1 (RuntimeError) */
int ucp_batch_ready(BatchObject* self);
/* stmt with the GIL released and the batch marked busy (other threads keep off it) */
#define UCP_BUSY(bo, stmt) \
  do { \
    (bo)->busy = 1; \
    Py_BEGIN_ALLOW_THREADS stmt; \
    Py_END_ALLOW_THREADS(bo)->busy = 0; \
  } while (0)

/* each file's registration (module.c calls them); 0 on success */
int ucp_add_model(PyObject* module); /* model_object.c: Model, actuate, Jacobians, control */
int ucp_add_batch(PyObject* module); /* batch_object.c: Batch */
int ucp_add_task(PyObject* module);  /* task_object.c: Task */
int ucp_add_plan(PyObject* module);  /* plan_binding.c: the trajectory optimizer */

#endif
