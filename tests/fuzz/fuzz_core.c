/* fuzz_core.c -- libFuzzer harness for the C core.
 *
 * The input bytes are decoded into a parameter set (Table 1 with some
 * fields replaced), a state (assembled from seven coordinates, or 22 raw
 * numbers, or an assembled one with a few entries overwritten), motor
 * torques or raw generalized forces, a time step and a substep count. Every
 * public function of the core then runs on them, and the documented
 * contracts are checked; a broken contract aborts, which the fuzzer reports
 * as a crash. Memory errors and undefined behaviour are caught by building
 * with -fsanitize=fuzzer,address,undefined (tests/fuzz/run.sh).
 *
 * Contracts checked (unicycle.h):
 *  - uc_model_init returns UC_OK, UC_ERR_PARAM or UC_ERR_ASSEMBLY, and UC_OK
 *    only for finite, physical parameters;
 *  - every status returned is a ucStatus;
 *  - uc_accelerations: UC_OK means finite qdd and lam;
 *  - uc_project: UC_OK means a finite state with loop residual <= proj_tol;
 *  - uc_step: UC_OK means a finite state on the constraints; any failure
 *    leaves x bit-for-bit unchanged;
 *  - the batch's lane group (AVX-512, AVX2 or one lane, as dispatched) gives
 *    the fuzzed env uc_step's status and bits in every lane position and
 *    leaves clean envs in the other lanes bit-identical to their own step;
 *  - uc_assemble of moderate angles closes the loops;
 *  - uc_step_jacobians fails where uc_step does (and on bad arguments),
 *    else gives finite A, B, P and uc_step's end state to the bit; the
 *    Jacobian lanes (as dispatched) give the fuzzed env those bits in every
 *    lane position and clean envs beside it their own;
 *    uc_acceleration_jacobians gives uc_accelerations' qdd to the bit;
 *  - uc_step_vjp fails where uc_step does (and on bad arguments, or a
 *    non-finite cotangent), else gives finite gs, gu, uc_step's end state to
 *    the bit and, where the Jacobians exist, (A, B, P)^T g to 1e-6 of
 *    sum |J| |g|; its lanes (as dispatched) give the fuzzed env those bits in
 *    every lane position and clean envs beside it their own;
 *  - the task kernel (task.c), for any task uc_task_check accepts: torques
 *    are refused exactly when an action is not finite, and are within the
 *    limits; observations are within +-obs_high and, like the reward (<= 1),
 *    not NaN for finite inputs below 1e150 in magnitude;
 *  - the trajectory optimizer (plan.c), for any problem uc_plan_check accepts:
 *    UC_OK means a finite iterate strictly inside its torque and tilt bounds;
 *    horizons of 0..8 steps and, one input in 16, 9..39;
 *  - every KKT solver (LDL, KLU, Riccati) on the same linearization: UC_OK means
 *    a step whose componentwise backward error, recomputed here from
 *    uc_plan_kkt_export's matrix and right-hand side, is <= 1e-8 (the core's
 *    kkt_error agrees), and a well-formed export (column pointers, rows);
 *  - uc_batch_step of 1..320 envs over 1..3 worker threads, dense or KLU, the
 *    fuzzed env among clean, frozen and reset ones: each env bit for bit what
 *    uc_env_step gives it alone (state, time, status), reset envs at their
 *    reset state, frozen ones untouched;
 *  - the task in lanes over that batch: uc_task_load_f32 gives uc_task_load's
 *    torques of the widened actions to the bit; uc_task_step refuses a non-finite
 *    action with nothing changed, else gives each env the single-env functions'
 *    state, observation, reward, flags and step count (uc_env_step,
 *    uc_task_torques, uc_task_observe, uc_task_reward, uc_task_fallen) bit for bit;
 *  - the differentiable step over that batch (uc_batch_step_diff, the assembly
 *    fused with the step in lanes) on the 12-states of its states: each env's
 *    status and 12-state bit for bit uc_full_state then the dense uc_env_step
 *    (NaN rows where it fails), the batch's states untouched;
 *  - the paths (path.c, path_spline.c), on the input's bytes read again as a path (a
 *    line, circle, figure-eight or spline of up to 48 points, any numbers, repeated
 *    points): a constructor accepts exactly the finite, in-range input (a spline's
 *    accepted points have no two consecutive closer than 1e-6 m and a table within
 *    UC_PATH_MAX_TABLE) and refuses with a reason naming the argument, leaving nothing
 *    allocated; uc_path_eval_n refuses exactly a non-finite arc length or answer; uc_path_errors
 *    refuses bad points, hints and windows without evaluating, else stays within its
 *    stated evaluations; a circle's or figure-eight's point at any finite arc length is
 *    finite (laps beyond a double's count too); moderate paths (radius >= 1 um, spline
 *    points below 1e150 m) and inputs give finite answers.
 *
 * Without -DUC_LIBFUZZER the file has a main() that replays the inputs named
 * on the command line (files or directories), so the corpus also runs under
 * gcc, valgrind or a debugger. */
#include "unicycle.h"
#include "internal.h" /* the lane groups */

#include <dirent.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

typedef struct {
  const uint8_t* p;
  size_t n;
} Reader;

static uint8_t rd_u8(Reader* r)
{
  if (!r->n) return 0;
  r->n--;
  return *r->p++;
}

static double rd_raw(Reader* r)
{
  double v = 0;
  if (r->n < sizeof v) {
    r->n = 0;
    return 0;
  }
  memcpy(&v, r->p, sizeof v);
  r->p += sizeof v;
  r->n -= sizeof v;
  return v;
}

/* a number around `scale`: mostly moderate, sometimes raw bits or one of
 * the values that break numerics */
static double rd_value(Reader* r, double scale)
{
  static const double special[8] = {NAN, INFINITY, -INFINITY, 1e308, -1e308, 5e-324, -0.0,
                                    1.5707963267948966};
  uint8_t tag = rd_u8(r);
  uint8_t lo = rd_u8(r), hi = rd_u8(r);
  int16_t s = (int16_t)(lo | (hi << 8));
  double unit = s / 32768.0;
  switch (tag & 7) {
  case 0: return 0;
  case 1: return scale * unit;
  case 2: return 10 * scale * unit;
  case 3: return 1e3 * scale * unit;
  case 4: return scale * unit * pow(10, (tag >> 3) % 24);
  case 5: return rd_raw(r);
  case 6: return special[(tag >> 3) & 7];
  default: return 0.1 * scale * unit;
  }
}

static int valid_status(ucStatus st)
{
  return st >= UC_OK && st <= UC_ERR_ARGUMENT;
}

/* the same bits, or both NaN (a NaN's payload and sign may differ between paths) */
static int same(double a, double b)
{
  return (isnan(a) && isnan(b)) || memcmp(&a, &b, sizeof a) == 0;
}

static double max_abs(const double* x, int n)
{
  double r = 0;
  for (int i = 0; i < n; i++) r = fmax(r, fabs(x[i]));
  return r;
}

static int finite(const double* x, int n)
{
  for (int i = 0; i < n; i++)
    if (!isfinite(x[i])) return 0;
  return 1;
}

/* an input whose first byte is this is a RideCommands schedule section (check_task_schedule) */
#define UC_FUZZ_SCHEDULE 0xC5
/* and this, a path task section (check_task_path) */
#define UC_FUZZ_PATH_TASK 0xC6

#define REQUIRE(cond)                                                              \
  do {                                                                             \
    if (!(cond)) {                                                                 \
      fprintf(stderr, "fuzz_core: contract broken at %s:%d: %s\n", __FILE__, __LINE__, \
              #cond);                                                              \
      abort();                                                                     \
    }                                                                              \
  } while (0)

static int decode_model(Reader* r, ucModel* m)
{
  ucParams p = uc_default_params();
  double* v = (double*)&p;
  int changes = rd_u8(r) % 6;
  for (int k = 0; k < changes; k++) {
    int i = rd_u8(r) % UC_NPARAM;
    uint8_t how = rd_u8(r);
    if (how & 1)
      v[i] = rd_value(r, 1.0); /* anything, often non-physical */
    else
      v[i] *= 1 + 0.5 * ((int8_t)rd_u8(r)) / 128.0; /* within +-50 %: mostly valid */
  }
  ucStatus st = uc_model_init(m, &p);
  REQUIRE(st == UC_OK || st == UC_ERR_PARAM || st == UC_ERR_ASSEMBLY);
  if (st != UC_OK) return 0;
  REQUIRE(finite(v, UC_NPARAM));
  REQUIRE(p.m_w > 0 && p.m_b > 0 && p.m_1 > 0 && p.m_2 > 0 && p.m_t > 0);
  REQUIRE(isfinite(m->rho0));
  return 1;
}

static void decode_state(Reader* r, const ucModel* m, double* x)
{
  uint8_t mode = rd_u8(r) % 3;
  if (mode == 1) {
    for (int i = 0; i < UC_NX; i++) x[i] = rd_value(r, 1.0);
    return;
  }
  double a[7];
  for (int i = 0; i < 7; i++) a[i] = rd_value(r, 1.0);
  ucStatus st = uc_assemble(m, a[0], a[1], a[2], a[3], a[4], a[5], a[6], x);
  REQUIRE(st == UC_OK || st == UC_ERR_NONFINITE);
  if (st != UC_OK) {
    memset(x, 0, sizeof(double) * UC_NX);
    REQUIRE(uc_assemble(m, 0, 0, 0, 0, 0, 0, 0, x) == UC_OK);
  } else if (max_abs(a, 2) < 1e3) {
    double c[UC_NLOOP];
    uc_loop_residual(m, x, c);
    REQUIRE(max_abs(c, UC_NLOOP) < 1e-9);
  }
  double* qd = x + UC_NQ;
  memset(qd, 0, sizeof(double) * UC_NQ);
  static const int free_idx[UC_NFREE] = {UC_PSI, UC_ALPHA, UC_GAMMA, UC_BETA, UC_ETA};
  for (int i = 0; i < UC_NFREE; i++) qd[free_idx[i]] = rd_value(r, 3.0);
  st = uc_complete_velocity(m, x, qd);
  REQUIRE(valid_status(st));
  if (mode == 2) {
    int k = 1 + rd_u8(r) % 3;
    for (int i = 0; i < k; i++) x[rd_u8(r) % UC_NX] = rd_value(r, 1.0);
  }
}

/* Q raw (returns 0) or from torques u of pattern *act (returns 1) */
static int decode_forces(Reader* r, double* Q, ucActuation* act, double* u)
{
  uint8_t mode = rd_u8(r);
  if (mode & 1) {
    for (int i = 0; i < UC_NQ; i++) Q[i] = rd_value(r, 10.0);
    return 0;
  }
  *act = (ucActuation)((mode >> 1) % 4); /* 3 is not a pattern */
  for (int i = 0; i < 6; i++) u[i] = rd_value(r, 10.0);
  int nu = uc_actuation_size(*act);
  REQUIRE(nu == 0 || nu == 3 || nu == 4 || nu == 6);
  uc_actuate(*act, u, Q);
  return 1;
}

/* the Jacobian lanes at the chosen width (lanes/jacobian.inl: AVX-512, AVX2 or
 * one lane) with the fuzzed env in every lane position beside clean envs:
 * the fuzzed lane gives uc_step_jacobians' status and bits (sj, xn, A, B,
 * P), the clean lanes their own, whatever the fuzzed one does */
static void check_jacobian_lanes(const ucModel* m, const double* x0, ucActuation act,
                                 const double* u, double dt, int substeps, ucStatus sj,
                                 const double* xn, const double* A, const double* B,
                                 const double* P)
{
  enum { NA = UC_NZ * UC_NZ, NB = UC_NZ * 6, NP = 2 * (UC_NZ + 6) };
  int w = uci_lanes()->width, nu = uc_actuation_size(act);
  double clean[UC_NX] = {0}, u0[6] = {0}, cx[UC_NX], cA[NA], cB[NB], cP[NP];
  REQUIRE(uc_assemble(m, 0.3, 0.02, 0, 0.01, 0, 0, 0, clean) == UC_OK);
  ucStatus sc = uc_step_jacobians(m, act, clean, u0, dt, substeps, cx, cA, cB, cP);
  for (int pos = 0; pos < w; pos++) {
    const ucModel* ms[UCI_MAX_LANES];
    const double *xs[UCI_MAX_LANES], *us[UCI_MAX_LANES];
    uciJacOut out[UCI_MAX_LANES];
    double ox[UCI_MAX_LANES][UC_NX], oA[UCI_MAX_LANES][NA], oB[UCI_MAX_LANES][NB];
    double oP[UCI_MAX_LANES][NP];
    int32_t st[UCI_MAX_LANES];
    for (int l = 0; l < w; l++) {
      ms[l] = m;
      xs[l] = l == pos ? x0 : clean;
      us[l] = l == pos ? u : u0;
      out[l] = (uciJacOut){ox[l], oA[l], oB[l], oP[l], NULL};
    }
    uci_step_jacobians_lanes(w, act, ms, xs, us, dt, substeps, out, st);
    for (int l = 0; l < w; l++) {
      int f = l == pos;
      REQUIRE(st[l] == (int32_t)(f ? sj : sc));
      if (st[l] != UC_OK) continue;
      REQUIRE(memcmp(ox[l], f ? xn : cx, sizeof ox[l]) == 0);
      REQUIRE(memcmp(oA[l], f ? A : cA, sizeof oA[l]) == 0);
      REQUIRE(memcmp(oB[l], f ? B : cB, sizeof(double) * UC_NZ * nu) == 0);
      REQUIRE(memcmp(oP[l], f ? P : cP, sizeof(double) * 2 * (UC_NZ + nu)) == 0);
    }
  }
}

/* the VJP lanes at the chosen width with the fuzzed env in every lane
 * position beside clean envs, as check_jacobian_lanes */
static void check_vjp_lanes(const ucModel* m, const double* x0, ucActuation act, const double* u,
                            const double* g, double dt, int substeps, ucStatus sv,
                            const double* xv, const double* gs, const double* gu)
{
  int w = uci_lanes()->width, nu = uc_actuation_size(act);
  double clean[UC_NX] = {0}, u0[6] = {0}, g0[UC_NS], cx[UC_NX], cs[UC_NS], cu[6];
  for (int i = 0; i < UC_NS; i++) g0[i] = 1.0 - 0.1 * i;
  REQUIRE(uc_assemble(m, 0.3, 0.02, 0, 0.01, 0, 0, 0, clean) == UC_OK);
  ucStatus sc = uc_step_vjp(m, act, clean, u0, dt, substeps, g0, cx, cs, cu);
  for (int pos = 0; pos < w; pos++) {
    const ucModel* ms[UCI_MAX_LANES];
    const double *xs[UCI_MAX_LANES], *us[UCI_MAX_LANES], *gp[UCI_MAX_LANES];
    uciVjpOut out[UCI_MAX_LANES];
    double ox[UCI_MAX_LANES][UC_NX], os[UCI_MAX_LANES][UC_NS], ou[UCI_MAX_LANES][6];
    int32_t st[UCI_MAX_LANES];
    for (int l = 0; l < w; l++) {
      ms[l] = m;
      xs[l] = l == pos ? x0 : clean;
      us[l] = l == pos ? u : u0;
      gp[l] = l == pos ? g : g0;
      out[l] = (uciVjpOut){ox[l], os[l], ou[l], NULL};
    }
    uci_step_vjp_lanes(w, act, ms, xs, us, gp, dt, substeps, out, st);
    for (int l = 0; l < w; l++) {
      int f = l == pos;
      REQUIRE(st[l] == (int32_t)(f ? sv : sc));
      if (st[l] != UC_OK) continue;
      REQUIRE(memcmp(ox[l], f ? xv : cx, sizeof ox[l]) == 0);
      REQUIRE(memcmp(os[l], f ? gs : cs, sizeof os[l]) == 0);
      REQUIRE(memcmp(ou[l], f ? gu : cu, sizeof(double) * nu) == 0);
    }
  }
}

/* x on the constraint manifold to rounding: loops closed, A(q) qd = 0 (scaled by the rates) */
static int consistent(const ucModel* m, const double* x)
{
  double c[4], A[6 * UC_NQ], scale = 1;
  uc_loop_residual(m, x, c);
  for (int i = 0; i < 4; i++)
    if (!(fabs(c[i]) <= 1e-10)) return 0;
  uc_constraint_jacobian(m, x, A);
  for (int j = 0; j < UC_NQ; j++) scale = fmax(scale, fabs(x[UC_NQ + j]));
  for (int i = 0; i < 6; i++) {
    double r = 0;
    for (int j = 0; j < UC_NQ; j++) r += A[i * UC_NQ + j] * x[UC_NQ + j];
    if (!(fabs(r) <= 1e-10 * scale)) return 0;
  }
  return 1;
}

/* whether the two modes' roundings can agree: only where their intermediates are normal
 * numbers. A substep h below 1e-150 s (the fuzzer's subnormal dt, 7.6e-321 s with rates of
 * 1e20 in corpus/regress_vjp_subnormal_dt) makes h times a parameter's effect or a torque's
 * subnormal, whose rounding is absolute (4.9e-324), not relative: the forward and reverse
 * sweeps, which multiply in different orders, then differ by far more than 1e-6 of their
 * products, and the tolerance means nothing. Such a step moves nothing in any case */
static int normal_step(double dt, int substeps) { return dt / substeps >= 1e-150; }

/* the spectral condition number of the mass matrix at q (cyclic Jacobi on the symmetric
 * 11 x 11): the rounding of two algorithms for one derivative differs in proportion to it */
static double mass_condition(const ucModel* m, const double* q)
{
  enum { N = UC_NQ };
  double M[N * N];
  uc_mass_matrix(m, q, M);
  for (int sweep = 0; sweep < 60; sweep++) {
    double off = 0, diag = 0;
    for (int i = 0; i < N; i++)
      for (int j = 0; j < N; j++) *(i == j ? &diag : &off) += M[i * N + j] * M[i * N + j];
    if (!(off > 1e-30 * diag)) break;
    for (int p = 0; p < N; p++)
      for (int r = p + 1; r < N; r++) {
        double apr = M[p * N + r];
        if (apr == 0) continue;
        double th = (M[r * N + r] - M[p * N + p]) / (2 * apr);
        double t = (th >= 0 ? 1 : -1) / (fabs(th) + sqrt(th * th + 1));
        double c = 1 / sqrt(t * t + 1), s = t * c;
        for (int k = 0; k < N; k++) { /* columns p, r */
          double a = M[k * N + p], b = M[k * N + r];
          M[k * N + p] = c * a - s * b, M[k * N + r] = s * a + c * b;
        }
        for (int k = 0; k < N; k++) { /* rows p, r */
          double a = M[p * N + k], b = M[r * N + k];
          M[p * N + k] = c * a - s * b, M[r * N + k] = s * a + c * b;
        }
      }
  }
  double lo = INFINITY, hi = 0;
  for (int i = 0; i < N; i++) lo = fmin(lo, fabs(M[i * N + i])), hi = fmax(hi, fabs(M[i * N + i]));
  return lo > 0 ? hi / lo : INFINITY;
}

/* how far one RKG step of h is outside the method's stability region:
 * h max_i friction_i / M_ii at q (a fuzzed friction of 1e12 beside link
 * inertias of 1e-2 makes it 1e9). Both modes then differentiate a map that
 * amplifies roundings by (1 + s)^2: measured, the VJP against the transposed
 * Jacobians differs by 2e-16 at s <= 0.3, 2e-14 at s = 260, 2e-8 at 2.6e4 and
 * 1.6e-6 at 2.3e9 (seed 36, corpus/vjp_stiff_friction) */
static double stiffness(const ucModel* m, const double* q, double h)
{
  double M[UC_NQ * UC_NQ], s = 0;
  uc_mass_matrix(m, q, M);
  for (int i = 0; i < UC_NQ; i++)
    if (M[i * UC_NQ + i] > 0) s = fmax(s, h * m->friction[i] / M[i * UC_NQ + i]);
  return s;
}

/* reverse mode: fails where uc_step fails (or on bad arguments), else finite
 * cotangents, uc_step's end state, and the transposed Jacobians' product */
static void check_vjp(const ucModel* m, const double* x0, ucActuation act, const double* u,
                      double dt, int substeps, ucStatus ss, const double* xs, ucStatus sj,
                      const double* A, const double* B, const double* P)
{
  int nu = uc_actuation_size(act);
  double g[UC_NS], gs[UC_NS], gu[6], xv[UC_NX];
  for (int i = 0; i < UC_NS; i++) g[i] = (i % 3 ? 1.0 : -0.5) * (1 + 0.25 * i);
  ucStatus sv = uc_step_vjp(m, act, x0, u, dt, substeps, g, xv, gs, gu);
  REQUIRE(valid_status(sv));
  if (!(dt > 0) || substeps < 1 || nu == 0) REQUIRE(sv == UC_ERR_ARGUMENT);
  if (ss != UC_OK) REQUIRE(sv != UC_OK);
  if (sv == UC_OK) {
    REQUIRE(memcmp(xs, xv, sizeof xv) == 0);
    REQUIRE(finite(gs, UC_NS) && finite(gu, nu));
  }
  /* the derivatives are those of the step along the constraint manifold (the seed's
   * tangent is the manifold's at x0): they mean something, and agree, only at a consistent
   * x0. Off it (the loops open, the rates off A qd = 0) each mode differentiates a
   * different extension, so only the statuses and finiteness above are contracts there */
  if (sv == UC_OK && sj == UC_OK && consistent(m, x0) && normal_step(dt, substeps)) {
    /* and both round: by about 1e-16 kappa (measured: <= 0.13 u kappa at kappa ~ 1e3,
     * 1.4e-5 at kappa = 1e15, corpus/vjp_ill_conditioned), and by about 1e-16 (1 + s)^2
     * on a step outside RKG's stability region (stiffness above) */
    double st = 1 + stiffness(m, x0, dt / substeps);
    double tol = 1e-6 + 1e-14 * mass_condition(m, x0) + 1e-15 * st * st;
    int nd = UC_NZ + nu;
    for (int j = 0; j < UC_NS + nu; j++) {
      double want = j < 2 ? g[j] : 0, bound = j < 2 ? fabs(g[j]) : 0;
      if (j >= 2) {
        int c = j - 2;
        for (int i = 0; i < 2; i++) {
          want += g[i] * P[i * nd + c];
          bound += fabs(g[i] * P[i * nd + c]);
        }
        for (int i = 0; i < UC_NZ; i++) {
          double Jic = c < UC_NZ ? A[i * UC_NZ + c] : B[i * nu + c - UC_NZ];
          want += g[2 + i] * Jic;
          bound += fabs(g[2 + i] * Jic);
        }
      }
      double got = j < UC_NS ? gs[j] : gu[j - UC_NS];
      REQUIRE(fabs(got - want) <= tol * bound + 1e-300);
    }
  }
  if (nu > 0) check_vjp_lanes(m, x0, act, u, g, dt, substeps, sv, xv, gs, gu);
}

/* the parameters' reverse mode (uc_step_vjp_params) against their forward Jacobian
 * (uc_step_param_jacobian: another generated kernel, another code path): each fails
 * where the step fails, the state's outputs keep uc_step_vjp's bits, gp and S are
 * finite with r_t's exact zeros, gp = S^T g to the state VJP's tolerance at a consistent
 * start state, and the param VJP lanes give the fuzzed env its bits in every lane
 * position beside clean envs */
static void check_vjp_params(const ucModel* m, const double* x0, ucActuation act,
                             const double* u, double dt, int substeps, ucStatus ss)
{
  int nu = uc_actuation_size(act);
  double g[UC_NS], gs[UC_NS], gu[6], gp[UC_NPARAM], xv[UC_NX], gs0[UC_NS], gu0[6], xv0[UC_NX];
  double S[UC_NS * UC_NPARAM], xj[UC_NX];
  for (int i = 0; i < UC_NS; i++) g[i] = (i % 3 ? 1.0 : -0.5) * (1 + 0.25 * i);
  ucStatus s0 = uc_step_vjp(m, act, x0, u, dt, substeps, g, xv0, gs0, gu0);
  ucStatus sv = uc_step_vjp_params(m, act, x0, u, dt, substeps, g, xv, gs, gu, gp);
  ucStatus sj = uc_step_param_jacobian(m, act, x0, u, dt, substeps, xj, S);
  REQUIRE(valid_status(sv) && valid_status(sj));
  if (!(dt > 0) || substeps < 1 || nu == 0) REQUIRE(sv == UC_ERR_ARGUMENT && sj == UC_ERR_ARGUMENT);
  if (ss != UC_OK) REQUIRE(sv != UC_OK && sj != UC_OK);
  if (s0 != UC_OK) REQUIRE(sv != UC_OK);
  if (sv == UC_OK) {
    REQUIRE(s0 == UC_OK && memcmp(xv, xv0, sizeof xv) == 0);
    REQUIRE(memcmp(gs, gs0, sizeof gs) == 0 && memcmp(gu, gu0, sizeof(double) * nu) == 0);
    REQUIRE(finite(gp, UC_NPARAM) && gp[UCI_SLOT(r_t)] == 0);
  }
  if (sj == UC_OK) {
    REQUIRE(ss == UC_OK && finite(S, UC_NS * UC_NPARAM));
    for (int i = 0; i < UC_NS; i++) REQUIRE(S[i * UC_NPARAM + UCI_SLOT(r_t)] == 0);
  }
  if (sv == UC_OK && sj == UC_OK && consistent(m, x0) && normal_step(dt, substeps)) {
    double st = 1 + stiffness(m, x0, dt / substeps);
    double tol = 1e-6 + 1e-14 * mass_condition(m, x0) + 1e-15 * st * st;
    /* norm-wise over the slots: a slot whose effect is itself rounding noise is held
     * to the scale of the others (I_t[2] in corpus/path_bad_radius: 7e-45 from the
     * forward mode, 0 from the reverse, the other slots' products of order 1) */
    double err = 0, bound = 0;
    for (int k = 0; k < UC_NPARAM; k++) {
      double want = 0, b = 0;
      for (int i = 0; i < UC_NS; i++) {
        want += g[i] * S[i * UC_NPARAM + k];
        b += fabs(g[i] * S[i * UC_NPARAM + k]);
      }
      err = fmax(err, fabs(gp[k] - want));
      bound = fmax(bound, b);
    }
    REQUIRE(err <= tol * bound + 1e-300);
  }
  if (nu == 0) return;
  int w = uci_lanes()->width;
  double clean[UC_NX] = {0}, u0[6] = {0}, g0[UC_NS], cp[UC_NPARAM], cs[UC_NS], cu[6];
  for (int i = 0; i < UC_NS; i++) g0[i] = 1.0 - 0.1 * i;
  REQUIRE(uc_assemble(m, 0.3, 0.02, 0, 0.01, 0, 0, 0, clean) == UC_OK);
  ucStatus sc = uc_step_vjp_params(m, act, clean, u0, dt, substeps, g0, NULL, cs, cu, cp);
  for (int pos = 0; pos < w; pos++) {
    const ucModel* ms[UCI_MAX_LANES];
    const double *xs[UCI_MAX_LANES], *us[UCI_MAX_LANES], *gl[UCI_MAX_LANES];
    uciVjpOut out[UCI_MAX_LANES];
    double os[UCI_MAX_LANES][UC_NS], ou[UCI_MAX_LANES][6], op[UCI_MAX_LANES][UC_NPARAM];
    int32_t stl[UCI_MAX_LANES];
    for (int l = 0; l < w; l++) {
      ms[l] = m;
      xs[l] = l == pos ? x0 : clean;
      us[l] = l == pos ? u : u0;
      gl[l] = l == pos ? g : g0;
      out[l] = (uciVjpOut){NULL, os[l], ou[l], op[l]};
    }
    uci_step_vjp_lanes(w, act, ms, xs, us, gl, dt, substeps, out, stl);
    for (int l = 0; l < w; l++) {
      int f = l == pos;
      REQUIRE(stl[l] == (int32_t)(f ? sv : sc));
      if (stl[l] != UC_OK) continue;
      REQUIRE(memcmp(op[l], f ? gp : cp, sizeof op[l]) == 0);
    }
  }
}

/* the exact Jacobians: a failure exactly where uc_step fails (or on bad
 * arguments, or a tangent that overflows), else finite outputs and the
 * end state of uc_step to the bit; the accelerations' qdd likewise */
static void check_jacobians(const ucModel* m, const double* x0, ucActuation act, const double* u,
                            double dt, int substeps)
{
  double xs[UC_NX], xn[UC_NX], A[UC_NZ * UC_NZ], B[UC_NZ * 6], P[2 * (UC_NZ + 6)], Q[UC_NQ];
  int nu = uc_actuation_size(act);
  uc_actuate(act, u, Q);
  memcpy(xs, x0, sizeof xs);
  ucStatus ss = uc_step(m, xs, Q, dt, substeps);
  ucStatus sj = uc_step_jacobians(m, act, x0, u, dt, substeps, xn, A, B, P);
  REQUIRE(valid_status(sj));
  if (!(dt > 0) || substeps < 1 || nu == 0) REQUIRE(sj == UC_ERR_ARGUMENT);
  if (ss != UC_OK) REQUIRE(sj != UC_OK);
  if (sj == UC_OK) {
    REQUIRE(ss == UC_OK && memcmp(xs, xn, sizeof xs) == 0);
    REQUIRE(finite(A, UC_NZ * UC_NZ) && finite(B, UC_NZ * nu) && finite(P, 2 * (UC_NZ + nu)));
  }
  if (nu > 0) check_jacobian_lanes(m, x0, act, u, dt, substeps, sj, xn, A, B, P);
  check_vjp(m, x0, act, u, dt, substeps, ss, xs, sj, A, B, P);
  check_vjp_params(m, x0, act, u, dt, substeps, ss);
  double qdd[UC_NQ], qdd1[UC_NQ], Az[UC_NFREE * UC_NZ], Bu[UC_NFREE * 6];
  sj = uc_acceleration_jacobians(m, act, x0, u, qdd, Az, Bu);
  REQUIRE(valid_status(sj));
  if (nu == 0) REQUIRE(sj == UC_ERR_ARGUMENT);
  if (sj == UC_OK) {
    REQUIRE(uc_accelerations(m, x0, x0 + UC_NQ, Q, qdd1, NULL) == UC_OK);
    REQUIRE(memcmp(qdd, qdd1, sizeof qdd) == 0);
    REQUIRE(finite(Az, UC_NFREE * UC_NZ) && finite(Bu, UC_NFREE * nu));
  }
}

/* the batch's lane group (the path the dispatcher chose: AVX-512, AVX2 or
 * one lane) with the fuzzed env in every lane position beside clean envs:
 * the fuzzed lane gives uc_step's status and bits (x1, st1), the clean
 * lanes their own clean step, whatever the fuzzed one does */
static void check_lanes(const ucModel* m, const double* x0, const double* Q, double dt,
                        int substeps, const double* x1, ucStatus st1)
{
  const uciLanes* lanes = uci_lanes();
  int w = lanes->width;
  double clean0[UC_NX] = {0}, clean1[UC_NX], zero[UC_NQ] = {0};
  REQUIRE(uc_assemble(m, 0.3, 0.02, 0, 0.01, 0, 0, 0, clean0) == UC_OK);
  memcpy(clean1, clean0, sizeof clean1);
  ucStatus stc = uc_step(m, clean1, zero, dt, substeps);
  for (int pos = 0; pos < w; pos++) {
    const ucModel* ms[UCI_MAX_LANES];
    double xs[UCI_MAX_LANES][UC_NX], *xp[UCI_MAX_LANES];
    const double* Qs[UCI_MAX_LANES];
    int32_t sts[UCI_MAX_LANES];
    for (int l = 0; l < w; l++) {
      ms[l] = m;
      memcpy(xs[l], l == pos ? x0 : clean0, sizeof xs[l]);
      xp[l] = xs[l];
      Qs[l] = l == pos ? Q : zero;
    }
    lanes->step(ms, xp, Qs, dt, substeps, sts);
    for (int l = 0; l < w; l++) {
      REQUIRE(sts[l] == (int32_t)(l == pos ? st1 : stc));
      REQUIRE(memcmp(xs[l], l == pos ? (st1 == UC_OK ? x1 : x0) : (stc == UC_OK ? clean1 : clean0),
                     sizeof xs[l]) == 0);
    }
  }
}

static void check_all(const ucModel* m, const double* x0, const double* Q, double dt,
                      int substeps)
{
  double x[UC_NX], M[UC_NQ * UC_NQ], h[UC_NQ], A[UC_NC * UC_NQ], b[UC_NC], c[UC_NLOOP];
  const double* q = x0;
  const double* qd = x0 + UC_NQ;

  /* the pure evaluations must not fault on any input */
  uc_mass_matrix(m, q, M);
  uc_bias(m, q, qd, h);
  uc_mass_bias(m, q, qd, M, h);
  uc_constraint_jacobian(m, q, A);
  uc_constraint_bias(m, q, qd, b);
  uc_loop_residual(m, q, c);
  volatile double e = uc_energy(m, q, qd);
  (void)e;
  /* symmetric to the bit, NaN included */
  for (int i = 0; i < UC_NQ; i++)
    for (int j = 0; j < i; j++)
      REQUIRE(memcmp(&M[i * UC_NQ + j], &M[j * UC_NQ + i], sizeof(double)) == 0);

  double qdd[UC_NQ], lam[UC_NC];
  ucStatus st = uc_accelerations(m, q, qd, Q, qdd, lam);
  REQUIRE(valid_status(st));
  if (st == UC_OK) REQUIRE(finite(qdd, UC_NQ) && finite(lam, UC_NC));
  REQUIRE(valid_status(uc_accelerations(m, q, qd, Q, qdd, NULL)));

  double xd[UC_NX];
  st = uc_derivative(m, x0, Q, xd);
  REQUIRE(valid_status(st));
  if (st == UC_OK) REQUIRE(finite(xd, UC_NX));

  memcpy(x, x0, sizeof x);
  st = uc_project(m, x);
  REQUIRE(valid_status(st));
  if (st == UC_OK) {
    REQUIRE(finite(x, UC_NX));
    uc_loop_residual(m, x, c);
    REQUIRE(max_abs(c, UC_NLOOP) <= m->proj_tol);
  }

  memcpy(x, x0, sizeof x);
  st = uc_step(m, x, Q, dt, substeps);
  REQUIRE(valid_status(st));
  if (st == UC_OK) {
    REQUIRE(finite(x, UC_NX));
    uc_loop_residual(m, x, c);
    REQUIRE(max_abs(c, UC_NLOOP) <= m->proj_tol);
  } else {
    REQUIRE(memcmp(x, x0, sizeof x) == 0);
  }
  if (!(dt > 0) || substeps < 1) REQUIRE(st == UC_ERR_ARGUMENT);
  if (st != UC_ERR_ARGUMENT) check_lanes(m, x0, Q, dt, substeps, x, st);
}

static int moderate(const double* x, int n)
{
  for (int i = 0; i < n; i++)
    if (!(fabs(x[i]) <= 1e150)) return 0;
  return 1;
}

static void check_task(Reader* r, const ucModel* m, const double* x)
{
  ucTask t;
  memset(&t, 0, sizeof t);
  uint8_t mode = rd_u8(r);
  t.kind = (mode & 1) ? UC_TASK_RIDE : UC_TASK_BALANCE;
  t.nobs = t.kind == UC_TASK_RIDE ? UC_TASK_NOBS_RIDE : UC_TASK_NOBS_BALANCE;
  t.normalized = (mode >> 1) & 1;
  int nu = 3 + (mode >> 2) % 4;
  for (int k = 0; k < 6; k++) t.limit[k] = fabs(rd_value(r, 30.0));
  for (int k = 0; k < UC_TASK_MAX_OBS; k++) t.obs_high[k] = fabs(rd_value(r, 10.0));
  t.fall_roll = rd_value(r, 1.0);
  t.fall_pitch = rd_value(r, 1.0);
  t.effort_weight = rd_value(r, 0.1);
  t.speed_scale = rd_value(r, 2.0);
  t.heading_scale = rd_value(r, 1.0);
  t.max_steps = rd_u8(r);
  if (uc_task_check(&t, nu) != UC_OK) return;
  double a[6], u[6], cmd[2], noise[UC_TASK_MAX_OBS];
  for (int k = 0; k < nu; k++) a[k] = rd_value(r, 30.0);
  cmd[0] = rd_value(r, 1.0);
  cmd[1] = rd_value(r, 3.0);
  for (int k = 0; k < UC_TASK_MAX_OBS; k++) noise[k] = rd_value(r, 0.1);
  const double* nz = (mode & 32) ? noise : NULL;

  ucStatus st = uc_task_torques(&t, nu, a, u);
  REQUIRE(st == (finite(a, nu) ? UC_OK : UC_ERR_NONFINITE));
  if (st == UC_OK)
    for (int k = 0; k < nu; k++) REQUIRE(fabs(u[k]) <= t.limit[k]);
  float obs[UC_TASK_MAX_OBS];
  uc_task_observe(&t, m, x, cmd, nz, obs);
  /* below 1e150 no difference of two inputs overflows (cmd - alpha = inf
   * would wrap to NaN, the honest answer for an angle of inf) */
  int finite_in = moderate(x, UC_NX) && moderate(cmd, 2) && (!nz || moderate(nz, t.nobs));
  for (int k = 0; k < t.nobs; k++) {
    REQUIRE(isnan(obs[k]) || fabsf(obs[k]) <= (float)t.obs_high[k]);
    if (finite_in) REQUIRE(!isnan(obs[k]));
  }
  if (st == UC_OK) {
    double rew = uc_task_reward(&t, m, x, u, nu, cmd);
    if (finite_in) REQUIRE(!isnan(rew) && rew <= 1.0);
  }
  int f = uc_task_fallen(&t, x, UC_OK);
  REQUIRE(f == 0 || f == 1);
  if (isnan(x[UC_GAMMA]) || isnan(x[UC_BETA])) return;
  REQUIRE(f == (fabs(x[UC_GAMMA]) > t.fall_roll || fabs(x[UC_BETA]) > t.fall_pitch));
}

/* the componentwise backward error of the step in d (dz, du, dlam) in the KKT
 * system uc_plan_kkt_export gives, computed here independently of plan_kkt.c;
 * the export itself checked well formed */
static double export_backward_error(const ucPlanProblem* p, ucPlan* d)
{
  const int n = d->nkkt, nu = d->nu, nb = nu + 2 * UC_NZ;
  int nnz = uc_plan_kkt_export(p, d, NULL, NULL, NULL, NULL);
  int *Ap = malloc(sizeof(int) * (size_t)(n + 1)), *Ai = malloc(sizeof(int) * (size_t)nnz);
  double *Ax = malloc(sizeof(double) * (size_t)nnz), *b = malloc(sizeof(double) * (size_t)n);
  double *x = malloc(sizeof(double) * (size_t)n), *res = malloc(sizeof(double) * (size_t)n);
  double* w = malloc(sizeof(double) * (size_t)n);
  REQUIRE(Ap && Ai && Ax && b && x && res && w);
  REQUIRE(uc_plan_kkt_export(p, d, Ap, Ai, Ax, b) == nnz);
  REQUIRE(Ap[0] == 0 && Ap[n] == nnz);
  for (int j = 0; j < n; j++) {
    REQUIRE(Ap[j] <= Ap[j + 1]);
    for (int q = Ap[j]; q < Ap[j + 1]; q++) REQUIRE(Ai[q] >= 0 && Ai[q] < n);
  }
  for (int k = 0; k < d->N; k++) {
    memcpy(x + k * nb, d->du + k * nu, sizeof(double) * (size_t)nu);
    memcpy(x + k * nb + nu, d->dz + (k + 1) * UC_NZ, sizeof(double) * UC_NZ);
    memcpy(x + k * nb + nu + UC_NZ, d->dlam + k * UC_NZ, sizeof(double) * UC_NZ);
  }
  for (int i = 0; i < n; i++) res[i] = b[i], w[i] = fabs(b[i]);
  for (int j = 0; j < n; j++)
    for (int q = Ap[j]; q < Ap[j + 1]; q++) {
      res[Ai[q]] -= Ax[q] * x[j];
      w[Ai[q]] += fabs(Ax[q] * x[j]);
    }
  double e = 0;
  for (int i = 0; i < n; i++) {
    double ei = w[i] > 0 ? fabs(res[i]) / w[i] : (res[i] == 0 ? 0 : INFINITY);
    e = isnan(ei) ? INFINITY : fmax(e, ei);
  }
  free(Ap), free(Ai), free(Ax), free(b), free(x), free(res), free(w);
  return e;
}

/* all three KKT solvers on the linearization at d's iterate (d was made for a
 * sparse solver, so it has the workspace of both): a step any of them returns
 * solves the exported system to a backward error <= 1e-8 */
static void check_kkt_solvers(const ucModel* m, const ucPlanProblem* p, ucPlan* d)
{
  if (p->solver == UC_PLAN_RICCATI) return; /* no sparse workspace */
  if (uc_plan_linearize(m, p, d) != UC_OK) return;
  static const ucPlanSolver solvers[3] = {UC_PLAN_LDL, UC_PLAN_KLU, UC_PLAN_RICCATI};
  for (int s = 0; s < 3; s++) {
    ucStatus st = uc_plan_newton_step(p, d, solvers[s]);
    REQUIRE(st == UC_OK || st == UC_ERR_SOLVE);
    if (st != UC_OK) continue;
    REQUIRE(uc_plan_view(d).report.kkt_error <= 1e-8);
    REQUIRE(export_backward_error(p, d) <= 2e-8); /* the same bound, sums in another order */
  }
}

/* the trajectory optimizer (plan.c): any problem uc_plan_check accepts,
 * from the decoded state, a few iterations. UC_OK means a finite iterate
 * strictly inside the torque and tilt bounds. */
static void check_plan(Reader* r, const ucModel* m, const double* x)
{
  ucPlanProblem p;
  memset(&p, 0, sizeof p);
  p.actuation = (ucActuation)(rd_u8(r) % 3);
  uint8_t nb = rd_u8(r);
  p.N = (nb & 15) == 15 ? 9 + (nb >> 4) * 2 : nb % 9; /* 0 is refused; 9..39 one in 16 */
  p.dt = (rd_u8(r) & 1) ? rd_value(r, 1e-2) : 1e-3 * (1 + rd_u8(r) % 20);
  p.substeps = 1 + rd_u8(r) % 2;
  int nu = uc_actuation_size(p.actuation);
  for (int i = 0; i < UC_NZ; i++) p.zref[i] = rd_value(r, 1), p.wz[i] = fabs(rd_value(r, 10));
  for (int i = 0; i < nu; i++) p.wu[i] = fabs(rd_value(r, 1)), p.u_max[i] = rd_value(r, 20);
  p.w_terminal = fabs(rd_value(r, 10));
  p.tilt_max = rd_value(r, 1), p.mu = rd_value(r, 1e-2), p.reg = 1e-8, p.tol = 1e-6;
  p.solver = (ucPlanSolver)(rd_u8(r) % 4);
  ucStatus st = uc_plan_check(&p);
  REQUIRE(st == UC_OK || st == UC_ERR_ARGUMENT);
  ucStatus made;
  ucPlan* d = uc_plan_new(&p, &made);
  if (!d) {
    REQUIRE(made != UC_OK && (st != UC_OK || p.N > 1000000));
    return;
  }
  ucPlanView v = uc_plan_view(d);
  int iters = rd_u8(r) % 4, ls = rd_u8(r) & 1;
  for (int call = 0; call < 2; call++) {
    st = uc_plan_solve(m, &p, d, x, iters, ls);
    REQUIRE(valid_status(st));
    if (st != UC_OK) break;
    REQUIRE(finite(v.z, (p.N + 1) * UC_NZ) && finite(v.u, p.N * nu));
    for (int k = 0; k < p.N; k++)
      for (int i = 0; i < nu; i++) REQUIRE(fabs(v.u[k * nu + i]) < p.u_max[i]);
    for (int k = 1; k <= p.N; k++)
      REQUIRE(fabs(v.z[k * UC_NZ + 2]) < p.tilt_max && fabs(v.z[k * UC_NZ + 3]) < p.tilt_max);
    if (call == 0 && iters > 0) check_kkt_solvers(m, &p, d);
    uc_plan_shift(d);
  }
  uc_plan_delete(d);
}

/* a clean env's state: the loops closed at small angles that differ by env */
static void clean_state(const ucModel* m, int i, double* x)
{
  memset(x, 0, sizeof(double) * UC_NX);
  REQUIRE(uc_assemble(m, 0.37 * i, 0.01 * (i % 5) - 0.02, 0.1, 0.005 * (i % 3), 0.2, 0, 0, x) ==
          UC_OK);
  x[UC_NQ + UC_PSI] = 0.1 * (i % 7);
  REQUIRE(uc_complete_velocity(m, x, x + UC_NQ) == UC_OK);
}

/* the task step of the batch b (as check_batch left it) against the single-env
 * functions, bit for bit; t decoded from r, the fuzzed env jf's first action too */
static void check_task_lanes(Reader* r, const ucModel* m, ucBatch* b, const ucStepSpec* spec,
                             size_t jf, const uint8_t* reset)
{
  const size_t n = b->n;
  const int nu = b->nu;
  ucTask t;
  memset(&t, 0, sizeof t);
  uint8_t tm = rd_u8(r);
  t.kind = (tm & 1) ? UC_TASK_RIDE : UC_TASK_BALANCE;
  t.nobs = t.kind == UC_TASK_RIDE ? UC_TASK_NOBS_RIDE : UC_TASK_NOBS_BALANCE;
  t.normalized = (tm >> 1) & 1;
  for (int k = 0; k < 6; k++) t.limit[k] = 1 + fabs(rd_value(r, 30.0));
  for (int k = 0; k < UC_TASK_MAX_OBS; k++) t.obs_high[k] = 0.01 + fabs(rd_value(r, 10.0));
  t.fall_roll = 0.05 + 1.5 * (rd_u8(r) / 256.0), t.fall_pitch = 0.05 + 1.5 * (rd_u8(r) / 256.0);
  t.effort_weight = 0.05, t.speed_scale = 2, t.heading_scale = 1, t.max_steps = (tm >> 2) % 4;
  ucTaskData d;
  if (uc_task_check(&t, nu) != UC_OK) return;
  REQUIRE(uc_task_data_init(&d, &t, n, nu) == UC_OK);
  const size_t na = n * (size_t)nu, no = n * (size_t)t.nobs;
  double *a = malloc(sizeof(double) * na), *a64 = malloc(sizeof(double) * na);
  double *noise = malloc(sizeof(double) * no), *reward = malloc(sizeof(double) * n);
  double *uload = malloc(sizeof(double) * na), *x0 = malloc(sizeof(double) * n * UC_NX);
  double* t0 = malloc(sizeof(double) * n);
  float *a32 = malloc(sizeof(float) * na), *obs = malloc(sizeof(float) * no);
  uint8_t *term = malloc(n), *trunc = malloc(n);
  int32_t* s0 = malloc(sizeof(int32_t) * n);
  int64_t* steps0 = malloc(sizeof(int64_t) * n);
  REQUIRE(a && a64 && noise && reward && uload && x0 && t0 && a32 && obs && term && trunc && s0 &&
          steps0);
  for (size_t i = 0; i < n; i++) {
    d.command[2 * i] = 0.1 * (double)(i % 4), d.command[2 * i + 1] = 0.2 - 0.1 * (double)(i % 3);
    d.steps[i] = (int64_t)(i % 3);
  }
  for (size_t k = 0; k < na; k++) {
    a[k] = k / (size_t)nu == jf ? rd_value(r, 30.0) : 0.3 * (double)(k % 5) - 0.6;
    a32[k] = (float)a[k];
    a64[k] = (double)a32[k];
  }
  for (size_t k = 0; k < no; k++) noise[k] = 0.01 * (double)(k % 7) - 0.03;
  /* float32 actions: the torques of the same actions widened, to the bit */
  double* ul = b->u_last;
  int fin32 = 1;
  for (size_t k = 0; k < na; k++) fin32 &= isfinite(a32[k]) != 0;
  memcpy(uload, ul, sizeof(double) * na);
  ucStatus st = uc_task_load_f32(&t, b, a32, NULL);
  REQUIRE(st == (fin32 ? UC_OK : UC_ERR_NONFINITE));
  if (st != UC_OK) REQUIRE(memcmp(uload, ul, sizeof(double) * na) == 0);
  if (st == UC_OK) {
    memcpy(uload, ul, sizeof(double) * na);
    REQUIRE(uc_task_load(&t, b, a64, NULL) == UC_OK);
    REQUIRE(memcmp(uload, ul, sizeof(double) * na) == 0);
  }
  /* one fused task step against the single-env functions */
  memcpy(x0, b->x, sizeof(double) * n * UC_NX);
  memcpy(t0, b->t, sizeof(double) * n);
  memcpy(s0, b->status, sizeof(int32_t) * n);
  memcpy(uload, ul, sizeof(double) * na);
  memcpy(steps0, d.steps, sizeof(int64_t) * n);
  const uint8_t* rs = (tm & 64) ? reset : NULL;
  const double* nz = (tm & 128) ? noise : NULL;
  st = uc_task_step(&t, b, &d, a, rs, nz, obs, reward, term, trunc);
  REQUIRE(st == (finite(a, (int)na) ? UC_OK : UC_ERR_NONFINITE));
  if (st != UC_OK) { /* nothing changed */
    REQUIRE(memcmp(b->x, x0, sizeof(double) * n * UC_NX) == 0);
    REQUIRE(memcmp(ul, uload, sizeof(double) * na) == 0);
    REQUIRE(memcmp(d.steps, steps0, sizeof(int64_t) * n) == 0);
  }
  /* the task step's one fall test is the env step's, with the task's fall limits */
  ucStepSpec tspec = *spec;
  tspec.gamma_max = t.fall_roll, tspec.beta_max = t.fall_pitch;
  for (size_t i = 0; st == UC_OK && i < n; i++) {
    const double* cmd = d.command + 2 * i;
    int keep = !(rs && rs[i]);
    double xr[UC_NX], ur[6];
    REQUIRE(uc_task_torques(&t, nu, a + i * (size_t)nu, ur) == UC_OK);
    REQUIRE(memcmp(ur, ul + i * (size_t)nu, sizeof(double) * (size_t)nu) == 0);
    int32_t sr = s0[i];
    memcpy(xr, x0 + i * UC_NX, sizeof xr);
    if (!keep) {
      memcpy(xr, b->x_reset + i * UC_NX, sizeof xr), sr = UC_OK;
    } else if (s0[i] == UC_OK) {
      sr = (int32_t)uc_env_step(m, &tspec, NULL, 0, t0[i], xr, ur);
      if (sr != UC_OK && sr != UC_ERR_FALL) memcpy(xr, x0 + i * UC_NX, sizeof xr);
    }
    REQUIRE(b->status[i] == sr && memcmp(b->x + i * UC_NX, xr, sizeof xr) == 0);
    float ob[UC_TASK_MAX_OBS];
    uc_task_observe(&t, m, xr, cmd, nz ? nz + i * (size_t)t.nobs : NULL, ob);
    for (int k = 0; k < t.nobs; k++) REQUIRE(same(obs[i * (size_t)t.nobs + (size_t)k], ob[k]));
    int64_t steps = keep ? steps0[i] + 1 : 0;
    REQUIRE(d.steps[i] == steps);
    REQUIRE(same(reward[i], keep ? uc_task_reward(&t, m, xr, ur, nu, cmd) : 0.0));
    REQUIRE(term[i] == (keep && uc_task_fallen(&t, xr, sr)));
    REQUIRE(trunc[i] == (keep && t.max_steps > 0 && steps >= t.max_steps));
  }
  free(a), free(a64), free(noise), free(reward), free(uload), free(x0), free(t0), free(a32);
  free(obs), free(term), free(trunc), free(s0), free(steps0);
  uc_task_data_free(&d);
}

/* the differentiable step (uc_batch_step_diff: the assembly and the step fused
 * in lanes) of the 12-states of b's states, as check_batch left them (env jf's
 * fuzzed), against uc_full_state and the dense uc_env_step env by env, bit for
 * bit; it leaves the batch's states as they were */
static void check_diff(ucBatch* b, const ucModel* m, const double* u)
{
  static const int ROW[UC_NS] = {
    UC_X0,          UC_Y0,           UC_PSI,          UC_ALPHA,         UC_GAMMA, UC_BETA,
    UC_ETA,         UC_NQ + UC_PSI,  UC_NQ + UC_ALPHA, UC_NQ + UC_GAMMA, UC_NQ + UC_BETA,
    UC_NQ + UC_ETA,
  };
  const size_t n = b->n, nu = (size_t)b->nu;
  double *s = malloc(sizeof(double) * n * UC_NS), *sn = malloc(sizeof(double) * n * UC_NS);
  double* x0 = malloc(sizeof(double) * n * UC_NX);
  int32_t* st = malloc(sizeof(int32_t) * n);
  REQUIRE(s && sn && x0 && st);
  for (size_t i = 0; i < n; i++)
    for (int r = 0; r < UC_NS; r++) s[i * UC_NS + (size_t)r] = b->x[i * UC_NX + (size_t)ROW[r]];
  memcpy(x0, b->x, sizeof(double) * n * UC_NX);
  REQUIRE(uc_batch_step_diff(b, s, u, sn, st) == UC_OK);
  REQUIRE(memcmp(b->x, x0, sizeof(double) * n * UC_NX) == 0);
  ucStepSpec dense = b->spec; /* the tilt limits the task left (task.c sets its own) */
  dense.sparse = NULL;        /* the differentiable step is the dense lanes' on any batch */
  for (size_t i = 0; i < n; i++) {
    const double* si = s + i * UC_NS;
    double xr[UC_NX], ui[6];
    ucStatus sr = uc_full_state(m, si + 2, xr);
    xr[UC_X0] = si[0], xr[UC_Y0] = si[1];
    if (sr == UC_OK && !finite(si, 2)) sr = UC_ERR_NONFINITE;
    memcpy(ui, u + i * nu, sizeof(double) * nu);
    if (sr == UC_OK) sr = uc_env_step(m, &dense, NULL, 0, 0, xr, ui);
    REQUIRE(st[i] == (int32_t)sr);
    for (int r = 0; r < UC_NS; r++)
      REQUIRE(same(sn[i * UC_NS + (size_t)r], sr == UC_OK ? xr[ROW[r]] : NAN));
  }
  free(s), free(sn), free(x0), free(st);
}

/* the threaded batch step (1..40 envs, 1..3 workers, dense or KLU) against
 * uc_env_step env by env, then the task in lanes over it */
static void check_batch(Reader* r, const ucModel* m, const double* xf, const double* uf,
                        double dt, int substeps)
{
  uint8_t mode = rd_u8(r), size = rd_u8(r);
  /* a worker takes at least 32 envs (KLU), or 32 lane groups (dense): 1..12 envs
   * mostly, one input in eight 33..96 (threads on KLU and one lane), one in 64
   * 257..320 (threads on the dense lanes); KLU one input in four */
  size_t n = (size & 63) == 63 ? 257 + (size_t)(rd_u8(r) & 63)
             : (size & 7) == 7 ? (size_t)(33 + (size >> 2)) : (size_t)(1 + size % 12);
  size_t jf = rd_u8(r) % n;
  int threads = 1 + mode % 3, klu = (mode & 12) == 12;
  ucActuation act = (ucActuation)((mode >> 3) % 3);
  int nu = uc_actuation_size(act);
  if (!(dt > 0 && isfinite(dt)) || substeps < 1) return;
  ucBatch b;
  ucBatchDef def = uc_default_batch_def();
  def.n = n, def.params = &m->p, def.nparams = 1, def.actuation = act, def.dt = dt;
  def.substeps = substeps, def.solver = klu ? UC_SOLVER_KLU : UC_SOLVER_DENSE;
  def.threads = threads;
  ucStatus st = uc_batch_init(&b, &def, NULL);
  REQUIRE(st == UC_OK || st == UC_ERR_SOLVE); /* KLU's fixed pivots may not hold */
  if (st != UC_OK) return;
  if (mode & 32) b.spec.gamma_max = fabs(rd_value(r, 1.0)), b.spec.beta_max = fabs(rd_value(r, 1.0));
  double *u = malloc(sizeof(double) * n * (size_t)nu), *x0 = malloc(sizeof(double) * n * UC_NX);
  double* t0 = malloc(sizeof(double) * n);
  int32_t* s0 = malloc(sizeof(int32_t) * n);
  uint8_t* reset = malloc(n);
  REQUIRE(u && x0 && t0 && s0 && reset);
  for (size_t i = 0; i < n; i++) {
    double* x = b.x + i * UC_NX;
    if (i == jf) memcpy(x, xf, sizeof(double) * UC_NX);
    else clean_state(m, (int)i, x);
    b.status[i] = ucu_all_finite(x, UC_NX) ? UC_OK : UC_ERR_NONFINITE;
    if (mode & 64 && i % 5 == 4) b.status[i] = UC_ERR_FALL; /* frozen */
    b.t[i] = 0.01 * (double)i;
    for (int k = 0; k < nu; k++)
      u[i * (size_t)nu + (size_t)k] = i == jf ? uf[k] : 0.5 * k - 1;
    reset[i] = (uint8_t)((rd_u8(r) & 7) == 0);
  }
  memcpy(x0, b.x, sizeof(double) * n * UC_NX);
  memcpy(t0, b.t, sizeof(double) * n);
  memcpy(s0, b.status, sizeof(int32_t) * n);
  ucStepSpec spec = b.spec; /* the batch's own: actuation, dt, substeps, limits, KLU */
  const uint8_t* rs = (mode & 128) ? reset : NULL;
  REQUIRE(uc_batch_step(&b, u, rs) == UC_OK);
  for (size_t i = 0; i < n; i++) {
    const double* x = b.x + i * UC_NX;
    if (rs && rs[i]) {
      REQUIRE(memcmp(x, b.x_reset + i * UC_NX, sizeof(double) * UC_NX) == 0);
      REQUIRE(b.t[i] == 0 && b.status[i] == UC_OK);
      continue;
    }
    if (s0[i] != UC_OK) {
      REQUIRE(memcmp(x, x0 + i * UC_NX, sizeof(double) * UC_NX) == 0 && b.status[i] == s0[i]);
      continue;
    }
    double xr[UC_NX], ui[6];
    memcpy(xr, x0 + i * UC_NX, sizeof xr);
    memcpy(ui, u + i * (size_t)nu, sizeof(double) * (size_t)nu);
    ucStatus sr = uc_env_step(m, &spec, NULL, 0, t0[i], xr, ui);
    REQUIRE(b.status[i] == (int32_t)sr);
    REQUIRE(memcmp(x, xr, sizeof xr) == 0);
    REQUIRE(b.t[i] == ((sr == UC_OK || sr == UC_ERR_FALL) ? t0[i] + dt : t0[i]));
  }
  check_task_lanes(r, m, &b, &spec, jf, reset);
  check_diff(&b, m, u);
  free(u), free(x0), free(t0), free(s0), free(reset);
  uc_batch_free(&b);
}

/* the paths (path.c, path_spline.c) on a path decoded from the input's own reading of its
 * bytes: kind, its numbers (any, NaN and inf included), for a spline up to 48 points, some
 * repeated (equal consecutive points); then arc lengths, points and hints */
static int path_argument(const char* why)
{
  static const char* const names[] = {"points:", "start_heading:", "radius:", "direction:",
                                      "Line:"};
  for (int i = 0; why && i < 5; i++)
    if (!strncmp(why, names[i], strlen(names[i]))) return 1;
  return 0;
}

static void check_path(Reader* r)
{
  ucPath p;
  const char* why = NULL;
  double pts[96], a = rd_value(r, 3), b = rd_value(r, 5), c = rd_value(r, 5);
  int kind = rd_u8(r) % 4, dir = (int)(rd_u8(r) % 4) - 1, k = 0, through = 0;
  ucStatus st;
  if (kind == UC_PATH_LINE) {
    st = uc_path_line(&p, a, b, c, &why);
    REQUIRE((st == UC_OK) == (isfinite(a) && isfinite(b) && isfinite(c)));
  } else if (kind == UC_PATH_CIRCLE || kind == UC_PATH_EIGHT) {
    int ok = isfinite(b) && b > 0 && b <= UC_PATH_MAX_RADIUS;
    st = kind == UC_PATH_CIRCLE ? uc_path_circle(&p, b, dir, &why) : uc_path_eight(&p, b, &why);
    REQUIRE((st == UC_OK) == (ok && (kind == UC_PATH_EIGHT || dir == 1 || dir == -1)));
  } else {
    k = rd_u8(r) % 49, through = rd_u8(r) & 1;
    for (int i = 0; i < k; i++) {
      uint8_t how = rd_u8(r);
      pts[2 * i] = (how & 3) == 0 && i ? pts[2 * i - 2] : rd_value(r, 5);
      pts[2 * i + 1] = (how & 3) == 0 && i ? pts[2 * i - 1] : rd_value(r, 5);
    }
    st = uc_path_spline(&p, pts, (size_t)k, a, through, &why);
    REQUIRE(st == UC_OK || st == UC_ERR_ARGUMENT || st == UC_ERR_NONFINITE);
    if (st == UC_OK) {
      REQUIRE(finite(pts, 2 * k) && isfinite(a) && p.k >= 2 && p.pieces >= 2 &&
              p.pieces <= UC_PATH_MAX_TABLE && p.length > 0 && isfinite(p.length));
      for (size_t i = 0; i + 1 < p.k; i++)
        REQUIRE(hypot(p.points[2 * i + 2] - p.points[2 * i],
                      p.points[2 * i + 3] - p.points[2 * i + 1]) >= 1e-6);
    }
  }
  if (st != UC_OK) {
    REQUIRE(path_argument(why) && !p.mem && p.length == 0);
    return;
  }
  /* a moderate path (a radius >= 1 um, spline points below 1e150 m) answers in finite
   * numbers at moderate arc lengths and points; any path's point at a finite s is finite */
  int calm = kind == UC_PATH_SPLINE ? moderate(pts, 2 * k) && fabs(a) < 1e6
                                    : kind == UC_PATH_LINE || p.radius >= 1e-6;
  for (int j = 0; j < 6; j++) {
    double s = rd_value(r, isfinite(p.length) ? p.length : 10), xy[2], h, kap;
    size_t bad = 7;
    st = uc_path_eval_n(&p, 1, &s, xy, &h, &kap, &bad);
    /* refused: exactly a non-finite s or non-finite answers at a finite one */
    REQUIRE((st == UC_OK || st == UC_ERR_NONFINITE) && (st == UC_OK || bad == 0));
    if (!isfinite(s)) REQUIRE(st == UC_ERR_NONFINITE);
    if (st == UC_OK) REQUIRE(finite(xy, 2) && isfinite(h) && isfinite(kap));
    if (calm && fabs(s) < 1e12) REQUIRE(st == UC_OK);
    double q[2] = {rd_value(r, 5), rd_value(r, 5)}, hint = rd_value(r, 20), out[3];
    double window = (rd_u8(r) & 1) ? rd_value(r, 1) : UC_PATH_WINDOW;
    int hinted = rd_u8(r) & 1;
    int64_t evals = -1;
    st = uc_path_errors(&p, q, hinted ? &hint : NULL, window, out, &evals);
    int args = finite(q, 2) && (!hinted || isfinite(hint)) && isfinite(window) && window > 0;
    REQUIRE(st == UC_OK || (st == UC_ERR_ARGUMENT && evals == 0));
    if (!args) REQUIRE(st == UC_ERR_ARGUMENT);
    if (st != UC_OK) continue;
    /* each pass at most UC_PATH_CLOSEST_SAMPLES, each 1/5000 of the last's span or less */
    double span = hinted ? 2 * window : isfinite(p.length) ? p.length : 0;
    double passes = 2 + ceil(log(fmax(span, 1.0) / 0.01) / log(5000.0));
    REQUIRE(evals >= 0 && (double)evals <= 4 + passes * UC_PATH_CLOSEST_SAMPLES);
    if (calm && moderate(q, 2) && fabs(q[0]) + fabs(q[1]) < 1e9 && (!hinted || fabs(hint) < 1e9))
      REQUIRE(finite(out, 3));
    if (hinted) { /* the walk (a true curvature bound: 1 / R; a spline's none) gives its bits */
      double near[3], kmax = kind == UC_PATH_SPLINE ? INFINITY : 1.0 / p.radius;
      REQUIRE(uc_path_near(&p, q, hint, window, kmax, near, NULL) == UC_OK);
      for (int m = 0; m < 3; m++) REQUIRE(same(near[m], out[m]));
    }
  }
  uc_path_free(&p);
  REQUIRE(!p.mem);
}

/* a ucUniform of the input's bytes: 16-bit fractions in [0, 1) */
static double reader_next(void* state)
{
  Reader* r = state;
  unsigned lo = rd_u8(r), hi = rd_u8(r);
  return (double)(lo | (hi << 8)) / 65536.0;
}

static int within(double v, double lo, double hi)
{
  double eps = 1e-12 * (1 + fabs(lo) + fabs(hi)); /* a + (b - a) u may round past b */
  return isfinite(v) && v >= lo - eps && v <= hi + eps;
}

/* the options both task sections hold fixed: torque limits of 10 N m, wide observation
 * bounds, falls at 0.5 rad, Ride's scales, a little initial noise */
static ucTask task_base(ucTaskKind kind, int nobs)
{
  ucTask t;
  memset(&t, 0, sizeof t);
  t.kind = kind, t.nobs = nobs;
  for (int k = 0; k < 6; k++) t.limit[k] = 10.0;
  for (int k = 0; k < UC_TASK_MAX_OBS; k++) t.obs_high[k] = 50.0;
  t.fall_roll = t.fall_pitch = 0.5, t.speed_scale = 2.0, t.heading_scale = 1.0;
  t.init_noise = 0.01;
  return t;
}

/* uc_task_check accepts t exactly when ok; then 1..9 envs (the input's next byte): a
 * one-thread batch at dt 1e-2 and t's data for it (0, nothing made, when not ok) */
static size_t task_envs(Reader* r, const ucTask* t, int ok, ucBatch* b, ucTaskData* d)
{
  REQUIRE((uc_task_check(t, 4) == UC_OK) == ok);
  if (!ok) return 0;
  const size_t n = 1 + rd_u8(r) % 9;
  ucBatchDef def = uc_default_batch_def();
  def.n = n, def.dt = 1e-2, def.threads = 1;
  REQUIRE(uc_batch_init(b, &def, NULL) == UC_OK);
  REQUIRE(uc_task_data_init(d, t, n, b->nu) == UC_OK);
  return n;
}

/* RideCommands under hostile configs (NaN, inf, huge, reversed segment, ramp, probability,
 * command ranges): uc_task_check accepts exactly the documented ones; then the schedules
 * drawn from the input are ordered and in their ranges, and each step gives every env not
 * being reset its schedule's command at the step's end, finite, and leaves the others' */
static void check_task_schedule(Reader* r)
{
  enum { K = UC_TASK_SEGMENTS };
  ucTask t = task_base(UC_TASK_RIDE_COMMANDS, UC_TASK_NOBS_RIDE);
  t.segment[0] = rd_value(r, 2.0), t.segment[1] = rd_value(r, 4.0);
  t.ramp[0] = rd_value(r, 1.0), t.ramp[1] = rd_value(r, 3.0);
  t.ramp_probability = rd_value(r, 1.0);
  for (int k = 0; k < 4; k++) t.command_range[k] = rd_value(r, 2.0);
  const double *sg = t.segment, *rp = t.ramp, *c = t.command_range;
  int ok = sg[0] > 0 && sg[0] <= sg[1] && sg[1] <= UC_TASK_MAX_SEGMENT && rp[0] >= 0 &&
           rp[0] <= rp[1] && isfinite(rp[1]) && t.ramp_probability >= 0 &&
           t.ramp_probability <= 1 && finite(c, 4) && c[0] <= c[1] && c[2] <= c[3];
  ucBatch b;
  ucTaskData d;
  const size_t n = task_envs(r, &t, ok, &b, &d);
  if (!n) return;
  for (size_t i = 0; i < n; i++) {
    REQUIRE(uc_task_reset(&t, &b, &d, i, (ucUniform){reader_next, r, NULL}, 0) == UC_OK);
    const double* s = d.schedule + i * UC_TASK_SCHEDULE;
    REQUIRE(s[0] == 0 && s[3 * K] == 0);
    for (int k = 1; k < K; k++) {
      REQUIRE(isfinite(s[k]) && s[k] >= s[k - 1]);
      REQUIRE(within(s[K + k], c[0], c[1]) && within(s[2 * K + k], c[2], c[3]));
      REQUIRE(s[3 * K + k] == 0 || within(s[3 * K + k], rp[0], rp[1]));
    }
  }
  double cmd[2], tt = rd_value(r, 100.0); /* any time, NaN and inf too: a finite command */
  uc_task_command_at(d.schedule, tt, cmd);
  REQUIRE(finite(cmd, 2));
  double act[9 * 4] = {0}, before[9 * 2], rew[9];
  float obs[9 * UC_TASK_NOBS_RIDE];
  uint8_t reset[9], term[9], trunc[9];
  int64_t steps[9];
  for (int k = 0, nsteps = 1 + rd_u8(r) % 4; k < nsteps; k++) {
    uint8_t mask = rd_u8(r);
    for (size_t i = 0; i < n; i++) reset[i] = (uint8_t)((mask >> i) & 1);
    for (size_t i = 0; i < n; i++) d.steps[i] += (int64_t)rd_u8(r) * 20; /* later segments */
    memcpy(before, d.command, sizeof(double) * 2 * n);
    memcpy(steps, d.steps, sizeof(int64_t) * n);
    REQUIRE(uc_task_step(&t, &b, &d, act, reset, NULL, obs, rew, term, trunc) == UC_OK);
    for (size_t i = 0; i < n; i++) {
      if (reset[i]) {
        REQUIRE(memcmp(before + 2 * i, d.command + 2 * i, 2 * sizeof(double)) == 0);
        continue;
      }
      uc_task_command_at(d.schedule + i * UC_TASK_SCHEDULE, (double)(steps[i] + 1) * 1e-2, cmd);
      REQUIRE(memcmp(cmd, d.command + 2 * i, sizeof cmd) == 0 && finite(cmd, 2));
    }
  }
  uc_task_data_free(&d);
  uc_batch_free(&b);
}

/* raw 32-bit draws of the input's bytes (the path task's kind) */
static uint32_t reader_raw32(void* state)
{
  Reader* r = state;
  uint32_t v = 0;
  for (int k = 0; k < 4; k++) v |= (uint32_t)rd_u8(r) << (8 * k);
  return v;
}

/* the path task under hostile options (NaN, inf, huge, reversed radius, shift, preview,
 * off_path, weight, speed ranges): uc_task_check accepts exactly the documented ones; the
 * paths drawn from the input are ones its ranges make; then hostile positions and closest
 * points (NaN, inf, 1e308) and resets: every observation in its bounds or NaN, the off-path
 * end where the lateral error is past off_path; a hostile set_path refused exactly when its
 * parameters are no draw's, the env's path left as it was */
static void check_task_path(Reader* r)
{
  ucTask t = task_base(UC_TASK_PATH, UC_TASK_NOBS_PATH);
  t.radius_range[0] = rd_value(r, 1.5), t.radius_range[1] = rd_value(r, 3.0);
  t.lane_shift[0] = rd_value(r, 0.5), t.lane_shift[1] = rd_value(r, 1.0);
  t.off_path = rd_value(r, 1.0), t.cross_track_weight = rd_value(r, 0.25);
  t.preview[0] = rd_value(r, 0.5), t.preview[1] = rd_value(r, 1.0);
  t.command_range[0] = rd_value(r, 0.3), t.command_range[1] = rd_value(r, 0.8);
  const double *rr = t.radius_range, *ls = t.lane_shift, *pv = t.preview, *c = t.command_range;
  int ok = rr[0] > 0 && rr[0] <= rr[1] && rr[1] <= 1000 && ls[0] >= 0 && ls[0] <= ls[1] &&
           ls[1] <= 10 && t.off_path > 0 && t.off_path <= 100 &&
           isfinite(t.cross_track_weight) && t.cross_track_weight >= 0 && pv[0] >= 0 &&
           pv[0] <= 100 && pv[1] >= 0 && pv[1] <= 100 && isfinite(c[0]) && isfinite(c[1]) &&
           c[0] <= c[1];
  ucBatch b;
  ucTaskData d;
  const size_t n = task_envs(r, &t, ok, &b, &d);
  if (!n) return;
  for (size_t i = 0; i < n; i++) {
    REQUIRE(uc_task_reset(&t, &b, &d, i, (ucUniform){reader_next, r, reader_raw32}, 0) == UC_OK);
    const double* q = d.path_params + i * UC_TASK_PATH_PARAMS;
    REQUIRE(q[0] == 0 || q[0] == 1 || q[0] == 2);
    REQUIRE(within(q[1], rr[0], rr[1]) && (q[2] == 1 || q[2] == -1));
    if (q[0] == 2)
      REQUIRE(within(q[2] * q[3], ls[0], ls[1]) && within(q[4], 2.0, 4.0) &&
              d.paths[i].kind == UC_PATH_SPLINE);
    else
      REQUIRE(q[3] == 0 && q[4] == 0);
    REQUIRE(within(d.command[2 * i], c[0], c[1]) && d.command[2 * i + 1] == 0);
    REQUIRE(d.arc[i] == 0 && d.lateral[i] == 0);
  }
  double act[9 * 4] = {0}, rew[9];
  float obs[9 * UC_TASK_NOBS_PATH];
  uint8_t reset[9], term[9], trunc[9];
  for (int k = 0, nsteps = 1 + rd_u8(r) % 4; k < nsteps; k++) {
    uint8_t mask = rd_u8(r);
    for (size_t i = 0; i < n; i++) {
      reset[i] = (uint8_t)((mask >> i) & 1);
      if (rd_u8(r) & 1) { /* a hostile position and closest point */
        b.x[i * UC_NX + 0] = rd_value(r, 1.0), b.x[i * UC_NX + 1] = rd_value(r, 1.0);
        d.arc[i] = rd_value(r, 10.0);
      }
    }
    REQUIRE(uc_task_step(&t, &b, &d, act, reset, NULL, obs, rew, term, trunc) == UC_OK);
    for (size_t i = 0; i < n; i++) {
      for (int j = 0; j < UC_TASK_NOBS_PATH; j++) {
        float v = obs[i * UC_TASK_NOBS_PATH + (size_t)j];
        REQUIRE(isnan(v) || fabsf(v) <= (float)t.obs_high[j]);
      }
      if (!reset[i] && fabs(d.lateral[i]) > t.off_path) REQUIRE(term[i]);
      if (reset[i]) REQUIRE(rew[i] == 0 && !term[i]);
    }
  }
  double q[UC_TASK_PATH_PARAMS];
  for (int k = 0; k < UC_TASK_PATH_PARAMS; k++) q[k] = rd_value(r, 2.0);
  q[0] = (double)(rd_u8(r) % 5) - 1.0; /* -1 .. 3: the kinds and one past them */
  const int side = q[2] == 1 || q[2] == -1;
  /* a lane change of shift and length both near 0 puts two of its points on one
   * (3 + length, shift against 3, 0: corpus/regress_lane_change_repeated_point), which the
   * spline refuses */
  const int good = q[0] == -1 || (side && (q[0] == 0 || q[0] == 1) && q[1] > 0 &&
                                  q[1] <= UC_PATH_MAX_RADIUS) ||
                   (side && q[0] == 2 && isfinite(q[3]) && isfinite(q[4]) &&
                    fabs(q[3]) < 1e3 && fabs(q[4]) < 1e3 && hypot(q[3], q[4]) >= 1e-6);
  ucPath before = d.paths[0];
  ucStatus st = uc_task_set_path(&t, &d, 0, q);
  REQUIRE(valid_status(st));
  if (good) REQUIRE(st == UC_OK);
  if (st != UC_OK) REQUIRE(memcmp(&before, &d.paths[0], sizeof before) == 0);
  uc_task_data_free(&d);
  uc_batch_free(&b);
}

int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size)
{
  Reader r = {data, size}, rp = {data, size};
  check_path(&rp); /* the same bytes read as a path */
#ifdef UC_FUZZ_PATHS_ONLY /* a run on the paths alone: FUZZ_CFLAGS=-DUC_FUZZ_PATHS_ONLY */
  return 0;
#endif
  if (size > 0 && data[0] == UC_FUZZ_SCHEDULE) { /* the RideCommands section alone */
    r.p++, r.n--;
    check_task_schedule(&r);
    return 0;
  }
  if (size > 0 && data[0] == UC_FUZZ_PATH_TASK) { /* the path task section alone */
    r.p++, r.n--;
    check_task_path(&r);
    return 0;
  }
  ucModel m;
  if (!decode_model(&r, &m)) return 0;
  double x[UC_NX] = {0}, Q[UC_NQ] = {0}, u[6] = {0}; /* check_batch reads all 6 torques */
  ucActuation act = UC_ACT_ALL;
  decode_state(&r, &m, x);
  int torques = decode_forces(&r, Q, &act, u);
  double dt = (rd_u8(&r) & 1) ? rd_value(&r, 1e-2) : 1e-4 * (1 + rd_u8(&r));
  int substeps = 1 + rd_u8(&r) % 4;
  if (rd_u8(&r) == 255) substeps = -(int)rd_u8(&r); /* the argument check */
  check_all(&m, x, Q, dt, substeps);
  if (torques) check_jacobians(&m, x, act, u, dt, substeps);
  check_task(&r, &m, x);
  check_plan(&r, &m, x);
  check_batch(&r, &m, x, u, dt, substeps);
  return 0;
}

#ifndef UC_LIBFUZZER
static long run_file(const char* path)
{
  FILE* f = fopen(path, "rb");
  if (!f) {
    perror(path);
    exit(2);
  }
  uint8_t buf[1 << 16];
  size_t n = fread(buf, 1, sizeof buf, f);
  fclose(f);
  LLVMFuzzerTestOneInput(buf, n);
  return 1;
}

/* replays files and directories of inputs: ./fuzz_replay corpus/ crash-123 */
int main(int argc, char** argv)
{
  long runs = 0;
  for (int a = 1; a < argc; a++) {
    struct stat s;
    if (stat(argv[a], &s) == 0 && S_ISDIR(s.st_mode)) {
      DIR* d = opendir(argv[a]);
      struct dirent* e;
      while (d && (e = readdir(d))) {
        if (e->d_name[0] == '.') continue;
        char path[4096];
        snprintf(path, sizeof path, "%s/%s", argv[a], e->d_name);
        runs += run_file(path);
      }
      if (d) closedir(d);
    } else {
      runs += run_file(argv[a]);
    }
  }
  printf("fuzz_core: %ld inputs replayed, all contracts held\n", runs);
  return 0;
}
#endif
