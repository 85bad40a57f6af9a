"""The piecewise-constant-curvature (PCC) baseline of the seed paper (Table 1, Fig. 7-9, 11-12).

Torsionally rigid tubes (theta_i = alpha_i everywhere, no transmission twist) and NO loads: the
curvature of each section is the bending-stiffness-weighted mean of the precurvature vectors of
the tubes present, u = sum_i EI_i u*_i(alpha_i) / sum_i EI_i, and every section is an exact
circular arc. There is nothing to solve (no unknowns; ``Solution.strategy == "closed-form"``).
The arcs' coefficients are polynomials valid up to a piece angle of ``physics.PHI_MAX``; the graph
reports the largest (``piece_angle_squared``, ``Solution.extras["max_piece_angle"]``).

The loads passed to ``solve`` are validated and then IGNORED, as the paper states for PCC (only
point-force locations matter, because they are transition points and so corners). Sections are
cut at the same transition points (``layout.segments``) and into the same equal pieces as a
``PCSModel`` with the same ``pieces_per_section`` and ``point_force_slots``, so the corners
coincide: that is how the PCS model makes the paper's initial guess for the corner positions P
(§3.2).
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from ..layout.segments import arc_layout
from .base import PIECE_ANGLE_OUTPUT, ShapeModel, check_nodes_per_segment
from .physics import SegmentParameters, arc_piece, bending_angle_squared, bending_curvature


class PCCModel(ShapeModel):
    """Piecewise-constant-curvature CTR baseline: torsionally rigid, loads ignored (closed form).

    ``pieces_per_section`` only sets how many nodes (corners) each exact arc gets.
    """

    name = "pcc"
    default_samples_per_piece = 4

    def __init__(self, robot, pieces_per_section: int = 10, point_force_slots: int = 2,
                 samples_per_piece: int | None = None):
        self.pieces_per_section = check_nodes_per_segment("pieces_per_section", pieces_per_section)
        super().__init__(robot, point_force_slots=point_force_slots, samples_per_piece=samples_per_piece)

    @property
    def n_segments(self) -> int:
        return 2 * self.n_tubes + self.point_force_slots

    def _piece_function(self) -> ca.Function:
        """One exact arc of a section: the curvature of the rigid tubes (theta = alpha, no moment)."""
        states, parameters = self.state_layout, SegmentParameters(self.n_tubes)
        y = ca.SX.sym("y", states.size)
        c = ca.SX.sym("c", parameters.size)
        h = ca.SX.sym("h")
        ei, kappa, _, _ = parameters.split(c)
        R, theta = states.rotation(y), y[states.twist_angle]
        u_xy = bending_curvature(ei, kappa, theta, ca.SX.zeros(2))
        R_piece, d_piece = arc_piece(u_xy, h)
        y_next = states.column(y[states.arc_length] + h, y[states.position] + R @ d_piece, R @ R_piece,
                               ca.SX.zeros(3), theta, y[states.torsion])
        return ca.Function(self.name + "_piece", [y, c, h], [y_next, bending_angle_squared(u_xy, h)], ["y", "c", "h"],
                           ["y_next", "phi2"], {"cse": True})

    def _layout_function(self) -> ca.Function:
        """(q, w, p) -> segment parameters and lengths (SX)."""
        q, w, p = self._sx_inputs()
        lay = arc_layout(q, w, p, self.n_tubes, self.point_force_slots)
        parameters = SegmentParameters(self.n_tubes)
        columns = [parameters.column(seg, lay.tubes) for seg in lay.segments]
        lengths = ca.vertcat(*[seg.length for seg in lay.segments])
        return ca.Function(self.name + "_layout", [q, w, p], [ca.horzcat(*columns), lengths], ["q", "w", "p"],
                           ["segment_parameters", "segment_lengths"], {"cse": True})

    def _build_graph(self) -> ca.Function:
        n, N, states = self.n_tubes, self.pieces_per_section, self.state_layout
        z, q, w, p = self._mx_inputs(0)
        seg_par, seg_len = self._layout_function()(q, w, p)
        y = states.column(0, ca.DM.zeros(3), ca.DM.eye(3), ca.DM.zeros(3), q[0:n], ca.DM.zeros(n))
        arguments = [(seg_par[:, j], seg_len[j] / N) for j in range(seg_par.shape[1])]
        states_out, _, (angles,) = self._chain_segments(self._piece_function(), N, y, seg_len, arguments,
                                                        self.name + "_section")
        extras = {
            "corner_positions": states_out[states.position, 1:],
            "distal_torsion": ca.MX.zeros(n),
            "distal_torsion_target": ca.MX.zeros(n),
            PIECE_ANGLE_OUTPUT: ca.mmax(angles),
        }
        return self._graph_function(z, q, w, p, ca.MX.zeros(0, 1), states_out, extras)

    def default_guess(self, q, w, p) -> np.ndarray:
        return np.zeros(0)

    def solve(self, actuation, loads=None, guess=None, robot=None, solver=None):
        """Evaluate the closed form (``loads`` validated, then ignored; ``guess``/``solver`` unused)."""
        if solver not in (None, "closed-form"):
            raise ValueError(f'PCCModel has no solver to choose (solver must be None), got {solver!r}')
        q, w, p = self.encode(actuation, loads, robot)
        start = time.perf_counter()
        solution = self.solution_from_unknowns(
            np.zeros(0), q, w, p, converged=True, residual_norm=0.0, iterations=0,
            strategy="closed-form", stable=True, stability_margin=float("inf"), actuation=actuation, loads=loads,
        )
        solution.solve_time_s = time.perf_counter() - start
        return solution
