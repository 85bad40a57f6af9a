"""Model-agnostic numerics on CasADi Functions residual(z, q, w, p): the convergence rule, the
solve policy's settings, the paper's Lyapunov loop, stability indicators of a Jacobian and the
stability certificate's numpy part.

This layer sits below the models (it never imports them); what needs a model (tip Jacobians)
lives in ``ctr_casadi.analysis``, the solve policy's graphs in ``ctr_casadi.codegen``.
"""

from .convergence import is_converged, residual_norm, symbolic_is_converged, symbolic_residual_norm
from .lyapunov import LyapunovSettings, LyapunovSolver, SolveResult
from .settings import SolverSettings
from .stability import det_sign, stability_margin
from .status import SolveStatus, status_expression, status_from_values

__all__ = ["LyapunovSettings", "LyapunovSolver", "SolveResult", "SolverSettings", "SolveStatus",
           "det_sign", "is_converged", "residual_norm", "stability_margin", "status_expression",
           "status_from_values", "symbolic_is_converged", "symbolic_residual_norm"]
