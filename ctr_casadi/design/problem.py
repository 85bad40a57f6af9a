"""The design problem: ``DesignProblem`` holds the PCS model of the start robot, the free design
parameters and their map to the model's design vector (``parameters.DesignSpace``), the targets,
the loads, the bounds, the compiled kernels, the stability margins, the independent check of a
point and ``optimize`` (first solve, then the stability solves). The NLP is assembled in
``nlp.py``, its kernels in ``kernels.py``, the stopping rule in ``stopping.py``, the starts in
``starts.py``.

decision variables
    design d (``parameters.py``: the free tube fields in 1/m and mm); per target k:
    y_k = [a_k (``actuation.py``: alpha (n), beta_n, the beta gaps (mm)), z_k], z_k the PCS
    shooting unknowns.
parameters (``nlpsol`` p: changing them needs no new build)
    the targets (3 K), the model's load vector w, the regularization reference d_ref, the
    reference actuations, and the per-target kernel parameters (corridor geometry; singular
    vectors of the stability rows).
constraints (every row of a target from ONE call of ``model.graph``)
    residual(z_k, q_k, w, p(d)) = 0 -- the same graph as ``model.solve``;
    |alpha_i - alpha_j| <= max_relative_rotation for every pair of tubes;
    with a free length: tip ordering and the exposed outer tube (rows, ``actuation.py``);
    with a corridor: the smooth corridor inequality at every node of the state output;
    only in a second solve, for the targets whose stability margin came out below the floor:
    u_k^T (d residual / d z) v_k >= stability_floor;
    the design rows (strain with a free diameter, wall thickness, nesting: ``parameters.py``).
bounds (conventions.md; exact, IPOPT runs with ``bound_relax_factor = 0``)
    the actuation bounds of ``actuation.py``; the design bounds of ``parameters.py``.
objective
    sum_k |tip_k - target_k|^2 / (1 mm)^2 + regularization_weight |(d - d_ref) / r|^2.

The lean NLP and the stability margin: the first solve has no stability rows; the margin
(smallest singular value of d residual / d z) is computed at its optimum for every target;
targets below the floor get the row u^T J v >= floor (u, v the singular vectors of sigma_min
there: to first order sigma_min itself) in a second solve started from the first, re-linearised
and repeated until every margin is at or above the floor (``stability_rounds``). Putting the
margin into every solve (J^T J - sigma^2 I = C C^T) needed third derivatives of the PCS chain.
"""

from __future__ import annotations

import copy
import time
from dataclasses import replace

import numpy as np

from ..codegen.functions import compile_functions
from ..description.loads import Loads
from ..description.robot import Actuation, Robot
from ..models.pcs import PCSModel
from . import actuation, starts
from .corridor import Corridor
from .kernels import KERNEL_ROLES, TargetKernels, Variant
from .nlp import DesignNLP
from .parameters import DesignSpace
from .settings import DesignSettings

MAX_TUBES = 6


def check_targets(targets) -> np.ndarray:
    """(K, 3) finite target points [m] (ValueError naming ``targets``)."""
    try:
        points = np.asarray(targets, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"targets must be a (K, 3) array of points [m], got {targets!r}") from None
    if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] < 1:
        raise ValueError(f"targets must be a (K, 3) array of points [m] with K >= 1, got shape {points.shape}")
    if not np.all(np.isfinite(points)):
        raise ValueError("targets must be finite (no NaN or inf)")
    return points


class DesignProblem:
    """The PCS model of ``robot``, its free parameters, the targets and the kernels (built,
    compiled and loaded on first use)."""

    def __init__(self, robot: Robot, targets, free=("precurvature", "curved_length"),
                 settings: DesignSettings = DesignSettings(), loads: Loads | None = None,
                 corridor: Corridor | None = None, bounds=None):
        if not isinstance(settings, DesignSettings):
            raise ValueError(f"settings must be a DesignSettings, got {type(settings).__name__}")
        if not isinstance(robot, Robot):
            raise ValueError(f"robot must be a Robot, got {type(robot).__name__}")
        if not 1 <= robot.n_tubes <= MAX_TUBES:
            raise ValueError(f"robot must have 1 to {MAX_TUBES} tubes, got {robot.n_tubes}")
        if loads is not None and not isinstance(loads, Loads):
            raise ValueError(f"loads must be a Loads or None, got {type(loads).__name__}")
        if corridor is not None and not isinstance(corridor, Corridor):
            raise ValueError(f"corridor must be a Corridor or None, got {type(corridor).__name__}")
        self.settings, self.robot, self.corridor = settings, robot, corridor
        self.n_tubes = robot.n_tubes
        self.targets = check_targets(targets)
        self.space = DesignSpace(robot, free, settings, bounds)
        self.loads = loads if loads is not None else Loads()
        # Only as many point-force slots as the loads use: every unused slot would add an empty
        # section to the chain (Table 2: 18 k -> 13 k instructions per graph evaluation at 0 slots).
        self.model = PCSModel(robot, pieces_per_section=settings.pieces_per_section, order=2,
                              point_force_slots=len(self.loads.point_forces))
        self.w = np.asarray(self.model.load_layout.encode(self.loads), dtype=float).ravel()
        self._kernels: dict = {}
        self.builds: dict = {}
        self._sample_solver = None

    def with_settings(self, **changes) -> "DesignProblem":
        """This problem (the same model and kernel builds) with other solve settings, e.g.
        ``max_iter``; the fields that shape the model or the kernels cannot change here."""
        shaping = {"pieces_per_section", "hessian", "derivative_directions", "build"} & set(changes)
        if shaping:
            raise ValueError(f"{sorted(shaping)} shape the model or its kernels: build a new DesignProblem")
        other = copy.copy(self)
        other.settings = replace(self.settings, **changes)
        return other

    # --- design and actuation ------------------------------------------------------------
    def robot_of(self, design) -> Robot:
        return self.space.robot_of(design)

    def design_vector(self, design) -> np.ndarray:
        return self.space.design_vector(design)

    def design_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.space.lower.copy(), self.space.upper.copy()

    def actuation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) of the actuation variables in the NLP (``actuation.bounds``)."""
        return actuation.bounds([t.length for t in self.robot.tubes], self.settings, self.space.lengths_free)

    def actuation_variables_of(self, act: Actuation) -> np.ndarray:
        return actuation.variables_of(act)

    def actuation_of(self, variables) -> Actuation:
        return actuation.actuation_of(variables, self.n_tubes)

    # --- kernels -------------------------------------------------------------------------
    def variant(self, stability: bool = False) -> Variant:
        if self.corridor is None:
            return Variant(stability=stability)
        return Variant(len(self.corridor.centerline), self.corridor.open_exit, stability)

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
            parts.append(self.corridor.parameters())
        if variant.stability:
            parts += [np.asarray(u, dtype=float).ravel(), np.asarray(v, dtype=float).ravel()]
        return np.concatenate(parts) if parts else np.zeros(0)

    # --- checks at a point ---------------------------------------------------------------
    def stability_margins(self, design, actuation_variables, unknowns) -> tuple[np.ndarray, list]:
        """(sigma_min per target, [(u, v)] singular vectors) of d residual / d z at the points."""
        description, functions = self.kernels(self.variant())
        K, nz, na = len(actuation_variables), self.model.n_unknowns, description.n_a
        c = np.tile(self.kernel_parameters(self.variant())[:, None], (1, K))
        y = np.vstack([np.asarray(actuation_variables, dtype=float).T, np.asarray(unknowns, dtype=float).T])
        d = np.tile(np.asarray(design, dtype=float)[:, None], (1, K))
        _, _, jac_y, _ = functions["J"].map(K).call([y, d, np.tile(self.w[:, None], (1, K)), c])
        jac_y = np.asarray(jac_y).reshape(description.n_g + 3, K, description.n_y)
        margins, vectors = [], []
        for k in range(K):
            U, S, Vt = np.linalg.svd(jac_y[:nz, k, na:])
            margins.append(float(S[-1]))
            vectors.append((U[:, -1], Vt[-1, :]))
        return np.array(margins), vectors

    def verify_point(self, design, actuation_variables, targets=None) -> list[dict]:
        """Independent cold ``model.solve`` at every target's actuation with ``design``; the
        corridor is checked at the model's nodes (what the NLP constrains)."""
        robot = self.robot_of(design)
        targets = self.targets if targets is None else targets
        rows = []
        for k, target in enumerate(targets):
            solution = self.model.solve(self.actuation_of(actuation_variables[k]), self.loads, robot=robot)
            inside = True
            if self.corridor is not None:
                inside = bool(np.all(self.corridor.inside(solution.corners[1:])))
            rows.append({"solution": solution, "error_m": float(np.linalg.norm(solution.tip_position - target)),
                         "converged": bool(solution.converged), "inside_corridor": inside})
        return rows

    # --- solves --------------------------------------------------------------------------
    def initial_guess(self, progress=None):
        """(actuation variables K x 2n, unknowns K x n_z): each target's start (``starts.py``)."""
        return starts.initial_guess(self, progress)

    def nlp(self, stability_targets=(), stability_vectors=None, objective: str | None = None) -> DesignNLP:
        """The NLP of the targets; ``stability_targets`` get the stability row with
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
