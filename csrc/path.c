/* path.c -- paths on the ground: the line, circle and figure-eight, the lap and
 * end rules every kind shares, and the closest-point search (unicycle.h, "paths").
 * The spline's construction and local evaluation are path_spline.c's. */
#include "internal.h"

#include <math.h>
#include <string.h>

static ucStatus refuse(ucPath* p, ucStatus st, const char** why, const char* msg)
{
  memset(p, 0, sizeof *p);
  if (why) *why = msg;
  return st;
}

ucStatus uc_path_line(ucPath* p, double heading, double x, double y, const char** why)
{
  if (!(isfinite(heading) && isfinite(x) && isfinite(y)))
    return refuse(p, UC_ERR_ARGUMENT, why, "Line: expected a finite heading and start");
  memset(p, 0, sizeof *p);
  p->kind = UC_PATH_LINE;
  p->length = INFINITY;
  p->heading = heading, p->start[0] = x, p->start[1] = y;
  return UC_OK;
}

static int radius_ok(double r) { return isfinite(r) && r > 0 && r <= UC_PATH_MAX_RADIUS; }
static const char* const RADIUS = "radius: expected a length 0 < radius <= 1e+06 m";

ucStatus uc_path_circle(ucPath* p, double radius, int direction, const char** why)
{
  if (!radius_ok(radius)) return refuse(p, UC_ERR_ARGUMENT, why, RADIUS);
  if (direction != 1 && direction != -1)
    return refuse(p, UC_ERR_ARGUMENT, why, "direction: expected +1 (left) or -1 (right)");
  memset(p, 0, sizeof *p);
  p->kind = UC_PATH_CIRCLE;
  p->closed = 1;
  p->radius = radius, p->direction = direction;
  p->length = 2 * UC_PI * radius;
  p->lap_turn = 2 * UC_PI * direction;
  return UC_OK;
}

ucStatus uc_path_eight(ucPath* p, double radius, const char** why)
{
  if (!radius_ok(radius)) return refuse(p, UC_ERR_ARGUMENT, why, RADIUS);
  memset(p, 0, sizeof *p);
  p->kind = UC_PATH_EIGHT;
  p->closed = 1;
  p->radius = radius;
  p->length = 4 * UC_PI * radius;
  return UC_OK;
}

/* a circle's arc from the origin tangent to +x, turning d (+-1), at arc length s */
static void arc(double R, double d, double s, double* xy, double* h, double* k)
{
  double a = s / R;
  xy[0] = R * sin(a), xy[1] = d * R * (1 - cos(a));
  *h = d * a, *k = d / R;
}

/* on the first lap [0, length) (a line: anywhere); h and k may be NULL for a spline */
static void local(const ucPath* p, double s, double* xy, double* h, double* k)
{
  double hh, kk;
  switch (p->kind) {
  case UC_PATH_SPLINE:
    uci_spline_local(p, s, xy, h, k);
    return;
  case UC_PATH_LINE:
    xy[0] = p->start[0] + s * cos(p->heading), xy[1] = p->start[1] + s * sin(p->heading);
    hh = p->heading, kk = 0;
    break;
  case UC_PATH_CIRCLE:
    arc(p->radius, p->direction, s, xy, &hh, &kk);
    break;
  default: /* the figure-eight: the right lobe turns back from 2 pi, a lap's net turn 0 */
    if (s < 2 * UC_PI * p->radius) {
      arc(p->radius, 1.0, s, xy, &hh, &kk);
    } else {
      arc(p->radius, -1.0, s - 2 * UC_PI * p->radius, xy, &hh, &kk);
      hh = 2 * UC_PI + hh;
    }
  }
  if (h) *h = hh;
  if (k) *k = kk;
}

void uc_path_eval(const ucPath* p, double s, double* xy, double* h, double* kappa)
{
  double pt[2], hh = 0, kk = 0;
  if (p->closed) {
    double laps = floor(s / p->length);
    /* more laps than a double counts (a tiny radius): the point still on the path */
    double r = isfinite(laps) ? s - laps * p->length : fmod(s, p->length);
    if (!isfinite(laps) && r < 0) r += p->length;
    local(p, r, pt, &hh, kappa ? &kk : NULL);
    if (p->lap_turn != 0) hh += laps * p->lap_turn;
  } else if (isinf(p->length)) {
    local(p, s, pt, &hh, &kk);
  } else { /* open and finite: straight on beyond both ends */
    double sc = s < 0 ? 0 : s > p->length ? p->length : s, over = s - sc;
    local(p, sc, pt, h || over != 0 ? &hh : NULL, kappa ? &kk : NULL);
    if (over != 0) pt[0] += over * cos(hh), pt[1] += over * sin(hh);
    if (s != sc) kk = 0;
  }
  if (xy) xy[0] = pt[0], xy[1] = pt[1];
  if (h) *h = hh;
  if (kappa) *kappa = kk;
}

ucStatus uc_path_eval_n(const ucPath* p, size_t n, const double* s, double* xy, double* h,
                        double* kappa, size_t* bad)
{
  for (size_t i = 0; i < n; i++) {
    if (!isfinite(s[i])) {
      if (bad) *bad = i;
      return UC_ERR_NONFINITE;
    }
    double q[2], hh, kk;
    uc_path_eval(p, s[i], q, &hh, &kk);
    /* a finite s past what the path's numbers hold (a circle's heading s / r at |s| near
     * DBL_MAX, a spline's point far beyond its ends) is refused, not answered with inf */
    if (!(isfinite(q[0]) && isfinite(q[1]) && isfinite(hh) && isfinite(kk))) {
      if (bad) *bad = i;
      return UC_ERR_NONFINITE;
    }
    if (xy) xy[2 * i] = q[0], xy[2 * i + 1] = q[1];
    if (h) h[i] = hh;
    if (kappa) kappa[i] = kk;
  }
  return UC_OK;
}

static double dist2(const ucPath* p, double s, const double* xy)
{
  double q[2];
  uc_path_eval(p, s, q, NULL, NULL);
  double dx = q[0] - xy[0], dy = q[1] - xy[1];
  return dx * dx + dy * dy;
}

static double dist(const ucPath* p, double s, const double* xy)
{
  double q[2];
  uc_path_eval(p, s, q, NULL, NULL);
  return hypot(q[0] - xy[0], q[1] - xy[1]);
}

/* Newton on (p(s) - xy) . t(s) = 0, whose derivative is 1 - kappa (xy - p) . n: where that
 * is small (xy near a centre of curvature) a plain step instead */
static double refine(const ucPath* p, const double* xy, double s)
{
  for (int it = 0; it < 4; it++) {
    double q[2], h, k;
    uc_path_eval(p, s, q, &h, &k);
    double c = cos(h), sn = sin(h), r0 = xy[0] - q[0], r1 = xy[1] - q[1];
    double den = 1.0 - k * (r0 * -sn + r1 * c);
    s = s + (r0 * c + r1 * sn) / (den > 0.2 ? den : 1.0);
  }
  return s;
}

/* Newton from the best sample lands closer wherever the samples resolve the distance (off
 * an open path's end, on its straight continuation); where they do not (a point 1e16 m and
 * more from a metre-sized path: a step changes dist2 by less than its rounding, every
 * sample ties) it can run off along that continuation: the sample then. hypot: no
 * overflow where dist2 is inf. The scan and the walk both end here, so they agree bit for
 * bit whenever they find the same sample */
enum { POLISH_EVALS = 6 }; /* refine's 4 evaluations and the two distances */
static double polish(const ucPath* p, const double* xy, double best)
{
  double r = refine(p, xy, best);
  return dist(p, r, xy) <= dist(p, best, xy) ? r : best;
}

/* sample i < n of lo + i (hi - lo) / (n - 1), as numpy.linspace spaces them (the last one
 * exactly hi) */
static double sample(long i, long n, double lo, double hi, double step)
{
  return i == n - 1 ? hi : step == 0 ? (double)i / (double)(n - 1) * (hi - lo) + lo
                                     : (double)i * step + lo;
}

/* the samples' first closest */
static double best_sample(const ucPath* p, const double* xy, double lo, double hi, long n)
{
  double step = (hi - lo) / (double)(n - 1), best = lo, dmin = INFINITY;
  for (long i = 0; i < n; i++) {
    double s = sample(i, n, lo, hi, step);
    double d = dist2(p, s, xy);
    if (d < dmin) dmin = d, best = s;
  }
  return best;
}

/* the samples of a span: 1 cm apart, at least 201, at most UC_PATH_CLOSEST_SAMPLES */
static long samples(double lo, double hi)
{
  double cm = (hi - lo) / 0.01;
  return cm >= UC_PATH_CLOSEST_SAMPLES ? UC_PATH_CLOSEST_SAMPLES : cm < 200 ? 201
                                                                 : (long)cm + 1;
}

/* the arguments' checks and the span searched; 0 when refused */
static int span(const ucPath* p, const double* xy, const double* s_hint, double window,
                double* lo, double* hi)
{
  if (!(isfinite(xy[0]) && isfinite(xy[1])) || (s_hint && !isfinite(*s_hint)) ||
      !(isfinite(window) && window > 0))
    return 0;
  *lo = 0, *hi = p->length;
  if (s_hint && p->kind != UC_PATH_LINE) {
    *lo = *s_hint - window, *hi = *s_hint + window;
    if (!p->closed) *lo = fmax(*lo, -window), *hi = fmin(*hi, p->length + window);
  }
  return p->kind == UC_PATH_LINE || (isfinite(*lo) && isfinite(*hi) && isfinite(*hi - *lo));
}

ucStatus uc_path_closest(const ucPath* p, const double* xy, const double* s_hint,
                         double window, double* s, int64_t* evaluated)
{
  int64_t evals = 0;
  double lo, hi;
  if (evaluated) *evaluated = 0;
  if (!span(p, xy, s_hint, window, &lo, &hi)) return UC_ERR_ARGUMENT;
  if (p->kind == UC_PATH_LINE) {
    *s = (xy[0] - p->start[0]) * cos(p->heading) + (xy[1] - p->start[1]) * sin(p->heading);
    return UC_OK;
  }
  for (;;) { /* 1 cm samples, or coarse to fine over a long span */
    long n = samples(lo, hi);
    double best = best_sample(p, xy, lo, hi, n), step = (hi - lo) / (double)(n - 1);
    evals += n;
    if (step <= 0.01) {
      *s = polish(p, xy, best);
      if (evaluated) *evaluated = evals + POLISH_EVALS;
      return UC_OK;
    }
    lo = best - 2 * step, hi = best + 2 * step;
  }
}

/* the walk of uc_path_near: from the sample nearest the hint downhill to the first of the
 * lowest samples; UC_ERR_ARGUMENT when the convexity bound does not hold (nothing found) */
static ucStatus walk(const ucPath* p, const double* xy, double hint, double lo, double hi,
                     double kmax, double* s, int64_t* evals)
{
  const long n = samples(lo, hi);
  const double step = (hi - lo) / (double)(n - 1);
  if (!(step > 0 && step <= 0.01) || !(kmax >= 0)) return UC_ERR_ARGUMENT; /* a span of 0 */
  double f = floor((hint - lo) / step + 0.5);
  long i = !(f > 0) ? 0 : f > (double)(n - 1) ? n - 1 : (long)f;
  double si = sample(i, n, lo, hi, step), di = dist2(p, si, xy);
  *evals = 1;
  /* |xy - p(s)| <= d_i + |s - s_i| (s is arc length), so f'' of |xy - p|^2 / 2 is at
   * least 1 - kmax (d_i + |s - s_i|) over the span: with 0.9, a margin for the spline's
   * arc length being the table's and for kmax's sampling (task_path.c) */
  if (!(kmax * (sqrt(di) + fmax(si - lo, hi - si)) < 0.9)) return UC_ERR_ARGUMENT;
  double dl = i > 0 ? dist2(p, sample(i - 1, n, lo, hi, step), xy) : INFINITY;
  ++*evals;
  if (dl <= di) { /* downhill to the left; a tie's first, as the scan's strict < keeps */
    do {
      i--, di = dl;
      dl = i > 0 ? dist2(p, sample(i - 1, n, lo, hi, step), xy) : INFINITY;
      ++*evals;
    } while (dl <= di);
  } else {
    for (;;) {
      double dr = i < n - 1 ? dist2(p, sample(i + 1, n, lo, hi, step), xy) : INFINITY;
      ++*evals;
      if (!(dr < di)) break;
      i++, di = dr;
    }
  }
  *s = sample(i, n, lo, hi, step);
  return UC_OK;
}

/* s, the signed lateral error of xy and the heading at s */
static void errors_at(const ucPath* p, const double* xy, double s, double* out)
{
  double q[2], h;
  uc_path_eval(p, s, q, &h, NULL);
  double r0 = xy[0] - q[0], r1 = xy[1] - q[1];
  out[0] = s, out[1] = -sin(h) * r0 + cos(h) * r1, out[2] = h;
}

ucStatus uc_path_near(const ucPath* p, const double* xy, double s_hint, double window,
                      double kmax, double* out, int64_t* evaluated)
{
  double lo, hi, s;
  int64_t evals = 0;
  if (evaluated) *evaluated = 0;
  if (p->kind == UC_PATH_LINE || !span(p, xy, &s_hint, window, &lo, &hi) ||
      walk(p, xy, s_hint, lo, hi, kmax, &s, &evals) != UC_OK) {
    ucStatus st = uc_path_errors(p, xy, &s_hint, window, out, evaluated);
    if (evaluated) *evaluated += evals;
    return st;
  }
  errors_at(p, xy, polish(p, xy, s), out);
  if (evaluated) *evaluated = evals + POLISH_EVALS;
  return UC_OK;
}

ucStatus uc_path_errors(const ucPath* p, const double* xy, const double* s_hint,
                        double window, double* out, int64_t* evaluated)
{
  double s;
  ucStatus st = uc_path_closest(p, xy, s_hint, window, &s, evaluated);
  if (st != UC_OK) return st;
  errors_at(p, xy, s, out);
  return UC_OK;
}

void uci_path_slopes(const ucPath* p, double s, double* speed, double* dkappa)
{
  /* the line, the circle and the figure-eight are parametrized by arc length, their
   * curvature piecewise constant; an open path is straight beyond its ends */
  *speed = 1.0, *dkappa = 0.0;
  if (p->kind == UC_PATH_SPLINE && s >= 0 && s <= p->length) uci_spline_slopes(p, s, speed, dkappa);
}
