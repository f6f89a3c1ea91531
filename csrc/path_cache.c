/* path_cache.c -- ucPathCache: the paths uc_task_path_build makes, kept by their parameters'
 * bits. A lane change's spline takes 1-2 ms to build, hundreds of the env's steps, and a
 * caller whose envs carry their paths as parameters (unicycle.jax's Path env) would build
 * each again at every step; what the cache returns is what a fresh build would be, so the
 * caller stays a function of its parameters. */
#include "internal.h"

#include <stdlib.h>
#include <string.h>

struct ucPathCached {
  double q[UC_TASK_PATH_PARAMS];
  ucPath p;
  double kmax;
  unsigned long long used;
};
typedef struct ucPathCached cached;

enum { KEEP_MIN = 64 }; /* the splines an eviction keeps at least (2 n for n > 32 envs) */

void uc_path_cache_init(ucPathCache* c)
{
  memset(c, 0, sizeof *c);
}

void uc_path_cache_free(ucPathCache* c)
{
  for (size_t e = 0; e < c->count; e++) uc_path_free(&c->ents[e].p);
  free(c->ents);
  free(c->slots);
  uc_path_cache_init(c);
}

size_t uc_path_cache_count(const ucPathCache* c)
{
  return c->count;
}

static uint64_t hash_of(const double* q)
{
  const unsigned char* b = (const unsigned char*)q;
  uint64_t h = 1469598103934665603ULL; /* FNV-1a */
  for (size_t k = 0; k < sizeof(double) * UC_TASK_PATH_PARAMS; k++)
    h = (h ^ b[k]) * 1099511628211ULL;
  return h;
}

/* bits, not values: -0.0 and 0.0 may build different paths, and NaN never equals itself */
static int same(const double* a, const double* b)
{
  return !memcmp(a, b, sizeof(double) * UC_TASK_PATH_PARAMS);
}

static int reindex(ucPathCache* c, size_t want)
{
  size_t ns = 64;
  while (ns < 2 * want) ns *= 2;
  int64_t* s = malloc(sizeof *s * ns);
  if (!s) return 0;
  for (size_t k = 0; k < ns; k++) s[k] = -1;
  for (size_t e = 0; e < c->count; e++) {
    size_t k = hash_of(c->ents[e].q) & (ns - 1);
    while (s[k] >= 0) k = (k + 1) & (ns - 1);
    s[k] = (int64_t)e;
  }
  free(c->slots);
  c->slots = s, c->nslots = ns;
  return 1;
}

static int newer(const void* a, const void* b)
{
  unsigned long long x = ((const cached*)a)->used, y = ((const cached*)b)->used;
  return x < y ? 1 : x > y ? -1 : 0;
}

static void evict(ucPathCache* c)
{
  qsort(c->ents, c->count, sizeof *c->ents, newer);
  for (size_t e = c->keep; e < c->count; e++) uc_path_free(&c->ents[e].p);
  c->count = c->keep;
  if (!reindex(c, c->room)) { /* no memory for the index: start again from nothing */
    for (size_t e = 0; e < c->count; e++) uc_path_free(&c->ents[e].p);
    c->count = 0;
  }
}

/* the entry of parameters q, built and added if it is not there; -1 with *st */
static int64_t entry_of(ucPathCache* c, const double* q, ucStatus* st)
{
  size_t k = hash_of(q) & (c->nslots - 1);
  for (; c->slots[k] >= 0; k = (k + 1) & (c->nslots - 1))
    if (same(c->ents[c->slots[k]].q, q)) return c->slots[k];
  if (c->count == c->room) {
    size_t r = c->room ? 2 * c->room : 256;
    cached* grown = realloc(c->ents, sizeof *grown * r);
    if (!grown) return *st = UC_ERR_MEMORY, -1;
    c->ents = grown, c->room = r;
    if (!reindex(c, c->room)) return *st = UC_ERR_MEMORY, -1;
    k = hash_of(q) & (c->nslots - 1);
    while (c->slots[k] >= 0) k = (k + 1) & (c->nslots - 1);
  }
  cached* e = &c->ents[c->count];
  *st = uc_task_path_build(q, &e->p, &e->kmax);
  if (*st != UC_OK) return -1;
  memcpy(e->q, q, sizeof e->q);
  c->slots[k] = (int64_t)c->count;
  return (int64_t)c->count++;
}

ucStatus uc_path_cache_paths(ucPathCache* c, size_t n, const double* path, const ucPath** paths,
                             double* kmax, ucPath* own, int64_t* at, size_t* bad)
{
  /* evicted at the start of a call, never during one: every path of a batch stays valid
   * until the next call (a window's forward and reverse passes revisit a batch's paths,
   * those of the envs reset in it included) */
  const size_t keep = 2 * n > KEEP_MIN ? 2 * n : KEEP_MIN;
  if (keep > c->keep) c->keep = keep;
  if (c->count > 2 * c->keep) evict(c);
  if (!c->slots && !reindex(c, 256)) return UC_ERR_MEMORY;
  ++c->tick;
  for (size_t i = 0; i < n; i++) {
    const double* q = path + i * UC_TASK_PATH_STATE;
    ucStatus st = UC_OK;
    at[i] = -1;
    if (q[0] == 2.0) {
      at[i] = entry_of(c, q, &st);
      if (at[i] >= 0) c->ents[at[i]].used = c->tick;
    } else {
      st = uc_task_path_build(q, own + i, kmax + i);
    }
    if (st != UC_OK) return *bad = i, st;
  }
  /* the pointers once every entry is in (an insertion may move them) */
  for (size_t i = 0; i < n; i++) {
    paths[i] = at[i] >= 0 ? &c->ents[at[i]].p : own + i;
    if (at[i] >= 0) kmax[i] = c->ents[at[i]].kmax;
  }
  return UC_OK;
}
