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

/* an operand's dtype and last dimension: a number, NU (the call's torques), NOBS (its task's
 * observation) or ONE (none: one element per env) */
enum { ONE = 0, NU = -1, NOBS = -2, MAXOPS = 12 };
typedef struct {
  XLA_FFI_DataType dt;
  int cols;
} operand;
#define F64(cols) {XLA_FFI_DataType_F64, cols}
#define F32(cols) {XLA_FFI_DataType_F32, cols}
#define S32(cols) {XLA_FFI_DataType_S32, cols}
#define U32(cols) {XLA_FFI_DataType_U32, cols}
/* a handler's operands: its nargs arguments, then its nrets results */
typedef struct {
  int nargs, nrets;
  operand op[MAXOPS];
  const char* shapes; /* the error for operands that are not these */
} signature;
/* a call's operands */
typedef struct {
  int64_t n;       /* the envs: those of its first operand */
  int nu, nobs;    /* what NU and NOBS stand for */
  void* o[MAXOPS]; /* the data: the arguments, then the results */
  XLA_FFI_Error* err;
} call;

/* the checks every handler makes: the call frame, the stage, the operand counts and
 * kinds; 1 and *err set (NULL for the metadata query) when the call is not to run */
static int prologue(XLA_FFI_CallFrame* f, const signature* sig, call* c)
{
  c->err = NULL;
  if (f->extension_start && f->extension_start->type == XLA_FFI_Extension_Metadata)
    return c->err = metadata(f), 1;
  const int nargs = sig->nargs, nrets = sig->nrets;
  const char* why = NULL;
  if (f->struct_size < XLA_FFI_CallFrame_STRUCT_SIZE) why = "unicycle: an older XLA call frame";
  else if (f->stage != XLA_FFI_ExecutionStage_EXECUTE) why = "unicycle: not the execute stage";
  else if (f->args.size != nargs || f->rets.size != nrets) why = "unicycle: wrong argument count";
  for (int i = 0; !why && i < nargs; i++)
    if (f->args.types[i] != XLA_FFI_ArgType_BUFFER) why = "unicycle: an argument is not a buffer";
  for (int i = 0; !why && i < nrets; i++)
    if (f->rets.types[i] != XLA_FFI_RetType_BUFFER) why = "unicycle: a result is not a buffer";
  if (why) c->err = ffi_error(f->api, XLA_FFI_Error_Code_INVALID_ARGUMENT, why);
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

/* the envs of buffer p as (..., cols), the product of its leading dimensions (cols 0: of
 * all, one element per env); -1 if its last dimension is not cols */
static int64_t envs(const void* p, int64_t cols)
{
  const XLA_FFI_Buffer* b = p;
  if (cols && (b->rank < 1 || b->dims[b->rank - 1] != cols)) return -1;
  int64_t m = 1;
  for (int64_t k = 0; k < b->rank - (cols ? 1 : 0); k++) m *= b->dims[k];
  return m;
}

/* the last dimension of buffer p (0 for a scalar): a task call's torques */
static int last_dim(const void* p)
{
  const XLA_FFI_Buffer* b = p;
  return b->rank >= 1 ? (int)b->dims[b->rank - 1] : 0;
}

static XLA_FFI_Error* wrong_shapes(XLA_FFI_CallFrame* f, const char* what)
{
  return ffi_error(f->api, XLA_FFI_Error_Code_INVALID_ARGUMENT, what);
}

/* c's envs and the data of its operands, each of sig's dtype and last dimension for those
 * envs; 1 with c->err (sig's shapes) unless */
static int operands(XLA_FFI_CallFrame* f, const signature* sig, call* c)
{
  for (int i = 0; i < sig->nargs + sig->nrets; i++) {
    const XLA_FFI_Buffer* b = i < sig->nargs ? f->args.args[i] : f->rets.rets[i - sig->nargs];
    const int k = sig->op[i].cols, cols = k == NU ? c->nu : k == NOBS ? c->nobs : k;
    if (i == 0) c->n = envs(b, cols);
    if (c->n < 0 || b->dtype != sig->op[i].dt || envs(b, cols) != c->n || !b->data)
      return c->err = wrong_shapes(f, sig->shapes), 1;
    c->o[i] = b->data;
  }
  return 0;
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
#define DIFF_SHAPES "unicycle: expected float64 s (..., 12), u (..., nu), params (..., 37) and g " \
                    "(..., 12) with the same envs"
  static const signature sigs[3] = {
      {3, 2, {F64(UC_NS), F64(NU), F64(UC_NPARAM), F64(UC_NS), S32(ONE)}, DIFF_SHAPES},
      {4, 2, {F64(UC_NS), F64(NU), F64(UC_NPARAM), F64(UC_NS), F64(UC_NS), F64(NU)}, DIFF_SHAPES},
      {4, 3, {F64(UC_NS), F64(NU), F64(UC_NPARAM), F64(UC_NS), F64(UC_NS), F64(NU),
              F64(UC_NPARAM)}, DIFF_SHAPES}};
  call c = {0};
  if (prologue(f, &sigs[vjp], &c)) return c.err;
  int act, substeps, threads;
  double dt;
  if (attr_int(f, "actuation", &act) || attr_int(f, "substeps", &substeps) ||
      attr_int(f, "threads", &threads) || attr_double(f, "dt", &dt) ||
      !uc_actuation_size((ucActuation)act))
    return wrong_shapes(f, "unicycle: expected the attributes actuation, dt, substeps, threads");
  const int nu = c.nu = uc_actuation_size((ucActuation)act);
  if (operands(f, &sigs[vjp], &c)) return c.err;
  const int64_t n = c.n;
  const double *s = c.o[0], *u = c.o[1], *g = vjp ? c.o[3] : NULL;
  const ucParams* p = c.o[2];
  double *out = c.o[vjp ? 4 : 3], *gu = vjp ? c.o[5] : NULL, *gp = vjp == 2 ? c.o[6] : NULL;
  int32_t* status = vjp ? NULL : c.o[4];
  if (n == 0) return NULL;
  int32_t* vjp_status = vjp ? malloc(sizeof(int32_t) * (size_t)n) : NULL;
  if (vjp && !vjp_status) return status_error(f, UC_ERR_MEMORY);
  if (vjp) status = vjp_status;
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
      st = vjp ? uc_batch_step_diff_vjp_params(&w->b, s, u, g, out, gu, gp, status)
               : uc_batch_step_diff(&w->b, s, u, out, status);
    w->b.interrupt = NULL;
    if (st == UC_ERR_INTERRUPTED) atomic_store(&stopped_for, atomic_load(&sigints));
  }
  /* a failed step's rows are the core's (unicycle.h, uc_batch_step_diff_vjp); refused
   * parameters are the handler's: the step's status and a NaN row, or zero gradient rows */
  for (int64_t i = 0; st == UC_OK && i < n; i++) {
    int32_t ps = w->param_status[i];
    if (ps == UC_OK) continue;
    if (!vjp) status[i] = ps;
    for (int k = 0; k < UC_NS; k++) out[i * UC_NS + k] = vjp ? 0.0 : NAN;
    for (int k = 0; vjp && k < nu; k++) gu[i * nu + k] = 0.0;
    for (int k = 0; gp && k < UC_NPARAM; k++) gp[i * UC_NPARAM + k] = 0.0;
  }
  pthread_mutex_unlock(&ffi_lock);
  free(vjp_status);
  return st == UC_OK ? NULL : status_error(f, st);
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

/* the opening of a task call: the frame checked, the torques c->nu (the last dimension of
 * operand nu_arg), the task and the operands (NOBS the task's); 1 with c->err when the
 * call is not to run */
static int task_call(XLA_FFI_CallFrame* f, const signature* sig, int nu_arg, ucTask* t, call* c)
{
  if (prologue(f, sig, c)) return 1;
  c->nu = last_dim(f->args.args[nu_arg]);
  if (task_of(f, c->nu, t))
    return c->err = wrong_shapes(f, "unicycle: expected operands (..., k) of the same envs and "
                                    "the task attribute"), 1;
  c->nobs = t->nobs;
  return operands(f, sig, c);
}

/* (s, u, command, params, status) -> (obs float32, reward, fallen int32): uc_task_states;
 * with vjp, (s, u, command, params, g_obs float32, g_reward) -> (gs, gu):
 * uc_task_states_vjp */
static XLA_FFI_Error* task_states_call(XLA_FFI_CallFrame* f, int vjp)
{
  static const signature sigs[2] = {
      {5, 3, {F64(UC_NS), F64(NU), F64(UC_TASK_NCMD), F64(UC_NPARAM), S32(ONE), F32(NOBS),
              F64(ONE), S32(ONE)},
       "unicycle: expected s (..., 12), u (..., nu), command (..., 2), params (..., 37), "
       "status (...) with the same envs"},
      {6, 2, {F64(UC_NS), F64(NU), F64(UC_TASK_NCMD), F64(UC_NPARAM), F32(NOBS), F64(ONE),
              F64(UC_NS), F64(NU)},
       "unicycle: expected s (..., 12), u (..., nu), command (..., 2), params (..., 37), "
       "g_obs (..., nobs), g_reward (...)"}};
  call c = {0};
  ucTask t;
  if (task_call(f, &sigs[vjp], 1, &t, &c)) return c.err;
  void** o = c.o;
  const size_t n = (size_t)c.n;
  if (vjp) uc_task_states_vjp(&t, n, o[0], o[1], c.nu, o[2], o[3], o[4], o[5], o[6], o[7]);
  else uc_task_states(&t, n, o[0], o[1], c.nu, o[2], o[3], o[4], o[5], o[6], o[7]);
  return NULL;
}

/* action (..., nu) -> torques (..., nu): uc_task_torques_n (NaN rows for actions that are
 * not finite); with vjp, (action, gu) -> ga: uc_task_torques_vjp_n */
static XLA_FFI_Error* torques_call(XLA_FFI_CallFrame* f, int vjp)
{
#define TORQUE_SHAPES "unicycle: expected float64 actions (and cotangents) (..., nu)"
  static const signature sigs[2] = {{1, 1, {F64(NU), F64(NU)}, TORQUE_SHAPES},
                                    {2, 1, {F64(NU), F64(NU), F64(NU)}, TORQUE_SHAPES}};
  call c = {0};
  ucTask t;
  if (task_call(f, &sigs[vjp], 0, &t, &c)) return c.err;
  if (vjp) uc_task_torques_vjp_n(&t, (size_t)c.n, c.nu, c.o[0], c.o[1], c.o[2]);
  else uc_task_torques_n(&t, (size_t)c.n, c.nu, c.o[0], c.o[1]);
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
  static const signature sig = {
      4, 3, {F64(UC_NS), F64(UC_NPARAM), F64(UC_TASK_PATH_DRAWS), U32(UC_TASK_PATH_BITS),
             F32(UC_TASK_NOBS_PATH), F64(UC_TASK_NCMD), F64(UC_TASK_PATH_STATE)},
      "unicycle: expected s (..., 12), params (..., 37), uniforms (..., 5), bits uint32 "
      "(..., 2) and the task and path attributes"};
  call c = {0};
  ucTask t;
  if (prologue(f, &sig, &c) || operands(f, &sig, &c)) return c.err;
  if (path_task_of(f, 1, &t)) return wrong_shapes(f, sig.shapes);
  void** o = c.o;
  ucStatus st = uc_task_path_start(&t, (size_t)c.n, o[0], o[1], o[2], o[3], o[4], o[5], o[6]);
  return st == UC_OK ? NULL : status_error(f, st);
}

/* (s, u, command, params, status, path) -> (obs, reward, fallen, command', path'):
 * uc_task_path_states; with vjp, (s, u, command, params, path, g_obs, g_reward, g_command,
 * g_path) -> (gs, gu, gc): uc_task_path_states_vjp */
static XLA_FFI_Error* path_call(XLA_FFI_CallFrame* f, int vjp)
{
#define PATH_SHAPES "unicycle: expected s (..., 12), u (..., nu), command (..., 2), params " \
                    "(..., 37), status (...) or the cotangents, path (..., 6) with the same " \
                    "envs, and the task and path attributes"
  static const signature sigs[2] = {
      {6, 5, {F64(UC_NS), F64(NU), F64(UC_TASK_NCMD), F64(UC_NPARAM), S32(ONE),
              F64(UC_TASK_PATH_STATE), F32(NOBS), F64(ONE), S32(ONE), F64(UC_TASK_NCMD),
              F64(UC_TASK_PATH_STATE)}, PATH_SHAPES},
      {9, 3, {F64(UC_NS), F64(NU), F64(UC_TASK_NCMD), F64(UC_NPARAM), F64(UC_TASK_PATH_STATE),
              F32(NOBS), F64(ONE), F64(UC_TASK_NCMD), F64(UC_TASK_PATH_STATE), F64(UC_NS),
              F64(NU), F64(UC_TASK_NCMD)}, PATH_SHAPES}};
  call c = {0};
  ucTask t;
  if (prologue(f, &sigs[vjp], &c)) return c.err;
  c.nu = last_dim(f->args.args[1]);
  if (path_task_of(f, c.nu, &t)) return wrong_shapes(f, sigs[vjp].shapes);
  c.nobs = t.nobs;
  if (operands(f, &sigs[vjp], &c)) return c.err;
  const int64_t n = c.n;
  void** o = c.o;
  const double* q = o[vjp ? 4 : 5];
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
    uc_task_path_states_vjp(&t, (size_t)n, paths, kmax, o[0], o[1], c.nu, o[2], o[3], q, o[5],
                            o[6], o[7], o[8], o[9], o[10], o[11]);
  else if (status == UC_OK)
    uc_task_path_states(&t, (size_t)n, paths, kmax, o[0], o[1], c.nu, o[2], o[3], o[4], q, o[6],
                        o[7], o[8], o[9], o[10]);
  pthread_mutex_unlock(&path_lock);
  free(paths), free(kmax), free(own), free(at); /* own's circles and eights own nothing */
  if (status == UC_ERR_ARGUMENT)
    return ffi_error(f->api, XLA_FFI_Error_Code_INVALID_ARGUMENT,
                     "unicycle: path: expected each env's path parameters to be ones a reset "
                     "draws (kind 0, 1 or 2, a radius in (0, 1e6] m, a side of +-1)");
  return status == UC_OK ? NULL : status_error(f, status);
}

/* ---- RideCommands' schedule ---- */

/* (first (..., 2), draws (..., UC_TASK_SCHEDULE_DRAWS)) -> schedule (..., UC_TASK_SCHEDULE):
 * uc_task_schedules_of with the attribute "schedule", the UC_TASK_SCHEDULE_OPTIONS numbers */
static XLA_FFI_Error* schedule_handler(XLA_FFI_CallFrame* f)
{
  static const signature sig = {
      2, 1, {F64(UC_TASK_NCMD), F64(UC_TASK_SCHEDULE_DRAWS), F64(UC_TASK_SCHEDULE)},
      "unicycle: expected float64 first commands (..., 2), draws (..., 145) and the schedule "
      "attribute"};
  call c = {0};
  if (prologue(f, &sig, &c) || operands(f, &sig, &c)) return c.err;
  const XLA_FFI_Array* a = attr(f, "schedule", XLA_FFI_AttrType_ARRAY);
  if (!a || a->dtype != XLA_FFI_DataType_F64 || a->size != UC_TASK_SCHEDULE_OPTIONS)
    return wrong_shapes(f, sig.shapes);
  if (uc_task_schedules_of(a->data, (size_t)c.n, c.o[0], c.o[1], c.o[2]) != UC_OK)
    return wrong_shapes(f, "unicycle: the schedule attribute's options are out of range");
  return NULL;
}

/* (schedule (..., UC_TASK_SCHEDULE), time (...)) -> command (..., 2): uc_task_commands_at */
static XLA_FFI_Error* command_handler(XLA_FFI_CallFrame* f)
{
  static const signature sig = {2, 1, {F64(UC_TASK_SCHEDULE), F64(ONE), F64(UC_TASK_NCMD)},
                                "unicycle: expected float64 schedules (..., 120) and times (...)"};
  call c = {0};
  if (prologue(f, &sig, &c) || operands(f, &sig, &c)) return c.err;
  uc_task_commands_at((size_t)c.n, c.o[0], c.o[1], c.o[2]);
  return NULL;
}

/* the handlers XLA calls: a plain function of the frame each */
static XLA_FFI_Error* step_handler(XLA_FFI_CallFrame* f) { return diff_call(f, 0); }
static XLA_FFI_Error* vjp_handler(XLA_FFI_CallFrame* f) { return diff_call(f, 1); }
static XLA_FFI_Error* vjp_params_handler(XLA_FFI_CallFrame* f) { return diff_call(f, 2); }
static XLA_FFI_Error* task_handler(XLA_FFI_CallFrame* f) { return task_states_call(f, 0); }
static XLA_FFI_Error* task_vjp_handler(XLA_FFI_CallFrame* f) { return task_states_call(f, 1); }
static XLA_FFI_Error* torques_handler(XLA_FFI_CallFrame* f) { return torques_call(f, 0); }
static XLA_FFI_Error* torques_vjp_handler(XLA_FFI_CallFrame* f) { return torques_call(f, 1); }
static XLA_FFI_Error* path_task_handler(XLA_FFI_CallFrame* f) { return path_call(f, 0); }
static XLA_FFI_Error* path_task_vjp_handler(XLA_FFI_CallFrame* f) { return path_call(f, 1); }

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
