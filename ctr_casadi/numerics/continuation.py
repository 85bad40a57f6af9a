"""Natural-parameter continuation: follow a root of residual(z, q, w, p) = 0 while (q, w) move
linearly from an easy problem to the real one.

Secant predictor, Newton corrector. A step is accepted only if the corrector converges within
``corrector_max_iter`` iterations and the sign of det(d residual / d z) is the one at the start: a
sign change means the corrector crossed a fold or jumped to another equilibrium branch. Rejected
steps are halved; below ``min_step`` the path cannot be followed and the continuation fails: a
fold of the load path (the robot snaps), or a fork at a symmetric actuation (e.g. alpha = (pi/2,
-pi/2) under a load in the symmetry plane), where the branch followed turns unstable and the
stable shapes are its two mirror images — which one the robot takes is not decided by the model,
so no side is picked.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np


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


def follow(corrector: Corrector, det_sign: Callable, z, start, end, rules: ContinuationRules) -> ContinuationResult:
    """Follow (q, w) from ``start`` = (q0, w0), solved by ``z``, to ``end`` = (q1, w1) (module
    docstring). ``det_sign(z, q, w)`` is the branch test."""
    (q0, w0), (q1, w1) = start, end
    t, dt = 0.0, 1.0 / rules.initial_steps
    t_prev, z_prev = None, None
    iterations, calls = 0, 0
    sign = det_sign(z, q0, w0)
    while t < 1.0 and calls < rules.max_solves and dt >= rules.min_step:
        t_next = min(1.0, t + dt)
        z_pred = z if z_prev is None else z + (z - z_prev) * (t_next - t) / (t - t_prev)
        q = q0 + t_next * (q1 - q0)
        w = w0 + t_next * (w1 - w0)
        z_try, ok, _, its = corrector(z_pred, q, w)
        iterations += its
        calls += 1
        if ok and its <= rules.corrector_max_iter and det_sign(z_try, q, w) == sign:
            t_prev, z_prev, z, t = t, z, z_try, t_next
            dt = min(1.5 * dt, 1.0 - t) if t < 1.0 else dt
        else:
            dt /= 2
    return ContinuationResult(z, t >= 1.0, iterations)
