/* dynamics.c -- M(q), h(q, qd) and energy; the heavy parts are generated. */
#include "internal.h"

#include <string.h>

void uc_mass_bias(const ucModel* m, const double* q, const double* qd, double* M, double* h)
{
  /* the generated code writes the upper triangle's structural non-zeros */
  memset(M, 0, sizeof(double) * UC_NQ * UC_NQ);
  ucg_mass_bias(&m->p, q, qd, M, h);
  for (int i = 0; i < UC_NQ; i++)
    for (int j = 0; j < i; j++) M[i * UC_NQ + j] = M[j * UC_NQ + i];
  for (int i = 0; i < UC_NQ; i++) h[i] += m->friction[i] * qd[i];
}

void uc_mass_matrix(const ucModel* m, const double* q, double* M)
{
  double zero[UC_NQ] = {0}, h[UC_NQ];
  uc_mass_bias(m, q, zero, M, h);
}

void uc_bias(const ucModel* m, const double* q, const double* qd, double* h)
{
  double M[UC_NQ * UC_NQ];
  uc_mass_bias(m, q, qd, M, h);
}

double uc_energy(const ucModel* m, const double* q, const double* qd)
{
  double M[UC_NQ * UC_NQ], V;
  uc_mass_matrix(m, q, M);
  ucg_potential_terms(&m->p, q, &V);
  double T = 0;
  for (int i = 0; i < UC_NQ; i++) {
    double row = 0;
    for (int j = 0; j < UC_NQ; j++) row += M[i * UC_NQ + j] * qd[j];
    T += qd[i] * row;
  }
  return 0.5 * T + V;
}
