"""Indicators of an equilibrium's stability from the shooting Jacobian J = d residual / d unknowns
at a root: its smallest singular value (the stability margin, -> 0 at a fold, where the robot
snaps) and the sign of its determinant (constant along a branch, flips at a fold or fork).
"""

from __future__ import annotations

import numpy as np


def det_sign(jacobian) -> int:
    """sign(det J) from an LU factorization: +1, -1, or 0 (singular or non-finite); +1 for a
    model without unknowns."""
    J = np.asarray(jacobian, dtype=float)
    if J.size == 0:
        return 1
    if not np.all(np.isfinite(J)):
        return 0
    return int(np.linalg.slogdet(J)[0])


def stability_margin(jacobian) -> float:
    """Smallest singular value of J (inf for a model without unknowns, nan if non-finite)."""
    J = np.asarray(jacobian, dtype=float)
    if J.size == 0:
        return float("inf")
    if not np.all(np.isfinite(J)):
        return float("nan")
    return float(np.linalg.svd(J, compute_uv=False)[-1])
