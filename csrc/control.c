/* control.c -- the paper's controllers (section 4, eqs. (20)-(23)) and the
 * linear state feedback used for the LQR comparison. Pure functions of
 * (model, controller, t, x): a caller holds the torques over its own step. */
#include "internal.h"

#include <math.h>
#include <string.h>

ucController uc_default_controller(ucControlKind kind)
{
  ucController c;
  memset(&c, 0, sizeof c);
  c.kind = kind;
  if (kind == UC_CTRL_PATTERN1 || kind == UC_CTRL_PATTERN2) {
    /* the paper's patterns share the command's amplitude and frequency and the
     * second loop's gains; the first loop's differ */
    c.A = 10.0;
    c.w = 1.0;
    c.kp2 = 1600.0;
    c.ki2 = 50.0;
  }
  switch (kind) {
  case UC_CTRL_PATTERN1:
    c.actuation = UC_ACT_PATTERN1;
    c.kp1 = 3000.0;
    c.ki1 = 60.0;
    break;
  case UC_CTRL_PATTERN2:
    c.actuation = UC_ACT_PATTERN2;
    c.kp1 = 1500.0;
    c.ki1 = 30.0;
    break;
  case UC_CTRL_LINEAR:
    c.actuation = UC_ACT_ALL;
    break;
  case UC_CTRL_NONE:
    c.actuation = UC_ACT_PATTERN2;
    break;
  }
  return c;
}

int uc_pattern1_right(const ucModel* m, double psi)
{
  /* eq. (20): psi1 = psi - 2 pi (int)(psi / 2 pi), truncation toward zero,
   * so psi1 keeps the sign of psi and the left window is mirrored */
  double psi1 = fmod(psi, UC_TWO_PI);
  double rho1 = 0.5 * UC_PI + m->rho0, rho2 = 1.5 * UC_PI + m->rho0;
  int left = (psi1 >= rho1 && psi1 < rho2) || (psi1 >= -rho2 && psi1 < -rho1);
  return !left;
}

/* eq. (21): the turntable gain is scheduled on the wheel speed psi' */
static double turntable(const ucController* c, const double* x)
{
  double gamma = x[UC_GAMMA], gammad = x[UC_NQ + UC_GAMMA], psid = x[UC_NQ + UC_PSI];
  return psid * (c->kp2 * gamma + c->ki2 * gammad);
}

ucStatus uc_control(const ucModel* m, const ucController* c, double t, const double* x,
                    double* u)
{
  int nu = uc_actuation_size(c->actuation);
  if (nu == 0 || !isfinite(t)) return UC_ERR_ARGUMENT;
  if (!ucu_all_finite(x, UC_NX)) return UC_ERR_NONFINITE;
  double beta = x[UC_BETA], betad = x[UC_NQ + UC_BETA];
  double drive = c->A * sin(UC_TWO_PI * c->w * t);
  switch (c->kind) {
  case UC_CTRL_NONE:
    for (int i = 0; i < nu; i++) u[i] = 0;
    break;
  case UC_CTRL_PATTERN1: {
    if (c->actuation != UC_ACT_PATTERN1) return UC_ERR_ARGUMENT;
    double v = drive + c->kp1 * beta + c->ki1 * betad;
    int right = uc_pattern1_right(m, x[UC_PSI]);
    u[0] = right ? v : 0.0;
    u[1] = right ? 0.0 : v;
    u[2] = turntable(c, x);
    break;
  }
  case UC_CTRL_PATTERN2: {
    if (c->actuation != UC_ACT_PATTERN2) return UC_ERR_ARGUMENT;
    double ankle = -c->kp1 * beta - c->ki1 * betad;
    u[0] = drive;
    u[1] = ankle;
    u[2] = ankle;
    u[3] = turntable(c, x);
    break;
  }
  case UC_CTRL_LINEAR:
    for (int i = 0; i < nu; i++) {
      double s = c->u0[i];
      const double* k = c->K + i * UC_NX;
      for (int j = 0; j < UC_NX; j++) s -= k[j] * (x[j] - c->xref[j]);
      u[i] = s;
    }
    break;
  default:
    return UC_ERR_ARGUMENT;
  }
  return ucu_all_finite(u, nu) ? UC_OK : UC_ERR_NONFINITE;
}
