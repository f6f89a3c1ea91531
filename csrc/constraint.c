/* constraint.c -- loop closure and rolling: residuals, Jacobian, assembly,
 * and the projection that puts a state back on the constraint manifold. */
#include "internal.h"

#include <math.h>
#include <string.h>

void uc_loop_residual(const ucModel* m, const double* q, double* c)
{
  double sc[UC_NTRIG];
  uci_trig(q, sc);
  ucg_loop(&m->p, sc, c);
}

void uc_constraint_jacobian(const ucModel* m, const double* q, double* A)
{
  double sc[UC_NTRIG];
  uci_trig(q, sc);
  memset(A, 0, sizeof(double) * UC_NC * UC_NQ);
  ucg_loop_jacobian(&m->p, sc, A);
  /* rolling: x0' - r psi' cos(alpha) = 0, y0' - r psi' sin(alpha) = 0 */
  double r = m->p.r_w, ca = sc[3], sa = sc[2];
  A[4 * UC_NQ + UC_X0] = 1;
  A[4 * UC_NQ + UC_PSI] = -r * ca;
  A[5 * UC_NQ + UC_Y0] = 1;
  A[5 * UC_NQ + UC_PSI] = -r * sa;
}

void uc_constraint_bias(const ucModel* m, const double* q, const double* qd, double* b)
{
  double sc[UC_NTRIG];
  uci_trig(q, sc);
  ucg_loop_bias(&m->p, sc, qd, b);
  double r = m->p.r_w, ca = sc[3], sa = sc[2];
  double w = r * qd[UC_PSI] * qd[UC_ALPHA];
  b[4] = w * sa;
  b[5] = -w * ca;
}

/* knee by circle-circle intersection in the pitch plane (x forward, z up):
 * hip (hx, hz), pedal (px, pz), thigh 2 e2, shank 2 e4; the knee in front */
static int knee(double hx, double hz, double px, double pz, double a, double b,
                double* kx, double* kz)
{
  double dx = px - hx, dz = pz - hz, d2 = dx * dx + dz * dz, d = sqrt(d2);
  if (!(d > fabs(a - b) && d < a + b)) return 1;
  double l = (a * a - b * b + d2) / (2 * d);  /* hip to the chord, along d */
  double h = sqrt(a * a - l * l);            /* half chord */
  double ux = dx / d, uz = dz / d;
  /* (-uz, ux) is d turned so that a downward d points forward (+x) */
  *kx = hx + l * ux - h * uz;
  *kz = hz + l * uz + h * ux;
  return 0;
}

ucStatus uc_assemble(const ucModel* m, double psi, double beta, double alpha, double gamma,
                     double eta, double x0, double y0, double* q)
{
  const ucParams* p = &m->p;
  double in[7] = {psi, beta, alpha, gamma, eta, x0, y0};
  if (!ucu_all_finite(in, 7)) return UC_ERR_NONFINITE;
  /* plane coordinates relative to the wheel centre; the frames' Ry(t)
   * sends (a, 0, b) to (a cos t + b sin t, 0, -a sin t + b cos t) */
  double hx = p->e1 * sin(beta), hz = p->e1 * cos(beta);
  double prx = p->e3 * cos(psi), prz = -p->e3 * sin(psi);
  double kx, kz;
  memset(q, 0, sizeof(double) * UC_NQ);
  q[UC_X0] = x0;
  q[UC_Y0] = y0;
  q[UC_PSI] = psi;
  q[UC_ALPHA] = alpha;
  q[UC_GAMMA] = gamma;
  q[UC_BETA] = beta;
  q[UC_ETA] = eta;
  for (int side = 0; side < 2; side++) {
    double px = side ? -prx : prx, pz = side ? -prz : prz;
    if (knee(hx, hz, px, pz, 2 * p->e2, 2 * p->e4, &kx, &kz)) return UC_ERR_ASSEMBLY;
    /* thigh: knee - hip = 2 e2 (cos(beta + th), -sin(beta + th));
     * shank: knee - pedal = 2 e4 (sin(psi + th), cos(psi + th)) */
    double th_thigh = atan2(-(kz - hz), kx - hx) - beta;
    double th_shank = atan2(kx - px, kz - pz) - psi;
    q[side ? UC_TH3 : UC_TH1] = remainder(th_thigh, UC_TWO_PI);
    q[side ? UC_TH4 : UC_TH2] = remainder(th_shank, UC_TWO_PI);
  }
  return UC_OK;
}

void uci_loop_block(const double* J, int k, double* B)
{
  int r = 2 * k, a = k ? UC_TH3 : UC_TH1, b = k ? UC_TH4 : UC_TH2;
  B[0] = J[r * UC_NQ + a];
  B[1] = J[r * UC_NQ + b];
  B[2] = J[(r + 1) * UC_NQ + a];
  B[3] = J[(r + 1) * UC_NQ + b];
}

int uci_solve2(const double* B, const double* y, double* x)
{
  double det = B[0] * B[3] - B[1] * B[2];
  if (!(fabs(det) > 0)) return 1;
  x[0] = (B[3] * y[0] - B[1] * y[1]) / det;
  x[1] = (B[0] * y[1] - B[2] * y[0]) / det;
  return 0;
}

/* the dependent rates at q, whose sines and cosines sc are known */
static ucStatus complete_velocity(const ucModel* m, const double* sc, double* qd)
{
  double J[UC_NLOOP * UC_NQ] = {0}, B[4];
  ucg_loop_jacobian(&m->p, sc, J);
  double r = m->p.r_w;
  qd[UC_X0] = r * qd[UC_PSI] * sc[3]; /* cos alpha */
  qd[UC_Y0] = r * qd[UC_PSI] * sc[2];
  for (int k = 0; k < 2; k++) {
    int a = k ? UC_TH3 : UC_TH1, b = k ? UC_TH4 : UC_TH2;
    double y[2], x[2];
    /* loops involve psi, beta and their own thigh and shank only */
    for (int i = 0; i < 2; i++) {
      const double* row = J + (2 * k + i) * UC_NQ;
      y[i] = -(row[UC_PSI] * qd[UC_PSI] + row[UC_BETA] * qd[UC_BETA]);
    }
    uci_loop_block(J, k, B);
    if (uci_solve2(B, y, x)) return UC_ERR_PROJECTION;
    qd[a] = x[0];
    qd[b] = x[1];
  }
  return ucu_all_finite(qd, UC_NQ) ? UC_OK : UC_ERR_NONFINITE;
}

ucStatus uc_complete_velocity(const ucModel* m, const double* q, double* qd)
{
  double sc[UC_NTRIG];
  uci_trig(q, sc);
  return complete_velocity(m, sc, qd);
}

ucStatus uc_project(const ucModel* m, double* x)
{
  double* q = x;
  double c[UC_NLOOP], J[UC_NLOOP * UC_NQ] = {0}, B[4], sc[UC_NTRIG];
  /* the loops see only psi, beta, th1..th4: without this a NaN elsewhere
   * (x0, gamma, eta, their rates) would pass as projected */
  if (!ucu_all_finite(x, UC_NX)) return UC_ERR_NONFINITE;
  /* Newton on each loop's (thigh, shank) with psi, beta held: a
   * coordinate-partitioned projection. It converges quadratically from
   * the O(dt^5) drift a step leaves, since the knee is never straight. */
  int it = 0;
  for (;; it++) {
    uci_trig(q, sc);
    ucg_loop(&m->p, sc, c);
    double err = 0;
    for (int i = 0; i < UC_NLOOP; i++) err = fmax(err, fabs(c[i]));
    if (!(err == err)) return UC_ERR_NONFINITE;
    if (err <= m->proj_tol) break;
    if (it == m->proj_iter) return UC_ERR_PROJECTION;
    ucg_loop_jacobian(&m->p, sc, J);
    for (int k = 0; k < 2; k++) {
      double dx[2];
      uci_loop_block(J, k, B);
      if (uci_solve2(B, c + 2 * k, dx)) return UC_ERR_PROJECTION;
      q[k ? UC_TH3 : UC_TH1] -= dx[0];
      q[k ? UC_TH4 : UC_TH2] -= dx[1];
    }
  }
  return complete_velocity(m, sc, x + UC_NQ);
}
