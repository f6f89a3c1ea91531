/* task_schedule.c -- RideCommands' command schedule: drawn at a reset from the env's stream
 * right after Ride's command, followed before every step. The draws and the command of a
 * time are NumPy's expressions in NumPy's order (tests/env_reference.py restates them), so
 * the schedule and the commands are the bits the env layer computed when it did this in
 * Python. The functional env (unicycle.jax's, through csrc/python/jax_ffi.c) draws its
 * uniforms from a JAX key and maps them here with the same draw: uc_task_schedules_of. */
#include "internal.h"

#include <math.h>
#include <string.h>

int uci_task_schedule_ok(const ucTask* t)
{
  /* every length drawn is finite and > 0 and 29 of them sum to a finite time, so the
   * start times increase */
  const double *s = t->segment, *r = t->ramp, *c = t->command_range;
  return s[0] > 0 && s[0] <= s[1] && s[1] <= UC_TASK_MAX_SEGMENT && r[0] >= 0 && r[0] <= r[1] &&
         isfinite(r[1]) && t->ramp_probability >= 0 && t->ramp_probability <= 1 &&
         c[0] <= c[1] && c[2] <= c[3];
}

/* a + (b - a) u for n draws u, as NumPy's Generator.uniform(a, b, n) */
static void uniforms(ucUniform g, const double* ab, int n, double* out)
{
  const double a = ab[0], w = ab[1] - ab[0];
  for (int k = 0; k < n; k++) out[k] = a + w * g.next(g.state);
}

void uci_task_draw_schedule(const ucTask* t, const double* first, ucUniform g, double* s)
{
  enum { K = UC_TASK_SEGMENTS, M = UC_TASK_SEGMENTS - 1 };
  double *times = s, *speeds = s + K, *headings = s + 2 * K, *ramps = s + 3 * K, ramped[M];
  const double one[2] = {0.0, 1.0};
  uniforms(g, t->segment, M, times + 1); /* the lengths, summed in place below */
  uniforms(g, t->command_range, M, speeds + 1);
  uniforms(g, t->command_range + 2, M, headings + 1);
  uniforms(g, one, M, ramped);
  uniforms(g, t->ramp, M, ramps + 1); /* drawn for all, kept where ramped */
  times[0] = 0.0, speeds[0] = first[0], headings[0] = first[1], ramps[0] = 0.0;
  for (int k = 1; k < K; k++) {
    times[k] += times[k - 1]; /* np.cumsum: left to right */
    if (!(ramped[k - 1] < t->ramp_probability)) ramps[k] = 0.0;
  }
}

void uc_task_command_at(const double* schedule, double t, double* command)
{
  const double *times = schedule, *speeds = times + UC_TASK_SEGMENTS,
               *headings = speeds + UC_TASK_SEGMENTS, *ramps = headings + UC_TASK_SEGMENTS;
  int j = 0; /* the times never decrease: the last one <= t, as NumPy's count of them - 1 */
  while (j + 1 < UC_TASK_SEGMENTS && times[j + 1] <= t) j++;
  double prev = speeds[j > 0 ? j - 1 : 0], frac = 1.0;
  if (ramps[j] > 0) { /* np.clip(f, 0, 1), NaN passing */
    frac = (t - times[j]) / ramps[j];
    frac = frac < 0.0 ? 0.0 : frac;
    frac = frac > 1.0 ? 1.0 : frac;
  }
  /* prev + (s - prev) 1 even for a step: NumPy's expression, its bits */
  command[0] = prev + (speeds[j] - prev) * frac;
  command[1] = headings[j];
}

void uci_task_follow_schedules(const ucBatch* b, ucTaskData* d, const uint8_t* reset)
{
  const double dt = b->spec.dt;
  for (size_t i = 0; i < b->n; i++)
    if (!(reset && reset[i]))
      uc_task_command_at(d->schedule + i * UC_TASK_SCHEDULE, (double)(d->steps[i] + 1) * dt,
                         d->command + i * UC_TASK_NCMD);
}

/* a ucUniform of given draws, in their order */
typedef struct {
  const double* u;
  int k;
} given_draws;

static double next_given(void* s)
{
  given_draws* g = s;
  return g->u[g->k++];
}

ucStatus uc_task_schedules_of(const double* options, size_t n, const double* first,
                              const double* draws, double* schedule)
{
  ucTask t = uc_task_default(UC_TASK_RIDE_COMMANDS);
  memcpy(t.command_range, options, sizeof t.command_range);
  t.segment[0] = options[4], t.segment[1] = options[5];
  t.ramp[0] = options[6], t.ramp[1] = options[7], t.ramp_probability = options[8];
  if (!uci_task_schedule_ok(&t)) return UC_ERR_ARGUMENT;
  for (size_t i = 0; i < n; i++) {
    const double* u = draws + i * UC_TASK_SCHEDULE_DRAWS;
    double* s = schedule + i * UC_TASK_SCHEDULE;
    int in_range = 1;
    for (int k = 0; k < UC_TASK_SCHEDULE_DRAWS; k++) in_range &= u[k] >= 0.0 && u[k] < 1.0;
    if (!in_range) { /* lengths out of their range could make the start times decrease */
      for (int k = 0; k < UC_TASK_SCHEDULE; k++) s[k] = NAN;
      continue;
    }
    given_draws g = {u, 0};
    uci_task_draw_schedule(&t, first + i * UC_TASK_NCMD, (ucUniform){next_given, &g, NULL}, s);
  }
  return UC_OK;
}

void uc_task_commands_at(size_t n, const double* schedule, const double* time, double* command)
{
  for (size_t i = 0; i < n; i++)
    uc_task_command_at(schedule + i * UC_TASK_SCHEDULE, time[i], command + i * UC_TASK_NCMD);
}
