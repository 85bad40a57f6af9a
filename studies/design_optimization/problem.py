"""The tube design NLP: precurvatures and curved lengths of a three-tube robot (diameters and
moduli of the paper's Table 2) chosen so that the robot reaches a set of targets under a tip load,
each target with its own actuation. One NLP for IPOPT (``casadi.Opti``):

decision variables
    design d = [kappa_1..kappa_3 (1/m), Lc_1..Lc_3 (mm)]; each tube keeps its Table 2 total
    length L_i, so Ls_i = L_i - Lc_i (diameters, moduli, density fixed);
    per target k: alpha (3), beta (through beta_3 and the gaps beta_1 - beta_2, beta_2 - beta_3,
    mm), the PCS shooting unknowns z_k (n + 3), and the Cholesky factor C_k (lower triangle,
    21 values) of the stability surrogate.
equality constraints
    residual(z_k, q_k, w, p(d)) = 0 -- ``PCSModel.residual_function``, the same graph as
    ``model.solve``, with the design vector p(d) = p_fixed + S d as input;
    J_k^T J_k - sigma_floor^2 I = C_k C_k^T (lower triangle), J_k = d residual / d z
    (``PCSModel.shooting_jacobian_function``), diag(C_k) >= 0. This holds iff the smallest
    eigenvalue of J^T J is >= sigma_floor^2, i.e. iff the smallest singular value of the shooting
    Jacobian is >= sigma_floor: the stability margin as a smooth constraint.
inequalities (conventions.md, as variable bounds of the reparametrised actuation)
    beta_3 >= 0, 0 <= beta_1 - beta_2 <= L_1 - L_2, 0 <= beta_2 - beta_3 <= L_2 - L_3 (beta
    ordering AND tip ordering l_1 >= l_2 >= l_3, exact because L_i are fixed), l_3 >= 10 mm,
    alpha in [-pi, pi], |alpha_i - alpha_j| <= 120 deg (``max_relative_rotation``);
    NiTi strain kappa_i OD_i / 2 <= 6 % (recoverable strain of superelastic NiTi), kappa_i >= 0;
    curved lengths 20 mm <= Lc_i <= L_i - 30 mm (30 mm of straight tube left for the actuation unit).
objective
    sum_k |tip_k - target_k|^2 / (1 mm)^2 + regularization_weight * |(d - d_Table2) / d_Table2|^2.

IPOPT runs with a limited-memory Hessian (the exact one would need third derivatives of the
graph through the stability constraint), ``bound_relax_factor = 0`` so that the actuation rules
hold exactly at the optimum (the returned actuations pass ``Actuation.validate_for``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

import ctr_casadi as cc
from ctr_casadi.models.pcs import PCSModel
from ctr_casadi.description.robot import TUBE_PARAMETERS

_WIDTH = len(TUBE_PARAMETERS)
_LS, _LC, _KAPPA, _OD = (TUBE_PARAMETERS.index(k) for k in ("straight_length", "curved_length", "precurvature", "outer_diameter"))


@dataclass(frozen=True)
class DesignSettings:
    """The design problem: targets, load, limits and IPOPT settings."""

    pieces_per_section: int = 5
    """PCS pieces per section (order 2) of the model inside the NLP."""
    tip_force: tuple[float, float, float] = (0.0, -0.02, 0.0)
    """Point force [N] at the innermost tube's tip, base frame (0.02 N along -y: a 2 g weight
    with the robot inserted horizontally, y up)."""
    target_centre: tuple[float, float, float] = (0.0, 0.0, 0.100)
    """Centre [m] of the target ring."""
    target_radius: float = 0.030
    """Radius [m] of the target ring around the insertion axis (in x-y)."""
    target_count: int = 8
    """Targets, evenly spread in azimuth on the ring."""
    target_depth_spread: float = 0.010
    """Targets alternate between z = centre +- this [m] (a 3-D region, not a plane)."""
    strain_limit: float = 0.06
    """Max bending strain kappa OD / 2 of the NiTi tubes (6 %, superelastic recoverable strain)."""
    min_curved_length: float = 0.020
    """Lower bound of the curved lengths Lc_i [m]."""
    min_straight_length: float = 0.030
    """Lc_i <= L_i - this [m]: straight tube kept for the actuation unit."""
    min_exposed_length: float = 0.010
    """l_3 = L_3 - beta_3 >= this [m] (the outer tube sticks out of the base plate)."""
    max_relative_rotation: float = 2 * math.pi / 3
    """|alpha_i - alpha_j| <= this [rad] for every pair of tubes: keeps the configurations away
    from relative rotations near pi, where CTRs have several stable equilibria (unbounded, one
    target's NLP equilibrium at alpha_1 - alpha_2 = 197 deg was a different stable branch from
    the one an independent cold solve finds, 3.5 mm away)."""
    stability_floor: float = 0.2
    """Floor on the smallest singular value of the shooting Jacobian at every target."""
    regularization_weight: float = 1e-3
    """Weight of |(d - d_Table2) / d_Table2|^2 in the objective (tip errors in mm^2)."""
    max_iter: int = 400
    """IPOPT iteration limit."""
    tolerance: float = 1e-6
    """IPOPT tol (objective in mm^2)."""
    acceptable_tolerance: float = 1e-4
    """IPOPT acceptable_tol: five consecutive iterates this good also stop it."""
    initial_samples: int = 200
    """Random Table 2 actuations solved to pick each target's starting actuation (the closest tip)."""
    seed: int = 0
    """Seed of those samples."""
    expand: bool = True
    """Expand the per-target Function to SX (same expressions, faster derivatives)."""
    print_level: int = 0
    """IPOPT print_level (0: silent)."""
    jit: bool = False
    """JIT-compile the NLP (needs a C compiler; the "shell" compiler of CasADi)."""
    exact_hessian: bool = True
    """IPOPT with the exact Hessian of the Lagrangian (else limited-memory BFGS)."""

    def targets(self) -> np.ndarray:
        """(K, 3) target points [m]."""
        k = np.arange(self.target_count)
        phi = 2 * np.pi * k / self.target_count
        centre = np.asarray(self.target_centre)
        return np.column_stack([
            centre[0] + self.target_radius * np.cos(phi),
            centre[1] + self.target_radius * np.sin(phi),
            centre[2] + self.target_depth_spread * np.where(k % 2 == 0, -1.0, 1.0),
        ])

    def loads(self) -> cc.Loads:
        return cc.Loads(tip_forces={0: self.tip_force})


class DesignProblem:
    """The PCS model of the Table 2 robot and the map from design d to its design vector p."""

    def __init__(self, settings: DesignSettings = DesignSettings()):
        self.settings = settings
        self.base_robot = cc.presets.table2()
        self.model = PCSModel(self.base_robot, pieces_per_section=settings.pieces_per_section, order=2)
        n = self.n_tubes = self.base_robot.n_tubes
        self.total_lengths = np.array([t.length for t in self.base_robot.tubes])
        self.outer_diameters = np.array([t.outer_diameter for t in self.base_robot.tubes])
        # p(d) = p_fixed + S d, d = [kappa (1/m), Lc (mm)]
        p0 = self.base_robot.design_vector()
        self.p_fixed = p0.copy()
        self.selection = np.zeros((p0.size, 2 * n))
        for i in range(n):
            self.p_fixed[_WIDTH * i + _KAPPA] = 0.0
            self.p_fixed[_WIDTH * i + _LC] = 0.0
            self.p_fixed[_WIDTH * i + _LS] = self.total_lengths[i]
            self.selection[_WIDTH * i + _KAPPA, i] = 1.0
            self.selection[_WIDTH * i + _LC, n + i] = 1e-3
            self.selection[_WIDTH * i + _LS, n + i] = -1e-3
        self.table2_design = self.design_of(self.base_robot)
        self.w = self.model.encode(cc.presets.demo_actuation(), settings.loads())[1]
        self._target_function = self._build_target_function()

    # --- design <-> robot ----------------------------------------------------------------
    @staticmethod
    def table2_design_static() -> np.ndarray:
        """d of the Table 2 robot, without building a model."""
        robot = cc.presets.table2()
        return np.concatenate([[t.precurvature for t in robot.tubes], [1e3 * t.curved_length for t in robot.tubes]])

    def design_of(self, robot: cc.Robot) -> np.ndarray:
        """d = [kappa_i, Lc_i in mm] of a robot."""
        return np.concatenate([[t.precurvature for t in robot.tubes], [1e3 * t.curved_length for t in robot.tubes]])

    def design_vector(self, design):
        return self.p_fixed + self.selection @ design

    def robot_of(self, design) -> cc.Robot:
        return cc.Robot.from_design_vector(self.design_vector(np.asarray(design, dtype=float)))

    def design_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        s = self.settings
        kappa_max = 2 * s.strain_limit / self.outer_diameters
        lower = np.concatenate([np.zeros(self.n_tubes), np.full(self.n_tubes, 1e3 * s.min_curved_length)])
        upper = np.concatenate([kappa_max, 1e3 * (self.total_lengths - s.min_straight_length)])
        return lower, upper

    # --- actuation reparametrisation -----------------------------------------------------
    @staticmethod
    def beta_from(beta_outer_mm, gaps_mm):
        """beta (m) from beta_3 and the gaps [beta_1 - beta_2, beta_2 - beta_3] (mm)."""
        beta3 = beta_outer_mm
        beta2 = beta3 + gaps_mm[1]
        beta1 = beta2 + gaps_mm[0]
        return 1e-3 * ca.vertcat(beta1, beta2, beta3)

    def actuation_bounds(self):
        """(lower, upper) of [alpha (3), beta_3 (mm), gap_12 (mm), gap_23 (mm)]."""
        L, s = self.total_lengths, self.settings
        lower = np.array([-math.pi] * 3 + [0.0, 0.0, 0.0])
        upper = np.array([math.pi] * 3 + [1e3 * (L[2] - s.min_exposed_length), 1e3 * (L[0] - L[1]), 1e3 * (L[1] - L[2])])
        return lower, upper

    def actuation_variables_of(self, actuation: cc.Actuation) -> np.ndarray:
        b = 1e3 * np.asarray(actuation.beta)
        return np.concatenate([actuation.alpha, [b[2], b[0] - b[1], b[1] - b[2]]])

    def actuation_of(self, variables) -> cc.Actuation:
        v = np.asarray(variables, dtype=float).ravel()
        beta = np.asarray(self.beta_from(v[3], v[4:6])).ravel()
        return cc.Actuation(tuple(v[:3]), tuple(beta))

    # --- the per-target Function ---------------------------------------------------------
    def _build_target_function(self) -> ca.Function:
        """(z, a, d) -> (residual, tip, JtJ lower triangle) of one target, from the model's own
        residual Function, graph and shooting Jacobian Function."""
        n, nz = self.n_tubes, self.model.n_unknowns
        z = ca.MX.sym("z", nz)
        a = ca.MX.sym("a", 6)
        d = ca.MX.sym("d", 2 * n)
        q = ca.vertcat(a[0:3], self.beta_from(a[3], a[4:6]))
        p = ca.DM(self.p_fixed) + ca.DM(self.selection) @ d
        residual = self.model.residual_function(z, q, self.w, p)
        tip = self.model.graph(z, q, self.w, p)[1]
        jac = self.model.shooting_jacobian_function(z, q, self.w, p)
        jtj = jac.T @ jac
        lower = ca.vertcat(*[jtj[i, j] for i in range(nz) for j in range(i + 1)])
        function = ca.Function("design_target", [z, a, d], [residual, tip, lower], ["z", "a", "d"], ["residual", "tip", "jtj"])
        # The same expressions as SX (the graph's pieces are SX Functions under mapaccum): the
        # NLP's derivatives are then evaluated without MX overhead.
        return function.expand() if self.settings.expand else function

    def stability_margin(self, z, actuation_variables, design) -> float:
        """Smallest singular value of the shooting Jacobian (for reporting)."""
        nz = self.model.n_unknowns
        lower = np.asarray(self._target_function(z, actuation_variables, design)[2]).ravel()
        jtj = np.zeros((nz, nz))
        jtj[np.tril_indices(nz)] = lower
        jtj = jtj + np.tril(jtj, -1).T
        return float(math.sqrt(max(np.linalg.eigvalsh(jtj)[0], 0.0)))

    # --- starting point ------------------------------------------------------------------
    def initial_guess(self, progress=None):
        """For each target: the converged Table 2 solve (random actuation) whose tip is closest."""
        s = self.settings
        rng = np.random.default_rng(s.seed)
        lower, upper = self.actuation_bounds()
        loads = s.loads()
        candidates = []
        while len(candidates) < s.initial_samples:
            v = rng.uniform(lower, upper)
            if np.ptp(v[:3]) > s.max_relative_rotation:
                continue
            solution = self.model.solve(self.actuation_of(v), loads)
            if solution.converged and self.stability_margin(solution.unknowns, v, self.table2_design) > s.stability_floor:
                candidates.append((v, solution.unknowns, solution.tip_position))
            if progress is not None:
                progress()
        tips = np.array([c[2] for c in candidates])
        chosen = [candidates[int(np.argmin(np.linalg.norm(tips - t, axis=1)))] for t in s.targets()]
        return np.array([c[0] for c in chosen]), np.array([c[1] for c in chosen])

    # --- the NLP -------------------------------------------------------------------------
    def optimize(self, design_start, actuation_start, unknowns_start, free_design: bool = True) -> dict:
        """Solve the NLP from the given start; ``free_design=False`` fixes d = design_start (the
        best reachable errors of a given design)."""
        s = self.settings
        targets = s.targets()
        K, n, nz = len(targets), self.n_tubes, self.model.n_unknowns
        ntri = nz * (nz + 1) // 2
        opti = ca.Opti()
        d_lower, d_upper = self.design_bounds()
        design_start = np.asarray(design_start, dtype=float)
        if free_design:
            d = opti.variable(2 * n)
            opti.subject_to(opti.bounded(d_lower, d, d_upper))
            opti.set_initial(d, design_start)
        else:
            d = ca.DM(design_start)
        a = opti.variable(6, K)
        z = opti.variable(nz, K)
        chol = opti.variable(ntri, K)
        a_lower, a_upper = self.actuation_bounds()
        for row in range(6):
            opti.subject_to(opti.bounded(a_lower[row], a[row, :], a_upper[row]))
        for i in range(n):
            for j in range(i + 1, n):
                opti.subject_to(opti.bounded(-s.max_relative_rotation, a[i, :] - a[j, :], s.max_relative_rotation))
        mapped = self._target_function.map(K)
        residual, tip, jtj = mapped(z, a, ca.repmat(d, 1, K))
        opti.subject_to(ca.vec(residual) == 0)
        # J^T J - floor^2 I = C C^T (lower triangle), diag(C) >= 0
        tri = [(i, j) for i in range(nz) for j in range(i + 1)]
        diag_rows = [r for r, (i, j) in enumerate(tri) if i == j]
        for k in range(K):
            C = ca.MX.zeros(nz, nz)
            for r, (i, j) in enumerate(tri):
                C[i, j] = chol[r, k]
            CCt = C @ C.T
            lhs = ca.vertcat(*[jtj[r, k] - (s.stability_floor**2 if i == j else 0.0) - CCt[i, j] for r, (i, j) in enumerate(tri)])
            opti.subject_to(lhs == 0)
        opti.subject_to(ca.vec(chol[diag_rows, :]) >= 0)
        errors_mm = (tip - ca.DM(targets.T)) / 1e-3
        objective = ca.sumsqr(errors_mm)
        if free_design:
            objective += s.regularization_weight * ca.sumsqr((d - self.table2_design) / self.table2_design)
        opti.minimize(objective)
        # starting point
        opti.set_initial(a, np.asarray(actuation_start).T)
        opti.set_initial(z, np.asarray(unknowns_start).T)
        chol0 = np.zeros((ntri, K))
        for k in range(K):
            lower = np.asarray(self._target_function(unknowns_start[k], actuation_start[k], design_start)[2]).ravel()
            m = np.zeros((nz, nz))
            m[np.tril_indices(nz)] = lower
            m = m + np.tril(m, -1).T - s.stability_floor**2 * np.eye(nz)
            shift = max(0.0, 1e-6 - np.linalg.eigvalsh(m)[0])
            c = np.linalg.cholesky(m + shift * np.eye(nz))
            chol0[:, k] = [c[i, j] for i, j in tri]
        opti.set_initial(chol, chol0)
        plugin_options = {"print_time": False}
        if s.jit:
            # JIT-compile the NLP's functions (the same expressions, as C): the constraint
            # Jacobian (second derivatives of the graph, through the stability constraint)
            # dominates the run time in CasADi's virtual machine.
            plugin_options.update({"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O1"], "verbose": False}})
        opti.solver("ipopt", plugin_options, {
            "print_level": s.print_level, "max_iter": s.max_iter, "tol": s.tolerance,
            "hessian_approximation": "exact" if s.exact_hessian else "limited-memory",
            "bound_relax_factor": 0.0,
            "acceptable_tol": s.acceptable_tolerance, "acceptable_iter": 5, "sb": "yes",
        })
        start = time.perf_counter()
        try:
            solution = opti.solve()
            value = solution.value
            success = True
        except RuntimeError:
            value = opti.debug.value
            success = False
        elapsed = time.perf_counter() - start
        stats = opti.stats()
        self.last_stats = stats
        design = np.asarray(value(d) if free_design else design_start, dtype=float).ravel()
        a_opt = np.asarray(value(a)).reshape(6, K).T
        z_opt = np.asarray(value(z)).reshape(nz, K).T
        tips = np.asarray(value(tip)).reshape(3, K).T
        residual_max = float(np.max(np.abs(np.asarray(value(residual)))))
        return {
            "success": success,
            "return_status": stats.get("return_status", ""),
            "iterations": int(stats.get("iter_count", -1)),
            "time_s": elapsed,
            "objective": float(value(objective)),
            "design": design,
            "actuation_variables": a_opt,
            "unknowns": z_opt,
            "tips": tips,
            "tip_errors_m": np.linalg.norm(tips - targets, axis=1),
            "residual_max": residual_max,
            "stability_margins": np.array([self.stability_margin(z_opt[k], a_opt[k], design) for k in range(K)]),
        }


def optimize_from(start_design, settings: DesignSettings = DesignSettings(), problem: DesignProblem | None = None) -> dict:
    """One start of a multi-start design sweep: initial actuations from the Table 2 samples,
    then the free-design NLP from ``start_design``. Returns plain numbers (picklable for Dask)."""
    problem = problem or DesignProblem(settings)
    actuation_start, unknowns_start = problem.initial_guess()
    result = problem.optimize(np.asarray(start_design, dtype=float), actuation_start, unknowns_start, free_design=True)
    return {
        "start_design": np.asarray(start_design, dtype=float),
        "design": result["design"],
        "objective": result["objective"],
        "iterations": result["iterations"],
        "success": result["success"],
        "max_tip_error_m": float(np.max(result["tip_errors_m"])),
        "min_stability_margin": float(np.min(result["stability_margins"])),
    }
