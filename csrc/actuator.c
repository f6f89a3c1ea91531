/* actuator.c -- motor torques to generalized forces, per actuation pattern. */
#include "internal.h"

#include <string.h>

int uc_actuation_size(ucActuation act)
{
  switch (act) {
  case UC_ACT_PATTERN1: return 3;
  case UC_ACT_PATTERN2: return 4;
  case UC_ACT_ALL: return 6;
  }
  return 0;
}

void uc_actuate(ucActuation act, const double* u, double* Q)
{
  memset(Q, 0, sizeof(double) * UC_NQ);
  double tau_psi = 0;
  switch (act) {
  case UC_ACT_PATTERN1:
    Q[UC_TH1] = u[0];
    Q[UC_TH3] = u[1];
    Q[UC_ETA] = u[2];
    break;
  case UC_ACT_PATTERN2:
    tau_psi = u[0];
    Q[UC_TH2] = u[1];
    Q[UC_TH4] = u[2];
    Q[UC_ETA] = u[3];
    break;
  case UC_ACT_ALL:
    tau_psi = u[0];
    Q[UC_TH1] = u[1];
    Q[UC_TH2] = u[2];
    Q[UC_TH3] = u[3];
    Q[UC_TH4] = u[4];
    Q[UC_ETA] = u[5];
    break;
  }
  /* the wheel motor's stator is the body: its reaction pitches the body */
  Q[UC_PSI] += tau_psi;
  Q[UC_BETA] -= tau_psi;
}

void uci_torque_columns(ucActuation act, int nu, double* T, int ld, int c0)
{
  memset(T, 0, sizeof(double) * UC_NQ * (size_t)ld);
  for (int j = 0; j < nu; j++) {
    double e[6] = {0}, Qj[UC_NQ];
    e[j] = 1;
    uc_actuate(act, e, Qj);
    for (int i = 0; i < UC_NQ; i++) T[i * ld + c0 + j] = Qj[i];
  }
}
