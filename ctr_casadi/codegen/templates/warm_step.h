/* Controller step that carries the shooting Jacobian J (N_Z x N_Z, column-major) from call to
   call: chord (Broyden-updated) steps with J_guess first, then with a fresh Jacobian, then the
   full solve from z_guess, then the cold solve (cold_start = 1: the load ramp from the unloaded
   robot under a large load; only if the full solve failed); none of the
   two solves when generated with warm_step_full_solve=False: see the bound below. Pass the
   returned J_out (and z_out) to the next call. On the first call pass J_guess = zeros: it only
   costs the fallback. stage says which ran: 0 carried J, 1 fresh J, 2 full solve, 3 cold solve
   (a guess on a branch that ended, e.g. the robot snapped, or a carried failed z: a converged
   stage 3 may lie on another branch than z_guess, a jump of the tip). Outputs must not
   alias inputs (CasADi reads inputs while writing outputs). ALWAYS check *converged (or *status:
   ${PREFIX}_STATUS_*; invalid_input_bits: ${PREFIX}_INVALID_*). */
${warm_bound_comment}
#define ${PREFIX}_WARM_STEP_MAX_RESIDUALS ${warm_max_residuals}
#define ${PREFIX}_WARM_STEP_MAX_JACOBIANS ${warm_max_jacobians}
static inline int ${prefix}_warm_step_call(${prefix}_workspace *ws, const double *q, const double *w,
    ${p_arg}const double *z_guess, const double *J_guess, double *z_out, double *tip_position,
    double *tip_rotation, double *J_out, double *residual_norm, double *chord_steps, double *stage,
    double *converged, double *status, double *invalid_input_bits) {
  int i = 0;
  ws->arg[i++] = q; ws->arg[i++] = w;
${set_p}  ws->arg[i++] = z_guess; ws->arg[i++] = J_guess;
  ws->res[0] = z_out; ws->res[1] = tip_position; ws->res[2] = tip_rotation; ws->res[3] = J_out;
  ws->res[4] = residual_norm; ws->res[5] = chord_steps; ws->res[6] = stage; ws->res[7] = converged;
  ws->res[8] = status; ws->res[9] = invalid_input_bits;
  return ws->eval(ws->arg, ws->res, ws->iw, ws->w, ws->mem);
}
