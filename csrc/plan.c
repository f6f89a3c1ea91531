/* plan.c -- the trajectory optimizer: multiple shooting on the exact step
 * map, a barrier for the torque and tilt bounds, SQP iterations with the
 * Gauss-Newton Hessian; the Newton step itself is plan_kkt.c's. */
#include "internal.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

static const int FREE_IDX[5] = {UC_PSI, UC_ALPHA, UC_GAMMA, UC_BETA, UC_ETA};
enum { IZ_GAMMA = 2, IZ_BETA = 3 }; /* the bounded states in z */
#define FRACTION_TO_BOUNDARY 0.995
#define ARMIJO 1e-4

ucStatus uc_plan_check(const ucPlanProblem* p)
{
  if (!p) return UC_ERR_ARGUMENT;
  int nu = uc_actuation_size(p->actuation);
  if (nu == 0 || p->N < 1 || !(p->dt > 0) || !isfinite(p->dt) || p->substeps < 1)
    return UC_ERR_ARGUMENT;
  if (p->solver != UC_PLAN_LDL && p->solver != UC_PLAN_KLU && p->solver != UC_PLAN_RICCATI)
    return UC_ERR_ARGUMENT;
  for (int i = 0; i < UC_NZ; i++)
    if (!isfinite(p->zref[i]) || !(p->wz[i] >= 0) || !isfinite(p->wz[i])) return UC_ERR_ARGUMENT;
  if (p->zref_stages && !ucu_all_finite(p->zref_stages, (p->N + 1) * UC_NZ))
    return UC_ERR_ARGUMENT;
  for (int i = 0; i < nu; i++)
    if (!(p->wu[i] > 0) || !isfinite(p->wu[i]) || !(p->u_max[i] > 0) || !isfinite(p->u_max[i]))
      return UC_ERR_ARGUMENT;
  if (!(p->tilt_max > 0 && p->tilt_max < 0.5 * UC_PI)) return UC_ERR_ARGUMENT;
  if (!(p->w_terminal >= 0) || !isfinite(p->w_terminal)) return UC_ERR_ARGUMENT;
  if (!(p->mu > 0) || !isfinite(p->mu) || !(p->reg >= 0) || !isfinite(p->reg))
    return UC_ERR_ARGUMENT;
  if (!(p->tol > 0)) return UC_ERR_ARGUMENT;
  return UC_OK;
}

static double* zalloc(size_t n) { return calloc(n ? n : 1, sizeof(double)); }

ucStatus uc_plan_init(ucPlan* d, const ucPlanProblem* p)
{
  memset(d, 0, sizeof *d);
  ucStatus st = uc_plan_check(p);
  if (st != UC_OK) return st;
  const size_t N = (size_t)p->N, nu = (size_t)uc_actuation_size(p->actuation);
  if (N > 1000000) return UC_ERR_ARGUMENT;
  d->N = p->N, d->nu = (int)nu, d->nkkt = (int)(N * (nu + 2 * UC_NZ));
  d->z = zalloc((N + 1) * UC_NZ), d->zt = zalloc((N + 1) * UC_NZ);
  d->u = zalloc(N * nu), d->ut = zalloc(N * nu);
  d->lam = zalloc(N * UC_NZ), d->dlam = zalloc(N * UC_NZ);
  d->x = zalloc((N + 1) * UC_NX);
  d->f = zalloc(N * UC_NZ), d->ft = zalloc(N * UC_NZ);
  d->A = zalloc(N * UCI_NZZ), d->B = zalloc(N * UC_NZ * nu);
  d->hz = zalloc((N + 1) * UC_NZ), d->gz = zalloc((N + 1) * UC_NZ);
  d->hu = zalloc(N * nu), d->gu = zalloc(N * nu);
  d->dz = zalloc((N + 1) * UC_NZ), d->du = zalloc(N * nu);
  d->dxy = zalloc(N * 2), d->dxyt = zalloc(N * 2);
  /* Riccati P, p, K, k, then the trial's 22-states */
  d->work = zalloc(uci_riccati_size(N, nu) + (N + 1) * UC_NX);
  if (!d->z || !d->zt || !d->u || !d->ut || !d->lam || !d->dlam || !d->x || !d->f || !d->ft ||
      !d->A || !d->B || !d->hz || !d->gz || !d->hu || !d->gu || !d->dz || !d->du || !d->work ||
      !d->dxy || !d->dxyt) {
    uc_plan_free(d);
    return UC_ERR_MEMORY;
  }
  if (p->solver != UC_PLAN_RICCATI) {
    d->kkt = uci_plan_kkt_new(p, d);
    if (!d->kkt) { /* an allocation (KLU's analysis included) failed */
      uc_plan_free(d);
      return UC_ERR_MEMORY;
    }
  }
  d->report.kkt_error = NAN;
  d->report.iter = -1; /* no iterate yet: the first solve starts from z_k = z_0, u = 0 */
  return UC_OK;
}

void uc_plan_free(ucPlan* d)
{
  if (!d) return;
  uci_plan_kkt_free(d->kkt); /* first: it joins a factorization still running */
  d->kkt = NULL;
  double** arrays[] = {&d->z, &d->zt, &d->u, &d->ut, &d->lam, &d->dlam, &d->x, &d->f, &d->ft,
                       &d->A, &d->B, &d->hz, &d->gz, &d->hu, &d->gu, &d->dz, &d->du, &d->work,
                       &d->dxy, &d->dxyt};
  for (size_t i = 0; i < sizeof arrays / sizeof arrays[0]; i++) free(*arrays[i]), *arrays[i] = NULL;
}

void uc_plan_shift(ucPlan* d)
{
  const int N = d->N, nu = d->nu;
  if (N < 1 || !d->z) return;
  uci_plan_kkt_join(d->kkt);
  memmove(d->z, d->z + UC_NZ, sizeof(double) * (size_t)N * UC_NZ);
  memmove(d->u, d->u + nu, sizeof(double) * (size_t)(N - 1) * nu);
  memmove(d->lam, d->lam + UC_NZ, sizeof(double) * (size_t)(N - 1) * UC_NZ);
  /* the last stage repeats: z_N stays, u_{N-1} stays */
}

static void reduce(const double* x, double* z)
{
  for (int i = 0; i < 5; i++) {
    z[i] = x[FREE_IDX[i]];
    z[5 + i] = x[UC_NQ + FREE_IDX[i]];
  }
}

/* -mu (log(b - v) + log(b + v)): value, gradient, curvature; inf outside */
static double barrier(double mu, double b, double v, double* g, double* h)
{
  double lo = b + v, hi = b - v;
  if (!(lo > 0 && hi > 0)) return INFINITY;
  if (g) *g = mu / hi - mu / lo;
  if (h) *h = mu / (hi * hi) + mu / (lo * lo);
  return -mu * (log(hi) + log(lo));
}

static double stage_weight(const ucPlanProblem* p, int k) { return k == p->N ? p->w_terminal : 1; }

/* the reference of stage k: the problem's one zref, or its row of zref_stages */
static const double* stage_ref(const ucPlanProblem* p, int k)
{
  return p->zref_stages ? p->zref_stages + (size_t)k * UC_NZ : p->zref;
}

/* cost plus barrier of (z, u); inf when a bound is violated */
static double objective(const ucPlanProblem* p, int nu, const double* z, const double* u)
{
  double J = 0;
  for (int k = 1; k <= p->N; k++) {
    const double *zk = z + k * UC_NZ, *zr = stage_ref(p, k);
    double w = stage_weight(p, k);
    for (int i = 0; i < UC_NZ; i++) {
      double e = zk[i] - zr[i];
      J += 0.5 * w * p->wz[i] * e * e;
    }
    J += barrier(p->mu, p->tilt_max, zk[IZ_GAMMA], NULL, NULL);
    J += barrier(p->mu, p->tilt_max, zk[IZ_BETA], NULL, NULL);
  }
  for (int k = 0; k < p->N; k++)
    for (int i = 0; i < nu; i++) {
      double v = u[k * nu + i];
      J += 0.5 * p->wu[i] * v * v + barrier(p->mu, p->u_max[i], v, NULL, NULL);
    }
  return J;
}

/* the 22-states x of z and the shooting ends f_k = F(z_k, u_k); *l1 is the
 * defect norm sum |f_k - z_{k+1}|, *linf its max, dxy each step's displacement of
 * x0, y0 (the final positions: no second pass over the horizon). x[0] is given. */
static ucStatus evaluate(const ucModel* m, const ucPlanProblem* p, int nu, const double* z,
                         const double* u, double* x, double* f, double* dxy, double* l1,
                         double* linf, uciStop* stop)
{
  double s1 = 0, smax = 0, Q[UC_NQ], xn[UC_NX];
  for (int k = 0; k < p->N; k++) {
    if (uci_stopped(stop)) return UC_ERR_INTERRUPTED;
    ucStatus st = UC_OK;
    if (k > 0) st = uc_full_state(m, z + k * UC_NZ, x + k * UC_NX);
    if (st != UC_OK) return st;
    memcpy(xn, x + k * UC_NX, sizeof xn);
    uc_actuate(p->actuation, u + k * nu, Q);
    st = uc_step(m, xn, Q, p->dt, p->substeps);
    if (st != UC_OK) return st;
    reduce(xn, f + k * UC_NZ);
    dxy[2 * k] = xn[UC_X0] - x[k * UC_NX + UC_X0];
    dxy[2 * k + 1] = xn[UC_Y0] - x[k * UC_NX + UC_Y0];
    for (int i = 0; i < UC_NZ; i++) {
      double e = fabs(f[k * UC_NZ + i] - z[(k + 1) * UC_NZ + i]);
      s1 += e;
      smax = e > smax ? e : smax;
    }
  }
  ucStatus st = uc_full_state(m, z + p->N * UC_NZ, x + p->N * UC_NX);
  if (st != UC_OK) return st;
  *l1 = s1, *linf = smax;
  return UC_OK;
}

static ucStatus linearize(const ucModel* m, const ucPlanProblem* p, ucPlan* d, uciStop* stop)
{
  const int N = p->N, nu = d->nu;
  /* the horizon's step Jacobians, a block at a time through the lanes
   * (uc_step_jacobians' bits); the first failing step's status */
  enum { BLOCK = 64 };
  const ucModel* ms[BLOCK];
  const double *xs[BLOCK], *us[BLOCK];
  uciJacOut out[BLOCK];
  int32_t st[BLOCK];
  for (int k0 = 0; k0 < N; k0 += BLOCK) {
    if (uci_stopped(stop)) return UC_ERR_INTERRUPTED;
    int n = N - k0 < BLOCK ? N - k0 : BLOCK;
    for (int l = 0; l < n; l++) {
      int k = k0 + l;
      ms[l] = m;
      xs[l] = d->x + k * UC_NX;
      us[l] = d->u + k * nu;
      out[l] = (uciJacOut){NULL, d->A + (size_t)k * UCI_NZZ, d->B + (size_t)k * UC_NZ * nu, NULL,
                           NULL};
    }
    uci_step_jacobians_lanes(n, p->actuation, ms, xs, us, p->dt, p->substeps, out, st);
    for (int l = 0; l < n; l++)
      if (st[l] != UC_OK) return (ucStatus)st[l];
  }
  for (int k = 0; k <= N; k++) {
    const double *zk = d->z + k * UC_NZ, *zr = stage_ref(p, k);
    double w = stage_weight(p, k);
    for (int i = 0; i < UC_NZ; i++) {
      d->hz[k * UC_NZ + i] = w * p->wz[i] + p->reg;
      d->gz[k * UC_NZ + i] = w * p->wz[i] * (zk[i] - zr[i]);
    }
    const int bi[2] = {IZ_GAMMA, IZ_BETA};
    for (int j = 0; j < 2; j++) {
      double g = 0, h = 0;
      barrier(p->mu, p->tilt_max, zk[bi[j]], &g, &h);
      d->hz[k * UC_NZ + bi[j]] += h;
      d->gz[k * UC_NZ + bi[j]] += g;
    }
  }
  for (int k = 0; k < N; k++)
    for (int i = 0; i < nu; i++) {
      double v = d->u[k * nu + i], g = 0, h = 0;
      barrier(p->mu, p->u_max[i], v, &g, &h);
      d->hu[k * nu + i] = p->wu[i] + p->reg + h;
      d->gu[k * nu + i] = p->wu[i] * v + g;
    }
  return UC_OK;
}

ucStatus uc_plan_linearize(const ucModel* m, const ucPlanProblem* p, ucPlan* d)
{
  uci_plan_kkt_join(d->kkt);
  uciStop stop;
  return linearize(m, p, d, uci_stop_begin(&stop, d->interrupt));
}

/* the largest step in (0, 1] keeping every bounded variable strictly inside */
static double max_step(const ucPlanProblem* p, const ucPlan* d)
{
  double a = 1;
  for (int k = 1; k <= p->N; k++)
    for (int j = IZ_GAMMA; j <= IZ_BETA; j++) {
      double v = d->z[k * UC_NZ + j], dv = d->dz[k * UC_NZ + j], b = p->tilt_max;
      if (dv > 0) a = fmin(a, FRACTION_TO_BOUNDARY * (b - v) / dv);
      if (dv < 0) a = fmin(a, FRACTION_TO_BOUNDARY * (-b - v) / dv);
    }
  for (int k = 0; k < p->N; k++)
    for (int i = 0; i < d->nu; i++) {
      double v = d->u[k * d->nu + i], dv = d->du[k * d->nu + i], b = p->u_max[i];
      if (dv > 0) a = fmin(a, FRACTION_TO_BOUNDARY * (b - v) / dv);
      if (dv < 0) a = fmin(a, FRACTION_TO_BOUNDARY * (-b - v) / dv);
    }
  return a;
}

static void swap(double** a, double** b)
{
  double* t = *a;
  *a = *b, *b = t;
}

ucStatus uc_plan_solve(const ucModel* m, const ucPlanProblem* p, ucPlan* d, const double* x0,
                       int max_iter, int line_search)
{
  ucStatus st = uc_plan_check(p);
  if (st != UC_OK || !d || !d->z || d->N != p->N || d->nu != uc_actuation_size(p->actuation) ||
      max_iter < 0)
    return UC_ERR_ARGUMENT;
  if ((p->solver != UC_PLAN_RICCATI) && !d->kkt) return UC_ERR_ARGUMENT;
  uci_plan_kkt_join(d->kkt); /* an interrupted solve's factorization, still running */
  d->report.kkt_error = NAN;
  if (!x0 || !ucu_all_finite(x0, UC_NX)) return UC_ERR_NONFINITE;
  const int N = p->N, nu = d->nu;
  double z0[UC_NZ];
  reduce(x0, z0);
  /* an infeasible start: the barrier has no interior there */
  if (!(fabs(z0[IZ_GAMMA]) < p->tilt_max && fabs(z0[IZ_BETA]) < p->tilt_max))
    return UC_ERR_ARGUMENT;
  if (d->report.iter < 0) {
    for (int k = 0; k <= N; k++) memcpy(d->z + k * UC_NZ, z0, sizeof z0);
    memset(d->u, 0, sizeof(double) * (size_t)N * nu);
    memset(d->lam, 0, sizeof(double) * (size_t)N * UC_NZ);
  }
  if (!ucu_all_finite(d->z, (N + 1) * UC_NZ) || !ucu_all_finite(d->u, N * nu)) {
    d->report.iter = -1;
    return UC_ERR_NONFINITE;
  }
  memcpy(d->z, z0, sizeof z0);
  /* strictly inside the bounds */
  for (int k = 1; k <= N; k++)
    for (int j = IZ_GAMMA; j <= IZ_BETA; j++) {
      double b = 0.99 * p->tilt_max, *v = d->z + k * UC_NZ + j;
      *v = fmax(-b, fmin(b, *v));
    }
  for (int k = 0; k < N; k++)
    for (int i = 0; i < nu; i++) {
      double b = 0.99 * p->u_max[i], *v = d->u + k * nu + i;
      *v = fmax(-b, fmin(b, *v));
    }
  memcpy(d->x, x0, sizeof(double) * UC_NX);
  d->x[UC_X0] = d->x[UC_Y0] = 0;
  double l1, linf;
  uciStop stop;
  uci_stop_begin(&stop, d->interrupt);
  st = evaluate(m, p, nu, d->z, d->u, d->x, d->f, d->dxy, &l1, &linf, &stop);
  if (st != UC_OK) return st;
  double* xt = d->work + uci_riccati_size(N, nu);
  memcpy(xt, d->x, sizeof(double) * UC_NX);
  double nu_merit = 1;
  d->report.iter = 0, d->report.converged = 0, d->report.alpha = 0, d->report.step = INFINITY, d->report.kkt_error = NAN;
  d->report.defect = linf, d->report.cost = objective(p, nu, d->z, d->u);
  for (int it = 0; it < max_iter; it++) {
    d->report.kkt_error = NAN; /* set by the Newton step: NaN says a failure came before it */
    st = linearize(m, p, d, &stop);
    if (st == UC_OK) st = uci_plan_newton_step(p, d, p->solver, &stop);
    if (st != UC_OK) return st;
    /* the merit's penalty exceeds the multipliers */
    double lmax = 0, smax = 0;
    for (int i = 0; i < N * UC_NZ; i++) lmax = fmax(lmax, fabs(d->dlam[i]));
    nu_merit = fmax(nu_merit, 2 * lmax);
    /* directional derivative of cost + nu |defect|_1 along the step */
    double gdw = 0;
    for (int i = UC_NZ; i < (N + 1) * UC_NZ; i++) {
      gdw += d->gz[i] * d->dz[i];
      smax = fmax(smax, fabs(d->dz[i]));
    }
    for (int i = 0; i < N * nu; i++) {
      gdw += d->gu[i] * d->du[i];
      smax = fmax(smax, fabs(d->du[i]));
    }
    double slope = gdw - nu_merit * l1;
    /* converged: feasible, and the Newton step, or the decrease it predicts
     * (the Newton decrement), is negligible */
    if (linf < p->tol && (smax < p->tol || fabs(gdw) < 1e-10 * (1 + fabs(d->report.cost)))) {
      d->report.step = smax, d->report.converged = 1;
      break;
    }
    double phi0 = d->report.cost + nu_merit * l1;
    double a = max_step(p, d);
    int accepted = 0;
    double l1t = 0, linft = 0;
    for (int ls = 0; ls < 40; ls++, a *= 0.5) {
      for (int i = 0; i < (N + 1) * UC_NZ; i++) d->zt[i] = d->z[i] + a * d->dz[i];
      for (int i = 0; i < N * nu; i++) d->ut[i] = d->u[i] + a * d->du[i];
      ucStatus se = evaluate(m, p, nu, d->zt, d->ut, xt, d->ft, d->dxyt, &l1t, &linft, &stop);
      if (se == UC_ERR_INTERRUPTED) return se; /* the iterate is the last accepted one */
      if (se != UC_OK) continue;
      double Jt = objective(p, nu, d->zt, d->ut);
      if (!isfinite(Jt)) continue;
      if (!line_search || Jt + nu_merit * l1t <= phi0 + ARMIJO * a * fmin(slope, 0)) {
        accepted = 1;
        d->report.cost = Jt;
        break;
      }
    }
    d->report.iter = it + 1;
    if (!accepted) {
      /* no acceptable step: the iterate stays; a stall, not a plan */
      d->report.alpha = 0;
      return UC_OK;
    }
    swap(&d->z, &d->zt), swap(&d->u, &d->ut), swap(&d->f, &d->ft), swap(&d->dxy, &d->dxyt);
    /* x: the trial's 22-states become the iterate's */
    double* xs = d->x;
    memcpy(xs, xt, sizeof(double) * (size_t)(N + 1) * UC_NX);
    for (int i = 0; i < N * UC_NZ; i++) d->lam[i] += a * (d->dlam[i] - d->lam[i]);
    l1 = l1t, linf = linft;
    d->report.alpha = a, d->report.step = smax, d->report.defect = linf;
  }
  /* positions: x0, y0 advanced by each step's displacement (the evaluation's) */
  double px = x0[UC_X0], py = x0[UC_Y0];
  for (int k = 0; k <= N; k++) {
    double* xk = d->x + k * UC_NX;
    xk[UC_X0] = px, xk[UC_Y0] = py;
    if (k < N) px += d->dxy[2 * k], py += d->dxy[2 * k + 1];
  }
  return UC_OK;
}
