"""Model-agnostic numerics on CasADi Functions residual(z, q, w, p): the convergence rule, Newton
with continuation, the paper's Lyapunov loop, and stability indicators of a Jacobian.

This layer sits below the models (it never imports them) so that ``model.solve`` can use it;
what needs a model (tip Jacobians) lives in ``ctr_casadi.analysis``.
"""

from .continuation import ContinuationRules, follow
from .convergence import is_converged, residual_norm, symbolic_is_converged, symbolic_residual_norm
from .lyapunov import LyapunovSettings, LyapunovSolver
from .newton import NewtonSolver, SolveResult, SolverSettings
from .stability import det_sign, stability_margin
from .status import SolveStatus, status_expression, status_from_values

__all__ = ["ContinuationRules", "LyapunovSettings", "LyapunovSolver", "NewtonSolver", "SolveResult", "SolverSettings", "SolveStatus",
           "det_sign", "follow", "is_converged", "residual_norm", "stability_margin", "status_expression",
           "status_from_values", "symbolic_is_converged", "symbolic_residual_norm"]
