"""Solving a model's residual equations: CasADi's Newton rootfinder with the exact Jacobian of the
model graph, wrapped in load and rotation continuation for hard cases.

The solver never decides convergence from the rootfinder's word alone: it re-evaluates the
residual at the returned unknowns and calls the solve converged only if that residual is finite
and below ``SolverSettings.tolerance``.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .robot import integer


@dataclass(frozen=True)
class SolverSettings:
    """Settings of the Newton solve and of its continuation fallback."""

    tolerance: float = 1e-9
    """Convergence threshold on the max-abs residual [1/m] (residuals are curvatures)."""
    max_iter: int = 30
    """Newton iterations allowed per (continuation) solve."""
    line_search: bool = True
    """Use CasADi's line search in the Newton iterations."""
    continuation: bool = True
    """On failure, continue in the load (then in the tube rotations) from an easier problem."""
    continuation_steps: int = 4
    """Initial number of continuation steps from the easy problem to the real one (adapted)."""
    corrector_max_iter: int = 6
    """A continuation step whose Newton corrector needs more iterations is rejected and halved."""
    cold_start_load_number: float = 1.0
    """Without a guess, loads whose load number (force x l_1^2 / EI_1 summed over the loads,
    see ``ShapeModel.load_number``) exceeds this are followed from the unloaded robot instead of
    tried by direct Newton, which can converge there to an unstable (looped) equilibrium."""
    max_continuation_solves: int = 64
    """Cap on rootfinder calls in one continuation (steps are halved on failure)."""
    min_continuation_step: float = 1e-3
    """Smallest continuation step (fraction of the path); a path that needs less has a fold."""

    def __post_init__(self):
        for name in ("tolerance", "cold_start_load_number", "min_continuation_step"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise ValueError(f"{name} must be a number, got {value!r}")
        for name in ("line_search", "continuation"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be True or False, got {getattr(self, name)!r}")
        if not (self.tolerance > 0 and np.isfinite(self.tolerance)):
            raise ValueError(f"tolerance must be a positive finite number, got {self.tolerance}")
        if not 0 < self.min_continuation_step <= 1:
            raise ValueError(f"min_continuation_step must be in (0, 1], got {self.min_continuation_step}")
        if not self.cold_start_load_number >= 0:
            raise ValueError(f"cold_start_load_number must be >= 0, got {self.cold_start_load_number}")
        for name in ("max_iter", "continuation_steps", "max_continuation_solves", "corrector_max_iter"):
            integer(name, getattr(self, name), 1)


@dataclass
class SolveResult:
    """Unknowns found by the solver and how they were found."""

    unknowns: np.ndarray
    converged: bool
    residual_norm: float
    iterations: int
    strategy: str


class NewtonSolver:
    """Newton rootfinder (exact Jacobian, line search) on ``residual(z, q, w, p) = 0``."""

    def __init__(self, residual_function: ca.Function, settings: SolverSettings | None = None,
                 jacobian_function: ca.Function | None = None):
        """``jacobian_function(z, q, w, p)`` = d residual / d z, for the continuation's branch test;
        pass the model's (``ShapeModel.shooting_jacobian_function``) so it is built once."""
        self.settings = settings or SolverSettings()
        self.residual_function = residual_function
        self._jacobian_function = jacobian_function
        self.rootfinder = ca.rootfinder(
            "newton_" + residual_function.name(),
            "newton",
            residual_function,
            {
                "abstol": self.settings.tolerance,
                "abstolStep": 0.0,
                "max_iter": self.settings.max_iter,
                "line_search": self.settings.line_search,
                "error_on_fail": False,
                # Diverging trial steps are expected during continuation; the solver judges
                # every result itself, so CasADi's NaN warnings are noise here.
                "show_eval_warnings": False,
            },
        )

    def _residual_norm(self, z, q, w, p) -> float:
        r = np.asarray(self.residual_function(z, q, w, p)).ravel()
        norm = float(np.max(np.abs(r))) if r.size else 0.0
        return norm if np.isfinite(norm) else float("inf")

    def _newton(self, z0, q, w, p):
        z = np.asarray(self.rootfinder(z0, q, w, p)).ravel()
        iterations = int(self.rootfinder.stats()["iter_count"])
        norm = self._residual_norm(z, q, w, p) if np.all(np.isfinite(z)) else float("inf")
        return z, norm <= self.settings.tolerance, norm, iterations

    def _det_sign(self, z, q, w, p) -> int:
        """Sign of det(d residual / d z): constant along a branch, flips at a fold or snap."""
        if self._jacobian_function is None:
            f = self.residual_function
            args = [ca.MX.sym(f.name_in(k), f.sparsity_in(k)) for k in range(f.n_in())]
            self._jacobian_function = ca.Function(
                f.name() + "_jacobian", args, [ca.jacobian(f(*args), args[0])])
        jac = np.asarray(self._jacobian_function(z, q, w, p), dtype=float)
        if jac.size == 0 or not np.all(np.isfinite(jac)):
            return 1 if jac.size == 0 else 0
        return int(np.linalg.slogdet(jac)[0])

    def _continue(self, z, start, end, p):
        """Follow (q, w) linearly from ``start`` (solved by ``z``) to ``end``.

        Secant predictor, Newton corrector. A step is accepted only if the corrector converges
        within ``corrector_max_iter`` iterations and the sign of det(d residual / d z) is the one
        at the start: a sign change means the corrector crossed a fold or jumped to another
        equilibrium branch. Rejected steps are halved; below ``min_continuation_step`` the path
        cannot be followed and the continuation fails: a fold of the load path (the robot snaps), or
        a fork at a symmetric actuation (e.g. alpha = (pi/2, -pi/2) under a load in the symmetry
        plane), where the branch followed turns unstable and the stable shapes are its two mirror
        images — which one the robot takes is not decided by the model, so no side is picked.
        """
        (q0, w0), (q1, w1) = start, end
        t, dt = 0.0, 1.0 / self.settings.continuation_steps
        t_prev, z_prev = None, None
        iterations, calls = 0, 0
        sign = self._det_sign(z, q0, w0, p)
        while t < 1.0 and calls < self.settings.max_continuation_solves:
            if dt < self.settings.min_continuation_step:
                break
            t_next = min(1.0, t + dt)
            z_pred = z if z_prev is None else z + (z - z_prev) * (t_next - t) / (t - t_prev)
            q = q0 + t_next * (q1 - q0)
            w = w0 + t_next * (w1 - w0)
            z_try, ok, _, its = self._newton(z_pred, q, w, p)
            iterations += its
            calls += 1
            if ok and its <= self.settings.corrector_max_iter and self._det_sign(z_try, q, w, p) == sign:
                t_prev, z_prev, z, t = t, z, z_try, t_next
                dt = min(1.5 * dt, 1.0 - t) if t < 1.0 else dt
            else:
                dt /= 2
        return z, t >= 1.0, iterations

    def solve(self, q, w, p, z0, easy_q=None, follow_load: bool = False, unloaded_w=None,
              cold_guess=None) -> SolveResult:
        """Solve ``residual(z, q, w, p) = 0`` from the guess ``z0``.

        On failure (and with ``settings.continuation``) the solve is continued: from the robot
        without forces (``unloaded_w``: the load vector with every force zeroed and the point-force
        locations kept) the forces are ramped in; if that robot is itself hard (near a snap), the
        tube rotations are first ramped in from ``easy_q`` (no relative rotation, untwisted tubes).
        These easier problems start from ``cold_guess``, not from ``z0``: a warm guess for the loaded
        problem is a poor one for the unloaded robot. ``follow_load`` skips the direct attempt (cold
        starts under large loads, where Newton from the zero guess can converge to an unstable,
        looped equilibrium).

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
            if ok:
                return SolveResult(z, True, norm, iterations, "newton")
            candidates.append(z)
            if not self.settings.continuation:
                return self._failed(candidates, q, w, p, iterations)
        steps = []
        if loaded:
            z_free, ok_free, norm_free, its = self._newton(cold, q, start_w, p)
            iterations += its
        else:
            # The unloaded problem is the problem itself, and direct Newton just failed on it.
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
            candidates += [z_cont, z_final]
        return self._failed(candidates, q, w, p, iterations)

    def _failed(self, candidates, q, w, p, iterations) -> SolveResult:
        """The tried unknowns with the smallest finite residual of the real problem."""
        scored = [(self._residual_norm(z, q, w, p), k) for k, z in enumerate(candidates) if np.all(np.isfinite(z))]
        norm, best = min(scored)
        return SolveResult(np.array(candidates[best]), False, norm, iterations, "failed")
