/* lanes/vjp.inl -- reverse mode: the exact vector-Jacobian product of one
 * control step of UCL_W environments in lock step, on lane.h's types
 * (vjp.c dispatches it; docs/gradients.md derives it).
 *
 * The step's tangent map (lanes/jacobian.inl) is a product of linear maps:
 * the seed on the constraint manifold (manifold_tangent at the start
 * state), per substep the RKG stages (accel_tangent of each stage) and the
 * projection (manifold_tangent at the projected state, the implicit
 * function theorem). Its transpose applied to one cotangent is those maps
 * transposed in the reverse order, each written here next to the forward
 * one it mirrors, line for line in reverse (MuJoCo's engine_derivative.c
 * habit): accel_adjoint is accel_tangent's transpose, manifold_adjoint
 * manifold_tangent's, rkg_adjoint rkg_tangent's. The generated partials are
 * the forward mode's own (gen/jacobian_lanes_gen.h: the 13x18 Jacobian of
 * (Phi, Psi), packed); only their product is transposed.
 *
 * The primal goes through lanes/step.inl's eliminate, rkg and project, so the
 * end state has the bits of uc_step. The reverse sweep needs each stage's
 * elimination: a substep is recomputed with its stages taped just before it
 * is reversed, from a checkpoint of the state at the start of each of at
 * most UCL_VJP_CKPT segments of substeps (one substep each when substeps <=
 * UCL_VJP_CKPT: the VJP then costs one forward pass more than the step when
 * substeps > 1, none more when substeps = 1).
 *
 * Failures are masks as in lanes/step.inl; nothing in a lane reads another.
 * Included once by each lanes_*.c after lanes/jacobian.inl. */

enum { UCL_VJP_CKPT = 16 };

/* accel_tangent transposed: bq (11) the cotangent of dqdd; adds the
 * cotangents of dx to bx (22) and of dQ to bQ (11), and with gpar (not NULL)
 * of the parameters to gpar (UC_NPARAM; ps the stage's pstage). The forward's
 * steps in reverse, each named by the forward line it undoes. Always inline,
 * as rkg_adjoint: vjp_group and vjp_params_group each get their own copy, so
 * the state's VJP tests no gpar (GCC otherwise keeps one shared copy, 0.5 %
 * more instructions for the state's VJP on AVX2). */
UCL_INLINE void UCL_FN(accel_adjoint)(const UCL_FN(model) * m, const UCL_FN(stage) * t,
                                      const ucl_d* bq, ucl_d* bx, ucl_d* bQ,
                                      const UCL_FN(pstage) * ps, ucl_d* gpar)
{
  enum { NU = UCL_NSPEED, NF = UCL_NF };
  const UCL_FN(elim)* e = &t->e;
  const ucl_d *gp = e->gp, *gb = e->gb, *L = e->R;
  ucl_d r = m->p[UCI_P_R_W], sa = e->sc[2], ca = e->sc[3], u0 = e->u1[0];
  ucl_d w = r * t->qdpsi * t->qdal;
  ucl_d bdu[NU], bf[NF], brhs[NU], bG[13];
  /* dqdd[2 + i] = du[i] */
  for (int i = 0; i < NU; i++) bdu[i] = bq[2 + i];
  /* dqdd[x0] = r ca du0 - r sa u0 dal - dw sa - w ca dal, dqdd[y0] likewise,
   * dw = r (dpsid qd_alpha + qd_psi dald) */
  ucl_d bx0 = bq[UC_X0], by0 = bq[UC_Y0];
  bdu[0] += r * ca * bx0 + r * sa * by0;
  ucl_d bdal = (-r * sa * u0 - w * ca) * bx0 + (r * ca * u0 - w * sa) * by0;
  ucl_d bdw = -sa * bx0 + ca * by0;
  bx[UC_NQ + UC_PSI] += r * t->qdal * bdw;
  bx[UC_NQ + UC_ALPHA] += r * t->qdpsi * bdw;
  /* du = G f: du[0..3] = f[0..3], du[8] = f[4], du[4..7] += gp f0 + gb f3 */
  bf[0] = bdu[0];
  bf[1] = bdu[1];
  bf[2] = bdu[2];
  bf[3] = bdu[3];
  bf[4] = bdu[8];
  for (int i = 4; i < 8; i++) {
    bf[0] += gp[i] * bdu[i];
    bf[3] += gb[i] * bdu[i];
  }
  /* f <- (L L^T)^-1 f is symmetric: its transpose is the same two solves */
  for (int i = 0; i < NF; i++) {
    ucl_d s = bf[i];
    for (int k = 0; k < i; k++) s -= L[i * NF + k] * bf[k];
    bf[i] = s * e->Rinv[i];
  }
  for (int i = NF - 1; i >= 0; i--) {
    ucl_d s = bf[i];
    for (int k = i + 1; k < NF; k++) s -= L[k * NF + i] * bf[k];
    bf[i] = s * e->Rinv[i];
  }
  /* f = G^T rhs */
  brhs[0] = bf[0];
  brhs[1] = bf[1];
  brhs[2] = bf[2];
  brhs[3] = bf[3];
  brhs[8] = bf[4];
  for (int i = 4; i < 8; i++) brhs[i] = gp[i] * bf[0] + gb[i] * bf[3];
  /* rhs[i] -= M9[i][4..7] du[4..7] */
  for (int j = 4; j < 8; j++) {
    ucl_d s = bdu[j];
    for (int i = 0; i < NU; i++) s -= e->M9[i * NU + j] * brhs[i];
    bdu[j] = s;
  }
  /* du[4 + 2k], du[5 + 2k] = B_k^-1 (-G[9 + 2k], -G[10 + 2k]): B_k^-T */
  for (int k = 0; k < 2; k++) {
    const ucl_d* Bk = e->B[k];
    ucl_d inv = 1 / (Bk[0] * Bk[3] - Bk[1] * Bk[2]);
    ucl_d b4 = bdu[4 + 2 * k], b5 = bdu[5 + 2 * k];
    bG[9 + 2 * k] = -((Bk[3] * b4 - Bk[2] * b5) * inv);
    bG[10 + 2 * k] = -((Bk[0] * b5 - Bk[1] * b4) * inv);
  }
  /* rhs = dQ9 - G[0..8], rhs[0] += qa dal + r (ca dQ[x0] + sa dQ[y0]) */
  for (int i = 0; i < NU; i++) {
    bQ[i + 2] += brhs[i];
    bG[i] = -brhs[i];
  }
  bdal += t->qa * brhs[0];
  bQ[UC_X0] += r * ca * brhs[0];
  bQ[UC_Y0] += r * sa * brhs[0];
  bx[UC_ALPHA] += bdal;
  /* G = D dx over D's non-zeros: the transposed product */
  for (int k = 0; k < UCL_KKT_NNZ; k++) {
    int col = UCL_FN(KKT_NZ)[k][1];
    int row = col < 9 ? 2 + col : UC_NQ + 2 + (col - 9);
    bx[row] += t->D[UCL_FN(KKT_NZ)[k][2]] * bG[UCL_FN(KKT_NZ)[k][0]];
  }
  if (gpar) {
    /* G's parameter part, (dPhi, dPsi)/dp dp: the generated reverse sweep of
     * bG . (Phi, Psi), not the packed forward partials (one pass for all the
     * slots; and the forward Jacobian's independent check) */
    UCL_FN(kkt_param_adjoint)(m->p, e->sc, ps->qd, e->u1, ps->lam, bG, gpar);
    for (int i = 0; i < NU; i++)
      if (UCL_FN(FRICTION_SLOT)[i] >= 0) gpar[UCL_FN(FRICTION_SLOT)[i]] += ps->qd[2 + i] * bG[i];
    /* r_w's own terms: Q9[0]'s r (ca Q_x0 + sa Q_y0), x0'' and y0''s r */
    ucl_d v = t->qdpsi * t->qdal;
    gpar[UCI_P_R_W] += ps->qr * brhs[0] + (ca * u0 - v * sa) * bx0 + (sa * u0 + v * ca) * by0;
  }
}

/* manifold_tangent transposed at the consistent state x: b (22) the
 * cotangent after it, rewritten to the cotangent before it (its dependent
 * rows, which manifold_tangent overwrites, come back zero); with gp (not
 * NULL) the parameters' cotangent added to it, the transpose of
 * manifold_tangent's parameter columns. Loops and rows in the reverse order
 * of the forward. */
static inline void UCL_FN(manifold_adjoint)(const UCL_FN(model) * m, const ucl_d* x, ucl_d* b,
                                            ucl_d* gp, ucl_i* st)
{
  const ucl_d *q = x, *qd = x + UC_NQ;
  ucl_d sc[UC_NTRIG], J[UC_NLOOP * UC_NQ] = {0}, Dv[UC_NLOOP * UC_NQ] = {0};
  ucl_d Lp[8 * 4] = {0};
  UCL_FN(trig)(q, sc);
  UCL_FN(loop_jacobian)(m->p, sc, J);
  UCL_FN(loop_jacobian_dq)(m->p, sc, qd, Dv);
  if (gp) UCL_FN(loop_param_partials)(sc, qd, Lp);
  ucl_d *bq = b, *bv = b + UC_NQ;
  /* rolling: x0' = r ca psi' - w sa alpha, y0' = r sa psi' + w ca alpha */
  ucl_d r = m->p[UCI_P_R_W], sa = sc[2], ca = sc[3], w = r * qd[UC_PSI];
  if (gp) gp[UCI_P_R_W] += qd[UC_PSI] * (ca * bv[UC_X0] + sa * bv[UC_Y0]);
  bv[UC_PSI] += r * ca * bv[UC_X0] + r * sa * bv[UC_Y0];
  bq[UC_ALPHA] += -w * sa * bv[UC_X0] + w * ca * bv[UC_Y0];
  bv[UC_X0] = bv[UC_Y0] = UCL_SPLAT(0.0);
  ucl_i bad = {0};
  for (int k = 1; k >= 0; k--) {
    int a = k ? UC_TH3 : UC_TH1, bb = k ? UC_TH4 : UC_TH2;
    const ucl_d *r0 = J + 2 * k * UC_NQ, *r1 = r0 + UC_NQ;
    ucl_d B[4], Bt[4], s[2], y[2];
    UCL_FN(block)(J, k, B);
    Bt[0] = B[0], Bt[1] = B[2], Bt[2] = B[1], Bt[3] = B[3];
    /* rates: B dqd_dep = -(J_psi dpsi' + J_beta dbeta' + d(J qd)/dq dq) */
    s[0] = bv[a], s[1] = bv[bb];
    bad |= UCL_FN(solve2)(Bt, s, y);
    bv[a] = bv[bb] = UCL_SPLAT(0.0);
    for (int i = 0; i < 2; i++) {
      const ucl_d *row = J + (2 * k + i) * UC_NQ, *dv = Dv + (2 * k + i) * UC_NQ;
      ucl_d t = -y[i];
      bv[UC_PSI] += row[UC_PSI] * t;
      bv[UC_BETA] += row[UC_BETA] * t;
      for (int j = 0; j < UC_NQ; j++) bq[j] += dv[j] * t;
      if (gp)
        for (int e = 0; e < 4; e++) gp[UCI_P_E1 + e] += Lp[(4 + 2 * k + i) * 4 + e] * t;
    }
    /* positions: B dth = -(dc/dpsi dpsi + dc/dbeta dbeta) */
    s[0] = bq[a], s[1] = bq[bb];
    UCL_FN(solve2)(Bt, s, y);
    bq[a] = bq[bb] = UCL_SPLAT(0.0);
    bq[UC_PSI] -= r0[UC_PSI] * y[0] + r1[UC_PSI] * y[1];
    bq[UC_BETA] -= r0[UC_BETA] * y[0] + r1[UC_BETA] * y[1];
    if (gp)
      for (int e = 0; e < 4; e++)
        gp[UCI_P_E1 + e] -= Lp[(2 * k) * 4 + e] * y[0] + Lp[(2 * k + 1) * 4 + e] * y[1];
  }
  UCL_FAIL(bad, UC_ERR_PROJECTION);
  UCL_FAIL(~UCL_FN(finite)(b, UC_NX), UC_ERR_NONFINITE);
}

/* rkg_tangent's primal with the stages taped: x advanced by one RKG step
 * (lanes/step.inl's rkg bits: the same operations on the same values) */
static inline void UCL_FN(rkg_tape)(const UCL_FN(model) * m, ucl_d* x, const ucl_d* Q, double h,
                                    UCL_FN(stage) * tape, UCL_FN(pstage) * ptape, ucl_i* st)
{
  ucl_d k[4][UC_NX], y[UC_NX];
  for (int s = 0; s < 4; s++)
    UCL_FN(rkg_stage)(m, x, k, s, h, Q, y, &tape[s], st, ptape ? &ptape[s] : NULL);
  UCL_FN(rkg_sum)(x, k, h);
}

/* rkg_tangent transposed: X' = X + h sum_s b_s K_s, K_s = (Y_s's rates,
 * accel_tangent(Y_s)), Y_s = X + sum_{j<s} h a_sj K_j; bx (22) the cotangent
 * of X', rewritten to X's; the forces' cotangent added to bQ (11) */
UCL_INLINE void UCL_FN(rkg_adjoint)(const UCL_FN(model) * m, const UCL_FN(stage) * tape,
                                    const UCL_FN(pstage) * ptape, double h, ucl_d* bx, ucl_d* bQ,
                                    ucl_d* gp)
{
  const double* b = UCL_FN(RKG_B);
  ucl_d bK[4][UC_NX], bY[UC_NX];
  for (int s = 0; s < 4; s++)
    for (int i = 0; i < UC_NX; i++) bK[s][i] = (h * b[s]) * bx[i];
  for (int s = 3; s >= 0; s--) {
    for (int i = 0; i < UC_NQ; i++) bY[i] = UCL_SPLAT(0.0);
    for (int i = 0; i < UC_NQ; i++) bY[UC_NQ + i] = bK[s][i];
    UCL_FN(accel_adjoint)(m, &tape[s], bK[s] + UC_NQ, bY, bQ, ptape ? &ptape[s] : NULL, gp);
    for (int i = 0; i < UC_NX; i++) bx[i] += bY[i];
    for (int j = 0; j < s; j++) {
      double a = h * UCL_FN(RKG_A)[s][j];
      if (a != 0)
        for (int i = 0; i < UC_NX; i++) bK[j][i] += a * bY[i];
    }
  }
}

/* W envs' step and its VJP (with wrt_p, also the parameters' cotangent into
 * out[l].gp): env l's model ms[l], consistent start state xs[l] (22), forces
 * Qs[l] (11), cotangent gs[l] (12: of x0, y0, z after the step); Qu (11 x 6,
 * row-major) the torques' generalized forces (shared); outputs out[l]
 * (vjp.c: x_next (may be NULL), gs (12), gu (nu), gp (UC_NPARAM)), written
 * only when status[l] comes back UC_OK. dt > 0, substeps >= 1 and
 * 1 <= nu <= 6 are the caller's to check. Pointers may repeat. */
UCL_INLINE void UCL_FN(vjp_lanes)(const ucModel* const* ms, const double* const* xs,
                                  const double* const* Qs, const double* const* gs,
                                  const double* Qu, int nu, double dt, int substeps,
                                  const uciVjpOut* out, int32_t* status, int wrt_p)
{
  UCL_FN(model) m;
  ucl_d x[UC_NX], Q[UC_NQ], b[UC_NX], bQ[UC_NQ], y[UC_NX], xn[UC_NX];
  ucl_d ck[UCL_VJP_CKPT][UC_NX];
  UCL_FN(stage) tape[4];
  UCL_FN(pstage) ptape[4];
  ucl_d gpv[UC_NPARAM];
  ucl_d* gp = wrt_p ? gpv : NULL;
  for (int i = 0; wrt_p && i < UC_NPARAM; i++) gpv[i] = UCL_SPLAT(0.0);
  UCL_FN(load)(ms, xs, Qs, &m, x, Q);
  ucl_i stv = {0}, *st = &stv;
  for (int i = 0; i < UC_NX; i++) b[i] = UCL_SPLAT(0.0);
  for (int i = 0; i < UC_NQ; i++) bQ[i] = UCL_SPLAT(0.0);
  for (int l = 0; l < UCL_W; l++) {
    UCL_LANE_SET(b[UC_X0], l, gs[l][0]);
    UCL_LANE_SET(b[UC_Y0], l, gs[l][1]);
    for (int i = 0; i < UC_NZ; i++) UCL_LANE_SET(b[uci_z_row[i]], l, gs[l][2 + i]);
  }
  UCL_FAIL(~UCL_FN(finite)(x, UC_NX) | ~UCL_FN(finite)(Q, UC_NQ) | ~UCL_FN(finite)(b, UC_NX),
           UC_ERR_NONFINITE);
  double h = dt / substeps;
  /* checkpoints: the state at the start of substep c * seg */
  int seg = (substeps + UCL_VJP_CKPT - 1) / UCL_VJP_CKPT;
  for (int i = 0; i < UC_NX; i++) ck[0][i] = y[i] = x[i];
  for (int s = 0; s + 1 < substeps; s++) {
    UCL_FN(substep)(&m, y, Q, h, st);
    if ((s + 1) % seg == 0)
      for (int i = 0; i < UC_NX; i++) ck[(s + 1) / seg][i] = y[i];
  }
  for (int s = substeps - 1; s >= 0; s--) {
    for (int i = 0; i < UC_NX; i++) y[i] = ck[s / seg][i];
    for (int r = s / seg * seg; r < s; r++) UCL_FN(substep)(&m, y, Q, h, st);
    UCL_FN(rkg_tape)(&m, y, Q, h, tape, wrt_p ? ptape : NULL, st);
    UCL_FN(settle)(&m, y, st);
    if (s == substeps - 1)
      for (int i = 0; i < UC_NX; i++) xn[i] = y[i];
    UCL_FN(manifold_adjoint)(&m, y, b, gp, st); /* the projection */
    UCL_FN(rkg_adjoint)(&m, tape, wrt_p ? ptape : NULL, h, b, bQ, gp);
  }
  UCL_FN(turn_check)(x + UC_TH1, xn, st);
  UCL_FN(manifold_adjoint)(&m, x, b, gp, st); /* the seed on the manifold */
  ucl_d gu[6] = {0}; /* nu >= 1, which GCC -O2 does not always see */
  for (int j = 0; j < nu; j++) {
    ucl_d s = UCL_SPLAT(0.0);
    for (int i = 0; i < UC_NQ; i++) s += Qu[i * 6 + j] * bQ[i];
    gu[j] = s;
  }
  UCL_FAIL(~UCL_FN(finite)(gu, nu), UC_ERR_NONFINITE);
  if (wrt_p) UCL_FAIL(~UCL_FN(finite)(gpv, UC_NPARAM), UC_ERR_NONFINITE);
  for (int l = 0; l < UCL_W; l++) {
    const uciVjpOut* o = out + l;
    if (!UCL_FN(store_lane)(stv, l, status + l, xn, o->x_next)) continue;
    o->gs[0] = UCL_LANE(b[UC_X0], l);
    o->gs[1] = UCL_LANE(b[UC_Y0], l);
    for (int i = 0; i < UC_NZ; i++) o->gs[2 + i] = UCL_LANE(b[uci_z_row[i]], l);
    for (int j = 0; j < nu; j++) o->gu[j] = UCL_LANE(gu[j], l);
    for (int k = 0; wrt_p && k < UC_NPARAM; k++) o->gp[k] = UCL_LANE(gpv[k], l);
  }
}

/* the state's VJP alone, and with the parameters' cotangent gp (UC_NPARAM,
 * out[l].gp): one sweep, its wrt_p a constant in each, so the state's keeps
 * its instructions */
void UCL_FN(vjp_group)(const ucModel* const* ms, const double* const* xs, const double* const* Qs,
                       const double* const* gs, const double* Qu, int nu, double dt,
                       int substeps, const uciVjpOut* out, int32_t* status)
{
  UCL_FN(vjp_lanes)(ms, xs, Qs, gs, Qu, nu, dt, substeps, out, status, 0);
}

void UCL_FN(vjp_params_group)(const ucModel* const* ms, const double* const* xs,
                              const double* const* Qs, const double* const* gs, const double* Qu,
                              int nu, double dt, int substeps, const uciVjpOut* out,
                              int32_t* status)
{
  UCL_FN(vjp_lanes)(ms, xs, Qs, gs, Qu, nu, dt, substeps, out, status, 1);
}
