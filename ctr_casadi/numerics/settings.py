"""The solve policy's settings: ``SolverSettings``, one field per rule of the generated solve
(``policy.solve``: fast_newton, the load ramp of ``policy.ramp``, the coarse twin and its polish),
which ``model.solve`` runs compiled or in CasADi's VM. ``codegen.CodegenSettings`` extends it
with what to generate and how to compile, so every policy field is defined here once.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from ..description.validation import count, flag, number, one_of, optional, positive, setting, validate_fields


@dataclass(frozen=True)
class SolverSettings:
    """How a solve iterates: the rootfinder, the cold-start rule and the load ramp."""

    tolerance: float = setting(1e-9, positive())
    """Convergence threshold on the max-abs residual [1/m] (residuals are curvatures): fast_newton
    stops below it, and a result counts as converged only if it is below it."""
    max_iter: int = setting(30, count(1))
    """Newton iterations of the direct solve and of the final solve at the full load."""
    continuation: bool = setting(True, flag())
    """If the direct solve fails (or lands on the unstable branch under a load), solve the
    unloaded robot from zeros and follow the load with the adaptive ramp (``policy.ramp``)."""
    continuation_steps: int = setting(4, count(1))
    """The ramp's first step is 1 / this of the load (then adapted)."""
    corrector_max_iter: int = setting(6, count(1))
    """Newton iterations of a ramp stage's (and the coarse twin's polish's) fast_newton, which runs
    only where Broyden's steps (``corrector_broyden_iterations``) missed; a stage counts only if
    one of the two converges, otherwise the step is halved."""
    corrector_broyden_iterations: int = setting(25, count(0))
    """Broyden steps (``policy.broyden``: one residual evaluation each, where a Newton iteration
    costs a Jacobian) before fast_newton, at most this many residual evaluations: in a ramp
    stage's corrector (from the inverse Jacobian the ramp computed for its tangent at the last
    accepted root), in the fallback's unloaded solve (from the Jacobian at zero) and in the coarse
    twin's polish (from the model's Jacobian at the twin's root); fast_newton runs only where they
    miss the tolerance. 0: fast_newton alone. Why 25: a cold solve of PCS order 1 / 10 pieces
    under the Table 3 forces (20 Table 4 configurations, a numpy replica of the policy counting
    evaluations, before the judgement reused the ramp's det sign) takes 11.4 Jacobians on the mean
    at 14, 7.4 at 20 and 6.8 at 25, 30 and 40 (the unloaded start's, the ramp's start, one root
    test per stage and the judgement's alone: no fast_newton left), for 61-64 residuals."""
    cold_start_load_number: float = setting(1.0, number(0.0, finite=False))
    """On a cold start (no guess), loads whose load number (force x l_1^2 / EI_1 summed over the
    loads, ``ShapeModel.load_number_function``) exceeds this are followed from the unloaded robot
    instead of tried by direct Newton, which can converge there to an unstable (looped)
    equilibrium; ``inf`` disables it."""
    max_continuation_solves: int = setting(64, count(1))
    """Budget of stage solves of one ramp (a loop in C: the code size does not grow with it);
    where the coarse twin's ramp and polish do not count, the ramp on the model has its own."""
    min_continuation_step: float = setting(1e-3, number(0.0, 1.0, low_open=True))
    """The ramp fails (status BRANCH_CHANGED) once its step is below this fraction of the load: a
    fold of the load path (the robot snaps) or a fork."""
    max_corrector_ratio: float = setting(0.5, positive())
    """A ramp stage whose corrector lands farther from the tangent prediction than this times
    (the predictor step + a floor of 1e-6 (1 + max|z|)) is rejected and halved (it jumped
    branches, ``policy.ramp``)."""
    coarse_continuation: bool = setting(True, flag())
    """Follow the load first on the model's coarse twin (``ShapeModel.continuation_model``: the
    same physics on a coarser grid, whose Jacobian is several times cheaper) and polish its root
    on the model; only if the polish does not count (``max_polish_distance``) is the load
    followed on the model. No effect on a model without a coarse twin."""
    max_polish_distance: float = setting(0.1, positive())
    """The polish of the coarse twin's root (Broyden from the model's Jacobian there, then
    fast_newton of ``corrector_max_iter`` iterations if that missed) counts only if it converges,
    on the reference branch (det sign), and no farther than this
    times (1 + max|z_coarse|) from it (the two grids' roots differ by 0.2 % of that in the median,
    1.4 % at most, over 50 Table 4 configurations of Cosserat-12: a polish that moves farther
    has left the branch the coarse continuation followed)."""
    twin_max_extra_stages: int | None = setting(None, optional(count(0)))
    """The polish of the coarse twin's root counts only if the twin's unloaded root needed no
    rotation ramp and its load ramp reached the full load without a snap in at most this many
    stage attempts more than a ramp that rejects nothing (``policy.fallback.unrejected_stages``:
    3 at ``continuation_steps`` 4, where one rejection costs at least 2): the twin's ramp gets that
    many attempts and no more, the model's own ramp runs after one that ran out. None (default):
    the twin's own limit, ``ShapeModel.twin_extra_stage_limit`` (4 for the PCS twin, none for
    Cosserat's). A ramp that rejects stage after stage has met a sharp turn of its load path (a
    near-fork, a fold), where the twin and the model may take different sides of it. Measured
    on the PCS cold-start study (order 2 / 5, twin order 2 / 2, 10 000 configurations): without
    a limit 3 CONVERGED roots lay 10-32 mm off the model's load path and 6 configurations the
    model's ramp reports BRANCH_CHANGED got a root; their twin ramps took 7-30 extra attempts,
    against 0 in 83 % of 300 others, 2 in 9 % and 4-5 in 3 % (a 5 falls back). The Cosserat twin (2 RK4 steps per
    segment) had none of either on 10 000 configurations without a limit, and a limit of 4 made
    its mean cold solve 1.6x slower (Table 4 configurations)."""
    chord_iterations: int = setting(0, count(0))
    """If > 0, try a chord Newton first (the Jacobian at the guess only, then this many
    residual-only steps with it) and run fast_newton only if that misses the tolerance. Cheaper
    for warm starts; the result then agrees with the plain solve to the tolerance, not to
    rounding. 0 (default): fast_newton only."""
    after_fold: str = setting("stop", one_of("stop", "snap"))
    """What the load ramp does at a fold of the load path (its step cannot be made small enough to
    stay on the branch): "stop" (default) reports BRANCH_CHANGED and picks nothing; "snap" kicks
    the last root along the branch's tangent (the direction of the snap), solves just past the
    fold for the nearest root on the stable det sign, follows the rest of the load from it and
    reports SNAPPED with the fold's load fraction (``Solution.fold_load_fraction``)."""
    derivative_directions: int = setting(2, count(1))
    """``max_num_dir`` of the graph wrappers that get differentiated: forward derivatives are
    built for this many directions at once and called repeatedly. Measured on the Cosserat graph
    (MX + mapaccum): 2 gives ~3x smaller C and a faster Jacobian than all directions at once."""

    def __post_init__(self):
        validate_fields(self)

    @property
    def load_continuation_stages(self) -> int:
        """The ramp's budget of stage solves: ``max_continuation_solves``, 0 without ``continuation``."""
        return self.max_continuation_solves if self.continuation else 0

    def solver_settings(self) -> "SolverSettings":
        """These settings' policy fields alone (a plain ``SolverSettings``): the key under which
        solves that differ only in how they are compiled share one solve Function."""
        return SolverSettings(**{f.name: getattr(self, f.name) for f in fields(SolverSettings)})
