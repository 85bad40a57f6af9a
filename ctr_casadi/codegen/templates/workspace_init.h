static inline int ${prefix}_workspace_init_${role}(${prefix}_workspace *ws) {
  casadi_int n_arg, n_res, n_iw, n_w;
  if (${function}_work(&n_arg, &n_res, &n_iw, &n_w)) return 1;
  ws->arg = (const casadi_real **)malloc(sizeof(casadi_real *) * (n_arg > 0 ? n_arg : 1));
  ws->res = (casadi_real **)malloc(sizeof(casadi_real *) * (n_res > 0 ? n_res : 1));
  ws->iw = (casadi_int *)malloc(sizeof(casadi_int) * (n_iw > 0 ? n_iw : 1));
  ws->w = (casadi_real *)malloc(sizeof(casadi_real) * (n_w > 0 ? n_w : 1));
  if (!ws->arg || !ws->res || !ws->iw || !ws->w) return 2;
  ${function}_incref();
  ws->mem = ${function}_checkout();
  ws->eval = ${function}; ws->release = ${function}_release;
  return 0;
}
