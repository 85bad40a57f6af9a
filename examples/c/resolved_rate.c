/* Resolved-rate tip controller on the generated CTR library (ctr_casadi.codegen).
 *
 * Moves the tip of the Table 2 robot, loaded by the Table 3 tip forces, to a target point:
 * each step solves the shape (warm-started from the previous step), reads the exact actuation
 * Jacobian J (6 x 6: tip position and rotation vector vs alpha, beta), and takes a damped
 * least-squares step on the position rows,  dq = W J^T (J W J^T + lambda^2 I)^-1 e,  with the
 * error e limited to MAX_STEP. The actuation rules of docs/conventions.md (beta non-increasing from
 * the innermost tube out and >= 0; tips l_i = L_i - beta_i non-increasing and > 0) enter as an
 * active set: a rule the step would break becomes an equality row of the least squares, so the
 * step slides along it. A step that still breaks a rule, or whose solve does not converge, is
 * halved and retried (reported); the controller never clamps silently and stops with an error if
 * halving does not help.
 *
 * Usage: resolved_rate TX TY TZ [alpha1 alpha2 alpha3 beta1 beta2 beta3]
 *   TX TY TZ: the target tip position in m (base frame); alpha in rad, beta in m. A target
 *   farther than MAX_TARGET (1 m) from the base is refused as a unit mistake (mm given for m).
 * Exit code: 0 target reached within TOLERANCE, 1 not reached, 2 bad input or solve/actuation failure.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "ctr_robot_controller.h"

#define NQ CTR_ROBOT_N_Q
#define NZ CTR_ROBOT_N_Z
#define NT CTR_ROBOT_N_TUBES
#define TOLERANCE 1e-5    /* target reached [m]: 0.01 mm */
#define MAX_STEP 2e-3     /* largest Cartesian error fed to one step [m] */
#define LAMBDA 1e-3       /* damping of the least squares */
#define MAX_STEPS 200
#define MAX_HALVINGS 12
#define MAX_TARGET 1.0    /* farthest target accepted [m]: the Table 2 robot is 0.265 m long */

#if CTR_ROBOT_SPECIALIZED
#define SOLVE(ws, q, w, zg, cold, z, p, R, r, c, st) ctr_robot_solve_step(ws, q, w, zg, cold, z, p, R, r, c, st, NULL)
#define JACOBIANS(ws, q, w, z, J, C) ctr_robot_tip_jacobians(ws, q, w, z, J, C)
#else
#define SOLVE(ws, q, w, zg, cold, z, p, R, r, c, st) \
  ctr_robot_solve_step(ws, q, w, ctr_robot_design, zg, cold, z, p, R, r, c, st, NULL)
#define JACOBIANS(ws, q, w, z, J, C) ctr_robot_tip_jacobians(ws, q, w, ctr_robot_design, z, J, C)
#endif

/* docs/conventions.md actuation rules; returns 0 if valid, else prints the broken rule. */
static int check_actuation(const double *q, int verbose) {
  const double *beta = q + NT;
  double tip[NT];
  for (int i = 0; i < NT; ++i) {
    double length = ctr_robot_design[CTR_ROBOT_P(i, 2)] + ctr_robot_design[CTR_ROBOT_P(i, 3)];
    tip[i] = length - beta[i];
  }
  if (beta[NT - 1] < 0) { if (verbose) printf("  rule: beta_%d >= 0 broken\n", NT); return 1; }
  if (tip[NT - 1] <= 0) { if (verbose) printf("  rule: l_%d > 0 broken\n", NT); return 1; }
  for (int i = 0; i + 1 < NT; ++i) {
    if (beta[i] < beta[i + 1]) { if (verbose) printf("  rule: beta_%d >= beta_%d broken\n", i + 1, i + 2); return 1; }
    if (tip[i] < tip[i + 1]) { if (verbose) printf("  rule: l_%d >= l_%d broken\n", i + 1, i + 2); return 1; }
  }
  return 0;
}

/* Solve the m x m system A x = b (row-major A, m <= MAX_ROWS) by Gaussian elimination with
   partial pivoting; A and b are overwritten. Returns 1 if A is singular. */
#define MAX_ROWS (3 + 2 * NT)
static int solve_dense(int m, double A[MAX_ROWS][MAX_ROWS], double *b, double *x) {
  for (int c = 0; c < m; ++c) {
    int pivot = c;
    for (int r = c + 1; r < m; ++r) if (fabs(A[r][c]) > fabs(A[pivot][c])) pivot = r;
    if (fabs(A[pivot][c]) < 1e-300) return 1;
    for (int k = 0; k < m; ++k) { double t = A[c][k]; A[c][k] = A[pivot][k]; A[pivot][k] = t; }
    double t = b[c]; b[c] = b[pivot]; b[pivot] = t;
    for (int r = c + 1; r < m; ++r) {
      double f = A[r][c] / A[c][c];
      for (int k = c; k < m; ++k) A[r][k] -= f * A[c][k];
      b[r] -= f * b[c];
    }
  }
  for (int r = m - 1; r >= 0; --r) {
    double s = b[r];
    for (int k = r + 1; k < m; ++k) s -= A[r][k] * x[k];
    x[r] = s / A[r][r];
  }
  return 0;
}

/* The actuation rules as linear inequalities a_j . q >= b_j + MARGIN (all act on beta):
   beta_i - beta_{i+1} >= 0, beta_{i+1} - beta_i >= L_{i+1} - L_i (tips ordered),
   beta_n >= 0, -beta_n >= -L_n (tip beyond the plate). */
#define N_RULES (2 * (NT - 1) + 2)
#define MARGIN 1e-5
static void actuation_rules(double a[N_RULES][NQ], double b[N_RULES]) {
  double length[NT];
  for (int i = 0; i < NT; ++i)
    length[i] = ctr_robot_design[CTR_ROBOT_P(i, 2)] + ctr_robot_design[CTR_ROBOT_P(i, 3)];
  for (int j = 0; j < N_RULES; ++j) for (int k = 0; k < NQ; ++k) a[j][k] = 0.0;
  int j = 0;
  for (int i = 0; i + 1 < NT; ++i, ++j) { a[j][NT + i] = 1; a[j][NT + i + 1] = -1; b[j] = 0; }
  for (int i = 0; i + 1 < NT; ++i, ++j) { a[j][NT + i + 1] = 1; a[j][NT + i] = -1; b[j] = length[i + 1] - length[i]; }
  a[j][2 * NT - 1] = 1; b[j++] = 0;
  a[j][2 * NT - 1] = -1; b[j++] = -length[NT - 1];
}

int main(int argc, char **argv) {
  if (argc != 4 && argc != 10) {
    fprintf(stderr, "usage: %s TX TY TZ [alpha1 alpha2 alpha3 beta1 beta2 beta3]  (target in m, alpha in rad, "
            "beta in m)\n", argv[0]);
    return 2;
  }
  double target[3], q[NQ] = {0.0, 0.4, 0.8, 0.12, 0.07, 0.06};
  for (int k = 0; k < 3; ++k) target[k] = atof(argv[1 + k]);
  double distance = sqrt(target[0] * target[0] + target[1] * target[1] + target[2] * target[2]);
  if (!(distance <= MAX_TARGET)) {
    fprintf(stderr, "target (%g, %g, %g) is %g m from the base: TX TY TZ are in m, not mm (at most %g m)\n",
            target[0], target[1], target[2], distance, MAX_TARGET);
    return 2;
  }
  if (argc == 10) for (int k = 0; k < NQ; ++k) q[k] = atof(argv[4 + k]);
  if (check_actuation(q, 1)) { fprintf(stderr, "initial actuation is invalid\n"); return 2; }

  /* Table 3 loads: forces at the tips of tubes 1, 2, 3 [N]. */
  double w[CTR_ROBOT_N_W] = {0};
  const double forces[3][3] = {{0.0, 0.0, -0.1}, {0.0, 0.1, 0.0}, {-0.2, 0.0, 0.0}};
  for (int i = 0; i < 3 && i < NT; ++i)
    for (int k = 0; k < 3; ++k) w[CTR_ROBOT_W_TIP_FORCE(i) + k] = forces[i][k];

  ctr_robot_workspace solve_ws, jac_ws;
  if (ctr_robot_workspace_init_solve_tip(&solve_ws) || ctr_robot_workspace_init_jacobians(&jac_ws)) {
    fprintf(stderr, "workspace allocation failed\n");
    return 2;
  }
  /* Weights of the actuators in the least squares: a rotation of 1 rad counts like a
     translation of 0.1 m (about the robot length), so W_beta = (0.1 m)^2 W_alpha. */
  double weight[NQ];
  for (int i = 0; i < NT; ++i) { weight[i] = 1.0; weight[NT + i] = 1e-2; }

  double z[NZ] = {0}, z_try[NZ], tip[3], tip_try[3], rot[9], res_norm, converged, solve_status;
  double J[6 * NQ], C[36];
  /* Initial shape: the library's own cold solve (cold_start = 1: z is ignored). Under a large load
     the generated solve skips direct Newton and ramps the loads in from the unloaded robot (the
     cold-start policy of model.solve(guess=None), ShapeModel.load_number_function); its status is
     checked. */
  /* z_try, not z, as the output: a generated function's outputs must not alias its inputs. */
  SOLVE(&solve_ws, q, w, z, 1.0, z_try, tip, rot, &res_norm, &converged, &solve_status);
  if (solve_status != CTR_ROBOT_STATUS_CONVERGED) {
    fprintf(stderr, "initial (cold) solve failed: status %d (residual %g)\n", (int)solve_status, res_norm);
    return 2;
  }
  for (int k = 0; k < NZ; ++k) z[k] = z_try[k];
  int status = 1;
  for (int step = 0; step <= MAX_STEPS; ++step) {
    double e[3], err = 0.0;
    for (int k = 0; k < 3; ++k) { e[k] = target[k] - tip[k]; err += e[k] * e[k]; }
    err = sqrt(err);
    printf("step %3d  tip error %.6f mm  converged %d  residual %.2e\n", step, 1e3 * err, converged > 0.5, res_norm);
    if (err <= TOLERANCE) { status = 0; break; }
    if (step == MAX_STEPS) break;
    if (err > MAX_STEP) for (int k = 0; k < 3; ++k) e[k] *= MAX_STEP / err;
    if (JACOBIANS(&jac_ws, q, w, z, J, C)) { fprintf(stderr, "jacobian evaluation failed\n"); status = 2; break; }
    /* Weighted damped least squares on the position rows of J, with the actuation rules that
       the step would break added as equality rows that land the step MARGIN inside the rule
       (an active set, grown until the step breaks no rule). */
    double rule_a[N_RULES][NQ], rule_b[N_RULES], dq[NQ];
    int active[N_RULES] = {0};
    actuation_rules(rule_a, rule_b);
    for (int pass = 0; pass <= N_RULES; ++pass) {
      double M[MAX_ROWS][NQ], t[MAX_ROWS], A[MAX_ROWS][MAX_ROWS], y[MAX_ROWS];
      int m = 0;
      for (int r = 0; r < 3; ++r, ++m) { for (int k = 0; k < NQ; ++k) M[m][k] = J[r + 6 * k]; t[m] = e[r]; }
      for (int j = 0; j < N_RULES; ++j) {
        if (!active[j]) continue;
        double gap = rule_b[j] + MARGIN;
        for (int k = 0; k < NQ; ++k) { M[m][k] = rule_a[j][k]; gap -= rule_a[j][k] * q[k]; }
        t[m++] = gap;
      }
      for (int r = 0; r < m; ++r)
        for (int c = 0; c < m; ++c) {
          double s = (r == c && r < 3) ? LAMBDA * LAMBDA : 0.0;
          for (int k = 0; k < NQ; ++k) s += M[r][k] * weight[k] * M[c][k];
          A[r][c] = s;
        }
      if (solve_dense(m, A, t, y)) { fprintf(stderr, "singular step matrix\n"); return 2; }
      for (int k = 0; k < NQ; ++k) {
        dq[k] = 0.0;
        for (int r = 0; r < m; ++r) dq[k] += weight[k] * M[r][k] * y[r];
      }
      int added = 0;
      for (int j = 0; j < N_RULES; ++j) {
        double value = 0.0;
        for (int k = 0; k < NQ; ++k) value += rule_a[j][k] * (q[k] + dq[k]);
        if (!active[j] && value < rule_b[j]) { active[j] = 1; added = 1; }
      }
      if (!added) break;
    }
    /* Take the step; halve it while it breaks an actuation rule or its solve fails. */
    int accepted = 0;
    double scale = 1.0;
    for (int h = 0; h <= MAX_HALVINGS && !accepted; ++h, scale *= 0.5) {
      double q_try[NQ];
      for (int k = 0; k < NQ; ++k) q_try[k] = q[k] + scale * dq[k];
      if (check_actuation(q_try, 1)) { printf("  step halved (actuation rule)\n"); continue; }
      SOLVE(&solve_ws, q_try, w, z, 0.0, z_try, tip_try, rot, &res_norm, &converged, &solve_status);
      if (solve_status != CTR_ROBOT_STATUS_CONVERGED) {
        printf("  step halved (solve status %d, residual %.2e)\n", (int)solve_status, res_norm);
        continue;
      }
      for (int k = 0; k < NQ; ++k) q[k] = q_try[k];
      for (int k = 0; k < NZ; ++k) z[k] = z_try[k];
      for (int k = 0; k < 3; ++k) tip[k] = tip_try[k];
      accepted = 1;
    }
    if (!accepted) { fprintf(stderr, "no admissible step at step %d\n", step); status = 2; break; }
  }
  printf("final actuation alpha = (%.6f, %.6f, %.6f) rad, beta = (%.6f, %.6f, %.6f) m\n",
         q[0], q[1], q[2], q[3], q[4], q[5]);
  printf("final tip (%.6f, %.6f, %.6f) m, %s\n", tip[0], tip[1], tip[2],
         status == 0 ? "TARGET REACHED" : "TARGET NOT REACHED");
  ctr_robot_workspace_free(&solve_ws);
  ctr_robot_workspace_free(&jac_ws);
  return status;
}
