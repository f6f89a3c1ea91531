/* model.c -- Table 1 defaults, parameter validation, derived constants. */
#include "internal.h"

#include <math.h>

_Static_assert(sizeof(ucParams) == UC_NPARAM * sizeof(double),
               "ucParams must be a packed array of doubles: Python passes it as one");

ucParams uc_default_params(void)
{
  ucParams p = {
    .m_w = 1.0, .m_b = 3.5, .m_1 = 0.5, .m_2 = 0.5, .m_t = 2.0,
    .e1 = 0.43, .e2 = 0.215, .e3 = 0.12, .e4 = 0.215, .e5 = 0.33, .e6 = 0.66,
    .r_w = 0.20, .r_t = 0.4,
    .I_w = {0.014, 0.029, 0.014},
    .I_b = {0.032, 0.033, 0.0012},
    .I_1 = {0.0, 0.0077, 0.0077},
    /* the paper prints (0, .0077, .0077); a shank lies along its own z */
    .I_2 = {0.0077, 0.0077, 0.0},
    .I_t = {0.108, 0.108, 0.216},
    .f_psi = 0.25, .f_alpha = 0.25, .f_beta = 0.15,
    .f_th1 = 0.15, .f_th2 = 0.15, .f_th3 = 0.15, .f_th4 = 0.15, .f_eta = 0.2,
    .g = 9.81,
  };
  return p;
}

ucStatus uc_model_init(ucModel* m, const ucParams* p)
{
  const double* v = (const double*)p;
  for (int i = 0; i < UC_NPARAM; i++)
    if (!isfinite(v[i])) return UC_ERR_PARAM;
  if (p->m_w <= 0 || p->m_b <= 0 || p->m_1 <= 0 || p->m_2 <= 0 || p->m_t <= 0) return UC_ERR_PARAM;
  if (p->e1 <= 0 || p->e2 <= 0 || p->e3 <= 0 || p->e4 <= 0 || p->r_w <= 0) return UC_ERR_PARAM;
  if (p->e5 < 0 || p->e6 < 0 || p->r_t < 0) return UC_ERR_PARAM;
  for (int i = 13; i < UC_NPARAM - 1; i++) /* inertias and friction */
    if (v[i] < 0) return UC_ERR_PARAM;

  /* the hip-pedal distance ranges over [e1 - e3, e1 + e3] as psi - beta
   * turns; a knee exists, neither straight nor folded, only strictly inside
   * (|2 e2 - 2 e4|, 2 e2 + 2 e4) */
  double lo = p->e1 - p->e3, hi = p->e1 + p->e3;
  if (!(lo > fabs(2 * p->e2 - 2 * p->e4) && hi < 2 * p->e2 + 2 * p->e4)) return UC_ERR_ASSEMBLY;

  m->p = *p;
  for (int i = 0; i < UC_NQ; i++) m->friction[i] = 0;
  m->friction[UC_PSI] = p->f_psi;
  m->friction[UC_ALPHA] = p->f_alpha;
  m->friction[UC_BETA] = p->f_beta;
  m->friction[UC_TH1] = p->f_th1;
  m->friction[UC_TH2] = p->f_th2;
  m->friction[UC_TH3] = p->f_th3;
  m->friction[UC_TH4] = p->f_th4;
  m->friction[UC_ETA] = p->f_eta;
  double c = (4 * p->e4 * p->e4 + p->e1 * p->e1 - 4 * p->e2 * p->e2) / (4 * p->e1 * p->e4);
  /* lengths whose squares overflow (or underflow to 0/0) describe no robot */
  if (!isfinite(c)) return UC_ERR_PARAM;
  m->rho0 = acos(c < -1 ? -1 : (c > 1 ? 1 : c));
  m->proj_iter = 12;
  m->proj_tol = 1e-13;
  return UC_OK;
}
