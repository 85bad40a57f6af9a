"""The NLP's actuation variables of one target for n tubes, and their bounds.

    a = [alpha_1..alpha_n (rad), beta_n (mm), beta_1 - beta_2, ..., beta_{n-1} - beta_n (mm)]

With the gaps >= 0 the beta ordering of conventions.md is a bound; with the tube lengths fixed,
gap_i <= L_i - L_{i+1} (tip ordering l_i >= l_{i+1}) and beta_n <= L_n - min_exposed_length are
bounds too (exact: IPOPT runs with ``bound_relax_factor = 0``). With a free length they depend on
the design and become constraint rows of the kernels (``ordering_rows``).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..description.robot import Actuation

#: Scale of the actuation regularization: 1 rad for the alphas, 10 mm for the beta variables.
ROTATION_SCALE, TRANSLATION_SCALE = 1.0, 10.0


def size(n_tubes: int) -> int:
    return 2 * n_tubes


def beta_from(a, n_tubes: int):
    """beta [m] (a CasADi column, or numpy for numeric ``a``) of the actuation variables ``a``."""
    betas = [a[n_tubes]]
    for gap in range(n_tubes - 2, -1, -1):  # beta_i = beta_{i+1} + gap_i, outermost first
        betas.insert(0, betas[0] + a[n_tubes + 1 + gap])
    if isinstance(a, (ca.MX, ca.SX)):
        return 1e-3 * ca.vertcat(*betas)
    return 1e-3 * np.array(betas, dtype=float)


def q_of(a, n_tubes: int):
    """The model's actuation q = [alpha, beta] (symbolic)."""
    return ca.vertcat(a[0:n_tubes], beta_from(a, n_tubes))


def actuation_of(variables, n_tubes: int) -> Actuation:
    v = np.asarray(variables, dtype=float).ravel()
    return Actuation(tuple(v[:n_tubes]), tuple(beta_from(v, n_tubes)))


def variables_of(actuation: Actuation) -> np.ndarray:
    b = 1e3 * np.asarray(actuation.beta, dtype=float)
    return np.concatenate([actuation.alpha, [b[-1]], b[:-1] - b[1:]])


def bounds(lengths, settings, lengths_free: bool) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) of a for tube lengths ``lengths`` [m]; with ``lengths_free`` the length
    bounds are left to the ordering rows (+inf here)."""
    L = np.asarray(lengths, dtype=float)
    n = L.size
    lower = np.concatenate([np.full(n, -settings.rotation_bound), np.zeros(n)])
    if lengths_free:
        upper_beta = np.full(n, np.inf)
    else:
        upper_beta = np.concatenate([[1e3 * (L[-1] - settings.min_exposed_length)], 1e3 * (L[:-1] - L[1:])])
    return lower, np.concatenate([np.full(n, settings.rotation_bound), upper_beta])


def sampling_bounds(lengths, settings) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of the random starting actuations: every rotation once (alpha in [-pi, pi]) and the
    translations of the start robot."""
    lower, upper = bounds(lengths, settings, lengths_free=False)
    n = len(lengths)
    lower[:n], upper[:n] = -np.pi, np.pi
    return lower, upper


def ordering_rows(a, p_lengths, n_tubes: int, min_exposed_length: float):
    """Rows >= 0 [mm] of a free-length design: l_i - l_{i+1} (i < n) and l_n - min_exposed,
    l_i = L_i - beta_i, from the total lengths ``p_lengths`` [m] (symbolic)."""
    beta = beta_from(a, n_tubes)
    exposed = [p_lengths[i] - beta[i] for i in range(n_tubes)]
    rows = [exposed[i] - exposed[i + 1] for i in range(n_tubes - 1)] + [exposed[-1] - min_exposed_length]
    return 1e3 * ca.vertcat(*rows)


def rotation_pairs(n_tubes: int) -> tuple[tuple[int, int], ...]:
    """Every pair (i, j), i < j, of the relative-rotation rows."""
    return tuple((i, j) for i in range(n_tubes) for j in range(i + 1, n_tubes))


def regularization_scale(n_tubes: int) -> np.ndarray:
    return np.concatenate([np.full(n_tubes, ROTATION_SCALE), np.full(n_tubes, TRANSLATION_SCALE)])
