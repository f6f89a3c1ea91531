/* path_cache.c -- the built paths behind the JAX path handlers (jax_ffi.c). A handler's
 * envs carry their paths as parameters (uc_task_path_states); a lane change's spline takes
 * 1-2 ms to build from them, hundreds of the env's steps, so each one built is kept, keyed
 * by its parameters' bits, and found again by the next calls (what it returns is what a
 * fresh build would be: the handlers stay functions of their operands). A circle or a
 * figure-eight owns nothing and is made on the spot. Past 4 n splines (n the largest batch
 * seen) the 2 n most recently used are kept and the others freed, at the start of a call,
 * never during one (a window's forward and reverse passes revisit a batch's paths, those of
 * the envs reset in it included). All of it under the caller's lock. */
#include "binding.h"

#include <stdint.h>

typedef struct {
  double q[UC_TASK_PATH_PARAMS];
  ucPath p;
  double kmax;
  unsigned long long used;
} cached;

static cached* ents;       /* count of room */
static size_t count, room;
static int64_t* slots;     /* open addressing into ents, -1 empty; nslots a power of 2 */
static size_t nslots;
static unsigned long long tick;
static size_t keep = 64;   /* the splines kept at an eviction */

static uint64_t hash_of(const double* q)
{
  const unsigned char* b = (const unsigned char*)q;
  uint64_t h = 1469598103934665603ULL; /* FNV-1a */
  for (size_t k = 0; k < sizeof(double) * UC_TASK_PATH_PARAMS; k++) h = (h ^ b[k]) * 1099511628211ULL;
  return h;
}

static int same(const double* a, const double* b)
{
  return !memcmp(a, b, sizeof(double) * UC_TASK_PATH_PARAMS);
}

static int reindex(size_t want)
{
  size_t ns = 64;
  while (ns < 2 * want) ns *= 2;
  int64_t* s = malloc(sizeof *s * ns);
  if (!s) return 0;
  for (size_t k = 0; k < ns; k++) s[k] = -1;
  for (size_t e = 0; e < count; e++) {
    size_t k = hash_of(ents[e].q) & (ns - 1);
    while (s[k] >= 0) k = (k + 1) & (ns - 1);
    s[k] = (int64_t)e;
  }
  free(slots);
  slots = s, nslots = ns;
  return 1;
}

static int newer(const void* a, const void* b)
{
  unsigned long long x = ((const cached*)a)->used, y = ((const cached*)b)->used;
  return x < y ? 1 : x > y ? -1 : 0;
}

/* the older entries freed: the `keep` most recently used stay */
static void evict(void)
{
  qsort(ents, count, sizeof *ents, newer);
  for (size_t e = keep; e < count; e++) uc_path_free(&ents[e].p);
  count = keep;
  if (!reindex(room)) { /* no memory for the index: start again from nothing */
    for (size_t e = 0; e < count; e++) uc_path_free(&ents[e].p);
    count = 0;
  }
}

/* the entry of spline parameters q, built and added if it is not there; -1 with *st */
static int64_t entry_of(const double* q, ucStatus* st)
{
  size_t k = hash_of(q) & (nslots - 1);
  for (; slots[k] >= 0; k = (k + 1) & (nslots - 1))
    if (same(ents[slots[k]].q, q)) return slots[k];
  if (count == room) {
    size_t r = room ? 2 * room : 256;
    cached* grown = realloc(ents, sizeof *grown * r);
    if (!grown) return *st = UC_ERR_MEMORY, -1;
    ents = grown, room = r;
    if (!reindex(room)) return *st = UC_ERR_MEMORY, -1;
    k = hash_of(q) & (nslots - 1);
    while (slots[k] >= 0) k = (k + 1) & (nslots - 1);
  }
  cached* c = &ents[count];
  *st = uc_task_path_build(q, &c->p, &c->kmax);
  if (*st != UC_OK) return -1;
  memcpy(c->q, q, sizeof c->q);
  slots[k] = (int64_t)count;
  return (int64_t)count++;
}

ucStatus ucp_paths_of(size_t n, const double* path, const ucPath** paths, double* kmax,
                      ucPath* own, int64_t* at, size_t* bad)
{
  if (2 * n > keep) keep = 2 * n;
  if (count > 2 * keep) evict();
  if (!slots && !reindex(256)) return UC_ERR_MEMORY;
  ++tick;
  for (size_t i = 0; i < n; i++) {
    const double* q = path + i * UC_TASK_PATH_STATE;
    ucStatus st = UC_OK;
    at[i] = -1;
    if (q[0] == 2.0) {
      at[i] = entry_of(q, &st);
      if (at[i] >= 0) ents[at[i]].used = tick;
    } else {
      st = uc_task_path_build(q, own + i, kmax + i);
    }
    if (st != UC_OK) return *bad = i, st;
  }
  /* the pointers once every entry is in (an insertion may move them) */
  for (size_t i = 0; i < n; i++) {
    paths[i] = at[i] >= 0 ? &ents[at[i]].p : own + i;
    if (at[i] >= 0) kmax[i] = ents[at[i]].kmax;
  }
  return UC_OK;
}

size_t ucp_paths_cached(void)
{
  return count;
}
