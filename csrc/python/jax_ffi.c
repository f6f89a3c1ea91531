/* jax_ffi.c -- the XLA FFI handlers behind unicycle.jax (docs/gradients.md, docs/rl.md):
 * typed-FFI handlers in plain C on the vendored C API header (vendor/xla/LICENSE,
 * vendor/xla/README.md), so the extension carries them whether or not jax is installed;
 * unicycle/jax.py registers them (jax.ffi.register_ffi_target of _core.jax_handlers()'s
 * capsules). XLA calls them on its own threads, without the GIL: they touch no Python
 * object.
 *
 *   unicycle_step, unicycle_step_vjp    the differentiable step and its reverse mode
 *   unicycle_step_vjp_params            the reverse mode with the parameters' cotangent
 *   unicycle_task, unicycle_task_vjp    the RL task's observation, reward and fall
 *   unicycle_torques, unicycle_torques_vjp   the task's actions to torques
 *   unicycle_path_start, unicycle_path_task, unicycle_path_task_vjp   the path task's reset
 *                                       draws, its outputs after a step and their VJP
 *   unicycle_schedule, unicycle_command      RideCommands' schedule of given uniforms, the
 *                                            command of a schedule at a time
 *
 * Every operand is (..., k): the envs are all its leading dimensions (what jax.vmap's
 * broadcast_all batching makes of a call: one call for the whole batch). The step's
 * workspace is a ucBatch per (n, actuation, dt, substeps), the few last used kept (the
 * parameters are an operand, set per call: uc_batch_set_params), one lock serializing
 * the calls, as two on one batch would race. A long step or VJP stops (the core's
 * ucInterrupt, polled between lane groups) when a SIGINT arrived since the call began: a
 * handler chained in front of the process's own (Python's, which still raises
 * KeyboardInterrupt) counts them. */
#include "binding.h"

#include <pthread.h>
#include <signal.h>
#include <stdatomic.h>
#include <string.h>
#include <time.h>

#include "vendor/xla/ffi/api/c_api.h"

static pthread_mutex_t ffi_lock = PTHREAD_MUTEX_INITIALIZER;

/* ---- Ctrl-C ---- */

static atomic_ulong sigints, stopped_for; /* SIGINTs seen; the count a call last stopped for */
static atomic_llong last_sigint_ns;        /* CLOCK_MONOTONIC */
static struct sigaction chained;           /* the handler ours runs after counting */

static long long monotonic_ns(void)
{
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t); /* async-signal-safe */
  return (long long)t.tv_sec * 1000000000LL + t.tv_nsec;
}

static void on_sigint(int sig, siginfo_t* info, void* ctx)
{
  atomic_store(&last_sigint_ns, monotonic_ns());
  atomic_fetch_add(&sigints, 1);
  if (chained.sa_flags & SA_SIGINFO) {
    if (chained.sa_sigaction) chained.sa_sigaction(sig, info, ctx);
  } else if (chained.sa_handler == SIG_DFL) { /* the default action: end the process */
    signal(sig, SIG_DFL);
    raise(sig);
  } else if (chained.sa_handler != SIG_IGN) {
    chained.sa_handler(sig);
  }
}

/* ours in front of whatever handles SIGINT now (Python installs its handler again on
 * every signal.signal: checked per call, under ffi_lock); nothing when it is ignored */
static void watch_sigint(void)
{
  struct sigaction cur;
  if (sigaction(SIGINT, NULL, &cur)) return;
  if ((cur.sa_flags & SA_SIGINFO) && cur.sa_sigaction == on_sigint) return;
  if (!(cur.sa_flags & SA_SIGINFO) && cur.sa_handler == SIG_IGN) return;
  chained = cur;
  struct sigaction ours = cur;
  ours.sa_sigaction = on_sigint;
  ours.sa_flags = cur.sa_flags | SA_SIGINFO;
  sigaction(SIGINT, &ours, NULL);
}

static int sigint_since(void* mark)
{
  return atomic_load(&sigints) != *(const unsigned long*)mark;
}

/* what a call compares the count with: its value now, less one when a SIGINT came in the
 * last second and no call has stopped for it. A jitted scan is many calls, and a SIGINT
 * between two of them (or while the first was being dispatched) arrives before the next
 * call takes its mark: counted from that mark alone it would stop nothing, and the scan
 * would run to its end. */
static unsigned long sigint_mark(void)
{
  unsigned long now = atomic_load(&sigints);
  int recent = monotonic_ns() - atomic_load(&last_sigint_ns) < 1000000000LL;
  return now != atomic_load(&stopped_for) && recent ? now - 1 : now;
}

/* ---- the call frame ---- */

static XLA_FFI_Error* ffi_error(const XLA_FFI_Api* api, XLA_FFI_Error_Code code, const char* msg)
{
  XLA_FFI_Error_Create_Args a;
  memset(&a, 0, sizeof a);
  a.struct_size = XLA_FFI_Error_Create_Args_STRUCT_SIZE;
  a.message = msg;
  a.errc = code;
  return api->XLA_FFI_Error_Create(&a);
}

/* XLA's metadata query (the call frame's first extension): the API version
 * these handlers were built with, no traits, no state */
static XLA_FFI_Error* metadata(XLA_FFI_CallFrame* f)
{
  XLA_FFI_Metadata_Extension* e = (XLA_FFI_Metadata_Extension*)f->extension_start;
  if (e->extension_base.struct_size < XLA_FFI_Metadata_Extension_STRUCT_SIZE ||
      e->metadata->struct_size < XLA_FFI_Metadata_STRUCT_SIZE)
    return ffi_error(f->api, XLA_FFI_Error_Code_INVALID_ARGUMENT,
                     "unicycle: XLA's FFI metadata structs are older than this build's");
  e->metadata->api_version.struct_size = XLA_FFI_Api_Version_STRUCT_SIZE;
  e->metadata->api_version.extension_start = NULL;
  e->metadata->api_version.major_version = XLA_FFI_API_MAJOR;
  e->metadata->api_version.minor_version = XLA_FFI_API_MINOR;
  e->metadata->traits = 0;
  if (e->metadata->struct_size >= sizeof(XLA_FFI_Metadata)) e->metadata->state_type_id.type_id = 0;
  return NULL;
}

/* the checks every handler makes: the call frame, the stage, the operand counts and
 * kinds; 1 and *err set (NULL for the metadata query) when the call is not to run */
static int prologue(XLA_FFI_CallFrame* f, int nargs, int nrets, XLA_FFI_Error** err)
{
  *err = NULL;
  if (f->extension_start && f->extension_start->type == XLA_FFI_Extension_Metadata)
    return *err = metadata(f), 1;
  const char* why = NULL;
  if (f->struct_size < XLA_FFI_CallFrame_STRUCT_SIZE) why = "unicycle: an older XLA call frame";
  else if (f->stage != XLA_FFI_ExecutionStage_EXECUTE) why = "unicycle: not the execute stage";
  else if (f->args.size != nargs || f->rets.size != nrets) why = "unicycle: wrong argument count";
  for (int i = 0; !why && i < nargs; i++)
    if (f->args.types[i] != XLA_FFI_ArgType_BUFFER) why = "unicycle: an argument is not a buffer";
  for (int i = 0; !why && i < nrets; i++)
    if (f->rets.types[i] != XLA_FFI_RetType_BUFFER) why = "unicycle: a result is not a buffer";
  if (why) *err = ffi_error(f->api, XLA_FFI_Error_Code_INVALID_ARGUMENT, why);
  return why != NULL;
}

/* the attribute `name` of kind `type`, NULL if the call has none */
static const void* attr(const XLA_FFI_CallFrame* f, const char* name, XLA_FFI_AttrType type)
{
  size_t len = strlen(name);
  for (int64_t i = 0; i < f->attrs.size; i++) {
    const XLA_FFI_ByteSpan* s = f->attrs.names[i];
    if (s->len == len && !memcmp(s->ptr, name, len) && f->attrs.types[i] == type)
      return f->attrs.attrs[i];
  }
  return NULL;
}

static int attr_int(const XLA_FFI_CallFrame* f, const char* name, int* out)
{
  const XLA_FFI_Scalar* s = attr(f, name, XLA_FFI_AttrType_SCALAR);
  if (!s || s->dtype != XLA_FFI_DataType_S32) return -1;
  *out = *(const int32_t*)s->value;
  return 0;
}

static int attr_double(const XLA_FFI_CallFrame* f, const char* name, double* out)
{
  const XLA_FFI_Scalar* s = attr(f, name, XLA_FFI_AttrType_SCALAR);
  if (!s || s->dtype != XLA_FFI_DataType_F64) return -1;
  *out = *(const double*)s->value;
  return 0;
}

/* the data of buffer p, (..., cols) of dtype dt for n envs (the product of its leading
 * dimensions); cols 0: (...), one element per env; NULL if it is not that */
static void* rows(void* p, int64_t n, int64_t cols, XLA_FFI_DataType dt)
{
  const XLA_FFI_Buffer* b = p;
  if (b->dtype != dt || (cols && (b->rank < 1 || b->dims[b->rank - 1] != cols))) return NULL;
  int64_t m = 1;
  for (int64_t k = 0; k < b->rank - (cols ? 1 : 0); k++) m *= b->dims[k];
  return m == n ? b->data : NULL;
}

/* the envs of a call: those of its first operand, (..., cols) */
static int64_t envs_of(XLA_FFI_CallFrame* f, int64_t cols)
{
  const XLA_FFI_Buffer* b = f->args.args[0];
  if (b->rank < 1 || b->dims[b->rank - 1] != cols) return -1;
  int64_t m = 1;
  for (int64_t k = 0; k < b->rank - 1; k++) m *= b->dims[k];
  return m;
}

static XLA_FFI_Error* wrong_shapes(XLA_FFI_CallFrame* f, const char* what)
{
  return ffi_error(f->api, XLA_FFI_Error_Code_INVALID_ARGUMENT, what);
}

/* ---- the step's workspaces ---- */

enum { NWORK = 4 };
typedef struct {
  ucBatch b; /* b.x NULL: a free seat */
  int32_t* param_status;
  unsigned long long used;
} workspace;
static workspace works[NWORK];
static unsigned long long clock_ticks;

/* the workspace of (n, act, dt, substeps), made (the least recently used one freed) if
 * none is; NULL with *st on failure. Under ffi_lock. */
static workspace* workspace_for(size_t n, int act, double dt, int substeps, ucStatus* st)
{
  workspace *w = NULL, *old = &works[0];
  for (int k = 0; k < NWORK && !w; k++) {
    ucBatch* b = &works[k].b;
    if (b->x && b->n == n && (int)b->spec.actuation == act && b->spec.dt == dt &&
        b->spec.substeps == substeps)
      w = &works[k];
    else if (!b->x || (old->b.x && works[k].used < old->used))
      old = &works[k];
  }
  if (!w) {
    w = old;
    if (w->b.x) uc_batch_free(&w->b);
    free(w->param_status);
    memset(w, 0, sizeof *w);
    ucParams* p = malloc(sizeof(ucParams) * n);
    w->param_status = malloc(sizeof(int32_t) * n);
    *st = p && w->param_status ? UC_OK : UC_ERR_MEMORY;
    if (*st == UC_OK) {
      for (size_t i = 0; i < n; i++) p[i] = uc_default_params();
      ucBatchDef d = uc_default_batch_def();
      d.n = n, d.params = p, d.nparams = n, d.actuation = (ucActuation)act;
      d.dt = dt, d.substeps = substeps;
      d.gamma_max = d.beta_max = INFINITY; /* the differentiable step never falls */
      *st = uc_batch_init(&w->b, &d, NULL);
    }
    free(p);
    if (*st != UC_OK) {
      uc_batch_free(&w->b);
      free(w->param_status);
      memset(w, 0, sizeof *w);
      return NULL;
    }
  }
  w->used = ++clock_ticks;
  return w;
}

typedef struct {
  const double *s, *u, *g;
  double *out, *gu, *gp;
  int32_t* status;
  int nu;
} step_args;

static XLA_FFI_Error* status_error(XLA_FFI_CallFrame* f, ucStatus st)
{
  if (st == UC_ERR_INTERRUPTED)
    return ffi_error(f->api, XLA_FFI_Error_Code_CANCELLED, "unicycle: interrupted (Ctrl-C)");
  if (st == UC_ERR_MEMORY)
    return ffi_error(f->api, XLA_FFI_Error_Code_RESOURCE_EXHAUSTED,
                     "unicycle: an allocation failed (the step's workspace)");
  return ffi_error(f->api, XLA_FFI_Error_Code_INTERNAL, "unicycle: the step failed");
}

/* the step (vjp 0) or its VJP (vjp 1; 2: with gp): (s, u, params) -> (s_next, status), or
 * (s, u, params, g) -> (gs, gu[, gp]). An env whose parameters are refused gets their
 * status and a NaN row (the step) or zero rows (the VJP) */
static XLA_FFI_Error* diff_call(XLA_FFI_CallFrame* f, int vjp)
{
  XLA_FFI_Error* err;
  if (prologue(f, vjp ? 4 : 3, vjp == 2 ? 3 : 2, &err)) return err;
  int act, substeps, threads;
  double dt;
  if (attr_int(f, "actuation", &act) || attr_int(f, "substeps", &substeps) ||
      attr_int(f, "threads", &threads) || attr_double(f, "dt", &dt) ||
      !uc_actuation_size((ucActuation)act))
    return wrong_shapes(f, "unicycle: expected the attributes actuation, dt, substeps, threads");
  const int nu = uc_actuation_size((ucActuation)act);
  const int64_t n = envs_of(f, UC_NS);
  const char* shapes = "unicycle: expected float64 s (..., 12), u (..., nu), params (..., 37)"
                       " and g (..., 12) with the same envs";
  if (n < 0) return wrong_shapes(f, shapes);
  step_args a = {rows(f->args.args[0], n, UC_NS, XLA_FFI_DataType_F64),
                 rows(f->args.args[1], n, nu, XLA_FFI_DataType_F64),
                 vjp ? rows(f->args.args[3], n, UC_NS, XLA_FFI_DataType_F64) : NULL,
                 rows(f->rets.rets[0], n, UC_NS, XLA_FFI_DataType_F64),
                 vjp ? rows(f->rets.rets[1], n, nu, XLA_FFI_DataType_F64) : NULL,
                 vjp == 2 ? rows(f->rets.rets[2], n, UC_NPARAM, XLA_FFI_DataType_F64) : NULL,
                 vjp ? NULL : rows(f->rets.rets[1], n, 0, XLA_FFI_DataType_S32), nu};
  const ucParams* p = rows(f->args.args[2], n, UC_NPARAM, XLA_FFI_DataType_F64);
  if (!a.s || !a.u || !p || !a.out || (vjp ? !a.g || !a.gu : !a.status) || (vjp == 2 && !a.gp))
    return wrong_shapes(f, shapes);
  if (n == 0) return NULL;
  int32_t* vjp_status = vjp ? malloc(sizeof(int32_t) * (size_t)n) : NULL;
  if (vjp && !vjp_status) return status_error(f, UC_ERR_MEMORY);
  if (vjp) a.status = vjp_status;
  pthread_mutex_lock(&ffi_lock);
  watch_sigint();
  unsigned long mark = sigint_mark();
  ucStatus st;
  workspace* w = workspace_for((size_t)n, act, dt, substeps, &st);
  if (w) {
    /* 0: every worker the workspace has (the CPU count) */
    w->b.threads = threads > 0 && threads < w->b.max_threads ? threads : w->b.max_threads;
    st = uc_batch_set_params(&w->b, p, w->param_status);
    /* the core polls this between lane groups and while it waits for its workers */
    ucInterrupt in = {sigint_since, &mark};
    w->b.interrupt = &in;
    if (st == UC_OK)
      st = vjp ? uc_batch_step_diff_vjp_params(&w->b, a.s, a.u, a.g, a.out, a.gu, a.gp, a.status)
               : uc_batch_step_diff(&w->b, a.s, a.u, a.out, a.status);
    w->b.interrupt = NULL;
    if (st == UC_ERR_INTERRUPTED) atomic_store(&stopped_for, atomic_load(&sigints));
  }
  /* a failed step's rows are the core's (unicycle.h, uc_batch_step_diff_vjp); refused
   * parameters are the handler's: the step's status and a NaN row, or zero gradient rows */
  for (int64_t i = 0; st == UC_OK && i < n; i++) {
    int32_t ps = w->param_status[i];
    if (ps == UC_OK) continue;
    if (!vjp) a.status[i] = ps;
    for (int k = 0; k < UC_NS; k++) a.out[i * UC_NS + k] = vjp ? 0.0 : NAN;
    for (int k = 0; vjp && k < nu; k++) a.gu[i * nu + k] = 0.0;
    for (int k = 0; a.gp && k < UC_NPARAM; k++) a.gp[i * UC_NPARAM + k] = 0.0;
  }
  pthread_mutex_unlock(&ffi_lock);
  free(vjp_status);
  return st == UC_OK ? NULL : status_error(f, st);
}

static XLA_FFI_Error* step_handler(XLA_FFI_CallFrame* f)
{
  return diff_call(f, 0);
}

static XLA_FFI_Error* vjp_handler(XLA_FFI_CallFrame* f)
{
  return diff_call(f, 1);
}

static XLA_FFI_Error* vjp_params_handler(XLA_FFI_CallFrame* f)
{
  return diff_call(f, 2);
}

/* ---- the task ---- */

/* the task of the attribute "task", the float64 array of UC_TASK_VECTOR numbers
 * unicycle/jax.py makes of an env's options (uc_task_from_vector); -1 unless it is one */
static int task_of(const XLA_FFI_CallFrame* f, int nu, ucTask* t)
{
  const XLA_FFI_Array* a = attr(f, "task", XLA_FFI_AttrType_ARRAY);
  if (!a || a->dtype != XLA_FFI_DataType_F64 || a->size != UC_TASK_VECTOR) return -1;
  return uc_task_from_vector(t, a->data, nu) == UC_OK ? 0 : -1;
}

/* the opening of a task call: the frame checked, the envs n (of its first operand, of
 * UC_NS columns, or of nu when it is the actions), the torques nu (the last dimension of
 * operand nu_arg) and the task; 1 with *err when the call is not to run */
static int task_call(XLA_FFI_CallFrame* f, int nargs, int nrets, int nu_arg, int64_t* n,
                     int* nu, ucTask* t, XLA_FFI_Error** err)
{
  if (prologue(f, nargs, nrets, err)) return 1;
  const XLA_FFI_Buffer* ub = f->args.args[nu_arg];
  *nu = ub->rank >= 1 ? (int)ub->dims[ub->rank - 1] : 0;
  *n = envs_of(f, nu_arg ? UC_NS : *nu);
  if (*n >= 0 && !task_of(f, *nu, t)) return 0;
  *err = wrong_shapes(f, "unicycle: expected operands (..., k) of the same envs and the task "
                         "attribute");
  return 1;
}

/* (s, u, command, params, status) -> (obs float32, reward, fallen int32): uc_task_states;
 * with vjp, (s, u, command, params, g_obs float32, g_reward) -> (gs, gu):
 * uc_task_states_vjp */
static XLA_FFI_Error* task_states_call(XLA_FFI_CallFrame* f, int vjp)
{
  XLA_FFI_Error* err;
  int64_t n;
  int nu;
  ucTask t;
  if (task_call(f, vjp ? 6 : 5, vjp ? 2 : 3, 1, &n, &nu, &t, &err)) return err;
  void **in = f->args.args, **out = f->rets.rets;
  const XLA_FFI_DataType F64 = XLA_FFI_DataType_F64, F32 = XLA_FFI_DataType_F32;
  const double* s = rows(in[0], n, UC_NS, F64);
  const double* u = rows(in[1], n, nu, F64);
  const double* c = rows(in[2], n, UC_TASK_NCMD, F64);
  const double* p = rows(in[3], n, UC_NPARAM, F64);
  int ok = s && u && c && p;
  if (vjp) {
    const float* go = rows(in[4], n, t.nobs, F32);
    const double* gr = rows(in[5], n, 0, F64);
    double *gs = rows(out[0], n, UC_NS, F64), *gu = rows(out[1], n, nu, F64);
    if (ok && go && gr && gs && gu)
      return uc_task_states_vjp(&t, (size_t)n, s, u, nu, c, p, go, gr, gs, gu), NULL;
    return wrong_shapes(f, "unicycle: expected s (..., 12), u (..., nu), command (..., 2), "
                           "params (..., 37), g_obs (..., nobs), g_reward (...)");
  }
  const int32_t* st = rows(in[4], n, 0, XLA_FFI_DataType_S32);
  float* obs = rows(out[0], n, t.nobs, F32);
  double* r = rows(out[1], n, 0, F64);
  int32_t* fallen = rows(out[2], n, 0, XLA_FFI_DataType_S32);
  if (ok && st && obs && r && fallen)
    return uc_task_states(&t, (size_t)n, s, u, nu, c, p, st, obs, r, fallen), NULL;
  return wrong_shapes(f, "unicycle: expected s (..., 12), u (..., nu), command (..., 2), "
                         "params (..., 37), status (...) with the same envs");
}

/* action (..., nu) -> torques (..., nu): uc_task_torques_n (NaN rows for actions that are
 * not finite); with vjp, (action, gu) -> ga: uc_task_torques_vjp_n */
static XLA_FFI_Error* torques_call(XLA_FFI_CallFrame* f, int vjp)
{
  XLA_FFI_Error* err;
  int64_t n;
  int nu;
  ucTask t;
  if (task_call(f, vjp ? 2 : 1, 1, 0, &n, &nu, &t, &err)) return err;
  const double* a = rows(f->args.args[0], n, nu, XLA_FFI_DataType_F64);
  const double* gu = vjp ? rows(f->args.args[1], n, nu, XLA_FFI_DataType_F64) : NULL;
  double* out = rows(f->rets.rets[0], n, nu, XLA_FFI_DataType_F64);
  if (!a || !out || (vjp && !gu))
    return wrong_shapes(f, "unicycle: expected float64 actions (and cotangents) (..., nu)");
  if (vjp) uc_task_torques_vjp_n(&t, (size_t)n, nu, a, gu, out);
  else uc_task_torques_n(&t, (size_t)n, nu, a, out);
  return NULL;
}

/* ---- the path task (uc_task_path_start, uc_task_path_states and its VJP) ---- */

/* the splines of the envs' path parameters, kept across calls (zero-filled: empty) */
static ucPathCache path_cache;
static pthread_mutex_t path_lock = PTHREAD_MUTEX_INITIALIZER; /* path_cache's */

/* the task of the attributes "task" (kind 3) and "path" (uc_task_path_options); -1 unless */
static int path_task_of(const XLA_FFI_CallFrame* f, int nu, ucTask* t)
{
  const XLA_FFI_Array* a = attr(f, "path", XLA_FFI_AttrType_ARRAY);
  if (task_of(f, nu, t) || !a || a->dtype != XLA_FFI_DataType_F64 ||
      a->size != UC_TASK_PATH_VECTOR)
    return -1;
  return uc_task_path_options(t, a->data, nu) == UC_OK ? 0 : -1;
}

/* (s, params, uniforms, bits uint32) -> (obs float32, command, path): a reset's draws */
static XLA_FFI_Error* path_start_handler(XLA_FFI_CallFrame* f)
{
  XLA_FFI_Error* err;
  if (prologue(f, 4, 3, &err)) return err;
  ucTask t;
  const int64_t n = envs_of(f, UC_NS);
  void **in = f->args.args, **out = f->rets.rets;
  const XLA_FFI_DataType F64 = XLA_FFI_DataType_F64;
  const double* s = n >= 0 ? rows(in[0], n, UC_NS, F64) : NULL;
  const double* p = rows(in[1], n, UC_NPARAM, F64);
  const double* uni = rows(in[2], n, UC_TASK_PATH_DRAWS, F64);
  const uint32_t* bits = rows(in[3], n, UC_TASK_PATH_BITS, XLA_FFI_DataType_U32);
  float* obs = rows(out[0], n, UC_TASK_NOBS_PATH, XLA_FFI_DataType_F32);
  double *c = rows(out[1], n, UC_TASK_NCMD, F64), *q = rows(out[2], n, UC_TASK_PATH_STATE, F64);
  if (!s || !p || !uni || !bits || !obs || !c || !q || path_task_of(f, 1, &t))
    return wrong_shapes(f, "unicycle: expected s (..., 12), params (..., 37), uniforms (..., 5),"
                           " bits uint32 (..., 2) and the task and path attributes");
  ucStatus st = uc_task_path_start(&t, (size_t)n, s, p, uni, bits, obs, c, q);
  return st == UC_OK ? NULL : status_error(f, st);
}

/* (s, u, command, params, status, path) -> (obs, reward, fallen, command', path'):
 * uc_task_path_states; with vjp, (s, u, command, params, path, g_obs, g_reward, g_command,
 * g_path) -> (gs, gu, gc): uc_task_path_states_vjp */
static XLA_FFI_Error* path_states_call(XLA_FFI_CallFrame* f, int vjp)
{
  XLA_FFI_Error* err;
  if (prologue(f, vjp ? 9 : 6, vjp ? 3 : 5, &err)) return err;
  void **in = f->args.args, **out = f->rets.rets;
  const XLA_FFI_Buffer* ub = in[1];
  const int nu = ub->rank >= 1 ? (int)ub->dims[ub->rank - 1] : 0;
  const int64_t n = envs_of(f, UC_NS);
  ucTask t;
  const XLA_FFI_DataType F64 = XLA_FFI_DataType_F64, F32 = XLA_FFI_DataType_F32;
  const char* shapes = "unicycle: expected s (..., 12), u (..., nu), command (..., 2), params "
                       "(..., 37), status (...) or the cotangents, path (..., 6) with the same "
                       "envs, and the task and path attributes";
  if (n < 0 || path_task_of(f, nu, &t)) return wrong_shapes(f, shapes);
  const double* s = rows(in[0], n, UC_NS, F64);
  const double* u = rows(in[1], n, nu, F64);
  const double* c = rows(in[2], n, UC_TASK_NCMD, F64);
  const double* p = rows(in[3], n, UC_NPARAM, F64);
  const double* q = rows(in[vjp ? 4 : 5], n, UC_TASK_PATH_STATE, F64);
  const int32_t* st = vjp ? NULL : rows(in[4], n, 0, XLA_FFI_DataType_S32);
  const float* go = vjp ? rows(in[5], n, t.nobs, F32) : NULL;
  const double* gr = vjp ? rows(in[6], n, 0, F64) : NULL;
  const double* gc = vjp ? rows(in[7], n, UC_TASK_NCMD, F64) : NULL;
  const double* gq = vjp ? rows(in[8], n, UC_TASK_PATH_STATE, F64) : NULL;
  if (!s || !u || !c || !p || !q || (vjp ? !go || !gr || !gc || !gq : !st))
    return wrong_shapes(f, shapes);
  void* r0 = rows(out[0], n, vjp ? UC_NS : t.nobs, vjp ? F64 : F32);
  double* r1 = rows(out[1], n, vjp ? nu : 0, F64);
  void* r2 = rows(out[2], n, vjp ? UC_TASK_NCMD : 0, vjp ? F64 : XLA_FFI_DataType_S32);
  double* r3 = vjp ? NULL : rows(out[3], n, UC_TASK_NCMD, F64);
  double* r4 = vjp ? NULL : rows(out[4], n, UC_TASK_PATH_STATE, F64);
  if (!r0 || !r1 || !r2 || (!vjp && (!r3 || !r4))) return wrong_shapes(f, shapes);
  if (n == 0) return NULL;
  const ucPath** paths = malloc(sizeof *paths * (size_t)n);
  double* kmax = malloc(sizeof *kmax * (size_t)n);
  ucPath* own = malloc(sizeof *own * (size_t)n);
  int64_t* at = malloc(sizeof *at * (size_t)n);
  ucStatus status = paths && kmax && own && at ? UC_OK : UC_ERR_MEMORY;
  size_t bad = 0;
  pthread_mutex_lock(&path_lock);
  if (status == UC_OK)
    status = uc_path_cache_paths(&path_cache, (size_t)n, q, paths, kmax, own, at, &bad);
  if (status == UC_OK && vjp)
    uc_task_path_states_vjp(&t, (size_t)n, paths, kmax, s, u, nu, c, p, q, go, gr, gc, gq, r0,
                            r1, r2);
  else if (status == UC_OK)
    uc_task_path_states(&t, (size_t)n, paths, kmax, s, u, nu, c, p, st, q, r0, r1, r2, r3, r4);
  pthread_mutex_unlock(&path_lock);
  free(paths), free(kmax), free(own), free(at); /* own's circles and eights own nothing */
  if (status == UC_ERR_ARGUMENT)
    return ffi_error(f->api, XLA_FFI_Error_Code_INVALID_ARGUMENT,
                     "unicycle: path: expected each env's path parameters to be ones a reset "
                     "draws (kind 0, 1 or 2, a radius in (0, 1e6] m, a side of +-1)");
  return status == UC_OK ? NULL : status_error(f, status);
}

static XLA_FFI_Error* path_task_handler(XLA_FFI_CallFrame* f) { return path_states_call(f, 0); }
static XLA_FFI_Error* path_task_vjp_handler(XLA_FFI_CallFrame* f)
{
  return path_states_call(f, 1);
}

/* ---- RideCommands' schedule ---- */

/* (first (..., 2), draws (..., UC_TASK_SCHEDULE_DRAWS)) -> schedule (..., UC_TASK_SCHEDULE):
 * uc_task_schedules_of with the attribute "schedule", the UC_TASK_SCHEDULE_OPTIONS numbers */
static XLA_FFI_Error* schedule_handler(XLA_FFI_CallFrame* f)
{
  XLA_FFI_Error* err;
  if (prologue(f, 2, 1, &err)) return err;
  const XLA_FFI_Array* o = attr(f, "schedule", XLA_FFI_AttrType_ARRAY);
  const int64_t n = envs_of(f, UC_TASK_NCMD);
  const XLA_FFI_DataType F64 = XLA_FFI_DataType_F64;
  const double* first = rows(f->args.args[0], n, UC_TASK_NCMD, F64);
  const double* u = rows(f->args.args[1], n, UC_TASK_SCHEDULE_DRAWS, F64);
  double* s = rows(f->rets.rets[0], n, UC_TASK_SCHEDULE, F64);
  if (n < 0 || !first || !u || !s || !o || o->dtype != F64 || o->size != UC_TASK_SCHEDULE_OPTIONS)
    return wrong_shapes(f, "unicycle: expected float64 first commands (..., 2), draws (..., 145) "
                           "and the schedule attribute");
  if (uc_task_schedules_of(o->data, (size_t)n, first, u, s) != UC_OK)
    return wrong_shapes(f, "unicycle: the schedule attribute's options are out of range");
  return NULL;
}

/* (schedule (..., UC_TASK_SCHEDULE), time (...)) -> command (..., 2): uc_task_commands_at */
static XLA_FFI_Error* command_handler(XLA_FFI_CallFrame* f)
{
  XLA_FFI_Error* err;
  if (prologue(f, 2, 1, &err)) return err;
  const int64_t n = envs_of(f, UC_TASK_SCHEDULE);
  const XLA_FFI_DataType F64 = XLA_FFI_DataType_F64;
  const double* s = rows(f->args.args[0], n, UC_TASK_SCHEDULE, F64);
  const double* t = rows(f->args.args[1], n, 0, F64);
  double* c = rows(f->rets.rets[0], n, UC_TASK_NCMD, F64);
  if (n < 0 || !s || !t || !c)
    return wrong_shapes(f, "unicycle: expected float64 schedules (..., 120) and times (...)");
  uc_task_commands_at((size_t)n, s, t, c);
  return NULL;
}

/* the handlers XLA calls: a plain function of the frame each */
static XLA_FFI_Error* task_handler(XLA_FFI_CallFrame* f) { return task_states_call(f, 0); }
static XLA_FFI_Error* task_vjp_handler(XLA_FFI_CallFrame* f) { return task_states_call(f, 1); }
static XLA_FFI_Error* torques_handler(XLA_FFI_CallFrame* f) { return torques_call(f, 0); }
static XLA_FFI_Error* torques_vjp_handler(XLA_FFI_CallFrame* f) { return torques_call(f, 1); }

PyObject* ucp_jax_handlers(PyObject* self, PyObject* args)
{
  (void)self;
  (void)args;
  static const struct {
    const char* name;
    XLA_FFI_Error* (*fn)(XLA_FFI_CallFrame*);
  } table[] = {{"unicycle_step", step_handler},         {"unicycle_step_vjp", vjp_handler},
               {"unicycle_task", task_handler},         {"unicycle_task_vjp", task_vjp_handler},
               {"unicycle_torques", torques_handler},   {"unicycle_torques_vjp", torques_vjp_handler},
               {"unicycle_step_vjp_params", vjp_params_handler},
               {"unicycle_path_start", path_start_handler},
               {"unicycle_path_task", path_task_handler},
               {"unicycle_path_task_vjp", path_task_vjp_handler},
               {"unicycle_schedule", schedule_handler}, {"unicycle_command", command_handler}};
  PyObject* d = PyDict_New();
  for (size_t k = 0; d && k < sizeof table / sizeof table[0]; k++) {
    PyObject* c = PyCapsule_New((void*)(uintptr_t)table[k].fn, NULL, NULL);
    if (!c || PyDict_SetItemString(d, table[k].name, c)) Py_CLEAR(d);
    Py_XDECREF(c);
  }
  return d;
}
