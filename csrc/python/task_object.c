/* task_object.c -- unicycle._core.Task: the RL task kernel (task.c) over a
 * Batch, the one step behind the single and the vector gymnasium env.
 * Argument checking and array views only. */
#include "binding.h"

#include <math.h>
#include <string.h>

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
  if (!a) return -1;
  memcpy(out, PyArray_DATA(a), sizeof(double) * (size_t)n);
  Py_DECREF(a);
  return 0;
}

static int Task_init(TaskObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"batch", "kind", "limit", "obs_high", "fall_roll", "fall_pitch",
                           "effort_weight", "speed_scale", "heading_scale", "normalized",
                           "max_steps", NULL};
  PyObject *ob, *olim, *ohigh;
  int kind, normalized = 0;
  double fall_roll, fall_pitch, effort_weight = 0.05, speed_scale = 2.0, heading_scale = 1.0;
  long long max_steps = 0;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "O!iOOdd|dddpL:Task", kwlist, ucp_batch_type, &ob,
                                   &kind, &olim, &ohigh, &fall_roll, &fall_pitch, &effort_weight,
                                   &speed_scale, &heading_scale, &normalized, &max_steps))
    return -1;
  if (self->batch) {
    PyErr_SetString(PyExc_RuntimeError, "Task: already initialized");
    return -1;
  }
  BatchObject* b = (BatchObject*)ob;
  if (ucp_batch_ready(b)) return -1;
  if (kind != UC_TASK_BALANCE && kind != UC_TASK_RIDE) {
    PyErr_Format(PyExc_ValueError, "kind: expected %d (balance) or %d (ride), got %d",
                 UC_TASK_BALANCE, UC_TASK_RIDE, kind);
    return -1;
  }
  ucTask t;
  memset(&t, 0, sizeof t);
  t.kind = (ucTaskKind)kind;
  t.nobs = kind == UC_TASK_BALANCE ? UC_TASK_NOBS_BALANCE : UC_TASK_NOBS_RIDE;
  if (read_doubles(olim, b->b.nu, "limit", t.limit) ||
      read_doubles(ohigh, t.nobs, "obs_high", t.obs_high))
    return -1;
  t.normalized = normalized;
  t.fall_roll = fall_roll;
  t.fall_pitch = fall_pitch;
  t.effort_weight = effort_weight;
  t.speed_scale = speed_scale;
  t.heading_scale = heading_scale;
  t.max_steps = (int64_t)max_steps;
  if (uc_task_check(&t, b->b.nu) != UC_OK) {
    PyErr_SetString(PyExc_ValueError,
                    "Task: expected finite torque limits > 0, obs_high > 0, fall_roll and "
                    "fall_pitch in (0, pi/2) rad, effort_weight >= 0, speed_scale and "
                    "heading_scale > 0, max_steps >= 0");
    return -1;
  }
  ucStatus st = uc_task_data_init(&self->d, b->b.n, b->b.nu);
  if (st != UC_OK) {
    ucp_raise(st, "Task");
    return -1;
  }
  self->t = t;
  Py_INCREF(ob);
  self->batch = b;
  return 0;
}

static int task_ready(TaskObject* self)
{
  if (!self->batch) {
    PyErr_SetString(PyExc_RuntimeError, "Task: not initialized");
    return -1;
  }
  return ucp_batch_ready(self->batch);
}

static PyObject* view(TaskObject* self, int nd, npy_intp* dims, int type, void* data,
                      int writable)
{
  if (task_ready(self)) return NULL;
  return ucp_view((PyObject*)self, nd, dims, NULL, type, data, writable);
}

static PyObject* Task_get_command(TaskObject* self, void* c)
{
  npy_intp d[2] = {(npy_intp)self->d.n, UC_TASK_NCMD};
  return view(self, 2, d, NPY_FLOAT64, self->d.command, 1);
}

static PyObject* Task_get_steps(TaskObject* self, void* c)
{
  npy_intp d[1] = {(npy_intp)self->d.n};
  return view(self, 1, d, NPY_INT64, self->d.steps, 1);
}

static PyObject* Task_get_torques(TaskObject* self, void* c)
{
  if (task_ready(self)) return NULL; /* the batch's u_last: the one copy */
  npy_intp d[2] = {(npy_intp)self->d.n, self->batch->b.nu};
  return view(self, 2, d, NPY_FLOAT64, self->batch->b.u_last, 0);
}

static PyObject* Task_get_nobs(TaskObject* self, void* c)
{
  return PyLong_FromLong(self->t.nobs);
}

static PyObject* Task_get_max_steps(TaskObject* self, void* c)
{
  return PyLong_FromLongLong((long long)self->t.max_steps);
}

static PyObject* Task_get_batch(TaskObject* self, void* c)
{
  if (task_ready(self)) return NULL;
  return Py_NewRef((PyObject*)self->batch);
}

/* the ValueError of a refused action: uc_task_load's first non-finite element */
static PyObject* nonfinite(const char* name, size_t bad, size_t n, int nu)
{
  if (n == 1)
    return PyErr_Format(PyExc_ValueError,
                        "%s: expected finite values, element %d is NaN or inf", name,
                        (int)bad);
  return PyErr_Format(PyExc_ValueError,
                      "%s: expected finite values, env %zu element %d is NaN or inf", name,
                      bad / (size_t)nu, (int)(bad % (size_t)nu));
}

/* the actions (n, nu), parsed, checked and loaded into the torques the next step holds */
static PyArrayObject* load(TaskObject* self, PyObject* obj)
{
  ucBatch* b = &self->batch->b;
  PyArrayObject* u = ucp_array(obj, (npy_intp)b->n, b->nu, "actions", UCP_ACTIONS);
  if (!u || ucp_batch_ready(self->batch)) { /* conversion may have run Python code */
    Py_XDECREF(u);
    return NULL;
  }
  size_t bad = 0;
  if (uc_task_load(&self->t, b, PyArray_DATA(u), &bad) != UC_OK) {
    Py_DECREF(u);
    return (PyArrayObject*)nonfinite("actions", bad, b->n, b->nu);
  }
  return u;
}

static PyArrayObject* noise_array(TaskObject* self, PyObject* obj, int one)
{
  if (obj == Py_None) return NULL;
  return one ? ucp_vector(obj, self->t.nobs, "noise", 1)
             : ucp_matrix(obj, (npy_intp)self->d.n, self->t.nobs, "noise", 1);
}

/* the tuple of a single env's step, or of the vector env's */
static PyObject* Task_step(TaskObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"actions", "reset_mask", "noise", NULL};
  PyObject *oact = Py_None, *omask = Py_None, *onoise = Py_None;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "|OOO:step", kwlist, &oact, &omask, &onoise))
    return NULL;
  if (task_ready(self)) return NULL;
  ucBatch* b = &self->batch->b;
  npy_intp n = (npy_intp)b->n, nobs = self->t.nobs;
  PyArrayObject *u = NULL, *mask = NULL, *noise = NULL, *obs = NULL, *rew = NULL, *term = NULL,
                *trunc = NULL;
  PyObject* res = NULL;
  if (oact != Py_None && !(u = load(self, oact))) goto done;
  if (omask != Py_None && !(mask = ucp_reset_mask(omask, b->n))) goto done;
  if (onoise != Py_None && !(noise = noise_array(self, onoise, 0))) goto done;
  npy_intp dobs[2] = {n, nobs};
  obs = (PyArrayObject*)PyArray_SimpleNew(2, dobs, NPY_FLOAT32);
  rew = (PyArrayObject*)PyArray_SimpleNew(1, &n, NPY_FLOAT64);
  term = (PyArrayObject*)PyArray_SimpleNew(1, &n, NPY_BOOL);
  trunc = (PyArrayObject*)PyArray_SimpleNew(1, &n, NPY_BOOL);
  if (!obs || !rew || !term || !trunc) goto done;
  /* converting the arguments may have run Python code, and another thread */
  if (ucp_batch_ready(self->batch)) goto done;
  ucStatus st;
  self->batch->busy = 1;
  Py_BEGIN_ALLOW_THREADS
  st = uc_task_step(&self->t, b, &self->d, NULL, mask ? PyArray_DATA(mask) : NULL,
                    noise ? PyArray_DATA(noise) : NULL, PyArray_DATA(obs), PyArray_DATA(rew),
                    PyArray_DATA(term), PyArray_DATA(trunc));
  Py_END_ALLOW_THREADS
  self->batch->busy = 0;
  if (st != UC_OK) {
    ucp_raise(st, "step");
    goto done;
  }
  res = PyTuple_Pack(4, obs, rew, term, trunc);
done:
  Py_XDECREF(u);
  Py_XDECREF(mask);
  Py_XDECREF(noise);
  Py_XDECREF(obs);
  Py_XDECREF(rew);
  Py_XDECREF(term);
  Py_XDECREF(trunc);
  return res;
}

static PyObject* Task_load(TaskObject* self, PyObject* arg)
{
  return task_ready(self) ? NULL : (PyObject*)load(self, arg);
}

/* a policy's float32 or float64 vector read in place, else converted */
static int action1(PyObject* obj, int nu, double* u)
{
  if (PyArray_Check(obj)) {
    PyArrayObject* a = (PyArrayObject*)obj;
    int ty = PyArray_TYPE(a);
    if (PyArray_NDIM(a) == 1 && PyArray_DIM(a, 0) == nu && PyArray_ISALIGNED(a) &&
        PyArray_ISNOTSWAPPED(a) && (ty == NPY_FLOAT32 || ty == NPY_FLOAT64)) {
      const char* p = PyArray_BYTES(a);
      npy_intp s = PyArray_STRIDE(a, 0);
      for (int k = 0; k < nu; k++)
        u[k] = ty == NPY_FLOAT32 ? (double)*(const float*)(p + k * s)
                                 : *(const double*)(p + k * s);
      return 0;
    }
  }
  PyArrayObject* a = ucp_array(obj, nu, 0, "action", UCP_ACTIONS);
  if (!a) return -1;
  memcpy(u, PyArray_DATA(a), sizeof(double) * (size_t)nu);
  Py_DECREF(a);
  return 0;
}

static PyObject* Task_step1(TaskObject* self, PyObject* const* args, Py_ssize_t nargs)
{
  if (nargs < 1 || nargs > 2) {
    PyErr_SetString(PyExc_TypeError, "step1(action, noise=None): expected 1 or 2 arguments");
    return NULL;
  }
  if (task_ready(self)) return NULL;
  ucBatch* b = &self->batch->b;
  if (b->n != 1) {
    PyErr_Format(PyExc_ValueError, "step1: the batch has %zu envs, expected 1", b->n);
    return NULL;
  }
  double u[6];
  if (action1(args[0], b->nu, u)) return NULL;
  PyArrayObject* noise = NULL;
  if (nargs == 2 && args[1] != Py_None && !(noise = noise_array(self, args[1], 1))) return NULL;
  npy_intp nobs = self->t.nobs;
  PyArrayObject* obs = (PyArrayObject*)PyArray_SimpleNew(1, &nobs, NPY_FLOAT32);
  if (!obs) {
    Py_XDECREF(noise);
    return NULL;
  }
  if (ucp_batch_ready(self->batch)) { /* as in step */
    Py_XDECREF(noise);
    Py_DECREF(obs);
    return NULL;
  }
  double reward;
  uint8_t term, trunc;
  ucStatus st;
  self->batch->busy = 1;
  Py_BEGIN_ALLOW_THREADS
  st = uc_task_step(&self->t, b, &self->d, u, NULL, noise ? PyArray_DATA(noise) : NULL,
                    PyArray_DATA(obs), &reward, &term, &trunc);
  Py_END_ALLOW_THREADS
  self->batch->busy = 0;
  Py_XDECREF(noise);
  if (st != UC_OK) {
    Py_DECREF(obs);
    if (st != UC_ERR_NONFINITE) return ucp_raise(st, "step");
    for (int k = 0; k < b->nu; k++) /* which one: the error path only */
      if (!isfinite(u[k])) return nonfinite("action", (size_t)k, 1, b->nu);
    return NULL;
  }
  return Py_BuildValue("(NdNN{O:i,O:d})", obs, reward, PyBool_FromLong(term),
                       PyBool_FromLong(trunc), key_status, (int)b->status[0], key_time, b->t[0]);
}

static PyObject* Task_observe(TaskObject* self, PyObject* args, PyObject* kw)
{
  static char* kwlist[] = {"noise", NULL};
  PyObject* onoise = Py_None;
  if (!PyArg_ParseTupleAndKeywords(args, kw, "|O:observe", kwlist, &onoise)) return NULL;
  if (task_ready(self)) return NULL;
  PyArrayObject* noise = NULL;
  if (onoise != Py_None && !(noise = noise_array(self, onoise, 0))) return NULL;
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
  PyArrayObject* u = ucp_matrix(arg, (npy_intp)b->n, b->nu, "torques", 1);
  if (!u) return NULL;
  npy_intp n = (npy_intp)b->n;
  PyArrayObject* r = (PyArrayObject*)PyArray_SimpleNew(1, &n, NPY_FLOAT64);
  if (r) uc_task_reward_all(&self->t, b, &self->d, PyArray_DATA(u), PyArray_DATA(r));
  Py_DECREF(u);
  return (PyObject*)r;
}

static PyObject* Task_fallen(TaskObject* self, PyObject* unused)
{
  if (task_ready(self)) return NULL;
  const ucBatch* b = &self->batch->b;
  npy_intp n = (npy_intp)b->n;
  PyArrayObject* f = (PyArrayObject*)PyArray_SimpleNew(1, &n, NPY_BOOL);
  if (f) uc_task_fallen_all(&self->t, b, PyArray_DATA(f));
  return (PyObject*)f;
}

static PyMethodDef Task_methods[] = {
  {"step", (PyCFunction)(void (*)(void))Task_step, METH_VARARGS | METH_KEYWORDS,
   "step(actions=None, reset_mask=None, noise=None) -> (obs, reward, terminated, truncated):\n"
   "one control step of every env. actions (n, nu; None: those of load) are clipped to the\n"
   "limits (ValueError\n"
   "for a wrong shape or dtype or a non-finite value, and then nothing moves); envs in\n"
   "reset_mask go back to the batch's reset_state (reward 0, not done); noise (n, nobs)\n"
   "is added to the observations before they are clipped to obs_high."},
  {"step1", (PyCFunction)(void (*)(void))Task_step1, METH_FASTCALL,
   "step1(action, noise=None) -> (obs, reward, terminated, truncated, info): step of a\n"
   "batch of one, as gymnasium.Env.step returns it; info = {'status': int, 'time': s}."},
  {"load", (PyCFunction)Task_load, METH_O,
   "load(actions) -> (n, nu) float64: the actions as step reads them, checked and clipped\n"
   "into the torques step(None) then holds (Batch.last_action), or the ValueError step would\n"
   "raise for them (and then nothing changes)."},
  {"observe", (PyCFunction)(void (*)(void))Task_observe, METH_VARARGS | METH_KEYWORDS,
   "observe(noise=None) -> (n, nobs) float32: the observations of the current states."},
  {"reward", (PyCFunction)Task_reward, METH_O,
   "reward(torques) -> (n,): the reward of the current states under torques (n, nu), N m."},
  {"fallen", (PyCFunction)Task_fallen, METH_NOARGS,
   "fallen() -> (n,) bool: past a fall limit, or the batch flagged the env (status != 0)."},
  {NULL, NULL, 0, NULL},
};

static PyGetSetDef Task_getset[] = {
  {"command", (getter)Task_get_command, NULL,
   "(n, 2) float64 view: Ride's command per env, v_cmd (m/s) and alpha_cmd (rad)", NULL},
  {"steps", (getter)Task_get_steps, NULL, "(n,) int64 view: steps since each env's reset",
   NULL},
  {"torques", (getter)Task_get_torques, NULL,
   "(n, nu) read-only view: the clipped torques of the last step, N m (Batch.last_action)",
   NULL},
  {"nobs", (getter)Task_get_nobs, NULL, "observation size", NULL},
  {"max_steps", (getter)Task_get_max_steps, NULL, "truncation after this many steps, 0: never",
   NULL},
  {"batch", (getter)Task_get_batch, NULL, "the Batch this task steps", NULL},
  {NULL, NULL, NULL, NULL, NULL},
};

static PyTypeObject TaskType = {
  PyVarObject_HEAD_INIT(NULL, 0)
  .tp_name = "unicycle._core.Task",
  .tp_basicsize = sizeof(TaskObject),
  .tp_flags = Py_TPFLAGS_DEFAULT,
  .tp_doc = "Task(batch, kind, limit, obs_high, fall_roll, fall_pitch, effort_weight=0.05,\n"
            "speed_scale=2, heading_scale=1, normalized=False, max_steps=0): Balance (kind 0)\n"
            "or Ride (kind 1) over a Batch: observations, rewards and falls in C.",
  .tp_new = PyType_GenericNew,
  .tp_init = (initproc)Task_init,
  .tp_dealloc = (destructor)Task_dealloc,
  .tp_methods = Task_methods,
  .tp_getset = Task_getset,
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
