"""The convergence rule, in one place for every solve (Python and generated C): a result counts as
converged iff its residual is finite and its max-abs residual is <= the tolerance. A non-finite
residual (or unknown) has an infinite norm, so the rule is ``norm <= tolerance`` on that norm.
"""

from __future__ import annotations

import casadi as ca
import numpy as np


def residual_norm(residual, *also_finite) -> float:
    """Max-abs of ``residual`` (0 for an empty one); inf if it or any of ``also_finite`` has a
    non-finite entry."""
    r = np.asarray(residual, dtype=float).ravel()
    for other in also_finite:
        if not np.all(np.isfinite(np.asarray(other, dtype=float))):
            return float("inf")
    if not np.all(np.isfinite(r)):
        return float("inf")
    return float(np.max(np.abs(r))) if r.size else 0.0


def is_converged(norm: float, tolerance: float) -> bool:
    """The rule on a norm from ``residual_norm``."""
    return bool(norm <= tolerance)


def symbolic_all_finite(*values):
    """1 if every entry of ``values`` is finite, else 0 (MX/SX).

    A sum propagates NaN and inf (fmax, and so mmax, would skip a NaN), and ``NaN < inf`` and
    ``inf < inf`` are both false. (``x - x == 0`` would not do: CasADi simplifies it to 1.)"""
    total = sum(ca.sum1(ca.fabs(ca.vec(v))) for v in values if v.numel())
    return total < ca.inf if not isinstance(total, int) else ca.DM(1)


def symbolic_residual_norm(residual, *also_finite):
    """``residual_norm`` as a CasADi expression."""
    finite = symbolic_all_finite(residual, *also_finite)
    largest = ca.mmax(ca.fabs(residual)) if residual.numel() else 0 * finite
    return ca.if_else(finite, largest, ca.inf)


def symbolic_is_converged(norm, tolerance: float):
    """``is_converged`` as a CasADi expression (1.0 or 0.0)."""
    return norm <= tolerance
