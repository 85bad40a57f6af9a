"""The tube design NLP: precurvatures and curved lengths of a three-tube robot (diameters and
moduli of the paper's Table 2) chosen so that the robot reaches a set of targets under a tip load,
each target with its own actuation; optionally with its backbone inside an access corridor.

decision variables
    design d = [kappa_1..kappa_3 (1/m), Lc_1..Lc_3 (mm)]; each tube keeps its Table 2 total
    length L_i, so Ls_i = L_i - Lc_i (diameters, moduli, density fixed);
    per target k: y_k = [alpha (3), beta_3, beta_1 - beta_2, beta_2 - beta_3 (mm), z_k], z_k the
    PCS shooting unknowns (n + 3).
parameters (``nlpsol`` p: changing them needs no new build)
    the targets (3 K), the model's load vector w, the regularization reference d_ref, and the
    per-target kernel parameters (corridor geometry; singular vectors of the stability rows).
constraints (``kernels.py``: every row from ONE call of ``model.graph`` per target)
    residual(z_k, q_k, w, p(d)) = 0 -- the same graph as ``model.solve``;
    |alpha_i - alpha_j| <= 120 deg for every pair of tubes (away from the relative rotations near
    pi where CTRs have several stable equilibria);
    with a corridor: the smooth corridor inequality at every node of the state output;
    only in a second solve, for the targets whose stability margin came out below the floor:
    u_k^T (d residual / d z) v_k >= sigma_floor (below).
bounds (conventions.md; exact, IPOPT runs with ``bound_relax_factor = 0``)
    beta_3 >= 0, 0 <= beta_1 - beta_2 <= L_1 - L_2, 0 <= beta_2 - beta_3 <= L_2 - L_3 (beta
    ordering and tip ordering l_1 >= l_2 >= l_3), l_3 >= 10 mm, alpha in [-pi, pi];
    NiTi strain kappa_i OD_i / 2 <= 6 %, kappa_i >= 0; 20 mm <= Lc_i <= L_i - 30 mm.
objective
    sum_k |tip_k - target_k|^2 / (1 mm)^2 + regularization_weight * |(d - d_ref) / d_ref|^2.

The lean NLP and the stability margin. The margin is the smallest singular value of the shooting
Jacobian J = d residual / d z at each target's equilibrium (it goes to 0 at a snap). The earlier
formulation put it into every solve as J^T J - sigma^2 I = C C^T with a Cholesky factor per
target: J inside the constraints makes the constraint Jacobian need second and the Hessian third
derivatives of the PCS chain (13-20x the cost per iteration, and IPOPT's line search broke down:
Restoration_Failed). Here the first solve has no stability rows; the margin is computed at its
optimum for every target; targets below the floor get the row u^T J v >= floor (u, v the
singular vectors of sigma_min there: to first order sigma_min itself, whose derivative at a
simple singular value is u^T dJ v) in a second solve started from the first, re-linearised and
repeated until every margin is at or above the floor (``stability_rounds``).

Hessian and cost. ``hessian="exact"`` (default): the exact Hessian of the Lagrangian, assembled
from the per-target kernel H (second derivatives of the graph: forward-over-reverse in 18
directions, ~170x the cost of one graph evaluation). It is what dominates the cost of an
iteration (68-74 % of the solve by IPOPT's timers), then the constraint Jacobian (~40x one
evaluation, 14-16 %); the objective, the rows and IPOPT's own linear algebra are a few percent.
``"limited-memory"``: IPOPT's L-BFGS (no H kernel). ``mu_strategy="adaptive"`` by default: with
IPOPT's default (monotone) barrier update the exact-Hessian NLP stalls at 32 targets (issue 11
saw it at 16 and 32); adaptive reaches every target at 8-64 (the study README's scale table).

The stopping rule (``StopRule``): IPOPT's iteration callback stops the solve (status
``User_Requested_Stop``) at the first iteration where (1) every target's NLP tip is within
``nlp_reach_tolerance`` of its target, (2) max |residual| <= ``residual_tolerance`` and the
relative-rotation rows hold, (3) the design has settled: max_i |d_i - d_i(previous)| /
max(|d_i|, 1) <= ``settle_tolerance`` for ``settle_iterations`` consecutive iterations, and (4) an
independent cold ``model.solve`` at every target's actuation with the current design lands
within ``reach_tolerance`` of the target (and inside the corridor at every node, if any). With the
design fixed, (3)-(4) are replaced by "the tips have settled" (no tip moved more than
``settle_tip_motion`` for ``settle_iterations`` iterations): the best reachable tips.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, fields

import casadi as ca
import numpy as np

import ctr_casadi as cc
from ctr_casadi.models.pcs import PCSModel

from ctr_casadi.codegen.functions import FunctionBuildSettings, compile_functions
from .corridor import Corridor
from .kernels import ALPHA_PAIRS, KERNEL_ROLES, OBJECTIVE_SCALE, TargetKernels, Variant

try:  # progress bars (tqdm becomes a dependency; without it the study runs silently)
    from tqdm import tqdm
except ImportError:  # pragma: no cover - exercised only where tqdm is missing
    tqdm = None


TARGET_SETS = ("ring", "random", "corridor")
HESSIANS = ("exact", "limited-memory")
OBJECTIVES = ("reach", "least-squares")
MU_STRATEGIES = ("monotone", "adaptive")


def _check_number(name, value, low=None, high=None, low_open=False, allow_inf=False):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if math.isnan(value) or (not allow_inf and math.isinf(value)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if low is not None and (value <= low if low_open else value < low):
        raise ValueError(f"{name} must be {'>' if low_open else '>='} {low}, got {value!r}")
    if high is not None and value > high:
        raise ValueError(f"{name} must be <= {high}, got {value!r}")


def _check_int(name, value, low, high=None):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if value < low or (high is not None and value > high):
        raise ValueError(f"{name} must be an integer in [{low}, {high if high is not None else 'inf'}], got {value!r}")


def _check_vector(name, value, length=3):
    try:
        items = [float(v) for v in value]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a sequence of {length} numbers, got {value!r}") from None
    if len(items) != length or not all(math.isfinite(v) for v in items):
        raise ValueError(f"{name} must be {length} finite numbers, got {value!r}")


@dataclass(frozen=True)
class DesignSettings:
    """The design problem: targets, load, limits, the NLP's Hessian and stopping rule."""

    pieces_per_section: int = 5
    """PCS pieces per section (order 2) of the model inside the NLP and of the verifying solve."""
    tip_force: tuple[float, float, float] = (0.0, -0.02, 0.0)
    """Point force [N] at the innermost tube's tip, base frame (0.02 N along -y: a 2 g weight
    with the robot inserted horizontally, y up). An NLP parameter: no rebuild when it changes."""
    target_set: str = "ring"
    """"ring": evenly spread in azimuth on a ring around the insertion axis, alternating in depth;
    "random": uniform in the cylinder of radius ``target_radius`` and half-height
    ``target_depth_spread`` around ``target_centre``; "corridor": on a circle beyond the exit of
    ``corridor`` (the anatomy case)."""
    target_count: int = 8
    """Number of targets K."""
    target_centre: tuple[float, float, float] = (0.0, 0.0, 0.100)
    """Centre [m] of the ring / the random region."""
    target_radius: float = 0.030
    """Radius [m] of the ring / the random region around the insertion axis (in x-y)."""
    target_depth_spread: float = 0.010
    """Ring: targets alternate between z = centre +- this [m]; random: half-height of the region."""
    target_seed: int = 0
    """Seed of the random target set."""
    corridor: Corridor | None = None
    """The access corridor (None: no corridor constraint). Required by target_set "corridor"."""
    corridor_target_distance: float = 0.030
    """"corridor" targets: distance [m] beyond the corridor exit along its tangent."""
    corridor_target_spread: float = 0.008
    """"corridor" targets: radius [m] of their circle around that point."""
    strain_limit: float = 0.06
    """Max bending strain kappa OD / 2 of the NiTi tubes (6 %, superelastic recoverable strain)."""
    min_curved_length: float = 0.020
    """Lower bound of the curved lengths Lc_i [m]."""
    min_straight_length: float = 0.030
    """Lc_i <= L_i - this [m]: straight tube kept for the actuation unit."""
    min_exposed_length: float = 0.010
    """l_3 = L_3 - beta_3 >= this [m] (the outer tube sticks out of the base plate)."""
    max_relative_rotation: float = 2 * math.pi / 3
    """|alpha_i - alpha_j| <= this [rad] for every pair of tubes (a general constraint row)."""
    stability_floor: float = 0.2
    """Floor on the smallest singular value of the shooting Jacobian at every target's optimum."""
    stability_rounds: int = 3
    """Second solves (re-linearised stability rows) at most, after the first."""
    regularization_weight: float = 1e-3
    """Weight of |(d - d_ref) / d_ref|^2 in the objective (tip errors in mm^2); d_ref = Table 2."""
    actuation_regularization: float = 0.0
    """Weight of |(a_k - a_start_k) / (1 rad, 10 mm)|^2 per target (0: none)."""
    objective: str = "least-squares"
    """The design NLP: "least-squares" (the sum of squared tip errors plus the regularization) or
    "reach" (tip = target as constraints, the regularization alone as objective; measured at 8
    targets: it wanders to designs with margins near 0 and does not converge in 300 iterations).
    The fixed-design comparison always uses "least-squares" (its targets may be out of reach)."""
    scale_design: bool = False
    """NLP design variables relative to the Table 2 design instead of (1/m, mm). Measured at 8
    targets (monotone barrier): relative variables reach a worse local optimum (one target 0.7 mm
    off after 400 iterations); (1/m, mm) converge (Solve_Succeeded, 205 iterations)."""
    hessian: str = "exact"
    """"exact" (assembled from the per-target kernels) or "limited-memory" (IPOPT's L-BFGS)."""
    mu_strategy: str = "adaptive"
    """IPOPT barrier update: "adaptive" (reaches every target at 8-64 targets, ring and random:
    the study README's scale table) or "monotone" (IPOPT's default: at 32 targets it ran into the
    400-iteration limit with the targets 0.027 mm off)."""
    max_iter: int = 400
    """IPOPT iteration limit."""
    tolerance: float = 1e-6
    """IPOPT tol (objective in mm^2)."""
    acceptable_tolerance: float = 1e-4
    """IPOPT acceptable_tol (five consecutive iterates this good also stop it)."""
    stop_rule: bool = True
    """Stop by the stopping rule (module docstring) instead of IPOPT's own convergence test."""
    nlp_reach_tolerance: float = 1e-5
    """Stopping rule (1): max NLP tip error [m] (a tenth of ``reach_tolerance``)."""
    reach_tolerance: float = 1e-4
    """A target counts as reached when an independent cold solve lands this close [m]."""
    residual_tolerance: float = 1e-4
    """Stopping rule (2): max |residual| of the NLP's equilibria [1/m] (moments over EI_1 and
    torsions: a residual r moves the tip by ~ l_1^2 |J^-1 r| ~ 0.05 r m, 5e-6 m at 1e-4; IPOPT's
    iterates carry 1e-6-1e-4 while it polishes; the cold solve of rule (4) is the real check)."""
    settle_tolerance: float = 5e-3
    """Stopping rule (3): max relative design change per iteration (0.5 %: the iterations after
    the targets are reached move the design by ~0.1-1 % each while they polish the 1e-3
    regularization; 1e-4 is met only a few iterations before IPOPT's own convergence)."""
    settle_iterations: int = 3
    """Stopping rule (3): consecutive settled iterations required."""
    settle_tip_motion: float = 1e-7
    """Fixed design: max tip motion [m] per iteration that counts as settled."""
    initial_samples: int = 200
    """Random Table 2 actuations solved to pick each target's starting actuation (the closest tip)."""
    seed: int = 0
    """Seed of those samples."""
    build: FunctionBuildSettings = field(default_factory=FunctionBuildSettings)
    """How the kernels are compiled (C once, cached by hash; or CasADi's virtual machine)."""
    derivative_directions: int = 1
    """Directions per generated derivative of the graph (``max_num_dir``): 1 gives the smallest C
    (0.56 MB, -O1 in ~10 s) at a Hessian ~25 % slower than 6 (1.7 MB, 40 s)."""
    threads: int = 1
    """Threads of the kernels' map over targets (``Function.map(K, "thread", threads)``)."""
    print_level: int = 0
    """IPOPT print_level (0: silent)."""
    progress: bool = False
    """A tqdm progress bar of IPOPT's iterations (needs tqdm)."""

    def __post_init__(self):
        _check_int("pieces_per_section", self.pieces_per_section, 1, 50)
        _check_vector("tip_force", self.tip_force)
        if self.target_set not in TARGET_SETS:
            raise ValueError(f"target_set must be one of {', '.join(TARGET_SETS)}, got {self.target_set!r}")
        _check_int("target_count", self.target_count, 1, 512)
        _check_vector("target_centre", self.target_centre)
        _check_number("target_radius", self.target_radius, 0.0)
        _check_number("target_depth_spread", self.target_depth_spread, 0.0)
        _check_int("target_seed", self.target_seed, 0)
        if self.corridor is not None and not isinstance(self.corridor, Corridor):
            raise ValueError(f"corridor must be a Corridor or None, got {type(self.corridor).__name__}")
        if self.target_set == "corridor" and self.corridor is None:
            raise ValueError('corridor must be set for target_set "corridor"')
        _check_number("corridor_target_distance", self.corridor_target_distance, 0.0)
        _check_number("corridor_target_spread", self.corridor_target_spread, 0.0)
        _check_number("strain_limit", self.strain_limit, 0.0, 0.2, low_open=True)
        _check_number("min_curved_length", self.min_curved_length, 0.0, low_open=True)
        _check_number("min_straight_length", self.min_straight_length, 0.0)
        _check_number("min_exposed_length", self.min_exposed_length, 0.0)
        _check_number("max_relative_rotation", self.max_relative_rotation, 0.0, 2 * math.pi, low_open=True)
        _check_number("stability_floor", self.stability_floor, 0.0)
        _check_int("stability_rounds", self.stability_rounds, 0, 20)
        _check_number("regularization_weight", self.regularization_weight, 0.0)
        _check_number("actuation_regularization", self.actuation_regularization, 0.0)
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}, got {self.objective!r}")
        if self.hessian not in HESSIANS:
            raise ValueError(f"hessian must be one of {', '.join(HESSIANS)}, got {self.hessian!r}")
        if self.mu_strategy not in MU_STRATEGIES:
            raise ValueError(f"mu_strategy must be one of {', '.join(MU_STRATEGIES)}, got {self.mu_strategy!r}")
        _check_int("max_iter", self.max_iter, 0)
        for name in ("tolerance", "acceptable_tolerance", "nlp_reach_tolerance", "reach_tolerance",
                     "residual_tolerance", "settle_tolerance", "settle_tip_motion"):
            _check_number(name, getattr(self, name), 0.0, low_open=True)
        if not isinstance(self.scale_design, bool):
            raise ValueError(f"scale_design must be True or False, got {self.scale_design!r}")
        if not isinstance(self.stop_rule, bool):
            raise ValueError(f"stop_rule must be True or False, got {self.stop_rule!r}")
        if not isinstance(self.progress, bool):
            raise ValueError(f"progress must be True or False, got {self.progress!r}")
        _check_int("settle_iterations", self.settle_iterations, 1, 100)
        _check_int("initial_samples", self.initial_samples, 1)
        _check_int("seed", self.seed, 0)
        if not isinstance(self.build, FunctionBuildSettings):
            raise ValueError(f"build must be a FunctionBuildSettings, got {type(self.build).__name__}")
        _check_int("derivative_directions", self.derivative_directions, 1, 64)
        _check_int("threads", self.threads, 1, 64)
        _check_int("print_level", self.print_level, 0, 12)

    def targets(self) -> np.ndarray:
        """(K, 3) target points [m]."""
        K = self.target_count
        centre = np.asarray(self.target_centre, dtype=float)
        if self.target_set == "ring":
            k = np.arange(K)
            phi = 2 * np.pi * k / K
            return np.column_stack([
                centre[0] + self.target_radius * np.cos(phi),
                centre[1] + self.target_radius * np.sin(phi),
                centre[2] + self.target_depth_spread * np.where(k % 2 == 0, -1.0, 1.0),
            ])
        if self.target_set == "random":
            rng = np.random.default_rng(self.target_seed)
            radius = self.target_radius * np.sqrt(rng.uniform(0.0, 1.0, K))  # uniform in the disc
            phi = rng.uniform(0.0, 2 * np.pi, K)
            depth = rng.uniform(-1.0, 1.0, K) * self.target_depth_spread
            return np.column_stack([centre[0] + radius * np.cos(phi), centre[1] + radius * np.sin(phi), centre[2] + depth])
        return self.corridor.targets_beyond(K, self.corridor_target_distance, self.corridor_target_spread)

    def loads(self) -> cc.Loads:
        return cc.Loads(tip_forces={0: self.tip_force})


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
        p0 = self.base_robot.design_vector()
        self.p_fixed = p0.copy()
        self.selection = np.zeros((p0.size, 2 * n))
        layout = self.model.design_layout
        for i in range(n):
            kappa, lc, ls = (layout.index(i, k) for k in ("precurvature", "curved_length", "straight_length"))
            self.p_fixed[kappa] = 0.0
            self.p_fixed[lc] = 0.0
            self.p_fixed[ls] = self.total_lengths[i]
            self.selection[kappa, i] = 1.0
            self.selection[lc, n + i] = 1e-3
            self.selection[ls, n + i] = -1e-3
        self.table2_design = self.design_of(self.base_robot)
        self.loads = settings.loads()
        self.w = np.asarray(self.model.load_layout.encode(self.loads), dtype=float).ravel()
        self._kernels: dict = {}
        self.builds: dict = {}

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
            self._kernels[variant] = (description, {r: build.functions[r] for r in roles})
        return self._kernels[variant]

    def kernel_parameters(self, variant: Variant, u=None, v=None) -> np.ndarray:
        """The kernel parameter vector c of one target."""
        parts = []
        if variant.corridor:
            parts.append(self.settings.corridor.parameters())
        if variant.stability:
            parts += [np.asarray(u, dtype=float).ravel(), np.asarray(v, dtype=float).ravel()]
        return np.concatenate(parts) if parts else np.zeros(0)

    # --- starting point ------------------------------------------------------------------
    def sample_solver(self):
        """The generated C solve of the model (``ctr_casadi.codegen``, cached by its own hash) for
        the starting-point samples, or None when the kernels run in the VM (no compiler)."""
        if not hasattr(self, "_sample_solver"):
            self._sample_solver = None
            build = self.settings.build
            if build.backend != "vm" and build.resolved_compiler() is not None:
                from ctr_casadi import codegen

                # No lock: generate stages each build in a folder of its own and publishes it by
                # one atomic rename, so parallel sweep workers end with one build.
                self._sample_solver = codegen.generate(
                    self.model, with_jacobians=False, with_warm_step=False, compiler=build.resolved_compiler(),
                    cflags=build.resolved_cflags(), out_dir=build.directory())
        return self._sample_solver

    def sample_actuations(self) -> np.ndarray:
        """The random actuation variables of the starting-point samples (|alpha_i - alpha_j| <= the
        bound), ``initial_samples`` of them (seeded)."""
        s = self.settings
        rng = np.random.default_rng(s.seed)
        lower, upper = self.actuation_bounds()
        samples = []
        while len(samples) < s.initial_samples:
            v = rng.uniform(lower, upper)
            if np.ptp(v[:3]) <= s.max_relative_rotation:
                samples.append(v)
        return np.array(samples)

    def initial_guess(self, progress=None):
        """For each target: the converged, stable Table 2 equilibrium (random actuation) whose tip
        is closest. The samples are solved unloaded, then under the load from the unloaded
        unknowns (one batch of generated C each; the same roots as the cold ``model.solve``,
        checked on 200 samples: max tip difference 4e-12 m), or by ``model.solve`` in the VM."""
        s = self.settings
        samples = self.sample_actuations()
        actuations = [self.actuation_of(v) for v in samples]
        solver = self.sample_solver()
        if solver is not None:
            from ctr_casadi.apps.batch import solve_batch

            unloaded = solve_batch(solver, actuations, None, threads=s.threads)
            loaded = solve_batch(solver, actuations, self.loads, guesses=unloaded.unknowns, threads=s.threads)
            converged = unloaded.converged & loaded.converged
            unknowns, tips = loaded.unknowns, loaded.tip_position
            if progress is not None:
                progress(len(samples))
        else:
            converged, unknowns, tips = [], [], []
            for actuation in actuations:
                solution = self.model.solve(actuation, self.loads)
                converged.append(solution.converged)
                unknowns.append(solution.unknowns)
                tips.append(solution.tip_position)
                if progress is not None:
                    progress(1)
            converged, unknowns, tips = np.array(converged), np.array(unknowns), np.array(tips)
        keep = np.flatnonzero(converged & np.all(np.isfinite(unknowns), axis=1))
        margins, _ = self.stability_margins(self.table2_design, samples[keep], unknowns[keep])
        keep = keep[margins > s.stability_floor]
        if keep.size == 0:
            raise RuntimeError("no converged, stable starting sample: raise initial_samples")
        chosen = [keep[int(np.argmin(np.linalg.norm(tips[keep] - t, axis=1)))] for t in s.targets()]
        return samples[chosen].copy(), unknowns[chosen].copy()

    # --- the NLP -------------------------------------------------------------------------
    def nlp(self, stability_targets=(), stability_vectors=None, objective: str | None = None) -> "DesignNLP":
        """The NLP of the settings' targets; ``stability_targets`` get the stability row with
        ``stability_vectors[k] = (u, v)``; ``objective`` defaults to the settings'."""
        return DesignNLP(self, tuple(sorted(stability_targets)), stability_vectors or {},
                         objective or self.settings.objective)

    def stability_margins(self, design, actuation_variables, unknowns) -> tuple[np.ndarray, list]:
        """(sigma_min per target, [(u, v)] singular vectors) of d residual / d z at the points."""
        description, functions = self.kernels(self.variant())
        K = len(actuation_variables)
        nz = self.model.n_unknowns
        c = np.tile(self.kernel_parameters(self.variant())[:, None], (1, K))
        y = np.vstack([np.asarray(actuation_variables, dtype=float).T, np.asarray(unknowns, dtype=float).T])
        _, _, jac_y, _ = functions["J"].map(K).call([y, np.tile(np.asarray(design, dtype=float)[:, None], (1, K)),
                                                    np.tile(self.w[:, None], (1, K)), c])
        jac_y = np.asarray(jac_y).reshape(description.n_g + 3, K, description.n_y)
        margins, vectors = [], []
        for k in range(K):
            jz = jac_y[:nz, k, 6:]
            U, S, Vt = np.linalg.svd(jz)
            margins.append(float(S[-1]))
            vectors.append((U[:, -1], Vt[-1, :]))
        return np.array(margins), vectors

    def verify_point(self, design, actuation_variables, targets) -> list[dict]:
        """Independent cold ``model.solve`` at every target's actuation with ``design``."""
        robot = self.robot_of(design)
        rows = []
        for k, target in enumerate(targets):
            actuation = self.actuation_of(actuation_variables[k])
            solution = self.model.solve(actuation, self.loads, robot=robot)
            error = float(np.linalg.norm(solution.tip_position - target))
            inside = True
            if self.settings.corridor is not None:
                inside = bool(np.all(self.settings.corridor.inside(solution.corners[1:])))
            rows.append({"solution": solution, "error_m": error, "converged": bool(solution.converged),
                         "inside_corridor": inside})
        return rows

    def optimize(self, design_start, actuation_start, unknowns_start, free_design: bool = True,
                 design_reference=None) -> dict:
        """First solve from the start, then (if any target's margin is below the floor) the
        stability solves started from it. ``free_design=False`` fixes d = design_start (the best
        reachable tips of a given design)."""
        s = self.settings
        design_start = np.asarray(design_start, dtype=float)
        start = time.perf_counter()
        objective = s.objective if free_design else "least-squares"
        first = self.nlp(objective=objective).solve(design_start, actuation_start, unknowns_start, free_design,
                                                    design_reference)
        result, runs = first, [first]
        flagged: dict = {}
        for _ in range(s.stability_rounds):
            low = [k for k, m in enumerate(result["stability_margins"]) if m < s.stability_floor * (1 - 1e-9)]
            if not low:
                break
            for k in list(flagged) + low:  # new targets, and every flagged one re-linearised here
                flagged[k] = result["stability_vectors"][k]
            result = self.nlp(tuple(flagged), dict(flagged), objective).solve(
                result["design"], result["actuation_variables"], result["unknowns"], free_design, design_reference)
            runs.append(result)
        out = dict(result)
        out["first_solve"] = {k: first[k] for k in ("return_status", "iterations", "time_s", "stop_reason")}
        out["first_solve_margins"] = first["stability_margins"]
        out["stability_targets"] = sorted(flagged)
        out["solves"] = len(runs)
        out["iterations_total"] = int(sum(r["iterations"] for r in runs))
        out["time_total_s"] = time.perf_counter() - start
        out["ipopt_time_total_s"] = float(sum(r["time_s"] for r in runs))
        out["callback_time_total_s"] = float(sum(r["callback_time_s"] for r in runs))
        out["statuses"] = [r["return_status"] for r in runs]
        return out


class StopRule(ca.Callback):
    """IPOPT's iteration callback: the stopping rule of the module docstring, a progress bar and
    a per-iteration history. Returns 1 (stop: User_Requested_Stop) when the rule is met."""

    def __init__(self, nlp: "DesignNLP", free_design: bool):
        ca.Callback.__init__(self)
        self.nlp = nlp
        self.free_design = free_design
        self.settings = nlp.problem.settings
        self.reset(None)
        self.construct("design_stop_rule", {})

    def reset(self, parameters) -> None:
        self.parameters = parameters
        self.iteration = -1
        self.history: list[dict] = []
        self.settled = 0
        self.previous_design = None
        self.previous_tips = None
        self.met = ""
        self.first_reached_iteration = None
        self.verifications = 0
        self.time_s = 0.0
        self.next_verification = 0
        self.bar = None

    # casadi.Callback interface (the nlpsol outputs x, f, g, lam_x, lam_g, lam_p)
    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "stop"

    def get_sparsity_in(self, i):
        name = ca.nlpsol_out(i)
        sizes = {"x": self.nlp.n_x, "lam_x": self.nlp.n_x, "g": self.nlp.n_g, "lam_g": self.nlp.n_g,
                 "lam_p": self.nlp.n_p}
        if name == "f":
            return ca.Sparsity.dense(1, 1)
        return ca.Sparsity.dense(sizes[name], 1)

    def eval(self, arg):
        started = time.perf_counter()
        try:
            return [self._check(np.asarray(arg[0], dtype=float).ravel(), float(arg[1]), np.asarray(arg[2], dtype=float).ravel())]
        finally:
            self.time_s += time.perf_counter() - started

    def _check(self, x, f, g) -> float:
        s, nlp = self.settings, self.nlp
        self.iteration += 1
        design, actuations, _ = nlp.unpack(x)
        tips = nlp.tips(x, self.parameters)
        errors = np.linalg.norm(tips - nlp.targets, axis=1)
        residual = float(np.max(np.abs(g[nlp.residual_rows]))) if nlp.residual_rows.size else 0.0
        rotation_ok = bool(np.all(np.abs(g[nlp.rotation_rows]) <= s.max_relative_rotation + 1e-9))
        extra_ok = nlp.extra_rows_ok(g)
        if self.previous_design is None or not self.free_design:
            change = 0.0
        else:
            change = float(np.max(np.abs(design - self.previous_design) / np.maximum(np.abs(design), 1.0)))
        motion = np.inf if self.previous_tips is None else float(np.max(np.linalg.norm(tips - self.previous_tips, axis=1)))
        self.previous_design, self.previous_tips = design.copy(), tips.copy()
        reached = bool(np.all(errors <= s.nlp_reach_tolerance)) and residual <= s.residual_tolerance and rotation_ok and extra_ok
        if reached and self.first_reached_iteration is None:
            self.first_reached_iteration = self.iteration
        if self.free_design:
            self.settled = self.settled + 1 if (reached and self.iteration > 0 and change <= s.settle_tolerance) else 0
        else:
            feasible = residual <= s.residual_tolerance and rotation_ok and extra_ok
            self.settled = self.settled + 1 if (feasible and motion <= s.settle_tip_motion) else 0
        self.history.append({"iteration": self.iteration, "objective": f, "max_tip_error_mm": 1e3 * float(errors.max()),
                             "residual_max": residual, "design_change": change, "tip_motion_mm": 1e3 * motion})
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix_str(f"max tip error {1e3 * errors.max():.3g} mm, residual {residual:.1e}")
        if not s.stop_rule or self.settled < s.settle_iterations:
            return 0.0
        if not self.free_design:
            self.met = "settled"
            return 1.0
        if self.iteration < self.next_verification:
            return 0.0
        self.verifications += 1
        rows = nlp.problem.verify_point(design, actuations, nlp.targets)
        if all(r["converged"] and r["error_m"] <= s.reach_tolerance and r["inside_corridor"] for r in rows):
            self.met = "reached"
            return 1.0
        self.next_verification = self.iteration + s.settle_iterations
        return 0.0


class DesignNLP:
    """One NLP (targets, kernel groups) for ``nlpsol``, with its gradient, constraint Jacobian and
    Hessian of the Lagrangian assembled by hand from the mapped per-target kernels (CasADi cannot
    differentiate through a compiled kernel; the assembly also keeps the block structure exact).

    ``objective="reach"`` (the design NLP): tip_k = target_k are constraints (3 rows per target)
    and the objective is the regularization alone -- the design closest to the reference that
    reaches every target. ``"least-squares"``: sum_k SCALE |tip_k - target_k|^2 + regularization
    (the best reachable tips of a fixed design, where "reach" would be infeasible)."""

    def __init__(self, problem: DesignProblem, stability_targets: tuple, stability_vectors: dict,
                 objective: str = "reach"):
        if objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}")
        self.problem = problem
        self.objective = objective
        reach = objective == "reach"
        s = problem.settings
        self.targets = s.targets()
        K = self.K = len(self.targets)
        self.stability_targets = stability_targets
        base_variant, stab_variant = problem.variant(False), problem.variant(True)
        groups = [(base_variant, [k for k in range(K) if k not in stability_targets])]
        if stability_targets:
            groups.append((stab_variant, list(stability_targets)))
        groups = [(v, idx) for v, idx in groups if idx]
        description, _ = problem.kernels(base_variant)
        ny, nd, nw = description.n_y, description.n_d, description.n_w
        self.n_y, self.n_d = ny, nd
        self.n_x = nd + ny * K
        # parameters: targets (3 K), w, d_ref, the reference actuations (6 K) of the actuation
        # regularization (the starting actuations), then each group's kernel parameters (n_c x K_g)
        self.group_info = []
        self.p_slices = {"targets": slice(0, 3 * K), "w": slice(3 * K, 3 * K + nw),
                         "d_ref": slice(3 * K + nw, 3 * K + nw + nd),
                         "a_ref": slice(3 * K + nw + nd, 3 * K + nw + nd + 6 * K)}
        n_p = 3 * K + nw + nd + 6 * K
        for variant, idx in groups:
            desc, functions = problem.kernels(variant)
            self.group_info.append((variant, idx, desc, functions, n_p))
            n_p += desc.n_c * len(idx)
        self.n_p = n_p
        self.parameter_values = self._parameters(stability_vectors)
        x = ca.MX.sym("x", self.n_x)
        p = ca.MX.sym("p", self.n_p)
        # The NLP's design variables are relative to the Table 2 design (x_d = d / d_scale):
        # with d in (1/m, mm) the regularization's curvature on Lc was 2e-7, far below IPOPT's
        # inertia regularization, and the design crawled for hundreds of iterations.
        self.design_scale = scale = (np.asarray(problem.table2_design, dtype=float) if s.scale_design
                                     else np.ones(nd))
        S = ca.diag(scale)
        d = ca.DM(scale) * x[:nd]
        Y = ca.reshape(x[nd:], ny, K)
        T = ca.reshape(p[self.p_slices["targets"]], 3, K)
        w = p[self.p_slices["w"]]
        d_ref = p[self.p_slices["d_ref"]]
        A_ref = ca.reshape(p[self.p_slices["a_ref"]], 6, K)
        lam_f = ca.MX.sym("lam_f")
        # rows per target: its group's kernel rows (+ 3 tip rows for "reach"), targets in order
        size = {k: desc.n_g + (3 if reach else 0) for variant, idx, desc, _, _ in self.group_info for k in idx}
        offsets = np.concatenate([[0], np.cumsum([size[k] for k in range(K)])]).astype(int)
        self.row_offsets = offsets
        self.n_g = int(offsets[-1])
        lam_g = ca.MX.sym("lam_g", self.n_g)
        kinds: dict[str, list] = {"residual": [], "rotation": [], "corridor": [], "stability": [], "tip": []}
        for variant, idx, desc, _, _ in self.group_info:
            for k in idx:
                o = offsets[k]
                for name, (a, b) in desc.rows.items():
                    kinds[name] += list(range(o + a, o + b))
                if reach:
                    kinds["tip"] += list(range(o + desc.n_g, o + desc.n_g + 3))
        self.residual_rows, self.rotation_rows, self.corridor_rows, self.stability_rows, self.tip_rows = (
            np.array(kinds[n], dtype=int) for n in ("residual", "rotation", "corridor", "stability", "tip"))

        def mapped(functions, role, count):
            f = functions[role]
            return f.map(count, "thread", s.threads) if s.threads > 1 else f.map(count)

        g_parts, tip_parts, grad_y_parts, jac_parts, hess_parts = {}, {}, {}, {}, {}
        obj_parts, grad_d, h_dd_total = [], 0, 0
        for variant, idx, desc, functions, c_offset in self.group_info:
            Kg, m = len(idx), desc.n_g
            Yg = ca.horzcat(*[Y[:, k] for k in idx])
            Tg = ca.horzcat(*[T[:, k] for k in idx])
            Cg = ca.reshape(p[c_offset : c_offset + desc.n_c * Kg], desc.n_c, Kg)
            Dg, Wg = ca.repmat(d, 1, Kg), ca.repmat(w, 1, Kg)
            gk, tipk = mapped(functions, "E", Kg)(Yg, Dg, Wg, Cg)
            _, _, jy, jd = mapped(functions, "J", Kg)(Yg, Dg, Wg, Cg)
            rows = m + 3 if reach else m  # J has the tip rows after g's
            for j, k in enumerate(idx):
                g_parts[k] = ca.vertcat(gk[:, j], tipk[:, j] - Tg[:, j]) if reach else gk[:, j]
                tip_parts[k] = tipk[:, j]
                jac_parts[k] = (jy[:rows, j * ny : (j + 1) * ny], jd[:rows, j * nd : (j + 1) * nd] @ S)
            if not reach:
                obj, gy, gd = mapped(functions, "G", Kg)(Yg, Dg, Wg, Cg, Tg)
                grad_d = grad_d + ca.sum2(gd) * scale
                obj_parts.append(ca.sum2(obj))
                for j, k in enumerate(idx):
                    grad_y_parts[k] = gy[:, j]
            if s.hessian == "exact":
                lam = ca.horzcat(*[lam_g[offsets[k] : offsets[k] + m] for k in idx])
                if reach:
                    sigma = ca.MX.zeros(1, Kg)
                    mu = ca.horzcat(*[lam_g[offsets[k] + m : offsets[k] + m + 3] for k in idx])
                else:
                    sigma, mu = ca.repmat(lam_f, 1, Kg), ca.MX.zeros(3, Kg)
                hyy, hyd, hdd = mapped(functions, "H", Kg)(Yg, Dg, Wg, Cg, Tg, sigma, lam, mu)
                h_dd_total = h_dd_total + S @ ca.reshape(ca.sum2(ca.reshape(hdd, nd * nd, Kg)), nd, nd) @ S
                for j, k in enumerate(idx):
                    hess_parts[k] = (hyy[:, j * ny : (j + 1) * ny], hyd[:, j * nd : (j + 1) * nd] @ S)
        g = ca.vertcat(*[g_parts[k] for k in range(K)])
        tips = ca.horzcat(*[tip_parts[k] for k in range(K)])
        # Regularization of the design, and of the actuations: w_a |(a_k - a_ref_k) / a_scale|^2
        # (a_scale: 1 rad, 10 mm) picks one of the actuations that reach a target equally well
        # (6 actuations for 3 tip coordinates: a 3-D set of them), where the objective is flat.
        regularization = s.regularization_weight * ca.sumsqr((d - d_ref) / d_ref)
        a_scale = ca.DM([1.0, 1.0, 1.0, 10.0, 10.0, 10.0])
        A = Y[:6, :]
        a_weight = ca.repmat(s.actuation_regularization / a_scale**2, 1, K)
        regularization = regularization + ca.sum1(ca.sum2(a_weight * (A - A_ref) ** 2))
        reg_grad = 2 * s.regularization_weight * (d - d_ref) / d_ref**2 * scale
        a_grad = 2 * a_weight * (A - A_ref)
        if reach:
            f = regularization
            f_from_grad = regularization
            grad_y_parts = {k: ca.MX(ny, 1) for k in range(K)}
        else:
            f = OBJECTIVE_SCALE * ca.sumsqr(tips - T) + regularization
            f_from_grad = sum(obj_parts) + regularization
        grad = ca.vertcat(grad_d + reg_grad,
                          *[grad_y_parts[k] + ca.vertcat(a_grad[:, k], ca.MX(ny - 6, 1)) for k in range(K)])
        jac = ca.vertcat(*[ca.horzcat(jac_parts[k][1], ca.MX(size[k], ny * k), jac_parts[k][0],
                                      ca.MX(size[k], ny * (K - k - 1))) for k in range(K)])
        self.functions = {"tips": ca.Function("design_tips", [x, p], [tips, g], ["x", "p"], ["tips", "g"])}
        options = {"grad_f": ca.Function("design_grad_f", [x, p], [f_from_grad, grad], ["x", "p"], ["f", "grad_f_x"]),
                   "jac_g": ca.Function("design_jac_g", [x, p], [g, jac], ["x", "p"], ["g", "jac_g_x"])}
        if s.hessian == "exact":
            reg_hess = ca.diag(2 * s.regularization_weight * lam_f * scale**2 / d_ref**2)
            top = [ca.triu(h_dd_total + reg_hess)] + [hess_parts[k][1].T for k in range(K)]
            blocks = [ca.horzcat(*top)]
            for k in range(K):
                hyy = hess_parts[k][0] + ca.diagcat(ca.diag(2 * lam_f * a_weight[:, k]), ca.MX(ny - 6, ny - 6))
                blocks.append(ca.horzcat(ca.MX(ny, nd + ny * k), ca.triu(hyy), ca.MX(ny, ny * (K - k - 1))))
            options["hess_lag"] = ca.Function("design_hess_lag", [x, p, lam_f, lam_g], [ca.vertcat(*blocks)],
                                              ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
        self.nlp_dict = {"x": x, "p": p, "f": f, "g": g}
        self.derivative_options = options

    # --- numbers -------------------------------------------------------------------------
    def _parameters(self, stability_vectors: dict) -> np.ndarray:
        problem = self.problem
        parts = [self.targets.T.ravel(order="F"), problem.w, problem.table2_design, np.zeros(6 * self.K)]
        for variant, idx, desc, _, _ in self.group_info:
            for k in idx:
                u, v = stability_vectors.get(k, (None, None))
                parts.append(problem.kernel_parameters(variant, u, v))
        return np.concatenate(parts)

    def bounds(self, design_start, free_design: bool):
        problem, s = self.problem, self.problem.settings
        d_lower, d_upper = problem.design_bounds()
        if not free_design:
            d_lower = d_upper = np.asarray(design_start, dtype=float)
        a_lower, a_upper = problem.actuation_bounds()
        nz = problem.model.n_unknowns
        y_lower = np.concatenate([a_lower, np.full(nz, -np.inf)])
        y_upper = np.concatenate([a_upper, np.full(nz, np.inf)])
        lbx = np.concatenate([d_lower / self.design_scale, np.tile(y_lower, self.K)])
        ubx = np.concatenate([d_upper / self.design_scale, np.tile(y_upper, self.K)])
        lbg = np.zeros(self.n_g)
        ubg = np.zeros(self.n_g)
        lbg[self.rotation_rows] = -s.max_relative_rotation
        ubg[self.rotation_rows] = s.max_relative_rotation
        lbg[self.corridor_rows] = -np.inf
        lbg[self.stability_rows] = s.stability_floor
        ubg[self.stability_rows] = np.inf
        return lbx, ubx, lbg, ubg

    def pack(self, design, actuations, unknowns) -> np.ndarray:
        Y = np.vstack([np.asarray(actuations, dtype=float).T, np.asarray(unknowns, dtype=float).T])
        return np.concatenate([np.asarray(design, dtype=float).ravel() / self.design_scale, Y.ravel(order="F")])

    def unpack(self, x):
        x = np.asarray(x, dtype=float).ravel()
        Y = x[self.n_d :].reshape(self.K, self.n_y)
        return x[: self.n_d] * self.design_scale, Y[:, :6].copy(), Y[:, 6:].copy()

    def tips(self, x, parameters=None) -> np.ndarray:
        parameters = self.parameter_values if parameters is None else parameters
        return np.asarray(self.functions["tips"](x, parameters)[0]).T

    def extra_rows_ok(self, g) -> bool:
        s = self.problem.settings
        ok = True
        if self.corridor_rows.size:
            ok = ok and bool(np.all(g[self.corridor_rows] <= 1e-9))
        if self.stability_rows.size:
            ok = ok and bool(np.all(g[self.stability_rows] >= s.stability_floor - 1e-9))
        return ok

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
              design_reference=None) -> dict:
        """IPOPT from the given point (a second solve starts at the first one's optimum; IPOPT
        initialises its multipliers afresh)."""
        problem, s = self.problem, self.problem.settings
        parameters = self.parameter_values.copy()
        if design_reference is not None:
            parameters[self.p_slices["d_ref"]] = np.asarray(design_reference, dtype=float)
        parameters[self.p_slices["a_ref"]] = np.asarray(actuation_start, dtype=float).ravel()
        callback = StopRule(self, free_design)
        callback.reset(parameters)
        if s.progress and tqdm is not None:
            callback.bar = tqdm(total=s.max_iter + 1, desc=f"IPOPT ({self.K} targets)", unit="it", leave=False)
        solver = self.solver(callback)
        lbx, ubx, lbg, ubg = self.bounds(design_start, free_design)
        x0 = self.pack(design_start, actuation_start, unknowns_start)
        x0 = np.clip(x0, lbx, ubx)
        args = {"x0": x0, "p": parameters, "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}
        started, cpu = time.perf_counter(), time.process_time()
        out = solver(**args)
        elapsed, cpu = time.perf_counter() - started, time.process_time() - cpu
        if callback.bar is not None:
            callback.bar.close()
        stats = solver.stats()
        x = np.asarray(out["x"], dtype=float).ravel()
        g = np.asarray(out["g"], dtype=float).ravel()
        design, actuations, unknowns = self.unpack(x)
        tips = self.tips(x, parameters)
        margins, vectors = problem.stability_margins(design, actuations, unknowns)
        timing = {k: float(v) for k, v in stats.items() if k.startswith("t_wall_")}
        return {
            "success": bool(stats.get("success", False)),
            "return_status": str(stats.get("return_status", "")),
            "stop_reason": callback.met or "ipopt",
            "iterations": int(stats.get("iter_count", -1)),
            "time_s": elapsed,
            "cpu_time_s": cpu,
            "callback_time_s": callback.time_s,
            "verifications": callback.verifications,
            "first_reached_iteration": callback.first_reached_iteration,
            "objective": float(out["f"]),
            "design": design,
            "actuation_variables": actuations,
            "unknowns": unknowns,
            "tips": tips,
            "tip_errors_m": np.linalg.norm(tips - self.targets, axis=1),
            "residual_max": float(np.max(np.abs(g[self.residual_rows]))),
            "corridor_max": float(np.max(g[self.corridor_rows])) if self.corridor_rows.size else float("nan"),
            "stability_margins": margins,
            "stability_vectors": vectors,
            "history": callback.history,
            "timing": timing,
            "free_design": free_design,
        }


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
