/* pool.c -- persistent worker threads for the batch step.
 *
 * Creating threads on every step costs tens of microseconds, as much as
 * stepping a few dozen envs; these workers are created once and woken by a
 * generation counter. A forked child has none of its parent's threads, so a
 * pool used in another process than its creator's is abandoned, not used. */
#define _POSIX_C_SOURCE 200809L
#include "internal.h"

#include <errno.h>
#include <pthread.h>
#include <stdlib.h>
#include <time.h>
#include <unistd.h>

/* one per thread: its address tells the calling thread of a long call from its workers */
static _Thread_local char thread_marker;

static long long now_ns(void)
{
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (long long)t.tv_sec * 1000000000LL + t.tv_nsec;
}

uciStop* uci_stop_begin(uciStop* mem, const ucInterrupt* in)
{
  mem->in = in && in->poll ? in : NULL;
  mem->stop = 0;
  mem->caller = &thread_marker;
  mem->next_ns = mem->in ? now_ns() + UC_INTERRUPT_PERIOD_MS * 1000000LL : 0;
  return mem;
}

int uci_stopped(uciStop* s)
{
  if (!s || !s->in) return 0;
  if (s->stop) return 1;
  if (s->caller != &thread_marker) return 0; /* a worker: the caller polls */
  long long t = now_ns();
  if (t < s->next_ns) return 0;
  s->next_ns = t + UC_INTERRUPT_PERIOD_MS * 1000000LL;
  if (s->in->poll(s->in->ctx)) s->stop = 1;
  return s->stop;
}

typedef struct {
  ucPool* pool;
  int id;
} seat;

struct ucPool {
  pthread_mutex_t mu;
  pthread_cond_t go, done;
  unsigned long gen; /* bumped once per run: a worker runs each generation once */
  int active;        /* workers 0..active-1 take part in this run (0 is the caller) */
  int pending;       /* of those, helpers still running */
  int quit;
  void (*fn)(void*, int);
  void* arg;
  pid_t pid;
  int helpers;
  pthread_t tid[UC_BATCH_MAX_THREADS];
  seat seats[UC_BATCH_MAX_THREADS];
};

static void* work(void* a)
{
  const seat* s = a;
  ucPool* p = s->pool;
  /* runs begin only after every worker exists, from generation 0; a worker
   * that starts late must still see the first run as new */
  unsigned long seen = 0;
  pthread_mutex_lock(&p->mu);
  for (;;) {
    while (p->gen == seen && !p->quit) pthread_cond_wait(&p->go, &p->mu);
    if (p->quit) break;
    seen = p->gen;
    if (s->id < p->active) {
      void (*fn)(void*, int) = p->fn;
      void* arg = p->arg;
      pthread_mutex_unlock(&p->mu);
      fn(arg, s->id);
      pthread_mutex_lock(&p->mu);
      if (--p->pending == 0) pthread_cond_signal(&p->done);
    }
  }
  pthread_mutex_unlock(&p->mu);
  return NULL;
}

static void stop(ucPool* p, int started)
{
  pthread_mutex_lock(&p->mu);
  p->quit = 1;
  pthread_cond_broadcast(&p->go);
  pthread_mutex_unlock(&p->mu);
  for (int i = 0; i < started; i++) pthread_join(p->tid[i], NULL);
  pthread_cond_destroy(&p->go);
  pthread_cond_destroy(&p->done);
  pthread_mutex_destroy(&p->mu);
  free(p);
}

ucPool* uci_pool_new(int workers)
{
  if (workers < 2 || workers > UC_BATCH_MAX_THREADS) return NULL;
  ucPool* p = calloc(1, sizeof *p);
  if (!p) return NULL;
  if (pthread_mutex_init(&p->mu, NULL)) {
    free(p);
    return NULL;
  }
  pthread_cond_init(&p->go, NULL);
  pthread_cond_init(&p->done, NULL);
  p->pid = getpid();
  p->helpers = workers - 1;
  for (int i = 0; i < p->helpers; i++) {
    p->seats[i] = (seat){p, i + 1};
    if (pthread_create(&p->tid[i], NULL, work, &p->seats[i])) {
      stop(p, i);
      return NULL;
    }
  }
  return p;
}

int uci_pool_usable(const ucPool* p)
{
  return p && p->pid == getpid();
}

void uci_pool_run(ucPool* p, int active, void (*fn)(void*, int), void* arg, uciStop* stop)
{
  if (active > p->helpers + 1) active = p->helpers + 1;
  pthread_mutex_lock(&p->mu);
  p->fn = fn;
  p->arg = arg;
  p->active = active;
  p->pending = active - 1;
  p->gen++;
  pthread_cond_broadcast(&p->go);
  pthread_mutex_unlock(&p->mu);
  fn(arg, 0);
  pthread_mutex_lock(&p->mu);
  if (stop && stop->in) {
    /* the caller waits in slices, polling, so that an interruption reaches the
     * helpers (which read the flag between their chunks) while they run */
    while (p->pending > 0) {
      struct timespec until;
      clock_gettime(CLOCK_REALTIME, &until);
      long long ns = until.tv_nsec + UC_INTERRUPT_PERIOD_MS * 1000000LL;
      until.tv_sec += (time_t)(ns / 1000000000LL), until.tv_nsec = (long)(ns % 1000000000LL);
      if (pthread_cond_timedwait(&p->done, &p->mu, &until) == ETIMEDOUT && p->pending > 0) {
        pthread_mutex_unlock(&p->mu);
        uci_stopped(stop);
        pthread_mutex_lock(&p->mu);
      }
    }
  } else {
    while (p->pending > 0) pthread_cond_wait(&p->done, &p->mu);
  }
  pthread_mutex_unlock(&p->mu);
}

void uci_pool_free(ucPool* p)
{
  /* in a forked child the threads are gone: leave the memory, join nothing */
  if (p && uci_pool_usable(p)) stop(p, p->helpers);
}
