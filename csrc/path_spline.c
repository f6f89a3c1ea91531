/* path_spline.c -- the waypoint spline of unicycle.h's paths: its construction (the
 * clamped cubic spline of chord length, the arc-length table) and its evaluation at an
 * arc length inside [0, length]; path.c applies the end rules. */
#include "internal.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

size_t uc_path_bytes(size_t k, size_t pieces)
{
  return sizeof(double) * (3 * k + 8 * (k - 1) + 4 * (pieces + 1));
}

/* the i in 0..n-2 with a[i] <= x < a[i + 1] (numpy.searchsorted(a, x, "right") - 1, clipped
 * to the end pieces: outside [a[0], a[n-1]] the end piece is extrapolated) */
static size_t interval(const double* a, size_t n, double x)
{
  size_t lo = 0, hi = n;
  while (lo < hi) {
    size_t mid = lo + (hi - lo) / 2;
    if (a[mid] <= x) lo = mid + 1;
    else hi = mid;
  }
  return lo == 0 ? 0 : lo - 1 > n - 2 ? n - 2 : lo - 1;
}

/* the spline or its der-th derivative (0..3) at u, xy (2) */
static void spline(const ucPath* p, double u, int der, double* xy)
{
  size_t m = p->k - 1, i = interval(p->knots, p->k, u);
  double x = u - p->knots[i];
  for (int j = 0; j < 2; j++) {
    const double* c = p->coef + 4 * (size_t)j * m + i;
    double a = c[0], b = c[m], cc = c[2 * m], d = c[3 * m];
    xy[j] = der == 0 ? a + x * (b + x * (cc + x * d))
          : der == 1 ? b + x * (2 * cc + 3 * x * d) : der == 2 ? 2 * cc + 6 * x * d : 6 * d;
  }
}

ucStatus uc_path_spline_at(const ucPath* p, double u, int der, double* xy)
{
  if (p->kind != UC_PATH_SPLINE || der < 0 || der > 2) return UC_ERR_ARGUMENT;
  spline(p, u, der, xy);
  return UC_OK;
}

ucStatus uc_path_spline_at_n(const ucPath* p, size_t n, const double* u, int der, double* out)
{
  if (p->kind != UC_PATH_SPLINE || der < 0 || der > 2) return UC_ERR_ARGUMENT;
  for (size_t i = 0; i < n; i++) {
    double xy[2];
    spline(p, u[i], der, xy);
    out[i] = xy[0], out[n + i] = xy[1];
  }
  return UC_OK;
}

/* u(s): cubic Hermite on the table (values u and slopes du/ds = 1/|p'(u)|), so that p(u(s))
 * is arc-length parametrized to O(h^4), its derivative included */
static double u_of_s(const ucPath* p, double s)
{
  size_t i = interval(p->ts, p->pieces + 1, s);
  double h = p->ts[i + 1] - p->ts[i], t = (s - p->ts[i]) / h, t2 = t * t, t3 = t * t * t;
  return (2 * t3 - 3 * t2 + 1) * p->tu[i] + (t3 - 2 * t2 + t) * h * p->tdudt[i] +
         (-2 * t3 + 3 * t2) * p->tu[i + 1] + (t3 - t2) * h * p->tdudt[i + 1];
}

/* numpy.interp(x, xp, fp) inside [xp[0], xp[n-1]], the end values outside */
static double interp(const double* xp, const double* fp, size_t n, double x)
{
  if (x <= xp[0]) return fp[0];
  if (x >= xp[n - 1]) return fp[n - 1];
  size_t j = interval(xp, n, x);
  double slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j]);
  return slope * (x - xp[j]) + fp[j];
}

void uci_spline_local(const ucPath* p, double s, double* xy, double* h, double* k)
{
  double u = u_of_s(p, s), d1[2], d2[2];
  spline(p, u, 0, xy);
  if (!h && !k) return; /* the closest-point search's samples: the point alone */
  spline(p, u, 1, d1);
  if (k) {
    spline(p, u, 2, d2);
    *k = (d1[0] * d2[1] - d1[1] * d2[0]) / pow(hypot(d1[0], d1[1]), 3);
  }
  if (h) { /* the exact tangent angle, on the branch of the table's unwrapped one there */
    double ht = interp(p->tu, p->th, p->pieces + 1, u);
    double r = fmod(atan2(d1[1], d1[0]) - ht + UC_PI, UC_TWO_PI);
    if (r < 0) r += UC_TWO_PI;
    *h = ht + r - UC_PI;
  }
}

/* u'(s) of u_of_s: the Hermite's own derivative, so that the slopes below are those of
 * what uci_spline_local evaluates */
static double du_of_s(const ucPath* p, double s)
{
  size_t i = interval(p->ts, p->pieces + 1, s);
  double h = p->ts[i + 1] - p->ts[i], t = (s - p->ts[i]) / h, t2 = t * t;
  return ((6 * t2 - 6 * t) * p->tu[i] + (3 * t2 - 4 * t + 1) * h * p->tdudt[i] +
          (6 * t - 6 * t2) * p->tu[i + 1] + (3 * t2 - 2 * t) * h * p->tdudt[i + 1]) / h;
}

void uci_spline_slopes(const ucPath* p, double s, double* speed, double* dkappa)
{
  double u = u_of_s(p, s), dudt = du_of_s(p, s), d1[2], d2[2], d3[2];
  spline(p, u, 1, d1);
  spline(p, u, 2, d2);
  spline(p, u, 3, d3);
  double v = hypot(d1[0], d1[1]), v3 = v * v * v;
  double cross = d1[0] * d2[1] - d1[1] * d2[0], dcross = d1[0] * d3[1] - d1[1] * d3[0];
  double dk_du = dcross / v3 - 3 * cross * (d1[0] * d2[0] + d1[1] * d2[1]) / (v3 * v * v);
  *speed = v * dudt;
  *dkappa = dk_du * dudt;
}

/* x of the tridiagonal system (Thomas' algorithm; the spline's is diagonally dominant):
 * sub[i] is row i + 1's, sup[i] row i's; c (n - 1) is workspace, r (n) becomes x */
static void tridiagonal(size_t n, const double* sub, const double* diag, const double* sup,
                        double* r, double* c)
{
  c[0] = sup[0] / diag[0], r[0] = r[0] / diag[0];
  for (size_t i = 1; i < n; i++) {
    double den = diag[i] - sub[i - 1] * c[i - 1];
    if (i < n - 1) c[i] = sup[i] / den;
    r[i] = (r[i] - sub[i - 1] * r[i - 1]) / den;
  }
  for (size_t i = n - 1; i-- > 0;) r[i] -= c[i] * r[i + 1];
}

/* The pieces (a, b, c, d from each knot) of coordinate y (n values, stride 2) through the
 * knots x with first derivative slope0 at the start and zero second derivative at the end
 * (scipy's CubicSpline(bc_type=((1, slope0), "natural"))) into coef[m (n - 1) + i]. The
 * second derivatives M at the knots solve the tridiagonal system; w: 5 n doubles. */
static void clamped(size_t n, const double* x, const double* y, double slope0, double* coef,
                    double* w)
{
  size_t m = n - 1;
  double *a = coef, *b = coef + m, *c = coef + 2 * m, *d = coef + 3 * m;
  if (n == 2) { /* a cubic with the start slope and zero end curvature */
    double h = x[1] - x[0], dy = y[2] - y[0];
    a[0] = y[0], b[0] = slope0;
    c[0] = 1.5 * (dy / h - slope0) / h;
    d[0] = -c[0] / (3 * h);
    return;
  }
  double *sub = w, *diag = w + n, *sup = w + 2 * n, *M = w + 3 * n, *cw = w + 4 * n;
  for (size_t i = 0; i + 1 < n; i++) {
    double h = x[i + 1] - x[i];
    sup[i] = h;
    sub[i] = i + 2 < n ? h : 0.0;
  }
  diag[0] = 2 * (x[1] - x[0]), diag[n - 1] = 1.0;
  M[0] = 6 * ((y[2] - y[0]) / (x[1] - x[0]) - slope0), M[n - 1] = 0.0;
  for (size_t i = 1; i + 1 < n; i++) {
    double h0 = x[i] - x[i - 1], h1 = x[i + 1] - x[i];
    diag[i] = 2 * (h0 + h1);
    M[i] = 6 * ((y[2 * (i + 1)] - y[2 * i]) / h1 - (y[2 * i] - y[2 * (i - 1)]) / h0);
  }
  tridiagonal(n, sub, diag, sup, M, cw);
  for (size_t i = 0; i < m; i++) {
    double h = x[i + 1] - x[i];
    a[i] = y[2 * i];
    b[i] = (y[2 * (i + 1)] - y[2 * i]) / h - h * (2 * M[i] + M[i + 1]) / 6;
    c[i] = M[i] / 2;
    d[i] = (M[i + 1] - M[i]) / (6 * h);
  }
}

static int finite_all(const double* x, size_t n)
{
  for (size_t i = 0; i < n; i++)
    if (!isfinite(x[i])) return 0;
  return 1;
}

static ucStatus refuse(ucPath* p, ucStatus st, const char** why, const char* msg)
{
  uc_path_free(p);
  if (why) *why = msg;
  return st;
}

/* the 5-node Gauss-Legendre rule on [-1, 1], ascending, in closed form */
static void gauss5(double* x, double* w)
{
  double a = sqrt(5 - 2 * sqrt(10.0 / 7)) / 3, b = sqrt(5 + 2 * sqrt(10.0 / 7)) / 3;
  double wa = (322 + 13 * sqrt(70.0)) / 900, wb = (322 - 13 * sqrt(70.0)) / 900;
  x[0] = -b, x[1] = -a, x[2] = 0, x[3] = a, x[4] = b;
  w[0] = wb, w[1] = wa, w[2] = 128.0 / 225, w[3] = wa, w[4] = wb;
}

/* the arc-length table at pieces + 1 parameters u over [0, knots[k-1]]: s(u) by the
 * quadrature per piece, du/ds, and the tangent angle unwrapped (numpy.unwrap's rule); with
 * a finite stop only its pieces up to the first past arc length stop, or its first rows
 * (the same numbers: each entry follows from the ones before it), p->pieces and p->length
 * theirs */
static void table(ucPath* p, double stop, size_t rows)
{
  size_t P = p->pieces;
  double U = p->knots[p->k - 1], step = U / (double)P, gx[5], gw[5], d1[2];
  gauss5(gx, gw);
  p->tu[0] = 0;
  p->ts[0] = 0;
  for (size_t i = 0; i < P; i++) {
    p->tu[i + 1] = i + 1 < P ? (double)(i + 1) * step : U; /* as far as the table goes */
    double mid = 0.5 * (p->tu[i] + p->tu[i + 1]), half = 0.5 * (p->tu[i + 1] - p->tu[i]);
    double sum = 0;
    for (int g = 0; g < 5; g++) {
      spline(p, mid + half * gx[g], 1, d1);
      sum += hypot(d1[0], d1[1]) * gw[g];
    }
    p->ts[i + 1] = p->ts[i] + sum * half;
    if (p->ts[i + 1] > stop || i + 1 == rows) {
      P = p->pieces = i + 1;
      break;
    }
  }
  p->length = p->ts[P];
  double turn = 0, prev = 0;
  for (size_t i = 0; i <= P; i++) {
    spline(p, p->tu[i], 1, d1);
    p->tdudt[i] = 1.0 / hypot(d1[0], d1[1]);
    double a = atan2(d1[1], d1[0]);
    if (i > 0) {
      double dd = a - prev, mod = fmod(dd + UC_PI, UC_TWO_PI);
      if (mod < 0) mod += UC_TWO_PI;
      mod -= UC_PI;
      if (mod == -UC_PI && dd > 0) mod = UC_PI;
      if (fabs(dd) >= UC_PI) turn += mod - dd;
    }
    prev = a;
    p->th[i] = a + turn;
  }
}

static ucStatus build(ucPath* p, const double* points, size_t k, double start_heading,
                      int through_origin, double stop, const char** why)
{
  static const char* const few = "points: expected at least one point besides the start, "
                                 "and no two consecutive points equal";
  memset(p, 0, sizeof *p);
  if (k > UC_PATH_MAX_POINTS)
    return refuse(p, UC_ERR_ARGUMENT, why, "points: expected at most 100000 points");
  if (!finite_all(points, 2 * k))
    return refuse(p, UC_ERR_ARGUMENT, why, "points: expected finite coordinates (m)");
  if (!isfinite(start_heading))
    return refuse(p, UC_ERR_ARGUMENT, why, "start_heading: expected a finite angle (rad)");
  size_t lead = through_origin && (k == 0 || hypot(points[0], points[1]) > 1e-9);
  size_t n = k + lead;
  if (n < 2) return refuse(p, UC_ERR_ARGUMENT, why, few);
  double U = 0; /* the knots' span, before anything is allocated for it */
  for (size_t i = 0; i + 1 < n; i++) {
    const double *a = i < lead ? NULL : points + 2 * (i - lead), *b = points + 2 * (i + 1 - lead);
    double chord = a ? hypot(b[0] - a[0], b[1] - a[1]) : hypot(b[0], b[1]);
    if (!(chord >= 1e-6)) return refuse(p, UC_ERR_ARGUMENT, why, few);
    U += chord;
  }
  if (!isfinite(U))
    return refuse(p, UC_ERR_NONFINITE, why, "points: expected a path of finite length "
                  "(coordinates far below 1e308 m)");
  /* 1 cm pieces, at most UC_PATH_MAX_TABLE (and no fewer than two per spline piece) */
  double cm = U / 0.01, cap = fmax(UC_PATH_MAX_TABLE, 2.0 * (double)(n - 1));
  size_t pieces = cm >= cap ? (size_t)cap : (size_t)cm;
  if (pieces < 2) pieces = 2;
  if (pieces > UC_PATH_MAX_TABLE)
    return refuse(p, UC_ERR_ARGUMENT, why, "points: expected a table of at most 200000 pieces");
  /* a table built part way holds at most rows pieces: past arc length stop within about
   * stop / step of them (|p'(u)| is about 1 in the chord length's u), twice that and 16 more
   * allotted (the caller sees a length short of stop if that did not do) */
  const double most = 2.0 * stop / (U / (double)pieces) + 16.0;
  const size_t rows = most < (double)pieces ? (size_t)most : pieces;
  double* mem = malloc(uc_path_bytes(n, rows));
  double* w = malloc(sizeof(double) * 5 * n);
  if (!mem || !w) {
    free(mem), free(w);
    return refuse(p, UC_ERR_MEMORY, why, "points: no memory for the spline's table");
  }
  p->kind = UC_PATH_SPLINE;
  p->k = n, p->pieces = pieces, p->mem = mem;
  p->points = mem, p->knots = mem + 2 * n, p->coef = p->knots + n;
  p->tu = p->coef + 8 * (n - 1), p->ts = p->tu + rows + 1;
  p->tdudt = p->ts + rows + 1, p->th = p->tdudt + rows + 1;
  p->points[0] = p->points[1] = 0;
  memcpy(p->points + 2 * lead, points, sizeof(double) * 2 * k);
  p->knots[0] = 0;
  for (size_t i = 0; i + 1 < n; i++)
    p->knots[i + 1] = p->knots[i] + hypot(p->points[2 * i + 2] - p->points[2 * i],
                                          p->points[2 * i + 3] - p->points[2 * i + 1]);
  clamped(n, p->knots, p->points, cos(start_heading), p->coef, w);
  clamped(n, p->knots, p->points + 1, sin(start_heading), p->coef + 4 * (n - 1), w);
  free(w);
  if (!finite_all(p->coef, 8 * (n - 1)))
    return refuse(p, UC_ERR_NONFINITE, why, "points: the spline through them overflows");
  table(p, stop, rows);
  const size_t m = p->pieces + 1;
  if (!(finite_all(p->tu, m) && finite_all(p->ts, m) && finite_all(p->tdudt, m) &&
        finite_all(p->th, m) && p->length > 0))
    return refuse(p, UC_ERR_NONFINITE, why, "points: the spline's arc length overflows");
  return UC_OK;
}

ucStatus uc_path_spline(ucPath* p, const double* points, size_t k, double start_heading,
                        int through_origin, const char** why)
{
  return build(p, points, k, start_heading, through_origin, INFINITY, why);
}

ucStatus uci_path_spline_upto(ucPath* p, const double* points, size_t k, double start_heading,
                              int through_origin, double stop)
{
  return build(p, points, k, start_heading, through_origin, stop, NULL);
}

void uc_path_free(ucPath* p)
{
  free(p->mem);
  memset(p, 0, sizeof *p);
}
