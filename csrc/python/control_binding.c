/* control_binding.c -- Python objects of the controllers (issue 6); registers nothing until they land. */
#include "binding.h"

int ucp_add_control(PyObject* module)
{
  (void)module;
  return 0;
}
