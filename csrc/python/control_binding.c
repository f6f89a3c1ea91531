/* control_binding.c -- Python face of the paper's controllers (control.c). */
#include "binding.h"

#include <string.h>

static int get_double(PyObject* obj, const char* name, double* out)
{
  PyObject* v = PyObject_GetAttrString(obj, name);
  if (!v) return -1;
  *out = PyFloat_AsDouble(v);
  Py_DECREF(v);
  if (*out == -1.0 && PyErr_Occurred()) {
    PyErr_Format(PyExc_TypeError, "controller.%s: expected a number", name);
    return -1;
  }
  return 0;
}

static int get_array(PyObject* obj, const char* name, npy_intp n, double* out)
{
  PyObject* v = PyObject_GetAttrString(obj, name);
  if (!v) return -1;
  char what[64];
  snprintf(what, sizeof what, "controller.%s", name);
  PyArrayObject* a = ucp_vector(v, n, what, 1);
  Py_DECREF(v);
  if (!a) return -1;
  memcpy(out, PyArray_DATA(a), sizeof(double) * (size_t)n);
  Py_DECREF(a);
  return 0;
}

int ucp_controller_from_object(PyObject* obj, ucController* c)
{
  /* a controller is any object with: kind ("none", "pattern1", "pattern2",
   * "linear"), actuation code (int) and the gains of its kind (unicycle.control) */
  memset(c, 0, sizeof *c);
  PyObject* kind = PyObject_GetAttrString(obj, "kind");
  if (!kind) return -1;
  const char* k = PyUnicode_Check(kind) ? PyUnicode_AsUTF8(kind) : NULL;
  static const char* kinds[] = {"none", "pattern1", "pattern2", "linear"};
  int found = -1;
  for (int i = 0; k && i < 4; i++)
    if (!strcmp(k, kinds[i])) found = i;
  Py_DECREF(kind);
  if (found < 0) {
    PyErr_SetString(PyExc_ValueError,
                    "controller.kind: expected 'none', 'pattern1', 'pattern2' or 'linear'");
    return -1;
  }
  c->kind = (ucControlKind)found;
  PyObject* act = PyObject_GetAttrString(obj, "actuation_code");
  if (!act) return -1;
  long a = PyLong_AsLong(act);
  Py_DECREF(act);
  if ((a == -1 && PyErr_Occurred()) || a < 0 || uc_actuation_size((ucActuation)a) == 0) {
    PyErr_Clear();
    PyErr_SetString(PyExc_ValueError, "controller.actuation_code: unknown actuation");
    return -1;
  }
  c->actuation = (ucActuation)a;
  if (c->kind == UC_CTRL_PATTERN1 || c->kind == UC_CTRL_PATTERN2) {
    if (get_double(obj, "A", &c->A) || get_double(obj, "w", &c->w) ||
        get_double(obj, "kp1", &c->kp1) || get_double(obj, "ki1", &c->ki1) ||
        get_double(obj, "kp2", &c->kp2) || get_double(obj, "ki2", &c->ki2))
      return -1;
  } else if (c->kind == UC_CTRL_LINEAR) {
    npy_intp nu = uc_actuation_size(c->actuation);
    if (get_array(obj, "u0", nu, c->u0) || get_array(obj, "xref", UC_NX, c->xref)) return -1;
    PyObject* K = PyObject_GetAttrString(obj, "K");
    if (!K) return -1;
    PyArrayObject* Ka = ucp_matrix(K, nu, UC_NX, "controller.K", 1);
    Py_DECREF(K);
    if (!Ka) return -1;
    memcpy(c->K, PyArray_DATA(Ka), sizeof(double) * (size_t)(nu * UC_NX));
    Py_DECREF(Ka);
  }
  return 0;
}

int ucp_add_control(PyObject* module)
{
  (void)module;
  return 0;
}
