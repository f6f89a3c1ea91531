/* test_core.c -- plain C tests of the core, no Python. Run: ./test_core [name-filter] */
#define _POSIX_C_SOURCE 200809L /* fork, waitpid: the planner's hand-off in a forked child */
#include "unicycle.h"
#include "internal.h" /* the lane groups and ucu_sincos */

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>


/* uc_batch_init of the def with these fields (the rest uc_default_batch_def's) */
static ucStatus batch_init(ucBatch* b, size_t n, const ucParams* p, size_t np, ucActuation act,
                           double dt, int substeps, ucSolver solver, int threads, size_t* bad)
{
  ucBatchDef d = uc_default_batch_def();
  d.n = n, d.params = p, d.nparams = np, d.actuation = act, d.dt = dt;
  d.substeps = substeps, d.solver = solver, d.threads = threads;
  return uc_batch_init(b, &d, bad);
}

static int failures, checks;
static const char* filter;

#define CHECK(cond)                                                                   \
  do {                                                                                \
    checks++;                                                                         \
    if (!(cond)) {                                                                    \
      failures++;                                                                     \
      printf("  FAIL %s:%d: %s\n", __FILE__, __LINE__, #cond);                        \
    }                                                                                 \
  } while (0)

#define CHECK_NEAR(a, b, tol) CHECK(fabs((a) - (b)) <= (tol))

typedef void (*test_fn)(void);

/* UC_TEST_SKIP: comma-separated names of tests to leave out (scripts/neon_check.sh and
 * `make valgrind`: the interrupt tests, which step 4096-env batches to and past a poll, under
 * qemu's and valgrind's slowdowns) */
static int skipped(const char* name)
{
  const char* list = getenv("UC_TEST_SKIP");
  size_t n = strlen(name);
  while (list && *list) {
    size_t len = strcspn(list, ",");
    if (len == n && !strncmp(list, name, n)) return 1;
    list += len + (list[len] == ',');
  }
  return 0;
}

static void run(const char* name, test_fn f)
{
  if (filter && !strstr(name, filter)) return;
  if (skipped(name)) {
    printf("skip %s\n", name);
    return;
  }
  int before = failures;
  f();
  printf("%s %s\n", failures == before ? "ok  " : "FAIL", name);
}

static ucModel default_model(void)
{
  ucModel m;
  ucParams p = uc_default_params();
  ucStatus st = uc_model_init(&m, &p);
  CHECK(st == UC_OK);
  return m;
}

static double max_abs(const double* x, int n)
{
  double r = 0;
  for (int i = 0; i < n; i++) r = fmax(r, fabs(x[i]));
  return r;
}

static void test_defaults(void)
{
  ucModel m = default_model();
  CHECK_NEAR(m.rho0, acos(-1.0) / 3, 1e-15); /* acos(e1 / (4 e4)) with Table 1 */
  CHECK(m.friction[UC_X0] == 0 && m.friction[UC_GAMMA] == 0 && m.friction[UC_PSI] == 0.25);
  /* the batch def's documented defaults, and a batch made of them alone */
  ucBatchDef d = uc_default_batch_def();
  CHECK(d.n == 1 && !d.params && d.nparams == 1 && d.actuation == UC_ACT_PATTERN2);
  CHECK(d.dt == 1e-3 && d.substeps == 1 && d.gamma_max == 1.0 && d.beta_max == 1.0);
  CHECK(d.solver == UC_SOLVER_DENSE && d.threads == 0);
  ucBatch b;
  CHECK(uc_batch_init(&b, &d, NULL) == UC_OK);
  CHECK(b.n == 1 && b.nu == 4 && b.spec.dt == 1e-3 && b.spec.gamma_max == 1.0 && !b.spec.sparse);
  ucParams p = uc_default_params();
  CHECK(memcmp(&b.models[0].p, &p, sizeof p) == 0); /* NULL params: Table 1 */
  uc_batch_free(&b);
  d.beta_max = 0; /* a limit must be > 0 */
  CHECK(uc_batch_init(&b, &d, NULL) == UC_ERR_ARGUMENT);
  d = uc_default_batch_def();
  d.n = 3, d.nparams = 3; /* per-env parameters need the table */
  CHECK(uc_batch_init(&b, &d, NULL) == UC_ERR_ARGUMENT);
  CHECK(uc_batch_init(&b, NULL, NULL) == UC_ERR_ARGUMENT);
}

static void test_param_validation(void)
{
  ucModel m;
  ucParams p = uc_default_params();
  p.m_b = -1;
  CHECK(uc_model_init(&m, &p) == UC_ERR_PARAM);
  p = uc_default_params();
  p.e3 = 0.45;
  CHECK(uc_model_init(&m, &p) == UC_ERR_ASSEMBLY);
  p = uc_default_params();
  p.g = NAN;
  CHECK(uc_model_init(&m, &p) == UC_ERR_PARAM);
  p = uc_default_params();
  p.I_t[1] = -1e-3;
  CHECK(uc_model_init(&m, &p) == UC_ERR_PARAM);
}

static void test_assembly_closes_loops(void)
{
  ucModel m = default_model();
  double q[UC_NQ], c[UC_NLOOP];
  for (int i = 0; i < 100; i++) {
    double psi = -7 + 0.14 * i, beta = -1 + 0.02 * i;
    CHECK(uc_assemble(&m, psi, beta, 0.3, 0.2, 0.1, 1, 2, q) == UC_OK);
    uc_loop_residual(&m, q, c);
    CHECK(max_abs(c, UC_NLOOP) < 1e-14);
  }
  CHECK(uc_assemble(&m, NAN, 0, 0, 0, 0, 0, 0, q) == UC_ERR_NONFINITE);
}

static void consistent_start(const ucModel* m, double* x)
{
  CHECK(uc_assemble(m, 0.3, 0.2, 0.1, 0.15, 0.2, 0, 0, x) == UC_OK);
  double* qd = x + UC_NQ;
  memset(qd, 0, sizeof(double) * UC_NQ);
  qd[UC_PSI] = 2.0;
  qd[UC_ALPHA] = 0.5;
  qd[UC_GAMMA] = -0.3;
  qd[UC_BETA] = 0.4;
  qd[UC_ETA] = 1.0;
  CHECK(uc_complete_velocity(m, x, qd) == UC_OK);
}

static void test_mass_matrix_symmetric_positive(void)
{
  ucModel m = default_model();
  double x[UC_NX], M[UC_NQ * UC_NQ];
  consistent_start(&m, x);
  uc_mass_matrix(&m, x, M);
  for (int i = 0; i < UC_NQ; i++)
    for (int j = 0; j < UC_NQ; j++) CHECK(M[i * UC_NQ + j] == M[j * UC_NQ + i]);
  /* translation carries the whole mass: 1 + 3.5 + 2 (0.5 + 0.5) + 2 */
  CHECK_NEAR(M[0], 8.5, 1e-14);
  CHECK_NEAR(M[UC_NQ + 1], 8.5, 1e-14);
  /* kinetic energy of any velocity is positive */
  CHECK(uc_energy(&m, x, x + UC_NQ) > 0 || m.p.g != 0);
}

static void test_accelerations_satisfy_kkt(void)
{
  ucModel m = default_model();
  double x[UC_NX], Q[UC_NQ] = {0, 0, 1, 0, 0, -1, 0.5, 0.2, -0.3, 0.1, 0.4};
  consistent_start(&m, x);
  double qdd[UC_NQ], lam[UC_NC], M[UC_NQ * UC_NQ], h[UC_NQ], A[UC_NC * UC_NQ], b[UC_NC];
  CHECK(uc_accelerations(&m, x, x + UC_NQ, Q, qdd, lam) == UC_OK);
  uc_mass_bias(&m, x, x + UC_NQ, M, h);
  uc_constraint_jacobian(&m, x, A);
  uc_constraint_bias(&m, x, x + UC_NQ, b);
  double r = 0;
  for (int i = 0; i < UC_NQ; i++) {
    double s = h[i] - Q[i];
    for (int j = 0; j < UC_NQ; j++) s += M[i * UC_NQ + j] * qdd[j];
    for (int k = 0; k < UC_NC; k++) s -= A[k * UC_NQ + i] * lam[k];
    r = fmax(r, fabs(s));
  }
  CHECK(r < 1e-11);
  for (int k = 0; k < UC_NC; k++) {
    double s = b[k];
    for (int j = 0; j < UC_NQ; j++) s += A[k * UC_NQ + j] * qdd[j];
    CHECK(fabs(s) < 1e-11);
  }
}

static void test_energy_conserved(void)
{
  ucParams p = uc_default_params();
  p.g = -9.81;
  p.f_psi = p.f_alpha = p.f_beta = p.f_th1 = p.f_th2 = p.f_th3 = p.f_th4 = p.f_eta = 0;
  ucModel m;
  CHECK(uc_model_init(&m, &p) == UC_OK);
  double x[UC_NX], Q[UC_NQ] = {0};
  consistent_start(&m, x);
  double E0 = uc_energy(&m, x, x + UC_NQ), worst = 0;
  for (int i = 0; i < 5000; i++) {
    CHECK(uc_step(&m, x, Q, 1e-3, 1) == UC_OK);
    worst = fmax(worst, fabs(uc_energy(&m, x, x + UC_NQ) - E0));
  }
  CHECK(worst / fabs(E0) < 1e-8);
}

static void test_step_keeps_constraints(void)
{
  ucModel m = default_model();
  double x[UC_NX], Q[UC_NQ] = {0, 0, 1.0, 0, 0, -1.0, 0, 0.3, 0, 0.3, 0.2};
  double c[UC_NLOOP], A[UC_NC * UC_NQ];
  consistent_start(&m, x);
  for (int i = 0; i < 200; i++) {
    CHECK(uc_step(&m, x, Q, 1e-3, 2) == UC_OK);
    uc_loop_residual(&m, x, c);
    CHECK(max_abs(c, UC_NLOOP) <= 1e-12);
    uc_constraint_jacobian(&m, x, A);
    for (int k = 0; k < UC_NC; k++) {
      double s = 0;
      for (int j = 0; j < UC_NQ; j++) s += A[k * UC_NQ + j] * x[UC_NQ + j];
      CHECK(fabs(s) <= 1e-12);
    }
  }
}

static void test_failures_leave_state(void)
{
  ucModel m = default_model();
  double x[UC_NX], x0[UC_NX], Q[UC_NQ] = {0};
  consistent_start(&m, x);
  memcpy(x0, x, sizeof x);
  Q[UC_ETA] = NAN;
  CHECK(uc_step(&m, x, Q, 1e-3, 1) == UC_ERR_NONFINITE);
  CHECK(memcmp(x, x0, sizeof x) == 0);
  Q[UC_ETA] = 0;
  CHECK(uc_step(&m, x, Q, 0.0, 1) == UC_ERR_ARGUMENT);
  CHECK(uc_step(&m, x, Q, 1e-3, 0) == UC_ERR_ARGUMENT);
  CHECK(memcmp(x, x0, sizeof x) == 0);
  /* the singular configuration is refused, not integrated */
  CHECK(uc_assemble(&m, 0, 0, 0, acos(-1.0) / 2, 0, 0, 0, x) == UC_OK);
  memset(x + UC_NQ, 0, sizeof(double) * UC_NQ);
  double qdd[UC_NQ];
  CHECK(uc_accelerations(&m, x, x + UC_NQ, Q, qdd, NULL) == UC_ERR_SOLVE);
}

static void test_actuators(void)
{
  double Q[UC_NQ];
  double u2[4] = {3, 1, 2, 4};
  uc_actuate(UC_ACT_PATTERN2, u2, Q);
  CHECK(Q[UC_PSI] == 3 && Q[UC_BETA] == -3 && Q[UC_TH2] == 1 && Q[UC_TH4] == 2 && Q[UC_ETA] == 4);
  double u1[3] = {5, 6, 7};
  uc_actuate(UC_ACT_PATTERN1, u1, Q);
  CHECK(Q[UC_TH1] == 5 && Q[UC_TH3] == 6 && Q[UC_ETA] == 7 && Q[UC_PSI] == 0 && Q[UC_BETA] == 0);
  CHECK(uc_actuation_size(UC_ACT_ALL) == 6 && uc_actuation_size((ucActuation)9) == 0);
  uc_actuate((ucActuation)9, u1, Q);
  CHECK(max_abs(Q, UC_NQ) == 0);
  /* the torque columns are uc_actuate of the unit torques */
  for (int act = UC_ACT_PATTERN1; act <= UC_ACT_ALL; act++) {
    const int nu = uc_actuation_size((ucActuation)act), ld = 8, c0 = 1;
    double T[UC_NQ * 8], e[6] = {0};
    uci_torque_columns((ucActuation)act, nu, T, ld, c0);
    for (int j = 0; j < nu; j++) {
      e[j] = 1;
      uc_actuate((ucActuation)act, e, Q);
      e[j] = 0;
      for (int i = 0; i < UC_NQ; i++) CHECK(T[i * ld + c0 + j] == Q[i]);
    }
  }
}

static ucTask balance_task(void)
{
  ucTask t;
  memset(&t, 0, sizeof t);
  t.kind = UC_TASK_BALANCE;
  t.nobs = UC_TASK_NOBS_BALANCE;
  for (int k = 0; k < 6; k++) t.limit[k] = 10.0 * (k + 1);
  for (int k = 0; k < UC_TASK_MAX_OBS; k++) t.obs_high[k] = 50.0;
  t.fall_roll = t.fall_pitch = 0.5;
  t.effort_weight = 0.05;
  t.speed_scale = t.heading_scale = 1.0;
  t.max_steps = 2;
  return t;
}

static void test_task_check_and_torques(void)
{
  ucTask t = balance_task();
  CHECK(uc_task_check(&t, 4) == UC_OK);
  CHECK(uc_task_check(&t, 7) == UC_ERR_ARGUMENT);
  t.nobs = UC_TASK_NOBS_RIDE; /* the wrong size for Balance */
  CHECK(uc_task_check(&t, 4) == UC_ERR_ARGUMENT);
  t = balance_task();
  t.fall_pitch = 1.6; /* past pi/2 */
  CHECK(uc_task_check(&t, 4) == UC_ERR_ARGUMENT);
  t = balance_task();
  t.limit[3] = NAN;
  CHECK(uc_task_check(&t, 4) == UC_ERR_ARGUMENT && uc_task_check(&t, 3) == UC_OK);
  t = balance_task();
  double a[4] = {-100, 5, 1e300, -0.0}, u[4];
  CHECK(uc_task_torques(&t, 4, a, u) == UC_OK);
  CHECK(u[0] == -10 && u[1] == 5 && u[2] == 30 && u[3] == 0);
  t.normalized = 1;
  CHECK(uc_task_torques(&t, 4, a, u) == UC_OK);
  CHECK(u[0] == -10 && u[1] == 20 && u[2] == 30 && u[3] == 0);
  a[1] = NAN;
  CHECK(uc_task_torques(&t, 4, a, u) == UC_ERR_NONFINITE);
}

static void test_task_step(void)
{
  ucParams p = uc_default_params();
  ucBatch b;
  CHECK(batch_init(&b, 2, &p, 1, UC_ACT_PATTERN2, 1e-2, 1, UC_SOLVER_DENSE, 1, NULL) == UC_OK);
  ucTask t = balance_task();
  ucTaskData d;
  CHECK(uc_task_data_init(&d, &t, 2, b.nu) == UC_OK);
  double act[8] = {1, 2, 3, 4, 0, 0, 0, NAN}, x0[2 * UC_NX];
  float obs[2 * UC_TASK_NOBS_BALANCE];
  double rew[2];
  uint8_t term[2], trunc[2];
  memcpy(x0, b.x, sizeof x0);
  /* one bad action: nothing moves, in either env */
  CHECK(uc_task_step(&t, &b, &d, act, NULL, NULL, obs, rew, term, trunc) == UC_ERR_NONFINITE);
  CHECK(memcmp(x0, b.x, sizeof x0) == 0 && d.steps[0] == 0 && d.steps[1] == 0);
  act[7] = 0;
  CHECK(uc_task_step(&t, &b, &d, act, NULL, NULL, obs, rew, term, trunc) == UC_OK);
  CHECK(b.u_last[0] == 1 && b.u_last[3] == 4 && d.steps[0] == 1 && !trunc[0] && !term[0]);
  CHECK(rew[1] > 0.9999 && rew[1] <= 1.0); /* near upright, no torque */
  CHECK(rew[0] < 1.0 && rew[0] > 0.9);
  CHECK(fabsf(obs[9] - 1.0f) < 1e-3f); /* cos(psi): the crank starts at 0 */
  uint8_t reset[2] = {1, 0};
  CHECK(uc_task_step(&t, &b, &d, act, reset, NULL, obs, rew, term, trunc) == UC_OK);
  CHECK(d.steps[0] == 0 && rew[0] == 0 && !term[0] && !trunc[0]);
  CHECK(memcmp(b.x, b.x_reset, sizeof(double) * UC_NX) == 0);
  CHECK(d.steps[1] == 2 && trunc[1]); /* max_steps = 2 */
  b.x[UC_NX + UC_GAMMA] = 0.6;      /* env 1 past the roll limit */
  uc_task_fallen_all(&t, &b, term);
  CHECK(!term[0] && term[1]);
  CHECK(uc_task_step(&t, NULL, &d, act, NULL, NULL, obs, rew, term, trunc) == UC_ERR_ARGUMENT);
  uc_task_data_free(&d);
  uc_batch_free(&b);
}

/* uc_task_load and uc_task_load_f32 over blocks: float32 actions give the
 * torques of their float64 casts; a bad one anywhere (a later check block, the
 * partial last one) is named and changes no torque */
static void test_task_load(void)
{
  ucParams p = uc_default_params();
  ucBatch b;
  enum { N = 300 }; /* 1200 torques: a full check block and a partial one */
  CHECK(batch_init(&b, N, &p, 1, UC_ACT_PATTERN2, 1e-2, 1, UC_SOLVER_DENSE, 1, NULL) == UC_OK);
  ucTask t = balance_task();
  static double a64[N * 4], u64[N * 4], u0[N * 4];
  static float a32[N * 4];
  for (int normalized = 0; normalized < 2; normalized++) {
    t.normalized = normalized;
    for (int k = 0; k < N * 4; k++) a32[k] = (float)(40.0 * sin(0.37 * k + 1.0)), a64[k] = a32[k];
    CHECK(uc_task_load(&t, &b, a64, NULL) == UC_OK);
    memcpy(u64, b.u_last, sizeof u64);
    memset(b.u_last, 0, sizeof u64);
    CHECK(uc_task_load_f32(&t, &b, a32, NULL) == UC_OK);
    CHECK(memcmp(u64, b.u_last, sizeof u64) == 0);
    for (int k = 0; k < N * 4; k++) {
      double lim = t.limit[k % 4], v = normalized ? fmax(-1, fmin(1, a64[k])) * lim
                                                  : fmax(-lim, fmin(lim, a64[k]));
      CHECK(b.u_last[k] == v);
    }
  }
  memcpy(u0, b.u_last, sizeof u0);
  const int bad_at[3] = {1100, N * 4 - 1, 5};
  for (int j = 0; j < 3; j++) {
    size_t bad = 0;
    a32[bad_at[j]] = j == 1 ? -INFINITY : NAN;
    a64[bad_at[j]] = a32[bad_at[j]];
    CHECK(uc_task_load_f32(&t, &b, a32, &bad) == UC_ERR_NONFINITE && bad == (size_t)bad_at[j]);
    CHECK(uc_task_load(&t, &b, a64, &bad) == UC_ERR_NONFINITE && bad == (size_t)bad_at[j]);
    CHECK(memcmp(u0, b.u_last, sizeof u0) == 0);
    a32[bad_at[j]] = 0, a64[bad_at[j]] = 0;
  }
  CHECK(uc_task_load_f32(&t, NULL, a32, NULL) == UC_ERR_ARGUMENT);
  uc_batch_free(&b);
}

/* the task step's lane groups (full ones and a remainder) give each env the
 * bits of the one-env observation and reward, Balance and Ride with noise */
static void test_task_lanes_match_one_env(void)
{
  ucParams p = uc_default_params();
  enum { N = 19 };
  for (int kind = 0; kind < 2; kind++) {
    ucBatch b;
    CHECK(batch_init(&b, N, &p, 1, UC_ACT_PATTERN2, 1e-2, 1, UC_SOLVER_DENSE, 1, NULL) ==
          UC_OK);
    ucTask t = balance_task();
    t.max_steps = 0;
    if (kind) {
      t.kind = UC_TASK_RIDE, t.nobs = UC_TASK_NOBS_RIDE;
      t.obs_high[0] = 1e-3; /* one component clipped */
    }
    ucTaskData d;
    CHECK(uc_task_data_init(&d, &t, N, b.nu) == UC_OK);
    static double act[N * 4], noise[N * UC_TASK_MAX_OBS];
    static float obs[N * UC_TASK_MAX_OBS];
    double rew[N];
    uint8_t term[N], trunc[N];
    for (int i = 0; i < N; i++) {
      d.command[2 * i] = 0.1 * i, d.command[2 * i + 1] = 7.0 - i; /* wrapped headings */
      b.x[i * UC_NX + UC_ETA] = 3.0 * i - 20.0;                   /* and eta */
    }
    for (int k = 0; k < N * 4; k++) act[k] = 2.0 * sin(k);
    for (int k = 0; k < N * t.nobs; k++) noise[k] = 1e-3 * cos(k);
    CHECK(uc_task_step(&t, &b, &d, act, NULL, noise, obs, rew, term, trunc) == UC_OK);
    for (int i = 0; i < N; i++) {
      float o1[UC_TASK_MAX_OBS];
      const double* x = b.x + i * UC_NX;
      uc_task_observe(&t, &b.models[0], x, d.command + 2 * i, noise + i * t.nobs, o1);
      CHECK(memcmp(o1, obs + i * t.nobs, sizeof(float) * (size_t)t.nobs) == 0);
      double r = uc_task_reward(&t, &b.models[0], x, b.u_last + 4 * i, 4, d.command + 2 * i);
      CHECK(memcmp(&r, &rew[i], sizeof r) == 0);
      CHECK(term[i] == uc_task_fallen(&t, x, b.status[i]) && !trunc[i] && d.steps[i] == 1);
    }
    uc_task_data_free(&d);
    uc_batch_free(&b);
  }
}

static void test_batch_assemble(void)
{
  ucParams p = uc_default_params();
  ucBatch b;
  CHECK(batch_init(&b, 3, &p, 1, UC_ACT_PATTERN2, 1e-2, 1, UC_SOLVER_DENSE, 1, NULL) == UC_OK);
  double f[20] = {0.7, 0.2, -0.1, 0.3, 1.0, 2.0, -0.5, 0.4, -0.3, 0.6,
                  -2.0, 0.0, 0.05, -0.2, -3.0, 0.0, 0.1, 0.0, 0.0, 0.0};
  int64_t idx[2] = {2, 0};
  double x[2 * UC_NX], c[UC_NLOOP], A[UC_NC * UC_NQ];
  size_t bad = 99;
  CHECK(uc_batch_assemble(&b, idx, 2, f, x, &bad) == UC_OK);
  for (int j = 0; j < 2; j++) {
    const double* xj = x + j * UC_NX;
    CHECK(xj[UC_PSI] == f[10 * j] && xj[UC_ALPHA] == f[10 * j + 1] &&
          xj[UC_BETA] == f[10 * j + 3] && xj[UC_NQ + UC_ETA] == f[10 * j + 9]);
    uc_loop_residual(&b.models[0], xj, c);
    CHECK(max_abs(c, UC_NLOOP) < 1e-13);
    uc_constraint_jacobian(&b.models[0], xj, A);
    for (int r = 0; r < UC_NC; r++) {
      double s = 0;
      for (int k = 0; k < UC_NQ; k++) s += A[r * UC_NQ + k] * xj[UC_NQ + k];
      CHECK(fabs(s) < 1e-12);
    }
  }
  idx[1] = 3;
  CHECK(uc_batch_assemble(&b, idx, 2, f, x, &bad) == UC_ERR_ARGUMENT);
  f[0] = NAN;
  CHECK(uc_batch_assemble(&b, NULL, 2, f, x, &bad) == UC_ERR_NONFINITE && bad == 0);
  uc_batch_free(&b);
}

/* a ucUniform for the tests: the numbers of a table, in turn */
typedef struct {
  const double* u;
  int next;
} table_draws;

static double table_next(void* state)
{
  table_draws* t = state;
  return t->u[t->next++];
}

/* uc_task_reset draws beta, gamma, alpha, the five free rates, psi, then Ride's command,
 * with NumPy's arithmetic, and assembles what uc_batch_assemble would from them */
static void test_task_reset(void)
{
  ucParams p = uc_default_params();
  ucBatch b;
  CHECK(batch_init(&b, 3, &p, 1, UC_ACT_PATTERN2, 1e-2, 1, UC_SOLVER_DENSE, 1, NULL) == UC_OK);
  ucTask t = balance_task();
  t.kind = UC_TASK_RIDE, t.nobs = UC_TASK_NOBS_RIDE;
  t.init_noise = 0.2, t.init_rate_noise = 0.5, t.random_crank = 1;
  const double range[4] = {0.2, 1.0, -0.5, 0.5};
  memcpy(t.command_range, range, sizeof range);
  CHECK(uc_task_check(&t, b.nu) == UC_OK);
  ucTaskData d;
  CHECK(uc_task_data_init(&d, &t, 3, b.nu) == UC_OK);
  const double u[11] = {0.1, 0.9, 0.35, 0.0, 0.5, 0.25, 0.75, 0.999, 0.6, 0.3, 0.8};
  table_draws g = {u, 0};
  d.steps[2] = 7, b.status[2] = UC_ERR_FALL, b.t[2] = 3.0;
  CHECK(uc_task_reset(&t, &b, &d, 2, (ucUniform){table_next, &g, NULL}, 0) == UC_OK);
  CHECK(g.next == 11 && d.steps[2] == 0 && b.status[2] == UC_OK && b.t[2] == 0);
  double f[10] = {UC_TWO_PI * u[8], 0.2 * (-1.0 + 2.0 * u[2]), 0.2 * (-1.0 + 2.0 * u[1]),
                  0.2 * (-1.0 + 2.0 * u[0]), 0};
  for (int r = 0; r < 5; r++) f[5 + r] = 0.5 * (-1.0 + 2.0 * u[3 + r]);
  double x[UC_NX];
  int64_t two = 2;
  CHECK(uc_batch_assemble(&b, &two, 1, f, x, NULL) == UC_OK);
  CHECK(memcmp(x, b.x + 2 * UC_NX, sizeof x) == 0);
  CHECK(d.command[4] == 0.2 + (1.0 - 0.2) * u[9] && d.command[5] == -0.5 + 1.0 * u[10]);
  /* next_step: into the reset state only; without the crank psi is not drawn */
  t.random_crank = 0, g.next = 0;
  double x1[UC_NX];
  memcpy(x1, b.x + UC_NX, sizeof x1);
  CHECK(uc_task_reset(&t, &b, &d, 1, (ucUniform){table_next, &g, NULL}, 1) == UC_OK);
  CHECK(g.next == 10 && memcmp(x1, b.x + UC_NX, sizeof x1) == 0);
  CHECK(b.x_reset[UC_NX + UC_PSI] == 0 && d.command[2] == 0.2 + (1.0 - 0.2) * u[8]);
  CHECK(uc_task_reset(&t, &b, &d, 3, (ucUniform){table_next, &g, NULL}, 0) == UC_ERR_ARGUMENT);
  CHECK(uc_task_reset(&t, &b, &d, 0, (ucUniform){NULL, &g, NULL}, 0) == UC_ERR_ARGUMENT);
  uc_task_data_free(&d);
  uc_batch_free(&b);
}

/* a ucUniform's raw 32-bit draws for the tests: a table's, in turn */
typedef struct {
  const double* u;
  int next;
  const uint32_t* w;
  int next32;
} table_draws32;

static double table32_next(void* state)
{
  table_draws32* t = state;
  return t->u[t->next++];
}

static uint32_t table32_raw(void* state)
{
  table_draws32* t = state;
  return t->w[t->next32++];
}

static ucTask path_task(void)
{
  ucTask t = balance_task();
  t.kind = UC_TASK_PATH, t.nobs = UC_TASK_NOBS_PATH, t.max_steps = 0, t.random_crank = 1;
  const double range[4] = {0.3, 0.8, 0.0, 0.0};
  memcpy(t.command_range, range, sizeof range);
  t.radius_range[0] = t.radius_range[1] = 2.0;
  t.lane_shift[0] = 0.5, t.lane_shift[1] = 1.0;
  t.off_path = 1.0, t.cross_track_weight = 0.25, t.preview[0] = 0.5, t.preview[1] = 1.0;
  t.obs_high[13] = 2.0, t.obs_high[14] = t.obs_high[15] = t.obs_high[16] = 10.0;
  return t;
}

/* the path task: its draws (integers(3) by Lemire's rejection on 32-bit draws, then the
 * radius, side, lane change, speed with NumPy's arithmetic), a circle's errors after a step
 * as the geometry gives them, and a NaN env that leaves its neighbours' outputs alone */
static void test_task_path(void)
{
  enum { N = 3, NO = UC_TASK_NOBS_PATH };
  ucParams p = uc_default_params();
  ucTask t = path_task();
  CHECK(uc_task_check(&t, 4) == UC_OK);
  t.radius_range[0] = 0.0;
  CHECK(uc_task_check(&t, 4) == UC_ERR_ARGUMENT);
  t = path_task(), t.nobs = UC_TASK_NOBS_RIDE;
  CHECK(uc_task_check(&t, 4) == UC_ERR_ARGUMENT);
  t = path_task(), t.off_path = 0.0;
  CHECK(uc_task_check(&t, 4) == UC_ERR_ARGUMENT);
  t = path_task();
  ucBatch b[2];
  ucTaskData d[2];
  /* a raw 0 is rejected (its low half below (2^32 - 3) mod 3 = 1), 2^28 draws 0: a circle;
   * 3 2^30 draws 2: a lane change */
  const uint32_t circle[2] = {0, 1u << 28}, lane[1] = {3u << 30};
  const double u[16] = {0.1, 0.9, 0.35, 0.0, 0.5, 0.25, 0.75, 0.999, 0.6, 0.3, 0.8,
                        0.5, 0.3, 0.7, 0.25, 0.6};
  for (int k = 0; k < 2; k++) {
    CHECK(batch_init(&b[k], N, &p, 1, UC_ACT_PATTERN2, 1e-2, 1, UC_SOLVER_DENSE, 1, NULL) ==
          UC_OK);
    CHECK(uc_task_data_init(&d[k], &t, N, b[k].nu) == UC_OK);
    CHECK(d[k].paths[0].kind == UC_PATH_LINE && d[k].path_params[0] == -1.0);
    for (size_t i = 0; i < N; i++) {
      table_draws32 g = {u, 0, circle, 0};
      CHECK(uc_task_reset(&t, &b[k], &d[k], i, (ucUniform){table32_next, &g, table32_raw}, 0) ==
            UC_OK);
      CHECK(g.next == 14 && g.next32 == 2);
    }
  }
  const double* q = d[0].path_params + UC_TASK_PATH_PARAMS;
  CHECK(q[0] == 0.0 && q[1] == 2.0 && q[2] == 1.0 && d[0].paths[1].kind == UC_PATH_CIRCLE);
  CHECK(d[0].command[2] == 0.3 + (0.8 - 0.3) * u[13] && d[0].command[3] == 0.0);
  table_draws32 g = {u, 0, lane, 0};
  ucTaskData dl;
  CHECK(uc_task_data_init(&dl, &t, N, b[0].nu) == UC_OK);
  CHECK(uc_task_reset(&t, &b[0], &dl, 2, (ucUniform){table32_next, &g, table32_raw}, 1) == UC_OK);
  q = dl.path_params + 2 * UC_TASK_PATH_PARAMS;
  CHECK(g.next == 16 && g.next32 == 1 && q[0] == 2.0 && q[2] == 1.0);
  CHECK(q[3] == 1.0 * (0.5 + 0.5 * u[13]) && q[4] == 2.0 + 2.0 * u[14]);
  CHECK(dl.paths[2].kind == UC_PATH_SPLINE && dl.command[4] == 0.3 + 0.5 * u[15]);
  CHECK(uc_task_reset(&t, &b[0], &dl, 0, (ucUniform){table32_next, &g, NULL}, 0) ==
        UC_ERR_ARGUMENT);
  uc_task_data_free(&dl);
  /* env 1 0.2 m inside its left circle of radius 2 at 0.3 rad; env 0 NaN in batch 1 */
  const double R = 2.0, th = 0.3;
  for (int k = 0; k < 2; k++) {
    b[k].x[UC_NX + 0] = (R - 0.2) * sin(th), b[k].x[UC_NX + 1] = R - (R - 0.2) * cos(th);
    d[k].arc[1] = R * th - 0.3;
  }
  b[1].x[UC_BETA] = NAN;
  float obs[2][N * NO];
  double rew[2][N], act[4 * N] = {0};
  uint8_t term[2][N], trunc[2][N];
  for (int k = 0; k < 2; k++)
    CHECK(uc_task_step(&t, &b[k], &d[k], act, NULL, NULL, obs[k], rew[k], term[k], trunc[k]) ==
          UC_OK);
  const double *x = b[0].x + UC_NX, ang = atan2(x[0], R - x[1]);
  CHECK_NEAR(d[0].arc[1], R * ang, 1e-9);
  CHECK_NEAR(d[0].lateral[1], R - hypot(x[0], x[1] - R), 1e-9);
  CHECK_NEAR(d[0].lateral[1], 0.2, 0.01);
  CHECK_NEAR(d[0].command[3], ang, 1e-9);
  CHECK(obs[0][NO + 13] == (float)d[0].lateral[1] && obs[0][NO + 14] == 0.5f &&
        obs[0][NO + 16] == 0.5f);
  CHECK(!term[0][1] && rew[0][1] < 1.0 - 0.25 * 0.2 / 1.0 + 1e-3);
  /* the NaN env ends, its neighbours' outputs are the same bits */
  CHECK(term[1][0] && !term[0][0]);
  for (int i = 1; i < N; i++) {
    CHECK(memcmp(obs[0] + i * NO, obs[1] + i * NO, NO * sizeof(float)) == 0);
    CHECK(rew[0][i] == rew[1][i] && term[0][i] == term[1][i]);
    CHECK(d[0].arc[i] == d[1].arc[i] && d[0].lateral[i] == d[1].lateral[i]);
  }
  /* off the path: 1.5 m out ends the episode, the penalty saturated */
  b[0].x[UC_NX + 1] -= 1.5;
  CHECK(uc_task_step(&t, &b[0], &d[0], act, NULL, NULL, obs[0], rew[0], term[0], trunc[0]) ==
        UC_OK);
  CHECK(term[0][1] && fabs(d[0].lateral[1]) > 1.0 && obs[0][NO + 13] == (float)d[0].lateral[1]);
  const double bad[UC_TASK_PATH_PARAMS] = {0.0, 2.0, 0.5, 0.0, 0.0};
  CHECK(uc_task_set_path(&t, &d[0], 1, bad) == UC_ERR_ARGUMENT && d[0].path_params[5] == 0.0 &&
        d[0].paths[1].kind == UC_PATH_CIRCLE);
  for (int k = 0; k < 2; k++) {
    uc_task_data_free(&d[k]);
    uc_batch_free(&b[k]);
  }
}

/* the task of n 12-states (task_states.c, unicycle.jax's env): env by env the one-env
 * entries' bits on the 22-state with those coordinates and rates; the vector's task; NaN
 * torque rows for a non-finite action; uc_task_set_paths naming the first refused row;
 * uc_path_spline_at_n uc_path_spline_at's bits */
static void test_task_faces(void)
{
  double v[UC_TASK_VECTOR] = {1, 0, 10, 20, 30, 40, 50, 60};
  for (int k = 0; k < UC_TASK_NOBS_RIDE; k++) v[8 + k] = 50.0;
  v[21] = v[22] = 0.5, v[23] = 0.05, v[24] = v[25] = 1.0;
  ucTask t;
  CHECK(uc_task_from_vector(&t, v, 4) == UC_OK && t.kind == UC_TASK_RIDE &&
        t.nobs == UC_TASK_NOBS_RIDE && t.limit[3] == 40 && t.fall_pitch == 0.5);
  v[0] = 2; /* RideCommands: Ride's observation, with valid (unread) schedule options */
  CHECK(uc_task_from_vector(&t, v, 4) == UC_OK && t.kind == UC_TASK_RIDE_COMMANDS &&
        t.nobs == UC_TASK_NOBS_RIDE && t.segment[0] == 2.0 && t.speed_scale == 1.0);
  v[0] = 7;
  CHECK(uc_task_from_vector(&t, v, 4) == UC_ERR_ARGUMENT);
  v[0] = 1;
  CHECK(uc_task_from_vector(&t, v, 4) == UC_OK);
  enum { N = 3 };
  double s[N * UC_NS], u[N * 4], c[N * UC_TASK_NCMD], p[N * UC_NPARAM], r[N];
  int32_t st[N] = {0, UC_ERR_FALL, 0}, fallen[N];
  float obs[N * UC_TASK_NOBS_RIDE];
  ucParams dp = uc_default_params();
  for (int i = 0; i < N; i++) {
    for (int k = 0; k < UC_NS; k++) s[i * UC_NS + k] = 0.01 * (i + 1) * (k + 1);
    for (int k = 0; k < 4; k++) u[i * 4 + k] = 0.5 * k - i;
    c[2 * i] = 0.4 * i, c[2 * i + 1] = -0.2 * i;
    memcpy(p + i * UC_NPARAM, &dp, sizeof dp);
  }
  uc_task_states(&t, N, s, u, 4, c, p, st, obs, r, fallen);
  for (int i = 0; i < N; i++) {
    const double* si = s + i * UC_NS;
    double x[UC_NX] = {0};
    for (int k = 0; k < 6; k++) x[k] = si[k];
    x[UC_ETA] = si[6], x[UC_NQ + UC_PSI] = si[7], x[UC_NQ + UC_ALPHA] = si[8];
    x[UC_NQ + UC_GAMMA] = si[9], x[UC_NQ + UC_BETA] = si[10], x[UC_NQ + UC_ETA] = si[11];
    ucModel m;
    memset(&m, 0, sizeof m);
    m.p = dp;
    float o[UC_TASK_NOBS_RIDE];
    uc_task_observe(&t, &m, x, c + 2 * i, NULL, o);
    CHECK(memcmp(o, obs + i * UC_TASK_NOBS_RIDE, sizeof o) == 0);
    CHECK(r[i] == uc_task_reward(&t, &m, x, u + i * 4, 4, c + 2 * i));
    CHECK(fallen[i] == uc_task_fallen(&t, x, st[i]) && fallen[i] == (i == 1));
  }
  double a[2 * 4] = {1, 100, -100, 0, 1, NAN, 0, 0}, tq[2 * 4];
  uc_task_torques_n(&t, 2, 4, a, tq);
  CHECK(tq[0] == 1 && tq[1] == 20 && tq[2] == -30 && tq[3] == 0);
  for (int k = 4; k < 8; k++) CHECK(isnan(tq[k]));
  CHECK(uc_task_default(UC_TASK_PATH).nobs == UC_TASK_NOBS_PATH &&
        uc_task_default(UC_TASK_PATH).off_path == 1.0 && uc_task_nobs((ucTaskKind)7) == 0);
  ucTask pt = path_task();
  CHECK(uc_task_noise_size(&pt) == UC_TASK_NOBS_RIDE && uc_task_noise_size(&t) == t.nobs);
  ucTaskData d;
  size_t bad = 9;
  CHECK(uc_task_data_init(&d, &pt, 3, 4) == UC_OK);
  double q[3 * UC_TASK_PATH_PARAMS] = {0, 2, 1, 0, 0, 1, 3, -1, 0, 0, 0, 2, 0.5, 0, 0};
  CHECK(uc_task_set_paths(&pt, &d, q, &bad) == UC_ERR_ARGUMENT && bad == 2);
  CHECK(d.paths[0].kind == UC_PATH_CIRCLE && d.paths[1].kind == UC_PATH_EIGHT &&
        d.paths[2].kind == UC_PATH_LINE);
  uc_task_data_free(&d);
  CHECK(uc_task_data_init(&d, &t, 3, 4) == UC_OK);
  CHECK(uc_task_set_paths(&t, &d, q, &bad) == UC_ERR_ARGUMENT && bad == 0);
  uc_task_data_free(&d);
  const double pts[6] = {1, 0, 2, 1, 3, 0}, us[3] = {0.0, 0.7, 2.5};
  ucPath w;
  CHECK(uc_path_spline(&w, pts, 3, 0.0, 1, NULL) == UC_OK);
  double out[2 * 3], xy[2];
  for (int der = 0; der < 3; der++) {
    CHECK(uc_path_spline_at_n(&w, 3, us, der, out) == UC_OK);
    for (int i = 0; i < 3; i++) {
      uc_path_spline_at(&w, us[i], der, xy);
      CHECK(out[i] == xy[0] && out[3 + i] == xy[1]);
    }
  }
  CHECK(uc_path_spline_at_n(&w, 3, us, 3, out) == UC_ERR_ARGUMENT);
  uc_path_free(&w);
}

/* uc_path_near: the bits of uc_path_errors over followers' points (near the path, the hint
 * a step behind) on a circle, a figure-eight and the lane change, in a few evaluations
 * where its convexity bound holds; uc_path_errors' own search where it does not */
static void test_path_near(void)
{
  ucTask t = path_task();
  ucTaskData d;
  CHECK(uc_task_data_init(&d, &t, 3, 4) == UC_OK);
  const double q[3][UC_TASK_PATH_PARAMS] = {
      {0.0, 1.5, -1.0, 0.0, 0.0}, {1.0, 2.0, 1.0, 0.0, 0.0}, {2.0, 2.0, 1.0, -1.0, 2.5}};
  unsigned seed = 12345;
  int64_t walked = 0, calls = 0;
  for (int k = 0; k < 3; k++) {
    CHECK(uc_task_set_path(&t, &d, (size_t)k, q[k]) == UC_OK);
    const ucPath* p = d.paths + k;
    CHECK(d.kmax[k] > 0 && (k < 2 ? d.kmax[k] == 1.0 / q[k][1] : d.kmax[k] < 1.0));
    for (int j = 0; j < 400; j++) {
      double r[3];
      for (int m = 0; m < 3; m++) {
        seed = seed * 1103515245u + 12345u;
        r[m] = (double)(seed >> 8) / 16777216.0;
      }
      /* a follower within 0.3 m, one in four up to 1.2 m off */
      double s0 = -2.0 + 40.0 * r[0], e = (j % 4 ? 0.3 : 1.2) * (2.0 * r[1] - 1.0),
             hint = s0 - 0.05 + 0.1 * r[2];
      double xy[2], h, a[3], b[3];
      uc_path_eval(p, s0, xy, &h, NULL);
      xy[0] -= e * sin(h), xy[1] += e * cos(h);
      int64_t ea = 0, eb = 0;
      CHECK(uc_path_errors(p, xy, &hint, UC_PATH_WINDOW, a, &ea) == UC_OK);
      CHECK(uc_path_near(p, xy, hint, UC_PATH_WINDOW, d.kmax[k], b, &eb) == UC_OK);
      CHECK(memcmp(a, b, sizeof a) == 0);
      calls++;
      walked += eb < 40;
    }
  }
  CHECK(walked > calls * 2 / 3); /* most of them walked */
  double xy[2] = {NAN, 0.0}, out[3];
  CHECK(uc_path_near(d.paths, xy, 0.0, UC_PATH_WINDOW, d.kmax[0], out, NULL) == UC_ERR_ARGUMENT);
  uc_task_data_free(&d);
}

static ucTask ride_commands_task(void)
{
  ucTask t = balance_task();
  t.kind = UC_TASK_RIDE_COMMANDS, t.nobs = UC_TASK_NOBS_RIDE, t.max_steps = 0;
  const double range[4] = {0.0, 1.0, -UC_PI, UC_PI};
  memcpy(t.command_range, range, sizeof range);
  t.segment[0] = 0.05, t.segment[1] = 0.4, t.ramp[0] = 0.0, t.ramp[1] = 0.3;
  t.ramp_probability = 0.5;
  return t;
}

/* RideCommands: the schedule is drawn right after the command, 29 draws each of lengths,
 * speeds, headings, ramp flags, ramps, with NumPy's arithmetic; the command of a time is
 * the schedule's (a step, or a ramp from the previous speed); bad configs are refused */
static void test_task_schedule(void)
{
  enum { K = UC_TASK_SEGMENTS, M = K - 1, DRAWS = 11 + 5 * M };
  ucParams p = uc_default_params();
  ucBatch b;
  CHECK(batch_init(&b, 2, &p, 1, UC_ACT_PATTERN2, 1e-2, 1, UC_SOLVER_DENSE, 1, NULL) == UC_OK);
  ucTask t = ride_commands_task();
  t.random_crank = 1;
  CHECK(uc_task_check(&t, b.nu) == UC_OK);
  ucTaskData d;
  CHECK(uc_task_data_init(&d, &t, 2, b.nu) == UC_OK && d.schedule != NULL);
  double u[DRAWS];
  for (int k = 0; k < DRAWS; k++) u[k] = fmod(0.1 + 0.6180339887 * k, 1.0);
  table_draws g = {u, 0};
  CHECK(uc_task_reset(&t, &b, &d, 1, (ucUniform){table_next, &g, NULL}, 0) == UC_OK);
  CHECK(g.next == DRAWS);
  const double* s = d.schedule + UC_TASK_SCHEDULE;
  const double *times = s, *speeds = s + K, *headings = s + 2 * K, *ramps = s + 3 * K;
  CHECK(speeds[0] == d.command[2] && headings[0] == d.command[3] && times[0] == 0 &&
        ramps[0] == 0);
  CHECK(d.command[2] == 0.0 + 1.0 * u[9] && d.command[3] == -UC_PI + UC_TWO_PI * u[10]);
  double sum = 0;
  int ramped = 0, stepped = 0;
  for (int k = 1; k < K; k++) {
    sum += 0.05 + (0.4 - 0.05) * u[11 + k - 1];
    CHECK(times[k] == sum);
    CHECK(speeds[k] == 0.0 + 1.0 * u[11 + M + k - 1]);
    CHECK(headings[k] == -UC_PI + (UC_PI - -UC_PI) * u[11 + 2 * M + k - 1]);
    const int r = u[11 + 3 * M + k - 1] < 0.5;
    CHECK(ramps[k] == (r ? 0.0 + 0.3 * u[11 + 4 * M + k - 1] : 0.0));
    ramped += r, stepped += !r;
  }
  CHECK(ramped > 3 && stepped > 3);
  /* the functional env's draw: the same schedule of the same uniforms; NaN for a draw out of
   * [0, 1); options uc_task_check refuses write nothing */
  double opts[UC_TASK_SCHEDULE_OPTIONS] = {0.0, 1.0, -UC_PI, UC_PI, 0.05, 0.4, 0.0, 0.3, 0.5};
  double two[2 * UC_TASK_SCHEDULE], draws[2 * UC_TASK_SCHEDULE_DRAWS], c2[4];
  memcpy(draws, u + 11, sizeof(double) * UC_TASK_SCHEDULE_DRAWS);
  memcpy(draws + UC_TASK_SCHEDULE_DRAWS, u + 11, sizeof(double) * UC_TASK_SCHEDULE_DRAWS);
  draws[UC_TASK_SCHEDULE_DRAWS + 40] = 1.0;
  memcpy(c2, d.command + 2, 2 * sizeof(double)); /* env 1's, twice */
  memcpy(c2 + 2, d.command + 2, 2 * sizeof(double));
  CHECK(uc_task_schedules_of(opts, 2, c2, draws, two) == UC_OK);
  CHECK(memcmp(two, s, sizeof(double) * UC_TASK_SCHEDULE) == 0);
  for (int k = 0; k < UC_TASK_SCHEDULE; k++) CHECK(isnan(two[UC_TASK_SCHEDULE + k]));
  opts[4] = 0.0, two[0] = 5.0;
  CHECK(uc_task_schedules_of(opts, 2, c2, draws, two) == UC_ERR_ARGUMENT && two[0] == 5.0);
  const double ts[3] = {0.0, times[2], 1e9};
  double sched3[3 * UC_TASK_SCHEDULE], c3[6], one[2];
  for (int i = 0; i < 3; i++) memcpy(sched3 + i * UC_TASK_SCHEDULE, s, sizeof(double) * UC_TASK_SCHEDULE);
  uc_task_commands_at(3, sched3, ts, c3);
  for (int i = 0; i < 3; i++) {
    uc_task_command_at(s, ts[i], one);
    CHECK(c3[2 * i] == one[0] && c3[2 * i + 1] == one[1]);
  }
  /* the command at times: in the first segment, at a start, in a ramp and past it */
  double c[2];
  uc_task_command_at(s, 0.0, c);
  CHECK(c[0] == speeds[0] + (speeds[0] - speeds[0]) * 1.0 && c[1] == headings[0]);
  int jr = 1;
  while (!(ramps[jr] > 0.01)) jr++;
  double tr = times[jr] + 0.5 * ramps[jr];
  uc_task_command_at(s, tr, c);
  double frac = (tr - times[jr]) / ramps[jr];
  CHECK(c[0] == speeds[jr - 1] + (speeds[jr] - speeds[jr - 1]) * frac && c[1] == headings[jr]);
  CHECK(fabs(c[0] - 0.5 * (speeds[jr - 1] + speeds[jr])) < 1e-12);
  uc_task_command_at(s, times[jr], c);
  CHECK(c[0] == speeds[jr - 1] && c[1] == headings[jr]); /* a ramp starts at the old speed */
  if (times[jr] + 1.01 * ramps[jr] < times[jr + 1]) { /* past the ramp: the new speed */
    uc_task_command_at(s, times[jr] + 1.01 * ramps[jr], c);
    CHECK(c[0] == speeds[jr - 1] + (speeds[jr] - speeds[jr - 1]) * 1.0);
  }
  int js = 1;
  while (ramps[js] > 0) js++;
  uc_task_command_at(s, times[js], c); /* a step: the new speed at once */
  CHECK(c[0] == speeds[js - 1] + (speeds[js] - speeds[js - 1]) * 1.0 && c[1] == headings[js]);
  uc_task_command_at(s, 1e9, c);
  CHECK(c[1] == headings[K - 1]);
  /* the step: envs not reset take the command at (steps + 1) dt, a reset env keeps its own */
  d.steps[1] = (int64_t)(times[js] / 1e-2 + 0.5) - 1;
  double at[2], act[8] = {0};
  uc_task_command_at(s, (double)(d.steps[1] + 1) * 1e-2, at);
  float obs[2 * UC_TASK_NOBS_RIDE];
  double rew[2];
  uint8_t term[2], trunc[2], reset[2] = {0, 0};
  d.command[0] = 7.0, d.command[1] = 8.0, reset[0] = 1;
  CHECK(uc_task_step(&t, &b, &d, act, reset, NULL, obs, rew, term, trunc) == UC_OK);
  CHECK(d.command[0] == 7.0 && d.command[1] == 8.0);
  CHECK(d.command[2] == at[0] && d.command[3] == at[1] && obs[UC_TASK_NOBS_RIDE + 10] ==
        (float)at[0]);
  /* refused: the schedule config, and data without a schedule */
  const double bad[][5] = {{0.0, 1.0, 0.0, 1.0, 0.5}, {2.0, 1.0, 0.0, 1.0, 0.5},
                           {1.0, 2e6, 0.0, 1.0, 0.5}, {NAN, 1.0, 0.0, 1.0, 0.5},
                           {1.0, INFINITY, 0.0, 1.0, 0.5}, {1.0, 2.0, -1.0, 1.0, 0.5},
                           {1.0, 2.0, 2.0, 1.0, 0.5}, {1.0, 2.0, 0.0, INFINITY, 0.5},
                           {1.0, 2.0, 0.0, NAN, 0.5}, {1.0, 2.0, 0.0, 1.0, 1.5},
                           {1.0, 2.0, 0.0, 1.0, NAN}, {1.0, 2.0, 0.0, 1.0, -0.1}};
  for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
    ucTask tb = ride_commands_task();
    tb.segment[0] = bad[k][0], tb.segment[1] = bad[k][1];
    tb.ramp[0] = bad[k][2], tb.ramp[1] = bad[k][3], tb.ramp_probability = bad[k][4];
    CHECK(uc_task_check(&tb, b.nu) == UC_ERR_ARGUMENT);
  }
  ucTask tb = ride_commands_task();
  tb.command_range[0] = 2.0; /* reversed speeds */
  CHECK(uc_task_check(&tb, b.nu) == UC_ERR_ARGUMENT);
  tb = ride_commands_task();
  tb.kind = UC_TASK_RIDE; /* Ride itself does not read the schedule's fields */
  tb.segment[0] = NAN;
  CHECK(uc_task_check(&tb, b.nu) == UC_OK);
  ucTaskData plain;
  CHECK(uc_task_data_init(&plain, &tb, 2, b.nu) == UC_OK && plain.schedule == NULL);
  CHECK(uc_task_step(&t, &b, &plain, act, NULL, NULL, obs, rew, term, trunc) ==
        UC_ERR_ARGUMENT);
  CHECK(uc_task_reset(&t, &b, &plain, 0, (ucUniform){table_next, &g, NULL}, 0) == UC_ERR_ARGUMENT);
  uc_task_data_free(&plain);
  uc_task_data_free(&d);
  uc_batch_free(&b);
}

/* RideCommands: a NaN state in one env of a batch leaves the others' commands and rewards
 * bit for bit as without it, and its own command still follows its schedule */
static void test_task_schedule_nan_isolated(void)
{
  enum { N = 11, STEPS = 40 };
  ucParams p = uc_default_params();
  ucTask t = ride_commands_task();
  t.init_noise = 0.02;
  double cmd[2][N * 2], rew[2][N], r[N];
  float obs[N * UC_TASK_NOBS_RIDE];
  uint8_t term[N], trunc[N];
  for (int run = 0; run < 2; run++) {
    ucBatch b;
    CHECK(batch_init(&b, N, &p, 1, UC_ACT_PATTERN2, 1e-2, 1, UC_SOLVER_DENSE, 1, NULL) ==
          UC_OK);
    ucTaskData d;
    CHECK(uc_task_data_init(&d, &t, N, b.nu) == UC_OK);
    static double u[N * 200];
    for (int k = 0; k < N * 200; k++) u[k] = fmod(0.3 + 0.7548776662 * k, 1.0);
    table_draws g = {u, 0};
    for (size_t i = 0; i < N; i++)
      CHECK(uc_task_reset(&t, &b, &d, i, (ucUniform){table_next, &g, NULL}, 0) == UC_OK);
    if (run == 1) b.x[4 * UC_NX + UC_GAMMA] = NAN;
    double act[N * 4] = {0};
    for (int k = 0; k < STEPS; k++)
      CHECK(uc_task_step(&t, &b, &d, act, NULL, NULL, obs, r, term, trunc) == UC_OK);
    memcpy(cmd[run], d.command, sizeof cmd[run]);
    memcpy(rew[run], r, sizeof r);
    double at[2];
    uc_task_command_at(d.schedule + 4 * UC_TASK_SCHEDULE, STEPS * 1e-2, at);
    CHECK(d.command[8] == at[0] && d.command[9] == at[1]);
    uc_task_data_free(&d);
    uc_batch_free(&b);
  }
  for (int i = 0; i < N; i++) {
    if (i == 4) continue;
    CHECK(memcmp(&cmd[0][2 * i], &cmd[1][2 * i], 2 * sizeof(double)) == 0);
    CHECK(memcmp(&rew[0][i], &rew[1][i], sizeof(double)) == 0);
  }
  CHECK(rew[1][4] == 0.0 || isnan(rew[1][4])); /* fallen: frozen, its reward not the others' */
}

/* uci_batch_step_then hands every env to `after` exactly once, in disjoint ranges, after it
 * stepped (frozen and resetting envs too), for any thread count and remainder */
static void count_after(void* ctx, size_t lo, size_t hi)
{
  uint8_t* seen = ctx;
  for (size_t i = lo; i < hi; i++) seen[i]++;
}

static void test_batch_step_then(void)
{
  ucParams p = uc_default_params();
  for (int run = 0; run < 4; run++) {
    ucBatch b;
    const size_t n = 613; /* two workers at 8 lanes, a remainder group; KLU env by env */
    CHECK(batch_init(&b, n, &p, 1, UC_ACT_PATTERN2, 1e-3, 1,
                        run < 2 ? UC_SOLVER_DENSE : UC_SOLVER_KLU, 1 + run % 2, NULL) == UC_OK);
    static uint8_t seen[613], reset[613];
    static double u[613 * 4];
    memset(seen, 0, sizeof seen);
    for (size_t i = 0; i < n; i++) reset[i] = i % 11 == 0, b.status[i] = i % 7 == 0 ? 4 : 0;
    CHECK(uci_batch_step_then(&b, u, reset, count_after, seen) == UC_OK);
    int once = 1;
    for (size_t i = 0; i < n; i++) once &= seen[i] == 1;
    CHECK(once);
    uc_batch_free(&b);
  }
}

/* a small turn from the paper's start, for the optimizer tests */
static ucPlanProblem plan_problem(int N, ucPlanSolver solver)
{
  ucPlanProblem p;
  memset(&p, 0, sizeof p);
  p.actuation = UC_ACT_PATTERN2, p.N = N, p.dt = 0.01, p.substeps = 1;
  const double scale[UC_NZ] = {0, 0.1, 0.02, 0.05, 0, 0.1, 1, 0.2, 0.5, 1};
  for (int i = 0; i < UC_NZ; i++) p.wz[i] = scale[i] > 0 ? 1 / (scale[i] * scale[i]) : 0;
  p.zref[1] = 0.3, p.zref[5] = 2.0;
  const double umax[4] = {20, 30, 30, 20};
  for (int i = 0; i < 4; i++) p.wu[i] = 0.01, p.u_max[i] = umax[i];
  p.w_terminal = 10, p.tilt_max = 0.5, p.mu = 1e-3, p.reg = 1e-8, p.tol = 1e-6;
  p.solver = solver;
  return p;
}

static void paper_state(const ucModel* m, double* x)
{
  CHECK(uc_assemble(m, 0, 0.01, 0.01, 0.01, 0, 0, 0, x) == UC_OK);
  memset(x + UC_NQ, 0, sizeof(double) * UC_NQ);
}

static void test_plan_solvers_agree(void)
{
  ucModel m;
  ucParams par = uc_default_params();
  CHECK(uc_model_init(&m, &par) == UC_OK);
  ucPlanProblem p = plan_problem(30, UC_PLAN_LDL);
  ucStatus st;
  ucPlan* d = uc_plan_new(&p, &st);
  CHECK(d && st == UC_OK);
  if (!d) return;
  double x0[UC_NX];
  paper_state(&m, x0);
  CHECK(uc_plan_solve(&m, &p, d, x0, 2, 1) == UC_OK && uc_plan_view(d).report.iter == 2);
  CHECK(uc_plan_linearize(&m, &p, d) == UC_OK);
  int n = 30 * 4, nz = (30 + 1) * UC_NZ;
  double ref_u[120], ref_z[310], ref_l[300];
  CHECK(uc_plan_newton_step(&p, d, UC_PLAN_LDL) == UC_OK);
  ucPlanView v = uc_plan_view(d); /* its pointers stay valid while d lives */
  memcpy(ref_u, v.du, sizeof ref_u), memcpy(ref_z, v.dz, sizeof ref_z);
  memcpy(ref_l, v.dlam, sizeof ref_l);
  double scale = max_abs(ref_l, 300) + max_abs(ref_u, n) + max_abs(ref_z, nz);
  for (int s = UC_PLAN_KLU; s <= UC_PLAN_RICCATI; s++) {
    CHECK(uc_plan_newton_step(&p, d, (ucPlanSolver)s) == UC_OK);
    double e = 0;
    for (int i = 0; i < n; i++) e = fmax(e, fabs(v.du[i] - ref_u[i]));
    for (int i = 0; i < nz; i++) e = fmax(e, fabs(v.dz[i] - ref_z[i]));
    for (int i = 0; i < 300; i++) e = fmax(e, fabs(v.dlam[i] - ref_l[i]));
    CHECK(e <= 1e-9 * scale);
  }
  /* the exported KKT times the LDL step is its right-hand side */
  int nnz = uc_plan_kkt_export(&p, d, NULL, NULL, NULL, NULL);
  int* ap = malloc(sizeof(int) * (size_t)(v.nkkt + 1));
  int* ai = malloc(sizeof(int) * (size_t)nnz);
  double* ax = malloc(sizeof(double) * (size_t)nnz);
  double* rhs = malloc(sizeof(double) * (size_t)v.nkkt);
  double* w = calloc((size_t)v.nkkt, sizeof(double));
  double* r = calloc((size_t)v.nkkt, sizeof(double));
  uc_plan_kkt_export(&p, d, ap, ai, ax, rhs);
  for (int k = 0; k < 30; k++) {
    memcpy(w + k * 24, ref_u + k * 4, 4 * sizeof(double));
    memcpy(w + k * 24 + 4, ref_z + (k + 1) * UC_NZ, UC_NZ * sizeof(double));
    memcpy(w + k * 24 + 14, ref_l + k * UC_NZ, UC_NZ * sizeof(double));
  }
  for (int j = 0; j < v.nkkt; j++)
    for (int q = ap[j]; q < ap[j + 1]; q++) r[ai[q]] += ax[q] * w[j];
  double e = 0;
  for (int i = 0; i < v.nkkt; i++) e = fmax(e, fabs(r[i] - rhs[i]));
  CHECK(e <= 1e-9 * (1 + max_abs(rhs, v.nkkt)));
  free(ap), free(ai), free(ax), free(rhs), free(w), free(r);
  uc_plan_delete(d);
}

static void test_plan_converges(void)
{
  ucModel m;
  ucParams par = uc_default_params();
  CHECK(uc_model_init(&m, &par) == UC_OK);
  ucPlanProblem p = plan_problem(50, UC_PLAN_RICCATI);
  p.zref[1] = 0; /* ride straight: reachable in 0.5 s */
  ucPlan* d = uc_plan_new(&p, NULL);
  CHECK(d && d->kkt == NULL); /* internal.h's layout: Riccati needs no sparse workspace */
  if (!d) return;
  double x0[UC_NX];
  paper_state(&m, x0);
  CHECK(uc_plan_solve(&m, &p, d, x0, 40, 1) == UC_OK);
  ucPlanView v = uc_plan_view(d);
  CHECK(v.report.converged && v.report.defect < 1e-8 && v.N == 50 && v.nu == 4);
  for (int k = 0; k < 50; k++)
    for (int i = 0; i < 4; i++) CHECK(fabs(v.u[k * 4 + i]) < p.u_max[i]);
  for (int k = 0; k <= 50; k++)
    CHECK(fabs(v.z[k * UC_NZ + 2]) < 0.5 && fabs(v.z[k * UC_NZ + 3]) < 0.5);
  uc_plan_delete(d);
}

/* a ucInterrupt that says stop at its first poll (after UC_INTERRUPT_PERIOD_MS) */
static int poll_stop(void* ctx)
{
  ++*(int*)ctx;
  return 1;
}

/* an interrupted batch step: UC_ERR_INTERRUPTED, each block of uc_batch_stop_block envs of
 * a worker's share stepped whole (time dt) or not at all (state and time untouched); a
 * planner solve: UC_ERR_INTERRUPTED with the iterate finite */
static void test_interrupt(void)
{
  ucParams par = uc_default_params();
  ucBatch b;
  const size_t n = 4096;
  CHECK(batch_init(&b, n, &par, 1, UC_ACT_PATTERN2, 0.01, 50, UC_SOLVER_DENSE, 2, NULL) ==
        UC_OK);
  double* x0 = malloc(sizeof(double) * n * UC_NX);
  double* u = calloc(n * 4, sizeof(double));
  memcpy(x0, b.x, sizeof(double) * n * UC_NX);
  int polls = 0;
  ucInterrupt in = {poll_stop, &polls};
  b.interrupt = &in;
  ucStatus st = uc_batch_step(&b, u, NULL);
  CHECK(st == UC_ERR_INTERRUPTED && polls >= 1);
  size_t stepped = 0, half = n / 2;
  for (size_t i = 0; i < n; i++) {
    int s = b.t[i] == b.spec.dt;
    stepped += (size_t)s;
    CHECK(s || (b.t[i] == 0 && !memcmp(b.x + i * UC_NX, x0 + i * UC_NX, sizeof(double) * UC_NX)));
    size_t blk = uc_batch_stop_block(&b);
    size_t block0 = (i < half ? 0 : half) + (i % half) / blk * blk;
    CHECK(b.t[i] == b.t[block0]); /* a block whole or not at all */
  }
  CHECK(stepped < n);
  b.interrupt = NULL;
  CHECK(uc_batch_step(&b, u, NULL) == UC_OK);
  free(x0), free(u);
  uc_batch_free(&b);

  ucModel m;
  CHECK(uc_model_init(&m, &par) == UC_OK);
  ucPlanProblem p = plan_problem(2000, UC_PLAN_LDL);
  ucPlan d;
  CHECK(uc_plan_init(&d, &p) == UC_OK);
  double xs[UC_NX];
  paper_state(&m, xs);
  polls = 0;
  d.interrupt = &in;
  CHECK(uc_plan_solve(&m, &p, &d, xs, 1000, 1) == UC_ERR_INTERRUPTED && polls >= 1);
  CHECK(ucu_all_finite(d.z, (p.N + 1) * UC_NZ) && ucu_all_finite(d.u, p.N * 4));
  uc_plan_free(&d);
}

/* the differentiable calls poll ucBatch.interrupt too: uc_batch_step_vjp, uc_batch_step_diff
 * and uc_batch_step_diff_vjp return UC_ERR_INTERRUPTED (step_vjp leaves the batch as it
 * was), and UC_OK once the interrupt is gone */
static void test_interrupt_differentiable(void)
{
  ucParams par = uc_default_params();
  ucBatch b;
  const size_t n = 4096;
  CHECK(batch_init(&b, n, &par, 1, UC_ACT_PATTERN2, 0.01, 50, UC_SOLVER_DENSE, 2, NULL) ==
        UC_OK);
  double* x0 = malloc(sizeof(double) * n * UC_NX);
  double *s = calloc(n * UC_NS, sizeof(double)), *g = malloc(sizeof(double) * n * UC_NS);
  double *gs = malloc(sizeof(double) * n * UC_NS), *gu = malloc(sizeof(double) * n * 4);
  double *s_next = malloc(sizeof(double) * n * UC_NS), *u = calloc(n * 4, sizeof(double));
  int32_t* st = malloc(sizeof(int32_t) * n);
  for (size_t i = 0; i < n * UC_NS; i++) g[i] = 1.0;
  for (size_t i = 0; i < n; i++) s[i * UC_NS + 4] = 0.01; /* gamma */
  int polls = 0;
  ucInterrupt in = {poll_stop, &polls};
  for (int on = 1; on >= 0; on--) {
    memcpy(x0, b.x, sizeof(double) * n * UC_NX); /* the last diff_vjp's workspace */
    b.interrupt = on ? &in : NULL;
    ucStatus want = on ? UC_ERR_INTERRUPTED : UC_OK;
    polls = 0;
    CHECK(uc_batch_step_vjp(&b, u, g, NULL, gs, gu, st) == want && (polls >= 1) == on);
    CHECK(!memcmp(b.x, x0, sizeof(double) * n * UC_NX));
    polls = 0;
    CHECK(uc_batch_step_diff(&b, s, u, s_next, st) == want && (polls >= 1) == on);
    polls = 0;
    CHECK(uc_batch_step_diff_vjp(&b, s, u, g, gs, gu, st) == want && (polls >= 1) == on);
  }
  CHECK(st[0] == UC_OK && st[n - 1] == UC_OK && ucu_all_finite(gs, n * UC_NS));
  free(x0), free(s), free(g), free(gs), free(gu), free(s_next), free(u), free(st);
  uc_batch_free(&b);
}

/* a ucInterrupt that says stop at its first poll made while the plan's Newton step runs on
 * its helper thread (internal.h: uci_plan_kkt_busy) */
typedef struct {
  ucPlan* d;
  int busy_polls;
} BusyPoll;
static int poll_stop_in_factor(void* ctx)
{
  BusyPoll* b = ctx;
  return uci_plan_kkt_busy(b->d->kkt) && ++b->busy_polls >= 1;
}

/* a cold solve of d stopped by its interrupt inside a background Newton step: the step
 * polls once as it starts, so the first poll that sees the helper thread busy is there,
 * however short the step is on this machine (a quiet one factors N = 1000 in < 10 ms) */
static int solve_until_interrupted(const ucModel* m, const ucPlanProblem* p, ucPlan* d,
                                   const double* x0, BusyPoll* bp)
{
  bp->busy_polls = 0;
  return uc_plan_guess(d, NULL, NULL) == UC_OK &&
         uc_plan_solve(m, p, d, x0, 1000, 1) == UC_ERR_INTERRUPTED;
}

/* the hand-off of an interrupted Newton step (plan_kkt.c, sparse_step_interruptibly): at
 * N >= UC_PLAN_BACKGROUND_FROM (1000) stages an interruptible LDL/KLU solve factors on a
 * helper thread; stopped there, uc_plan_solve returns UC_ERR_INTERRUPTED at once with the thread
 * still running and the iterate the last accepted one; the next solve joins it and, from
 * a cold start, equals a fresh plan's solve bit for bit; deleting a plan right after such
 * an interruption joins too (run under ASan, TSan and valgrind: make sanitize/valgrind) */
static void test_plan_interrupt_handoff(void)
{
  ucModel m = default_model();
  double x0[UC_NX];
  paper_state(&m, x0);
  const int N = 1000, nz = (N + 1) * UC_NZ, nu = N * 4;
  for (int s = UC_PLAN_LDL; s <= UC_PLAN_KLU; s++) {
    ucPlanProblem p = plan_problem(N, (ucPlanSolver)s);
    p.dt = 0.001;
    ucPlan* d = uc_plan_new(&p, NULL);
    ucPlan* fresh = uc_plan_new(&p, NULL);
    CHECK(d && fresh);
    if (!d || !fresh) return;
    BusyPoll bp = {d, 0};
    ucInterrupt in = {poll_stop_in_factor, &bp};
    uc_plan_interrupt(d, &in);
    CHECK(solve_until_interrupted(&m, &p, d, x0, &bp));
    CHECK(bp.busy_polls == 1 && uci_plan_kkt_busy(d->kkt)); /* stopped in the Newton step */
    int iter = uc_plan_view(d).report.iter;
    CHECK(iter >= 0 && ucu_all_finite(d->z, nz) && ucu_all_finite(d->u, nu));
    /* again, cold, without the interrupt: joins first, then as a fresh plan */
    uc_plan_interrupt(d, NULL);
    CHECK(uc_plan_guess(d, NULL, NULL) == UC_OK && !uci_plan_kkt_busy(d->kkt));
    CHECK(uc_plan_solve(&m, &p, d, x0, 3, 1) == UC_OK);
    CHECK(uc_plan_solve(&m, &p, fresh, x0, 3, 1) == UC_OK);
    ucPlanView a = uc_plan_view(d), b = uc_plan_view(fresh);
    CHECK(a.report.iter == 3 && b.report.iter == 3);
    CHECK(!memcmp(a.z, b.z, sizeof(double) * (size_t)nz) &&
          !memcmp(a.u, b.u, sizeof(double) * (size_t)nu) &&
          !memcmp(a.lam, b.lam, sizeof(double) * (size_t)N * UC_NZ) &&
          !memcmp(a.x, b.x, sizeof(double) * (size_t)(N + 1) * UC_NX) && a.report.cost == b.report.cost &&
          a.report.kkt_error == b.report.kkt_error);
    /* interrupted again (cold: a warm start may converge before its first such poll); fork()
     * waits for the helper thread to finish its step (a child has no thread to join): the
     * child's next solve, cold, equals the fresh plan's */
    uc_plan_interrupt(d, &in);
    CHECK(solve_until_interrupted(&m, &p, d, x0, &bp));
    CHECK(uci_plan_kkt_busy(d->kkt));
#ifndef __SANITIZE_THREAD__ /* TSan counts the parent's helper, unjoinable here, a leak */
    fflush(stdout);
    pid_t child = fork();
    if (child == 0) {
      uc_plan_interrupt(d, NULL);
      int same = uc_plan_guess(d, NULL, NULL) == UC_OK &&
                 uc_plan_solve(&m, &p, d, x0, 3, 1) == UC_OK &&
                 !memcmp(uc_plan_view(d).u, b.u, sizeof(double) * (size_t)nu) &&
                 !memcmp(uc_plan_view(d).z, b.z, sizeof(double) * (size_t)nz);
      uc_plan_delete(d), uc_plan_delete(fresh); /* leak-free under valgrind too */
      _exit(same ? 0 : 1);
    }
    int wst = -1;
    CHECK(child > 0 && waitpid(child, &wst, 0) == child && WIFEXITED(wst) && WEXITSTATUS(wst) == 0);
#endif
    /* and deleted at once (uc_plan_delete joins the thread before freeing its arrays) */
    CHECK(uci_plan_kkt_busy(d->kkt));
    uc_plan_delete(d);
    uc_plan_delete(fresh);
  }
}

/* a per-stage reference whose rows all equal zref is the same problem, to the bit; a
 * changed row moves the plan, and a NaN in one is refused */
static void test_plan_stage_references(void)
{
  ucModel m;
  ucParams par = uc_default_params();
  CHECK(uc_model_init(&m, &par) == UC_OK);
  enum { N = 20 };
  ucPlanProblem p = plan_problem(N, UC_PLAN_LDL), q = p;
  double zs[(N + 1) * UC_NZ];
  for (int k = 0; k <= N; k++) memcpy(zs + k * UC_NZ, p.zref, sizeof p.zref);
  q.zref_stages = zs;
  CHECK(uc_plan_check(&q) == UC_OK);
  ucPlan *a = uc_plan_new(&p, NULL), *b = uc_plan_new(&q, NULL);
  CHECK(a && b);
  if (!a || !b) return;
  ucPlanView va = uc_plan_view(a), vb = uc_plan_view(b);
  double x0[UC_NX];
  paper_state(&m, x0);
  CHECK(uc_plan_solve(&m, &p, a, x0, 3, 1) == UC_OK);
  CHECK(uc_plan_solve(&m, &q, b, x0, 3, 1) == UC_OK);
  CHECK(memcmp(va.u, vb.u, sizeof(double) * N * 4) == 0 &&
        uc_plan_view(a).report.cost == uc_plan_view(b).report.cost);
  for (int k = N / 2; k <= N; k++) zs[k * UC_NZ + 1] += 0.3; /* the heading turns later */
  CHECK(uc_plan_solve(&m, &q, b, x0, 3, 1) == UC_OK);
  CHECK(memcmp(va.u, vb.u, sizeof(double) * N * 4) != 0);
  zs[7 * UC_NZ + 4] = NAN;
  CHECK(uc_plan_check(&q) == UC_ERR_ARGUMENT);
  uc_plan_delete(a), uc_plan_delete(b);
}

static void test_plan_bad_input(void)
{
  ucModel m;
  ucParams par = uc_default_params();
  CHECK(uc_model_init(&m, &par) == UC_OK);
  ucPlanProblem p = plan_problem(10, UC_PLAN_LDL), bad;
  CHECK(uc_plan_check(&p) == UC_OK);
  bad = p, bad.N = 0;
  CHECK(uc_plan_check(&bad) == UC_ERR_ARGUMENT);
  ucStatus st = UC_OK;
  CHECK(uc_plan_new(&bad, &st) == NULL && st == UC_ERR_ARGUMENT);
  uc_plan_delete(NULL); /* safe, as free */
  bad = p, bad.zref[1] = NAN;
  CHECK(uc_plan_check(&bad) == UC_ERR_ARGUMENT);
  bad = p, bad.u_max[2] = 0;
  CHECK(uc_plan_check(&bad) == UC_ERR_ARGUMENT);
  bad = p, bad.tilt_max = 2;
  CHECK(uc_plan_check(&bad) == UC_ERR_ARGUMENT);
  bad = p, bad.solver = (ucPlanSolver)7;
  CHECK(uc_plan_check(&bad) == UC_ERR_ARGUMENT);
  ucPlan* d = uc_plan_new(&p, &st);
  CHECK(d && st == UC_OK && uc_plan_view(d).report.iter == -1);
  if (!d) return;
  double x0[UC_NX];
  paper_state(&m, x0);
  bad = p, bad.N = 11; /* not the problem d was made for */
  CHECK(uc_plan_solve(&m, &bad, d, x0, 1, 1) == UC_ERR_ARGUMENT);
  x0[UC_NQ + UC_PSI] = NAN;
  CHECK(uc_plan_solve(&m, &p, d, x0, 1, 1) == UC_ERR_NONFINITE);
  paper_state(&m, x0);
  x0[UC_GAMMA] = 0.7; /* outside the tilt bound: no interior to start from */
  CHECK(uc_plan_solve(&m, &p, d, x0, 1, 1) == UC_ERR_ARGUMENT);
  paper_state(&m, x0);
  CHECK(uc_plan_solve(&m, &p, d, x0, 1, 1) == UC_OK);
  ucPlanView v = uc_plan_view(d);
  double z[11 * UC_NZ], u[10 * 4];
  memcpy(z, v.z, sizeof z), memcpy(u, v.u, sizeof u);
  CHECK(uc_plan_guess(d, z, NULL) == UC_ERR_ARGUMENT);
  CHECK(uc_plan_guess(d, NULL, u) == UC_ERR_ARGUMENT);
  z[5 * UC_NZ + 5] = INFINITY; /* a diverged iterate as the warm start */
  CHECK(uc_plan_guess(d, z, u) == UC_OK && uc_plan_view(d).report.iter == 0);
  CHECK(v.z[5 * UC_NZ + 5] == INFINITY); /* copied into the iterate v points at */
  CHECK(uc_plan_solve(&m, &p, d, x0, 1, 1) == UC_ERR_NONFINITE);
  CHECK(uc_plan_view(d).report.iter == -1); /* refused: the next solve starts cold */
  CHECK(uc_plan_solve(&m, &p, d, x0, 1, 1) == UC_OK);
  CHECK(uc_plan_guess(d, NULL, NULL) == UC_OK && uc_plan_view(d).report.iter == -1);
  uc_plan_delete(d);
}

/* the lane groups (lanes/step.inl) against the one-lane step, env by env, bit for
 * bit: 8 different envs (own parameters, states, torques) in every lane
 * position of every group width this build has (AVX2 and AVX-512 on x86-64,
 * NEON on aarch64), a NaN env and a singular env leaving the others untouched */
static void test_lane_groups(void)
{
  enum { NE = 8 };
  ucModel ms[NE];
  double x0[NE][UC_NX], Q[NE][UC_NQ], ref[NE][UC_NX];
  int32_t ref_st[NE];
  for (int e = 0; e < NE; e++) {
    ucParams p = uc_default_params();
    p.m_b *= 1 + 0.05 * e;
    p.g = e % 2 ? 9.81 : -9.81;
    CHECK(uc_model_init(&ms[e], &p) == UC_OK);
    memset(x0[e], 0, sizeof x0[e]);
    CHECK(uc_assemble(&ms[e], 0.7 * e - 2, 0.05 * (e - 4), 0.3 * e, 0.01 * e, 0.2 * e, 0, 0,
                      x0[e]) == UC_OK);
    x0[e][UC_NQ + UC_PSI] = 0.5 * e - 1;
    x0[e][UC_NQ + UC_BETA] = 0.1;
    CHECK(uc_complete_velocity(&ms[e], x0[e], x0[e] + UC_NQ) == UC_OK);
    double u[4] = {0.1 * e, -0.2, 0.3, 0.05 * e};
    uc_actuate(UC_ACT_PATTERN2, u, Q[e]);
  }
  x0[5][UC_NQ + UC_GAMMA] = NAN; /* env 5 fails with UC_ERR_NONFINITE */
  Q[6][UC_ETA] = 1e300;         /* env 6's solve breaks down */
  for (int e = 0; e < NE; e++) {
    memcpy(ref[e], x0[e], sizeof ref[e]);
    const ucModel* m = &ms[e];
    double* xe = ref[e];
    const double* Qe = Q[e];
    ucl1_step_group(&m, &xe, &Qe, 1e-3, 3, &ref_st[e]);
  }
  CHECK(ref_st[5] == UC_ERR_NONFINITE && ref_st[6] != UC_OK);
  for (int e = 0; e < NE; e++)
    if (e != 5 && e != 6) CHECK(ref_st[e] == UC_OK);
  CHECK(memcmp(ref[5], x0[5], sizeof ref[5]) == 0 && memcmp(ref[6], x0[6], sizeof ref[6]) == 0);
  struct { const char* isa; int w; uci_group_fn fn; } paths[] = {
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
    {"avx2", 4, ucl4_step_group}, {"avx512", 8, ucl8_step_group},
#elif defined(__aarch64__) && (defined(__GNUC__) || defined(__clang__))
    {"neon", 2, ucl2_step_group},
#endif
    {NULL, 0, NULL},
  };
  for (int k = 0; paths[k].isa; k++) {
    if (!uc_isa_supported(paths[k].isa)) continue;
    int w = paths[k].w;
    for (int shift = 0; shift < NE; shift++) {
      /* group g holds envs (shift + g w + l) mod NE in lane l */
      for (int g = 0; g < NE / w; g++) {
        const ucModel* mp[8];
        double xs[8][UC_NX], *xp[8];
        const double* Qp[8];
        int32_t st[8];
        for (int l = 0; l < w; l++) {
          int e = (shift + g * w + l) % NE;
          memcpy(xs[l], x0[e], sizeof xs[l]);
          mp[l] = &ms[e];
          xp[l] = xs[l];
          Qp[l] = Q[e];
        }
        paths[k].fn(mp, xp, Qp, 1e-3, 3, st);
        for (int l = 0; l < w; l++) {
          int e = (shift + g * w + l) % NE;
          CHECK(st[l] == ref_st[e]);
          CHECK(memcmp(xs[l], ref[e], sizeof xs[l]) == 0);
        }
      }
    }
  }
}

/* the path the batch runs: a path of this build, the one UNICYCLE_ISA names
 * when this build and CPU have it, else the widest; NEON on every aarch64 */
static void test_isa_dispatch(void)
{
  static const struct { const char* name; int w; } all[] = {
    {"scalar", 1}, {"neon", 2}, {"avx2", 4}, {"avx512", 8},
  };
  const char* want = getenv("UNICYCLE_ISA");
  int widest = 0, forced = -1, in_use = -1;
  for (int k = 0; k < 4; k++) {
    if (!uc_isa_supported(all[k].name)) continue;
    if (all[k].w > all[widest].w) widest = k;
    if (want && !strcmp(want, all[k].name)) forced = k;
    if (!strcmp(uc_isa(), all[k].name)) in_use = k;
  }
  CHECK(uc_isa_supported("scalar") && !uc_isa_supported("sse2") && !uc_isa_supported(""));
  CHECK(in_use >= 0 && in_use == (forced >= 0 ? forced : widest));
  CHECK(in_use >= 0 && uc_isa_lanes() == all[in_use].w);
#if defined(__aarch64__)
  CHECK(uc_isa_supported("neon") && !uc_isa_supported("avx2") && !uc_isa_supported("avx512"));
#elif defined(__x86_64__)
  CHECK(!uc_isa_supported("neon"));
#endif
  printf("     (batch path: %s, %d lanes)\n", uc_isa(), uc_isa_lanes());
}

/* the batch on the dispatched path is uc_env_step env by env, bit for bit:
 * per-env parameters, n = 517 (remainder groups: 5 of 8 on one thread, and
 * at the two workers' chunk ends), 1 and 2 threads, an env frozen by a NaN
 * and one whose solve breaks down (in different groups of every width, each
 * beside clean lanes) leaving every other env as in a clean run */
static void test_batch_lanes_are_single_envs(void)
{
  enum { N = 517, STEPS = 4, NAN_ENV = 5, BAD_ENV = 8 };
  ucParams* ps = malloc(N * sizeof *ps);
  double* f = malloc(N * 10 * sizeof *f);
  double* u = malloc(STEPS * N * 4 * sizeof *u);
  double* x0 = malloc(N * UC_NX * sizeof *x0);
  double* xs = malloc(3 * N * UC_NX * sizeof *xs);
  double* ts = malloc(3 * N * sizeof *ts);
  int32_t* sts = malloc(3 * N * sizeof *sts);
  CHECK(ps && f && u && x0 && xs && ts && sts);
  if (!(ps && f && u && x0 && xs && ts && sts)) goto done;
  for (int e = 0; e < N; e++) {
    ps[e] = uc_default_params();
    ps[e].m_b *= 1 + 0.2 * sin(0.3 * e);
    ps[e].e5 *= 1 - 0.05 * cos(0.7 * e);
    for (int k = 0; k < 10; k++) f[e * 10 + k] = 0.02 * sin(1.7 * e + 0.9 * k) * (k < 5 ? 1 : 20);
  }
  for (int i = 0; i < STEPS * N * 4; i++) u[i] = 0.3 * cos(0.37 * i);
  for (int run = 0; run < 3; run++) { /* 0: 1 thread, 1: 2 threads, 2: 2 threads, poisoned */
    ucBatch b;
    size_t bad = 0;
    double *xr = xs + run * N * UC_NX, *tr = ts + run * N;
    int32_t* sr = sts + run * N;
    CHECK(batch_init(&b, N, ps, N, UC_ACT_PATTERN2, 1e-3, 2, UC_SOLVER_DENSE, 2, &bad) == UC_OK);
    b.threads = run ? 2 : 1;
    CHECK(uc_batch_assemble(&b, NULL, N, f, b.x, &bad) == UC_OK);
    memcpy(x0, b.x, N * UC_NX * sizeof *x0);
    for (int s = 0; s < STEPS; s++) {
      double* us = u + s * N * 4;
      double keep = us[BAD_ENV * 4 + 1];
      if (run == 2 && s == 1) b.x[NAN_ENV * UC_NX + UC_NQ + UC_BETA] = NAN; /* a NaN rate */
      if (run == 2 && s == 2) us[BAD_ENV * 4 + 1] = 1e300;                  /* a failing solve */
      CHECK(uc_batch_step(&b, us, NULL) == UC_OK);
      us[BAD_ENV * 4 + 1] = keep;
    }
    memcpy(xr, b.x, N * UC_NX * sizeof *xr);
    memcpy(tr, b.t, N * sizeof *tr);
    memcpy(sr, b.status, N * sizeof *sr);
    if (run == 0) { /* the reference: each env alone through uc_env_step (the scalar lanes) */
      ucStepSpec spec = b.spec;
      int same = 1;
      for (int e = 0; e < N; e++) {
        double x[UC_NX], t = 0;
        ucStatus st = UC_OK;
        memcpy(x, x0 + e * UC_NX, sizeof x);
        for (int s = 0; s < STEPS && st == UC_OK; s++) {
          st = uc_env_step(&b.models[e], &spec, NULL, 0, t, x, u + s * N * 4 + 4 * e);
          if (st == UC_OK || st == UC_ERR_FALL) t += b.spec.dt;
        }
        same &= st == UC_OK && (int32_t)st == sr[e] && t == tr[e];
        same &= memcmp(x, xr + e * UC_NX, sizeof x) == 0;
      }
      CHECK(same);
    }
    uc_batch_free(&b);
  }
  uint64_t hash = 14695981039346656037u; /* FNV-1a of the states: the same on every machine? */
  for (size_t i = 0; i < N * UC_NX * sizeof *xs; i++)
    hash = (hash ^ ((const unsigned char*)xs)[i]) * 1099511628211u;
  printf("     (states after %d steps: FNV-1a %016llx)\n", STEPS, (unsigned long long)hash);
  CHECK(memcmp(xs, xs + N * UC_NX, N * UC_NX * sizeof *xs) == 0);
  CHECK(memcmp(sts, sts + N, N * sizeof *sts) == 0 && memcmp(ts, ts + N, N * sizeof *ts) == 0);
  const double *x1 = xs + N * UC_NX, *x2 = xs + 2 * N * UC_NX;
  const int32_t *s1 = sts + N, *s2 = sts + 2 * N;
  CHECK(s2[NAN_ENV] == UC_ERR_NONFINITE && s2[BAD_ENV] != UC_OK);
  int others = 1;
  for (int e = 0; e < N; e++)
    if (e != NAN_ENV && e != BAD_ENV)
      others &= s2[e] == s1[e] && ts[2 * N + e] == ts[N + e] &&
                memcmp(x2 + e * UC_NX, x1 + e * UC_NX, UC_NX * sizeof *x1) == 0;
  CHECK(others);
  int kept = 1; /* the failed env keeps its last good state, finite */
  for (int k = 0; k < UC_NX; k++) kept &= isfinite(x2[BAD_ENV * UC_NX + k]) != 0;
  CHECK(kept);
done:
  free(ps), free(f), free(u), free(x0), free(xs), free(ts), free(sts);
}

/* the polynomial sin and cos (lane.h) against libm: within 2.5 ulp over
 * the angles the model meets, 1e6 rad of wheel angle included */
static void test_sincos(void)
{
  double worst = 0;
  for (int i = 0; i <= 400000; i++) {
    double x = -1e6 + 5.0 * i + 1e-3 * (i % 977); /* every phase, |x| up to 1e6 */
    double y = -12 + 6e-5 * i;                     /* and densely near 0 */
    double a[2] = {x, y};
    for (int k = 0; k < 2; k++) {
      double s, c;
      ucu_sincos(a[k], &s, &c);
      /* error in units of the last place of libm's value */
      double es = fabs(s - sin(a[k])) / (nextafter(fabs(sin(a[k])), INFINITY) - fabs(sin(a[k])));
      double ec = fabs(c - cos(a[k])) / (nextafter(fabs(cos(a[k])), INFINITY) - fabs(cos(a[k])));
      worst = fmax(worst, fmax(es, ec));
    }
  }
  CHECK(worst <= 3.0); /* ours <= 2.3 ulp from the exact value, libm's < 1 */
  double s, c;
  ucu_sincos(NAN, &s, &c);
  CHECK(isnan(s) && isnan(c));
  ucu_sincos(INFINITY, &s, &c);
  CHECK(isnan(s) && isnan(c));
  ucu_sincos(3e7, &s, &c); /* past the polynomial's range: libm's values */
  CHECK(s == sin(3e7) && c == cos(3e7));
  ucu_sincos(-0.0, &s, &c);
  CHECK(s == 0 && c == 1);
}

/* the env step is exactly: controller, actuation, uc_step, the fall test */
static void test_env_step(void)
{
  ucModel m = default_model();
  ucController c = uc_default_controller(UC_CTRL_PATTERN2);
  ucStepSpec s = {UC_ACT_PATTERN2, 1e-2, 2, 0.5, 0.5, NULL};
  double x[UC_NX] = {0}, y[UC_NX], u[4], v[4], Q[UC_NQ];
  CHECK(uc_assemble(&m, 0.3, 0.02, 0.01, 0.03, 0, 0, 0, x) == UC_OK);
  memcpy(y, x, sizeof x);
  CHECK(uc_env_step(&m, &s, &c, 0, 0.25, x, u) == UC_OK);
  CHECK(uc_control(&m, &c, 0.25, y, v) == UC_OK);
  uc_actuate(UC_ACT_PATTERN2, v, Q);
  CHECK(uc_step(&m, y, Q, 1e-2, 2) == UC_OK);
  CHECK(memcmp(x, y, sizeof x) == 0 && memcmp(u, v, sizeof u) == 0);
  /* given torques are read, not written */
  double g[4] = {1, -2, 3, 0.5};
  memcpy(y, x, sizeof x);
  CHECK(uc_env_step(&m, &s, NULL, 0, 0, x, g) == UC_OK && g[1] == -2);
  uc_actuate(UC_ACT_PATTERN2, g, Q);
  CHECK(uc_step(&m, y, Q, 1e-2, 2) == UC_OK && memcmp(x, y, sizeof x) == 0);
  /* past the tilt limit: the stepped state, UC_ERR_FALL */
  s.gamma_max = 0.005;
  CHECK(uc_env_step(&m, &s, NULL, 0, 0, x, g) == UC_ERR_FALL && x[UC_GAMMA] != y[UC_GAMMA]);
  /* a failure leaves x */
  g[0] = NAN;
  memcpy(y, x, sizeof x);
  CHECK(uc_env_step(&m, &s, NULL, 0, 0, x, g) == UC_ERR_NONFINITE && !memcmp(x, y, sizeof x));
  CHECK(uc_tilted(x, 1, 1) == 0 && uc_tilted(x, 1, 0) == 1);
}

/* the rollout is env steps recorded; chunks equal one call; a fall stops it */
static void test_rollout(void)
{
  ucModel m = default_model();
  ucController c = uc_default_controller(UC_CTRL_PATTERN2);
  enum { N = 40 };
  double x0[UC_NX] = {0}, t[N + 1], x[(N + 1) * UC_NX], u[N * 4], res[2 * (N + 1)], e[N + 1];
  double t2[N + 1], x2[(N + 1) * UC_NX], u2[N * 4], res2[2 * (N + 1)], e2[N + 1];
  ucRecord r = {t, x, u, res, e}, r2 = {t2, x2, u2, res2, e2};
  CHECK(uc_assemble(&m, 0, 0.01, 0.01, 0.01, 0, 0, 0, x0) == UC_OK);
  int64_t n = 0, n2 = 0;
  CHECK(uc_rollout(&m, &c, UC_ACT_PATTERN2, x0, 0, 1e-2, N, 1, 1.0, &r, &n) == UC_OK && n == N);
  CHECK(t[N] == N * 1e-2 && max_abs(res, 2 * (N + 1)) < 1e-12);
  double y[UC_NX], v[4];
  memcpy(y, x0, sizeof y);
  ucStepSpec s = {UC_ACT_PATTERN2, 1e-2, 1, 1.0, 1.0, NULL};
  for (int k = 0; k < N; k++) CHECK(uc_env_step(&m, &s, &c, 0, k * 1e-2, y, v) == UC_OK);
  CHECK(memcmp(y, x + N * UC_NX, sizeof y) == 0 && memcmp(v, u + (N - 1) * 4, sizeof v) == 0);
  /* two chunks */
  CHECK(uc_rollout(&m, &c, UC_ACT_PATTERN2, x0, 0, 1e-2, 15, 1, 1.0, &r2, &n2) == UC_OK);
  ucRecord r3 = {t2 + 15, x2 + 15 * UC_NX, u2 + 15 * 4, res2 + 30, e2 + 15};
  CHECK(uc_rollout(&m, &c, UC_ACT_PATTERN2, x2 + 15 * UC_NX, 15, 1e-2, N - 15, 1, 1.0, &r3,
                   &n2) == UC_OK && n2 == N - 15);
  CHECK(memcmp(x, x2, sizeof x) == 0 && memcmp(t, t2, sizeof t) == 0 && !memcmp(e, e2, sizeof e));
  /* given torques (c NULL) replay the controller's */
  CHECK(uc_rollout(&m, NULL, UC_ACT_PATTERN2, x0, 0, 1e-2, N, 1, 1.0, &r2, &n2) == UC_OK);
  CHECK(memcmp(x, x2, sizeof x) == 0);
  /* no control from a small tilt: it falls, the falling step counted and recorded */
  ucController none = uc_default_controller(UC_CTRL_NONE);
  CHECK(uc_rollout(&m, &none, UC_ACT_PATTERN2, x0, 0, 1e-2, N, 1, 0.011, &r, &n) == UC_ERR_FALL);
  CHECK(n >= 1 && n < N && fmax(fabs(x[n * UC_NX + UC_GAMMA]), fabs(x[n * UC_NX + UC_BETA])) > 0.011);
  CHECK(uc_rollout(&m, &c, UC_ACT_PATTERN2, x0, 0, 0.0, N, 1, 1.0, &r, &n) == UC_ERR_ARGUMENT);
}

/* the tables Python reads: status names, parameter layout and rules */
static void test_tables(void)
{
  CHECK(!strcmp(uc_status_name(UC_OK), "ok") && !strcmp(uc_status_name(UC_ERR_FALL), "fell"));
  CHECK(!strcmp(uc_status_name(UC_ERR_MEMORY), "memory") && uc_status_name(UC_NSTATUS) == NULL);
  for (int s = 0; s < UC_NSTATUS; s++) CHECK(uc_status_meaning(s) && uc_status_meaning(s)[0]);
  CHECK(!strcmp(uc_param_name(0), "m_w") && !strcmp(uc_param_name(13), "I_w[0]"));
  CHECK(!strcmp(uc_param_name(UC_NPARAM - 1), "g") && uc_param_name(UC_NPARAM) == NULL);
  CHECK(!strcmp(uc_param_rule(1), "> 0") && !strcmp(uc_param_rule(9), ">= 0"));
  ucParams p = uc_default_params();
  int bad = -1;
  CHECK(uc_params_check(&p, &bad) == UC_OK && bad == -1);
  p.I_b[1] = -0.1;
  CHECK(uc_params_check(&p, &bad) == UC_ERR_PARAM && bad == 17);
  p = uc_default_params();
  p.e3 = 0.5;
  CHECK(uc_params_check(&p, &bad) == UC_ERR_ASSEMBLY);
}

/* allocation failures are UC_ERR_MEMORY, and leave nothing allocated */
static void test_memory(void)
{
  /* under AddressSanitizer (built in, or preloaded by the sanitized pytest run) a failed
   * huge allocation aborts unless allocator_may_return_null=1 */
  const char *pre = getenv("LD_PRELOAD"), *opt = getenv("ASAN_OPTIONS");
  int asan = pre && strstr(pre, "asan");
#ifdef __SANITIZE_ADDRESS__
  asan = 1;
#endif
  if (asan && !(opt && strstr(opt, "allocator_may_return_null=1"))) {
    printf("  (memory: skipped, ASan without allocator_may_return_null=1)\n");
    return;
  }
  /* valgrind's allocator aborts the whole run on a petabyte request instead of returning
   * NULL; it preloads its vgpreload_* libraries, which is how it is recognised */
  if (pre && strstr(pre, "vgpreload")) {
    printf("  (memory: skipped under valgrind, whose allocator aborts on it)\n");
    return;
  }
  ucParams p = uc_default_params();
  ucBatch b;
  size_t huge = (size_t)1 << 44; /* 2^44 envs: 3 PB of states */
  CHECK(batch_init(&b, huge, &p, 1, UC_ACT_PATTERN2, 1e-2, 1, UC_SOLVER_DENSE, 1, NULL) ==
        UC_ERR_MEMORY);
  CHECK(b.x == NULL && b.models == NULL);
  CHECK(batch_init(&b, SIZE_MAX / 8, &p, 1, UC_ACT_PATTERN2, 1e-2, 1, UC_SOLVER_DENSE, 1,
                      NULL) == UC_ERR_MEMORY); /* n x 22 overflows size_t */
  ucTaskData d;
  ucTask t = {.kind = UC_TASK_RIDE_COMMANDS};
  CHECK(uc_task_data_init(&d, &t, huge, 4) == UC_ERR_MEMORY && d.command == NULL &&
        d.schedule == NULL);
}

/* the consistent state of the independent states z (x0 = y0 = 0) */
static ucStatus state_of(const ucModel* m, const double* z, double* x)
{
  ucStatus st = uc_assemble(m, z[0], z[3], z[1], z[2], z[4], 0, 0, x);
  if (st != UC_OK) return st;
  memset(x + UC_NQ, 0, sizeof(double) * UC_NQ);
  const int rows[5] = {UC_PSI, UC_ALPHA, UC_GAMMA, UC_BETA, UC_ETA};
  for (int i = 0; i < 5; i++) x[UC_NQ + rows[i]] = z[5 + i];
  return uc_complete_velocity(m, x, x + UC_NQ);
}

static void reduce(const double* x, double* z)
{
  const int rows[5] = {UC_PSI, UC_ALPHA, UC_GAMMA, UC_BETA, UC_ETA};
  for (int i = 0; i < 5; i++) {
    z[i] = x[rows[i]];
    z[5 + i] = x[UC_NQ + rows[i]];
  }
}

static void test_step_jacobians(void)
{
  ucModel m = default_model();
  const double z0[UC_NZ] = {0.7, 0.2, 0.05, -0.1, 0.3, 2.0, -0.4, 0.3, 0.5, 1.1};
  const double u[4] = {1.5, -0.8, 0.4, 0.6};
  const int substeps[2] = {1, 3};
  double x[UC_NX], xs[UC_NX], xn[UC_NX], A[UC_NZ * UC_NZ], B[UC_NZ * 4], P[2 * 14];
  double Q[UC_NQ];
  CHECK(state_of(&m, z0, x) == UC_OK);
  uc_actuate(UC_ACT_PATTERN2, u, Q);
  for (int t = 0; t < 2; t++) {
    double dt = 1e-2;
    memcpy(xs, x, sizeof x);
    CHECK(uc_step(&m, xs, Q, dt, substeps[t]) == UC_OK);
    CHECK(uc_step_jacobians(&m, UC_ACT_PATTERN2, x, u, dt, substeps[t], xn, A, B, P) == UC_OK);
    CHECK(memcmp(xs, xn, sizeof xs) == 0); /* the same bits as uc_step */
    /* central differences of the same map, h = 1e-6: agree to ~1e-8 */
    double err = 0, scale = 0, hh = 1e-6;
    for (int j = 0; j < UC_NZ + 4; j++) {
      double zp[UC_NZ], zm[UC_NZ], up[4], um[4], xp[UC_NX], xm[UC_NX], Qp[UC_NQ], Qm[UC_NQ];
      memcpy(zp, z0, sizeof zp);
      memcpy(zm, z0, sizeof zm);
      memcpy(up, u, sizeof up);
      memcpy(um, u, sizeof um);
      if (j < UC_NZ) {
        zp[j] += hh;
        zm[j] -= hh;
      } else {
        up[j - UC_NZ] += hh;
        um[j - UC_NZ] -= hh;
      }
      CHECK(state_of(&m, zp, xp) == UC_OK && state_of(&m, zm, xm) == UC_OK);
      uc_actuate(UC_ACT_PATTERN2, up, Qp);
      uc_actuate(UC_ACT_PATTERN2, um, Qm);
      CHECK(uc_step(&m, xp, Qp, dt, substeps[t]) == UC_OK);
      CHECK(uc_step(&m, xm, Qm, dt, substeps[t]) == UC_OK);
      double zpp[UC_NZ], zmm[UC_NZ];
      reduce(xp, zpp);
      reduce(xm, zmm);
      for (int i = 0; i < UC_NZ; i++) {
        double fd = (zpp[i] - zmm[i]) / (2 * hh);
        double ex = j < UC_NZ ? A[i * UC_NZ + j] : B[i * 4 + j - UC_NZ];
        err = fmax(err, fabs(fd - ex));
        scale = fmax(scale, fabs(ex));
      }
      for (int i = 0; i < 2; i++) {
        double fd = (xp[i] - xm[i]) / (2 * hh);
        err = fmax(err, fabs(fd - P[i * 14 + j]));
      }
    }
    printf("  substeps %d: |J - FD| = %.2e of %.2e\n", substeps[t], err, scale);
    CHECK(err < 1e-7 * scale);
  }
  /* bad input: a status, nothing written */
  CHECK(uc_step_jacobians(&m, UC_ACT_PATTERN2, x, u, 0, 1, xn, A, B, NULL) == UC_ERR_ARGUMENT);
  CHECK(uc_step_jacobians(&m, UC_ACT_PATTERN2, x, u, 1e-3, 0, xn, A, B, NULL) == UC_ERR_ARGUMENT);
  CHECK(uc_step_jacobians(&m, (ucActuation)9, x, u, 1e-3, 1, xn, A, B, NULL) == UC_ERR_ARGUMENT);
  double ubad[4] = {0, NAN, 0, 0};
  CHECK(uc_step_jacobians(&m, UC_ACT_PATTERN2, x, ubad, 1e-3, 1, xn, A, B, NULL) ==
        UC_ERR_NONFINITE);
  /* the acceleration Jacobians agree with the step's leading order */
  double qdd[UC_NQ], Az[5 * UC_NZ], Bu[5 * 4];
  CHECK(uc_acceleration_jacobians(&m, UC_ACT_PATTERN2, x, u, qdd, Az, Bu) == UC_OK);
  double dt = 1e-6, e2 = 0;
  CHECK(uc_step_jacobians(&m, UC_ACT_PATTERN2, x, u, dt, 1, NULL, A, B, NULL) == UC_OK);
  for (int i = 0; i < 5; i++)
    for (int j = 0; j < UC_NZ; j++)
      e2 = fmax(e2, fabs((A[(5 + i) * UC_NZ + j] - (5 + i == j)) / dt - Az[i * UC_NZ + j]));
  CHECK(e2 < 1e-3 * (1 + max_abs(Az, 5 * UC_NZ)));
}

/* the batch's Jacobian lanes (a full group and a padded one on every path,
 * two workers) are uc_step_jacobians env by env, bit for bit; a NaN env fails
 * alone */
static void test_batch_step_jacobians(void)
{
  enum { N = 13 };
  ucBatch b;
  ucParams p = uc_default_params();
  memset(&b, 0, sizeof b);
  CHECK(batch_init(&b, N, &p, 1, UC_ACT_PATTERN2, 1e-2, 2, UC_SOLVER_DENSE, 2, NULL) == UC_OK);
  double z[UC_NZ] = {0.4, -0.3, 0.1, 0.05, 0.2, 1.5, 0.2, -0.1, 0.3, -0.7};
  for (int i = 0; i < N; i++) {
    z[0] += 0.3;
    z[6] = -z[6];
    CHECK(state_of(&b.models[0], z, b.x + i * UC_NX) == UC_OK);
  }
  b.x[3 * UC_NX + UC_NQ + UC_BETA] = NAN; /* env 3 alone is broken */
  double u[N * 4], A[N * 100], B[N * 40], P[N * 28], xn[N * UC_NX], x3[UC_NX];
  int32_t status[N];
  for (int k = 0; k < N * 4; k++) u[k] = 0.1 * (k % 20) - 1;
  memcpy(x3, b.x + 3 * UC_NX, sizeof x3);
  CHECK(uc_batch_step_jacobians(&b, u, xn, A, B, P, status) == UC_OK);
  for (int i = 0; i < N; i++) {
    if (i == 3) {
      CHECK(status[i] == UC_ERR_NONFINITE);
      continue;
    }
    double Ai[100], Bi[40], Pi[28], xi[UC_NX];
    CHECK(status[i] == UC_OK);
    CHECK(uc_step_jacobians(&b.models[0], UC_ACT_PATTERN2, b.x + i * UC_NX, u + 4 * i, 1e-2, 2,
                            xi, Ai, Bi, Pi) == UC_OK);
    CHECK(memcmp(Ai, A + 100 * i, sizeof Ai) == 0 && memcmp(Bi, B + 40 * i, sizeof Bi) == 0);
    CHECK(memcmp(Pi, P + 28 * i, sizeof Pi) == 0 && memcmp(xi, xn + UC_NX * i, sizeof xi) == 0);
  }
  CHECK(memcmp(x3, b.x + 3 * UC_NX, sizeof x3) == 0); /* the batch is not changed */
  CHECK(uc_batch_step_jacobians(&b, NULL, xn, A, B, P, status) == UC_ERR_ARGUMENT);
  uc_batch_free(&b);
}

static ucStatus dense_accel(const ucModel* m, void* ctx, const double* q, const double* qd,
                            const double* Q, double* qdd)
{
  (void)ctx;
  return uc_accelerations(m, q, qd, Q, qdd, NULL);
}

/* uc_step (lanes/step.inl's rkg: each stage's position half of the elimination
 * run before the previous stage's rate half) is the plain pipeline (the
 * pluggable RKG of integrate.c, one whole uc_accelerations per stage, then
 * the projection) bit for bit: the interleaving reorders nothing */
static void test_fused_step_is_the_plain_pipeline(void)
{
  ucModel m = default_model();
  unsigned seed = 12345;
  int compared = 0;
  for (int t = 0; t < 300; t++) {
    double r[10];
    for (int k = 0; k < 10; k++) {
      seed = seed * 1103515245u + 12345u;
      r[k] = (double)(seed >> 8) / (double)(1u << 24) * 2 - 1;
    }
    double x[UC_NX] = {0}, Q[UC_NQ] = {0}, a[UC_NX], b[UC_NX];
    if (uc_assemble(&m, 4 * r[0], 0.3 * r[1], 2 * r[2], 0.3 * r[3], r[4], 0, 0, x)) continue;
    for (int k = 0; k < UC_NQ; k++) x[UC_NQ + k] = 3 * r[(k + 5) % 10];
    if (uc_complete_velocity(&m, x, x + UC_NQ)) continue;
    for (int k = 2; k < UC_NQ; k++) Q[k] = 2 * r[(3 * k) % 10];
    memcpy(a, x, sizeof a);
    memcpy(b, x, sizeof b);
    int sub = 1 + t % 3;
    ucStatus sa = uc_step(&m, a, Q, 1e-2, sub), sb = uci_step(&m, b, Q, 1e-2, sub, dense_accel,
                                                               NULL);
    CHECK(sa == sb);
    CHECK(memcmp(a, b, sizeof a) == 0);
    compared += sa == UC_OK;
  }
  CHECK(compared > 200);
}

/* uc_step_vjp is the transposed step Jacobian: gs = J_s^T g, gu = J_u^T g for
 * J = [[I2, P_z], [0, A]] and [[P_u], [B]] to 1e-12 of |J^T g| (1, 3 and 20
 * substeps: 20 runs the checkpointed recomputation), with uc_step's end state;
 * the batch's (two workers) is it env by env, bit for bit; a NaN cotangent
 * fails its env only */
/* the batches of the VJP tests: VJP_ENVS envs (two lane groups and a remainder on every
 * path), each its own state near z0, torques near u and cotangents near g; env 5's
 * cotangent has a NaN */
enum { VJP_ENVS = 13 };
static void vjp_batch(ucBatch* b, const ucModel* m, const double* z0, const double* u,
                      const double* g, double* ub, double* gb)
{
  ucParams p = uc_default_params();
  CHECK(batch_init(b, VJP_ENVS, &p, 1, UC_ACT_PATTERN2, 1e-2, 2, UC_SOLVER_DENSE, 2, NULL) ==
        UC_OK);
  for (int i = 0; i < VJP_ENVS; i++) {
    double zi[UC_NZ];
    for (int k = 0; k < UC_NZ; k++) zi[k] = z0[k] * (1 - 0.05 * i);
    CHECK(state_of(m, zi, b->x + i * UC_NX) == UC_OK);
    for (int k = 0; k < 4; k++) ub[i * 4 + k] = u[k] * (1 + 0.1 * i);
    for (int k = 0; k < UC_NS; k++) gb[i * UC_NS + k] = g[k] - 0.01 * i;
  }
  gb[5 * UC_NS + 3] = NAN;
}

static void test_step_vjp(void)
{
  ucModel m = default_model();
  const double z0[UC_NZ] = {0.7, 0.2, 0.35, -0.3, 0.3, 25.0, -0.4, 0.3, 0.5, 1.1};
  const double u[4] = {1.5, -0.8, 0.4, 0.6};
  const int substeps[3] = {1, 3, 20};
  double x[UC_NX], xn[UC_NX], xv[UC_NX], A[UC_NZ * UC_NZ], B[UC_NZ * 4], P[2 * 14];
  double g[UC_NS], gs[UC_NS], gu[4];
  for (int i = 0; i < UC_NS; i++) g[i] = 0.3 + 0.1 * i * (i % 2 ? -1 : 1);
  CHECK(state_of(&m, z0, x) == UC_OK);
  x[UC_X0] = 1.5;
  x[UC_Y0] = -2.0;
  for (int t = 0; t < 3; t++) {
    double dt = 1e-2;
    CHECK(uc_step_jacobians(&m, UC_ACT_PATTERN2, x, u, dt, substeps[t], xn, A, B, P) == UC_OK);
    CHECK(uc_step_vjp(&m, UC_ACT_PATTERN2, x, u, dt, substeps[t], g, xv, gs, gu) == UC_OK);
    CHECK(memcmp(xn, xv, sizeof xn) == 0);
    double want[UC_NS + 4] = {g[0], g[1]}, err = 0, scale = 0;
    for (int j = 0; j < UC_NZ + 4; j++) {
      double s = g[0] * P[j] + g[1] * P[14 + j];
      for (int i = 0; i < UC_NZ; i++)
        s += g[2 + i] * (j < UC_NZ ? A[i * UC_NZ + j] : B[i * 4 + j - UC_NZ]);
      want[2 + j] = s;
    }
    for (int j = 0; j < UC_NS + 4; j++) {
      double got = j < UC_NS ? gs[j] : gu[j - UC_NS];
      err = fmax(err, fabs(got - want[j]));
      scale = fmax(scale, fabs(want[j]));
    }
    printf("  substeps %d: |VJP - J^T g| = %.2e of %.2e\n", substeps[t], err, scale);
    CHECK(err <= 1e-12 * scale);
  }
  CHECK(uc_step_vjp(&m, UC_ACT_PATTERN2, x, u, 0, 1, g, NULL, gs, gu) == UC_ERR_ARGUMENT);
  CHECK(uc_step_vjp(&m, (ucActuation)9, x, u, 1e-2, 1, g, NULL, gs, gu) == UC_ERR_ARGUMENT);
  double gbad[UC_NS];
  memcpy(gbad, g, sizeof g);
  gbad[4] = NAN;
  CHECK(uc_step_vjp(&m, UC_ACT_PATTERN2, x, u, 1e-2, 1, gbad, NULL, gs, gu) == UC_ERR_NONFINITE);

  enum { N = VJP_ENVS };
  ucBatch b;
  double ub[N * 4], gb[N * UC_NS], gsb[N * UC_NS], gub[N * 4], xb[N * UC_NX];
  int32_t st[N];
  vjp_batch(&b, &m, z0, u, g, ub, gb);
  CHECK(uc_batch_step_vjp(&b, ub, gb, xb, gsb, gub, st) == UC_OK);
  for (int i = 0; i < N; i++) {
    double gsi[UC_NS], gui[4], xi[UC_NX];
    ucStatus si = uc_step_vjp(&m, UC_ACT_PATTERN2, b.x + i * UC_NX, ub + i * 4, 1e-2, 2,
                              gb + i * UC_NS, xi, gsi, gui);
    CHECK(st[i] == (int32_t)si && (si == UC_OK) == (i != 5));
    if (si != UC_OK) continue;
    CHECK(memcmp(gsi, gsb + i * UC_NS, sizeof gsi) == 0);
    CHECK(memcmp(gui, gub + i * 4, sizeof gui) == 0);
    CHECK(memcmp(xi, xb + i * UC_NX, sizeof xi) == 0);
  }
  uc_batch_free(&b);
}

/* s+ (12) of one step from the 12-state (x0, y0, z) under parameters p: the
 * start state assembled again in p (what ds+/dp differentiates) */
static ucStatus step12(const ucParams* p, double x0, double y0, const double* z, const double* u,
                       double dt, int substeps, double* sn)
{
  ucModel m;
  double x[UC_NX], Q[UC_NQ];
  ucStatus st = uc_model_init(&m, p);
  if (st == UC_OK) st = state_of(&m, z, x);
  if (st != UC_OK) return st;
  x[UC_X0] = x0, x[UC_Y0] = y0;
  uc_actuate(UC_ACT_PATTERN2, u, Q);
  st = uc_step(&m, x, Q, dt, substeps);
  sn[0] = x[UC_X0], sn[1] = x[UC_Y0];
  reduce(x, sn + 2);
  return st;
}

/* the parameters' reverse mode (uc_step_vjp_params) is the transpose of their
 * forward Jacobian (uc_step_param_jacobian, another kernel and another code
 * path) to rounding, and both are central differences of the re-assembled step;
 * gs, gu and x_next keep uc_step_vjp's bits; r_t, which no equation reads, gets
 * exact zeros; the batch forms have the single env's bits */
static void test_step_vjp_params(void)
{
  ucModel m = default_model();
  const double z0[UC_NZ] = {0.7, 0.2, 0.35, -0.3, 0.3, 25.0, -0.4, 0.3, 0.5, 1.1};
  const double u[4] = {1.5, -0.8, 0.4, 0.6};
  const int substeps[3] = {1, 3, 20};
  double x[UC_NX], xs[UC_NX], xv[UC_NX], S[UC_NS * UC_NPARAM];
  double g[UC_NS], gs[UC_NS], gu[4], gs0[UC_NS], gu0[4], gp[UC_NPARAM];
  for (int i = 0; i < UC_NS; i++) g[i] = 0.3 + 0.1 * i * (i % 2 ? -1 : 1);
  CHECK(state_of(&m, z0, x) == UC_OK);
  x[UC_X0] = 1.5;
  x[UC_Y0] = -2.0;
  for (int t = 0; t < 3; t++) {
    double dt = 1e-2;
    CHECK(uc_step_param_jacobian(&m, UC_ACT_PATTERN2, x, u, dt, substeps[t], xs, S) == UC_OK);
    CHECK(uc_step_vjp(&m, UC_ACT_PATTERN2, x, u, dt, substeps[t], g, NULL, gs0, gu0) == UC_OK);
    CHECK(uc_step_vjp_params(&m, UC_ACT_PATTERN2, x, u, dt, substeps[t], g, xv, gs, gu, gp) ==
          UC_OK);
    CHECK(memcmp(xs, xv, sizeof xs) == 0);
    CHECK(memcmp(gs, gs0, sizeof gs) == 0 && memcmp(gu, gu0, sizeof gu) == 0);
    double err = 0, scale = 0, fd_err = 0, fd_scale = 0;
    for (int k = 0; k < UC_NPARAM; k++) {
      double want = 0;
      for (int i = 0; i < UC_NS; i++) want += g[i] * S[i * UC_NPARAM + k];
      err = fmax(err, fabs(gp[k] - want));
      scale = fmax(scale, fabs(want));
    }
    CHECK(gp[UCI_SLOT(r_t)] == 0);
    for (int i = 0; i < UC_NS; i++) CHECK(S[i * UC_NPARAM + UCI_SLOT(r_t)] == 0);
    /* central differences, step 1e-6 of each slot's size */
    const ucParams p0 = uc_default_params();
    for (int k = 0; k < UC_NPARAM; k++) {
      ucParams pp = p0, pm = p0;
      double* vp = (double*)&pp;
      double* vm = (double*)&pm;
      double size = fmax(fabs(vp[k]), 1e-2), hk = 1e-6 * size;
      /* a slot at its lower bound 0 (I_1[0], I_2[2]): one-sided, second order */
      int one_sided = vp[k] - hk < 0;
      vp[k] += hk, vm[k] = one_sided ? vm[k] + 2 * hk : vm[k] - hk;
      double sp[UC_NS], sm[UC_NS], s0[UC_NS];
      CHECK(step12(&pp, 1.5, -2.0, z0, u, dt, substeps[t], sp) == UC_OK);
      CHECK(step12(&pm, 1.5, -2.0, z0, u, dt, substeps[t], sm) == UC_OK);
      CHECK(step12(&p0, 1.5, -2.0, z0, u, dt, substeps[t], s0) == UC_OK);
      for (int i = 0; i < UC_NS; i++) {
        double d = one_sided ? (4 * sp[i] - 3 * s0[i] - sm[i]) / (2 * hk)
                             : (sp[i] - sm[i]) / (2 * hk);
        d *= size;
        double an = S[i * UC_NPARAM + k] * size;
        fd_err = fmax(fd_err, fabs(d - an));
        fd_scale = fmax(fd_scale, fabs(an));
      }
    }
    printf("  substeps %d: |gp - S^T g| = %.2e of %.2e; |S - differences| = %.2e of %.2e\n",
           substeps[t], err, scale, fd_err, fd_scale);
    CHECK(err <= 1e-12 * scale);
    CHECK(fd_err <= 1e-6 * fd_scale);
  }
  double gbad[UC_NS];
  memcpy(gbad, g, sizeof g);
  gbad[4] = NAN;
  CHECK(uc_step_vjp_params(&m, UC_ACT_PATTERN2, x, u, 1e-2, 1, gbad, NULL, gs, gu, gp) ==
        UC_ERR_NONFINITE);
  CHECK(isnan(gp[0]) && isnan(gp[UC_NPARAM - 1]));

  enum { N = VJP_ENVS };
  ucBatch b;
  double ub[N * 4], gb[N * UC_NS], gsb[N * UC_NS], gub[N * 4], gpb[N * UC_NPARAM];
  double Ab[N * UC_NZ * UC_NZ], Bb[N * UC_NZ * 4], Sb[N * UC_NS * UC_NPARAM];
  int32_t st[N], stj[N];
  vjp_batch(&b, &m, z0, u, g, ub, gb);
  CHECK(uc_batch_step_vjp_params(&b, ub, gb, NULL, gsb, gub, gpb, st) == UC_OK);
  CHECK(uc_batch_step_jacobians_params(&b, ub, NULL, Ab, Bb, NULL, Sb, stj) == UC_OK);
  for (int i = 0; i < N; i++) {
    double gsi[UC_NS], gui[4], gpi[UC_NPARAM], Si[UC_NS * UC_NPARAM];
    ucStatus si = uc_step_vjp_params(&m, UC_ACT_PATTERN2, b.x + i * UC_NX, ub + i * 4, 1e-2, 2,
                                     gb + i * UC_NS, NULL, gsi, gui, gpi);
    CHECK(st[i] == (int32_t)si && (si == UC_OK) == (i != 5));
    CHECK(memcmp(gpi, gpb + i * UC_NPARAM, sizeof gpi) == 0); /* NaN rows too: the same bits */
    CHECK(uc_step_param_jacobian(&m, UC_ACT_PATTERN2, b.x + i * UC_NX, ub + i * 4, 1e-2, 2, NULL,
                                 Si) == UC_OK && stj[i] == UC_OK);
    CHECK(memcmp(Si, Sb + i * UC_NS * UC_NPARAM, sizeof Si) == 0);
  }
  uc_batch_free(&b);
}

/* ---- paths (path.c, path_spline.c) ---- */

/* a circle's closest point is on the ray from its centre (0, R d) through xy: the analytic
 * arc length, lateral error (the radius less the distance, positive inside a left turn)
 * and heading, from a hint, without one, and over several laps */
static void test_path_circle_closest(void)
{
  ucPath c;
  CHECK(uc_path_circle(&c, 1.5, 1, NULL) == UC_OK && c.closed && !c.mem);
  CHECK_NEAR(c.length, 3 * acos(-1.0), 1e-15);
  for (int i = 0; i < 40; i++) {
    double a = 0.05 + 0.15 * i, rho = 0.7 + 0.04 * i; /* angle round the centre, distance */
    double xy[2] = {rho * sin(a), 1.5 - rho * cos(a)}, s, out[3], hint = 1.5 * a + 0.3;
    CHECK(uc_path_closest(&c, xy, NULL, UC_PATH_WINDOW, &s, NULL) == UC_OK);
    CHECK_NEAR(s, 1.5 * a, 1e-9);
    CHECK(uc_path_errors(&c, xy, &hint, UC_PATH_WINDOW, out, NULL) == UC_OK);
    CHECK_NEAR(out[0], 1.5 * a, 1e-9);
    CHECK_NEAR(out[1], 1.5 - rho, 1e-9);
    CHECK_NEAR(out[2], a, 1e-9);
    hint += 3 * c.length; /* the third lap on: the same point, the heading 6 pi on */
    CHECK(uc_path_errors(&c, xy, &hint, UC_PATH_WINDOW, out, NULL) == UC_OK);
    CHECK_NEAR(out[0], 1.5 * a + 3 * c.length, 1e-9);
    CHECK_NEAR(out[2], a + 6 * acos(-1.0), 1e-9);
  }
  /* a right-turning circle: the same geometry mirrored in y */
  ucPath r;
  CHECK(uc_path_circle(&r, 2.0, -1, NULL) == UC_OK);
  double xy[2] = {2.5 * sin(1.0), -2.0 + 2.5 * cos(1.0)}, out[3];
  CHECK(uc_path_errors(&r, xy, NULL, UC_PATH_WINDOW, out, NULL) == UC_OK);
  CHECK_NEAR(out[0], 2.0, 1e-9);
  CHECK_NEAR(out[1], 0.5, 1e-9); /* outside a right turn is left of the path */
  CHECK_NEAR(out[2], -1.0, 1e-9);
  uc_path_free(&c), uc_path_free(&r);
}

/* the spline's end conditions: through the origin along start_heading, through every point, zero curvature at the end, straight on beyond it;
 * and its table within the stated size */
static void test_path_spline_ends(void)
{
  const double pts[] = {1, 0.2, 2, 1, 3, 0.5, 4, 0};
  double h0 = 0.3, d[2], xy[2], h, k;
  ucPath w;
  CHECK(uc_path_spline(&w, pts, 4, h0, 1, NULL) == UC_OK);
  CHECK(w.k == 5 && w.points[0] == 0 && w.points[1] == 0 && w.points[2] == 1);
  CHECK(uc_path_spline_at(&w, 0.0, 1, d) == UC_OK);
  CHECK_NEAR(d[0], cos(h0), 1e-12);
  CHECK_NEAR(d[1], sin(h0), 1e-12);
  CHECK(uc_path_spline_at(&w, w.knots[4], 2, d) == UC_OK);
  CHECK_NEAR(d[0], 0, 1e-12);
  CHECK_NEAR(d[1], 0, 1e-12);
  uc_path_eval(&w, 0.0, xy, &h, &k);
  CHECK_NEAR(xy[0], 0, 1e-15);
  CHECK_NEAR(h, h0, 1e-12);
  uc_path_eval(&w, w.length, xy, &h, &k);
  CHECK_NEAR(xy[0], 4, 1e-9);
  CHECK_NEAR(xy[1], 0, 1e-9);
  CHECK_NEAR(k, 0, 1e-9);
  double end = h, far[2];
  uc_path_eval(&w, w.length + 2.0, far, &h, &k);
  CHECK_NEAR(far[0], xy[0] + 2 * cos(end), 1e-12);
  CHECK_NEAR(far[1], xy[1] + 2 * sin(end), 1e-12);
  CHECK(h == end && k == 0);
  for (int i = 1; i < 4; i++) { /* every point is on the path */
    double out[3];
    CHECK(uc_path_errors(&w, pts + 2 * i, NULL, UC_PATH_WINDOW, out, NULL) == UC_OK);
    CHECK_NEAR(out[1], 0, 1e-9);
  }
  CHECK(w.pieces == (size_t)(w.knots[4] / 0.01));
  CHECK(uc_path_bytes(w.k, w.pieces) == 8 * (3 * 5 + 8 * 4 + 4 * (w.pieces + 1)));
  CHECK(uc_path_bytes(UC_PATH_MAX_POINTS + 1, UC_PATH_MAX_TABLE) < 15300000);
  /* a point in a list of n: eval_n is eval at each */
  double s[3] = {-1.0, 1.0, 9.0}, xs[6], hs[3], ks[3];
  CHECK(uc_path_eval_n(&w, 3, s, xs, hs, ks, NULL) == UC_OK);
  uc_path_eval(&w, 1.0, xy, &h, &k);
  CHECK(xs[2] == xy[0] && xs[3] == xy[1] && hs[1] == h && ks[1] == k);
  uc_path_free(&w);
  CHECK(!w.mem && w.k == 0);
}

/* the path task of n 12-states (task_path_states.c): a reset's draws from given numbers
 * are uc_task_reset's, a step's outputs uc_task_step's bits, a table built part way the
 * whole one's numbers there */
static void test_task_path_states(void)
{
  ucParams p = uc_default_params();
  ucTask t = path_task();
  ucBatch b;
  ucTaskData d;
  CHECK(batch_init(&b, 1, &p, 1, UC_ACT_PATTERN2, 1e-2, 1, UC_SOLVER_DENSE, 1, NULL) == UC_OK);
  CHECK(uc_task_data_init(&d, &t, 1, b.nu) == UC_OK);
  /* the reset: 14 draws of the state and Ride's command, then the path's (a lane change) */
  const uint32_t lane[UC_TASK_PATH_BITS] = {3u << 30, 0};
  const double u[16] = {0.1, 0.9, 0.35, 0.0, 0.5, 0.25, 0.75, 0.999, 0.6, 0.3, 0.8,
                        0.5, 0.3, 0.7, 0.25, 0.6};
  table_draws32 g = {u, 0, lane, 0};
  CHECK(uc_task_reset(&t, &b, &d, 0, (ucUniform){table32_next, &g, table32_raw}, 0) == UC_OK);
  double s[UC_NS], c[UC_TASK_NCMD], q[UC_TASK_PATH_STATE];
  const double* x = b.x, *qd = b.x + UC_NQ;
  for (int k = 0; k < 6; k++) s[k] = x[k];
  s[6] = x[UC_ETA], s[7] = qd[UC_PSI], s[8] = qd[UC_ALPHA], s[9] = qd[UC_GAMMA];
  s[10] = qd[UC_BETA], s[11] = qd[UC_ETA];
  float obs[UC_TASK_NOBS_PATH], want[UC_TASK_NOBS_PATH];
  const double draws[UC_TASK_PATH_DRAWS] = {u[11], u[12], u[13], u[14], u[15]};
  CHECK(uc_task_path_start(&t, 1, s, (const double*)&p, draws, lane, obs, c, q) == UC_OK);
  uc_task_observe_all(&t, &b, &d, NULL, want);
  CHECK(memcmp(q, d.path_params, UC_TASK_PATH_PARAMS * sizeof(double)) == 0 && q[5] == 0.0);
  CHECK(c[0] == d.command[0] && c[1] == 0.0 && q[0] == 2.0);
  CHECK(memcmp(obs, want, sizeof obs) == 0);
  /* a table built to 1.05 m: fewer pieces, the same points, headings, curvatures there */
  ucPath full, part;
  double kmax;
  CHECK(uc_task_path_build(q, &full, &kmax) == UC_OK && kmax > 0);
  CHECK(uci_task_path_build(q, 1.05, &part) == UC_OK);
  CHECK(part.pieces < full.pieces / 20 && part.length > 1.05 && part.length < 1.07);
  for (double sa = -0.5; sa <= 1.05; sa += 0.01) {
    double a[4], e[4];
    uc_path_eval(&full, sa, a, a + 2, a + 3);
    uc_path_eval(&part, sa, e, e + 2, e + 3);
    CHECK(memcmp(a, e, sizeof a) == 0);
  }
  uc_path_free(&part);
  /* a step 0.3 m off the path, 2 m along: the batch's outputs and the states' are the bits */
  b.x[0] = 2.0, b.x[1] = 0.3;
  d.arc[0] = 1.9;
  const double before[UC_TASK_NCMD] = {d.command[0], d.command[1]}, arc = d.arc[0];
  double act[4] = {0.2, -0.1, 0.1, 0.3}, rew;
  float o[UC_TASK_NOBS_PATH];
  uint8_t term, trunc;
  CHECK(uc_task_step(&t, &b, &d, act, NULL, NULL, o, &rew, &term, &trunc) == UC_OK);
  for (int k = 0; k < 6; k++) s[k] = x[k];
  s[6] = x[UC_ETA], s[7] = qd[UC_PSI], s[8] = qd[UC_ALPHA], s[9] = qd[UC_GAMMA];
  s[10] = qd[UC_BETA], s[11] = qd[UC_ETA];
  q[UC_TASK_PATH_PARAMS] = arc;
  const ucPath* paths[1] = {&full};
  double r, c2[UC_TASK_NCMD], q2[UC_TASK_PATH_STATE];
  int32_t fallen, st = b.status[0];
  uc_task_path_states(&t, 1, paths, &kmax, s, b.u_last, b.nu, before, (const double*)&p, &st, q,
                      obs, &r, &fallen, c2, q2);
  CHECK(memcmp(obs, o, sizeof o) == 0 && r == rew && fallen == term && !term);
  CHECK(c2[0] == d.command[0] && c2[1] == d.command[1] && q2[5] == d.arc[0]);
  CHECK_NEAR(obs[13], 0.3, 0.05);
  /* kind 3 of the task vector, the path options only on a path task */
  double v[UC_TASK_VECTOR] = {3, 1, 20, 20, 20, 20, 0, 0};
  for (int k = 0; k < 13; k++) v[8 + k] = 1.0;
  v[21] = v[22] = 0.5, v[23] = 0.05, v[24] = 2.0, v[25] = 1.0;
  ucTask tv;
  CHECK(uc_task_from_vector(&tv, v, 4) == UC_OK && tv.kind == UC_TASK_PATH &&
        tv.nobs == UC_TASK_NOBS_PATH && tv.off_path == 1.0 && tv.obs_high[13] == 2.0);
  const double pv[UC_TASK_PATH_VECTOR] = {2, 10, 10, 10, 0.3, 0.8, 1.5, 3, 0.5, 1, 1, 0.25,
                                          0.5, 1};
  CHECK(uc_task_path_options(&tv, pv, 4) == UC_OK && tv.command_range[1] == 0.8);
  tv.kind = UC_TASK_RIDE;
  CHECK(uc_task_path_options(&tv, pv, 4) == UC_ERR_ARGUMENT);
  uc_path_free(&full);
  uc_task_data_free(&d);
  uc_batch_free(&b);
}

/* every refusal with its status and a reason naming the argument */
static void test_path_refusals(void)
{
  ucPath p;
  const char* why = NULL;
  double bad_r[] = {0.0, -1.0, NAN, INFINITY, 1.5e6};
  for (int i = 0; i < 5; i++) {
    CHECK(uc_path_circle(&p, bad_r[i], 1, &why) == UC_ERR_ARGUMENT && !strncmp(why, "radius", 6));
    CHECK(uc_path_eight(&p, bad_r[i], &why) == UC_ERR_ARGUMENT && p.length == 0);
  }
  CHECK(uc_path_circle(&p, 1.0, 0, &why) == UC_ERR_ARGUMENT && !strncmp(why, "direction", 9));
  CHECK(uc_path_line(&p, NAN, 0, 0, &why) == UC_ERR_ARGUMENT);
  double same[] = {1, 0, 1, 0}, nan_pt[] = {1, NAN}, huge[] = {1e308, 0, -1e308, 0};
  CHECK(uc_path_spline(&p, same, 2, 0, 1, &why) == UC_ERR_ARGUMENT && strstr(why, "equal"));
  CHECK(uc_path_spline(&p, same, 1, 0, 0, &why) == UC_ERR_ARGUMENT); /* one point alone */
  CHECK(uc_path_spline(&p, same, 0, 0, 1, &why) == UC_ERR_ARGUMENT); /* the origin alone */
  CHECK(uc_path_spline(&p, nan_pt, 1, 0, 1, &why) == UC_ERR_ARGUMENT && !strncmp(why, "points", 6));
  CHECK(uc_path_spline(&p, same, 1, INFINITY, 1, &why) == UC_ERR_ARGUMENT &&
        !strncmp(why, "start_heading", 13));
  CHECK(uc_path_spline(&p, huge, 2, 0, 1, &why) == UC_ERR_NONFINITE && !p.mem);
  size_t n = UC_PATH_MAX_POINTS + 1;
  double* many = calloc(2 * n, sizeof(double));
  for (size_t i = 0; many && i < n; i++) many[2 * i] = 1.0 + (double)i;
  CHECK(many && uc_path_spline(&p, many, n, 0, 1, &why) == UC_ERR_ARGUMENT && strstr(why, "100000"));
  CHECK(many && uc_path_spline(&p, many, n - 1, 0, 1, &why) == UC_OK &&
        p.pieces == UC_PATH_MAX_TABLE);
  uc_path_free(&p);
  free(many);
  /* eval_n names the first non-finite arc length; closest refuses bad points, hints,
   * windows and a span whose ends overflow, counting nothing */
  CHECK(uc_path_eight(&p, 2.0, NULL) == UC_OK);
  double s[3] = {0.0, NAN, INFINITY}, xy[6], out[3], nan_xy[2] = {NAN, 0}, ok_xy[2] = {0, 1};
  size_t at = 99;
  CHECK(uc_path_eval_n(&p, 3, s, xy, NULL, NULL, &at) == UC_ERR_NONFINITE && at == 1);
  int64_t evals = -1;
  double big = 1e308, nan_hint = NAN;
  CHECK(uc_path_errors(&p, nan_xy, NULL, 1.0, out, &evals) == UC_ERR_ARGUMENT && evals == 0);
  CHECK(uc_path_errors(&p, ok_xy, &nan_hint, 1.0, out, NULL) == UC_ERR_ARGUMENT);
  CHECK(uc_path_errors(&p, ok_xy, NULL, 0.0, out, NULL) == UC_ERR_ARGUMENT);
  CHECK(uc_path_errors(&p, ok_xy, NULL, NAN, out, NULL) == UC_ERR_ARGUMENT);
  CHECK(uc_path_errors(&p, ok_xy, &big, big, out, NULL) == UC_ERR_ARGUMENT);
  CHECK(uc_path_spline_at(&p, 0.0, 0, out) == UC_ERR_ARGUMENT);
  /* the bounded searches: one 1 cm pass over the window, or whole-lap passes, then 4
   * Newton steps and the two distances that keep Newton's answer where it is closer */
  CHECK(uc_path_errors(&p, ok_xy, &s[0], 1.0, out, &evals) == UC_OK && evals == 201 + 6);
  CHECK(uc_path_errors(&p, ok_xy, NULL, 1.0, out, &evals) == UC_OK &&
        evals <= 2 * UC_PATH_CLOSEST_SAMPLES + 6);
  uc_path_free(&p);
}

/* the path state of a lane change whose shift is number k (each k a spline of its own) */
static void lane_change(double* q, int k)
{
  const double v[UC_TASK_PATH_STATE] = {2.0, 2.0, 1.0, 0.5 + 0.001 * k, 8.0, 0.0};
  memcpy(q, v, sizeof v);
}

/* the calls' paths are a fresh build's; a hit is the spline kept (no build); past 4 n
 * splines the 2 n most recently used stay, used counting over inserted; refusals name
 * the env */
static void test_path_cache(void)
{
  enum { N = 32 };
  ucPathCache c;
  uc_path_cache_init(&c);
  double q[N * UC_TASK_PATH_STATE], kmax[N];
  const ucPath* paths[N];
  ucPath own[N];
  int64_t at[N];
  size_t bad = 99;
  void* mem[4][N]; /* the splines of the first four calls */
  for (int call = 0; call < 4; call++) {
    for (int i = 0; i < N; i++) lane_change(q + i * UC_TASK_PATH_STATE, call * N + i);
    CHECK(uc_path_cache_paths(&c, N, q, paths, kmax, own, at, &bad) == UC_OK);
    for (int i = 0; i < N; i++) mem[call][i] = paths[i]->mem;
  }
  CHECK(uc_path_cache_count(&c) == 4 * N);
  ucPath fresh;
  double kfresh;
  CHECK(uc_task_path_build(q + 5 * UC_TASK_PATH_STATE, &fresh, &kfresh) == UC_OK);
  CHECK(kmax[5] == kfresh && paths[5]->pieces == fresh.pieces && paths[5]->length == fresh.length);
  for (double s = 0.0; s < fresh.length; s += 0.37) {
    double a[4], e[4];
    uc_path_eval(paths[5], s, a, a + 2, a + 3);
    uc_path_eval(&fresh, s, e, e + 2, e + 3);
    CHECK(memcmp(a, e, sizeof a) == 0);
  }
  uc_path_free(&fresh);
  /* the fifth: one new spline, and the first call's but its last again (one at another
   * arc: the same key) */
  lane_change(q, 4 * N);
  for (int i = 1; i < N; i++) lane_change(q + i * UC_TASK_PATH_STATE, i - 1);
  q[1 * UC_TASK_PATH_STATE + UC_TASK_PATH_PARAMS] = 3.5;
  CHECK(uc_path_cache_paths(&c, N, q, paths, kmax, own, at, &bad) == UC_OK);
  CHECK(uc_path_cache_count(&c) == 4 * N + 1);
  int hits = 1;
  for (int i = 1; i < N; i++) hits &= paths[i]->mem == mem[0][i - 1];
  CHECK(hits);
  /* 129 > 4 n: the next call keeps the 64 last used, the fifth call's and the fourth's */
  lane_change(q, 2 * N); /* the third call's first: evicted, built again */
  CHECK(uc_path_cache_paths(&c, 1, q, paths, kmax, own, at, &bad) == UC_OK);
  CHECK(uc_path_cache_count(&c) == 2 * N + 1);
  const double circle[UC_TASK_PATH_STATE] = {0.0, 2.0, -1.0, 0.0, 0.0, 1.0};
  lane_change(q, 3 * N + 7);              /* the fourth call's */
  lane_change(q + UC_TASK_PATH_STATE, 4); /* the first call's, used again by the fifth */
  memcpy(q + 2 * UC_TASK_PATH_STATE, circle, sizeof circle);
  CHECK(uc_path_cache_paths(&c, 3, q, paths, kmax, own, at, &bad) == UC_OK);
  CHECK(uc_path_cache_count(&c) == 2 * N + 1);
  CHECK(paths[0]->mem == mem[3][7] && paths[1]->mem == mem[0][4]);
  CHECK(paths[2] == own + 2 && own[2].kind == UC_PATH_CIRCLE && !own[2].mem);
  lane_change(q, N - 1); /* the first call's last, not used by the fifth: evicted */
  CHECK(uc_path_cache_paths(&c, 1, q, paths, kmax, own, at, &bad) == UC_OK);
  CHECK(uc_path_cache_count(&c) == 2 * N + 2);
  /* refused parameters: UC_ERR_ARGUMENT and the env, whatever the kind */
  const double refused[3][UC_TASK_PATH_PARAMS] = {{2.0, 2.0, 0.0, 0.5, 8.0},
                                                  {2.0, 2.0, 1.0, NAN, 8.0},
                                                  {0.0, -1.0, 1.0, 0.0, 0.0}};
  for (int r = 0; r < 3; r++) {
    memcpy(q, circle, sizeof circle);
    lane_change(q + UC_TASK_PATH_STATE, 1);
    memcpy(q + 2 * UC_TASK_PATH_STATE, refused[r], sizeof refused[r]);
    bad = 99;
    CHECK(uc_path_cache_paths(&c, 3, q, paths, kmax, own, at, &bad) == UC_ERR_ARGUMENT &&
          bad == 2);
  }
  CHECK(uc_path_cache_count(&c) == 2 * N + 2);
  uc_path_cache_free(&c);
  CHECK(uc_path_cache_count(&c) == 0 && !c.ents && !c.slots);
}

int main(int argc, char** argv)
{
  filter = argc > 1 ? argv[1] : NULL;
  run("defaults", test_defaults);
  run("param_validation", test_param_validation);
  run("assembly_closes_loops", test_assembly_closes_loops);
  run("mass_matrix_symmetric_positive", test_mass_matrix_symmetric_positive);
  run("accelerations_satisfy_kkt", test_accelerations_satisfy_kkt);
  run("energy_conserved", test_energy_conserved);
  run("step_keeps_constraints", test_step_keeps_constraints);
  run("failures_leave_state", test_failures_leave_state);
  run("actuators", test_actuators);
  run("task_check_and_torques", test_task_check_and_torques);
  run("task_step", test_task_step);
  run("task_load", test_task_load);
  run("task_lanes_match_one_env", test_task_lanes_match_one_env);
  run("batch_assemble", test_batch_assemble);
  run("task_reset", test_task_reset);
  run("task_path", test_task_path);
  run("task_faces", test_task_faces);
  run("path_near", test_path_near);
  run("task_path_states", test_task_path_states);
  run("task_schedule", test_task_schedule);
  run("task_schedule_nan_isolated", test_task_schedule_nan_isolated);
  run("batch_step_then", test_batch_step_then);
  run("lane_groups", test_lane_groups);
  run("isa_dispatch", test_isa_dispatch);
  run("batch_lanes_are_single_envs", test_batch_lanes_are_single_envs);
  run("fused_step_is_the_plain_pipeline", test_fused_step_is_the_plain_pipeline);
  run("sincos", test_sincos);
  run("env_step", test_env_step);
  run("rollout", test_rollout);
  run("tables", test_tables);
  run("memory", test_memory);
  run("step_jacobians", test_step_jacobians);
  run("batch_step_jacobians", test_batch_step_jacobians);
  run("step_vjp", test_step_vjp);
  run("step_vjp_params", test_step_vjp_params);
  run("interrupt_differentiable", test_interrupt_differentiable);
  run("plan_solvers_agree", test_plan_solvers_agree);
  run("plan_converges", test_plan_converges);
  run("plan_bad_input", test_plan_bad_input);
  run("interrupt", test_interrupt);
  run("plan_interrupt_handoff", test_plan_interrupt_handoff);
  run("plan_stage_references", test_plan_stage_references);
  run("path_circle_closest", test_path_circle_closest);
  run("path_spline_ends", test_path_spline_ends);
  run("path_refusals", test_path_refusals);
  run("path_cache", test_path_cache);
  printf("%d checks, %d failed\n", checks, failures);
  return failures != 0;
}
