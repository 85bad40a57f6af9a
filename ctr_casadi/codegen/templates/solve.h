/* The full solve with the backbone states (${prefix}_solve, the generated function):
 * states is a dense ${PREFIX}_STATE_ROWS x ${PREFIX}_N_NODES matrix, column-major: column k is
 * backbone node k (s = 0 at the base plate first, the robot tip last), its rows
 *   ${PREFIX}_STATE_S             arc length s [m]
 *   ${PREFIX}_STATE_POSITION + 0..2  position [m], base frame
 *   ${PREFIX}_STATE_FRAME + 0..8     Bishop frame R_B, column-major 3 x 3
 *   ${PREFIX}_STATE_MOMENT + 0..2    internal moment [N m], base frame
 *   ${PREFIX}_STATE_THETA(i)      twist angle theta_i of tube i [rad] (innermost first)
 *   ${PREFIX}_STATE_TAU(i)        torsion tau_i of tube i [1/m]
 * (docs/conventions.md, StateMatrix; element (r, k) is states[r + ${PREFIX}_STATE_ROWS * k]). */
#define ${PREFIX}_N_NODES ${n_nodes}
#define ${PREFIX}_STATE_ROWS ${state_rows}
#define ${PREFIX}_STATE_S ${state_s}
#define ${PREFIX}_STATE_POSITION ${state_position}
#define ${PREFIX}_STATE_FRAME ${state_frame}
#define ${PREFIX}_STATE_MOMENT ${state_moment}
#define ${PREFIX}_STATE_THETA(i) (${state_theta} + (i))
#define ${PREFIX}_STATE_TAU(i) (${state_tau} + (i))

/* The generated function returns only the structural nonzeros of states; spread them in place
   over the dense matrix (from the last one back: nonzero k goes to a position >= k). */
static inline void ${prefix}_densify_states(double *states) {
  const casadi_int *sp = ${prefix}_solve_sparsity_out(${i_states});
  casadi_int nrow = sp[0], ncol = sp[1], next = sp[0] * sp[1];
  if (sp[2] == 1) return;  /* {nrow, ncol, 1}: the pattern is dense */
  const casadi_int *colind = sp + 2, *row = sp + 3 + ncol;
  for (casadi_int c = ncol - 1; c >= 0; --c)
    for (casadi_int k = colind[c + 1] - 1; k >= colind[c]; --k) {
      casadi_int d = row[k] + nrow * c;
      for (casadi_int e = next - 1; e > d; --e) states[e] = 0.0;
      states[d] = states[k];
      next = d;
    }
  for (casadi_int e = next - 1; e >= 0; --e) states[e] = 0.0;
}

/* Solve the shape with its backbone: z_out (N_Z), tip_position (3), tip_rotation (9),
   states (STATE_ROWS x N_NODES, dense, see above), residual_norm, converged, load_continuation
   (1 if the load ramp ran), status (${PREFIX}_STATUS_*), invalid_input_bits (${PREFIX}_INVALID_*).
   cold_start nonzero: a cold start (z_guess ignored, may be NULL); 0: z_guess is a guess, even all
   zeros (see ${prefix}_solve_step).
   Any output pointer but the workspace may be NULL. Outputs must not alias inputs. Returns the
   generated function's status (0 = evaluated); ALWAYS check *status. */
static inline int ${prefix}_solve_shape(${prefix}_workspace *ws, const double *q, const double *w,
    ${p_arg}const double *z_guess, double cold_start, double *z_out, double *tip_position, double *tip_rotation,
    double *states, double *residual_norm, double *converged, double *load_continuation, double *status,
    double *invalid_input_bits) {
  int i = 0, flag;
  ws->arg[i++] = q; ws->arg[i++] = w;
${set_p}  ws->arg[i++] = z_guess; ws->arg[i++] = &cold_start;
  for (casadi_int k = 0; k < ${prefix}_solve_n_out(); ++k) ws->res[k] = NULL;
  ws->res[${i_z}] = z_out; ws->res[${i_tip_position}] = tip_position; ws->res[${i_tip_rotation}] = tip_rotation;
  ws->res[${i_states}] = states; ws->res[${i_residual_norm}] = residual_norm; ws->res[${i_converged}] = converged;
  ws->res[${i_load_continuation}] = load_continuation; ws->res[${i_status}] = status;
  ws->res[${i_invalid_input_bits}] = invalid_input_bits;
  flag = ws->eval(ws->arg, ws->res, ws->iw, ws->w, ws->mem);
  if (!flag && states) ${prefix}_densify_states(states);
  return flag;
}
