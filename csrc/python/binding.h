/* binding.h -- helpers shared by the Python binding files (module.c and the
 * objects it registers). Only csrc/python/ includes Python.h or NumPy. */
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

/* A float64, C-contiguous, aligned array of exactly `n` elements made from
 * obj (a new reference), or NULL with TypeError (not real numbers) or
 * ValueError (wrong shape, or non-finite when `finite`) naming `name`. */
PyArrayObject* ucp_vector(PyObject* obj, npy_intp n, const char* name, int finite);

/* The same for a 2-d array of shape (rows, cols); rows < 0 accepts any. */
PyArrayObject* ucp_matrix(PyObject* obj, npy_intp rows, npy_intp cols, const char* name,
                          int finite);

/* A new 1-d float64 array of n zeros. */
PyArrayObject* ucp_zeros(npy_intp n);

/* Raises the Python exception for a status; returns NULL. */
PyObject* ucp_raise(ucStatus st, const char* where);

/* Builds a model from a 37-element parameter array; -1 with ValueError. */
int ucp_model_from_params(PyObject* params, ucModel* m);

/* unicycle._core.Batch (batch_object.c) */
typedef struct {
  PyObject_HEAD
  ucBatch b;
  ucController controller;
  int busy; /* a step or reset is running with the GIL released */
} BatchObject;
extern PyTypeObject ucp_BatchType;

/* 0 when the batch is initialized and not being stepped by another thread;
 * -1 with RuntimeError otherwise */
int ucp_batch_ready(BatchObject* self);

/* An array over C memory (strides NULL: C order) that keeps `owner` alive;
 * read-only unless `writable`. */
PyObject* ucp_view(PyObject* owner, int nd, npy_intp* dims, npy_intp* strides, int type,
                   void* data, int writable);

/* A reset mask: a bool, C-contiguous array of n flags (new reference), or
 * NULL with TypeError/ValueError naming reset_mask. */
PyArrayObject* ucp_reset_mask(PyObject* obj, size_t n);

/* Registration of the other binding files' objects; 0 on success. */
int ucp_add_batch_type(PyObject* module);   /* batch_object.c */
int ucp_add_control(PyObject* module);      /* control_binding.c */
int ucp_add_task_type(PyObject* module);    /* task_object.c */
int ucp_add_plan(PyObject* module);         /* plan_binding.c */
int ucp_add_jacobian(PyObject* module);     /* jacobian_binding.c */

/* The ucModel of a unicycle._core.Model (module.c), or NULL with TypeError. */
const ucModel* ucp_model_of(PyObject* obj);

/* Reads a controller from any object with the attributes of the classes in
 * unicycle/control.py: kind, actuation_code, and the gains of its kind;
 * -1 with TypeError/ValueError naming the attribute. */
int ucp_controller_from_object(PyObject* obj, ucController* c);

#endif
