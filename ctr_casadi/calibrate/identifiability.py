"""What the data determine: standard deviations, correlations and undetermined parameters.

All on the Jacobian J of the residual vector with respect to the SCALED free parameters
x = (theta - theta_nominal) / scale (``ParameterSpace.scales``):

* covariance sigma^2 (J^T J)^-1 with sigma^2 = |r|^2 / (m - p) (Gauss-Newton, m residuals, p free
  parameters), standard deviations and correlations from it;
* ``degenerate``: a singular direction of the column-normalized J below ``min_singular_ratio``
  times the largest singular value (the data cannot tell those parameters apart: e.g. the common
  scale of every tube's stiffness without load, or a tube's rotation offset and a rotation of the
  registration about the insertion axis when every tube has one); the parameter with the largest
  entry of that direction is the one reported and held;
* ``poorly_determined``: a standard deviation above ``max_relative_std`` scales, or a correlation
  beyond ``max_correlation`` (the one with the larger relative deviation of the pair).
"""

from __future__ import annotations

import numpy as np


def covariance(J: np.ndarray, residual: np.ndarray) -> tuple[np.ndarray, float]:
    """(sigma^2 (J^T J)^-1, sigma^2) in the scaled parameters; pinv where J^T J is singular."""
    m, p = J.shape
    dof = max(m - p, 1)
    sigma2 = float(residual @ residual) / dof
    return sigma2 * np.linalg.pinv(J.T @ J), sigma2


def correlations(cov: np.ndarray) -> np.ndarray:
    std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(std, std)
    return np.where(np.isfinite(corr), corr, 0.0)


def degenerate(J: np.ndarray, names, min_singular_ratio: float) -> dict:
    """{name: reason} of the parameters to hold because J has a (near-)null direction; repeated on
    the remaining columns until none is left below the ratio."""
    names, held = list(names), {}
    columns = list(range(len(names)))
    while columns:
        A = J[:, columns]
        norms = np.linalg.norm(A, axis=0)
        blind = [c for c, norm in zip(columns, norms) if not norm > 0]
        if blind:
            for c in blind:
                held[names[c]] = "the data do not depend on it (zero column of the Jacobian)"
                columns.remove(c)
            continue
        _, s, Vt = np.linalg.svd(A / norms, full_matrices=False)
        if s[-1] >= min_singular_ratio * s[0]:
            break
        direction = Vt[-1]
        worst = int(np.flatnonzero(np.abs(direction) >= np.abs(direction).max() * (1 - 1e-9))[-1])
        partners = [names[columns[j]] for j in np.argsort(-np.abs(direction)) if abs(direction[j]) > 0.1 and j != worst]
        held[names[columns[worst]]] = (f"not determined: a direction of the normalized Jacobian with singular value "
                                       f"{s[-1] / s[0]:.2g} x the largest, shared with {', '.join(partners) or 'nothing'}")
        columns.pop(worst)
    return held


def poorly_determined(std_relative: np.ndarray, corr: np.ndarray, names, max_relative_std: float,
                      max_correlation: float) -> dict:
    """{name: reason} of fitted parameters with a deviation or correlation over the limits."""
    held = {}
    for k, name in enumerate(names):
        if not std_relative[k] <= max_relative_std:
            held[name] = f"not determined: standard deviation {std_relative[k]:.3g} x its scale (> {max_relative_std:g})"
    p = len(names)
    for i in range(p):
        for j in range(i + 1, p):
            if abs(corr[i, j]) > max_correlation and names[i] not in held and names[j] not in held:
                k = i if std_relative[i] >= std_relative[j] else j
                other = names[j if k == i else i]
                held[names[k]] = f"not determined apart from {other}: correlation {corr[i, j]:+.6f}"
    return held
