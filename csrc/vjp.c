/* vjp.c -- reverse mode of one control step: the exact vector-Jacobian
 * product in the differentiable state s = (x0, y0, z) (UC_NS = 12), for one
 * env (uc_step_vjp) and for many at the step's lane width (the batch's
 * uc_batch_step_vjp). The adjoint itself is vjp_lanes.h's, built with the
 * step in each lanes_*.c; this file checks, pads and dispatches, as
 * jacobian.c does for the forward mode. docs/gradients.md derives it. */
#include "internal.h"

#include <string.h>

/* the torques' generalized forces, Qu (11 x 6, row-major): column j is
 * uc_actuate of the unit torque j */
static void torque_map(ucActuation act, int nu, double* Qu)
{
  memset(Qu, 0, sizeof(double) * UC_NQ * 6);
  for (int j = 0; j < nu; j++) {
    double e[6] = {0}, Qj[UC_NQ];
    e[j] = 1;
    uc_actuate(act, e, Qj);
    for (int i = 0; i < UC_NQ; i++) Qu[i * 6 + j] = Qj[i];
  }
}

typedef struct {
  const char* name;
  int width;
  uci_vjp_group_fn group;
} VjpPath;
static const VjpPath PATHS[] = {
  {"scalar", 1, ucl1_vjp_group},
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
  {"avx2", 4, ucl4_vjp_group},
  {"avx512", 8, ucl8_vjp_group},
#elif defined(__aarch64__) && (defined(__GNUC__) || defined(__clang__))
  {"neon", 2, ucl2_vjp_group},
#endif
};
enum { NPATHS = sizeof PATHS / sizeof PATHS[0] };

static int chosen_path(void)
{
  const char* name = uci_lanes()->name;
  for (int k = 0; k < NPATHS; k++)
    if (!strcmp(name, PATHS[k].name)) return k;
  return 0;
}

ucStatus uc_step_vjp(const ucModel* m, ucActuation act, const double* x, const double* u,
                     double dt, int substeps, const double* g, double* x_next, double* gs,
                     double* gu)
{
  if (!m || !x || !u || !g || !gs || !gu) return UC_ERR_ARGUMENT;
  int32_t st;
  uciVjpOut out = {x_next, gs, gu};
  uci_step_vjp_lanes(1, act, &m, &x, &u, &g, dt, substeps, &out, &st);
  return (ucStatus)st;
}

void uci_step_vjp_lanes(int k, ucActuation act, const ucModel* const* ms, const double* const* xs,
                        const double* const* us, const double* const* gs, double dt,
                        int substeps, const uciVjpOut* out, int32_t* st)
{
  int nu = uc_actuation_size(act);
  if (!(dt > 0) || substeps < 1 || nu == 0 || nu > 6) {
    for (int l = 0; l < k; l++) st[l] = UC_ERR_ARGUMENT;
    return;
  }
  double Qu[UC_NQ * 6];
  torque_map(act, nu, Qu);
  const int top = k == 1 ? 0 : chosen_path();
  const ucModel* mp[UCI_MAX_LANES];
  const double *xp[UCI_MAX_LANES], *Qp[UCI_MAX_LANES], *gp[UCI_MAX_LANES];
  double Q[UCI_MAX_LANES][UC_NQ], pad_gx[UC_NS], pad_gu[6];
  uciVjpOut op[UCI_MAX_LANES];
  int idx[UCI_MAX_LANES], g = 0;
  int32_t stl[UCI_MAX_LANES];
  for (int i = 0; i <= k; i++) {
    if (i < k) {
      st[i] = ucu_all_finite(xs[i], UC_NX) && ucu_all_finite(us[i], nu) &&
                      ucu_all_finite(gs[i], UC_NS)
                  ? UC_OK
                  : UC_ERR_NONFINITE;
      if (st[i] == UC_OK) {
        idx[g] = i;
        mp[g] = ms[i];
        xp[g] = xs[i];
        gp[g] = gs[i];
        uc_actuate(act, us[i], Q[g]);
        Qp[g] = Q[g];
        op[g] = out[i];
        g++;
      }
    }
    if (g == PATHS[top].width || (i == k && g > 0)) {
      /* a partial group: the narrowest path that holds it, padded with
       * copies of its first env whose results go to scratch */
      int p = top;
      while (p > 0 && g <= PATHS[p - 1].width) p--;
      for (int l = g; l < PATHS[p].width; l++) {
        mp[l] = mp[0];
        xp[l] = xp[0];
        Qp[l] = Qp[0];
        gp[l] = gp[0];
        op[l] = (uciVjpOut){NULL, pad_gx, pad_gu};
      }
      PATHS[p].group(mp, xp, Qp, gp, Qu, nu, dt, substeps, op, stl);
      for (int l = 0; l < g; l++) st[idx[l]] = stl[l];
      g = 0;
    }
  }
}
