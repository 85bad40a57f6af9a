"""The design study's settings: ``DesignSettings`` (targets, load, limits, the NLP's Hessian and
barrier strategy, the stopping rule, the starts, the build), one frozen dataclass whose fields
each carry their rule (``ctr_casadi.description.validation.setting``) and a docstring.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

import ctr_casadi as cc
from ctr_casadi.codegen.functions import FunctionBuildSettings
from ctr_casadi.description.validation import (count, flag, number, one_of, optional, positive, setting,
                                               validate_fields, vector)

from . import targets as target_sets
from .corridor import Corridor

TARGET_SETS = ("ring", "random", "corridor")
HESSIANS = ("exact", "limited-memory")
OBJECTIVES = ("reach", "least-squares")
MU_STRATEGIES = ("monotone", "adaptive")


def _point(name, value):
    return vector(name, value, 3)


def _instance(kind):
    def check(name, value):
        if not isinstance(value, kind):
            raise ValueError(f"{name} must be a {kind.__name__}, got {type(value).__name__}")
        return value

    return check


@dataclass(frozen=True)
class DesignSettings:
    """The design problem and how it is solved (``problem.py``, ``nlp.py``, ``stopping.py``)."""

    pieces_per_section: int = setting(5, count(1, 50))
    """PCS pieces per section (order 2) of the model inside the NLP and of the verifying solve."""
    tip_force: tuple = setting((0.0, -0.02, 0.0), _point)
    """Point force [N] at the innermost tube's tip, base frame (0.02 N along -y: a 2 g weight
    with the robot inserted horizontally, y up). An NLP parameter: no rebuild when it changes."""
    target_set: str = setting("ring", one_of(*TARGET_SETS))
    """"ring", "random" or "corridor" (``targets.py``)."""
    target_count: int = setting(8, count(1, 512))
    """Number of targets K."""
    target_centre: tuple = setting((0.0, 0.0, 0.100), _point)
    """Centre [m] of the ring / the random region."""
    target_radius: float = setting(0.030, number(0.0))
    """Radius [m] of the ring / the random region around the insertion axis (in x-y)."""
    target_depth_spread: float = setting(0.010, number(0.0))
    """Ring: targets alternate between z = centre +- this [m]; random: half-height of the region."""
    target_seed: int = setting(0, count(0))
    """Seed of the random target set."""
    corridor: Corridor | None = setting(None, optional(_instance(Corridor)))
    """The access corridor (None: no corridor constraint). Required by target_set "corridor"."""
    corridor_target_distance: float = setting(0.030, number(0.0))
    """"corridor" targets: distance [m] beyond the corridor exit along its tangent."""
    corridor_target_spread: float = setting(0.008, number(0.0))
    """"corridor" targets: radius [m] of their circle around that point."""
    strain_limit: float = setting(0.06, number(0.0, 0.2, low_open=True))
    """Max bending strain kappa OD / 2 of the NiTi tubes (6 %, superelastic recoverable strain)."""
    min_curved_length: float = setting(0.020, positive())
    """Lower bound of the curved lengths Lc_i [m]."""
    min_straight_length: float = setting(0.030, number(0.0))
    """Lc_i <= L_i - this [m]: straight tube kept for the actuation unit."""
    min_exposed_length: float = setting(0.010, number(0.0))
    """l_3 = L_3 - beta_3 >= this [m] (the outer tube sticks out of the base plate)."""
    rotation_bound: float = setting(2 * math.pi, number(math.pi, 8 * math.pi))
    """Bounds of the NLP's base rotations: alpha_i in [-this, this] [rad]. The rotations are
    periodic; a bound at pi would block a target whose actuation has to rotate past it (measured:
    random 16 targets, one target pinned at alpha = pi, 0.23 mm off after 150 iterations); 2 pi
    leaves at least pi of room either way from any start in [-pi, pi]."""
    max_relative_rotation: float = setting(2 * math.pi / 3, number(0.0, 2 * math.pi, low_open=True))
    """|alpha_i - alpha_j| <= this [rad] for every pair of tubes (a general constraint row)."""
    stability_floor: float = setting(0.2, number(0.0))
    """Floor on the smallest singular value of the shooting Jacobian at every target's optimum."""
    stability_rounds: int = setting(3, count(0, 20))
    """Second solves (re-linearised stability rows) at most, after the first."""
    regularization_weight: float = setting(1e-3, number(0.0))
    """Weight of |(d - d_ref) / d_ref|^2 in the objective (tip errors in mm^2); d_ref = Table 2."""
    actuation_regularization: float = setting(0.0, number(0.0))
    """Weight of |(a_k - a_start_k) / (1 rad, 10 mm)|^2 per target (0: none)."""
    objective: str = setting("least-squares", one_of(*OBJECTIVES))
    """"least-squares" (the sum of squared tip errors plus the regularization) or "reach" (tip =
    target as constraints, the regularization alone as objective; measured at 8 targets: it
    wanders to designs with margins near 0 and does not converge in 300 iterations). The
    fixed-design comparison always uses "least-squares" (its targets may be out of reach)."""
    scale_design: bool = setting(False, flag())
    """NLP design variables relative to the Table 2 design instead of (1/m, mm). Measured at 8
    targets (monotone barrier): relative variables reach a worse local optimum (one target 0.7 mm
    off after 400 iterations); (1/m, mm) converge (Solve_Succeeded, 205 iterations)."""
    hessian: str = setting("exact", one_of(*HESSIANS))
    """"exact" (assembled from the per-target kernels H) or "limited-memory" (IPOPT's L-BFGS)."""
    mu_strategy: str = setting("adaptive", one_of(*MU_STRATEGIES))
    """IPOPT barrier update: "adaptive" or "monotone" (IPOPT's default; stalled at 32 ring
    targets). The study README's scale table says what each reaches."""
    max_iter: int = setting(400, count(0))
    """IPOPT iteration limit (of each solve)."""
    tolerance: float = setting(1e-6, positive())
    """IPOPT tol (objective in mm^2)."""
    acceptable_tolerance: float = setting(1e-4, positive())
    """IPOPT acceptable_tol (five consecutive iterates this good also stop it)."""
    stop_rule: bool = setting(True, flag())
    """Stop by the stopping rule (``stopping.py``) instead of IPOPT's own convergence test."""
    nlp_reach_tolerance: float = setting(1e-5, positive())
    """Stopping rule (1): max NLP tip error [m] (a tenth of ``reach_tolerance``)."""
    reach_tolerance: float = setting(1e-4, positive())
    """A target counts as reached when an independent cold solve lands this close [m]."""
    residual_tolerance: float = setting(1e-4, positive())
    """Stopping rule (2): max |residual| of the NLP's equilibria [1/m] (moments over EI_1 and
    torsions: a residual r moves the tip by ~ l_1^2 |J^-1 r| ~ 0.05 r m, 5e-6 m at 1e-4; the cold
    solve of rule (4) is the real check)."""
    settle_tolerance: float = setting(5e-3, positive())
    """Stopping rule (3): max relative design change per iteration (0.5 %: after the targets are
    reached the iterations move the design by ~0.1-1 % each while they polish the 1e-3
    regularization; 1e-4 is met only a few iterations before IPOPT's own convergence)."""
    settle_iterations: int = setting(3, count(1, 100))
    """Stopping rule (3): consecutive settled iterations required."""
    settle_tip_motion: float = setting(1e-7, positive())
    """Fixed design: max tip motion [m] per iteration that counts as settled."""
    initial_samples: int = setting(2000, count(1))
    """Random Table 2 actuations solved to pick each target's starting actuation (the closest
    stable one, ``starts.py``). Measured (random 16 targets, 7 pieces): 200 samples led the
    design NLP into a design that leaves two targets near the insertion axis 0.2 mm off
    (150-300 iterations, from the Table 2 or the ring optimum's design); 2000 reach every target
    of the random 16/32/64 sets (README scale table). 2000 cost a few seconds of batch C solves."""
    seed: int = setting(0, count(0))
    """Seed of the samples."""
    build: FunctionBuildSettings = setting(FunctionBuildSettings(), _instance(FunctionBuildSettings))
    """How the kernels are compiled (``ctr_casadi.codegen.compile_functions``: C once, cached by
    hash, -O1; or CasADi's virtual machine)."""
    derivative_directions: int = setting(1, count(1, 64))
    """Directions per generated derivative of the graph (``max_num_dir``): 1 gives the smallest C
    (0.6 MB, -O1 in ~10 s) at a Hessian ~25 % slower than 6 (1.7 MB, 40 s)."""
    threads: int = setting(1, count(1, 64))
    """Threads of the kernels' map over targets (``Function.map(K, "thread", threads)``)."""
    print_level: int = setting(0, count(0, 12))
    """IPOPT print_level (0: silent)."""
    progress: bool = setting(False, flag())
    """tqdm progress bars of IPOPT's iterations."""

    def __post_init__(self):
        validate_fields(self)
        if self.target_set == "corridor" and self.corridor is None:
            raise ValueError('corridor must be set for target_set "corridor"')

    def targets(self) -> np.ndarray:
        """(K, 3) target points [m] (``targets.py``)."""
        return target_sets.target_points(self)

    def loads(self) -> cc.Loads:
        return cc.Loads(tip_forces={0: self.tip_force})

