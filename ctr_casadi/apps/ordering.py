"""An order of many configurations in which each one is a neighbour of the one before, so that a
chained warm step (``policy.batch_chain``) starts every solve close to its root.

The order is a Hilbert curve through the actuation space: every coordinate scaled to [0, 1] by
its range in the batch and then by a weight, quantized to a few bits, and the points sorted by
their Hilbert index (Skilling's transpose algorithm, vectorized over the points). The weights
say how far a unit step of each coordinate moves the unknowns z: the median over a few solved
configurations of |dz/dq_j| (the implicit-function derivative -J^-1 dr/dq_j) times the range of
q_j. Measured on 3000-configuration slices of the 10^6 Table 2 workspace (PCS, 12 chord steps):
the weighted Hilbert order needs 7.3 chord steps per configuration and sends 4 of 3000 past
stage 0; unweighted Hilbert 8.4 (23), a Morton (Z) order 7.7 weighted / 8.8 unweighted, a
boustrophedon grid 8.0-8.7, a greedy nearest-neighbour tour 8.1 (its few long jumps cost more than
its short steps save, and it is a Python loop).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..models.base import ShapeModel


def normalized(X: np.ndarray, weights=None) -> np.ndarray:
    """Each column of X (K, D) scaled to [0, 1] by its range, then by ``weights`` / max(weights)."""
    low, high = X.min(axis=0), X.max(axis=0)
    U = (X - low) / np.where(high > low, high - low, 1.0)
    if weights is not None:
        weights = np.asarray(weights, dtype=float)
        U = U * (weights / weights.max())
    return np.clip(U, 0.0, 1.0)


def hilbert_keys(C: np.ndarray, bits: int) -> np.ndarray:
    """Hilbert index (uint64) of integer points C (K, D) in [0, 2^bits)^D; D * bits <= 64."""
    K, D = C.shape
    if D * bits > 64:
        raise ValueError(f"D * bits must be <= 64, got {D} * {bits}")
    X = [np.ascontiguousarray(C[:, i], dtype=np.uint64) for i in range(D)]
    one, top = np.uint64(1), np.uint64(1 << (bits - 1))
    Q = top
    while Q > one:  # undo the excess work of the axes' rotations and reflections, top bit first
        P = Q - one
        for i in range(D):
            hit = (X[i] & Q) != 0
            if i == 0:
                X[0] = np.where(hit, X[0] ^ P, X[0])
                continue
            t = (X[0] ^ X[i]) & P
            X[0] = np.where(hit, X[0] ^ P, X[0] ^ t)
            X[i] = np.where(hit, X[i], X[i] ^ t)
        Q >>= one
    for i in range(1, D):  # Gray encode
        X[i] = X[i] ^ X[i - 1]
    t = np.zeros(K, dtype=np.uint64)
    Q = top
    while Q > one:
        t = np.where((X[D - 1] & Q) != 0, t ^ (Q - one), t)
        Q >>= one
    X = [x ^ t for x in X]
    key = np.zeros(K, dtype=np.uint64)
    for b in range(bits - 1, -1, -1):  # interleave the transposed bits, most significant first
        for i in range(D):
            key = (key << one) | ((X[i] >> np.uint64(b)) & one)
    return key


def hilbert_order(X: np.ndarray, weights=None, bits: int | None = None) -> np.ndarray:
    """The permutation of the rows of X (K, D) along a Hilbert curve of the weighted, normalized
    coordinates. Default ``bits``: two more per coordinate than K points fill (finer cells
    hardly change the order), at most 64 // D."""
    K, D = X.shape
    if bits is None:
        bits = int(min(64 // D, max(3, np.ceil(np.log2(max(K, 2)) / D) + 2)))
    top = (1 << bits) - 1
    C = np.minimum((normalized(X, weights) * (top + 1)).astype(np.uint64), top)
    return np.argsort(hilbert_keys(C, bits), kind="stable")


def actuation_sensitivity_function(model: ShapeModel) -> ca.Function:
    """``<model>_dz_dq(z, q, w, p) -> dz/dq`` (n_z x 2n) at a root z: -J^-1 dr/dq, from the graph
    (cached on the model)."""
    cache = model.__dict__.setdefault("_ordering_functions", {})
    if "dz_dq" not in cache:
        graph = model.graph_with_directions(2, residual_only=True)
        z, q, w, p = (ca.MX.sym(graph.name_in(k), graph.sparsity_in(k)) for k in range(4))
        residual = graph(z, q, w, p)
        derivative = ca.jacobian(residual, ca.vertcat(z, q))
        n_z = z.numel()
        dz_dq = -ca.solve(derivative[:, :n_z], derivative[:, n_z:])
        cache["dz_dq"] = ca.Function(model.name + "_dz_dq", [z, q, w, p], [dz_dq], ["z", "q", "w", "p"], ["dz_dq"])
    return cache["dz_dq"]


def sensitivity_weights(model: ShapeModel, Q: np.ndarray, Z: np.ndarray, W: np.ndarray, p: np.ndarray,
                        span: np.ndarray) -> np.ndarray | None:
    """Per-coordinate weights of the order: the median over the solved rows (Q, Z, W: (M, .)) of
    ``|dz/dq_j| * span_j`` (``span``: the range of each coordinate in the batch). None if no row
    is given or the derivatives are not finite."""
    if len(Q) == 0 or model.n_unknowns == 0:
        return None
    dz_dq = actuation_sensitivity_function(model)
    norms = [np.linalg.norm(np.asarray(dz_dq(z, q, w, p)), axis=0) * span for q, z, w in zip(Q, Z, W)]
    weights = np.median(np.array(norms), axis=0)
    if not np.all(np.isfinite(weights)) or weights.max() <= 0:
        return None
    return np.maximum(weights, 1e-3 * weights.max())
