/* Exact tip Jacobians at a converged z: jacobian (6 x N_Q), compliance (6 x 6), column-major. */
static inline int ${prefix}_tip_jacobians(${prefix}_workspace *ws, const double *q, const double *w,
    ${p_arg}const double *z, double *jacobian, double *compliance) {
  int i = 0;
  ws->arg[i++] = q; ws->arg[i++] = w;
${set_p}  ws->arg[i++] = z;
  ws->res[0] = jacobian; ws->res[1] = compliance;
  return ws->eval(ws->arg, ws->res, ws->iw, ws->w, ws->mem);
}
