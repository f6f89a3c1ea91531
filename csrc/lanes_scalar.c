/* lanes_scalar.c -- lane_step.h at one lane: the scalar step (uc_step's dense
 * path) and the sines and cosines every scalar function uses (uci_trig),
 * the same arithmetic as every lane of the vector builds. */
#define UCL_W 1
#define UCL_FN(name) ucl1_##name
#include "lane_step.h"

void uci_trig(const double* q, double* sc)
{
  ucl1_trig(q, sc);
}

void ucu_sincos(double x, double* s, double* c)
{
  ucl1_sincos(x, s, c);
}
