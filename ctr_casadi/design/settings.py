"""The settings of a design optimization (``DesignSettings``): the model inside the NLP, the
design limits, the stability floor, IPOPT's options, the stopping rule, the starts, the kernel
build and the verification. One frozen dataclass; every field carries its rule
(``description.validation.setting``) and a docstring.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..codegen.functions import FunctionBuildSettings
from ..description.validation import count, flag, number, one_of, positive, setting, validate_fields

HESSIANS = ("exact", "limited-memory")
OBJECTIVES = ("reach", "least-squares")
MU_STRATEGIES = ("monotone", "adaptive")


def _build(name, value):
    if not isinstance(value, FunctionBuildSettings):
        raise ValueError(f"{name} must be a FunctionBuildSettings, got {type(value).__name__}")
    return value


@dataclass(frozen=True)
class DesignSettings:
    """How a design problem is posed and solved (``ctr_casadi.design``)."""

    pieces_per_section: int = setting(5, count(1, 50))
    """PCS pieces per section (order 2) of the model inside the NLP and of the verifying solve."""
    strain_limit: float = setting(0.06, number(0.0, 0.2, low_open=True))
    """Max bending strain kappa_i OD_i / 2 of every tube (6 %: NiTi's recoverable strain)."""
    min_curved_length: float = setting(0.020, positive())
    """Default lower bound of a free curved length Lc_i [m]."""
    min_straight_length: float = setting(0.030, number(0.0))
    """Default lower bound of the straight length Ls_i [m] (kept for the actuation unit): with
    the total length fixed (Lc free, Ls not), Lc_i <= L_i - this."""
    min_exposed_length: float = setting(0.010, number(0.0))
    """l_n = L_n - beta_n >= this [m] at every target (the outer tube sticks out of the plate)."""
    min_wall: float = setting(0.00005, positive())
    """Free diameters: (OD_i - ID_i) / 2 >= this [m] (the wall thickness)."""
    min_gap: float = setting(0.00002, number(0.0))
    """Free diameters: ID_{i+1} - OD_i >= this [m] (the tubes nest with this radial play x 2)."""
    rotation_bound: float = setting(2 * math.pi, number(math.pi, 8 * math.pi))
    """Bounds of the NLP's base rotations: alpha_i in [-this, this] [rad]. The rotations are
    periodic; a bound at pi blocks a target whose actuation must rotate past it (measured on the
    Table 2 robot: random 16 targets, one pinned at alpha = pi, 0.23 mm off after 150 iterations)."""
    max_relative_rotation: float = setting(2 * math.pi / 3, number(0.0, 2 * math.pi, low_open=True))
    """|alpha_i - alpha_j| <= this [rad] for every pair of tubes (a general constraint row)."""
    stability_floor: float = setting(0.2, number(0.0))
    """Floor on the smallest singular value of the shooting Jacobian at every target's optimum."""
    stability_rounds: int = setting(3, count(0, 20))
    """Second solves (re-linearised stability rows) at most, after the first."""
    regularization_weight: float = setting(1e-3, number(0.0))
    """Weight of |(d - d_ref) / max(|d_ref|, unit)|^2 in the objective (tip errors in mm^2);
    d_ref = the robot's design (1/m and mm units: ``parameters.UNITS``)."""
    actuation_regularization: float = setting(0.0, number(0.0))
    """Weight of |(a_k - a_start_k) / (1 rad, 10 mm)|^2 per target (0: none)."""
    objective: str = setting("least-squares", one_of(*OBJECTIVES))
    """"least-squares" (sum of squared tip errors plus the regularization) or "reach" (tip =
    target as constraints, the regularization alone as objective; measured on Table 2 at 8
    targets: it wanders to near-snap designs and does not converge in 300 iterations)."""
    scale_design: bool = setting(False, flag())
    """NLP design variables relative to the start design instead of (1/m, mm). Measured on Table 2
    at 8 targets: relative variables reach a worse local optimum."""
    hessian: str = setting("exact", one_of(*HESSIANS))
    """"exact" (assembled from the per-target kernels H) or "limited-memory" (IPOPT's L-BFGS)."""
    mu_strategy: str = setting("adaptive", one_of(*MU_STRATEGIES))
    """IPOPT barrier update: "adaptive" or "monotone" (IPOPT's default)."""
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
    """Stopping rule (2): max |residual| of the NLP's equilibria (moments over EI_1 and torsions;
    the cold solve of rule (4) is the real check)."""
    settle_tolerance: float = setting(5e-3, positive())
    """Stopping rule (3): max relative design change per iteration (0.5 %)."""
    settle_iterations: int = setting(3, count(1, 100))
    """Stopping rule (3): consecutive settled iterations required."""
    settle_tip_motion: float = setting(1e-7, positive())
    """Fixed design: max tip motion [m] per iteration that counts as settled."""
    initial_samples: int = setting(2000, count(1))
    """Random actuations of the start design solved to pick each target's starting actuation
    (the closest stable one, ``starts.py``); measured on Table 2: 200 samples left two of 16
    random targets 0.2 mm off, 2000 reach every target of the 16/32/64 sets."""
    seed: int = setting(0, count(0))
    """Seed of the samples."""
    build: FunctionBuildSettings = setting(FunctionBuildSettings(), _build)
    """How the kernels are compiled (``codegen.compile_functions``: C once, cached by hash, -O1;
    or CasADi's virtual machine)."""
    derivative_directions: int = setting(1, count(1, 64))
    """Directions per generated derivative of the graph (``max_num_dir``): 1 gives the smallest C."""
    threads: int = setting(1, count(1, 64))
    """Threads of the kernels' map over targets (``Function.map(K, "thread", threads)``)."""
    verify_cosserat: bool = setting(True, flag())
    """Verify every target with a cold Cosserat solve too (beside the cold PCS solve)."""
    cosserat_steps: int = setting(16, count(1, 400))
    """RK4 steps per segment of the verifying Cosserat model."""
    cosserat_start: str = setting("cold", one_of("cold", "pcs"))
    """Start of the verifying Cosserat solve: "cold" (from scratch: an independent check of the
    equilibrium) or "pcs" (from the cold PCS solve's unknowns: the same root when the models agree,
    ~2x faster in the VM, but it can follow the PCS root's branch)."""
    print_level: int = setting(0, count(0, 12))
    """IPOPT print_level (0: silent)."""
    progress: bool = setting(False, flag())
    """tqdm progress bars of IPOPT's iterations."""

    def __post_init__(self):
        validate_fields(self)
