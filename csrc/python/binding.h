/* binding.h -- what the binding's files share: the helpers of helpers.c (array
 * conversion, status -> exception, views, models, controllers, the table-driven
 * call, the batch's busy flag). A file includes this and nothing of another. */
#ifndef UNICYCLE_BINDING_H
#define UNICYCLE_BINDING_H

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>
#include <structmember.h>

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
 * UCP_ACTIONS: the envs' convention, bools accepted, every refusal a ValueError.
 * UCP_BOOL, UCP_INDEX: a bool or an int64 array instead (of bools, of integers).
 * UCP_KEEP32: a float32 array stays float32 (the others become float64).
 * UCP_ANYSHAPE: any shape (rows and cols unread), bools taken as 0 and 1 (numpy.asarray(obj,
 * float64)): the paths' arguments */
enum { UCP_FINITE = 1, UCP_ACTIONS = 2, UCP_BOOL = 4, UCP_INDEX = 8, UCP_KEEP32 = 16,
       UCP_ANYSHAPE = 32 };
PyArrayObject* ucp_array(PyObject* obj, npy_intp rows, npy_intp cols, const char* name,
                         int flags);
/* n doubles of obj (exactly n; flags as ucp_array) copied to out, a float32 or
 * float64 vector read in place; -1 with the error */
int ucp_read(PyObject* obj, npy_intp n, const char* name, double* out, int flags);
/* an array over C memory (strides NULL: C order) keeping `owner` alive */
PyObject* ucp_view(PyObject* owner, int nd, npy_intp* dims, npy_intp* strides, int type,
                   void* data, int writable);

/* the exception of a status (ValueError, FloatingPointError, MemoryError): "where: meaning"
 * (uc_status_meaning), e.status the status's name (uc_status_name); returns NULL */
PyObject* ucp_raise(ucStatus st, const char* where);

/* a model from a 37-element parameter array; -1 with ValueError */
int ucp_model_from_params(PyObject* params, ucModel* m);
/* a controller from the attributes of unicycle/control.py's classes (kind, and
 * spec: the actuation and gains, one array); -1 with an exception naming the attribute */
int ucp_controller_from_object(PyObject* obj, ucController* c);

/* A table-driven function (one ucpFn row per Python function or method): its
 * arguments by position or name, parsed by kind (one char each, '|' before the
 * optional ones; None: no controller, all envs, an optional 'A' 'R' 'm' absent):
 *   '$' the object fn->bind binds (else bind gets self)   'M' a Model
 *   'P' 37 params -> a model     'p' 37 params, unchecked (into model.p)
 *   'c' a controller (None: none, ctl NULL)   'a' an actuation code
 *   'q'/'v' q/qd (11, finite) into x
 *   't' a finite number   'd' a time step > 0   's' substeps 1..1e6
 *   'n' a count 0..1e8 (steps; the size n)    'i' env indices (None: all; size k)
 *   'm' a reset mask (n bools)    'A' finite, 'R' any, 'L' actions (UCP_ACTIONS; f checks
 *   that they are finite, as the core does anyway), 'l' the same, float32 kept (f32 set)
 *   float64 arrays of the next shape in fn->shapes (absent: in[i] NULL)
 *   'G' a sequence (seq, a tuple)   'b' a flag (its truth into `flag`; absent: 0).
 * Shapes and outputs are space-separated lists of dim letters: q 11, c 6, l 4,
 * z 10, x 22, e 5 (free), p 37, P 37 with the flag set else 0 (an output asked for by the
 * flag: f passes NULL for its empty array), u nu, w 10 + nu, y 12 (x0, y0, z), n, N n + 1, k,
 * o nobs, j nnoise (the task's noise width), a digit
 * itself, * any (the sizes as the arguments before set them);
 * an output may start with its dtype (I int32, B bool, F float32; else float64).
 * The outputs are zeroed (not for ret 'f'), f is called (with the GIL released
 * and *busy set when nogil is 1, or 2 and n > 1: one env steps faster than the
 * GIL is released; nogil | UCP_POLL: Ctrl-C polled between blocks of envs
 * through the bound batch's interrupt, set for the call only) and ret says
 * what is returned: 'o' the outputs (one, or a
 * tuple), 'f' the same when f writes every element, 'e' the float e, 'n' None,
 * 'r' (the outputs, int e, count), 'a' the first array argument as converted,
 * 'O' the object f made (res, a new reference).
 * f sets err and why (msg: room for one) to raise an exception of its own for
 * a refused argument (or raises it, when it holds the GIL). */
enum { UCP_MAXARGS = 14, UCP_MAXOUT = 7, UCP_POLL = 4 };
typedef struct {
  const ucModel* m;
  ucActuation act;
  void* obj;            /* what fn->bind bound (a ucBatch, a Task, a plan) */
  int* busy;            /* its flag: set while f runs without the GIL */
  const ucInterrupt** poll; /* the bound batch's interrupt (ucBatch.interrupt), else NULL */
  PyObject* err;        /* f's exception for an argument (with `why`), else from the status */
  const char* why;
  npy_intp n, k, nobs, nnoise; /* the sizes n (envs, steps, horizon), k (indices), o, j */
  int64_t count;        /* 'r': a count f returns (steps taken) */
  double t[UCP_MAXARGS], dt, e; /* t: the 't' arguments by position (absent: 0) */
  const double* in[UCP_MAXARGS]; /* the arrays by position */
  const int64_t* idx;
  const npy_bool* mask;
  const ucController* ctl;
  PyObject *seq, *res;
  int substeps;
  int f32; /* the 'l' actions are float32: in[] points at floats */
  int flag; /* the 'b' argument */
  ucInterrupt intr;  /* Ctrl-C for long calls: f hands it to the core (NULL poll: none) */
  PyThreadState* ts; /* the released thread state while f runs without the GIL */
  double x[UC_NX]; /* from here on not zeroed: large, or (o) always written before f runs */
  void* o[UCP_MAXOUT];
  ucModel model;
  ucController ctrl;
  char msg[96];
} ucpCall;
typedef struct ucpFn {
  const char *name, *kinds, *names[UCP_MAXARGS], *shapes;
  ucStatus (*f)(ucpCall* c);
  const char* out;
  char ret, nogil;
  int (*bind)(ucpCall* c, PyObject* obj); /* sizes, obj and busy of self or '$'; -1 raised */
} ucpFn;
PyObject* ucp_call(PyObject* self, PyObject* const* args, Py_ssize_t nargs, PyObject* kwnames,
                   const ucpFn* fn);
/* c->intr for the core (ucBatch.interrupt, ucPlan.interrupt), or NULL: on the main
 * thread its poll takes the GIL back (when released), runs PyErr_CheckSignals and
 * releases it again; a signal handler's exception (KeyboardInterrupt) stops the call
 * and is raised when it returns (UC_ERR_INTERRUPTED). Other threads get no signals. */
const ucInterrupt* ucp_interrupt(ucpCall* c);
/* the thread that imported the module: Python's signal handlers run there */
void ucp_note_main_thread(void);
/* binds a Model (c->m), else -1 with TypeError */
int ucp_bind_model(ucpCall* c, PyObject* obj);
/* binds a ready Batch (ucp_batch_ready): c->obj its ucBatch, its sizes, actuation, busy
 * flag and interrupt */
int ucp_bind_batch(ucpCall* c, PyObject* obj);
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
/* 0 when initialized and not being stepped by another thread, else -1 (RuntimeError) */
int ucp_batch_ready(BatchObject* self);

/* each file's registration (module.c calls them); 0 on success */
int ucp_add_model(PyObject* module); /* model_object.c: Model, actuate, Jacobians, control */
int ucp_add_batch(PyObject* module); /* batch_object.c: Batch */
int ucp_add_task(PyObject* module);  /* task_object.c: Task */
int ucp_add_plan(PyObject* module);  /* plan_binding.c: the trajectory optimizer */
int ucp_add_path(PyObject* module);  /* path_object.c: Path */
/* jax_ffi.c: {"unicycle_step": capsule, "unicycle_step_vjp": capsule}, the XLA FFI handlers */
PyObject* ucp_jax_handlers(PyObject* self, PyObject* args);

#endif
