"""The seed paper's internal loop (§2.3, Theorem 2, Fig. 5) as a solver of the PCS model in its
``formulation="paper"``: unknowns z = [tau_0, P].

Each iteration evaluates the model graph once at (tau_0, P) and

* feeds the computed corner positions back:      P <- xi(q, w, P, tau_0)            (eq. 27)
* steps the proximal torsions (Theorem 2, explicit Euler of the Lyapunov flow, Pi = I):
      tau_0 <- tau_0 - Lambda T^T (tau_L - tau_w),
  with the torsional Jacobian (eq. 34)
      T = dchi/dtau_0 + dchi/dP (I - dxi/dP)^-1 dxi/dtau_0,
  taken from the exact (algorithmic) Jacobian of the graph's residual [tau_L - tau_w, P - xi]
  (T is the Schur complement of its P block), and recomputed every ``jacobian_period``
  iterations (the paper's switching rule: 25). Lambda = gain / sigma_max(T)^2 (a scalar times
  the identity, diagonal positive definite as the theorem asks) keeps the explicit step stable.

It stops when ||tau_L - tau_w||_2 < ``torsion_tolerance`` (the paper's 0.1, our unit 1/m) and
max|P - xi(P)| < ``position_tolerance`` (default 1 um; None = the paper's torsion-only stop). A run
that reaches ``max_iter`` or produces a non-finite value returns ``converged=False``.
``Solution.residual_norm`` is the max-abs of the full residual [tau_L - tau_w, P - xi(P)].

Use it to put the paper's loop beside Newton (iterations, time, result); the default solver of
every model stays Newton with the exact Jacobian (``policy.solve``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..description.validation import count, number, optional, positive, setting, validate_fields


@dataclass
class SolveResult:
    """Unknowns the loop found and how."""

    unknowns: np.ndarray
    converged: bool
    residual_norm: float
    iterations: int
    strategy: str


@dataclass(frozen=True)
class LyapunovSettings:
    """Settings of the paper's internal loop."""

    torsion_tolerance: float = setting(0.1, positive())
    """Stop when ||tau_L - tau_w||_2 is below this [1/m] (the paper's criterion is 0.1)."""
    position_tolerance: float | None = setting(1e-6, optional(positive()))
    """Also require the fixed point of the fed-back corners, max|P - xi(P)| below this [m], to stop.
    None stops on torsion alone, exactly as the paper states its criterion; that can report
    convergence while P is far from its fixed point (measured: a tip 14 cm off on a Table 2 case)."""
    jacobian_period: int = setting(25, count(1))
    """Recompute the torsional Jacobian T every this many iterations (the paper's 25)."""
    gain: float = setting(1.0, number(0.0, 2.0, low_open=True, high_open=True))
    """Lambda = gain / sigma_max(T)^2; 0 < gain < 2 keeps the explicit step stable for fixed T."""
    max_iter: int = setting(2000, count(1))
    """Iterations (graph evaluations) allowed before giving up (converged=False)."""

    def __post_init__(self):
        validate_fields(self)


class LyapunovSolver:
    """Theorem-2 loop on residual(z, q, w, p) = [tau_L - tau_w (n), P - xi(P)] with z = [tau_0, P]
    (``PCSModel(formulation="paper")``); ``solve`` returns a SolveResult."""

    def __init__(self, residual_function, jacobian_function, n_tubes: int, settings: LyapunovSettings | None = None):
        """``jacobian_function(z, q, w, p)`` = d residual / d z; ``n_tubes`` torsions lead z."""
        self.n_tubes = int(n_tubes)
        self.settings = settings or LyapunovSettings()
        self.residual_function = residual_function
        self.jacobian_function = jacobian_function

    def torsional_jacobian(self, z, q, w, p) -> np.ndarray:
        """T (eq. 34) at z = [tau_0, P]: Schur complement of the residual Jacobian's P block."""
        n = self.n_tubes
        jac = np.asarray(self.jacobian_function(z, q, w, p))
        # residual = [chi - tau_w, P - xi]: d/dtau_0 = [dchi/dtau, -dxi/dtau], d/dP = [dchi/dP, I - dxi/dP]
        return jac[:n, :n] - jac[:n, n:] @ np.linalg.solve(jac[n:, n:], jac[n:, :n])

    def solve(self, q, w, p, z0) -> SolveResult:
        s = self.settings
        n = self.n_tubes
        q, w, p, z = (np.asarray(v, dtype=float).ravel() for v in (q, w, p, z0))
        T = step_gain = None
        for iteration in range(s.max_iter + 1):
            r = np.asarray(self.residual_function(z, q, w, p)).ravel()
            if not np.all(np.isfinite(r)):
                return SolveResult(z, False, float("inf"), iteration, "lyapunov")
            torsion_error, position_error = r[:n], r[n:]
            done = np.linalg.norm(torsion_error) < s.torsion_tolerance
            if s.position_tolerance is not None:
                done = done and float(np.max(np.abs(position_error), initial=0.0)) < s.position_tolerance
            if done:
                return SolveResult(z, True, float(np.max(np.abs(r))), iteration, "lyapunov")
            if iteration == s.max_iter:
                break
            if iteration % s.jacobian_period == 0:
                T = self.torsional_jacobian(z, q, w, p)
                sigma_max = np.linalg.norm(T, 2)
                if not (np.isfinite(sigma_max) and sigma_max > 0):
                    return SolveResult(z, False, float(np.max(np.abs(r))), iteration, "lyapunov")
                step_gain = s.gain / sigma_max**2
            tau0 = z[:n] - step_gain * (T.T @ torsion_error)
            corners = z[n:] - position_error  # P <- xi(P): the computed corners fed back
            z = np.concatenate([tau0, corners])
        return SolveResult(z, False, float(np.max(np.abs(r))), s.max_iter, "lyapunov")
