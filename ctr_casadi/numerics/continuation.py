"""Natural-parameter continuation: follow a root of residual(z, q, w, p) = 0 while (q, w) move
linearly from an easy problem to the real one, (q, w)(t) = start + t (end - start), t in [0, 1].

Tangent predictor, Newton corrector. The predictor is the exact path tangent at the last accepted
root, dz/dt = -J^-1 dr/dt with J = d residual / d z (the graph's own Jacobian) and dr/dt = d
residual / d(q, w) . (end - start) (one forward derivative of the graph). A step is accepted only if

* the corrector converges within ``corrector_max_iter`` iterations,
* the sign of det J at its root is the one at the start (a sign change means the corrector crossed
  a fold or jumped to another equilibrium branch), and
* the corrector lands near the prediction: max|z - z_pred| <= ``max_corrector_ratio`` (max|z_pred
  - z_last| + a floor of 1e-6 (1 + max|z_last|)). Along a smooth branch the prediction error is
  second order in the step and the step first order, so the ratio shrinks with the step; a
  corrector that jumps across two folds (the det sign flips twice: the sign test alone passes it)
  lands at a distance that does not shrink, and the step is halved until it stays on the branch.

Rejected steps are halved, accepted ones grow by 1.5; below ``min_step`` the path cannot be
followed and the continuation fails: a fold of the load path (the robot snaps), or a fork at a
symmetric actuation (e.g. alpha = (pi/2, -pi/2) under a load in the symmetry plane), where the
branch followed turns unstable and the stable shapes are its two mirror images — which one the
robot takes is not decided by the model, so no side is picked.

``codegen.ramp`` is this loop written as a CasADi fold, with the same rules.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

#: The corrector distance allowed on top of the ratio, relative to 1 + max|z_last| (what a
#: tangent of zero - a load that does not move the root - still lets the corrector move).
DISTANCE_FLOOR = 1e-6


@dataclass(frozen=True)
class ContinuationRules:
    """Step control of one continuation (taken from ``SolverSettings``)."""

    initial_steps: int
    """The first step is 1 / initial_steps of the path."""
    corrector_max_iter: int
    """A step whose corrector needs more Newton iterations is rejected and halved."""
    max_solves: int
    """Cap on corrector calls."""
    min_step: float
    """Smallest step (fraction of the path)."""
    max_corrector_ratio: float = 0.5
    """A step whose corrector moves farther from the prediction than this times the predictor
    step (plus the floor) is rejected and halved (module docstring)."""


@dataclass
class ContinuationResult:
    unknowns: np.ndarray
    """The last accepted root (the start's if no step was accepted)."""
    completed: bool
    """True if the end of the path was reached."""
    iterations: int
    """Newton iterations of every corrector call, accepted or not."""


Corrector = Callable[[np.ndarray, np.ndarray, np.ndarray], tuple]
"""corrector(z_guess, q, w) -> (z, converged, residual_norm, iterations)."""
PathPoint = Callable[[np.ndarray, np.ndarray, np.ndarray], tuple]
"""path_point(z, q, w) -> (sign of det J, dz/dt) at a root z of (q, w) (module docstring)."""


def corrector_is_close(z_try, z_pred, z_last, ratio: float) -> bool:
    """The distance rule (module docstring), in max-norms."""
    distance = np.max(np.abs(z_try - z_pred), initial=0.0)
    step = np.max(np.abs(z_pred - z_last), initial=0.0)
    return bool(distance <= ratio * (step + DISTANCE_FLOOR * (1.0 + np.max(np.abs(z_last), initial=0.0))))


def follow(corrector: Corrector, path_point: PathPoint, z, start, end, rules: ContinuationRules) -> ContinuationResult:
    """Follow (q, w) from ``start`` = (q0, w0), solved by ``z``, to ``end`` = (q1, w1) (module
    docstring). ``path_point(z, q, w)`` gives the branch test and the tangent."""
    (q0, w0), (q1, w1) = start, end
    t, dt = 0.0, 1.0 / rules.initial_steps
    iterations, calls = 0, 0
    sign, tangent = path_point(z, q0, w0)
    while t < 1.0 and calls < rules.max_solves and dt >= rules.min_step:
        t_next = min(1.0, t + dt)
        z_pred = z + (t_next - t) * tangent
        q = q0 + t_next * (q1 - q0)
        w = w0 + t_next * (w1 - w0)
        z_try, ok, _, its = corrector(z_pred, q, w)
        iterations += its
        calls += 1
        accepted = False
        if ok and its <= rules.corrector_max_iter and corrector_is_close(z_try, z_pred, z, rules.max_corrector_ratio):
            sign_try, tangent_try = path_point(z_try, q, w)
            accepted = sign_try == sign
        if accepted:
            z, t, tangent = z_try, t_next, tangent_try
            dt = min(1.5 * dt, 1.0 - t) if t < 1.0 else dt
        else:
            dt /= 2
    return ContinuationResult(z, t >= 1.0, iterations)
