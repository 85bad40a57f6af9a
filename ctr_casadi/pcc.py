"""The piecewise-constant-curvature (PCC) baseline of the seed paper (Table 1, Fig. 7-9, 11-12).

Torsionally rigid tubes (theta_i = alpha_i everywhere, no transmission twist) and NO loads: the
curvature of each section is the bending-stiffness-weighted mean of the precurvature vectors of
the tubes present, u = sum_i EI_i u*_i(alpha_i) / sum_i EI_i, and every section is an exact
circular arc. There is nothing to solve (no unknowns; ``Solution.strategy == "closed-form"``).

The loads passed to ``solve`` are validated and then IGNORED, as the paper states for PCC (only
point-force locations matter, because they are transition points and so corners). The graph is
the PCS chain (pcs.py) with moments and torsions frozen out, so its corners coincide with those
of a ``PCSModel`` with the same ``pieces_per_section`` and ``point_force_slots``; that is how the
paper's initial guess for the corner positions P (§3.2) is made.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from .pcs import PCSModel


class PCCModel(PCSModel):
    """Piecewise-constant-curvature CTR baseline: torsionally rigid, loads ignored (closed form).

    ``pieces_per_section`` only sets how many backbone points each (exact) arc gets.
    """

    name = "pcc"

    def __init__(self, robot, pieces_per_section: int = 10, point_force_slots: int = 2):
        super().__init__(
            robot, pieces_per_section=pieces_per_section, order=1, formulation="shooting",
            point_force_slots=point_force_slots,
        )

    def _n_graph_unknowns(self) -> int:
        return 0

    def _build_graph(self) -> ca.Function:
        n, N = self.n_tubes, self.pieces_per_section
        pieces = self._piece_function(fed_back=False, rigid=True).mapaccum(self.name + "_section", N)
        layout = self._layout_function()
        z, q, w, p = self._mx_inputs(0)
        seg_par, seg_len, _, _, _, _ = layout(q, w, p)
        alpha = q[0:n]
        y = ca.vertcat(0, ca.DM.zeros(3), ca.reshape(ca.DM.eye(3), 9, 1), ca.DM.zeros(3), alpha, ca.DM.zeros(n))
        columns = [y]
        for j in range(seg_par.shape[1]):
            ys = pieces(y, seg_par[:, j], seg_len[j] / N, ca.DM.zeros(3))
            columns.append(ys)
            y = ys[:, -1]
        states = ca.horzcat(*columns)
        extras = {
            "corner_positions": states[1:4, 1:],
            "distal_torsion": ca.MX.zeros(n),
            "distal_torsion_target": ca.MX.zeros(n),
        }
        return self._graph_function(z, q, w, p, ca.MX.zeros(0, 1), states, extras)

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
            strategy="closed-form", actuation=actuation, loads=loads,
        )
        solution.solve_time_s = time.perf_counter() - start
        return solution
