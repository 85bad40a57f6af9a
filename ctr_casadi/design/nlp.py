"""The NLP assembly: ``DesignNLP`` turns the per-target kernels (``kernels.py``) into the
``nlpsol`` problem of K targets -- variables, parameters, constraint rows and bounds -- with its
gradient, constraint Jacobian and Hessian of the Lagrangian assembled by hand from the mapped
kernels (CasADi cannot differentiate through a compiled kernel; the assembly also keeps the
block structure exact), and runs IPOPT on it (``solve``).

    x = [d / design_scale (n_d), y_1, ..., y_K]        y_k = [a_k (2 n), z_k (n_z)]
    p = [targets (3 K) | w | d_ref (n_d) | a_ref (2 n K) | each kernel group's parameters c]
    g = [rows of target 1 | ... | rows of target K | design rows]
        (each target: its group's kernel rows [+ tip - target for "reach"]; the design rows of
        ``parameters.DesignSpace.rows``, >= 0, are a small expression of d built here)

Targets are in groups by kernel variant: the base variant, and the stability variant for the
targets that carry a stability row in a second solve. ``objective="least-squares"`` (default):
f = sum_k SCALE |tip_k - target_k|^2 + regularization; ``"reach"``: tip_k = target_k as
constraints and f = the regularization alone.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from . import actuation
from .kernels import OBJECTIVE_SCALE
from .settings import OBJECTIVES
from .stopping import StopRule, iteration_bar

ROW_KINDS = ("residual", "rotation", "ordering", "corridor", "stability", "tip")


class DesignNLP:
    """One NLP (targets, kernel groups) for ``nlpsol`` (module docstring)."""

    def __init__(self, problem, stability_targets: tuple = (), stability_vectors: dict | None = None,
                 objective: str = "least-squares"):
        if objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}")
        self.problem, self.objective = problem, objective
        self.reach = objective == "reach"
        self.targets = problem.targets
        self.K = len(self.targets)
        self.n_a = actuation.size(problem.n_tubes)
        self.stability_targets = tuple(sorted(stability_targets))
        description, _ = problem.kernels(problem.variant(False))
        self.n_y, self.n_d, self.n_w = description.n_y, description.n_d, description.n_w
        self.n_x = self.n_d + self.n_y * self.K
        self._parameter_layout()
        self._row_layout()
        self.parameter_values = self._parameters(stability_vectors or {})
        self.design_scale = problem.space.reference_scale() if problem.settings.scale_design else np.ones(self.n_d)
        self._assemble()

    # --- layout --------------------------------------------------------------------------
    def _parameter_layout(self) -> None:
        """``p_slices`` of the shared parameters and, per kernel group, (variant, targets,
        description, functions, offset of its c block)."""
        K, nw, nd, problem = self.K, self.n_w, self.n_d, self.problem
        stable = [k for k in range(K) if k not in self.stability_targets]
        groups = [(problem.variant(False), stable), (problem.variant(True), list(self.stability_targets))]
        self.p_slices = {"targets": slice(0, 3 * K), "w": slice(3 * K, 3 * K + nw),
                         "d_ref": slice(3 * K + nw, 3 * K + nw + nd),
                         "a_ref": slice(3 * K + nw + nd, 3 * K + nw + nd + self.n_a * K)}
        n_p = 3 * K + nw + nd + self.n_a * K
        self.group_info = []
        for variant, targets in groups:
            if not targets:
                continue
            description, functions = problem.kernels(variant)
            self.group_info.append((variant, targets, description, functions, n_p))
            n_p += description.n_c * len(targets)
        self.n_p = n_p

    def _row_layout(self) -> None:
        """Rows per target (``row_offsets``), and the row indices of every kind (``ROW_KINDS``)."""
        size = {}
        kinds = {kind: [] for kind in ROW_KINDS}
        for _, targets, description, _, _ in self.group_info:
            for k in targets:
                size[k] = description.n_g + (3 if self.reach else 0)
        offsets = np.concatenate([[0], np.cumsum([size[k] for k in range(self.K)])]).astype(int)
        _, self.design_row_names = self.problem.space.rows(np.zeros(self.n_d))
        self.design_rows = np.arange(offsets[-1], offsets[-1] + len(self.design_row_names), dtype=int)
        for _, targets, description, _, _ in self.group_info:
            for k in targets:
                for kind, (a, b) in description.rows.items():
                    kinds[kind] += range(offsets[k] + a, offsets[k] + b)
                if self.reach:
                    kinds["tip"] += range(offsets[k] + description.n_g, offsets[k] + description.n_g + 3)
        self.row_sizes, self.row_offsets, self.n_g = size, offsets, int(offsets[-1]) + self.design_rows.size
        (self.residual_rows, self.rotation_rows, self.ordering_rows, self.corridor_rows, self.stability_rows,
         self.tip_rows) = (
            np.array(kinds[kind], dtype=int) for kind in ROW_KINDS)

    def _parameters(self, stability_vectors: dict) -> np.ndarray:
        problem = self.problem
        parts = [self.targets.T.ravel(order="F"), problem.w, problem.space.start, np.zeros(self.n_a * self.K)]
        for variant, targets, _, _, _ in self.group_info:
            for k in targets:
                u, v = stability_vectors.get(k, (None, None))
                parts.append(problem.kernel_parameters(variant, u, v))
        return np.concatenate(parts)

    # --- assembly ------------------------------------------------------------------------
    def _mapped(self, functions: dict, role: str, count: int) -> ca.Function:
        threads = self.problem.settings.threads
        return functions[role].map(count, "thread", threads) if threads > 1 else functions[role].map(count)

    def _group_parts(self, group, Y, T, p, d, w, lam_f, lam_g, parts: dict) -> None:
        """Evaluate one kernel group's mapped kernels; store per target k its rows, tip, objective
        gradient, Jacobian and Hessian blocks in ``parts`` (and the design sums)."""
        _, targets, description, functions, c_offset = group
        Kg, m, ny, nd = len(targets), description.n_g, self.n_y, self.n_d
        S = ca.diag(ca.DM(self.design_scale))
        Yg = ca.horzcat(*[Y[:, k] for k in targets])
        Tg = ca.horzcat(*[T[:, k] for k in targets])
        Cg = ca.reshape(p[c_offset : c_offset + description.n_c * Kg], description.n_c, Kg)
        inputs = [Yg, ca.repmat(d, 1, Kg), ca.repmat(w, 1, Kg), Cg]
        gk, tipk = self._mapped(functions, "E", Kg)(*inputs)
        _, _, jy, jd = self._mapped(functions, "J", Kg)(*inputs)
        rows = m + 3 if self.reach else m  # J has the tip rows after g's
        if not self.reach:
            obj, gy, gd = self._mapped(functions, "G", Kg)(*inputs, Tg)
            parts["grad_d"] += ca.sum2(gd) * self.design_scale
            parts["objective"].append(ca.sum2(obj))
        for j, k in enumerate(targets):
            parts["g"][k] = ca.vertcat(gk[:, j], tipk[:, j] - Tg[:, j]) if self.reach else gk[:, j]
            parts["tip"][k] = tipk[:, j]
            parts["jac"][k] = (jy[:rows, j * ny : (j + 1) * ny], jd[:rows, j * nd : (j + 1) * nd] @ S)
            parts["grad_y"][k] = ca.MX(ny, 1) if self.reach else gy[:, j]
        if self.problem.settings.hessian != "exact":
            return
        lam = ca.horzcat(*[lam_g[self.row_offsets[k] : self.row_offsets[k] + m] for k in targets])
        if self.reach:
            sigma = ca.MX.zeros(1, Kg)
            mu = ca.horzcat(*[lam_g[self.row_offsets[k] + m : self.row_offsets[k] + m + 3] for k in targets])
        else:
            sigma, mu = ca.repmat(lam_f, 1, Kg), ca.MX.zeros(3, Kg)
        hyy, hyd, hdd = self._mapped(functions, "H", Kg)(*inputs, Tg, sigma, lam, mu)
        parts["h_dd"] += S @ ca.reshape(ca.sum2(ca.reshape(hdd, nd * nd, Kg)), nd, nd) @ S
        for j, k in enumerate(targets):
            parts["hess"][k] = (hyy[:, j * ny : (j + 1) * ny], hyd[:, j * nd : (j + 1) * nd] @ S)

    def _assemble(self) -> None:
        """The nlpsol dict and the hand-assembled derivative Functions (module docstring)."""
        s, K, ny, nd, na = self.problem.settings, self.K, self.n_y, self.n_d, self.n_a
        x, p = ca.MX.sym("x", self.n_x), ca.MX.sym("p", self.n_p)
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.n_g)
        d = ca.DM(self.design_scale) * x[:nd]
        Y = ca.reshape(x[nd:], ny, K)
        T = ca.reshape(p[self.p_slices["targets"]], 3, K)
        parts = {"g": {}, "tip": {}, "jac": {}, "grad_y": {}, "hess": {}, "objective": [], "grad_d": 0, "h_dd": 0}
        for group in self.group_info:
            self._group_parts(group, Y, T, p, d, p[self.p_slices["w"]], lam_f, lam_g, parts)
        design_rows, design_jac, design_hess = self._design_row_functions()
        g = ca.vertcat(*[parts["g"][k] for k in range(K)], design_rows(x[:nd]))
        tips = ca.horzcat(*[parts["tip"][k] for k in range(K)])
        regularization, reg_grad_d, a_weight = self._regularization(d, Y, p)
        A_ref = ca.reshape(p[self.p_slices["a_ref"]], na, K)
        a_grad = 2 * a_weight * (Y[:na, :] - A_ref)
        if self.reach:
            f = f_from_parts = regularization
        else:
            f = OBJECTIVE_SCALE * ca.sumsqr(tips - T) + regularization
            f_from_parts = sum(parts["objective"]) + regularization
        grad = ca.vertcat(parts["grad_d"] + reg_grad_d,
                          *[parts["grad_y"][k] + ca.vertcat(a_grad[:, k], ca.MX(ny - na, 1)) for k in range(K)])
        jac = ca.vertcat(*[ca.horzcat(parts["jac"][k][1], ca.MX(self.row_sizes[k], ny * k), parts["jac"][k][0],
                                      ca.MX(self.row_sizes[k], ny * (K - k - 1))) for k in range(K)],
                         ca.horzcat(design_jac(x[:nd]), ca.MX(self.design_rows.size, ny * K)))
        self.functions = {"tips": ca.Function("design_tips", [x, p], [tips, g], ["x", "p"], ["tips", "g"])}
        options = {"grad_f": ca.Function("design_grad_f", [x, p], [f_from_parts, grad], ["x", "p"], ["f", "grad_f_x"]),
                   "jac_g": ca.Function("design_jac_g", [x, p], [g, jac], ["x", "p"], ["g", "jac_g_x"])}
        if s.hessian == "exact":
            parts["h_dd"] += design_hess(x[:nd], lam_g[self.design_rows.tolist()] if self.design_rows.size else ca.MX(0, 1))
            hessian = self._hessian(parts, p, lam_f, a_weight)
            options["hess_lag"] = ca.Function("design_hess_lag", [x, p, lam_f, lam_g], [hessian],
                                              ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
        self.nlp_dict = {"x": x, "p": p, "f": f, "g": g}
        self.derivative_options = options

    def _design_row_functions(self):
        """(rows, their Jacobian, lam^T Hessian) of the design rows in the NLP's design variables."""
        nd, m = self.n_d, self.design_rows.size
        dv, lam = ca.MX.sym("dv", nd), ca.MX.sym("lam", m)
        rows, _ = self.problem.space.rows(ca.DM(self.design_scale) * dv)
        hess = ca.hessian(ca.dot(lam, rows), dv)[0] if m else ca.MX(nd, nd)
        return (ca.Function("design_rows", [dv], [rows]), ca.Function("design_rows_jac", [dv], [ca.jacobian(rows, dv)]),
                ca.Function("design_rows_hess", [dv, lam], [ca.densify(hess)]))

    def _regularization(self, d, Y, p):
        """(regularization, its gradient in the design variables, actuation weights 2 n x K).

        w_d |(d - d_ref) / r|^2 (r = ``DesignSpace.reference_scale``) keeps the design near the
        reference; w_a |(a_k - a_ref_k) / (1 rad, 10 mm)|^2 picks one of the actuations that reach
        a target equally well (2 n actuations for 3 tip coordinates), where the objective is flat."""
        s, na = self.problem.settings, self.n_a
        d_ref = p[self.p_slices["d_ref"]]
        r = ca.DM(self.problem.space.reference_scale())
        A_ref = ca.reshape(p[self.p_slices["a_ref"]], na, self.K)
        scale = actuation.regularization_scale(self.problem.n_tubes)
        a_weight = ca.repmat(ca.DM(s.actuation_regularization / scale**2), 1, self.K)
        regularization = s.regularization_weight * ca.sumsqr((d - d_ref) / r)
        regularization += ca.sum1(ca.sum2(a_weight * (Y[:na, :] - A_ref) ** 2))
        grad_d = 2 * s.regularization_weight * (d - d_ref) / r**2 * self.design_scale
        return regularization, grad_d, a_weight

    def _hessian(self, parts: dict, p, lam_f, a_weight):
        """Upper triangle of the Hessian of the Lagrangian: the design block (kernel sums, design
        rows and the regularization), the design-target blocks and one block per target."""
        K, ny, nd, na, s = self.K, self.n_y, self.n_d, self.n_a, self.problem.settings
        r = self.problem.space.reference_scale()
        reg_hess = ca.diag(2 * s.regularization_weight * lam_f * ca.DM(self.design_scale**2 / r**2))
        blocks = [ca.horzcat(ca.triu(parts["h_dd"] + reg_hess), *[parts["hess"][k][1].T for k in range(K)])]
        for k in range(K):
            hyy = parts["hess"][k][0] + ca.diagcat(ca.diag(2 * lam_f * a_weight[:, k]), ca.MX(ny - na, ny - na))
            blocks.append(ca.horzcat(ca.MX(ny, nd + ny * k), ca.triu(hyy), ca.MX(ny, ny * (K - k - 1))))
        return ca.vertcat(*blocks)

    # --- numbers -------------------------------------------------------------------------
    def bounds(self, design_start, free_design: bool):
        """(lbx, ubx, lbg, ubg); with the design fixed, its bounds are ``design_start``."""
        problem, s = self.problem, self.problem.settings
        d_lower, d_upper = problem.space.lower, problem.space.upper
        if not free_design:
            d_lower = d_upper = np.asarray(design_start, dtype=float)
        a_lower, a_upper = problem.actuation_bounds()
        nz = problem.model.n_unknowns
        y_lower = np.concatenate([a_lower, np.full(nz, -np.inf)])
        y_upper = np.concatenate([a_upper, np.full(nz, np.inf)])
        lbx = np.concatenate([d_lower / self.design_scale, np.tile(y_lower, self.K)])
        ubx = np.concatenate([d_upper / self.design_scale, np.tile(y_upper, self.K)])
        lbg, ubg = np.zeros(self.n_g), np.zeros(self.n_g)
        lbg[self.rotation_rows], ubg[self.rotation_rows] = -s.max_relative_rotation, s.max_relative_rotation
        ubg[self.ordering_rows] = np.inf
        ubg[self.design_rows] = np.inf
        lbg[self.corridor_rows] = -np.inf
        lbg[self.stability_rows], ubg[self.stability_rows] = s.stability_floor, np.inf
        return lbx, ubx, lbg, ubg

    def pack(self, design, actuations, unknowns) -> np.ndarray:
        Y = np.vstack([np.asarray(actuations, dtype=float).T, np.asarray(unknowns, dtype=float).T])
        return np.concatenate([np.asarray(design, dtype=float).ravel() / self.design_scale, Y.ravel(order="F")])

    def unpack(self, x):
        """(design, actuation variables K x 2n, unknowns K x n_z) of an NLP point."""
        x = np.asarray(x, dtype=float).ravel()
        Y = x[self.n_d :].reshape(self.K, self.n_y)
        return x[: self.n_d] * self.design_scale, Y[:, : self.n_a].copy(), Y[:, self.n_a :].copy()

    def tips(self, x, parameters=None) -> np.ndarray:
        parameters = self.parameter_values if parameters is None else parameters
        return np.asarray(self.functions["tips"](x, parameters)[0]).T

    def extra_rows_ok(self, g) -> bool:
        """The ordering, design, corridor and stability rows hold at the rows' values ``g``."""
        floor = self.problem.settings.stability_floor
        for rows in (self.ordering_rows, self.design_rows):
            if rows.size and not np.all(g[rows] >= -1e-9):
                return False
        corridor_ok = not self.corridor_rows.size or bool(np.all(g[self.corridor_rows] <= 1e-9))
        stability_ok = not self.stability_rows.size or bool(np.all(g[self.stability_rows] >= floor - 1e-9))
        return corridor_ok and stability_ok

    # --- solve ---------------------------------------------------------------------------
    def solver(self, callback: StopRule | None) -> ca.Function:
        s = self.problem.settings
        ipopt = {
            "print_level": s.print_level, "max_iter": s.max_iter, "tol": s.tolerance,
            "acceptable_tol": s.acceptable_tolerance, "acceptable_iter": 5, "sb": "yes",
            "bound_relax_factor": 0.0, "mu_strategy": s.mu_strategy,
            "hessian_approximation": "limited-memory" if s.hessian == "limited-memory" else "exact",
        }
        options = {"print_time": False, "calc_lam_p": False, "no_nlp_grad": True, "ipopt": ipopt,
                   **self.derivative_options}
        if callback is not None:
            options["iteration_callback"] = callback
        return ca.nlpsol("design_nlp", "ipopt", self.nlp_dict, options)

    def solve(self, design_start, actuation_start, unknowns_start, free_design: bool = True,
              design_reference=None, label: str = "") -> dict:
        """IPOPT from the given point (a second solve starts at the first one's optimum; IPOPT
        initialises its multipliers afresh). Returns the result dict (``result_of``)."""
        s = self.problem.settings
        parameters = self.parameter_values.copy()
        if design_reference is not None:
            parameters[self.p_slices["d_ref"]] = np.asarray(design_reference, dtype=float)
        parameters[self.p_slices["a_ref"]] = np.asarray(actuation_start, dtype=float).ravel()
        callback = StopRule(self, free_design, parameters)
        callback.bar = iteration_bar(s, label or f"IPOPT, {self.K} targets")
        solver = self.solver(callback)
        lbx, ubx, lbg, ubg = self.bounds(design_start, free_design)
        x0 = np.clip(self.pack(design_start, actuation_start, unknowns_start), lbx, ubx)
        started, cpu = time.perf_counter(), time.process_time()
        out = solver(x0=x0, p=parameters, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        elapsed, cpu = time.perf_counter() - started, time.process_time() - cpu
        stats = solver.stats()
        callback.close(str(stats.get("return_status", "")))
        return self.result_of(out, stats, callback, parameters, elapsed, cpu, free_design)

    def result_of(self, out, stats, callback: StopRule, parameters, elapsed, cpu, free_design) -> dict:
        """The numbers of one IPOPT run: status as IPOPT reports it, the stopping rule's verdict,
        counts, times (wall and CPU of this process), the point and its margins."""
        x = np.asarray(out["x"], dtype=float).ravel()
        g = np.asarray(out["g"], dtype=float).ravel()
        design, actuations, unknowns = self.unpack(x)
        tips = self.tips(x, parameters)
        margins, vectors = self.problem.stability_margins(design, actuations, unknowns)
        return {
            "success": bool(stats.get("success", False)),
            "return_status": str(stats.get("return_status", "")),
            "stop_reason": callback.met or "ipopt",
            "iterations": int(stats.get("iter_count", -1)),
            "time_s": elapsed, "cpu_time_s": cpu, "callback_time_s": callback.time_s,
            "verifications": callback.verifications,
            "first_reached_iteration": callback.first_reached_iteration,
            "objective": float(out["f"]),
            "design": design, "actuation_variables": actuations, "unknowns": unknowns,
            "tips": tips, "tip_errors_m": np.linalg.norm(tips - self.targets, axis=1),
            "residual_max": float(np.max(np.abs(g[self.residual_rows]))),
            "corridor_max": float(np.max(g[self.corridor_rows])) if self.corridor_rows.size else float("nan"),
            "stability_margins": margins, "stability_vectors": vectors,
            "history": callback.history,
            "timing": {k: float(v) for k, v in stats.items() if k.startswith("t_wall_")},
            "free_design": free_design,
        }
