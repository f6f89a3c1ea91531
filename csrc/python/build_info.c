/* build_info.c -- unicycle._core.build_info(): which SIMD path the batch uses. */
#include "binding.h"

static PyObject* build_info(PyObject* self, PyObject* noargs)
{
  (void)self;
  (void)noargs;
  static const char* const names[] = {"scalar", "avx2", "avx512"};
  PyObject* avail = PyList_New(0);
  for (size_t k = 0; avail && k < sizeof names / sizeof names[0]; k++) {
    if (!uc_isa_supported(names[k])) continue;
    PyObject* s = PyUnicode_FromString(names[k]);
    if (!s || PyList_Append(avail, s) < 0) Py_CLEAR(avail);
    Py_XDECREF(s);
  }
  if (!avail) return NULL;
  return Py_BuildValue("{s:s,s:i,s:N}", "isa", uc_isa(), "lanes", uc_isa_lanes(), "available",
                       avail);
}

static PyMethodDef build_info_functions[] = {
  {"build_info", build_info, METH_NOARGS,
   "build_info() -> {'isa', 'lanes', 'available'}: the batch's SIMD path (UNICYCLE_ISA forces one)"},
  {NULL, NULL, 0, NULL},
};

int ucp_add_build_info(PyObject* module)
{
  return PyModule_AddFunctions(module, build_info_functions);
}
