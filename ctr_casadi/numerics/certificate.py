"""A sufficient condition for the stability of a clamped-free rod equilibrium under conservative
(dead) loads: the Jacobi (conjugate-point) test of the second variation, evaluated on the Jacobi
fields of the equilibrium (the variational solutions from the clamped base), model-agnostic.

The energy's second variation is positive definite (strong Legendre condition holding: the
stiffnesses are positive) iff, walking from the base to the tip, (Ha, Park & Dupont, IEEE T-BME
63(6) 2016; the index theorem of the calculus of variations)

1. no conjugate point lies in (0, L]: no nonzero Jacobi field from the clamped base has all its
   free configuration coordinates zero at an interior arc length s (while meeting the free-end
   conditions of the coordinates that ended before s);
2. at every free end (a tube's tip, the robot tip) the end's quadratic form is positive: replacing,
   one coordinate at a time, the coordinate's row of the configuration block U by its momentum row
   keeps det U of the same sign (the ratio of the two determinants is that coordinate's pivot of
   P U^-1: Sylvester's criterion, nested over the coordinates that end there).

Input: at each node k the Jacobi fields as two square blocks (rows = coordinates, columns = the
independent fields): ``config[k]`` = U(s_k) and ``momentum[k]`` = P(s_k), paired so that U^T P is
symmetric (a Lagrangian frame), and for each coordinate the arc length at which it ends. Past its
end a coordinate's pair is swapped, (u, p) -> (p, -u), so that the same test "U nonsingular"
reads its free-end condition p = 0 (its momentum is frozen past its end).

Condition 1 is counted, not only sign-checked: a conjugate point of multiplicity 2 (a symmetric
rod buckling in two planes at once) leaves det U positive on both sides. The unitary matrix
W = (U - i c P)(U + i c P)^-1 has an eigenvalue -1 exactly where U is singular and its
eigenvalues turn one way; the net number of them passing -1 over a step is
(the step's total eigen-phase change, -2 arg of det(U + i c P) over the step, minus the change of
the sum of their principal phases) / 2 pi, an integer whatever the multiplicity.

The measure (``Certificate.margin``): the smallest normalized determinant
det U / sqrt(det(U^T U + P^T P)) (in [-1, 1], independent of the choice of fields, 0 exactly where
U is singular) over the free-end checks (the frames just after each swap). At the tip the last
frame's U is P(L), d residual / d z up to positive row scales: the measure goes to 0 at a fold.
(Over interior nodes it would vanish at the base, the clamped start, so there only its sign and
the eigenvalue count are checked; a failed interior check makes the margin <= 0.)
The test is sampled at the nodes: a conjugate point is located at the first node past it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Largest eigen-phase change of W (summed over its eigenvalues) over one step that the
#: counting resolves: beyond it the step is reported as too coarse (not certified).
MAX_PHASE_STEP = np.pi


@dataclass(frozen=True)
class Certificate:
    """The outcome of ``certify``."""

    certified: bool
    """True: every check passed (a sufficient condition for a strict local energy minimum)."""
    margin: float
    """Smallest normalized determinant det U / sqrt(det(U^T U + P^T P)) over the free-end checks
    (module docstring); <= 0 if a check failed (-0.0 for a conjugate point found by counting)."""
    failure_arc_length: float = float("nan")
    """Arc length [m] of the node where the first check failed (nan if certified)."""
    failure: str = ""
    """One line: which check failed and where (empty if certified)."""
    conclusive: bool = True
    """False when the nodes are too coarse for the eigenvalue count (a phase step over
    ``MAX_PHASE_STEP``): the test neither certifies nor refutes the root, which is then judged
    by the det sign alone (``refuted`` is False). A coarse model (PCS with 1 piece per section)
    can be right to the micrometre and still too coarsely sampled for this count."""

    @property
    def refuted(self) -> bool:
        """The test shows the root is not certified (a check failed on sufficiently fine nodes)."""
        return self.conclusive and not self.certified


def _normalized_dets(U, P) -> np.ndarray:
    """``normalized_det`` of each frame of (F, m, m) stacks (one batched slogdet each)."""
    finite = np.all(np.isfinite(U), axis=(1, 2)) & np.all(np.isfinite(P), axis=(1, 2))
    eye = np.eye(U.shape[1])
    U, P = np.where(finite[:, None, None], U, eye), np.where(finite[:, None, None], P, eye)
    sign, logdet = np.linalg.slogdet(U)
    gram_sign, gram_logdet = np.linalg.slogdet(np.matmul(U.transpose(0, 2, 1), U) + np.matmul(P.transpose(0, 2, 1), P))
    ok = finite & (sign != 0) & (gram_sign > 0)
    return np.where(ok, sign * np.exp(np.where(ok, logdet - 0.5 * gram_logdet, 0.0)), 0.0)


def normalized_det(U, P) -> float:
    """det U / sqrt(det(U^T U + P^T P)) of a Lagrangian frame (U; P): in [-1, 1], 0 where U is
    singular, unchanged by a change of the fields (columns) of positive determinant."""
    U, P = np.asarray(U, dtype=float), np.asarray(P, dtype=float)
    if U.size == 0:
        return 1.0
    return float(_normalized_dets(U[None], P[None])[0])


def _phases(U, P):
    """(arg det(U + i P), sum of the principal eigen-phases of W = (U - i P)(U + i P)^-1) of each
    frame of (F, m, m) stacks."""
    A = U + 1j * P
    W = np.linalg.solve(A.transpose(0, 2, 1), (U - 1j * P).transpose(0, 2, 1)).transpose(0, 2, 1)  # (U - iP) A^-1
    return np.angle(np.linalg.det(A)), np.sum(np.angle(np.linalg.eigvals(W)), axis=1)


def _frames(arc_length, config, momentum, ends, tolerance):
    """The frames walked by ``certify``, in order, as arrays: (node index (F,), end coordinate
    (F,), -1 for a "step" frame at a new node (s > tolerance), U (F, m, m), P (F, m, m)). At
    node k the coordinates that ended at an earlier node are swapped, then each one ending at
    k (s >= end - tolerance for the first time) is swapped in row order, one "end j" frame per
    swap. Past its end a coordinate's row pair is (p, -u) of the node's own values (its momentum
    is frozen there)."""
    K, m = config.shape[:2]
    reached = arc_length[:, None] >= ends[None, :] - tolerance
    end_node = np.where(reached.any(axis=0), np.argmax(reached, axis=0), K)  # (m,)
    steps = np.flatnonzero(arc_length > tolerance)
    ending = np.flatnonzero(end_node < K)
    nodes = np.concatenate([steps, end_node[ending]])
    coordinate = np.concatenate([np.full(steps.size, -1), ending])
    order = np.lexsort((coordinate, nodes))  # node by node, the step first, then ends in row order
    nodes, coordinate = nodes[order], coordinate[order]
    rows = np.arange(m)
    swapped = (end_node[None, :] < nodes[:, None]) | (
        (end_node[None, :] == nodes[:, None]) & (rows[None, :] <= coordinate[:, None]))
    swap = swapped[:, :, None]
    U = np.where(swap, momentum[nodes], config[nodes])
    P = np.where(swap, -config[nodes], momentum[nodes])
    return nodes, coordinate, U, P


def certify(arc_length, config, momentum, ends, end_names=None, tolerance: float = 1e-12) -> Certificate:
    """The conjugate-point certificate (module docstring) of Jacobi fields sampled at nodes.

    arc_length (K,) nondecreasing [m]; config, momentum (K, m, m): U and P at each node (momentum
    already scaled to the units of config by one positive factor); ends (m,): where each
    coordinate ends [m]; end_names: m names for the messages; tolerance: an arc length within it
    of an end is at the end (and the nodes with s <= tolerance are the clamped base, skipped).
    Every frame is checked at once (batched numpy); the first failing frame is reported."""
    arc_length = np.asarray(arc_length, dtype=float).ravel()
    config, momentum = np.asarray(config, dtype=float), np.asarray(momentum, dtype=float)
    ends = np.asarray(ends, dtype=float).ravel()
    if config.shape != momentum.shape or config.ndim != 3 or config.shape[0] != arc_length.size \
            or config.shape[1] != config.shape[2] or ends.size != config.shape[1]:
        raise ValueError("config and momentum must be (K, m, m) with K arc lengths and m ends")
    names = list(end_names) if end_names is not None else [f"coordinate {j}" for j in range(ends.size)]
    nodes, coordinate, U, P = _frames(arc_length, config, momentum, ends, tolerance)
    measures = _normalized_dets(U, P) if ends.size else np.ones(nodes.size)
    bad = np.flatnonzero(~(measures > 0))
    first_bad = int(bad[0]) if bad.size else nodes.size
    checked = slice(0, first_bad)  # the phases of the frames before the first failed measure
    phase, eigen_phase = _phases(U[checked], P[checked]) if ends.size else (np.zeros(first_bad),) * 2
    turn = -2.0 * np.angle(np.exp(1j * np.diff(phase)))
    crossings = (turn - np.diff(eigen_phase)) / (2 * np.pi)
    is_step = coordinate[1:first_bad] < 0
    coarse = is_step & (np.abs(turn) > MAX_PHASE_STEP)
    counted = is_step & (np.round(crossings) != 0)
    phase_bad = np.flatnonzero(coarse | counted)
    end_measures = measures[coordinate >= 0]
    if not bad.size and not phase_bad.size:
        return Certificate(True, float(np.min(end_measures)) if end_measures.size else float("inf"))
    failed = int(phase_bad[0]) + 1 if phase_bad.size else first_bad
    before = measures[:failed][coordinate[:failed] >= 0]
    margin = float(np.min(before)) if before.size else float("inf")
    s = float(arc_length[nodes[failed]])
    where = f"s = {s * 1e3:.3f} mm"
    if failed == first_bad:
        measure = float(measures[failed])
        kind = int(coordinate[failed])
        margin = min(margin, measure) if kind >= 0 else margin
        what = "conjugate point" if kind < 0 else f"{names[kind]}'s free end not definite"
        return Certificate(False, min(margin, measure), s, f"{what} at {where} (normalized det {measure:.3g})")
    if coarse[failed - 1]:
        return Certificate(False, float("nan"), s, f"not certified: Jacobi fields too coarsely sampled at {where} "
                           f"(judged by the det sign alone)", conclusive=False)
    return Certificate(False, min(margin, -0.0), s, f"conjugate point of even multiplicity before {where}")
