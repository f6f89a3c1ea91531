/* build_info.c -- unicycle._core.build_info(): which SIMD path the batch uses. */
#include "binding.h"

PyObject* ucp_build_info(PyObject* self, PyObject* noargs);

PyObject* ucp_build_info(PyObject* self, PyObject* noargs)
{
  (void)self;
  (void)noargs;
  static const char* const names[] = {"scalar", "avx2", "avx512"};
  PyObject* avail = PyList_New(0);
  if (!avail) return NULL;
  for (size_t k = 0; k < sizeof names / sizeof names[0]; k++) {
    if (!uc_isa_supported(names[k])) continue;
    PyObject* s = PyUnicode_FromString(names[k]);
    if (!s || PyList_Append(avail, s) < 0) {
      Py_XDECREF(s);
      Py_DECREF(avail);
      return NULL;
    }
    Py_DECREF(s);
  }
  return Py_BuildValue("{s:s,s:i,s:N}", "isa", uc_isa(), "lanes", uc_isa_lanes(), "available",
                       avail);
}
