/* task_object.c -- unicycle._core.Task: the RL task kernel (task.c) over a
 * Batch, the one step behind the single and the vector gymnasium env.
 * Argument checking and array views only. */
#include "binding.h"

#include <numpy/random/bitgen.h>

typedef struct {
  PyObject_HEAD
  BatchObject* batch; /* strong reference: the task steps it */
  ucTask t;
  ucTaskData d;
  int nnoise; /* the noise one observation adds: the path task's four carry none */
} TaskObject;

/* the single env's info keys and a Generator's attributes, interned once */
static PyObject *key_status, *key_time, *key_bit_generator, *key_capsule, *key_lock, *key_acquire,
    *key_release;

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
                           "command_range", "segment", "ramp", "ramp_probability", "radius_range",
                           "lane_shift", "off_path", "cross_track_weight", "preview", NULL};
  PyObject *ob, *olim, *ohigh, *orange = NULL, *oseg = NULL, *oramp = NULL, *orad = NULL,
           *oshift = NULL, *oprev = NULL;
  int kind;
  long long max_steps = 0;
  ucTask t = uc_task_default(UC_TASK_BALANCE); /* the kind parsed below */
  if (!PyArg_ParseTupleAndKeywords(args, kw, "O!iOOdd|dddpLddpOOOdOOddO:Task", kwlist,
                                   ucp_batch_type, &ob, &kind, &olim, &ohigh, &t.fall_roll,
                                   &t.fall_pitch, &t.effort_weight, &t.speed_scale,
                                   &t.heading_scale, &t.normalized, &max_steps, &t.init_noise,
                                   &t.init_rate_noise, &t.random_crank, &orange, &oseg, &oramp,
                                   &t.ramp_probability, &orad, &oshift, &t.off_path,
                                   &t.cross_track_weight, &oprev) ||
      (orange && ucp_read(orange, 4, "command_range", t.command_range, UCP_FINITE)) ||
      (oseg && ucp_read(oseg, 2, "segment", t.segment, UCP_FINITE)) ||
      (oramp && ucp_read(oramp, 2, "ramp", t.ramp, UCP_FINITE)) ||
      (orad && ucp_read(orad, 2, "radius_range", t.radius_range, UCP_FINITE)) ||
      (oshift && ucp_read(oshift, 2, "lane_shift", t.lane_shift, UCP_FINITE)) ||
      (oprev && ucp_read(oprev, 2, "preview", t.preview, UCP_FINITE)))
    return -1;
  BatchObject* b = (BatchObject*)ob;
  if (self->batch)
    return PyErr_SetString(PyExc_RuntimeError, "Task: already initialized"), -1;
  if (ucp_batch_ready(b)) return -1;
  t.kind = (ucTaskKind)kind;
  t.nobs = uc_task_nobs(t.kind); /* 0: none of the four kinds, refused below */
  t.max_steps = (int64_t)max_steps;
  if (t.nobs && (ucp_read(olim, b->b.nu, "limit", t.limit, UCP_FINITE) ||
                 ucp_read(ohigh, t.nobs, "obs_high", t.obs_high, UCP_FINITE)))
    return -1;
  if (!t.nobs || uc_task_check(&t, b->b.nu) != UC_OK)
    return PyErr_SetString(PyExc_ValueError,
                  "Task: expected kind 0 (balance), 1 (ride), 2 (ride_commands) or 3 (path), "
                  "finite torque limits > 0, obs_high > 0, fall_roll and fall_pitch in (0, pi/2) "
                  "rad, effort_weight >= 0, speed_scale and heading_scale > 0, max_steps >= 0; "
                  "ride_commands: 0 < segment lo <= hi <= 1e6 s, 0 <= ramp lo <= hi, "
                  "ramp_probability in [0, 1], command_range lo <= hi; path: 0 < radius_range lo "
                  "<= hi <= 1000 m, 0 <= lane_shift lo <= hi <= 10 m, 0 < off_path <= 100 m, "
                  "cross_track_weight >= 0, preview each in [0, 100] m"), -1;
  ucStatus st = uc_task_data_init(&self->d, &t, b->b.n, b->b.nu);
  if (st != UC_OK) return ucp_raise(st, "Task"), -1;
  self->t = t;
  self->nnoise = uc_task_noise_size(&t);
  self->batch = (BatchObject*)Py_NewRef(ob);
  return 0;
}

static int task_ready(TaskObject* self)
{
  if (self->batch) return ucp_batch_ready(self->batch);
  PyErr_SetString(PyExc_RuntimeError, "Task: not initialized");
  return -1;
}

/* the views: command (n, 2), steps (n,), torques (n, nu) = the batch's u_last, the one copy,
 * schedule (n, 4, UC_TASK_SEGMENTS) or None */
static PyObject* Task_view(TaskObject* self, void* which)
{
  if (task_ready(self)) return NULL;
  npy_intp n = (npy_intp)self->d.n, d[2] = {n, UC_TASK_NCMD}, du[2] = {n, self->batch->b.nu},
           ds[3] = {n, 4, UC_TASK_SEGMENTS}, dp[2] = {n, UC_TASK_PATH_PARAMS};
  PyObject* o = (PyObject*)self;
  switch ((int)(intptr_t)which) {
  case 0: return ucp_view(o, 2, d, NULL, NPY_FLOAT64, self->d.command, 1);
  case 1: return ucp_view(o, 1, &n, NULL, NPY_INT64, self->d.steps, 1);
  case 3:
    if (!self->d.schedule) Py_RETURN_NONE;
    return ucp_view(o, 3, ds, NULL, NPY_FLOAT64, self->d.schedule, 1);
  case 4: case 5: case 6: {
    if (!self->d.paths) Py_RETURN_NONE;
    int w = (int)(intptr_t)which;
    if (w == 4) return ucp_view(o, 2, dp, NULL, NPY_FLOAT64, self->d.path_params, 0);
    return ucp_view(o, 1, &n, NULL, NPY_FLOAT64, w == 5 ? self->d.arc : self->d.lateral, 1);
  }
  default: return ucp_view(o, 2, du, NULL, NPY_FLOAT64, self->batch->b.u_last, 0);
  }
}

/* self's task and its batch's sizes and busy flag, when no other thread steps the batch */
static int bind(ucpCall* c, PyObject* self)
{
  TaskObject* t = (TaskObject*)self;
  if (!t->batch) return task_ready(t);
  if (ucp_bind_batch(c, (PyObject*)t->batch)) return -1;
  c->obj = t;
  c->nobs = t->t.nobs;
  c->nnoise = t->nnoise;
  return 0;
}
/* the calls: T the task, B its batch; the step loads actions (NULL: the ones loaded) */
#define T ((TaskObject*)c->obj)
#define B &T->batch->b
/* the actions checked (one pass, the core's) and clipped into the torques; a
 * NaN or inf named by env and element */
static ucStatus f_load(ucpCall* c)
{
  size_t bad = 0, nu = (size_t)T->batch->b.nu;
  ucStatus st = c->f32 ? uc_task_load_f32(&T->t, B, (const float*)c->in[0], &bad)
                       : uc_task_load(&T->t, B, c->in[0], &bad);
  if (st == UC_ERR_NONFINITE) {
    snprintf(c->msg, sizeof c->msg, "actions: expected finite values, env %zu element %zu is "
             "NaN or inf", bad / nu, bad % nu);
    c->err = PyExc_ValueError, c->why = c->msg;
  }
  return st;
}
static ucStatus f_step(ucpCall* c)
{
  ucStatus st = c->in[0] ? f_load(c) : UC_OK;
  if (st != UC_OK) return st;
  return uc_task_step(&T->t, B, &T->d, NULL, c->mask, c->in[2], c->o[0], c->o[1], c->o[2], c->o[3]);
}
static ucStatus f_observe(ucpCall* c)
{
  return uc_task_observe_all(&T->t, B, &T->d, c->in[0], c->o[0]), UC_OK;
}
static ucStatus f_reward(ucpCall* c)
{
  return uc_task_reward_all(&T->t, B, &T->d, c->in[0], c->o[0]), UC_OK;
}
static ucStatus f_fallen(ucpCall* c) { return uc_task_fallen_all(&T->t, B, c->o[0]), UC_OK; }
/* env index[j] (None: j) drawn by uc_task_reset from generators[j], a numpy
 * Generator whose stream C continues: its bitgen_t, read with the GIL held and with
 * the BitGenerator's `lock` held, as NumPy's own C users do (`with lock, nogil:` in
 * numpy/random/_examples): Generator methods draw without the GIL under that lock */
static ucStatus f_reset(ucpCall* c)
{
  ucStatus st = UC_OK;
  if (PyTuple_GET_SIZE(c->seq) != c->k)
    return PyErr_Format(PyExc_ValueError, "generators: expected %zd, one per env",
                        (Py_ssize_t)c->k), UC_ERR_ARGUMENT;
  for (npy_intp j = 0; j < c->k && st == UC_OK; j++) {
    PyObject* bg = PyObject_GetAttr(PyTuple_GET_ITEM(c->seq, j), key_bit_generator);
    PyObject* cap = bg ? PyObject_GetAttr(bg, key_capsule) : NULL;
    PyObject* lock = bg ? PyObject_GetAttr(bg, key_lock) : NULL;
    const bitgen_t* g = cap && lock ? PyCapsule_GetPointer(cap, "BitGenerator") : NULL;
    Py_XDECREF(bg); /* the tuple holds the Generator, and it its bitgen_t and lock */
    Py_XDECREF(cap);
    if (!g) {
      Py_XDECREF(lock);
      return PyErr_Clear(), PyErr_Format(PyExc_TypeError, "generators[%zd]: expected a "
                                         "numpy.random.Generator", (Py_ssize_t)j), UC_ERR_ARGUMENT;
    }
    PyObject* got = PyObject_CallMethodNoArgs(lock, key_acquire); /* waits without the GIL */
    if (!got) return Py_DECREF(lock), UC_ERR_ARGUMENT;
    Py_DECREF(got);
    int64_t i = c->idx ? c->idx[j] : j;
    st = uc_task_reset(&T->t, B, &T->d, i < 0 ? SIZE_MAX : (size_t)i,
                       (ucUniform){g->next_double, g->state, g->next_uint32}, c->t[2] != 0);
    got = PyObject_CallMethodNoArgs(lock, key_release);
    Py_DECREF(lock);
    if (!got) return UC_ERR_ARGUMENT;
    Py_DECREF(got);
  }
  if (st == UC_ERR_ARGUMENT) PyErr_SetString(PyExc_ValueError, "reset: an index outside 0 .. n-1");
  return st;
}
/* every env's path made from its row of params (a restore), in order; a refused row named
 * (it and the rows after it left as they were) */
static ucStatus f_set_paths(ucpCall* c)
{
  size_t bad;
  ucStatus st = uc_task_set_paths(&T->t, &T->d, c->in[0], &bad);
  if (st == UC_ERR_ARGUMENT && !T->d.paths)
    PyErr_SetString(PyExc_ValueError, "set_paths: not a path task");
  else if (st == UC_ERR_ARGUMENT)
    PyErr_Format(PyExc_ValueError, "params[%zu]: expected a kind -1, 0, 1 or 2, a radius in "
                 "(0, %g] m, a side +-1 and a finite shift and length", bad, UC_PATH_MAX_RADIUS);
  else if (st != UC_OK)
    ucp_raise(st, "set_paths");
  return st;
}
#undef T
#undef B

/* the methods' full documentation: docs/api.md (unicycle._core.Task) */
static const ucpFn fns[] = {
  {"step", "|lmA", {"actions", "reset_mask", "noise"}, "nu nj", f_step, "Fno n Bn Bn", 'f',
   2 | UCP_POLL, bind},
  {"load", "L", {"actions"}, "nu", f_load, NULL, 'a', 0, bind},
  {"observe", "|A", {"noise"}, "nj", f_observe, "Fno", 'o', 0, bind},
  {"reward", "A", {"torques"}, "nu", f_reward, "n", 'o', 0, bind},
  {"fallen", "", {NULL}, NULL, f_fallen, "Bn", 'o', 0, bind},
  {"reset", "G|it", {"generators", "index", "next_step"}, NULL, f_reset, NULL, 'n', 0, bind},
  {"set_paths", "R", {"params"}, "n5", f_set_paths, NULL, 'n', 0, bind},
};
UCP_WRAP(0) UCP_WRAP(1) UCP_WRAP(2) UCP_WRAP(3) UCP_WRAP(4) UCP_WRAP(5) UCP_WRAP(6)

/* v into d[key], v's reference taken (NULL: the error it raised); -1 on failure */
static int put(PyObject* d, PyObject* key, PyObject* v)
{
  if (!v) return -1;
  int r = PyDict_SetItem(d, key, v);
  Py_DECREF(v);
  return r;
}

/* gymnasium.error.ResetNeeded (RuntimeError without gymnasium) for a step after the
 * episode terminated: gymnasium's rule, what its OrderEnforcing wrapper does before a
 * first reset; NULL */
static PyObject* reset_needed(void)
{
  PyObject* mod = PyImport_ImportModule("gymnasium.error");
  PyObject* cls = mod ? PyObject_GetAttrString(mod, "ResetNeeded") : NULL;
  Py_XDECREF(mod);
  if (!cls) PyErr_Clear(), cls = Py_NewRef(PyExc_RuntimeError);
  PyErr_SetString(cls, "step: the episode has terminated (the unicycle fell, or its step "
                       "failed): call reset() before stepping again");
  Py_DECREF(cls);
  return NULL;
}

static PyObject* Task_step_single_env(TaskObject* self, PyObject* const* args, Py_ssize_t nargs)
{
  if (nargs < 1 || nargs > 2)
    return PyErr_Format(PyExc_TypeError, "step_single_env(action, noise=None): 1 or 2 arguments");
  if (!self->batch) return task_ready(self), NULL; /* busy: checked once converted, below */
  ucBatch* b = &self->batch->b;
  if (b->n != 1)
    return PyErr_Format(PyExc_ValueError, "step_single_env: the batch has %zu envs, not 1", b->n);
  if (uc_task_fallen(&self->t, b->x, b->status[0])) return reset_needed();
  double u[6], reward;
  uint8_t term, trunc;
  npy_intp nobs = self->t.nobs;
  PyArrayObject* noise = NULL;
  if (ucp_read(args[0], b->nu, "action", u, UCP_ACTIONS | UCP_FINITE) ||
      (nargs == 2 && args[1] != Py_None &&
       !(noise = ucp_array(args[1], self->nnoise, 0, "noise", UCP_FINITE))))
    return NULL;
  PyObject *obs = PyArray_SimpleNew(1, &nobs, NPY_FLOAT32), *info = NULL, *r = NULL, *res = NULL;
  ucStatus st = UC_ERR_MEMORY;
  if (obs && !task_ready(self)) /* converting may have run Python code; one env: 2 us, less */
    st = uc_task_step(&self->t, b, &self->d, u, NULL, /* than releasing the GIL would cost */
                      noise ? PyArray_DATA(noise) : NULL, PyArray_DATA((PyArrayObject*)obs),
                      &reward, &term, &trunc);
  Py_XDECREF(noise);
  if (st != UC_OK && !PyErr_Occurred()) ucp_raise(st, "step_single_env");
  /* the info dict and tuple built by hand: Py_BuildValue's "(Nd..{...})" costs 800
   * instructions a step more; PyTuple_Pack takes its own references */
  if (st == UC_OK && (info = PyDict_New()) &&
      !put(info, key_status, PyLong_FromLong(b->status[0])) &&
      !put(info, key_time, PyFloat_FromDouble(b->t[0])) && (r = PyFloat_FromDouble(reward)))
    res = PyTuple_Pack(5, obs, r, term ? Py_True : Py_False, trunc ? Py_True : Py_False, info);
  Py_XDECREF(info);
  Py_XDECREF(r);
  Py_XDECREF(obs);
  return res;
}

/* the methods' full documentation: docs/api.md (unicycle._core.Task) */
static PyMethodDef Task_methods[] = {
  UCP_METHOD(0, "step(actions=loaded, reset_mask=None, noise=None) -> (obs, reward, term, trunc)"),
  {"step_single_env", (PyCFunction)(void (*)(void))Task_step_single_env, METH_FASTCALL,
   "step_single_env(action, noise=None) -> (obs, reward, terminated, truncated, info): n = 1"},
  UCP_METHOD(1, "load(actions) -> (n, nu) float64 as step reads them (clipped: torques)"),
  UCP_METHOD(2, "observe(noise=None) -> (n, nobs) float32 observations of the current states"),
  UCP_METHOD(3, "reward(torques (n, nu)) -> (n,) rewards"),
  UCP_METHOD(4, "fallen() -> (n,) bool: fell or flagged"),
  UCP_METHOD(5, "reset(generators, index=None, next_step=False): fresh initial states drawn in C"),
  UCP_METHOD(6, "set_paths(params (n, 5)): the path task's paths made from these path_params"),
  {NULL, NULL, 0, NULL},
};

static PyGetSetDef Task_getset[] = {
  {"command", (getter)Task_view, NULL, "(n, 2) view: Ride's v_cmd (m/s), alpha_cmd", (void*)0},
  {"steps", (getter)Task_view, NULL, "(n,) int64 view: steps since each env's reset", (void*)1},
  {"torques", (getter)Task_view, NULL, "(n, nu) read-only view: Batch.last_action", (void*)2},
  {"schedule", (getter)Task_view, NULL, "(n, 4, 30) view: RideCommands' segment start times "
   "(s), speeds (m/s), headings (rad), ramps (s); None for the other kinds", (void*)3},
  {"path_params", (getter)Task_view, NULL, "(n, 5) read-only view: the path task's kind, "
   "radius, side, shift, length per env (set_paths sets them); None", (void*)4},
  {"arc", (getter)Task_view, NULL, "(n,) view: the path task's closest arc lengths", (void*)5},
  {"lateral", (getter)Task_view, NULL, "(n,) view: the path task's lateral errors", (void*)6},
  {NULL, NULL, NULL, NULL, NULL},
};

static PyMemberDef Task_members[] = {
  {"batch", T_OBJECT, offsetof(TaskObject, batch), READONLY, "the Batch this task steps"},
  {"nobs", T_INT, offsetof(TaskObject, t) + offsetof(ucTask, nobs), READONLY, "observation size"},
  {"nnoise", T_INT, offsetof(TaskObject, nnoise), READONLY,
   "the noise an observation adds (n x nnoise): nobs, the path task's first 13"},
  /* writable: unicycle/envs/env_batch.py (set_max_steps) checks it, >= 0 */
  {"max_steps", T_LONGLONG, offsetof(TaskObject, t) + offsetof(ucTask, max_steps), 0,
   "truncation after this many steps, 0: never"},
  {NULL, 0, 0, 0, NULL},
};

static PyTypeObject TaskType = {
  PyVarObject_HEAD_INIT(NULL, 0)
  .tp_name = "unicycle._core.Task",
  .tp_basicsize = sizeof(TaskObject),
  .tp_flags = Py_TPFLAGS_DEFAULT,
  .tp_doc = "Task(batch, kind, limit, obs_high, fall_roll, fall_pitch, effort_weight=0.05,\n"
            "speed_scale=2, heading_scale=1, normalized=False, max_steps=0, init_noise=0,\n"
            "init_rate_noise=0, random_crank=False, command_range=None, segment=(2, 4),\n"
            "ramp=(1, 3), ramp_probability=0.5) (docs/api.md)",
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
  key_bit_generator = PyUnicode_InternFromString("bit_generator");
  key_capsule = PyUnicode_InternFromString("capsule");
  key_lock = PyUnicode_InternFromString("lock");
  key_acquire = PyUnicode_InternFromString("acquire");
  key_release = PyUnicode_InternFromString("release");
  if (!key_status || !key_time || !key_bit_generator || !key_capsule || !key_lock ||
      !key_acquire || !key_release)
    return -1;
  return PyModule_AddType(module, &TaskType);
}
