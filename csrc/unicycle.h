/* unicycle.h -- the one public header of the unicycle C core.
 *
 * Sheng & Yamafuji's robot unicycle (JSME Int. J. C, 1995): wheel, body, two
 * five-bar leg loops and a turntable, rolling without slip. docs/dynamics.md
 * states the coordinates and frames ("Coordinates and frames") and derives
 * the equations.
 *
 * Plain C11, no allocation after model setup, no globals: every function
 * takes a const ucModel* and caller-owned arrays, so threads may share a
 * model. Functions return a ucStatus; outputs are unspecified on failure.
 */
#ifndef UNICYCLE_H
#define UNICYCLE_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* sizes */
enum {
  UC_NQ = 11,      /* generalized coordinates (and velocities) */
  UC_NLOOP = 4,    /* loop-closure constraints c1..c4 */
  UC_NC = 6,       /* constraint rows: 4 loops, then x- and y-rolling */
  UC_NX = 22,      /* state vector: q then qd */
  UC_NFREE = 5,    /* velocity degrees of freedom: psi, alpha, gamma, beta, eta */
  UC_NZ = 10,      /* independent states: psi, alpha, gamma, beta, eta, then their rates */
  UC_NPARAM = 37   /* doubles in ucParams */
};

/* coordinate indices, the order used everywhere */
enum {
  UC_X0 = 0, UC_Y0, UC_PSI, UC_ALPHA, UC_GAMMA, UC_BETA,
  UC_TH1, UC_TH2, UC_TH3, UC_TH4, UC_ETA
};

typedef enum ucStatus {
  UC_OK = 0,
  UC_ERR_NONFINITE = 1,   /* a state, force or result is NaN or infinite */
  UC_ERR_SOLVE = 2,       /* the KKT system is not positive definite (singular M) */
  UC_ERR_PROJECTION = 3,  /* loop closure could not be restored after a step, or a thigh
                          * or shank turned by more than pi in it (the step diverged) */
  UC_ERR_FALL = 4,        /* |gamma| or |beta| passed the configured limit */
  UC_ERR_PARAM = 5,       /* parameters out of their physical range */
  UC_ERR_ASSEMBLY = 6,    /* a leg loop cannot close for the given psi, beta */
  UC_ERR_ARGUMENT = 7,    /* bad size, time step or count */
  UC_ERR_MEMORY = 8,      /* an allocation failed (uc_batch_init, uc_task_data_init) */
  UC_ERR_INTERRUPTED = 9  /* a long call stopped early by its ucInterrupt (Ctrl-C) */
} ucStatus;
enum { UC_NSTATUS = 10 };

/* A way to stop a long call early (Ctrl-C): uc_batch_step, uc_task_step,
 * uc_batch_step_jacobians, uc_batch_step_vjp, uc_batch_step_diff and
 * uc_batch_step_diff_vjp, and their _params forms (ucBatch.interrupt) and uc_plan_solve (ucPlan.interrupt)
 * call poll(ctx) from the calling thread between chunks of their work, at most
 * every UC_INTERRUPT_PERIOD_MS milliseconds (and while the caller waits for its
 * workers); a nonzero return stops every worker at its next chunk boundary and
 * the call returns UC_ERR_INTERRUPTED. The core knows nothing of what poll
 * checks (the Python binding: PyErr_CheckSignals). NULL: never interrupted. */
typedef struct ucInterrupt {
  int (*poll)(void* ctx);
  void* ctx;
} ucInterrupt;
enum { UC_INTERRUPT_PERIOD_MS = 10 };

/* the one status table: a short name ("ok", "nonfinite", ... "fell", ... "memory") and
 * what it means, for every ucStatus; NULL outside 0..UC_NSTATUS-1 */
const char* uc_status_name(int st);
const char* uc_status_meaning(int st);

/* physical parameters (Table 1 of the paper, SI); all doubles, in this order */
typedef struct ucParams {
  double m_w, m_b, m_1, m_2, m_t;          /* masses: wheel, body, links 1/3, links 2/4, turntable */
  double e1, e2, e3, e4, e5, e6, r_w, r_t; /* lengths (r_t is the turntable radius, drawing only) */
  double I_w[3], I_b[3], I_1[3], I_2[3], I_t[3]; /* principal inertias (x, y, z), body frames */
  double f_psi, f_alpha, f_beta, f_th1, f_th2, f_th3, f_th4, f_eta; /* viscous friction */
  double g;                                /* gravity along -z */
} ucParams;

/* the constant model: parameters and what is derived from them once */
typedef struct ucModel {
  ucParams p;
  double friction[UC_NQ]; /* viscous coefficient per coordinate (0 for x0, y0, gamma) */
  double rho0;            /* PATTERN 1 geometry angle, eq. (20) */
  int proj_iter;          /* Newton iterations allowed when restoring loop closure */
  double proj_tol;        /* loop residual accepted after projection, m */
} ucModel;

/* Table 1 of the paper (the parameters of Sheng & Yamafuji's robot, SI) */
ucParams uc_default_params(void);

/* the layout of ucParams as UC_NPARAM doubles: slot k's name ("m_w", ... "I_w[0]", ...
 * "g") and the range uc_params_check holds it to ("> 0", ">= 0" or "finite"); NULL
 * outside 0..UC_NPARAM-1 */
const char* uc_param_name(int k);
const char* uc_param_rule(int k);

/* The parameter checks: UC_ERR_PARAM for a value outside its slot's rule (*bad, if
 * not NULL, is the first such slot), UC_ERR_ASSEMBLY when a leg loop cannot close,
 * or closes only straight or folded, for some crank and pitch angle. */
ucStatus uc_params_check(const ucParams* p, int* bad);

/* uc_params_check, then fills m. */
ucStatus uc_model_init(ucModel* m, const ucParams* p);

/* ---- dynamics (dynamics.c) ---- */

/* M(q), full symmetric 11x11 row-major */
void uc_mass_matrix(const ucModel* m, const double* q, double* M);

/* h(q, qd): Coriolis, centrifugal, gravity and viscous friction (11) */
void uc_bias(const ucModel* m, const double* q, const double* qd, double* h);

/* both at once, sharing the work: what the integrator calls */
void uc_mass_bias(const ucModel* m, const double* q, const double* qd, double* M, double* h);

/* kinetic plus potential energy */
double uc_energy(const ucModel* m, const double* q, const double* qd);

/* ---- constraints (constraint.c) ---- */

/* loop residuals c1..c4 (4) */
void uc_loop_residual(const ucModel* m, const double* q, double* c);

/* constraint Jacobian A (6x11 row-major) and Adot qd (6) */
void uc_constraint_jacobian(const ucModel* m, const double* q, double* A);
void uc_constraint_bias(const ucModel* m, const double* q, const double* qd, double* b);

/* closes both loops on the knee-in-front branch; writes q (11), nothing on failure */
ucStatus uc_assemble(const ucModel* m, double psi, double beta, double alpha, double gamma,
                     double eta, double x0, double y0, double* q);

/* fills the dependent rates x0', y0', th1'..th4' of qd (11) from its
 * independent ones psi', alpha', gamma', beta', eta' so that A(q) qd = 0 */
ucStatus uc_complete_velocity(const ucModel* m, const double* q, double* qd);

/* the consistent 22-state x of the independent state z (UC_NZ: psi, alpha,
 * gamma, beta, eta, then their rates): the loops closed (uc_assemble, x0 = y0
 * = 0), the dependent rates completed (x zero on failure). The one builder of a state
 * from free coordinates: batch and task resets, the planner, unicycle.linearize. */
ucStatus uc_full_state(const ucModel* m, const double* z, double* x);

/* restores c(q) = 0 by Newton on th1..th4 and then A(q) qd = 0; x is the
 * 22-state, changed in place */
ucStatus uc_project(const ucModel* m, double* x);

/* ---- forward dynamics (solve.c) ---- */

/* solves M qdd + h = Q + A^T lam, A qdd = -Adot qd; lam (6) may be NULL */
ucStatus uc_accelerations(const ucModel* m, const double* q, const double* qd,
                          const double* Q, double* qdd, double* lam);

/* ---- integration (integrate.c) ---- */

/* time derivative of the 22-state under generalized force Q (11) */
ucStatus uc_derivative(const ucModel* m, const double* x, const double* Q, double* xdot);

/* advances x (22) by dt in `substeps` Runge-Kutta-Gill steps with Q held,
 * each followed by uc_project; x is left unchanged on failure */
ucStatus uc_step(const ucModel* m, double* x, const double* Q, double dt, int substeps);

/* ---- actuators (actuator.c) ---- */

typedef enum ucActuation {
  UC_ACT_PATTERN1 = 0, /* u = (tau_th1, tau_th3, tau_eta) */
  UC_ACT_PATTERN2 = 1, /* u = (tau_psi, tau_th2, tau_th4, tau_eta) */
  UC_ACT_ALL = 2       /* u = (tau_psi, tau_th1, tau_th2, tau_th3, tau_th4, tau_eta) */
} ucActuation;

/* number of motor torques of an actuation pattern, 0 if unknown */
int uc_actuation_size(ucActuation act);

/* generalized forces Q (11) from motor torques u; the wheel motor acts
 * between body and wheel: +tau_psi on psi, -tau_psi on beta */
void uc_actuate(ucActuation act, const double* u, double* Q);

/* ---- exact Jacobians (jacobian.c) ---- */


/* One control step z+ = F(z, u): torques u (uc_actuation_size(act)) held, uc_step(m, x, Q(u),
 * dt, substeps) from the consistent 22-state x. x_next (22, may be NULL) receives exactly what
 * uc_step would write (the same bits). A (10x10, row-major) = dz+/dz and B (10 x nu) = dz+/du,
 * the start state moved along the constraint manifold (dependent coordinates and rates follow
 * the loop closure and A(q) qd = 0, x0 and y0 held). P (2 x (10 + nu), may be NULL) =
 * d(x0+, y0+)/d(z, u) (d x0+/d x0 = d y0+/d y0 = 1 is implied, not stored). */
ucStatus uc_step_jacobians(const ucModel* m, ucActuation act, const double* x, const double* u,
                           double dt, int substeps, double* x_next, double* A, double* B,
                           double* P);

/* Reverse mode of the same step (vjp.c, lanes/vjp.inl; docs/gradients.md): with s = (x0, y0, z)
 * the 12-state, g (12) a cotangent of s+, writes gs (12) = (ds+/ds)^T g and gu (nu) =
 * (ds+/du)^T g, exactly ((A, B, P) of uc_step_jacobians transposed, without forming them;
 * ds+/d(x0, y0) = [I2; 0]). x is the consistent 22-state before the step; x_next (22, may be
 * NULL) receives uc_step's bits, on UC_OK only. A failure writes the rows every gradient
 * entry gives a failed env: gs and gu zero, NaN when g is not finite. */
enum { UC_NS = 12 }; /* the differentiable state: x0, y0, then z */
ucStatus uc_step_vjp(const ucModel* m, ucActuation act, const double* x, const double* u,
                     double dt, int substeps, const double* g, double* x_next, double* gs,
                     double* gu);

/* Gradients with respect to the UC_NPARAM parameter slots of m->p (docs/gradients.md,
 * "Parameter gradients"). The step is s+ = F(s, u, p) from the 12-state s: the start state
 * x is taken to move with p as the assembly from s moves it (th1..th4 closing the loops
 * c(q, p) = 0, the dependent rates completing A(q, p) qd = 0; s, the torques and the
 * other independent coordinates held), then every RKG stage (M9, h9, the loops, friction,
 * gravity, r_w's rolling rows) and every projection are differentiated in p. Exact, like
 * the state's: what the C computes, differentiated, not differences.
 * uc_step_vjp_params: uc_step_vjp, plus gp (UC_NPARAM, NULL: not wanted, uc_step_vjp's
 * work and bits exactly) = (ds+/dp)^T g; gs, gu, x_next are uc_step_vjp's bits. A failed
 * step writes gp like gs (zero, NaN for a non-finite g). Reverse mode, the generated
 * sweep of the stage residuals' parameter gradient (lanes/vjp.inl).
 * uc_step_param_jacobian: S (UC_NS x UC_NPARAM, row-major) = ds+/dp; x_next (22, may be
 * NULL) uc_step's bits. Forward mode, one tangent column per slot through the forward
 * Jacobian's stages (lanes/jacobian.inl), independent of the reverse mode's kernel; the
 * two agree to rounding (tests/test_param_gradients.py). A slot no equation reads (r_t)
 * gets exact zeros in both. */
ucStatus uc_step_vjp_params(const ucModel* m, ucActuation act, const double* x, const double* u,
                            double dt, int substeps, const double* g, double* x_next, double* gs,
                            double* gu, double* gp);
ucStatus uc_step_param_jacobian(const ucModel* m, ucActuation act, const double* x,
                                const double* u, double dt, int substeps, double* x_next,
                                double* S);

/* The constrained accelerations' Jacobians in the same coordinates: at the consistent 22-state
 * x under torques u, Az (5x10) = d(psi'', alpha'', gamma'', beta'', eta'')/dz and Bu (5 x nu)
 * = d(...)/du; qdd (11, may be NULL) = uc_accelerations' result. Exact (forward mode through
 * the generated partials and the elimination), what unicycle.linearize uses. */
ucStatus uc_acceleration_jacobians(const ucModel* m, ucActuation act, const double* x,
                                   const double* u, double* qdd, double* Az, double* Bu);

/* ---- the paper's controllers (control.c) ---- */

typedef enum ucControlKind {
  UC_CTRL_NONE = 0,     /* no torques */
  UC_CTRL_PATTERN1 = 1, /* eq. (20) hips + eq. (21) turntable; actuation PATTERN1 */
  UC_CTRL_PATTERN2 = 2, /* eqs. (22)-(23) wheel and ankles + eq. (21); actuation PATTERN2 */
  UC_CTRL_LINEAR = 3    /* u = u0 - K (x - xref), any actuation (LQR) */
} ucControlKind;

typedef struct ucController {
  ucControlKind kind;
  ucActuation actuation;  /* the pattern whose torques u are */
  double A, w;            /* drive A sin(2 pi w t): N m, Hz */
  double kp1, ki1;        /* pitch gains of eqs. (20), (23) */
  double kp2, ki2;        /* turntable gains of eq. (21) */
  double u0[6];           /* UC_CTRL_LINEAR: feed-forward torques */
  double K[6 * UC_NX];    /* UC_CTRL_LINEAR: gain, row-major (nu x 22) */
  double xref[UC_NX];     /* UC_CTRL_LINEAR: reference state */
} ucController;

/* the paper's gains (section 5) for PATTERN1/PATTERN2; zeros otherwise */
ucController uc_default_controller(ucControlKind kind);

/* 1 when eq. (20) drives link 1 (right thigh), 0 when it drives link 3 */
int uc_pattern1_right(const ucModel* m, double psi);

/* motor torques u (uc_actuation_size(c->actuation)) at time t, state x (22) */
ucStatus uc_control(const ucModel* m, const ucController* c, double t, const double* x,
                    double* u);

/* ---- one env step (step.c) ---- */

typedef struct ucSparse ucSparse; /* KLU workspace (solve_sparse.c) */

/* What an env step holds constant (like ucModel): the batch, the task kernel
 * and the rollout each make one and step every env through uc_env_step. */
typedef struct ucStepSpec {
  ucActuation actuation;      /* the pattern whose torques u are */
  double dt;                  /* step length, s */
  int substeps;               /* RKG substeps per step */
  double gamma_max, beta_max; /* |gamma| > gamma_max or |beta| > beta_max: UC_ERR_FALL, rad */
  ucSparse* sparse;           /* KLU workspaces (solve_sparse.c), NULL for the dense solve */
} ucStepSpec;

/* the fall test: |gamma| > gamma_max or |beta| > beta_max for the state x */
int uc_tilted(const double* x, double gamma_max, double beta_max);

/* One env step at time t: torques u (nu) from controller c at (t, x), or read
 * from u when c is NULL; generalized forces (uc_actuate); `substeps` RKG steps,
 * each projected, with worker w's KLU workspace or the dense solve; the fall
 * test. Returns UC_OK or UC_ERR_FALL with x stepped, else the failure with x
 * unchanged. The caller advances its own time. */
ucStatus uc_env_step(const ucModel* m, const ucStepSpec* s, const ucController* c, int w,
                     double t, double* x, double* u);

/* ---- a recorded closed-loop run (rollout.c) ---- */

/* what uc_rollout writes per step k (rows past the steps taken are untouched) */
typedef struct ucRecord {
  double* t;        /* (steps + 1): time of each state, (k0 + k) dt */
  double* x;        /* (steps + 1) x 22: the states, the start state first */
  double* u;        /* steps x nu: the torques held over each step (read when c is NULL) */
  double* residual; /* (steps + 1) x 2: max |c(q)| (m) and max |A(q) qd| */
  double* energy;   /* (steps + 1): uc_energy */
} ucRecord;

/* Up to `steps` env steps (uc_env_step, dense solve, torques from c, or from
 * r->u when c is NULL) from x0 (22) at time k0 dt, each state recorded, until
 * one fails or falls past `tilt` (on |gamma| or |beta|). *taken = steps taken
 * (a fall counts, a failure does not); returns the last step's status. */
ucStatus uc_rollout(const ucModel* m, const ucController* c, ucActuation act, const double* x0,
                    int64_t k0, double dt, int64_t steps, int substeps, double tilt, ucRecord* r,
                    int64_t* taken);

/* ---- paths on the ground (path.c, path_spline.c) ----
 * A constant curve parametrized by its arc length s (m) for a follower (the MPC, the
 * path task): built once (allocation only in uc_path_spline), then evaluated by pure,
 * reentrant functions that allocate nothing, so that threads and envs may share one.
 * A closed path (circle, figure-eight) repeats: s beyond its length is the next lap, the
 * heading gaining lap_turn per lap; an open one (a spline) continues straight along its
 * end tangents beyond both ends; a line is infinite. Headings are continuous along s. */
typedef enum ucPathKind {
  UC_PATH_LINE = 0,   /* through start at heading */
  UC_PATH_CIRCLE = 1, /* radius, direction +1 (left, centre (0, R)) or -1 */
  UC_PATH_EIGHT = 2,  /* the left lobe around (0, R), then the right one around (0, -R) */
  UC_PATH_SPLINE = 3  /* a clamped cubic spline of chord length through points */
} ucPathKind;

#define UC_PATH_MAX_RADIUS 1e6 /* m: the largest circle or figure-eight lobe */
#define UC_PATH_WINDOW 1.0     /* m: uc_path_closest's usual window around a hint */
enum {
  UC_PATH_MAX_POINTS = 100000,   /* spline points given (one more with the origin put first) */
  UC_PATH_MAX_TABLE = 200000,    /* arc-length table pieces (1 cm each, longer past 2 km) */
  UC_PATH_CLOSEST_SAMPLES = 20001 /* samples of one pass of a search over a whole lap */
};

/* A spline's arrays, one allocation (mem): k points and knots (chord lengths), the cubic
 * pieces a + b x + c x^2 + d x^3 of x and y (coef[(4 j + m) (k - 1) + i]: coordinate j,
 * power m, piece i), and the arc-length table at pieces + 1 spline parameters: u, s(u),
 * du/ds and the unwrapped tangent angle. uc_path_bytes is its size, 88 bytes a point and
 * 32 a piece: at most uc_path_bytes(UC_PATH_MAX_POINTS + 1, UC_PATH_MAX_TABLE) = 15.2 MB;
 * Path-v1's lane change (35 points, 62-65 m) has 6200-6500 pieces, 200-210 kB, built in
 * 1.2-1.8 ms (benchmarks/bench_paths.py). The other kinds own nothing. */
typedef struct ucPath {
  ucPathKind kind;
  int closed;             /* 1 for a circle and a figure-eight */
  double length;          /* of a lap, m (INFINITY for a line) */
  double lap_turn;        /* heading gained over one lap, rad (closed paths) */
  double heading, start[2]; /* a line's */
  double radius;          /* a circle's, a figure-eight's lobes' */
  int direction;          /* a circle's: +1 or -1 */
  size_t k, pieces;       /* a spline's points and table pieces (0 otherwise) */
  double *points, *knots, *coef, *tu, *ts, *tdudt, *th;
  void* mem;              /* what uc_path_free frees (NULL but for a spline) */
} ucPath;

/* The constructors: UC_OK with p filled, or p zeroed and UC_ERR_ARGUMENT for a non-finite
 * number, a radius outside (0, UC_PATH_MAX_RADIUS], a direction other than +-1, more than
 * UC_PATH_MAX_POINTS points, fewer than two (counting the origin put first), two
 * consecutive ones closer than 1e-6 m, or a table past UC_PATH_MAX_TABLE; UC_ERR_NONFINITE
 * when a spline of finite points still overflows (its length or coefficients, points near
 * 1e308); UC_ERR_MEMORY. *why (why may be NULL) names the argument and what was expected.
 * uc_path_spline: points (k x 2), the origin put first when through_origin and the first
 * point is more than 1e-9 m from it; the spline leaves it along start_heading with zero
 * curvature at the end; its arc length is Gauss-Legendre quadrature (5 nodes) on
 * min(length / 1 cm, max(UC_PATH_MAX_TABLE, 2 (k - 1))) pieces of u, inverted by cubic
 * Hermite interpolation of u(s) (slopes du/ds), so s is the arc length to O(h^4). */
ucStatus uc_path_line(ucPath* p, double heading, double x, double y, const char** why);
ucStatus uc_path_circle(ucPath* p, double radius, int direction, const char** why);
ucStatus uc_path_eight(ucPath* p, double radius, const char** why);
ucStatus uc_path_spline(ucPath* p, const double* points, size_t k, double start_heading,
                        int through_origin, const char** why);
void uc_path_free(ucPath* p); /* p may be zero-filled */
/* the bytes a spline of k points (the origin included) and that many pieces owns */
size_t uc_path_bytes(size_t k, size_t pieces);

/* At arc length s (finite): the point xy (2), the heading h (rad, continuous) and the
 * signed curvature kappa (1/m, > 0 turning left); any output may be NULL. */
void uc_path_eval(const ucPath* p, double s, double* xy, double* h, double* kappa);
/* the same at n arc lengths (outputs n x 2, n, n; any may be NULL); UC_ERR_NONFINITE
 * (*bad = the first one's index, if bad is not NULL; outputs unspecified) for a
 * non-finite s, or one whose point, heading or curvature is not finite (an arc length
 * past what the path's numbers hold: a circle's heading s / r overflowing) */
ucStatus uc_path_eval_n(const ucPath* p, size_t n, const double* s, double* xy, double* h,
                        double* kappa, size_t* bad);
/* the spline itself at parameter u (der 0, 1, 2: its value or derivative), xy (2);
 * UC_ERR_ARGUMENT for a path that is not a spline or der outside 0..2 */
ucStatus uc_path_spline_at(const ucPath* p, double u, int der, double* xy);
/* the same at n parameters u: out (2 x n) the x row, then the y row */
ucStatus uc_path_spline_at_n(const ucPath* p, size_t n, const double* u, int der, double* out);

/* The arc length *s of the path's point closest to xy (2): with s_hint (NULL: none), among
 * samples every 1 cm of [s_hint - window, s_hint + window] (an open path's span cut to
 * [-window, length + window]); without, over a whole lap, coarse to fine (passes of at most
 * UC_PATH_CLOSEST_SAMPLES, each +- 2 samples of the last's best) down to 1 cm; then 4 Newton
 * steps on (p(s) - xy) . t(s) = 0, kept where they end closer than the best sample (far
 * points, where the samples' distances all round alike, keep the sample). A line's is its
 * projection. *evaluated (may be NULL):
 * the path evaluations made, what bounds its cost. UC_ERR_ARGUMENT for a non-finite xy or
 * hint, a window not finite and > 0, or a span whose ends overflow. */
ucStatus uc_path_closest(const ucPath* p, const double* xy, const double* s_hint,
                         double window, double* s, int64_t* evaluated);
/* uc_path_closest, then out (3): s, the signed lateral error of xy (m, > 0 left of the
 * path) and the path's heading there */
ucStatus uc_path_errors(const ucPath* p, const double* xy, const double* s_hint,
                        double window, double* out, int64_t* evaluated);

/* uc_path_errors with s_hint's window, found by walking: from the sample nearest the hint
 * downhill along the same 1 cm samples to the first lowest one (a few evaluations for a
 * follower, whose closest point moves little between calls), then the same refinement:
 * the same bits as uc_path_errors wherever the squared distance is certainly convex over
 * the window, which kmax (a bound on |kappa| over the path) shows: kmax (d + r) < 0.9, d
 * the distance at the start sample and r its farthest span end; elsewhere (and for a line)
 * uc_path_errors itself. */
ucStatus uc_path_near(const ucPath* p, const double* xy, double s_hint, double window,
                      double kmax, double* out, int64_t* evaluated);

/* ---- the batch engine (batch.c) ---- */
/* The batch owns n states and steps them together. Each env has its own
 * model (or all share one), time and status; a failed env is frozen and
 * never touches another. Results do not depend on the thread count: each
 * env is stepped by the same code on its own data. */

typedef enum ucSolver {
  UC_SOLVER_DENSE = 0, /* elimination to the 5x5 reduced system per env (solve.c) */
  UC_SOLVER_KLU = 1    /* SuiteSparse KLU on the 17x17 KKT, one symbolic analysis (solve_sparse.c) */
} ucSolver;

enum { UC_BATCH_MAX_THREADS = 256 };

typedef struct ucPool ucPool;     /* persistent worker threads (pool.c) */

/* What a batch is made of, with documented defaults (uc_default_batch_def): set the
 * fields that differ and pass it to uc_batch_init, which copies what it needs. */
typedef struct ucBatchDef {
  size_t n;                   /* environments (>= 1); default 1 */
  const ucParams* params;     /* nparams parameter sets; default NULL: Table 1 for all */
  size_t nparams;             /* 1 (shared) or n (per env); default 1 */
  ucActuation actuation;      /* default UC_ACT_PATTERN2 */
  double dt;                  /* step length, s; default 1e-3 */
  int substeps;               /* RKG substeps per step; default 1 */
  double gamma_max, beta_max; /* tilt limits, rad: past either an env falls; default 1.0 */
  ucSolver solver;            /* default UC_SOLVER_DENSE */
  int threads;                /* worker threads, <= UC_BATCH_MAX_THREADS; default 0: the
                               * online CPU count */
} ucBatchDef;

ucBatchDef uc_default_batch_def(void);

typedef struct ucBatch {
  size_t n;             /* environments */
  size_t nmodels;       /* 1 (shared) or n (per-env parameters) */
  ucModel* models;      /* nmodels constant models */
  ucStepSpec spec;      /* what every env's step holds constant: actuation, dt, substeps,
                         * tilt limits (writable between steps), KLU workspaces (NULL: dense) */
  int nu;               /* torques per env: uc_actuation_size(spec.actuation) */
  ucSolver solver;
  int threads;          /* workers used by uc_batch_step (1..max_threads) */
  int max_threads;      /* workers the solver workspaces were made for */
  double* x;            /* states (n x 22): q then qd; written by step and reset */
  double* t;            /* time per env (n), s */
  int32_t* status;      /* ucStatus per env (n); nonzero = frozen */
  double* x_reset;      /* the states a reset mask puts envs back to (n x 22) */
  double* u_last;       /* the torques applied by the last step (n x nu) */
  const ucController* controller; /* NULL, or computes u when step gets none */
  ucPool* pool;         /* worker threads, made by the first threaded step */
  const ucInterrupt* interrupt; /* NULL, or polled by step, task step and Jacobians: an
                         * interrupted step leaves every block of uc_batch_stop_block
                         * envs (a worker's share cut in blocks) stepped whole or not
                         * at all, with its time, status and task outputs */
} ucBatch;
/* a step's interrupt block holds at most this many env-substeps' work (or one
 * lane group), so that a poll is never more than a few milliseconds of work
 * away, whatever the substeps */
enum { UC_BATCH_STOP_WORK = 256 };
/* the envs of a block of b's step: UC_BATCH_STOP_WORK / substeps (at least
 * 1) rounded up to a whole lane group of b's path (1 env on the KLU path) */
size_t uc_batch_stop_block(const ucBatch* b);

/* Allocates the batch def describes. On UC_ERR_PARAM / UC_ERR_ASSEMBLY *bad (if
 * not NULL) is the first offending parameter set's index. States start at, and
 * x_reset is, each env assembled upright at rest. UC_ERR_ARGUMENT for a def out
 * of range, UC_ERR_MEMORY when an allocation fails, UC_ERR_SOLVE when KLU cannot
 * set up the KKT. */
ucStatus uc_batch_init(ucBatch* b, const ucBatchDef* def, size_t* bad);

/* frees what uc_batch_init allocated; b may be zero-filled */
void uc_batch_free(ucBatch* b);

/* Steps every healthy env once by dt. u: torques (n x nu), or NULL to have
 * b->controller compute them (UC_ERR_ARGUMENT without one). reset: NULL or
 * n flags; an env whose flag is set is not stepped but set to its x_reset
 * row with time 0 and status 0. Envs with a nonzero status are skipped;
 * an env whose step fails keeps its state and gets the failure's status;
 * one that passes the tilt limit keeps the stepped state and gets
 * UC_ERR_FALL. u may be b->u_last itself (torques loaded in place, as
 * uc_task_load does). Returns UC_OK unless the arguments are bad, or
 * UC_ERR_INTERRUPTED when b->interrupt stopped it (see ucBatch.interrupt). */
ucStatus uc_batch_step(ucBatch* b, const double* u, const uint8_t* reset);

/* Resets k envs: idx (k indices, NULL for envs 0..k-1) to states x
 * (nx = k rows, or 1 row for all; NULL: each env assembled upright at
 * rest), time 0 and status 0. UC_ERR_ARGUMENT for an index >= n. */
ucStatus uc_batch_reset(ucBatch* b, const int64_t* idx, size_t k, const double* x, size_t nx);

/* The SIMD path the batch steps with, chosen once per process: "scalar",
 * "avx2" or "avx512" on x86-64, "scalar" or "neon" on aarch64 (the widest
 * this CPU has, or the one the environment variable UNICYCLE_ISA names if
 * this build and CPU have it; another name: a line on stderr and the
 * widest), and its lanes per group (1, 4, 8; neon 2). Every path gives the
 * same bits. */
const char* uc_isa(void);
int uc_isa_lanes(void);
int uc_isa_supported(const char* name); /* 1 if this build and CPU can run that path */

/* ---- RL tasks over a batch (task.c) ----
 * What an agent sees, earns and when its episode ends, computed in C next
 * to the batch step, so the single env and the vector env share one step.
 * The task is constant (like ucModel); ucTaskData is its per-env state. */

typedef enum ucTaskKind {
  UC_TASK_BALANCE = 0, /* stay upright */
  UC_TASK_RIDE = 1,    /* and track a commanded forward speed and heading */
  UC_TASK_RIDE_COMMANDS = 2, /* Ride whose command follows a schedule drawn at each reset */
  UC_TASK_PATH = 3 /* Ride along a path drawn at each reset (task_path.c) */
} ucTaskKind;

enum {
  UC_TASK_NOBS_BALANCE = 10, /* gamma beta gamma' beta' alpha' psi' eta eta' sin(psi) cos(psi) */
  UC_TASK_NOBS_RIDE = 13,    /* the same, then v_cmd, v_err, heading_err */
  UC_TASK_NOBS_PATH = 17,    /* Ride's (heading along the path), lateral error, 3 curvatures */
  UC_TASK_MAX_OBS = 17,
  UC_TASK_PATH_PARAMS = 5,   /* per env: kind (0 circle, 1 eight, 2 lane change; -1 none yet),
                              * radius, side (+-1), lane shift (signed), lane change length */
  UC_TASK_NCMD = 2,          /* command per env: v_cmd (m/s), alpha_cmd (rad) */
  UC_TASK_SEGMENTS = 30,     /* RideCommands: command segments per episode */
  UC_TASK_SCHEDULE = 4 * UC_TASK_SEGMENTS /* per env: start times, speeds, headings, ramps */
};

/* RideCommands' bound on a segment's length (s): 29 of them sum to a finite time */
#define UC_TASK_MAX_SEGMENT 1e6

typedef struct ucTask {
  ucTaskKind kind;
  int nobs;                  /* UC_TASK_NOBS_BALANCE or UC_TASK_NOBS_RIDE */
  int normalized;            /* actions are fractions of `limit`, clipped to [-1, 1] */
  double limit[6];           /* torque limit per actuator, N m; actions are clipped to it */
  double obs_high[UC_TASK_MAX_OBS]; /* observations are clipped to [-obs_high, obs_high] */
  double fall_roll, fall_pitch;     /* a fall: |gamma| > fall_roll or |beta| > fall_pitch, rad */
  double effort_weight;      /* reward lost per unit of mean squared torque fraction */
  double speed_scale, heading_scale; /* Ride: where the tracking penalties saturate, m/s, rad */
  int64_t max_steps;         /* truncated after this many steps since reset; 0: never */
  /* the reset distribution (uc_task_reset) */
  double init_noise;         /* beta, gamma, alpha uniform in [-init_noise, init_noise), rad */
  double init_rate_noise;    /* the five free rates uniform in +-init_rate_noise, rad/s */
  int random_crank;          /* psi uniform in [0, 2 pi), else 0 */
  double command_range[4];   /* Ride: v_cmd uniform in [c0, c1) m/s, alpha_cmd in [c2, c3) rad */
  /* RideCommands' schedule (uc_task_reset draws it, uc_task_step follows it) */
  double segment[2];         /* segment lengths uniform in [lo, hi) s */
  double ramp[2];            /* ramp durations uniform in [lo, hi) s */
  double ramp_probability;   /* a new speed is ramped to with this probability, else stepped */
  /* the path task's (task_path.c) */
  double radius_range[2];    /* circle and figure-eight radii uniform in [lo, hi) m */
  double lane_shift[2];      /* the lane change's shift uniform in [lo, hi) m, either side */
  double off_path;           /* the episode ends past this lateral error, m */
  double cross_track_weight; /* reward lost at a lateral error of off_path and beyond */
  double preview[2];         /* the curvatures observed this far ahead, m */
} ucTask;

/* a source of uniform doubles in [0, 1): next(state) (NumPy's bitgen_t
 * next_double and its state fit, so draws continue a numpy Generator), and of raw
 * 32-bit draws next32 (bitgen_t's next_uint32; the path task's kind, may be NULL for
 * the other tasks) */
typedef struct ucUniform {
  double (*next)(void* state);
  void* state;
  uint32_t (*next32)(void* state);
} ucUniform;

typedef struct ucTaskData {
  size_t n;
  double* command; /* n x UC_TASK_NCMD */
  int64_t* steps;  /* steps since the env's reset */
  double* schedule; /* RideCommands: n x UC_TASK_SCHEDULE (times, speeds, headings, ramps of
                     * UC_TASK_SEGMENTS each); NULL for the other kinds */
  /* the path task's (NULL for the other kinds): each env's path (a line along +x until
   * its first reset), its parameters (n x UC_TASK_PATH_PARAMS), the arc length of the
   * closest point and the signed lateral error there (m); arc, lateral and kmax live in
 * path_params' allocation, after its rows */
  ucPath* paths;
  double *path_params, *arc, *lateral;
  double* kmax; /* a bound on each path's |curvature| (uc_path_near's) */
} ucTaskData;    /* the torques live in the batch's u_last, stored once */

/* UC_ERR_ARGUMENT unless t is consistent for nu torques: kind and nobs,
 * finite limits > 0, obs_high > 0, fall limits in (0, pi/2), a finite
 * effort_weight >= 0, finite scales > 0, max_steps >= 0; RideCommands also
 * 0 < segment lo <= hi <= UC_TASK_MAX_SEGMENT, 0 <= ramp lo <= hi finite,
 * ramp_probability in [0, 1], command ranges lo <= hi */
ucStatus uc_task_check(const ucTask* t, int nu);
/* The options a Task(...) leaves out (docs/api.md): effort_weight 0.05, speed_scale 2,
 * heading_scale 1, segment (2, 4) s, ramp (1, 3) s, ramp_probability 0.5, radius_range
 * (1.5, 3) m, lane_shift (0.5, 1) m, off_path 1 m, cross_track_weight 0.25, preview (0.5, 1)
 * m; of kind `kind` with its nobs; the rest 0 */
ucTask uc_task_default(ucTaskKind kind);
/* the observation size of a kind (UC_TASK_NOBS_*), 0 for a kind that is none of the four */
int uc_task_nobs(ucTaskKind kind);
/* the noise one observation adds (n x this in uc_task_step and uc_task_observe_all): nobs,
 * the path task's first UC_TASK_NOBS_RIDE (its four of the path carry none) */
int uc_task_noise_size(const ucTask* t);
/* The per-env state of task t (its kind: RideCommands holds a schedule) for n envs:
 * UC_ERR_ARGUMENT for n = 0 or nu outside 1..6, UC_ERR_MEMORY when allocation fails */
ucStatus uc_task_data_init(ucTaskData* d, const ucTask* t, size_t n, int nu);
void uc_task_data_free(ucTaskData* d);

/* One env: torques u (nu) from an action (UC_ERR_NONFINITE for NaN/inf);
 * the observation with noise (nobs, may be NULL) added, then clipped; the
 * reward of state x under torques u; a fall (a nonzero status counts). */
ucStatus uc_task_torques(const ucTask* t, int nu, const double* action, double* u);
void uc_task_observe(const ucTask* t, const ucModel* m, const double* x, const double* command,
                     const double* noise, float* obs);
double uc_task_reward(const ucTask* t, const ucModel* m, const double* x, const double* u,
                      int nu, const double* command);
int uc_task_fallen(const ucTask* t, const double* x, int32_t status);

/* every env: observations (n x nobs, noise may be NULL), rewards under
 * torques u (n x nu), fall flags (n) */
void uc_task_observe_all(const ucTask* t, const ucBatch* b, const ucTaskData* d,
                         const double* noise, float* obs);
void uc_task_reward_all(const ucTask* t, const ucBatch* b, const ucTaskData* d, const double* u,
                        double* reward);
void uc_task_fallen_all(const ucTask* t, const ucBatch* b, uint8_t* fallen);

/* The actions of every env (n x nu), checked once and clipped into the torques
 * the next step holds (b->u_last, the one copy): UC_ERR_NONFINITE (*bad = the
 * first non-finite element's flat index, if bad is not NULL) changes nothing. */
ucStatus uc_task_load(const ucTask* t, ucBatch* b, const double* actions, size_t* bad);
/* the same of float32 actions (a policy's), widened exactly: the torques of
 * uc_task_load of the actions cast to float64, without the cast */
ucStatus uc_task_load_f32(const ucTask* t, ucBatch* b, const float* actions, size_t* bad);

/* One control step of every env: uc_task_load(actions) (actions NULL: the
 * torques loaded before), one uc_batch_step with the reset flags, then per env
 * obs (n x nobs), reward, terminated (a fall: a nonzero status, the step's tilt
 * test run with the task's limits, which this sets as the batch's gamma_max,
 * beta_max) and truncated (max_steps). An env
 * whose reset flag is set returns its reset observation, reward 0 and neither
 * flag. RideCommands: before the step, each env not being reset takes the command of
 * its schedule at the step's end, (steps + 1) dt (uc_task_command_at); a reset env
 * keeps its drawn one (a function of steps alone: an interrupted step's envs left
 * unstepped get the same command again from the next step). Nothing is stepped when an action is not finite: UC_ERR_NONFINITE, the
 * only status besides UC_ERR_ARGUMENT and UC_ERR_INTERRUPTED (b->interrupt: whole
 * blocks of envs stepped and finished, the others untouched). */
ucStatus uc_task_step(const ucTask* t, ucBatch* b, ucTaskData* d, const double* actions,
                      const uint8_t* reset, const double* noise, float* obs, double* reward,
                      uint8_t* terminated, uint8_t* truncated);

/* A fresh initial state of env i drawn from g, in this order (the numbers
 * and bits of NumPy's Generator.random for the same stream): beta, gamma,
 * alpha = init_noise (-1 + 2 u); the five free rates (psi, alpha, gamma,
 * beta, eta) = init_rate_noise (-1 + 2 u); psi = 2 pi u with random_crank
 * (else 0); Ride's command (c0 + (c1 - c0) u, c2 + (c3 - c2) u, written to
 * d->command); RideCommands' schedule right after it, for the UC_TASK_SEGMENTS - 1 =
 * 29 segments after the first (which is the command): their lengths in segment,
 * speeds in command_range[0..1], headings in command_range[2..3], u < ramp_probability
 * (ramped or stepped), ramp durations in ramp (drawn for all 29; 0 where stepped), 29
 * draws each in that order, each a + (b - a) u; start times 0 and the running sums of
 * the lengths. The loops closed at those coordinates (x0 = y0 = eta = 0), the
 * dependent rates completed (uc_batch_assemble's). Written to the env's
 * reset state (next_step: what the next step's reset flag puts back) or as
 * its state now (time 0, status UC_OK when finite, steps 0). UC_ERR_ARGUMENT
 * for i >= n, else UC_OK or the assembly's failure (nothing written but
 * the command). */
ucStatus uc_task_reset(const ucTask* t, ucBatch* b, ucTaskData* d, size_t i, ucUniform g,
                       int next_step);

/* The command (v_cmd, alpha_cmd) of one env's schedule (UC_TASK_SCHEDULE, as
 * uc_task_reset draws it) at time t >= 0: segment j the last whose start time is
 * <= t; its heading; its speed, or with a ramp r > 0 the previous segment's speed
 * p + (s - p) min(1, (t - t_j) / r) */
void uc_task_command_at(const double* schedule, double t, double* command);

/* The path task (UC_TASK_PATH, task_path.c). uc_task_reset draws, after Ride's command
 * (which it then replaces), env i's path from g in NumPy's order and bits: its kind as
 * Generator.integers(3) (Lemire's bounded draw on next32; a 65th rejection in a row, which
 * only a broken source makes, is kept), a radius in radius_range, a side
 * (u < 0.5: +1, left), for the lane change (kind 2) a shift side * lane_shift-uniform and a
 * length 2 + 2 u; then a speed in command_range[0..1]. The command is (speed, 0), arc and
 * lateral 0, and the path is built (a lane change's spline: one allocation, 200-230 kB for
 * lane shifts up to the task's 10 m, 6200-7100 table pieces, freed and made again at each
 * reset that draws one: an env holds one, two while a reset replaces it; a circle or a
 * figure-eight owns nothing).
 * uc_task_step, after the batch step, for each env: Ride's reward under the command it
 * stepped with; the closest point within UC_PATH_WINDOW of arc of the last (of 0 for an env
 * being reset; uc_path_near with the bound on the path's curvature kept in kmax:
 * uc_path_errors' bits in a few evaluations); the command's heading set to the path's
 * heading there; the observation Ride's with that command (noise, n x UC_TASK_NOBS_RIDE, on
 * those 13), then the lateral error and the curvatures at the closest point and preview[0],
 * preview[1] ahead, each clipped to obs_high; the reward less cross_track_weight min(1,
 * |lateral| / off_path) and terminated also when |lateral| > off_path (neither for an env
 * being reset). A closest point that cannot be found (a non-finite position) leaves arc and
 * the heading and makes lateral NaN.
 * uc_task_set_path gives env i the path of params (UC_TASK_PATH_PARAMS, as path_params holds
 * them; a restore): UC_ERR_ARGUMENT for parameters no draw makes (the kind, a radius outside
 * (0, UC_PATH_MAX_RADIUS], a side not +-1, a non-finite shift or length, a shift and length
 * both within 1e-6 m of 0, which puts two of the lane change's points on one) and UC_ERR_MEMORY
 * leave the env's path as it was. */
ucStatus uc_task_set_path(const ucTask* t, ucTaskData* d, size_t i, const double* params);
/* every env's path from its row of params (n x UC_TASK_PATH_PARAMS), in order: the first
 * refusal of uc_task_set_path returned (*bad = its row; it and the rows after it left as
 * they were); UC_ERR_ARGUMENT (*bad = 0) when t is not the path task */
ucStatus uc_task_set_paths(const ucTask* t, ucTaskData* d, const double* params, size_t* bad);

/* ---- the task of n differentiable states, without a batch (task_states.c) ----
 * The envs' states are s (n x UC_NS), their parameters params (n x UC_NPARAM): what the
 * functional faces (unicycle.jax's env) compute, env by env with the one-env entries above
 * (the legs' angles, which the task does not read, taken as zero). */
enum { UC_TASK_VECTOR = 26 };
/* The task of its UC_TASK_VECTOR numbers (unicycle/jax_env.py's task_attr): kind (0
 * balance, 1 ride, 2 ride_commands, 3 path), normalized, limit (6), obs_high (13), fall_roll,
 * fall_pitch, effort_weight, speed_scale, heading_scale; UC_ERR_ARGUMENT for another kind or
 * one uc_task_check refuses for nu torques. The other options are uc_task_default's: Path's
 * until uc_task_path_options sets them; RideCommands' schedule options stand in unread (its
 * observation and reward are Ride's; uc_task_schedules_of takes the env's). */
ucStatus uc_task_from_vector(ucTask* t, const double* v, int nu);
enum { UC_TASK_SCHEDULE_OPTIONS = 9, UC_TASK_SCHEDULE_DRAWS = 5 * (UC_TASK_SEGMENTS - 1) };
/* RideCommands' schedules of n envs (n x UC_TASK_SCHEDULE), uc_task_reset's draw of each from
 * the env's first command (n x UC_TASK_NCMD) and its UC_TASK_SCHEDULE_DRAWS uniforms in [0, 1)
 * (n x that; in uc_task_reset's order: the 29 lengths, speeds, headings, ramp flags, ramps).
 * `options`: the UC_TASK_SCHEDULE_OPTIONS numbers command_range (4), segment (2), ramp (2),
 * ramp_probability; UC_ERR_ARGUMENT (nothing written) for ones uc_task_check refuses. An env
 * with a draw outside [0, 1) gets a schedule of NaN. */
ucStatus uc_task_schedules_of(const double* options, size_t n, const double* first,
                              const double* draws, double* schedule);
/* n envs' commands (n x UC_TASK_NCMD) at their times (n): uc_task_command_at of each */
void uc_task_commands_at(size_t n, const double* schedule, const double* time, double* command);
/* per env: the observation without noise (obs n x nobs), the reward under torques u
 * (n x nu) and the command (n x UC_TASK_NCMD), the fall (a nonzero status counts) */
void uc_task_states(const ucTask* t, size_t n, const double* s, const double* u, int nu,
                    const double* command, const double* params, const int32_t* status,
                    float* obs, double* reward, int32_t* fallen);
/* per env: uc_task_vjp's cotangents of the state (gs, n x UC_NS) and torques (gu, n x nu)
 * for g_obs (n x nobs) and g_reward (n) */
void uc_task_states_vjp(const ucTask* t, size_t n, const double* s, const double* u, int nu,
                        const double* command, const double* params, const float* g_obs,
                        const double* g_reward, double* gs, double* gu);
/* per env: uc_task_torques of its action (n x nu), a row of NaN for an action that is not
 * finite (its step then fails alone); and uc_task_torques_vjp of each row */
void uc_task_torques_n(const ucTask* t, size_t n, int nu, const double* action, double* u);
void uc_task_torques_vjp_n(const ucTask* t, size_t n, int nu, const double* action,
                           const double* gu, double* ga);

/* ---- the path task of n differentiable states (task_path_states.c, task_path_grad.c) ----
 * unicycle.jax's Path env. Every call is a function of its operands: an env's path is its
 * UC_TASK_PATH_STATE numbers `path` (its UC_TASK_PATH_PARAMS parameters, then the arc length
 * of its last closest point), which the caller carries from step to step, and the ucPath
 * they make (uc_task_path_build), which the caller may keep between calls (a lane change's
 * spline takes 1-2 ms to build, a step of the env a few us). */
enum {
  UC_TASK_PATH_STATE = UC_TASK_PATH_PARAMS + 1,
  UC_TASK_PATH_VECTOR = 14, /* uc_task_path_options' numbers */
  UC_TASK_PATH_DRAWS = 5,   /* uc_task_path_start's uniforms per env */
  UC_TASK_PATH_BITS = 2     /* and its 32-bit draws (the kind's, and one for a rejection) */
};
/* The path options of a path task (kind 3 of uc_task_from_vector) from UC_TASK_PATH_VECTOR
 * numbers: obs_high of the four path observations, the speed range (command_range[0..1]),
 * radius_range, lane_shift, off_path, cross_track_weight, preview; then uc_task_check's
 * verdict for nu torques (UC_ERR_ARGUMENT for a task not of the path kind). */
ucStatus uc_task_path_options(ucTask* t, const double* v, int nu);
/* *p the path of parameters q (as uc_task_set_path makes it; uc_path_free frees it) and
 * *kmax its curvature bound (uc_path_near's); uc_task_set_path's refusals */
ucStatus uc_task_path_build(const double* q, ucPath* p, double* kmax);
/* per env, a reset: uc_task_reset's path and speed draws (uc_task_path_draw's order) made of
 * the env's uniforms (n x UC_TASK_PATH_DRAWS, in [0, 1)) and 32-bit draws (n x
 * UC_TASK_PATH_BITS) instead of a stream; command (n x UC_TASK_NCMD) (speed, 0), path (n x
 * UC_TASK_PATH_STATE) (parameters, arc 0), and the observation (obs n x UC_TASK_NOBS_PATH)
 * of state s (n x UC_NS) as uc_task_observe_all's after that reset: lateral 0 and the
 * curvatures at 0 and preview ahead (a lane change's table built only that far: the same
 * numbers at a fraction of the cost). UC_ERR_MEMORY, or UC_OK. */
ucStatus uc_task_path_start(const ucTask* t, size_t n, const double* s, const double* params,
                            const double* uniforms, const uint32_t* bits, float* obs,
                            double* command, double* path);
/* per env, after a step to state s under torques u with the command it stepped with, on
 * the path paths[i] (uc_task_path_build's of path's parameters, curvature bound kmax[i]):
 * uc_task_step's path outputs (Ride's reward under that command; the closest point within
 * UC_PATH_WINDOW of path's arc; the heading, the observation, the cross-track penalty;
 * fallen also off the path), the new command (n x UC_TASK_NCMD) and path (n x
 * UC_TASK_PATH_STATE: the parameters, the new arc) */
void uc_task_path_states(const ucTask* t, size_t n, const ucPath* const* paths,
                         const double* kmax, const double* s, const double* u, int nu,
                         const double* command, const double* params, const int32_t* status,
                         const double* path, float* obs, double* reward, int32_t* fallen,
                         double* command_out, double* path_out);
/* its reverse mode: for the cotangents g_obs (n x nobs), g_reward (n), g_command (n x
 * UC_TASK_NCMD, of command_out) and g_path (n x UC_TASK_PATH_STATE, of path_out: its arc's
 * alone counts, the parameters have none), those of s (gs), u (gu) and the command stepped
 * with (gc). The closest point moves with the position, and the observation and reward with
 * it: d lateral / d xy is the path's normal n, d s / d xy = t / (|dP/ds| (1 - kappa lateral)),
 * t the tangent; a closest point not found (lateral NaN) passes nothing through the path. */
void uc_task_path_states_vjp(const ucTask* t, size_t n, const ucPath* const* paths,
                             const double* kmax, const double* s, const double* u, int nu,
                             const double* command, const double* params, const double* path,
                             const float* g_obs, const double* g_reward,
                             const double* g_command, const double* g_path, double* gs,
                             double* gu, double* gc);

/* A cache of the paths uc_task_path_build makes (path_cache.c), for a caller that carries
 * its envs' paths as parameters: a lane change's spline is built once and found again by
 * its parameters' bits; a circle or a figure-eight owns nothing and is made on the spot.
 * The caller owns it: zero-filled (or uc_path_cache_init's) it is empty; uc_path_cache_free
 * frees its splines. Not thread-safe: one call at a time. Past 4 n splines (n the largest
 * batch asked for, at least 32) the 2 n most recently used are kept, the others freed, at
 * the start of a call, never during one. */
typedef struct ucPathCache {
  struct ucPathCached* ents; /* count of room */
  size_t count, room;
  int64_t* slots;            /* open addressing into ents, -1 empty; nslots a power of 2 */
  size_t nslots;
  unsigned long long tick;   /* the calls so far: an entry's `used` is the last that asked */
  size_t keep;               /* the splines kept at an eviction */
} ucPathCache;
void uc_path_cache_init(ucPathCache* c);
void uc_path_cache_free(ucPathCache* c);
/* the paths (n pointers, valid until the next call) and curvature bounds kmax (n) of n envs'
 * path states (n x UC_TASK_PATH_STATE): a lane change's from the cache, the others made in
 * own (n, owning nothing); at (n) is workspace. UC_ERR_ARGUMENT (*bad: the env) for
 * parameters uc_task_path_build refuses, UC_ERR_MEMORY. */
ucStatus uc_path_cache_paths(ucPathCache* c, size_t n, const double* path, const ucPath** paths,
                             double* kmax, ucPath* own, int64_t* at, size_t* bad);
size_t uc_path_cache_count(const ucPathCache* c); /* the splines kept now */

/* Assembles k states x (k x 22), each with its env's model: env idx[j]
 * (NULL: j) with the loops closed (uc_assemble, x0 = y0 = 0) at the free
 * coordinates f[10 j ..] = psi, alpha, gamma, beta, eta, then those five
 * rates, the dependent rates completed (uc_complete_velocity). What resets
 * draw; the batch itself is not changed. UC_ERR_ARGUMENT for an index >= n,
 * else the first failing env's status (*bad = its j; its row zero, rows after it unspecified).
 * In SIMD lanes, the same bits as uc_full_state env by env (lanes/assemble.inl). */
ucStatus uc_batch_assemble(const ucBatch* b, const int64_t* idx, size_t k, const double* f,
                           double* x, size_t* bad);

/* uc_step_jacobians of every env at its current state with torques u (n x nu) and the batch's
 * dt and substeps, through the batch's worker threads: A (n x 10 x 10), B (n x 10 x nu),
 * x_next (n x 22) and P (n x 2 x (10 + nu)) may be NULL; status (n) gets each env's result
 * (outputs unspecified where nonzero), whatever the env's b->status. Always the dense solve
 * (x_next is uc_step's, also for a KLU batch). Nothing in the batch changes. UC_ERR_ARGUMENT for missing arrays, else UC_OK. */
ucStatus uc_batch_step_jacobians(ucBatch* b, const double* u, double* x_next, double* A,
                                 double* B, double* P, int32_t* status);
/* the same with S (n x UC_NS x UC_NPARAM, NULL: not wanted) = ds+/dp of each env in its own
 * parameters (uc_step_param_jacobian's bits) */
ucStatus uc_batch_step_jacobians_params(ucBatch* b, const double* u, double* x_next, double* A,
                                        double* B, double* P, double* S, int32_t* status);

/* uc_step_vjp of every env at its current state with torques u (n x nu) and cotangents g
 * (n x 12), the batch's dt and substeps, through its worker threads: gs (n x 12), gu (n x nu),
 * x_next (n x 22, may be NULL); status (n) each env's result (the other envs unaffected).
 * A failed env (status != 0) gets zero rows of gs and gu, NaN rows when its cotangent g is
 * not finite (as uc_step_vjp; its x_next row is unspecified). Nothing in the batch changes.
 * UC_ERR_ARGUMENT for missing arrays, else UC_OK. */
ucStatus uc_batch_step_vjp(ucBatch* b, const double* u, const double* g, double* x_next,
                           double* gs, double* gu, int32_t* status);
/* the same with gp (n x UC_NPARAM, NULL: not wanted) = (ds+/dp)^T g of each env in its own
 * parameters (uc_step_vjp_params' bits); a failed env's gp row as its gs row */
ucStatus uc_batch_step_vjp_params(ucBatch* b, const double* u, const double* g, double* x_next,
                                  double* gs, double* gu, double* gp, int32_t* status);

/* The differentiable step on the 12-states s (n x 12: x0, y0, z) of the batch's envs
 * (diffstep.c): each env's 22-state assembled from s (uc_batch_assemble, knees in front, the
 * dependent rates completed; x0, y0 set), then uc_batch_step under u (n x nu): s_next (n x 12)
 * the stepped 12-states (NaN rows where status != 0), or with _vjp the cotangents gs (n x 12),
 * gu (n x nu) of uc_batch_step_vjp for the cotangents g (n x 12) of s_next. status (n): 0 or
 * the env's failure (assembly, non-finite input, solve, projection, the fall test: the _vjp
 * form's statuses are the step's, and UC_ERR_NONFINITE for a non-finite cotangent); other
 * envs unaffected. The gradient of a failed env, in one place for every face: zero rows of gs
 * and gu, NaN rows when its cotangent is not finite.
 * The batch is the workspace of the _vjp form: its states, times and statuses are overwritten;
 * the step leaves them as they were. The tilt limits still apply (set them to infinity for a
 * step that never falls). Threads as the batch's. */
ucStatus uc_batch_step_diff(ucBatch* b, const double* s, const double* u, double* s_next,
                            int32_t* status);
ucStatus uc_batch_step_diff_vjp(ucBatch* b, const double* s, const double* u, const double* g,
                                double* gs, double* gu, int32_t* status);
/* uc_batch_step_diff_vjp with gp (n x UC_NPARAM, NULL: not wanted) = (ds+/dp)^T g, each env
 * in its own parameters, the re-assembly from s included; a failed env's gp row as its gs
 * row (zero, NaN for a non-finite cotangent) */
ucStatus uc_batch_step_diff_vjp_params(ucBatch* b, const double* s, const double* u,
                                       const double* g, double* gs, double* gu, double* gp,
                                       int32_t* status);

/* ---- trajectory optimization (plan.c, plan_kkt.c) ----
 * Over N control steps of the exact step map, multiple shooting on the
 * independent states z (UC_NZ) and held torques u: minimize
 *   sum_k 1/2 |z_k - zref|^2_Wz + 1/2 |u_k|^2_Wu  (k = 1..N for z, terminal
 *   weight wN times Wz) - mu sum log(slack)
 * subject to z_{k+1} = F(z_k, u_k), z_0 the current state, |u_i| < u_max_i,
 * |gamma|, |beta| < tilt_max (the log barrier, weight mu). A Newton-type
 * method: SQP with the Gauss-Newton Hessian of the cost (plus the barrier's),
 * the whole-horizon KKT system solved by SuiteSparse LDL (one symbolic
 * analysis, then numeric refactorizations), KLU, or a Riccati recursion. */
typedef enum ucPlanSolver {
  UC_PLAN_LDL = 0,     /* SuiteSparse LDL on the sparse KKT, fixed block order */
  UC_PLAN_KLU = 1,     /* SuiteSparse KLU (LU, partial pivoting) on the same matrix */
  UC_PLAN_RICCATI = 2  /* the backward Riccati recursion of the same QP */
} ucPlanSolver;

typedef struct ucPlanProblem {
  ucActuation actuation;
  int N;                 /* control steps in the horizon (>= 1) */
  double dt;             /* step length, s */
  int substeps;          /* RKG substeps per step */
  double zref[UC_NZ];    /* reference z (psi and eta usually unweighted) */
  const double* zref_stages; /* NULL, or a reference per stage ((N+1) x UC_NZ, row k for
                              * z_k) instead of zref: a path's headings, yaw rates and
                              * leans along the horizon (the caller owns it) */
  double wz[UC_NZ];      /* diagonal state weight (>= 0) */
  double wu[6];          /* diagonal torque weight (> 0) */
  double w_terminal;     /* the last state's weight is w_terminal * wz */
  double u_max[6];       /* torque bounds, N m (> 0) */
  double tilt_max;       /* |gamma|, |beta| bound, rad, in (0, pi/2) */
  double mu;             /* barrier weight (> 0) */
  double reg;            /* added to every Hessian diagonal (>= 0) */
  double tol;            /* converged when the step and the defects are below it */
  ucPlanSolver solver;
} ucPlanProblem;

/* the planner's data (opaque; internal.h): the iterate, the linearization and the solvers'
 * workspaces of one problem's horizon */
typedef struct ucPlan ucPlan;

/* UC_ERR_ARGUMENT unless p is well formed: N >= 1, dt > 0, substeps >= 1,
 * finite zref, finite weights >= 0 (wu > 0), bounds > 0, tilt_max < pi/2,
 * mu > 0, tol > 0, a known actuation and solver */
ucStatus uc_plan_check(const ucPlanProblem* p);

/* a new ucPlan for p (its N, actuation, solver), the KKT pattern's symbolic
 * analysis done, no iterate yet (the first solve starts cold); NULL with *status
 * (status may be NULL) UC_ERR_ARGUMENT for a p uc_plan_check refuses or N > 1e6,
 * UC_ERR_MEMORY when an allocation fails. uc_plan_delete frees it (NULL is fine). */
ucPlan* uc_plan_new(const ucPlanProblem* p, ucStatus* status);
void uc_plan_delete(ucPlan* d);

/* what a caller reads of d: the sizes, the iterate z ((N+1) x UC_NZ; z[0] the initial
 * state), u (N x nu), lam (the dynamics multipliers, N x UC_NZ), x (the consistent
 * 22-states of z, (N+1) x UC_NX, x0 = y0 = 0), the last Newton step dz, du, dlam (the
 * same sizes as z, u, lam), all pointing into d until uc_plan_delete, and the last
 * uc_plan_solve's report */
/* what the last solve reports (ucPlan keeps one; uc_plan_view shows it) */
typedef struct ucPlanReport {
  int iter;                /* iterations done (-1: no iterate yet) */
  int converged;           /* 1 when the last solve met tol */
  double cost;             /* cost with barrier at the iterate */
  double defect;           /* max |F(z_k, u_k) - z_{k+1}| */
  double step;             /* max |Newton step| of the last iteration (before its line search) */
  double alpha;            /* step length of the last iteration */
  double kkt_error;        /* componentwise backward error of the last Newton step's KKT
                            * solve (inf: no factorization); UC_ERR_SOLVE above 1e-8 */
} ucPlanReport;

typedef struct ucPlanView {
  int N, nu;
  int nkkt;                /* KKT dimension N (nu + 2 UC_NZ) */
  const double *z, *u, *lam, *x, *dz, *du, *dlam;
  ucPlanReport report;
} ucPlanView;
ucPlanView uc_plan_view(const ucPlan* d);

/* it (NULL: none) is polled by the next solves (and Newton steps) between steps of the
 * horizon's evaluations, blocks of its linearization and stages of the Riccati recursion;
 * with N >= 1000 the LDL/KLU Newton step (one SuiteSparse factorization, up to seconds)
 * runs on a helper thread while the caller polls every UC_INTERRUPT_PERIOD_MS. An
 * interrupted solve returns UC_ERR_INTERRUPTED at once and keeps the last accepted iterate
 * (z, u, lam); a Newton step it left running finishes in the background, touching only
 * d's KKT workspace, and the next call on d (solve, linearize, Newton step, guess, shift,
 * KKT export, delete; not uc_plan_view, which it never races) waits for it first. it must
 * outlive those solves. */
void uc_plan_interrupt(ucPlan* d, const ucInterrupt* it);

/* the next solve's start: z ((N+1) x UC_NZ) and u (N x nu) copied into d's iterate
 * (the multipliers kept), or with both NULL a cold start (z_k = z_0, u = 0, lam = 0; KLU's
 * pivots forgotten too: the next solve is a new plan's, to the bit).
 * UC_ERR_ARGUMENT when only one of them is given. */
ucStatus uc_plan_guess(ucPlan* d, const double* z, const double* u);

/* Runs up to max_iter SQP iterations from the iterate in d, with z_0 set
 * from the consistent 22-state x0. The iterate is first made strictly
 * feasible (torques clipped inside their bounds; UC_ERR_ARGUMENT if x0's
 * tilt is outside tilt_max, an infeasible start). Returns UC_OK (converged
 * or not: uc_plan_view's converged), UC_ERR_NONFINITE or a step failure when an
 * iterate diverges (d keeps the last good iterate), UC_ERR_SOLVE when the
 * KKT factorization fails. max_iter = 1 with line_search = 0 is the
 * real-time iteration of MPC. */
ucStatus uc_plan_solve(const ucModel* m, const ucPlanProblem* p, ucPlan* d, const double* x0,
                       int max_iter, int line_search);

/* shifts the iterate one step earlier (the warm start of the next MPC
 * solve): z_k <- z_{k+1}, u_k <- u_{k+1}; the last stage is repeated */
void uc_plan_shift(ucPlan* d);

/* The linearization at the iterate in d (its consistent states x) into d: the
 * step Jacobians of every stage (uc_step_jacobians' bits), the Hessian
 * diagonals and gradients of the cost with the barrier; the first failing
 * step's status. */
ucStatus uc_plan_linearize(const ucModel* m, const ucPlanProblem* p, ucPlan* d);
/* The Newton step of the linearization stored in d (after uc_plan_linearize)
 * by `solver` into d's dz, du, dlam (uc_plan_view). */
ucStatus uc_plan_newton_step(const ucPlanProblem* p, ucPlan* d, ucPlanSolver solver);

/* The KKT matrix of the stored linearization in compressed columns (both
 * triangles): colptr (nkkt+1), rowidx and values (nnz = colptr[nkkt]) and
 * the right-hand side rhs (nkkt); any output may be NULL. Returns nnz. */
int uc_plan_kkt_export(const ucPlanProblem* p, ucPlan* d, int* colptr, int* rowidx,
                       double* values, double* rhs);

/* ---- operands per call (batch_params.c): what lets one batch serve calls that bring
 * their own parameters ---- */

/* Env i's model set from p[i] (n parameter sets) unless it already has exactly those
 * (then nothing is derived again); status[i] = UC_OK, or uc_model_init's refusal
 * (UC_ERR_PARAM, UC_ERR_ASSEMBLY), that env's model then unchanged. UC_ERR_ARGUMENT
 * unless b has per-env models (nparams = n) and the dense solve. */
ucStatus uc_batch_set_params(ucBatch* b, const ucParams* p, int32_t* status);


/* ---- the reverse mode of the RL task (task_grad.c) ----
 * For the cotangents g_obs (nobs, may be NULL) of uc_task_observe's observation (no
 * noise) and g_reward of uc_task_reward's reward at the state x (22) under torques u (nu)
 * and the command: gx (22) and gu (nu). Where a formula is not differentiable (a clip or
 * cap at its bound, |err| at 0) the slope is that of the branch the forward takes. */
void uc_task_vjp(const ucTask* t, const ucModel* m, const double* x, const double* u, int nu,
                 const double* command, const double* g_obs, double g_reward, double* gx,
                 double* gu);
/* the cotangent ga (nu) of the actions for that gu (nu) of uc_task_torques' torques (0 for
 * a non-finite action, which has no torque) */
void uc_task_torques_vjp(const ucTask* t, int nu, const double* action, const double* gu,
                         double* ga);

#ifdef __cplusplus
}
#endif
#endif /* UNICYCLE_H */
