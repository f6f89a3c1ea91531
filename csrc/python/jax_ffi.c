/* jax_ffi.c -- the XLA FFI handlers behind unicycle.jax (docs/gradients.md):
 * "unicycle_step" and "unicycle_step_vjp", typed-FFI handlers in plain C on
 * the vendored C API header (vendor/xla/LICENSE, vendor/xla/README.md), so
 * the extension carries them whether or not jax is installed; unicycle/jax.py
 * registers them (jax.ffi.register_ffi_target of _core.jax_handlers()'s
 * capsules). XLA calls them on its own threads, without the GIL: they touch
 * no Python object. Each call names its workspace, a unicycle.Batch that
 * unicycle/jax.py keeps alive for the life of the process, by its address
 * (the u64 attribute "batch"); one lock serializes the calls, as two on one
 * batch would race. */
#include "binding.h"

#include <pthread.h>
#include <string.h>

#include "vendor/xla/ffi/api/c_api.h"

static pthread_mutex_t ffi_lock = PTHREAD_MUTEX_INITIALIZER;

static int all_finite(const double* x, int n)
{
  for (int i = 0; i < n; i++)
    if (!isfinite(x[i])) return 0;
  return 1;
}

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

/* a float64 buffer of shape (n, cols) */
static const double* buffer(void* p, int64_t n, int64_t cols, XLA_FFI_DataType dt)
{
  const XLA_FFI_Buffer* b = p;
  if (b->dtype != dt || b->rank != (cols ? 2 : 1) || b->dims[0] != n || (cols && b->dims[1] != cols))
    return NULL;
  return b->data;
}

/* the checks common to both: the call frame, the stage, the batch attribute;
 * NULL and *err set on failure, NULL and *err NULL for the metadata query */
static ucBatch* prologue(XLA_FFI_CallFrame* f, int nargs, int nrets, XLA_FFI_Error** err)
{
  *err = NULL;
  if (f->extension_start && f->extension_start->type == XLA_FFI_Extension_Metadata)
    return *err = metadata(f), NULL;
  const char* why = NULL;
  if (f->struct_size < XLA_FFI_CallFrame_STRUCT_SIZE) why = "unicycle: an older XLA call frame";
  else if (f->stage != XLA_FFI_ExecutionStage_EXECUTE) why = "unicycle: not the execute stage";
  else if (f->args.size != nargs || f->rets.size != nrets) why = "unicycle: wrong argument count";
  ucBatch* b = NULL;
  for (int64_t i = 0; !why && i < f->attrs.size; i++) {
    const XLA_FFI_ByteSpan* name = f->attrs.names[i];
    if (name->len == 5 && !memcmp(name->ptr, "batch", 5) &&
        f->attrs.types[i] == XLA_FFI_AttrType_SCALAR) {
      const XLA_FFI_Scalar* s = f->attrs.attrs[i];
      if (s->dtype == XLA_FFI_DataType_U64) b = (ucBatch*)(uintptr_t)(*(const uint64_t*)s->value);
    }
  }
  if (!why && (!b || !b->x)) why = "unicycle: no batch attribute";
  for (int i = 0; !why && i < nargs; i++)
    if (f->args.types[i] != XLA_FFI_ArgType_BUFFER) why = "unicycle: an argument is not a buffer";
  for (int i = 0; !why && i < nrets; i++)
    if (f->rets.types[i] != XLA_FFI_RetType_BUFFER) why = "unicycle: a result is not a buffer";
  if (why) *err = ffi_error(f->api, XLA_FFI_Error_Code_INVALID_ARGUMENT, why);
  return why ? NULL : b;
}

static XLA_FFI_Error* wrong_shapes(XLA_FFI_CallFrame* f)
{
  return ffi_error(f->api, XLA_FFI_Error_Code_INVALID_ARGUMENT,
                   "unicycle: expected float64 s (n, 12), u (n, nu) for the batch's n and nu");
}

/* (s (n, 12), u (n, nu)) -> (s_next (n, 12), status (n,) int32) */
static XLA_FFI_Error* step_handler(XLA_FFI_CallFrame* f)
{
  XLA_FFI_Error* err;
  ucBatch* b = prologue(f, 2, 2, &err);
  if (!b) return err;
  int64_t n = (int64_t)b->n;
  const double* s = buffer(f->args.args[0], n, UC_NS, XLA_FFI_DataType_F64);
  const double* u = buffer(f->args.args[1], n, b->nu, XLA_FFI_DataType_F64);
  double* sn = (double*)buffer(f->rets.rets[0], n, UC_NS, XLA_FFI_DataType_F64);
  int32_t* st = (int32_t*)buffer(f->rets.rets[1], n, 0, XLA_FFI_DataType_S32);
  if (!s || !u || !sn || !st) return wrong_shapes(f);
  pthread_mutex_lock(&ffi_lock);
  ucStatus r = uc_batch_step_diff(b, s, u, sn, st);
  pthread_mutex_unlock(&ffi_lock);
  return r == UC_OK ? NULL
                    : ffi_error(f->api, XLA_FFI_Error_Code_INTERNAL, "unicycle: the step failed");
}

/* (s, u, g (n, 12)) -> (gs (n, 12), gu (n, nu)); an env whose step fails gets
 * zero rows, NaN ones when its cotangent is not finite (unicycle/_diffstep.py) */
static XLA_FFI_Error* vjp_handler(XLA_FFI_CallFrame* f)
{
  XLA_FFI_Error* err;
  ucBatch* b = prologue(f, 3, 2, &err);
  if (!b) return err;
  int64_t n = (int64_t)b->n, nu = b->nu;
  const double* s = buffer(f->args.args[0], n, UC_NS, XLA_FFI_DataType_F64);
  const double* u = buffer(f->args.args[1], n, nu, XLA_FFI_DataType_F64);
  const double* g = buffer(f->args.args[2], n, UC_NS, XLA_FFI_DataType_F64);
  double* gs = (double*)buffer(f->rets.rets[0], n, UC_NS, XLA_FFI_DataType_F64);
  double* gu = (double*)buffer(f->rets.rets[1], n, nu, XLA_FFI_DataType_F64);
  if (!s || !u || !g || !gs || !gu) return wrong_shapes(f);
  int32_t* st = malloc(sizeof(int32_t) * (size_t)n);
  if (!st) return ffi_error(f->api, XLA_FFI_Error_Code_RESOURCE_EXHAUSTED, "unicycle: memory");
  pthread_mutex_lock(&ffi_lock);
  ucStatus r = uc_batch_step_diff_vjp(b, s, u, g, gs, gu, st);
  pthread_mutex_unlock(&ffi_lock);
  for (int64_t i = 0; r == UC_OK && i < n; i++) {
    if (st[i] == UC_OK) continue;
    double fill = all_finite(g + i * UC_NS, UC_NS) ? 0.0 : NAN;
    for (int k = 0; k < UC_NS; k++) gs[i * UC_NS + k] = fill;
    for (int k = 0; k < nu; k++) gu[i * nu + k] = fill;
  }
  free(st);
  return r == UC_OK ? NULL
                    : ffi_error(f->api, XLA_FFI_Error_Code_INTERNAL, "unicycle: the VJP failed");
}

PyObject* ucp_jax_handlers(PyObject* self, PyObject* args)
{
  (void)self;
  (void)args;
  PyObject* step = PyCapsule_New((void*)(uintptr_t)step_handler, NULL, NULL);
  PyObject* vjp = PyCapsule_New((void*)(uintptr_t)vjp_handler, NULL, NULL);
  PyObject* d = step && vjp ? Py_BuildValue("{sOsO}", "unicycle_step", step, "unicycle_step_vjp",
                                            vjp)
                            : NULL;
  Py_XDECREF(step);
  Py_XDECREF(vjp);
  return d;
}
