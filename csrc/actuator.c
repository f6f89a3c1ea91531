/* actuator.c -- motor torques to generalized forces, per actuation pattern. */
#include "internal.h"

#include <string.h>

/* the joint each torque of u drives, in u's order (unicycle.h's ucActuation); wheel: u[0] is
 * the wheel motor's, on UC_PSI */
static const struct {
  int nu, wheel;
  int joint[6];
} actuations[] = {
  [UC_ACT_PATTERN1] = {3, 0, {UC_TH1, UC_TH3, UC_ETA}},
  [UC_ACT_PATTERN2] = {4, 1, {UC_PSI, UC_TH2, UC_TH4, UC_ETA}},
  [UC_ACT_ALL] = {6, 1, {UC_PSI, UC_TH1, UC_TH2, UC_TH3, UC_TH4, UC_ETA}},
};

static int size_of(ucActuation act) /* uc_actuation_size, inlined within this file */
{
  return (unsigned)act < sizeof actuations / sizeof actuations[0] ? actuations[act].nu : 0;
}

int uc_actuation_size(ucActuation act)
{
  return size_of(act);
}

/* inline, and called with each constant act: the compiler unrolls each pattern's loop
 * (the single env's step calls this once a step) */
static inline void actuate(ucActuation act, const double* u, double* Q)
{
  memset(Q, 0, sizeof(double) * UC_NQ);
  const int wheel = actuations[act].wheel;
  for (int j = wheel; j < actuations[act].nu; j++) Q[actuations[act].joint[j]] = u[j];
  if (wheel) { /* the wheel motor's stator is the body: its reaction pitches the body */
    Q[UC_PSI] += u[0];
    Q[UC_BETA] -= u[0];
  }
}

void uc_actuate(ucActuation act, const double* u, double* Q)
{
  switch (act) {
  case UC_ACT_PATTERN1: actuate(UC_ACT_PATTERN1, u, Q); return;
  case UC_ACT_PATTERN2: actuate(UC_ACT_PATTERN2, u, Q); return;
  case UC_ACT_ALL: actuate(UC_ACT_ALL, u, Q); return;
  }
  memset(Q, 0, sizeof(double) * UC_NQ);
}

void uci_torque_columns(ucActuation act, int nu, double* T, int ld, int c0)
{
  memset(T, 0, sizeof(double) * UC_NQ * (size_t)ld);
  if (nu > size_of(act)) nu = size_of(act);
  for (int j = 0; j < nu; j++) {
    const int i = actuations[act].joint[j];
    T[i * ld + c0 + j] = 1.0;
    if (i == UC_PSI) T[UC_BETA * ld + c0 + j] = -1.0; /* uc_actuate's reaction */
  }
}
