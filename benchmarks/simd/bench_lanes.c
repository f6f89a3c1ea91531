/* bench_lanes.c -- W scalar calls of the generated kernel against one W-lane call
 * (built by benchmarks/simd/experiment.py, which generates the lane kernel). */
#define _POSIX_C_SOURCE 200809L
#include "internal.h"
#include <stdio.h>
#include <string.h>
#include <time.h>
void ucg_mass_bias9_lanes(const ucParams* p, const double (*sc)[18], const double (*qd)[11], double (*M)[81], double (*h)[9]);
static double now(void){struct timespec t; clock_gettime(CLOCK_MONOTONIC,&t); return t.tv_sec+1e-9*t.tv_nsec;}
int main(void){
  ucParams p = uc_default_params(); ucModel m; uc_model_init(&m,&p);
  double sc[W][18], qd[W][11], M[W][81], h[W][9], M2[W][81], h2[W][9];
  for (int l=0;l<W;l++){ double q[11]; uc_assemble(&m, 0.1*l, 0.05*l, 0.2, 0.03*l, 0.4, 0,0,q); uci_trig(q, sc[l]); for(int k=0;k<11;k++) qd[l][k]=0.1*k+0.01*l; }
  int N=200000; double best1=1e9,best2=1e9;
  /* best of 5 after one untimed round (clock ramp-up) */
  for (int r = -1; r < 5; r++) {
    double t = now();
    for (int i = 0; i < N; i++) {
      for (int l = 0; l < W; l++) ucg_mass9(&p, sc[l], M[l]), ucg_bias9(&p, sc[l], qd[l], h[l]);
      __asm__ volatile("" ::: "memory");
    }
    t = now() - t;
    if (r >= 0 && t < best1) best1 = t;
    t = now();
    for (int i = 0; i < N; i++) {
      ucg_mass_bias9_lanes(&p, (const double(*)[18])sc, (const double(*)[11])qd, M2, h2);
      __asm__ volatile("" ::: "memory");
    }
    t = now() - t;
    if (r >= 0 && t < best2) best2 = t;
  }
  int same = !memcmp(M,M2,sizeof M) && !memcmp(h,h2,sizeof h);
  printf("W=%d scalar %.1f ns/env, lanes %.1f ns/env, speed-up %.2fx, bit-identical %s\n", W, best1/N/W*1e9, best2/N/W*1e9, best1/best2, same?"yes":"NO");
  return 0; }
