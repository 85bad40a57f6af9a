"""Solving a model's residual equations: CasADi's Newton rootfinder with the exact Jacobian of the
model graph, wrapped in load and rotation continuation (``continuation.py``) for hard cases.

The solver never decides convergence from the rootfinder's word alone: it re-evaluates the
residual at the returned unknowns and applies the one rule of ``convergence.py``.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..description.validation import count, flag, number, positive, setting, validate_fields
from .continuation import ContinuationRules, follow
from .convergence import is_converged, residual_norm
from .stability import det_sign


#: Held while a model builds its one ``NewtonSolver`` (``ShapeModel.solver``), so that threads
#: sharing a model never build two.
SOLVER_BUILD_LOCK = threading.Lock()


@dataclass(frozen=True)
class SolverSettings:
    """Settings of the Newton solve and of its continuation fallback."""

    tolerance: float = setting(1e-9, positive())
    """Convergence threshold on the max-abs residual [1/m] (residuals are curvatures)."""
    max_iter: int = setting(30, count(1))
    """Newton iterations allowed per (continuation) solve."""
    line_search: bool = setting(True, flag())
    """Use CasADi's line search in the Newton iterations."""
    continuation: bool = setting(True, flag())
    """On failure, continue in the load (then in the tube rotations) from an easier problem."""
    continuation_steps: int = setting(4, count(1))
    """Initial number of continuation steps from the easy problem to the real one (adapted)."""
    corrector_max_iter: int = setting(6, count(1))
    """A continuation step whose Newton corrector needs more iterations is rejected and halved."""
    cold_start_load_number: float = setting(1.0, number(0.0, finite=False))
    """Without a guess, loads whose load number (force x l_1^2 / EI_1 summed over the loads,
    see ``ShapeModel.load_number``) exceeds this are followed from the unloaded robot instead of
    tried by direct Newton, which can converge there to an unstable (looped) equilibrium."""
    max_continuation_solves: int = setting(64, count(1))
    """Cap on rootfinder calls in one continuation (steps are halved on failure)."""
    min_continuation_step: float = setting(1e-3, number(0.0, 1.0, low_open=True))
    """Smallest continuation step (fraction of the path); a path that needs less has a fold."""
    max_corrector_ratio: float = setting(0.5, positive())
    """A continuation step whose corrector lands farther from the tangent prediction than this
    times (the predictor step + a floor of 1e-6 (1 + max|z|)) is rejected and halved
    (``continuation``: it jumped branches)."""
    coarse_continuation: bool = setting(True, flag())
    """Follow the load first on the model's coarse twin (``ShapeModel.continuation_model``: the
    same physics on a coarser grid, e.g. Cosserat with 2 RK4 steps per segment, whose Jacobian is
    several times cheaper) and polish its root on the model itself; only if the polish fails
    (``max_polish_distance``) is the load followed on the model. No effect on a model without a
    coarse twin."""
    max_polish_distance: float = setting(0.1, positive())
    """The polish of the coarse twin's root counts only if it converges within
    ``corrector_max_iter`` iterations, on the reference branch (det sign), and no farther than this
    times (1 + max|z_coarse|) from it (the two grids' roots differ by 0.2 % of that in the median,
    1.4 % at most, over 50 Table 4 configurations of Cosserat-12: a polish that moves farther
    has left the branch the coarse continuation followed)."""

    def __post_init__(self):
        validate_fields(self)

    @property
    def continuation_rules(self) -> ContinuationRules:
        return ContinuationRules(self.continuation_steps, self.corrector_max_iter, self.max_continuation_solves,
                                 self.min_continuation_step, self.max_corrector_ratio)


@dataclass
class SolveResult:
    """Unknowns found by the solver and how they were found."""

    unknowns: np.ndarray
    converged: bool
    residual_norm: float
    iterations: int
    strategy: str
    continuation_failed: bool = False
    """A load or rotation continuation ran and did not reach the real problem."""


class NewtonSolver:
    """Newton rootfinder (exact Jacobian, line search) on ``residual(z, q, w, p) = 0``."""

    def __init__(self, residual_function: ca.Function, settings: SolverSettings | None = None,
                 jacobian_function: ca.Function | None = None, continuation_solver: "NewtonSolver | None" = None):
        """``jacobian_function(z, q, w, p)`` = d residual / d z, for the continuation's branch test;
        pass the model's (``ShapeModel.shooting_jacobian_function``) so it is built once.
        ``continuation_solver``: the solver of the model's coarse twin (same z, q, w, p), on which
        the load is followed first (``SolverSettings.coarse_continuation``)."""
        self.settings = settings or SolverSettings()
        self.continuation_solver = continuation_solver
        self.residual_function = residual_function
        self._jacobian_function = jacobian_function
        self._rate_function = None
        # One rootfinder call at a time: CasADi's rootfinder is not safe to call from several
        # threads at once (it crashed), and its stats() are those of the latest call.
        self._lock = threading.Lock()
        self.rootfinder = self._rootfinder("newton_", self.settings.max_iter)
        # The continuation's corrector and the coarse twin's polish: a call that needs more than
        # ``corrector_max_iter`` Newton steps is refused anyway, so it stops there (the generated
        # ramp's fast_newton takes the same number of steps).
        self.corrector = self._rootfinder("corrector_", self.settings.corrector_max_iter)

    def _rootfinder(self, prefix: str, max_iter: int) -> ca.Function:
        return ca.rootfinder(
            prefix + self.residual_function.name(),
            "newton",
            self.residual_function,
            {
                "abstol": self.settings.tolerance,
                "abstolStep": 0.0,
                "max_iter": max_iter,
                "line_search": self.settings.line_search,
                "error_on_fail": False,
                # Diverging trial steps are expected during continuation; the solver judges
                # every result itself, so CasADi's NaN warnings are noise here.
                "show_eval_warnings": False,
            },
        )

    def _residual_norm(self, z, q, w, p) -> float:
        return residual_norm(self.residual_function(z, q, w, p), z)

    def _newton(self, z0, q, w, p, corrector: bool = False):
        """(z, converged, residual norm, iterations) of one rootfinder call from z0 (the
        ``corrector``: at most ``corrector_max_iter`` steps)."""
        rootfinder = self.corrector if corrector else self.rootfinder
        with self._lock:  # the call and its own stats, never another thread's
            z = np.asarray(rootfinder(z0, q, w, p)).ravel()
            iterations = int(rootfinder.stats()["iter_count"])
        norm = self._residual_norm(z, q, w, p)
        return z, is_converged(norm, self.settings.tolerance), norm, iterations

    def jacobian(self, z, q, w, p) -> np.ndarray:
        """d residual / d z at z (exact)."""
        if self._jacobian_function is None:
            f = self.residual_function
            args = [ca.MX.sym(f.name_in(k), f.sparsity_in(k)) for k in range(f.n_in())]
            self._jacobian_function = ca.Function(
                f.name() + "_jacobian", args, [ca.jacobian(f(*args), args[0])])
        return np.asarray(self._jacobian_function(z, q, w, p), dtype=float)

    def _det_sign(self, z, q, w, p) -> int:
        """Sign of det(d residual / d z): constant along a branch, flips at a fold or snap."""
        return det_sign(self.jacobian(z, q, w, p))

    def _residual_rate(self, z, q, w, p, dq, dw) -> np.ndarray:
        """d residual / d(q, w) . (dq, dw) at z (one forward derivative of the residual)."""
        if self._rate_function is None:
            f = self.residual_function
            z_, q_, w_, p_ = (ca.MX.sym(f.name_in(k), f.sparsity_in(k)) for k in range(4))
            dq_, dw_ = ca.MX.sym("dq", f.sparsity_in(1)), ca.MX.sym("dw", f.sparsity_in(2))
            rate = ca.jtimes(f(z_, q_, w_, p_), ca.vertcat(q_, w_), ca.vertcat(dq_, dw_))
            self._rate_function = ca.Function(f.name() + "_rate", [z_, q_, w_, p_, dq_, dw_], [rate])
        return np.asarray(self._rate_function(z, q, w, p, dq, dw), dtype=float).ravel()

    def path_point(self, z, q, w, p, dq, dw) -> tuple[int, np.ndarray]:
        """(sign det J, dz/dt) at a root z of (q, w) on the path whose (q, w) move by (dq, dw) per
        unit t: dz/dt = -J^-1 d residual / d(q, w) . (dq, dw) (``continuation``); a zero tangent
        where J is singular (the predictor is then the last root, as a secant's first step)."""
        jacobian = self.jacobian(z, q, w, p)
        sign = det_sign(jacobian)
        if sign == 0:
            return 0, np.zeros_like(np.asarray(z, dtype=float))
        tangent = -np.linalg.solve(jacobian, self._residual_rate(z, q, w, p, dq, dw))
        return sign, tangent if np.all(np.isfinite(tangent)) else np.zeros_like(tangent)

    def _continue(self, z, start, end, p):
        """``continuation.follow`` from ``start`` = (q0, w0) to ``end`` with this solver."""
        dq, dw = (np.asarray(b, dtype=float) - np.asarray(a, dtype=float) for a, b in zip(start, end))
        result = follow(
            lambda z0, q, w: self._newton(z0, q, w, p, corrector=True),
            lambda z0, q, w: self.path_point(z0, q, w, p, dq, dw),
            z, start, end, self.settings.continuation_rules,
        )
        return result.unknowns, result.completed, result.iterations

    def solve(self, q, w, p, z0, easy_q=None, follow_load: bool = False, unloaded_w=None,
              cold_guess=None, reference_sign: int | None = None) -> SolveResult:
        """Solve ``residual(z, q, w, p) = 0`` from the guess ``z0``.

        On failure (and with ``settings.continuation``) the solve is continued: from the robot
        without forces (``unloaded_w``: the load vector with every force zeroed and the point-force
        locations kept) the forces are ramped in; if that robot is itself hard (near a snap), the
        tube rotations are first ramped in from ``easy_q`` (no relative rotation, untwisted tubes).
        These easier problems start from ``cold_guess``, not from ``z0``: a warm guess for the loaded
        problem is a poor one for the unloaded robot. ``follow_load`` skips the direct attempt (cold
        starts under large loads, where Newton from the zero guess can converge to an unstable,
        looped equilibrium). With ``reference_sign``, a direct Newton root of a loaded problem
        counts only if its det(d residual / d z) has that sign (the stable branch); otherwise the
        load continuation runs (an unloaded root is returned whatever its sign: the caller judges it).

        A failed solve returns, of the unknowns it tried, those with the smallest finite residual
        of the real problem (never a diverged, non-finite iterate), with ``converged=False``.
        """
        q, w, p, z0 = (np.asarray(v, dtype=float).ravel() for v in (q, w, p, z0))
        cold = z0 if cold_guess is None else np.asarray(cold_guess, dtype=float).ravel()
        start_w = np.zeros_like(w) if unloaded_w is None else np.asarray(unloaded_w, dtype=float).ravel()
        loaded = not np.array_equal(start_w, w)
        iterations = 0
        candidates = [z0]
        if not follow_load:
            z, ok, norm, iterations = self._newton(z0, q, w, p)
            if ok and (reference_sign is None or not loaded or self._det_sign(z, q, w, p) == reference_sign):
                return SolveResult(z, True, norm, iterations, "newton")
            candidates.append(z)
            if not self.settings.continuation:
                return self._failed(candidates, q, w, p, iterations)
        if loaded and self.continuation_solver is not None:
            polished, its = self._coarse_continuation(cold, q, w, p, easy_q, start_w, reference_sign)
            iterations += its
            if polished is not None:
                z, norm, strategy = polished
                return SolveResult(z, True, norm, iterations, strategy)
        z_free, ok_free, norm_free, its, steps = self._unloaded_root(cold, q, w, p, easy_q, start_w, loaded)
        iterations += its
        if ok_free and not loaded:
            return SolveResult(z_free, True, norm_free, iterations, "+".join(steps) + "-continuation")
        if ok_free:
            steps.append("load")
            z_cont, ok_cont, its = self._continue(z_free, (q, start_w), (q, w), p)
            iterations += its
            z_final, ok, norm_final, its = self._newton(z_cont, q, w, p)
            iterations += its
            if ok_cont and ok:
                return SolveResult(z_final, True, norm_final, iterations, "+".join(steps) + "-continuation")
            continued_from = len(candidates)
            candidates += [z_cont, z_final]
        else:
            continued_from = len(candidates)
        return self._failed(candidates, q, w, p, iterations, continued_from=continued_from)

    def _unloaded_root(self, cold, q, w, p, easy_q, start_w, loaded: bool):
        """The start of the load continuation: the robot without forces (``start_w``) solved from
        ``cold``, if that fails with the tube rotations ramped in from ``easy_q`` first. Where
        nothing is loaded the unloaded problem is the problem itself, which direct Newton just
        failed: only the rotation ramp is tried. Returns (z, converged, residual norm,
        iterations, continuation steps taken)."""
        steps, iterations = [], 0
        if loaded:
            z_free, ok_free, norm_free, iterations = self._newton(cold, q, start_w, p)
        else:
            z_free, ok_free, norm_free = cold, False, float("inf")
        if not ok_free and easy_q is not None and not np.array_equal(easy_q, q):
            steps.append("rotation")
            z_easy, ok_easy, _, its = self._newton(cold, easy_q, start_w, p)
            iterations += its
            if ok_easy:
                z_free, ok_free, its = self._continue(z_easy, (easy_q, start_w), (q, start_w), p)
                iterations += its
                if ok_free:
                    z_free, ok_free, norm_free, its = self._newton(z_free, q, start_w, p)
                    iterations += its
        return z_free, ok_free, norm_free, iterations, steps

    def _coarse_continuation(self, cold, q, w, p, easy_q, start_w, reference_sign):
        """The load followed on the coarse twin (``continuation_solver``: its unloaded root, its
        continuation) and its root polished on this residual. Returns ((z, residual norm,
        strategy) of the converged polish, or None if the twin's continuation fell short or the
        polish does not count (``SolverSettings.max_polish_distance``); iterations spent)."""
        twin = self.continuation_solver
        z_free, ok_free, _, iterations, steps = twin._unloaded_root(cold, q, w, p, easy_q, start_w, True)
        if not ok_free:
            return None, iterations
        z_coarse, completed, its = twin._continue(z_free, (q, start_w), (q, w), p)
        iterations += its
        if not completed:
            return None, iterations
        z, ok, norm, its = self._newton(z_coarse, q, w, p, corrector=True)
        iterations += its
        moved = np.max(np.abs(z - z_coarse), initial=0.0)
        if not (ok and moved <= self.settings.max_polish_distance * (1.0 + np.max(np.abs(z_coarse), initial=0.0))
                and (reference_sign is None or self._det_sign(z, q, w, p) == reference_sign)):
            return None, iterations
        return (z, norm, "+".join(steps + ["load"]) + "-continuation"), iterations

    def _failed(self, candidates, q, w, p, iterations, continued_from: int | None = None) -> SolveResult:
        """The tried unknowns with the smallest finite residual of the real problem;
        ``continuation_failed`` if the continuation ran and the pick is not a direct-Newton
        candidate (index < ``continued_from``): a point the continuation did not carry to the
        full problem, whatever its residual (the status is BRANCH_CHANGED, as in generated C)."""
        scored = [(self._residual_norm(z, q, w, p), k) for k, z in enumerate(candidates) if np.all(np.isfinite(z))]
        norm, best = min(scored)
        continued = continued_from is not None and (best >= continued_from or best == 0)
        return SolveResult(np.array(candidates[best]), False, norm, iterations, "failed", continued)
