/* module.c -- unicycle._core: registers each file's objects, the core's constants,
 * the status and parameter tables and build_info(). Nothing else. */
#define UC_BINDING_MAIN
#include "binding.h"

static struct PyModuleDef moduledef = {
  PyModuleDef_HEAD_INIT, "_core", "The unicycle C core (see unicycle.Model).", -1,
  NULL, NULL, NULL, NULL, NULL,
};

/* name = ((a(k), b(k)) for k < n): STATUS ((name, meaning) by ucStatus, the one status
 * table) and PARAMS ((name, rule) in ucParams order, the one parameter layout) */
static int add_table(PyObject* m, const char* name, int n, const char* (*a)(int),
                     const char* (*b)(int))
{
  PyObject* table = PyTuple_New(n);
  for (int k = 0; table && k < n; k++) {
    PyObject* row = Py_BuildValue("(ss)", a(k), b(k));
    if (!row) Py_CLEAR(table);
    else PyTuple_SET_ITEM(table, k, row);
  }
  if (table && PyModule_AddObject(m, name, table) == 0) return 0;
  Py_XDECREF(table);
  return -1;
}

/* build_info(): which SIMD path the batch uses (uc_isa) */
static PyObject* build_info(PyObject* self, PyObject* noargs)
{
  static const char* const names[] = {"scalar", "neon", "avx2", "avx512"};
  PyObject* avail = PyList_New(0);
  for (int k = 0; avail && k < 4; k++) {
    PyObject* s = uc_isa_supported(names[k]) ? PyUnicode_FromString(names[k]) : NULL;
    if (uc_isa_supported(names[k]) && (!s || PyList_Append(avail, s) < 0)) Py_CLEAR(avail);
    Py_XDECREF(s);
  }
  return avail ? Py_BuildValue("{s:s,s:i,s:N}", "isa", uc_isa(), "lanes", uc_isa_lanes(),
                               "available", avail) : NULL;
}

static PyMethodDef functions[] = {
  {"build_info", build_info, METH_NOARGS,
   "build_info() -> {'isa', 'lanes', 'available'}: the batch's SIMD path (UNICYCLE_ISA forces one)"},
  {"jax_handlers", ucp_jax_handlers, METH_NOARGS,
   "jax_handlers() -> {name: PyCapsule}: the XLA FFI handlers of unicycle.jax (jax_ffi.c)"},
  {NULL, NULL, 0, NULL},
};

PyMODINIT_FUNC PyInit__core(void);
PyMODINIT_FUNC PyInit__core(void)
{
  import_array();
  ucp_note_main_thread();
  PyObject* m = PyModule_Create(&moduledef);
  if (!m) return NULL;
  static const struct {
    const char* name;
    int value;
  } constants[] = {
    {"NQ", UC_NQ}, {"NC", UC_NC}, {"NX", UC_NX}, {"NPARAM", UC_NPARAM},
    {"PATTERN1", UC_ACT_PATTERN1}, {"PATTERN2", UC_ACT_PATTERN2}, {"ALL", UC_ACT_ALL},
    {"SOLVER_DENSE", UC_SOLVER_DENSE}, {"SOLVER_KLU", UC_SOLVER_KLU},
    {"MAX_THREADS", UC_BATCH_MAX_THREADS}, {"TASK_BALANCE", UC_TASK_BALANCE},
    {"TASK_RIDE", UC_TASK_RIDE}, {"TASK_RIDE_COMMANDS", UC_TASK_RIDE_COMMANDS},
    {"TASK_SEGMENTS", UC_TASK_SEGMENTS}, {"TASK_PATH", UC_TASK_PATH},
    {"TASK_SCHEDULE_DRAWS", UC_TASK_SCHEDULE_DRAWS},
  };
  for (size_t i = 0; i < sizeof constants / sizeof constants[0]; i++)
    if (PyModule_AddIntConstant(m, constants[i].name, constants[i].value) < 0) goto fail;
  if (add_table(m, "STATUS", UC_NSTATUS, uc_status_name, uc_status_meaning) ||
      add_table(m, "PARAMS", UC_NPARAM, uc_param_name, uc_param_rule) || ucp_add_model(m) ||
      ucp_add_batch(m) || ucp_add_task(m) || ucp_add_plan(m) || ucp_add_path(m) ||
      PyModule_AddFunctions(m, functions))
    goto fail;
  return m;
fail:
  Py_DECREF(m);
  return NULL;
}
