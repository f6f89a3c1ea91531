/* task_object.c -- unicycle._core.Task: the RL task kernel (task.c) over a
 * Batch, the one step behind the single and the vector gymnasium env.
 * Argument checking and array views only. */
#include "binding.h"

#include <math.h>
#include <numpy/random/bitgen.h>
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

static int Task_init(TaskObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"batch", "kind", "limit", "obs_high", "fall_roll", "fall_pitch",
                           "effort_weight", "speed_scale", "heading_scale", "normalized",
                           "max_steps", "init_noise", "init_rate_noise", "random_crank",
                           "command_range", NULL};
  PyObject *ob, *olim, *ohigh, *orange = NULL;
  int kind;
  long long max_steps = 0;
  ucTask t;
  memset(&t, 0, sizeof t);
  t.effort_weight = 0.05, t.speed_scale = 2.0, t.heading_scale = 1.0;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "O!iOOdd|dddpLddpO:Task", kwlist, ucp_batch_type,
                                   &ob, &kind, &olim, &ohigh, &t.fall_roll, &t.fall_pitch,
                                   &t.effort_weight, &t.speed_scale, &t.heading_scale,
                                   &t.normalized, &max_steps, &t.init_noise, &t.init_rate_noise,
                                   &t.random_crank, &orange) ||
      (orange && ucp_read(orange, 4, "command_range", t.command_range, 1)))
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
  if (ucp_read(olim, b->b.nu, "limit", t.limit, 1) ||
      ucp_read(ohigh, t.nobs, "obs_high", t.obs_high, 1))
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

/* the ValueError of a refused action: uc_task_load's first non-finite element */
static PyObject* nonfinite(const char* name, size_t bad, size_t n, int nu)
{
  char env[32] = "";
  if (n > 1) snprintf(env, sizeof env, "env %zu ", bad / (size_t)nu);
  return PyErr_Format(PyExc_ValueError, "%s: expected finite values, %selement %d is NaN or inf",
                      name, env, (int)(n > 1 ? bad % (size_t)nu : bad));
}

/* the actions (n, nu), parsed, checked and loaded into the torques the next step holds */
static PyArrayObject* load(TaskObject* self, PyObject* obj)
{
  ucBatch* b = &self->batch->b;
  PyArrayObject* u = ucp_array(obj, (npy_intp)b->n, b->nu, "actions", UCP_ACTIONS);
  size_t bad = 0;
  if (u && !ucp_batch_ready(self->batch)) { /* conversion may have run Python code */
    if (uc_task_load(&self->t, b, PyArray_DATA(u), &bad) == UC_OK) return u;
    nonfinite("actions", bad, b->n, b->nu);
  }
  Py_XDECREF(u);
  return NULL;
}

static PyObject* Task_load(TaskObject* self, PyObject* arg)
{
  return task_ready(self) ? NULL : (PyObject*)load(self, arg);
}

#define NOISE(obj, one) \
  (one ? ucp_vector(obj, self->t.nobs, "noise", 1) \
       : ucp_matrix(obj, (npy_intp)self->d.n, self->t.nobs, "noise", 1))

/* uc_task_step with the GIL released; the busy flag keeps other threads off the batch */
static ucStatus task_step(TaskObject* self, const double* u, PyArrayObject* mask,
                          PyArrayObject* noise, void* obs, double* rew, uint8_t* term,
                          uint8_t* trunc)
{
  if (ucp_batch_ready(self->batch)) return UC_ERR_ARGUMENT; /* conversion ran Python code */
  ucStatus st;
  ucBatch* b = &self->batch->b;
  const uint8_t* m = mask ? PyArray_DATA(mask) : NULL;
  const double* z = noise ? PyArray_DATA(noise) : NULL;
  if (self->d.n == 1) /* one env: 2 us, less than releasing and retaking the GIL cost */
    st = uc_task_step(&self->t, b, &self->d, u, m, z, obs, rew, term, trunc);
  else
    UCP_BUSY(self->batch, st = uc_task_step(&self->t, b, &self->d, u, m, z, obs, rew, term, trunc));
  if (st != UC_OK && st != UC_ERR_NONFINITE) ucp_raise(st, "step");
  return st;
}

/* step(actions, ...), or without actions the ones load() loaded */
static PyObject* Task_step(TaskObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"actions", "reset_mask", "noise", NULL};
  PyObject *oact = NULL, *omask = Py_None, *onoise = Py_None, *res = NULL;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "|OOO:step", kwlist, &oact, &omask, &onoise) ||
      task_ready(self))
    return NULL;
  ucBatch* b = &self->batch->b;
  npy_intp n = (npy_intp)b->n;
  PyObject* o[7] = {ucp_new(n, self->t.nobs, NPY_FLOAT32), ucp_new(n, 0, NPY_FLOAT64),
                    ucp_new(n, 0, NPY_BOOL), ucp_new(n, 0, NPY_BOOL), NULL, NULL, NULL};
  if (o[0] && o[1] && o[2] && o[3] && (!oact || (o[4] = (PyObject*)load(self, oact))) &&
      (omask == Py_None || (o[5] = (PyObject*)ucp_reset_mask(omask, b->n))) &&
      (onoise == Py_None || (o[6] = (PyObject*)NOISE(onoise, 0))) &&
      task_step(self, NULL, (PyArrayObject*)o[5], (PyArrayObject*)o[6], UCP_DATA(o[0]),
                UCP_DATA(o[1]), UCP_DATA(o[2]), UCP_DATA(o[3])) == UC_OK)
    res = PyTuple_Pack(4, o[0], o[1], o[2], o[3]);
  for (int i = 0; i < 7; i++) Py_XDECREF(o[i]);
  return res;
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
  return Py_DECREF(a), 0;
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
  if (nargs == 2 && args[1] != Py_None && !(noise = NOISE(args[1], 1))) return NULL;
  PyObject* obs = ucp_new(self->t.nobs, 0, NPY_FLOAT32);
  ucStatus st = obs ? task_step(self, u, NULL, noise, UCP_DATA(obs), &reward, &term, &trunc)
                    : UC_ERR_MEMORY;
  Py_XDECREF(noise);
  /* the info dict built by hand: Py_BuildValue's "{...}" costs 600 instructions a step */
  PyObject *info = st == UC_OK ? PyDict_New() : NULL, *status = NULL, *time = NULL;
  if (info && (status = PyLong_FromLong(b->status[0])) && (time = PyFloat_FromDouble(b->t[0])) &&
      !PyDict_SetItem(info, key_status, status) && !PyDict_SetItem(info, key_time, time)) {
    Py_DECREF(status), Py_DECREF(time);
    PyObject *r = PyFloat_FromDouble(reward), *res = NULL; /* Py_BuildValue: 200 more */
    if (r) /* Pack takes its own references: Py_True, Py_False borrowed */
      res = PyTuple_Pack(5, obs, r, term ? Py_True : Py_False, trunc ? Py_True : Py_False, info);
    Py_XDECREF(r), Py_DECREF(obs), Py_DECREF(info);
    return res;
  }
  Py_XDECREF(info), Py_XDECREF(status), Py_XDECREF(time), Py_XDECREF(obs);
  if (st == UC_OK) return NULL;
  for (int k = 0; st == UC_ERR_NONFINITE && k < b->nu; k++) /* which one: the error path only */
    if (!isfinite(u[k])) return nonfinite("action", (size_t)k, 1, b->nu);
  return NULL;
}

static PyObject* Task_observe(TaskObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"noise", NULL};
  PyObject *onoise = Py_None, *obs;
  PyArrayObject* noise = NULL;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "|O:observe", kwlist, &onoise) || task_ready(self) ||
      (onoise != Py_None && !(noise = NOISE(onoise, 0))))
    return NULL;
  if ((obs = ucp_new((npy_intp)self->d.n, self->t.nobs, NPY_FLOAT32)))
    uc_task_observe_all(&self->t, &self->batch->b, &self->d, noise ? PyArray_DATA(noise) : NULL,
                        UCP_DATA(obs));
  Py_XDECREF(noise);
  return obs;
}

static PyObject* Task_reward(TaskObject* self, PyObject* arg)
{
  const ucBatch* b = task_ready(self) ? NULL : &self->batch->b;
  PyArrayObject* u = b ? ucp_matrix(arg, (npy_intp)b->n, b->nu, "torques", 1) : NULL;
  PyObject* r = u ? ucp_new((npy_intp)b->n, 0, NPY_FLOAT64) : NULL;
  if (r) uc_task_reward_all(&self->t, b, &self->d, PyArray_DATA(u), UCP_DATA(r));
  Py_XDECREF(u);
  return r;
}

static PyObject* Task_fallen(TaskObject* self, PyObject* unused)
{
  PyObject* f = task_ready(self) ? NULL : ucp_new((npy_intp)self->batch->b.n, 0, NPY_BOOL);
  if (f) uc_task_fallen_all(&self->t, &self->batch->b, UCP_DATA(f));
  return f;
}

/* reset(generators, index=None, next_step=False): env index[j] (None: j) drawn by
 * uc_task_reset from generators[j], a numpy Generator whose stream C continues */
static PyObject* Task_reset(TaskObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"generators", "index", "next_step", NULL};
  PyObject *ogen, *oidx = Py_None, *seq = NULL, *bg = NULL, *cap = NULL;
  PyArrayObject* idx = NULL;
  int next = 0;
  ucStatus st = UC_OK;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "O|Op:reset", kwlist, &ogen, &oidx, &next) ||
      task_ready(self) || !(seq = PySequence_Fast(ogen, "generators: expected a sequence")) ||
      (oidx != Py_None &&
       !(idx = (PyArrayObject*)PyArray_FROM_OTF(oidx, NPY_INT64, NPY_ARRAY_IN_ARRAY))))
    goto done;
  Py_ssize_t k = idx ? PyArray_SIZE(idx) : (Py_ssize_t)self->d.n;
  if (PySequence_Fast_GET_SIZE(seq) != k)
    PyErr_Format(PyExc_ValueError, "generators: expected %zd, one per env", k);
  for (Py_ssize_t j = 0; j < k && st == UC_OK && !PyErr_Occurred(); j++) {
    Py_XDECREF(bg), Py_XDECREF(cap), cap = NULL;
    bg = PyObject_GetAttrString(PySequence_Fast_GET_ITEM(seq, j), "bit_generator");
    bitgen_t* g = bg && (cap = PyObject_GetAttrString(bg, "capsule"))
                      ? PyCapsule_GetPointer(cap, "BitGenerator") : NULL;
    int64_t i = idx ? ((const int64_t*)PyArray_DATA(idx))[j] : j;
    if (!g)
      PyErr_Format(PyExc_TypeError, "generators[%zd]: expected a numpy.random.Generator", j);
    else
      st = uc_task_reset(&self->t, &self->batch->b, &self->d, i < 0 ? SIZE_MAX : (size_t)i,
                         (ucUniform){g->next_double, g->state}, next);
  }
  if (st != UC_OK)
    ucp_raise(st, st == UC_ERR_ARGUMENT ? "reset: an index outside 0 .. n-1" : "reset");
done:
  Py_XDECREF(seq), Py_XDECREF(idx), Py_XDECREF(bg), Py_XDECREF(cap);
  return PyErr_Occurred() ? NULL : Py_NewRef(Py_None);
}

/* the methods' full documentation: docs/api.md (unicycle._core.Task) */
static PyMethodDef Task_methods[] = {
  {"step", (PyCFunction)(void (*)(void))Task_step, METH_VARARGS | METH_KEYWORDS,
   "step(actions=loaded, reset_mask=None, noise=None) -> (obs, reward, terminated, truncated)"},
  {"step1", (PyCFunction)(void (*)(void))Task_step1, METH_FASTCALL,
   "step1(action, noise=None) -> (obs, reward, terminated, truncated, info): n = 1"},
  {"load", (PyCFunction)Task_load, METH_O,
   "load(actions) -> (n, nu) float64 as step reads them, clipped into Batch.last_action"},
  {"observe", (PyCFunction)(void (*)(void))Task_observe, METH_VARARGS | METH_KEYWORDS,
   "observe(noise=None) -> (n, nobs) float32 observations of the current states"},
  {"reward", (PyCFunction)Task_reward, METH_O, "reward(torques (n, nu)) -> (n,) rewards"},
  {"fallen", (PyCFunction)Task_fallen, METH_NOARGS, "fallen() -> (n,) bool: fell or flagged"},
  {"reset", (PyCFunction)(void (*)(void))Task_reset, METH_VARARGS | METH_KEYWORDS,
   "reset(generators, index=None, next_step=False): fresh initial states drawn in C"},
  {NULL, NULL, 0, NULL},
};

static PyGetSetDef Task_getset[] = {
  {"command", (getter)Task_view, NULL, "(n, 2) view: Ride's v_cmd (m/s), alpha_cmd", (void*)0},
  {"steps", (getter)Task_view, NULL, "(n,) int64 view: steps since each env's reset", (void*)1},
  {"torques", (getter)Task_view, NULL, "(n, nu) read-only view: Batch.last_action", (void*)2},
  {NULL, NULL, NULL, NULL, NULL},
};

static PyMemberDef Task_members[] = {
  {"batch", T_OBJECT, offsetof(TaskObject, batch), READONLY, "the Batch this task steps"},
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
  return !key_status || !key_time ? -1 : PyModule_AddType(module, &TaskType);
}
