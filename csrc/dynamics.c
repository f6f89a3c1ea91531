/* dynamics.c -- M(q), h(q, qd) and energy; the heavy parts are generated. */
#include "internal.h"

#include <string.h>

#include <math.h>

/* the generated code writes the upper triangle's structural non-zeros */
static void symmetrize(double* M, int n)
{
  for (int i = 0; i < n; i++)
    for (int j = 0; j < i; j++) M[i * n + j] = M[j * n + i];
}

void uc_mass_bias(const ucModel* m, const double* q, const double* qd, double* M, double* h)
{
  double sc[UC_NTRIG];
  uci_trig(q, sc);
  memset(M, 0, sizeof(double) * UC_NQ * UC_NQ);
  ucg_mass_bias(&m->p, sc, qd, M, h);
  symmetrize(M, UC_NQ);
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
  double M[UC_NQ * UC_NQ], V, sc[UC_NTRIG];
  uc_mass_matrix(m, q, M);
  uci_trig(q, sc);
  ucg_potential(&m->p, sc, &V);
  double T = 0;
  for (int i = 0; i < UC_NQ; i++) {
    double row = 0;
    for (int j = 0; j < UC_NQ; j++) row += M[i * UC_NQ + j] * qd[j];
    T += qd[i] * row;
  }
  return 0.5 * T + V;
}
