/* constraint.c -- loop closure and rolling: residuals, Jacobian, assembly,
 * and the projection that puts a state back on the constraint manifold. */
#define UCL_W 1
#define UCL_FN(name) ucl1_##name
#define UCL_STAGES_ONLY
#include "lane_step.h" /* the kernels and the projection, at one lane */

#include <math.h>
#include <string.h>

/* ucParams as the lane kernels' packed doubles */
#define P(m) ((const double*)&(m)->p)

void uc_loop_residual(const ucModel* m, const double* q, double* c)
{
  double sc[UC_NTRIG];
  ucl1_trig(q, sc);
  ucl1_loop(P(m), sc, c);
}

void uc_constraint_jacobian(const ucModel* m, const double* q, double* A)
{
  double sc[UC_NTRIG];
  ucl1_trig(q, sc);
  memset(A, 0, sizeof(double) * UC_NC * UC_NQ);
  ucl1_loop_jacobian(P(m), sc, A);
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
  ucl1_trig(q, sc);
  ucl1_loop_bias(P(m), sc, qd, b);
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

ucStatus uc_full_state(const ucModel* m, const double* z, double* x)
{
  static const int FREE[UC_NFREE] = {UC_PSI, UC_ALPHA, UC_GAMMA, UC_BETA, UC_ETA};
  memset(x, 0, sizeof(double) * UC_NX);
  ucStatus st = uc_assemble(m, z[0], z[3], z[1], z[2], z[4], 0, 0, x);
  if (st != UC_OK) return st;
  for (int r = 0; r < UC_NFREE; r++) x[UC_NQ + FREE[r]] = z[5 + r];
  return uc_complete_velocity(m, x, x + UC_NQ);
}

ucStatus uc_complete_velocity(const ucModel* m, const double* q, double* qd)
{
  ucl1_model lm;
  double sc[UC_NTRIG];
  ucl_i st = UC_OK;
  ucl1_load_model(&m, &lm);
  ucl1_trig(q, sc);
  ucl1_complete_velocity(&lm, sc, qd, &st);
  return (ucStatus)st;
}

/* Newton on each loop's (thigh, shank) with psi, beta held: a
 * coordinate-partitioned projection. It converges quadratically from the
 * O(dt^5) drift a step leaves, since the knee is never straight. */
ucStatus uc_project(const ucModel* m, double* x)
{
  /* a non-finite state is refused before the projection touches it */
  if (!ucu_all_finite(x, UC_NX)) return UC_ERR_NONFINITE;
  ucl1_model lm;
  ucl_i st = UC_OK;
  ucl1_load_model(&m, &lm);
  ucl1_project(&lm, x, &st);
  return (ucStatus)st;
}
