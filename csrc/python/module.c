/* module.c -- unicycle._core: registers each type file's objects and the
 * core's constants, the status table among them. Nothing else. */
#define UC_BINDING_MAIN
#include "binding.h"

static struct PyModuleDef moduledef = {
  PyModuleDef_HEAD_INIT, "_core", "The unicycle C core (see unicycle.Model).", -1,
  NULL, NULL, NULL, NULL, NULL,
};

/* STATUS = ((name, meaning), ...) indexed by ucStatus: the one status table */
static int add_status_table(PyObject* m)
{
  PyObject* table = PyTuple_New(UC_NSTATUS);
  for (int s = 0; table && s < UC_NSTATUS; s++) {
    PyObject* row = Py_BuildValue("(ss)", uc_status_name(s), uc_status_meaning(s));
    if (!row) Py_CLEAR(table);
    else PyTuple_SET_ITEM(table, s, row);
  }
  if (table && PyModule_AddObject(m, "STATUS", table) == 0) return 0;
  Py_XDECREF(table);
  return -1;
}

PyMODINIT_FUNC PyInit__core(void);
PyMODINIT_FUNC PyInit__core(void)
{
  import_array();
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
    {"TASK_RIDE", UC_TASK_RIDE},
  };
  for (size_t i = 0; i < sizeof constants / sizeof constants[0]; i++)
    if (PyModule_AddIntConstant(m, constants[i].name, constants[i].value) < 0) goto fail;
  if (add_status_table(m) || ucp_add_model(m) || ucp_add_batch(m) || ucp_add_task(m) ||
      ucp_add_control(m) || ucp_add_jacobian(m) || ucp_add_plan(m) || ucp_add_build_info(m))
    goto fail;
  return m;
fail:
  Py_DECREF(m);
  return NULL;
}
