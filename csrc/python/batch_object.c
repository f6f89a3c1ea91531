/* batch_object.c -- Python objects of the batch engine (issue 3); registers nothing until they land. */
#include "binding.h"

int ucp_add_batch_type(PyObject* module)
{
  (void)module;
  return 0;
}
