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
    """Initial number of equal continuation steps from the easy problem to the real one."""
    max_continuation_solves: int = 64
    """Cap on rootfinder calls in one continuation (steps are halved on failure)."""

    def __post_init__(self):
        if not (self.tolerance > 0 and np.isfinite(self.tolerance)):
            raise ValueError(f"tolerance must be a positive finite number, got {self.tolerance}")
        for name in ("max_iter", "continuation_steps", "max_continuation_solves"):
            value = getattr(self, name)
            if int(value) != value or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")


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

    def __init__(self, residual_function: ca.Function, settings: SolverSettings | None = None):
        self.settings = settings or SolverSettings()
        self.residual_function = residual_function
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
            },
        )

    def _newton(self, z0, q, w, p):
        z = np.asarray(self.rootfinder(z0, q, w, p)).ravel()
        iterations = int(self.rootfinder.stats()["iter_count"])
        r = np.asarray(self.residual_function(z, q, w, p)).ravel()
        norm = float(np.max(np.abs(r))) if r.size else 0.0
        ok = bool(np.all(np.isfinite(z)) and np.isfinite(norm) and norm <= self.settings.tolerance)
        return z, ok, (norm if np.isfinite(norm) else float("inf")), iterations

    def _continue(self, z, start, end, p):
        """Follow (q, w) linearly from ``start`` (solved by ``z``) to ``end``; halve steps on failure."""
        (q0, w0), (q1, w1) = start, end
        t, dt = 0.0, 1.0 / self.settings.continuation_steps
        iterations, calls = 0, 0
        while t < 1.0 and calls < self.settings.max_continuation_solves:
            t_next = min(1.0, t + dt)
            q = q0 + t_next * (q1 - q0)
            w = w0 + t_next * (w1 - w0)
            z_try, ok, _, its = self._newton(z, q, w, p)
            iterations += its
            calls += 1
            if ok:
                z, t = z_try, t_next
                dt = min(2 * dt, 1.0 - t) if t < 1.0 else dt
            else:
                dt /= 2
        return z, t >= 1.0, iterations

    def solve(self, q, w, p, z0, easy_q=None) -> SolveResult:
        """Solve from guess ``z0``; ``easy_q`` is an actuation with no relative rotation, used as
        the start of rotation continuation."""
        q, w, p, z0 = (np.asarray(v, dtype=float).ravel() for v in (q, w, p, z0))
        z, ok, norm, iterations = self._newton(z0, q, w, p)
        if ok or not self.settings.continuation:
            return SolveResult(z, ok, norm, iterations, "newton" if ok else "failed")
        # 1) continue in the load, from the unloaded robot in the same actuation.
        z_free, ok_free, _, its = self._newton(z0, q, np.zeros_like(w), p)
        iterations += its
        strategy = "load-continuation"
        if not ok_free and easy_q is not None:
            # 2) the unloaded robot itself is hard (near a snap): rotate the tubes in from
            # an actuation without relative rotation, where the tubes are untwisted.
            strategy = "rotation+load-continuation"
            z_easy, ok_easy, _, its = self._newton(z0, easy_q, np.zeros_like(w), p)
            iterations += its
            if ok_easy:
                zero = np.zeros_like(w)
                z_free, ok_free, its = self._continue(z_easy, (easy_q, zero), (q, zero), p)
                iterations += its
        if ok_free:
            z_cont, ok_cont, its = self._continue(z_free, (q, np.zeros_like(w)), (q, w), p)
            iterations += its
            if ok_cont:
                z_final, ok, norm, its = self._newton(z_cont, q, w, p)
                iterations += its
                if ok:
                    return SolveResult(z_final, True, norm, iterations, strategy)
        # Report the plain Newton attempt honestly as failed.
        return SolveResult(z, False, norm, iterations, "failed")
