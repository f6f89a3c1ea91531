/* lanes/jacobian.inl -- the exact step Jacobians of UCL_W environments in lock
 * step, on lane.h's types (jacobian.c derives the method; docs/dynamics.md).
 *
 * Forward mode: the tangent X (22 x nd, nd = 10 + nu directions: the ten
 * independent states, then the torques) is seeded on the constraint
 * manifold, carried through each RKG stage by the exact derivative of the
 * constrained accelerations (the generated partials of
 * gen/jacobian_lanes_gen.h, then the stage's own elimination reused for
 * every direction) and put back on the manifold after each projection. The
 * state itself goes through lanes/step.inl's own eliminate and project, so the
 * end state has the bits of uc_step. The scalar Jacobian (uc_step_jacobians)
 * is this code at UCL_W = 1 and the batch runs it at 4 or 8 lanes: the same
 * IEEE operations in the same order, the same bits in every path.
 * Structure of arrays: a tangent row T[c] holds direction c of every lane.
 * Failures are masks as in lanes/step.inl: a lane's status keeps its first
 * failure, its results are written only when it is UC_OK, and nothing in a
 * lane reads another.
 *
 * Included once by each lanes_*.c right after lanes/step.inl, whose kernels
 * it uses: the step and its Jacobians are built for the same paths under
 * the same target. */

#include "gen/jacobian_lanes_gen.h"

enum { UCL_ND = UCI_ND };

/* the slot of each rolling speed's viscous friction (ucModel.friction[2 + i]),
 * -1 for gamma's, which has none */
static const signed char UCL_FN(FRICTION_SLOT)[UCL_NSPEED] = {
  UCI_SLOT(f_psi), UCI_SLOT(f_alpha), -1, UCI_SLOT(f_beta), UCI_SLOT(f_th1),
  UCI_SLOT(f_th2), UCI_SLOT(f_th3), UCI_SLOT(f_th4), UCI_SLOT(f_eta),
};

/* y += a x over the nd directions of a tangent row */
static inline void UCL_FN(row_axpy)(ucl_d* restrict y, ucl_d a, const ucl_d* restrict x, int nd)
{
  for (int c = 0; c < nd; c++) y[c] += a * x[c];
}

/* uci_manifold_tangent: the dependent rows of X at the consistent state x
 * from its other rows (the implicit function theorem on c(q) = 0 and
 * A(q) qd = 0) */
/* k0 >= 0: column c is also the direction of parameter slot k0 + c (the
 * forward Jacobian in the parameters: the loops move with e1..e4 and the
 * rolling rates with r_w); k0 < 0: no parameter moves */
static inline void UCL_FN(manifold_tangent)(const UCL_FN(model) * m, const ucl_d* x,
                                            ucl_d (*X)[UCL_ND], int nd, int k0, ucl_i* st)
{
  const ucl_d *q = x, *qd = x + UC_NQ;
  ucl_d sc[UC_NTRIG], J[UC_NLOOP * UC_NQ] = {0}, Dv[UC_NLOOP * UC_NQ] = {0};
  ucl_d Lp[8 * 4] = {0};
  UCL_FN(trig)(q, sc);
  UCL_FN(loop_jacobian)(m->p, sc, J);
  UCL_FN(loop_jacobian_dq)(m->p, sc, qd, Dv);
  if (k0 >= 0) UCL_FN(loop_param_partials)(sc, qd, Lp);
  ucl_d(*Xq)[UCL_ND] = X, (*Xv)[UCL_ND] = X + UC_NQ;
  for (int k = 0; k < 2; k++) {
    int a = k ? UC_TH3 : UC_TH1, b = k ? UC_TH4 : UC_TH2;
    const ucl_d *r0 = J + 2 * k * UC_NQ, *r1 = r0 + UC_NQ;
    ucl_d B[4];
    UCL_FN(block)(J, k, B);
    /* positions: B dth = -(dc/dpsi dpsi + dc/dbeta dbeta) */
    ucl_i bad = {0};
    for (int c = 0; c < nd; c++) {
      ucl_d dp = Xq[UC_PSI][c], db = Xq[UC_BETA][c], s[2];
      ucl_d y[2] = {-(r0[UC_PSI] * dp + r0[UC_BETA] * db), -(r1[UC_PSI] * dp + r1[UC_BETA] * db)};
      int e = k0 + c - UCI_P_E1;
      if (k0 >= 0 && e >= 0 && e < 4) {
        y[0] -= Lp[(2 * k) * 4 + e];
        y[1] -= Lp[(2 * k + 1) * 4 + e];
      }
      bad |= UCL_FN(solve2)(B, y, s);
      Xq[a][c] = s[0];
      Xq[b][c] = s[1];
    }
    UCL_FAIL(bad, UC_ERR_PROJECTION);
    /* rates: J dqd + d(J qd)/dq dq = 0 */
    for (int c = 0; c < nd; c++) {
      ucl_d y[2], s[2];
      for (int i = 0; i < 2; i++) {
        const ucl_d *row = J + (2 * k + i) * UC_NQ, *dv = Dv + (2 * k + i) * UC_NQ;
        ucl_d t = row[UC_PSI] * Xv[UC_PSI][c] + row[UC_BETA] * Xv[UC_BETA][c];
        for (int j = 0; j < UC_NQ; j++) t += dv[j] * Xq[j][c];
        int e = k0 + c - UCI_P_E1;
        if (k0 >= 0 && e >= 0 && e < 4) t += Lp[(4 + 2 * k + i) * 4 + e];
        y[i] = -t;
      }
      UCL_FN(solve2)(B, y, s);
      Xv[a][c] = s[0];
      Xv[b][c] = s[1];
    }
  }
  /* rolling: x0' = r psi' cos(alpha), y0' = r psi' sin(alpha) */
  ucl_d r = m->p[UCI_P_R_W], sa = sc[2], ca = sc[3], w = r * qd[UC_PSI];
  for (int c = 0; c < nd; c++) {
    ucl_d dpsid = Xv[UC_PSI][c], dal = Xq[UC_ALPHA][c];
    Xv[UC_X0][c] = r * ca * dpsid - w * sa * dal;
    Xv[UC_Y0][c] = r * sa * dpsid + w * ca * dal;
  }
  if (k0 >= 0 && UCI_P_R_W - k0 >= 0 && UCI_P_R_W - k0 < nd) {
    Xv[UC_X0][UCI_P_R_W - k0] += qd[UC_PSI] * ca;
    Xv[UC_Y0][UCI_P_R_W - k0] += qd[UC_PSI] * sa;
  }
  ucl_d acc = UCL_SPLAT(0.0);
  for (int i = 0; i < UC_NX; i++)
    for (int c = 0; c < nd; c++) acc += X[i][c] - X[i][c];
  UCL_FAIL(~UCL_TRUE(acc == 0), UC_ERR_NONFINITE);
}

/* one RKG stage's primal as both modes need it: the elimination (M9, the
 * loop blocks, the null-space basis, the Cholesky factor, u1), the packed
 * partials of (Phi, Psi) and the stage's rates psi', alpha' and force qa */
typedef struct {
  UCL_FN(elim) e;
  ucl_d D[UCL_KKT_NNZ];
  ucl_d qdpsi, qdal, qa;
} UCL_FN(stage);

/* what a stage's parameter derivatives read beyond its primal: its rates, its
 * loop multipliers and the factor of r_w in the rolling force, ca Q_x0 + sa Q_y0;
 * kept apart from the stage so that the state-only modes tape none of it */
typedef struct {
  ucl_d qd[UC_NQ], lam[UC_NLOOP], qr;
} UCL_FN(pstage);

/* a stage's primal: qdd (11) with lanes/step.inl's bits, and the stage's data
 * for its tangent (stage_tangent) and its adjoint (lanes/vjp.inl); ps (NULL:
 * not wanted) what the parameters' derivatives read */
UCL_INLINE void UCL_FN(stage_primal)(const UCL_FN(model) * m, const ucl_d* x, const ucl_d* Q,
                                        UCL_FN(stage) * t, ucl_d* qdd, ucl_i* st,
                                        UCL_FN(pstage) * ps)
{
  const ucl_d *q = x, *qd = x + UC_NQ;
  UCL_FN(elim)* e = &t->e;
  UCL_FN(eliminate)(m, q, qd, Q, e, qdd, st);
  /* the loop multipliers: B_k^T lam_k = the loop rows of M9 a + h9 - Q9 */
  ucl_d lam[UC_NLOOP];
  UCL_FN(loop_multipliers)(e, lam);
  UCL_FN(kkt_partials)(m->p, e->sc, qd, e->u1, lam, t->D);
  for (int i = 0; i < UCL_NSPEED; i++) t->D[UCL_FN(KKT_DIAG)[i]] += m->friction[i + 2];
  ucl_d r = m->p[UCI_P_R_W], sa = e->sc[2], ca = e->sc[3];
  t->qdpsi = qd[UC_PSI];
  t->qdal = qd[UC_ALPHA];
  t->qa = r * (-sa * Q[UC_X0] + ca * Q[UC_Y0]);
  if (ps) {
    for (int i = 0; i < UC_NQ; i++) ps->qd[i] = qd[i];
    for (int i = 0; i < UC_NLOOP; i++) ps->lam[i] = lam[i];
    ps->qr = ca * Q[UC_X0] + sa * Q[UC_Y0];
  }
}

/* the derivative of a stage's accelerations: dqdd (11 x nd) along the
 * directions dx (22 x nd) of its point and dQ (11 x UCL_ND, the same for
 * every lane) of Q, from the stage's primal t; with ps (not NULL), column c
 * is also the direction of parameter slot k0 + c */
static inline void UCL_FN(stage_tangent)(const UCL_FN(model) * m, const UCL_FN(stage) * t,
                                         const ucl_d (*dx)[UCL_ND], const double* dQ, int nd,
                                         ucl_d (*dqdd)[UCL_ND], ucl_i* st,
                                         const UCL_FN(pstage) * ps, int k0)
{
  enum { ND = UCL_ND, NS = UCL_NSPEED, NF = UCL_NF };
  const UCL_FN(elim)* e = &t->e;
  const ucl_d* D = t->D;
  /* differentiating M9 a + h9 = Q9 + Al^T lam, Al a = -bl along a direction
   * leaves the same constrained solve with the force dQ9 - dPhi and the loop
   * bias dPsi: G = (dPhi, dPsi) = D dx over D's non-zeros */
  ucl_d G[13][ND];
  for (int i = 0; i < 13; i++)
    for (int c = 0; c < nd; c++) G[i][c] = UCL_SPLAT(0.0);
  for (int k = 0; k < UCL_KKT_NNZ; k++) {
    int col = UCL_FN(KKT_NZ)[k][1];
    const ucl_d* src = dx[col < 9 ? 2 + col : UC_NQ + 2 + (col - 9)];
    UCL_FN(row_axpy)(G[UCL_FN(KKT_NZ)[k][0]], D[UCL_FN(KKT_NZ)[k][2]], src, nd);
  }
  if (ps) { /* the parameters' own part of (dPhi, dPsi), a unit direction each */
    ucl_d Dp[UCL_KKTP_NNZ];
    UCL_FN(kkt_param_partials)(m->p, e->sc, ps->qd, e->u1, ps->lam, Dp);
    for (int k = 0; k < UCL_KKTP_NNZ; k++) {
      int c = UCL_FN(KKTP_NZ)[k][1] - k0;
      if (c >= 0 && c < nd) G[UCL_FN(KKTP_NZ)[k][0]][c] += Dp[UCL_FN(KKTP_NZ)[k][2]];
    }
    for (int i = 0; i < NS; i++) {
      int c = UCL_FN(FRICTION_SLOT)[i] - k0;
      if (UCL_FN(FRICTION_SLOT)[i] >= 0 && c >= 0 && c < nd) G[i][c] += ps->qd[2 + i];
    }
  }
  ucl_d r = m->p[UCI_P_R_W], sa = e->sc[2], ca = e->sc[3];
  const ucl_d* dal = dx[UC_ALPHA];
  ucl_d qa = t->qa;
  ucl_d du[NS][ND], rhs[NS][ND];
  for (int i = 0; i < NS; i++)
    for (int c = 0; c < nd; c++) rhs[i][c] = dQ[(i + 2) * ND + c] - G[i][c];
  for (int c = 0; c < nd; c++) {
    rhs[0][c] += qa * dal[c];
    rhs[0][c] += r * (ca * dQ[UC_X0 * ND + c] + sa * dQ[UC_Y0 * ND + c]);
  }
  const int cr = ps ? UCI_P_R_W - k0 : -1; /* r_w's column, if it has one */
  if (cr >= 0 && cr < nd) rhs[0][cr] += ps->qr;
  /* the loops' dependent accelerations, B_k^-1 (-dPsi_k) */
  for (int k = 0; k < 2; k++) {
    const ucl_d* Bk = e->B[k];
    ucl_d inv = 1 / (Bk[0] * Bk[3] - Bk[1] * Bk[2]);
    for (int c = 0; c < nd; c++) {
      ucl_d y0 = -G[9 + 2 * k][c], y1 = -G[10 + 2 * k][c];
      du[4 + 2 * k][c] = (Bk[3] * y0 - Bk[1] * y1) * inv;
      du[5 + 2 * k][c] = (Bk[0] * y1 - Bk[2] * y0) * inv;
    }
  }
  for (int i = 0; i < NS; i++) {
    const ucl_d* Mi = e->M9 + i * NS;
    ucl_d m4 = Mi[4], m5 = Mi[5], m6 = Mi[6], m7 = Mi[7];
    for (int c = 0; c < nd; c++)
      rhs[i][c] -= m4 * du[4][c] + m5 * du[5][c] + m6 * du[6][c] + m7 * du[7][c];
  }
  /* f = G^T rhs, then the stage's Cholesky factor R = L L^T for every direction */
  ucl_d f[NF][ND];
  const ucl_d *gp = e->gp, *gb = e->gb;
  for (int c = 0; c < nd; c++) {
    f[0][c] = rhs[0][c] + gp[4] * rhs[4][c] + gp[5] * rhs[5][c] + gp[6] * rhs[6][c] +
              gp[7] * rhs[7][c];
    f[1][c] = rhs[1][c];
    f[2][c] = rhs[2][c];
    f[3][c] = rhs[3][c] + gb[4] * rhs[4][c] + gb[5] * rhs[5][c] + gb[6] * rhs[6][c] +
              gb[7] * rhs[7][c];
    f[4][c] = rhs[8][c];
  }
  const ucl_d* L = e->R;
  for (int i = 0; i < NF; i++) {
    ucl_d inv = 1 / L[i * NF + i];
    for (int k = 0; k < i; k++) UCL_FN(row_axpy)(f[i], -L[i * NF + k], f[k], nd);
    for (int c = 0; c < nd; c++) f[i][c] *= inv;
  }
  for (int i = NF - 1; i >= 0; i--) {
    ucl_d inv = 1 / L[i * NF + i];
    for (int k = i + 1; k < NF; k++) UCL_FN(row_axpy)(f[i], -L[k * NF + i], f[k], nd);
    for (int c = 0; c < nd; c++) f[i][c] *= inv;
  }
  /* du = G f: rows psi, beta and the loops through g_psi, g_beta */
  for (int c = 0; c < nd; c++) {
    du[0][c] = f[0][c];
    du[1][c] = f[1][c];
    du[2][c] = f[2][c];
    du[3][c] = f[3][c];
    du[8][c] = f[4][c];
  }
  for (int i = 4; i < 8; i++) {
    UCL_FN(row_axpy)(du[i], gp[i], f[0], nd);
    UCL_FN(row_axpy)(du[i], gb[i], f[3], nd);
  }
  for (int i = 0; i < NS; i++)
    for (int c = 0; c < nd; c++) dqdd[2 + i][c] = du[i][c];

  /* x0'' = r ca u0' - w sa, y0'' = r sa u0' + w ca, w = r psi' alpha' */
  const ucl_d *dpsid = dx[UC_NQ + UC_PSI], *dald = dx[UC_NQ + UC_ALPHA];
  ucl_d u0 = e->u1[0], w = r * t->qdpsi * t->qdal;
  ucl_d acc = UCL_SPLAT(0.0);
  for (int c = 0; c < nd; c++) {
    ucl_d dw = r * (dpsid[c] * t->qdal + t->qdpsi * dald[c]);
    dqdd[UC_X0][c] = r * ca * du[0][c] - r * sa * u0 * dal[c] - dw * sa - w * ca * dal[c];
    dqdd[UC_Y0][c] = r * sa * du[0][c] + r * ca * u0 * dal[c] + dw * ca - w * sa * dal[c];
  }
  if (cr >= 0 && cr < nd) { /* r_w's own part of x0'' and y0'' */
    ucl_d v = t->qdpsi * t->qdal;
    dqdd[UC_X0][cr] += ca * u0 - v * sa;
    dqdd[UC_Y0][cr] += sa * u0 + v * ca;
  }
  for (int i = 0; i < UC_NQ; i++)
    for (int c = 0; c < nd; c++) acc += dqdd[i][c] - dqdd[i][c];
  UCL_FAIL(~UCL_TRUE(acc == 0), UC_ERR_NONFINITE);
}

/* uci_accel_tangent: qdd (11) at x = (q, qd) with the bits of lanes/step.inl's
 * accel, and dqdd (11 x nd) along the directions dx (22 x nd) of x and dQ
 * (11 x UCL_ND) of Q */
static inline void UCL_FN(accel_tangent)(const UCL_FN(model) * m, const ucl_d* x, const ucl_d* Q,
                                         const ucl_d (*dx)[UCL_ND], const double* dQ, int nd,
                                         ucl_d* qdd, ucl_d (*dqdd)[UCL_ND], ucl_i* st)
{
  UCL_FN(stage) t;
  UCL_FN(stage_primal)(m, x, Q, &t, qdd, st, NULL);
  UCL_FN(stage_tangent)(m, &t, dx, dQ, nd, dqdd, st, NULL, 0);
}

/* stage s of an RKG step of x by h as both modes run it: its point y, its
 * rates into k[s] and its primal into t (and into ps, when not NULL) */
static inline void UCL_FN(rkg_stage)(const UCL_FN(model) * m, const ucl_d* x, ucl_d (*k)[UC_NX],
                                     int s, double h, const ucl_d* Q, ucl_d* y, UCL_FN(stage) * t,
                                     ucl_i* st, UCL_FN(pstage) * ps)
{
  UCL_FN(rkg_point)(x, k, s, h, y, 0, UC_NX);
  for (int i = 0; i < UC_NQ; i++) k[s][i] = y[UC_NQ + i];
  UCL_FN(stage_primal)(m, y, Q, t, k[s] + UC_NQ, st, ps);
}

/* lanes/step.inl's rkg with the tangent X riding along: each stage's
 * accelerations differentiated along the stage's tangent (k0 >= 0: column c
 * is also parameter slot k0 + c's direction, as in manifold_tangent) */
static inline void UCL_FN(rkg_tangent)(const UCL_FN(model) * m, ucl_d* x, const ucl_d* Q, double h,
                                       ucl_d (*X)[UCL_ND], const double* dQ, int nd, int k0,
                                       ucl_i* st)
{
  enum { KS = UC_NX * UCL_ND }; /* from one stage's tangent to the next's */
  ucl_d k[4][UC_NX], y[UC_NX];
  ucl_d K[4][UC_NX][UCL_ND], Y[UC_NX][UCL_ND];
  UCL_FN(stage) t;
  UCL_FN(pstage) ps;
  for (int s = 0; s < 4; s++) {
    UCL_FN(rkg_stage)(m, x, k, s, h, Q, y, &t, st, k0 >= 0 ? &ps : NULL);
    UCL_FN(rkg_point_rows)(X[0], K[0][0], KS, s, h, Y[0], UC_NX, nd, UCL_ND);
    for (int i = 0; i < UC_NQ; i++)
      for (int c = 0; c < nd; c++) K[s][i][c] = Y[UC_NQ + i][c];
    UCL_FN(stage_tangent)(m, &t, (const ucl_d(*)[UCL_ND])Y, dQ, nd, K[s] + UC_NQ, st,
                          k0 >= 0 ? &ps : NULL, k0);
  }
  UCL_FN(rkg_sum)(x, k, h);
  UCL_FN(rkg_sum_rows)(X[0], K[0][0], KS, h, UC_NX, nd, UCL_ND);
}

/* W envs' step and its Jacobians: env l's model ms[l], start state xs[l]
 * (22, consistent), forces Qs[l] (11) and the torques' generalized forces
 * dQ (11 x UCI_ND, column 10 + j for torque j < nu, the rest zero; shared by
 * all lanes); outputs per env in out[l] (jacobian.c: x_next, A, B and P,
 * x_next and P may be NULL), written only when status[l] comes back UC_OK.
 * dt > 0, substeps >= 1 and 1 <= nu <= 6 are the caller's to check.
 * Pointers may repeat (a group padded with copies of one env). */
void UCL_FN(jacobian_group)(const ucModel* const* ms, const double* const* xs,
                            const double* const* Qs, const double* dQ, int nu, double dt,
                            int substeps, const uciJacOut* out, int32_t* status)
{
  UCL_FN(model) m;
  ucl_d x[UC_NX], Q[UC_NQ], X[UC_NX][UCL_ND];
  const int nd = UC_NZ + nu;
  UCL_FN(load)(ms, xs, Qs, &m, x, Q);
  ucl_i stv = {0}, *st = &stv;
  UCL_FAIL(~UCL_FN(finite)(x, UC_NX) | ~UCL_FN(finite)(Q, UC_NQ), UC_ERR_NONFINITE);
  /* the seed: direction j < 10 along z_j on the manifold, the torques' zero in x */
  for (int i = 0; i < UC_NX; i++)
    for (int c = 0; c < nd; c++) X[i][c] = UCL_SPLAT(0.0);
  for (int j = 0; j < UC_NZ; j++) X[uci_z_row[j]][j] = UCL_SPLAT(1.0);
  UCL_FN(manifold_tangent)(&m, x, X, nd, -1, st);
  ucl_d th0[4];
  for (int i = 0; i < 4; i++) th0[i] = x[UC_TH1 + i];
  double h = dt / substeps;
  for (int s = 0; s < substeps; s++) {
    UCL_FN(rkg_tangent)(&m, x, Q, h, X, dQ, nd, -1, st);
    UCL_FN(settle)(&m, x, st);
    /* the projection holds psi, beta and moves the knees: its derivative is
     * the implicit function theorem's, the tangent put on the manifold */
    UCL_FN(manifold_tangent)(&m, x, X, nd, -1, st);
  }
  UCL_FN(turn_check)(th0, x, st);
  for (int l = 0; l < UCL_W; l++) {
    const uciJacOut* o = out + l;
    if (!UCL_FN(store_lane)(stv, l, status + l, x, o->x_next)) continue;
    for (int i = 0; i < UC_NZ; i++) {
      const ucl_d* row = X[uci_z_row[i]];
      for (int c = 0; c < UC_NZ; c++) o->A[i * UC_NZ + c] = UCL_LANE(row[c], l);
      for (int c = 0; c < nu; c++) o->B[i * nu + c] = UCL_LANE(row[UC_NZ + c], l);
    }
    if (o->P) /* rows x0, y0 */
      for (int i = 0; i < 2; i++)
        for (int c = 0; c < nd; c++) o->P[i * nd + c] = UCL_LANE(X[i][c], l);
  }
}

/* W envs' step and its Jacobian in the parameters, S = ds+/dp (UC_NS x
 * UC_NPARAM, row-major, into out[l].S; x_next as jacobian_group's): the
 * forward mode with one tangent column per slot, UCL_ND slots a pass (the
 * primal recomputed per pass, its bits the same each time). The start state
 * moves with p as the assembly from the 12-state moves it (the loops closed
 * again, the dependent rates completed), every substep's projection likewise;
 * a slot the dynamics never read keeps an exact zero column. Arguments as
 * jacobian_group's (no torque columns). */
void UCL_FN(param_jacobian_group)(const ucModel* const* ms, const double* const* xs,
                                  const double* const* Qs, const double* dQ, int nu, double dt,
                                  int substeps, const uciJacOut* out, int32_t* status)
{
  (void)nu, (void)dQ; /* the torques are held: no column of theirs */
  static const double dQ0[UC_NQ * UCL_ND];
  UCL_FN(model) m;
  ucl_d x0[UC_NX], x[UC_NX], Q[UC_NQ], X[UC_NX][UCL_ND];
  UCL_FN(load)(ms, xs, Qs, &m, x0, Q);
  ucl_i stv = {0}, *st = &stv;
  UCL_FAIL(~UCL_FN(finite)(x0, UC_NX) | ~UCL_FN(finite)(Q, UC_NQ), UC_ERR_NONFINITE);
  double h = dt / substeps;
  for (int k0 = 0; k0 < UC_NPARAM; k0 += UCL_ND) {
    const int nd = UC_NPARAM - k0 < UCL_ND ? UC_NPARAM - k0 : UCL_ND;
    for (int i = 0; i < UC_NX; i++) {
      x[i] = x0[i];
      for (int c = 0; c < UCL_ND; c++) X[i][c] = UCL_SPLAT(0.0);
    }
    UCL_FN(manifold_tangent)(&m, x, X, nd, k0, st);
    for (int s = 0; s < substeps; s++) {
      UCL_FN(rkg_tangent)(&m, x, Q, h, X, dQ0, nd, k0, st);
      UCL_FN(settle)(&m, x, st);
      UCL_FN(manifold_tangent)(&m, x, X, nd, k0, st);
    }
    UCL_FN(turn_check)(x0 + UC_TH1, x, st);
    for (int l = 0; l < UCL_W; l++) {
      const uciJacOut* o = out + l;
      if (!UCL_FN(store_lane)(stv, l, status + l, x, o->x_next)) continue;
      for (int c = 0; c < nd; c++) {
        o->S[0 * UC_NPARAM + k0 + c] = UCL_LANE(X[UC_X0][c], l);
        o->S[1 * UC_NPARAM + k0 + c] = UCL_LANE(X[UC_Y0][c], l);
        for (int i = 0; i < UC_NZ; i++)
          o->S[(2 + i) * UC_NPARAM + k0 + c] = UCL_LANE(X[uci_z_row[i]][c], l);
      }
    }
  }
}
