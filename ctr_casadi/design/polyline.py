"""The geometry of a polyline access corridor: the exact region (numpy) and the smooth, conservative
constraint the design NLP puts on every backbone node (CasADi SX), both from the same formulas.

Vertices c_0..c_{P-1} [m] (base frame) with effective radii rho_j (the corridor's radius less the
clearance kept around the backbone). Segment i (c_i -> c_{i+1}, e = c_{i+1} - c_i, L = |e|,
dr = rho_{i+1} - rho_i, |dr| < L) has the radius rho_i + t dr at c_i + t e, and per point p

    h_i(t) = |p - c_i - t e|^2 - (rho_i + t dr)^2,          g_i(t) = h_i(t) / n_i^2,
    t_i    = ((p - c_i) . e + rho_i dr) / (L^2 - dr^2)       (the minimiser of h_i over t),

n_i = min(rho_i, rho_{i+1}). The point is inside segment i's piece iff min over t in [0, 1] of
h_i <= 0 (some ball of the swept radius holds it: with a constant radius, distance to the segment
<= rho), i.e. g_i(clamp(t_i, 0, 1)) <= 0. With ``open_exit`` the half-space beyond the plane
through c_{P-1} normal to the last segment (direction u) is allowed too:
g_exit = -((p - c_{P-1}) . u) / rho_{P-1}. Exact: inside iff min(g_1, ..., g_m) <= 0.

The smooth constraint (one row per node, C-infinity, what IPOPT's exact Hessian sees):

    F(p) = -log(sum_j exp(-b g_j^s)) / b + log(m) / b <= 0,     b = log(m) / margin,

with g_i^s = g_i(sigma_i(t_i)), sigma the smoothed clamp sp(t) - sp(t - 1), sp(x) =
log(1 + exp(k x)) / k, k_i = L_i / (PROJECTION_SMOOTHING n_i) (the clamp rounded over 5 % of the
radius, measured along the segment). It is conservative: sigma_i(t) lies in (0, 1), so
g_i^s >= g_i(clamp(t_i)); the log-sum-exp of m terms is >= min - log(m)/b, so F >= min_j g_j^s
>= the exact min, and F <= 0 implies the exact region. The price: a node in a straight stretch may
go to rho sqrt(1 - margin) (margin 0.02: 1 % of the radius) plus at most ~1.3 (5 %)^2 = 0.3 % of
rho^2 from the rounded clamp near the segment ends.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

#: Width of the smoothed clamp of the projection, as a fraction of the segment's radius n_i.
PROJECTION_SMOOTHING = 0.05


def parameter_count(vertices: int) -> int:
    """Length of the kernel parameter vector: vertices (3 P), effective radii (P), margin."""
    return 4 * vertices + 1


def pack(points: np.ndarray, radii: np.ndarray, margin: float) -> np.ndarray:
    """The kernel parameters [c_0 (3), ..., c_{P-1} (3), rho_0..rho_{P-1}, margin]."""
    return np.concatenate([np.asarray(points, dtype=float).ravel(), np.asarray(radii, dtype=float).ravel(), [margin]])


def _segment_terms(p, a, e, ra, rb, clamp):
    """g_i at the (clamped) projection of p (3 x k numpy, or 3 x 1 SX) onto segment (a, e)."""
    dr = rb - ra
    w = p - a
    dot = w[0, :] * e[0] + w[1, :] * e[1] + w[2, :] * e[2]
    length2 = e[0] ** 2 + e[1] ** 2 + e[2] ** 2
    t = clamp((dot + ra * dr) / (length2 - dr**2), length2, ra, rb)
    q2 = (w[0, :] - t * e[0]) ** 2 + (w[1, :] - t * e[1]) ** 2 + (w[2, :] - t * e[2]) ** 2
    n2 = min(ra, rb) ** 2 if isinstance(p, np.ndarray) else ca.fmin(ra, rb) ** 2
    return (q2 - (ra + t * dr) ** 2) / n2


def _exit_term(p, last, before, rho, lib):
    e = last - before
    norm = lib.sqrt(e[0] ** 2 + e[1] ** 2 + e[2] ** 2)
    past = ((p[0, :] - last[0]) * e[0] + (p[1, :] - last[1]) * e[1] + (p[2, :] - last[2]) * e[2]) / norm
    return -past / rho


def exact_terms(points, vertices, radii, open_exit: bool) -> np.ndarray:
    """(m, k) exact terms g_j of points (k, 3): the segments', then the exit's."""
    p = np.asarray(points, dtype=float).reshape(-1, 3).T
    c, rho = np.asarray(vertices, dtype=float), np.asarray(radii, dtype=float)
    clamp = lambda t, *_: np.clip(t, 0.0, 1.0)  # noqa: E731
    terms = [_segment_terms(p, c[i][:, None], c[i + 1] - c[i], float(rho[i]), float(rho[i + 1]), clamp)
             for i in range(len(c) - 1)]
    if open_exit:
        terms.append(_exit_term(p, c[-1], c[-2], float(rho[-1]), np))
    return np.vstack(terms)


def clearance(points, vertices, radii) -> np.ndarray:
    """Per point (k, 3): max over segments of rho(t) - |p - c(t)| at the clamped minimiser of h
    [m] (> 0 inside; with a constant radius exactly rho - distance to the polyline)."""
    p = np.asarray(points, dtype=float).reshape(-1, 3).T
    c, rho = np.asarray(vertices, dtype=float), np.asarray(radii, dtype=float)
    best = np.full(p.shape[1], -np.inf)
    for i in range(len(c) - 1):
        e, dr = c[i + 1] - c[i], rho[i + 1] - rho[i]
        w = p - c[i][:, None]
        t = np.clip((e @ w + rho[i] * dr) / (e @ e - dr**2), 0.0, 1.0)
        best = np.maximum(best, rho[i] + t * dr - np.linalg.norm(w - np.outer(e, t), axis=0))
    return best


def _smooth_clamp(t, length2, ra, rb):
    """sp(t) - sp(t - 1) with sp(x) = log(1 + exp(k x)) / k written without overflow."""
    k = ca.sqrt(length2) / (PROJECTION_SMOOTHING * ca.fmin(ra, rb))

    def sp(x):
        return ca.fmax(x, 0) + ca.log1p(ca.exp(-k * ca.fabs(x))) / k

    return sp(t) - sp(t - 1)


def row_function(vertices: int, open_exit: bool) -> ca.Function:
    """F(p, c): the smooth corridor row of one point p (3) for kernel parameters c (``pack``)."""
    p, c = ca.SX.sym("p", 3), ca.SX.sym("c", parameter_count(vertices))
    points = [c[3 * j : 3 * j + 3] for j in range(vertices)]
    rho = [c[3 * vertices + j] for j in range(vertices)]
    margin = c[4 * vertices]
    terms = [_segment_terms(p, points[i], points[i + 1] - points[i], rho[i], rho[i + 1], _smooth_clamp)
             for i in range(vertices - 1)]
    if open_exit:
        terms.append(_exit_term(p, points[-1], points[-2], rho[-1], ca))
    g = ca.vertcat(*terms)
    count = g.numel()
    if count == 1:
        return ca.Function("corridor_row", [p, c], [g], ["p", "c"], ["F"])
    b = math.log(count) / margin
    low = ca.mmin(g)  # the shift keeps exp() in range; F does not depend on it
    value = low - ca.log(ca.sum1(ca.exp(-b * (g - low)))) / b + margin
    return ca.Function("corridor_row", [p, c], [value], ["p", "c"], ["F"])


def node_functions(vertices: int, open_exit: bool, count: int) -> tuple:
    """(F, dF/dp, d2F/dp2) of ``row_function`` mapped over ``count`` nodes (3 x count, c shared):
    1 x count, 3 x count, 3 x 3 count. The kernels use the explicit node gradient and 3 x 3 Hessian
    instead of differentiating F through the backbone (``kernels.py``)."""
    row = row_function(vertices, open_exit)
    p, c = ca.SX.sym("p", 3), ca.SX.sym("c", row.size1_in(1))
    value = row(p, c)
    hessian, gradient = ca.hessian(value, p)
    pieces = {"F": value, "dF": gradient, "d2F": hessian}
    return tuple(ca.Function(f"corridor_{name}", [p, c], [expression], {"cse": True})
                 .map(f"corridor_{name}_nodes", "serial", count, [1], []) for name, expression in pieces.items())
