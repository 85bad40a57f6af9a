/* Solve the shape: z_out (N_Z), tip_position (3), tip_rotation (9), residual_norm, converged,
   status (one of ${PREFIX}_STATUS_*), invalid_input_bits (${PREFIX}_INVALID_*; 0 = valid).
   Any output pointer may be NULL. Returns the generated function's status (0 = evaluated).
   cold_start nonzero is a COLD start: z_guess is ignored (it may be NULL) and the solve starts
   from zero bending moment and torsion; under a large load (load number over the library's
   cold_start_load_number) the unloaded robot is solved and the load followed by the ramp instead
   of direct Newton. cold_start = 0 makes z_guess (e.g. a previous z_out) a guess, whatever its
   values: an all-zero one too. */
static inline int ${prefix}_solve_step(${prefix}_workspace *ws, const double *q, const double *w,
    ${p_arg}const double *z_guess, double cold_start, double *z_out, double *tip_position, double *tip_rotation,
    double *residual_norm, double *converged, double *status, double *invalid_input_bits) {
  int i = 0;
  ws->arg[i++] = q; ws->arg[i++] = w;
${set_p}  ws->arg[i++] = z_guess; ws->arg[i++] = &cold_start;
  ws->res[0] = z_out; ws->res[1] = tip_position; ws->res[2] = tip_rotation;
  ws->res[3] = residual_norm; ws->res[4] = converged; ws->res[5] = status; ws->res[6] = invalid_input_bits;
  return ws->eval(ws->arg, ws->res, ws->iw, ws->w, ws->mem);
}
