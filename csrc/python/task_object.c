/* task_object.c -- unicycle._core.Task: the RL task kernel (task.c) over a
 * Batch, the one step behind the single and the vector gymnasium env.
 * Argument checking and array views only. */
#include "binding.h"

#include <math.h>
#include <stddef.h>
#include <string.h>
#include <structmember.h>

typedef struct {
  PyObject_HEAD
  BatchObject* batch; /* strong reference: the task steps it */
  ucTask t;
  ucTaskData d;
} TaskObject;

static PyObject *key_status, *key_time; /* the single env's info keys, interned once */

static void Task_dealloc(TaskObject* self)
{
  uc_task_data_free(&self->d);
  Py_XDECREF(self->batch);
  Py_TYPE(self)->tp_free((PyObject*)self);
}

static int read_doubles(PyObject* obj, int n, const char* name, double* out)
{
  PyArrayObject* a = ucp_vector(obj, n, name, 1);
  if (a) memcpy(out, PyArray_DATA(a), sizeof(double) * (size_t)n);
  Py_XDECREF(a);
  return a ? 0 : -1;
}

static int Task_init(TaskObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"batch", "kind", "limit", "obs_high", "fall_roll", "fall_pitch",
                           "effort_weight", "speed_scale", "heading_scale", "normalized",
                           "max_steps", NULL};
  PyObject *ob, *olim, *ohigh;
  int kind;
  long long max_steps = 0;
  ucTask t;
  memset(&t, 0, sizeof t);
  t.effort_weight = 0.05, t.speed_scale = 2.0, t.heading_scale = 1.0;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "O!iOOdd|dddpL:Task", kwlist, ucp_batch_type, &ob,
                                   &kind, &olim, &ohigh, &t.fall_roll, &t.fall_pitch,
                                   &t.effort_weight, &t.speed_scale, &t.heading_scale,
                                   &t.normalized, &max_steps))
    return -1;
  BatchObject* b = (BatchObject*)ob;
  if (self->batch)
    return PyErr_SetString(PyExc_RuntimeError, "Task: already initialized"), -1;
  if (ucp_batch_ready(b)) return -1;
  if (kind != UC_TASK_BALANCE && kind != UC_TASK_RIDE)
    return PyErr_Format(PyExc_ValueError, "kind: expected %d (balance) or %d (ride), got %d",
               UC_TASK_BALANCE, UC_TASK_RIDE, kind), -1;
  t.kind = (ucTaskKind)kind;
  t.nobs = kind == UC_TASK_BALANCE ? UC_TASK_NOBS_BALANCE : UC_TASK_NOBS_RIDE;
  t.max_steps = (int64_t)max_steps;
  if (read_doubles(olim, b->b.nu, "limit", t.limit) ||
      read_doubles(ohigh, t.nobs, "obs_high", t.obs_high))
    return -1;
  if (uc_task_check(&t, b->b.nu) != UC_OK)
    return PyErr_SetString(PyExc_ValueError,
                  "Task: expected finite torque limits > 0, obs_high > 0, fall_roll and "
                  "fall_pitch in (0, pi/2) rad, effort_weight >= 0, speed_scale and "
                  "heading_scale > 0, max_steps >= 0"), -1;
  ucStatus st = uc_task_data_init(&self->d, b->b.n, b->b.nu);
  if (st != UC_OK) return ucp_raise(st, "Task"), -1;
  self->t = t;
  self->batch = (BatchObject*)Py_NewRef(ob);
  return 0;
}

static int task_ready(TaskObject* self)
{
  if (self->batch) return ucp_batch_ready(self->batch);
  PyErr_SetString(PyExc_RuntimeError, "Task: not initialized");
  return -1;
}

/* the views: command (n, 2), steps (n,), torques (n, nu) = the batch's u_last, the one copy */
static PyObject* Task_view(TaskObject* self, void* which)
{
  if (task_ready(self)) return NULL;
  npy_intp n = (npy_intp)self->d.n, d[2] = {n, UC_TASK_NCMD}, du[2] = {n, self->batch->b.nu};
  PyObject* o = (PyObject*)self;
  switch ((int)(intptr_t)which) {
  case 0: return ucp_view(o, 2, d, NULL, NPY_FLOAT64, self->d.command, 1);
  case 1: return ucp_view(o, 1, &n, NULL, NPY_INT64, self->d.steps, 1);
  default: return ucp_view(o, 2, du, NULL, NPY_FLOAT64, self->batch->b.u_last, 0);
  }
}

static PyObject* Task_get_batch(TaskObject* self, void* c)
{
  return task_ready(self) ? NULL : Py_NewRef((PyObject*)self->batch);
}

/* the ValueError of a refused action: uc_task_load's first non-finite element */
static PyObject* nonfinite(const char* name, size_t bad, size_t n, int nu)
{
  if (n == 1)
    return PyErr_Format(PyExc_ValueError, "%s: expected finite values, element %d is NaN or inf",
                        name, (int)bad);
  return PyErr_Format(PyExc_ValueError,
                      "%s: expected finite values, env %zu element %d is NaN or inf", name,
                      bad / (size_t)nu, (int)(bad % (size_t)nu));
}

/* the actions (n, nu), parsed, checked and loaded into the torques the next step holds */
static PyArrayObject* load(TaskObject* self, PyObject* obj)
{
  ucBatch* b = &self->batch->b;
  PyArrayObject* u = ucp_array(obj, (npy_intp)b->n, b->nu, "actions", UCP_ACTIONS);
  size_t bad = 0;
  if (!u || ucp_batch_ready(self->batch)) { /* conversion may have run Python code */
    Py_XDECREF(u);
    return NULL;
  }
  if (uc_task_load(&self->t, b, PyArray_DATA(u), &bad) == UC_OK) return u;
  Py_DECREF(u);
  return (PyArrayObject*)nonfinite("actions", bad, b->n, b->nu);
}

static PyObject* Task_load(TaskObject* self, PyObject* arg)
{
  return task_ready(self) ? NULL : (PyObject*)load(self, arg);
}

static PyArrayObject* noise_array(TaskObject* self, PyObject* obj, int one)
{
  return one ? ucp_vector(obj, self->t.nobs, "noise", 1)
             : ucp_matrix(obj, (npy_intp)self->d.n, self->t.nobs, "noise", 1);
}

/* uc_task_step with the GIL released; the busy flag keeps other threads off the batch */
static ucStatus task_step(TaskObject* self, const double* u, PyArrayObject* mask,
                          PyArrayObject* noise, void* obs, double* rew, uint8_t* term,
                          uint8_t* trunc)
{
  if (ucp_batch_ready(self->batch)) return UC_ERR_ARGUMENT; /* conversion ran Python code */
  ucStatus st;
  self->batch->busy = 1;
  Py_BEGIN_ALLOW_THREADS
  st = uc_task_step(&self->t, &self->batch->b, &self->d, u, mask ? PyArray_DATA(mask) : NULL,
                    noise ? PyArray_DATA(noise) : NULL, obs, rew, term, trunc);
  Py_END_ALLOW_THREADS
  self->batch->busy = 0;
  if (st != UC_OK && st != UC_ERR_NONFINITE) ucp_raise(st, "step");
  return st;
}

/* step(actions, ...), or step_loaded(...) of the actions load() loaded (oact NULL) */
static PyObject* step(TaskObject* self, PyObject* oact, PyObject* omask, PyObject* onoise)
{
  PyObject* res = NULL;
  if (task_ready(self)) return NULL;
  ucBatch* b = &self->batch->b;
  npy_intp n = (npy_intp)b->n, dobs[2] = {n, self->t.nobs};
  PyArrayObject *u = NULL, *mask = NULL, *noise = NULL;
  PyArrayObject* obs = (PyArrayObject*)PyArray_SimpleNew(2, dobs, NPY_FLOAT32);
  PyArrayObject* rew = (PyArrayObject*)PyArray_SimpleNew(1, &n, NPY_FLOAT64);
  PyArrayObject* term = (PyArrayObject*)PyArray_SimpleNew(1, &n, NPY_BOOL);
  PyArrayObject* trunc = (PyArrayObject*)PyArray_SimpleNew(1, &n, NPY_BOOL);
  if (obs && rew && term && trunc && (!oact || (u = load(self, oact))) &&
      (omask == Py_None || (mask = ucp_reset_mask(omask, b->n))) &&
      (onoise == Py_None || (noise = noise_array(self, onoise, 0))) &&
      task_step(self, NULL, mask, noise, PyArray_DATA(obs), PyArray_DATA(rew),
                PyArray_DATA(term), PyArray_DATA(trunc)) == UC_OK)
    res = PyTuple_Pack(4, obs, rew, term, trunc);
  Py_XDECREF(u);
  Py_XDECREF(mask);
  Py_XDECREF(noise);
  Py_XDECREF(obs);
  Py_XDECREF(rew);
  Py_XDECREF(term);
  Py_XDECREF(trunc);
  return res;
}

static PyObject* Task_step(TaskObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"actions", "reset_mask", "noise", NULL};
  PyObject *oact, *omask = Py_None, *onoise = Py_None;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "O|OO:step", kwlist, &oact, &omask, &onoise))
    return NULL;
  return step(self, oact, omask, onoise);
}

static PyObject* Task_step_loaded(TaskObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"reset_mask", "noise", NULL};
  PyObject *omask = Py_None, *onoise = Py_None;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "|OO:step_loaded", kwlist, &omask, &onoise))
    return NULL;
  return step(self, NULL, omask, onoise);
}

/* a policy's float32 or float64 vector read in place, else converted */
static int action1(PyObject* obj, int nu, double* u)
{
  PyArrayObject* a = (PyArrayObject*)obj;
  int ty = PyArray_Check(obj) ? PyArray_TYPE(a) : -1;
  if ((ty == NPY_FLOAT32 || ty == NPY_FLOAT64) && PyArray_NDIM(a) == 1 &&
      PyArray_DIM(a, 0) == nu && PyArray_ISALIGNED(a) && PyArray_ISNOTSWAPPED(a)) {
    const char* p = PyArray_BYTES(a);
    npy_intp s = PyArray_STRIDE(a, 0);
    for (int k = 0; k < nu; k++)
      u[k] = ty == NPY_FLOAT32 ? (double)*(const float*)(p + k * s) : *(const double*)(p + k * s);
    return 0;
  }
  if (!(a = ucp_array(obj, nu, 0, "action", UCP_ACTIONS))) return -1;
  memcpy(u, PyArray_DATA(a), sizeof(double) * (size_t)nu);
  Py_DECREF(a);
  return 0;
}

static PyObject* Task_step1(TaskObject* self, PyObject* const* args, Py_ssize_t nargs)
{
  if (nargs < 1 || nargs > 2)
    return PyErr_Format(PyExc_TypeError, "step1(action, noise=None): expected 1 or 2 arguments");
  if (task_ready(self)) return NULL;
  ucBatch* b = &self->batch->b;
  if (b->n != 1)
    return PyErr_Format(PyExc_ValueError, "step1: the batch has %zu envs, expected 1", b->n);
  double u[6], reward;
  uint8_t term, trunc;
  if (action1(args[0], b->nu, u)) return NULL;
  PyArrayObject* noise = NULL;
  if (nargs == 2 && args[1] != Py_None && !(noise = noise_array(self, args[1], 1))) return NULL;
  npy_intp nobs = self->t.nobs;
  PyArrayObject* obs = (PyArrayObject*)PyArray_SimpleNew(1, &nobs, NPY_FLOAT32);
  ucStatus st = obs ? task_step(self, u, NULL, noise, PyArray_DATA(obs), &reward, &term, &trunc)
                    : UC_ERR_MEMORY;
  Py_XDECREF(noise);
  PyObject *info = st == UC_OK ? PyDict_New() : NULL, *status = NULL, *time = NULL;
  if (info && (status = PyLong_FromLong(b->status[0])) && (time = PyFloat_FromDouble(b->t[0])) &&
      !PyDict_SetItem(info, key_status, status) && !PyDict_SetItem(info, key_time, time)) {
    Py_DECREF(status);
    Py_DECREF(time);
    return Py_BuildValue("(NdNNN)", obs, reward, PyBool_FromLong(term), PyBool_FromLong(trunc),
                         info);
  }
  Py_XDECREF(info);
  Py_XDECREF(status);
  Py_XDECREF(time);
  Py_XDECREF(obs);
  if (st == UC_OK) return NULL;
  for (int k = 0; st == UC_ERR_NONFINITE && k < b->nu; k++) /* which one: the error path only */
    if (!isfinite(u[k])) return nonfinite("action", (size_t)k, 1, b->nu);
  return NULL;
}

static PyObject* Task_observe(TaskObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"noise", NULL};
  PyObject* onoise = Py_None;
  PyArrayObject* noise = NULL;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "|O:observe", kwlist, &onoise) || task_ready(self) ||
      (onoise != Py_None && !(noise = noise_array(self, onoise, 0))))
    return NULL;
  npy_intp d[2] = {(npy_intp)self->d.n, self->t.nobs};
  PyArrayObject* obs = (PyArrayObject*)PyArray_SimpleNew(2, d, NPY_FLOAT32);
  if (obs)
    uc_task_observe_all(&self->t, &self->batch->b, &self->d, noise ? PyArray_DATA(noise) : NULL,
                        PyArray_DATA(obs));
  Py_XDECREF(noise);
  return (PyObject*)obs;
}

static PyObject* Task_reward(TaskObject* self, PyObject* arg)
{
  if (task_ready(self)) return NULL;
  const ucBatch* b = &self->batch->b;
  npy_intp n = (npy_intp)b->n;
  PyArrayObject* u = ucp_matrix(arg, n, b->nu, "torques", 1);
  PyArrayObject* r = u ? (PyArrayObject*)PyArray_SimpleNew(1, &n, NPY_FLOAT64) : NULL;
  if (r) uc_task_reward_all(&self->t, b, &self->d, PyArray_DATA(u), PyArray_DATA(r));
  Py_XDECREF(u);
  return (PyObject*)r;
}

static PyObject* Task_fallen(TaskObject* self, PyObject* unused)
{
  if (task_ready(self)) return NULL;
  npy_intp n = (npy_intp)self->batch->b.n;
  PyArrayObject* f = (PyArrayObject*)PyArray_SimpleNew(1, &n, NPY_BOOL);
  if (f) uc_task_fallen_all(&self->t, &self->batch->b, PyArray_DATA(f));
  return (PyObject*)f;
}

/* the methods' full documentation: docs/api.md (unicycle._core.Task) */
static PyMethodDef Task_methods[] = {
  {"step", (PyCFunction)(void (*)(void))Task_step, METH_VARARGS | METH_KEYWORDS,
   "step(actions, reset_mask=None, noise=None) -> (obs, reward, terminated, truncated)"},
  {"step_loaded", (PyCFunction)(void (*)(void))Task_step_loaded, METH_VARARGS | METH_KEYWORDS,
   "step_loaded(reset_mask=None, noise=None): step with the actions load() loaded"},
  {"step1", (PyCFunction)(void (*)(void))Task_step1, METH_FASTCALL,
   "step1(action, noise=None) -> (obs, reward, terminated, truncated, info): n = 1"},
  {"load", (PyCFunction)Task_load, METH_O,
   "load(actions) -> (n, nu) float64 as step reads them, clipped into Batch.last_action"},
  {"observe", (PyCFunction)(void (*)(void))Task_observe, METH_VARARGS | METH_KEYWORDS,
   "observe(noise=None) -> (n, nobs) float32 observations of the current states"},
  {"reward", (PyCFunction)Task_reward, METH_O, "reward(torques (n, nu)) -> (n,) rewards"},
  {"fallen", (PyCFunction)Task_fallen, METH_NOARGS, "fallen() -> (n,) bool: fell or flagged"},
  {NULL, NULL, 0, NULL},
};

static PyGetSetDef Task_getset[] = {
  {"command", (getter)Task_view, NULL, "(n, 2) view: Ride's v_cmd (m/s), alpha_cmd", (void*)0},
  {"steps", (getter)Task_view, NULL, "(n,) int64 view: steps since each env's reset", (void*)1},
  {"torques", (getter)Task_view, NULL, "(n, nu) read-only view: Batch.last_action", (void*)2},
  {"batch", (getter)Task_get_batch, NULL, "the Batch this task steps", NULL},
  {NULL, NULL, NULL, NULL, NULL},
};

static PyMemberDef Task_members[] = {
  {"nobs", T_INT, offsetof(TaskObject, t) + offsetof(ucTask, nobs), READONLY, "observation size"},
  {"max_steps", T_LONGLONG, offsetof(TaskObject, t) + offsetof(ucTask, max_steps), READONLY,
   "truncation after this many steps, 0: never"},
  {NULL, 0, 0, 0, NULL},
};

static PyTypeObject TaskType = {
  PyVarObject_HEAD_INIT(NULL, 0)
  .tp_name = "unicycle._core.Task",
  .tp_basicsize = sizeof(TaskObject),
  .tp_flags = Py_TPFLAGS_DEFAULT,
  .tp_doc = "Task(batch, kind, limit, obs_high, fall_roll, fall_pitch, effort_weight=0.05,\n"
            "speed_scale=2, heading_scale=1, normalized=False, max_steps=0) (docs/api.md)",
  .tp_new = PyType_GenericNew,
  .tp_init = (initproc)Task_init,
  .tp_dealloc = (destructor)Task_dealloc,
  .tp_methods = Task_methods,
  .tp_getset = Task_getset,
  .tp_members = Task_members,
};

int ucp_add_task(PyObject* module)
{
  key_status = PyUnicode_InternFromString("status");
  key_time = PyUnicode_InternFromString("time");
  if (!key_status || !key_time || PyType_Ready(&TaskType) < 0) return -1;
  Py_INCREF(&TaskType);
  if (PyModule_AddObject(module, "Task", (PyObject*)&TaskType) == 0) return 0;
  Py_DECREF(&TaskType);
  return -1;
}
