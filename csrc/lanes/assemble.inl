/* lanes/assemble.inl -- the consistent 22-state of W envs from their free
 * coordinates, on lane.h's types: the one assembly of the core. At one lane
 * (constraint.c) it is uc_assemble and uc_full_state (Model.assemble,
 * Model.full_state, the task resets, the planner); the batch's
 * uc_batch_assemble and the differentiable step (diffstep.c) run it W envs
 * at a time on the batch's path (uciLanes.assemble, lanes_*.c).
 *
 * Each loop is closed on the knee-in-front branch by a circle-circle
 * intersection in the pitch plane, its thigh and shank angles read off by
 * atan2 (lane.h's: libm's bits, libm called only near a rounding tie) and
 * wrapped by an exact remainder(., 2 pi); then the dependent rates are
 * completed (lanes/step.inl's complete_velocity). The sines and cosines of psi
 * and beta are libm's, lane by lane (the same calls at every width). So
 * every path gives the bits of the scalar one, and those the core had when
 * it assembled one env at a time with libm (the recorded trajectories start
 * from them). Cost (vjp_cost, AVX-512): 80 ns per env against the step's
 * 370 ns, where the scalar assembly cost 310 ns; of the 80, libm's sincos
 * about 10 and atan2's tie cases about 9.
 *
 * Per-lane status as in the step: a non-finite input, a loop that cannot
 * close (UC_ERR_ASSEMBLY) or a singular velocity block fails its lane only.
 *
 * Included after lanes/step.inl (UCL_W, UCL_FN as there). */

/* sin and cos of libm, lane by lane */
static inline void UCL_FN(libm_sin_cos)(ucl_d x, ucl_d* s, ucl_d* c)
{
#if UCL_W == 1
  *s = sin(x);
  *c = cos(x);
#else
  for (int l = 0; l < UCL_W; l++) {
    (*s)[l] = sin(x[l]);
    (*c)[l] = cos(x[l]);
  }
#endif
}

/* remainder(x, 2 pi), the bits of libm's (IEEE's remainder is exact, so any
 * exact arithmetic gives them): n = the integer nearest x / (2 pi), ties to
 * even, and x - n 2 pi. For |x| < 3 pi, n is -1, 0 or 1, decided by |x| >
 * pi exactly (the tie at pi goes to 0), and x -+ 2 pi is exact by
 * Sterbenz's lemma (pi < |x| < 6 pi); a zero result keeps x's sign as
 * IEEE's does. Larger |x| (an angle beyond 3 pi: never from atan2 - beta
 * unless beta is) goes to libm lane by lane. */
static inline ucl_d UCL_FN(wrap)(ucl_d x)
{
  const double c = UC_TWO_PI, half = 0.5 * UC_TWO_PI, big = 1.5 * UC_TWO_PI;
  ucl_d ax = UCL_FABS(x);
  ucl_d r = UCL_SEL(UCL_TRUE(x > half), x - c, UCL_SEL(UCL_TRUE(x < -half), x + c, x));
  r = UCL_SEL(UCL_TRUE(r == 0), x * 0.0, r);
  ucl_i far = ~UCL_TRUE(ax < big); /* also NaN: remainder of NaN is NaN either way */
  if (UCL_ANY(far))
    for (int l = 0; l < UCL_W; l++)
      if (!(fabs(UCL_LANE(x, l)) < big)) UCL_LANE_SET(r, l, remainder(UCL_LANE(x, l), c));
  return r;
}

/* the knee of one loop by circle-circle intersection (x forward, z up): hip
 * (hx, hz), pedal (px, pz), thigh a = 2 e2, shank b = 2 e4, the knee in front;
 * the lanes where the circles do not cut */
static inline ucl_i UCL_FN(knee)(ucl_d hx, ucl_d hz, ucl_d px, ucl_d pz, ucl_d a, ucl_d b,
                                 ucl_d* kx, ucl_d* kz)
{
  ucl_d dx = px - hx, dz = pz - hz, d2 = dx * dx + dz * dz, d = UCL_SQRT(d2);
  ucl_i bad = ~(UCL_TRUE(d > UCL_FABS(a - b)) & UCL_TRUE(d < a + b));
  ucl_d l = (a * a - b * b + d2) / (2 * d); /* hip to the chord, along d */
  ucl_d h = UCL_SQRT(a * a - l * l);        /* half chord */
  ucl_d ux = dx / d, uz = dz / d;
  /* (-uz, ux) is d turned so that a downward d points forward (+x) */
  *kx = hx + l * ux - h * uz;
  *kz = hz + l * uz + h * ux;
  return bad;
}

/* q (11) with both loops closed at psi, beta, alpha, gamma, eta, x0, y0
 * (uc_assemble); a failing lane's q is unspecified */
static inline void UCL_FN(assemble_q)(const ucl_d* p, ucl_d psi, ucl_d beta, ucl_d alpha,
                                      ucl_d gamma, ucl_d eta, ucl_d x0, ucl_d y0, ucl_d* q,
                                      ucl_i* st)
{
  const ucl_d in[7] = {psi, beta, alpha, gamma, eta, x0, y0};
  UCL_FAIL(~UCL_FN(finite)(in, 7), UC_ERR_NONFINITE);
  /* plane coordinates relative to the wheel centre; the frames' Ry(t)
   * sends (a, 0, b) to (a cos t + b sin t, 0, -a sin t + b cos t) */
  const ucl_d e1 = p[UCI_P_E1], e2 = p[UCI_P_E2], e3 = p[UCI_P_E3], e4 = p[UCI_P_E4];
  ucl_d sb, cb, sp, cp;
  UCL_FN(libm_sin_cos)(beta, &sb, &cb);
  UCL_FN(libm_sin_cos)(psi, &sp, &cp);
  ucl_d hx = e1 * sb, hz = e1 * cb;
  ucl_d prx = e3 * cp, prz = -e3 * sp;
  q[UC_X0] = x0;
  q[UC_Y0] = y0;
  q[UC_PSI] = psi;
  q[UC_ALPHA] = alpha;
  q[UC_GAMMA] = gamma;
  q[UC_BETA] = beta;
  q[UC_ETA] = eta;
  /* both knees, then their four angles together (their atan2s overlap):
   * thigh: knee - hip = 2 e2 (cos(beta + th), -sin(beta + th));
   * shank: knee - pedal = 2 e4 (sin(psi + th), cos(psi + th)) */
  ucl_d ay[4], ax[4], th[4];
  for (int side = 0; side < 2; side++) {
    ucl_d px = side ? -prx : prx, pz = side ? -prz : prz, kx, kz;
    UCL_FAIL(UCL_FN(knee)(hx, hz, px, pz, 2 * e2, 2 * e4, &kx, &kz), UC_ERR_ASSEMBLY);
    ay[2 * side] = -(kz - hz);
    ax[2 * side] = kx - hx;
    ay[2 * side + 1] = kx - px;
    ax[2 * side + 1] = kz - pz;
  }
  UCL_FN(atan2_n)(4, ay, ax, th);
  q[UC_TH1] = UCL_FN(wrap)(th[0] - beta);
  q[UC_TH2] = UCL_FN(wrap)(th[1] - psi);
  q[UC_TH3] = UCL_FN(wrap)(th[2] - beta);
  q[UC_TH4] = UCL_FN(wrap)(th[3] - psi);
}

/* x (22) from the 12-state s = (x0, y0, z) (uc_full_state at x0 = y0 = 0):
 * the loops closed, the free rates z[5..9] placed, the dependent ones
 * completed; a failing lane's x is unspecified */
static inline void UCL_FN(full_state)(const UCL_FN(model) * m, const ucl_d* s, ucl_d* x,
                                      ucl_i* st)
{
  static const int FREE[UC_NFREE] = {UC_PSI, UC_ALPHA, UC_GAMMA, UC_BETA, UC_ETA};
  const ucl_d* z = s + 2;
  ucl_d zero = UCL_SPLAT(0.0), sc[UC_NTRIG];
  /* (x0, y0) enter last: the statuses of uc_full_state, then a non-finite
   * position as the step would report it */
  UCL_FN(assemble_q)(m->p, z[0], z[3], z[1], z[2], z[4], zero, zero, x, st);
  for (int i = 0; i < UC_NQ; i++) x[UC_NQ + i] = zero;
  for (int r = 0; r < UC_NFREE; r++) x[UC_NQ + FREE[r]] = z[5 + r];
  /* complete_velocity reads the trigonometry of psi, alpha, beta and the
   * legs (as in project) */
  UCL_FN(trig_range)(x, sc, 0, 2);
  UCL_FN(sincos)(x[UC_BETA], &sc[6], &sc[7]);
  UCL_FN(trig_range)(x, sc, 5, 9);
  UCL_FN(complete_velocity)(m, sc, x + UC_NQ, st);
  x[UC_X0] = s[0];
  x[UC_Y0] = s[1];
  UCL_FAIL(~UCL_FN(finite)(s, 2), UC_ERR_NONFINITE);
}

#ifndef UCL_STAGES_ONLY /* constraint.c takes the one-env functions only */
/* W envs' 22-states from their 12-states: env l's model ms[l], s ss[l] (12),
 * x into xs[l] (22; zeros where status[l] != UC_OK). Pointers may repeat (a
 * group padded with copies of one env). */
void UCL_FN(assemble_group)(const ucModel* const* ms, const double* const* ss, double* const* xs,
                            int32_t* status)
{
  UCL_FN(model) m;
  ucl_d s[UC_NS], x[UC_NX];
  ucl_i stv = {0}, *st = &stv;
  UCL_FN(load_model)(ms, &m); /* the step's load (the assembly reads the parameters only) */
  for (int l = 0; l < UCL_W; l++)
    for (int i = 0; i < UC_NS; i++) UCL_LANE_SET(s[i], l, ss[l][i]);
  UCL_FN(full_state)(&m, s, x, st);
  for (int l = 0; l < UCL_W; l++) {
    int32_t code = (int32_t)UCL_LANE(stv, l);
    status[l] = code;
    if (code == UC_OK)
      for (int i = 0; i < UC_NX; i++) xs[l][i] = UCL_LANE(x[i], l);
    else
      memset(xs[l], 0, sizeof(double) * UC_NX);
  }
}

/* assemble_group then step_group without the round trip of the 22-states
 * through memory, the model loaded once: the differentiable forward's group
 * (diffstep.c). A lane the assembly fails steps from zeros (its results
 * discarded: no garbage reaches a slow path) and keeps the assembly's code. */
void UCL_FN(diff_step_group)(const ucModel* const* ms, const double* const* ss,
                             const double* const* Qs, double dt, int substeps,
                             double* const* outs, int32_t* status)
{
  UCL_FN(model) m;
  ucl_d s[UC_NS], x[UC_NX], Q[UC_NQ];
  ucl_i stv = {0}, *st = &stv;
  UCL_FN(load_model)(ms, &m);
  for (int l = 0; l < UCL_W; l++) {
    for (int i = 0; i < UC_NS; i++) UCL_LANE_SET(s[i], l, ss[l][i]);
    for (int i = 0; i < UC_NQ; i++) UCL_LANE_SET(Q[i], l, Qs[l][i]);
  }
  UCL_FN(full_state)(&m, s, x, st);
  ucl_i ok = UCL_TRUE(stv == 0);
  for (int i = 0; i < UC_NX; i++) x[i] = UCL_SEL(ok, x[i], UCL_SPLAT(0.0));
  UCL_FN(advance)(&m, x, Q, dt, substeps, st);
  for (int l = 0; l < UCL_W; l++) {
    int32_t code = (int32_t)UCL_LANE(stv, l);
    status[l] = code;
    double* o = outs[l];
    if (code != UC_OK) {
      for (int r = 0; r < UC_NS; r++) o[r] = NAN;
      continue;
    }
    o[0] = UCL_LANE(x[UC_X0], l), o[1] = UCL_LANE(x[UC_Y0], l);
    for (int i = 0; i < UC_NZ; i++) o[2 + i] = UCL_LANE(x[uci_z_row[i]], l);
  }
}
#endif
