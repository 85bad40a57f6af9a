"""Symbolic layout of the exposed robot along arc length, shared by every model graph.

The order of the transition points (tube tips, starts of curvature, point-force locations) changes
with the actuation and the tube design, and both are *inputs* of a model's CasADi Function. So the
points are sorted inside the graph with a sorting network of ``fmin``/``fmax``, and the state of
each segment between consecutive points (which tubes are present, which are curved) is decided
symbolically from the segment's midpoint. Zero-length segments (coincident points) are harmless.

The internal force is known in closed form for every model: n(s) is the sum of all forces applied
beyond s (global force balance does not depend on the shape). ``Segment.force_at_end`` and
``Segment.force_per_length`` give it piecewise: n(s) = force_at_end + force_per_length (end - s).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from .vectors import DesignVector, LoadVector, SymbolicTubes


def sorted_network(values: list) -> list:
    """Sort symbolic scalars ascending with an odd-even transposition network (exact values kept)."""
    values = list(values)
    n = len(values)
    for rnd in range(n):
        for k in range(rnd % 2, n - 1, 2):
            a, b = values[k], values[k + 1]
            values[k], values[k + 1] = ca.fmin(a, b), ca.fmax(a, b)
    return values


@dataclass(frozen=True)
class Segment:
    """One stretch [start, end] of exposed backbone between consecutive transition points."""

    start: object
    end: object
    present: list
    """1 where tube i exists on this segment (s < l_i), else 0."""
    curved: list
    """1 where tube i is in its curved part on this segment (s > Ls_i - beta_i), else 0."""
    force_at_end: object
    """Internal force n(end) [N], base frame: every force applied beyond the segment."""
    force_per_length: object
    """Distributed force on the segment [N/m], base frame (distributed load plus self-weight)."""

    @property
    def length(self):
        return self.end - self.start


@dataclass(frozen=True)
class ArcLayout:
    """The exposed robot cut at its transition points, for one (q, w, p)."""

    tubes: SymbolicTubes
    alpha: list
    beta: list
    tip_arc_lengths: list
    """l_i = L_i - beta_i."""
    curvature_starts: list
    """Ls_i - beta_i (may be negative: the curvature starts inside the actuation unit)."""
    transition_points: list
    """The sorted transition points (tube tips, curvature starts clipped at 0, point forces)."""
    segments: list
    tip_forces: object
    tip_moment: object
    point_s: object
    point_forces: object
    distributed_force: object
    gravity: object


def arc_layout(q, w, p, n_tubes: int, point_force_slots: int) -> ArcLayout:
    """Cut the exposed robot at its transition points (all symbolic in q, w, p: SX or MX)."""
    tubes = DesignVector(n_tubes).split(p)
    alpha = [q[i] for i in range(n_tubes)]
    beta = [q[n_tubes + i] for i in range(n_tubes)]
    tips = [L - b for L, b in zip(tubes.length, beta)]
    curve_starts = [ls - b for ls, b in zip(tubes.straight_length, beta)]
    tip_forces, tip_moment, point_s, point_f, distributed, gravity = LoadVector(n_tubes, point_force_slots).split(w)
    point_list = [point_s[k] for k in range(point_force_slots)]
    points = sorted_network([ca.fmax(c, 0) for c in curve_starts] + tips + point_list)
    # The innermost tip is the largest point for valid actuation; the sort keeps it last.
    bounds = [ca.DM(0)] + points
    raw = []
    for j in range(len(points)):
        start, end = bounds[j], bounds[j + 1]
        mid = 0.5 * (start + end)
        # "<=" only matters for zero-length segments at a tip: they keep the tube ending there,
        # so that some tube is present on every segment (the innermost tip is the last point).
        present = [ca.if_else(mid <= tips[i], 1, 0) for i in range(n_tubes)]
        curved = [ca.if_else(mid > curve_starts[i], 1, 0) for i in range(n_tubes)]
        weight = sum(present[i] * tubes.mass_per_length[i] for i in range(n_tubes))
        per_length = distributed + weight * gravity
        beyond = ca.DM.zeros(3)
        for i in range(n_tubes):
            beyond += ca.if_else(tips[i] > mid, tip_forces[:, i], ca.DM.zeros(3))
        for k in range(point_force_slots):
            beyond += ca.if_else(point_s[k] > mid, point_f[:, k], ca.DM.zeros(3))
        raw.append((start, end, present, curved, beyond, per_length))
    segments = []
    distributed_beyond = ca.DM.zeros(3)
    for start, end, present, curved, beyond, per_length in reversed(raw):
        segments.append(Segment(start, end, present, curved, beyond + distributed_beyond, per_length))
        distributed_beyond = distributed_beyond + per_length * (end - start)
    segments.reverse()
    return ArcLayout(
        tubes=tubes,
        alpha=alpha,
        beta=beta,
        tip_arc_lengths=tips,
        curvature_starts=curve_starts,
        transition_points=points,
        segments=segments,
        tip_forces=tip_forces,
        tip_moment=tip_moment,
        point_s=point_s,
        point_forces=point_f,
        distributed_force=distributed,
        gravity=gravity,
    )
