/* model.c -- Table 1 defaults, parameter validation, derived constants. */
#include "internal.h"

#include <math.h>
#include <stddef.h>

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

/* the layout of ucParams and the range of each slot: > 0 (masses, the lengths
 * the loops need), >= 0 (offsets, drawing radius, inertias, friction), any
 * finite value (gravity) */
enum { RULE_POSITIVE, RULE_NONNEGATIVE, RULE_FINITE };
static const struct {
  const char* name;
  int rule;
} PARAM_SLOTS[UC_NPARAM] = {
  {"m_w", RULE_POSITIVE}, {"m_b", RULE_POSITIVE}, {"m_1", RULE_POSITIVE},
  {"m_2", RULE_POSITIVE}, {"m_t", RULE_POSITIVE}, {"e1", RULE_POSITIVE},
  {"e2", RULE_POSITIVE}, {"e3", RULE_POSITIVE}, {"e4", RULE_POSITIVE},
  {"e5", RULE_NONNEGATIVE}, {"e6", RULE_NONNEGATIVE}, {"r_w", RULE_POSITIVE},
  {"r_t", RULE_NONNEGATIVE},
  {"I_w[0]", RULE_NONNEGATIVE}, {"I_w[1]", RULE_NONNEGATIVE}, {"I_w[2]", RULE_NONNEGATIVE},
  {"I_b[0]", RULE_NONNEGATIVE}, {"I_b[1]", RULE_NONNEGATIVE}, {"I_b[2]", RULE_NONNEGATIVE},
  {"I_1[0]", RULE_NONNEGATIVE}, {"I_1[1]", RULE_NONNEGATIVE}, {"I_1[2]", RULE_NONNEGATIVE},
  {"I_2[0]", RULE_NONNEGATIVE}, {"I_2[1]", RULE_NONNEGATIVE}, {"I_2[2]", RULE_NONNEGATIVE},
  {"I_t[0]", RULE_NONNEGATIVE}, {"I_t[1]", RULE_NONNEGATIVE}, {"I_t[2]", RULE_NONNEGATIVE},
  {"f_psi", RULE_NONNEGATIVE}, {"f_alpha", RULE_NONNEGATIVE}, {"f_beta", RULE_NONNEGATIVE},
  {"f_th1", RULE_NONNEGATIVE}, {"f_th2", RULE_NONNEGATIVE}, {"f_th3", RULE_NONNEGATIVE},
  {"f_th4", RULE_NONNEGATIVE}, {"f_eta", RULE_NONNEGATIVE}, {"g", RULE_FINITE},
};
_Static_assert(offsetof(ucParams, I_w) == 13 * sizeof(double) &&
                   offsetof(ucParams, f_psi) == 28 * sizeof(double) &&
                   offsetof(ucParams, g) == 36 * sizeof(double),
               "PARAM_SLOTS follows the order of ucParams");

const char* uc_param_name(int k)
{
  return k >= 0 && k < UC_NPARAM ? PARAM_SLOTS[k].name : NULL;
}

const char* uc_param_rule(int k)
{
  static const char* rules[] = {"> 0", ">= 0", "finite"};
  return k >= 0 && k < UC_NPARAM ? rules[PARAM_SLOTS[k].rule] : NULL;
}

ucStatus uc_params_check(const ucParams* p, int* bad)
{
  const double* v = (const double*)p;
  for (int i = 0; i < UC_NPARAM; i++) {
    int rule = PARAM_SLOTS[i].rule;
    if (!isfinite(v[i]) || (rule == RULE_POSITIVE && !(v[i] > 0)) ||
        (rule == RULE_NONNEGATIVE && !(v[i] >= 0))) {
      if (bad) *bad = i;
      return UC_ERR_PARAM;
    }
  }
  /* the hip-pedal distance ranges over [e1 - e3, e1 + e3] as psi - beta
   * turns; a knee exists, neither straight nor folded, only strictly inside
   * (|2 e2 - 2 e4|, 2 e2 + 2 e4) */
  double lo = p->e1 - p->e3, hi = p->e1 + p->e3;
  if (!(lo > fabs(2 * p->e2 - 2 * p->e4) && hi < 2 * p->e2 + 2 * p->e4)) return UC_ERR_ASSEMBLY;
  /* lengths whose squares overflow (or underflow to 0/0) describe no robot */
  double c = (4 * p->e4 * p->e4 + p->e1 * p->e1 - 4 * p->e2 * p->e2) / (4 * p->e1 * p->e4);
  if (!isfinite(c)) {
    if (bad) *bad = 5; /* e1 */
    return UC_ERR_PARAM;
  }
  return UC_OK;
}

static const char* const STATUS_TABLE[UC_NSTATUS][2] = {
  {"ok", "healthy"},
  {"nonfinite", "a state, torque or result became non-finite (NaN or inf)"},
  {"solve", "the mass matrix or constraint Schur complement is not positive definite (the "
            "coordinates are singular at |gamma| = pi/2)"},
  {"projection", "loop closure could not be restored after a step, or the step diverged (a "
                 "thigh or shank turned by more than pi in it)"},
  {"fell", "|gamma| or |beta| passed the tilt limit"},
  {"param", "params out of range (masses and lengths > 0; inertias and friction >= 0; all "
            "finite)"},
  {"assembly", "the leg loops cannot close for every crank angle (need |2 e2 - 2 e4| < e1 - e3 "
               "and e1 + e3 < 2 e2 + 2 e4)"},
  {"argument", "a bad size, time step or count"},
  {"memory", "an allocation failed"},
  {"interrupted", "the call was stopped early by an interrupt (Ctrl-C) between chunks of work"},
};

const char* uc_status_name(int st)
{
  return st >= 0 && st < UC_NSTATUS ? STATUS_TABLE[st][0] : NULL;
}

const char* uc_status_meaning(int st)
{
  return st >= 0 && st < UC_NSTATUS ? STATUS_TABLE[st][1] : NULL;
}

ucStatus uc_model_init(ucModel* m, const ucParams* p)
{
  ucStatus st = uc_params_check(p, NULL);
  if (st != UC_OK) return st;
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
  m->rho0 = acos(c < -1 ? -1 : (c > 1 ? 1 : c));
  m->proj_iter = 12;
  m->proj_tol = 1e-13;
  return UC_OK;
}
