"""Indicators of an equilibrium's stability from the shooting Jacobian J = d residual / d unknowns
at a root: its smallest singular value (the stability margin, -> 0 at a fold, where the robot
snaps) and the sign of its determinant (constant along a branch, flips at a fold or fork).
"""

from __future__ import annotations

import numpy as np

from .status import status_from_values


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


def judge(jacobian_function, reference_sign: int, z, q, w, p, residual_ok: bool,
          continuation_failed: bool = False, certificate_function=None) -> dict:
    """{status, stable, stability_margin[, certificate_margin, certificate_failure]} of unknowns z
    of residual(z, q, w, p): the Jacobian ``jacobian_function(z, q, w, p)`` at z gives the margin
    and the det sign; ``stable`` is sign == ``reference_sign`` and, with ``certificate_function``
    ((z, q, w, p) -> ``numerics.certificate.Certificate`` or None), the root's certificate passed
    (stable then means certified); ``residual_ok``: z passed the solver's convergence rule;
    ``continuation_failed``: a continuation ran and did not reach the real problem."""
    z = np.asarray(z, dtype=float).ravel()
    finite = bool(np.all(np.isfinite(z)))
    if finite and z.size:
        jac = np.asarray(jacobian_function(z, q, w, p), dtype=float)
        margin, sign = stability_margin(jac), det_sign(jac)
    else:
        margin, sign = (float("inf"), 1) if finite else (float("nan"), 0)
    stable = bool(sign == reference_sign)
    extra = {}
    if certificate_function is not None and finite and z.size and residual_ok:
        certificate = certificate_function(z, q, w, p)
        if certificate is not None:
            stable = stable and not certificate.refuted
            extra = {"certificate_margin": certificate.margin, "certificate_failure": certificate.failure}
    status = status_from_values(residual_ok=bool(residual_ok), finite=finite, sign_ok=stable,
                                ramp_failed=bool(continuation_failed))
    return {"status": status, "stable": stable, "stability_margin": float(margin), **extra}
