"""The tube design problem: ``DesignProblem`` holds the PCS model of the Table 2 robot, the map
from the design d to its design vector p, the bounds, the actuation variables, the compiled
kernels, the stability margins, the independent verification and ``optimize`` (first solve, then
the stability solves). The NLP itself is assembled in ``nlp.py``, its kernels in ``kernels.py``,
the stopping rule in ``stopping.py``, the starting points in ``starts.py``.

decision variables
    design d = [kappa_1..kappa_3 (1/m), Lc_1..Lc_3 (mm)]; each tube keeps its Table 2 total
    length L_i, so Ls_i = L_i - Lc_i (diameters, moduli, density fixed);
    per target k: y_k = [alpha (3), beta_3, beta_1 - beta_2, beta_2 - beta_3 (mm), z_k], z_k the
    PCS shooting unknowns (n + 3).
parameters (``nlpsol`` p: changing them needs no new build)
    the targets (3 K), the model's load vector w, the regularization reference d_ref, the
    reference actuations, and the per-target kernel parameters (corridor geometry; singular
    vectors of the stability rows).
constraints (every row of a target from ONE call of ``model.graph``)
    residual(z_k, q_k, w, p(d)) = 0 -- the same graph as ``model.solve``;
    |alpha_i - alpha_j| <= 120 deg for every pair of tubes (away from the relative rotations near
    pi where CTRs have several stable equilibria);
    with a corridor: the smooth corridor inequality at every node of the state output;
    only in a second solve, for the targets whose stability margin came out below the floor:
    u_k^T (d residual / d z) v_k >= sigma_floor.
bounds (conventions.md; exact, IPOPT runs with ``bound_relax_factor = 0``)
    beta_3 >= 0, 0 <= beta_1 - beta_2 <= L_1 - L_2, 0 <= beta_2 - beta_3 <= L_2 - L_3 (beta
    ordering and tip ordering l_1 >= l_2 >= l_3), l_3 >= 10 mm, alpha in [-pi, pi];
    NiTi strain kappa_i OD_i / 2 <= 6 %, kappa_i >= 0; 20 mm <= Lc_i <= L_i - 30 mm.
objective
    sum_k |tip_k - target_k|^2 / (1 mm)^2 + regularization_weight * |(d - d_ref) / d_ref|^2.

The lean NLP and the stability margin. The margin is the smallest singular value of the shooting
Jacobian J = d residual / d z at each target's equilibrium (it goes to 0 at a snap). Putting it
into every solve (J^T J - sigma^2 I = C C^T) made the constraint Jacobian need second and the
Hessian third derivatives of the PCS chain (13-20x the cost per iteration; Restoration_Failed).
Here the first solve has no stability rows; the margin is computed at its optimum for every
target; targets below the floor get the row u^T J v >= floor (u, v the singular vectors of
sigma_min there: to first order sigma_min itself) in a second solve started from the first,
re-linearised and repeated until every margin is at or above the floor (``stability_rounds``).

Hessian and cost. ``hessian="exact"`` (default): the exact Hessian of the Lagrangian from the
per-target kernel H (forward-over-reverse, ~170x one graph evaluation); it dominates the cost of
an iteration (68-74 % of the solve by IPOPT's timers), then the constraint Jacobian (14-16 %).
``"limited-memory"``: IPOPT's L-BFGS (no H kernel).
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import replace

import casadi as ca
import numpy as np

import ctr_casadi as cc
from ctr_casadi.codegen.functions import compile_functions
from ctr_casadi.models.pcs import PCSModel

from . import starts
from .kernels import KERNEL_ROLES, TargetKernels, Variant
from .nlp import DesignNLP
from .settings import DesignSettings


class DesignProblem:
    """The PCS model of the Table 2 robot, the map from design d to its design vector p, and the
    kernels (built, compiled and loaded on first use)."""

    def __init__(self, settings: DesignSettings = DesignSettings()):
        if not isinstance(settings, DesignSettings):
            raise ValueError(f"settings must be a DesignSettings, got {type(settings).__name__}")
        self.settings = settings
        self.base_robot = cc.presets.table2()
        # No point-force slots: the only load is a tip force, and every unused slot would add an
        # empty section to the chain (18 k -> 13 k instructions per graph evaluation).
        self.model = PCSModel(self.base_robot, pieces_per_section=settings.pieces_per_section, order=2,
                              point_force_slots=0)
        n = self.n_tubes = self.base_robot.n_tubes
        self.total_lengths = np.array([t.length for t in self.base_robot.tubes])
        self.outer_diameters = np.array([t.outer_diameter for t in self.base_robot.tubes])
        self.p_fixed, self.selection = self._design_map()
        self.table2_design = design_of(self.base_robot)
        self.loads = settings.loads()
        self.w = np.asarray(self.model.load_layout.encode(self.loads), dtype=float).ravel()
        self._kernels: dict = {}
        self.builds: dict = {}
        self._sample_solver = None

    def _design_map(self) -> tuple[np.ndarray, np.ndarray]:
        """(p_fixed, selection): p(d) = p_fixed + selection d (kappa in 1/m, Lc in mm, Ls = L - Lc)."""
        n, layout = self.n_tubes, self.model.design_layout
        p_fixed = self.base_robot.design_vector().copy()
        selection = np.zeros((p_fixed.size, 2 * n))
        for i in range(n):
            kappa, lc, ls = (layout.index(i, k) for k in ("precurvature", "curved_length", "straight_length"))
            p_fixed[kappa] = p_fixed[lc] = 0.0
            p_fixed[ls] = self.total_lengths[i]
            selection[kappa, i] = 1.0
            selection[lc, n + i] = 1e-3
            selection[ls, n + i] = -1e-3
        return p_fixed, selection

    def with_settings(self, **changes) -> "DesignProblem":
        """This problem (the same model and kernel builds) with other solve settings, e.g.
        ``max_iter``; the fields that shape the model or the kernels cannot change here."""
        shaping = {"pieces_per_section", "corridor", "hessian", "derivative_directions", "build"} & set(changes)
        if shaping:
            raise ValueError(f"{sorted(shaping)} shape the model or its kernels: build a new DesignProblem")
        other = copy.copy(self)
        other.settings = replace(self.settings, **changes)
        return other

    # --- design <-> robot ----------------------------------------------------------------
    @staticmethod
    def table2_design_static() -> np.ndarray:
        """d of the Table 2 robot, without building a model."""
        return design_of(cc.presets.table2())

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
        """(lower, upper) of [alpha (3), beta_3 (mm), gap_12 (mm), gap_23 (mm)] in the NLP."""
        L, s = self.total_lengths, self.settings
        lower = np.array([-s.rotation_bound] * 3 + [0.0, 0.0, 0.0])
        upper = np.array([s.rotation_bound] * 3 + [1e3 * (L[2] - s.min_exposed_length), 1e3 * (L[0] - L[1]),
                                                   1e3 * (L[1] - L[2])])
        return lower, upper

    def actuation_variables_of(self, actuation: cc.Actuation) -> np.ndarray:
        b = 1e3 * np.asarray(actuation.beta)
        return np.concatenate([actuation.alpha, [b[2], b[0] - b[1], b[1] - b[2]]])

    def actuation_of(self, variables) -> cc.Actuation:
        v = np.asarray(variables, dtype=float).ravel()
        beta = np.asarray(self.beta_from(v[3], v[4:6])).ravel()
        return cc.Actuation(tuple(v[:3]), tuple(beta))

    # --- kernels -------------------------------------------------------------------------
    def variant(self, stability: bool = False) -> Variant:
        return Variant(corridor=self.settings.corridor is not None, stability=stability)

    def kernels(self, variant: Variant) -> tuple[TargetKernels, dict]:
        """(kernel description, {role: Function}) of ``variant``: compiled C loaded from the build
        cache (generated and compiled on first use), or CasADi's VM (``settings.build``)."""
        if variant not in self._kernels:
            s = self.settings
            description = TargetKernels(self, variant, s.derivative_directions)
            roles = [r for r in KERNEL_ROLES if r != "H" or s.hessian == "exact"]
            name = f"ctr_design_{variant.tag}_n{s.pieces_per_section}"
            build = compile_functions(name, {r: description.functions[r] for r in roles}, s.build)
            self.builds[variant.tag] = build
            self._kernels[variant] = (description, build.functions)
        return self._kernels[variant]

    def kernel_parameters(self, variant: Variant, u=None, v=None) -> np.ndarray:
        """The kernel parameter vector c of one target."""
        parts = []
        if variant.corridor:
            parts.append(self.settings.corridor.parameters())
        if variant.stability:
            parts += [np.asarray(u, dtype=float).ravel(), np.asarray(v, dtype=float).ravel()]
        return np.concatenate(parts) if parts else np.zeros(0)

    # --- checks at a point ---------------------------------------------------------------
    def stability_margins(self, design, actuation_variables, unknowns) -> tuple[np.ndarray, list]:
        """(sigma_min per target, [(u, v)] singular vectors) of d residual / d z at the points."""
        description, functions = self.kernels(self.variant())
        K, nz = len(actuation_variables), self.model.n_unknowns
        c = np.tile(self.kernel_parameters(self.variant())[:, None], (1, K))
        y = np.vstack([np.asarray(actuation_variables, dtype=float).T, np.asarray(unknowns, dtype=float).T])
        d = np.tile(np.asarray(design, dtype=float)[:, None], (1, K))
        _, _, jac_y, _ = functions["J"].map(K).call([y, d, np.tile(self.w[:, None], (1, K)), c])
        jac_y = np.asarray(jac_y).reshape(description.n_g + 3, K, description.n_y)
        margins, vectors = [], []
        for k in range(K):
            U, S, Vt = np.linalg.svd(jac_y[:nz, k, 6:])
            margins.append(float(S[-1]))
            vectors.append((U[:, -1], Vt[-1, :]))
        return np.array(margins), vectors

    def verify_point(self, design, actuation_variables, targets) -> list[dict]:
        """Independent cold ``model.solve`` at every target's actuation with ``design``; the
        corridor is checked at the model's nodes (what the NLP constrains)."""
        robot = self.robot_of(design)
        rows = []
        for k, target in enumerate(targets):
            solution = self.model.solve(self.actuation_of(actuation_variables[k]), self.loads, robot=robot)
            inside = True
            if self.settings.corridor is not None:
                inside = bool(np.all(self.settings.corridor.inside(solution.corners[1:])))
            rows.append({"solution": solution, "error_m": float(np.linalg.norm(solution.tip_position - target)),
                         "converged": bool(solution.converged), "inside_corridor": inside})
        return rows

    # --- solves --------------------------------------------------------------------------
    def initial_guess(self, progress=None):
        """(actuation variables K x 6, unknowns K x (n + 3)): each target's start (``starts.py``)."""
        return starts.initial_guess(self, progress)

    def nlp(self, stability_targets=(), stability_vectors=None, objective: str | None = None) -> DesignNLP:
        """The NLP of the settings' targets; ``stability_targets`` get the stability row with
        ``stability_vectors[k] = (u, v)``; ``objective`` defaults to the settings'."""
        return DesignNLP(self, tuple(stability_targets), stability_vectors or {}, objective or self.settings.objective)

    def optimize(self, design_start, actuation_start, unknowns_start, free_design: bool = True,
                 design_reference=None, label: str = "") -> dict:
        """First solve from the start, then (if any target's margin is below the floor) the
        stability solves started from it. ``free_design=False`` fixes d = design_start (the best
        reachable tips of a given design)."""
        s = self.settings
        start = time.perf_counter()
        objective = s.objective if free_design else "least-squares"
        first = self.nlp(objective=objective).solve(np.asarray(design_start, dtype=float), actuation_start,
                                                    unknowns_start, free_design, design_reference, label)
        result, runs, flagged = first, [first], {}
        for _ in range(s.stability_rounds):
            low = [k for k, m in enumerate(result["stability_margins"]) if m < s.stability_floor * (1 - 1e-9)]
            if not low:
                break
            for k in list(flagged) + low:  # new targets, and every flagged one re-linearised here
                flagged[k] = result["stability_vectors"][k]
            result = self.nlp(tuple(flagged), dict(flagged), objective).solve(
                result["design"], result["actuation_variables"], result["unknowns"], free_design, design_reference,
                f"{label or 'IPOPT'} + stability rows")
            runs.append(result)
        return combined(first, result, runs, sorted(flagged), time.perf_counter() - start)


def design_of(robot: cc.Robot) -> np.ndarray:
    """d = [kappa_i (1/m), Lc_i (mm)] of a robot."""
    return np.concatenate([[t.precurvature for t in robot.tubes], [1e3 * t.curved_length for t in robot.tubes]])


def combined(first: dict, last: dict, runs: list, stability_targets: list, elapsed: float) -> dict:
    """The last solve's result with the totals over every solve of ``optimize``."""
    out = dict(last)
    out["first_solve"] = {k: first[k] for k in ("return_status", "iterations", "time_s", "stop_reason")}
    out["first_solve_margins"] = first["stability_margins"]
    out["stability_targets"] = stability_targets
    out["solves"] = len(runs)
    out["iterations_total"] = int(sum(r["iterations"] for r in runs))
    out["time_total_s"] = elapsed
    out["ipopt_time_total_s"] = float(sum(r["time_s"] for r in runs))
    out["cpu_time_total_s"] = float(sum(r["cpu_time_s"] for r in runs))
    out["callback_time_total_s"] = float(sum(r["callback_time_s"] for r in runs))
    out["statuses"] = [r["return_status"] for r in runs]
    return out


def optimize_from(start_design, settings: DesignSettings = DesignSettings(), problem: DesignProblem | None = None) -> dict:
    """One start of a multi-start design sweep: initial actuations from the Table 2 samples,
    then the free-design NLP from ``start_design``. Every start (in this process, a process pool
    or a Dask worker) loads the same compiled kernels from the build cache: the targets, the load
    and the starting point are NLP parameters and inputs, not part of the build. Returns plain
    numbers (picklable for Dask)."""
    problem = problem or DesignProblem(settings)
    actuation_start, unknowns_start = problem.initial_guess()
    result = problem.optimize(np.asarray(start_design, dtype=float), actuation_start, unknowns_start, free_design=True)
    return {
        "start_design": np.asarray(start_design, dtype=float),
        "design": result["design"],
        "objective": result["objective"],
        "iterations": result["iterations_total"],
        "success": result["success"] or result["stop_reason"] == "reached",
        "return_status": result["return_status"],
        "stop_reason": result["stop_reason"],
        "max_tip_error_m": float(np.max(result["tip_errors_m"])),
        "min_stability_margin": float(np.min(result["stability_margins"])),
        "build": {tag: b.backend for tag, b in problem.builds.items()},
    }
