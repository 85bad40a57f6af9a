"""The geometrically exact Cosserat-rod model of externally loaded CTRs (Rucker, Jones & Webster,
IEEE T-RO 2010), in the Bishop frame of docs/conventions.md. This file holds the physics only;
the solve is ``ctr_casadi.policy.solve``.

State along s (one column of the graph's state matrix):
    y = [s, p (3), R_B (9, column-major), m (3), theta (n), tau (n)]
with p the backbone position, R_B the Bishop frame, m the internal moment (base frame), theta_i
the angle of tube i's material frame about z_B and tau_i its torsion. Equations (no pre-torsion,
constant precurvature, tubes share the bending curvature u = [ux, uy, 0] of the Bishop frame):

    p' = R e3,  R' = R [u]x,  m' = -(R e3) x n(s),
    [ux, uy] = (sum_i EI_i u*_i + (R^T m)_xy) / sum_i EI_i,   u*_i = k_i [-sin th_i, cos th_i]
    th_i' = tau_i,  tau_i' = (EI_i / GJ_i) k_i (ux cos th_i + uy sin th_i)

with n(s) known in closed form (``layout.segments``). Shooting unknowns z = [m_xy(0) / sum EI, tau(0)]
(all in 1/m); residuals = [(R^T (m - M_tip))_xy / EI_1 at l_1, tau_i(l_i) - (tip moment about
the tube's axis) / GJ_i]. Tube i's torsion is frozen after its tip, so tau_i(l_i) is read at the
robot tip.
"""

from __future__ import annotations

import dataclasses
import threading

import casadi as ca

from ..layout.segments import arc_layout
from .base import ShapeModel, check_nodes_per_segment
from .physics import (SegmentParameters, bending_curvature, distal_moment_error, distal_torsion_target, initial_state,
                      skew, torsion_rate)


#: RK4 steps per segment of a Cosserat model's coarse twin (``continuation_model``). Over the 50
#: Table 4 configurations under the Table 3 load its roots are within 1.4 % of Cosserat-12's, and
#: the polish takes at most 4 Newton iterations; with 1 step per segment 4 of the 50 polishes failed.
CONTINUATION_STEPS_PER_SEGMENT = 2
_TWIN_LOCK = threading.Lock()


class CosseratModel(ShapeModel):
    """Exact Cosserat-rod CTR model, RK4 with a fixed number of steps per segment."""

    name = "cosserat"

    def __init__(self, robot, steps_per_segment: int = 40, point_force_slots: int = 2, settings=None,
                 samples_per_piece: int | None = None):
        self.steps_per_segment = check_nodes_per_segment("steps_per_segment", steps_per_segment)
        super().__init__(robot, point_force_slots=point_force_slots, settings=settings,
                         samples_per_piece=samples_per_piece)

    @property
    def continuation_model(self) -> "CosseratModel | None":
        """The same model with ``CONTINUATION_STEPS_PER_SEGMENT`` RK4 steps per segment (built
        once), if this one has more than twice as many (below that the twin saves too little)."""
        if self.steps_per_segment <= 2 * CONTINUATION_STEPS_PER_SEGMENT:
            return None
        with _TWIN_LOCK:
            if "_continuation_model" not in self.__dict__:
                self.__dict__["_continuation_model"] = CosseratContinuationModel(self)
        return self.__dict__["_continuation_model"]

    # --- physics -------------------------------------------------------------------------
    @property
    def state_size(self) -> int:
        return self.state_layout.size

    def _rk4_step_function(self) -> ca.Function:
        """One RK4 step of length h as a small SX Function (called repeatedly from MX).

        c = [segment parameters (``SegmentParameters``), n(end) (3), force per length (3), end (1)]."""
        states, parameters = self.state_layout, SegmentParameters(self.n_tubes)
        y = ca.SX.sym("y", states.size)
        c = ca.SX.sym("c", parameters.size + 7)
        h = ca.SX.sym("h")
        ei, kappa, ratio, present = parameters.split(c)
        tail = parameters.size
        force_end, per_length, s_end = c[tail : tail + 3], c[tail + 3 : tail + 6], c[tail + 6]

        def rhs(x):
            s, R, m = x[states.arc_length], states.rotation(x), x[states.moment]
            theta, tau = x[states.twist_angle], x[states.torsion]
            u_xy = bending_curvature(ei, kappa, theta, R.T @ m)
            tangent = R[:, 2]
            force = force_end + per_length * (s_end - s)
            dR = R @ skew(ca.vertcat(u_xy, 0))
            return states.column(1, tangent, dR, -ca.cross(tangent, force), present * tau,
                                 torsion_rate(ratio, kappa, theta, u_xy))

        k1 = rhs(y)
        k2 = rhs(y + h / 2 * k1)
        k3 = rhs(y + h / 2 * k2)
        k4 = rhs(y + h * k3)
        y_next = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return ca.Function("cosserat_rk4_step", [y, c, h], [y_next], ["y", "c", "h"], ["y_next"], {"cse": True})

    def _layout_function(self) -> ca.Function:
        """(q, w, p) -> per-segment parameter columns, initial-state data and tip targets (SX)."""
        n, k = self.n_tubes, self.point_force_slots
        q, w, p = self._sx_inputs()
        lay = arc_layout(q, w, p, n, k)
        tubes = lay.tubes
        ei, gj = tubes.bending_stiffness, tubes.torsional_stiffness
        parameters = SegmentParameters(n)
        columns = [ca.vertcat(parameters.column(seg, tubes), seg.force_at_end, seg.force_per_length, seg.end)
                   for seg in lay.segments]
        lengths = ca.vertcat(*[seg.length for seg in lay.segments])
        return ca.Function(
            "cosserat_layout",
            [q, w, p],
            [ca.horzcat(*columns), lengths, ca.vertcat(*ei), ca.vertcat(*gj), lay.tip_moment],
            ["q", "w", "p"],
            ["segment_parameters", "segment_lengths", "bending_stiffness", "torsional_stiffness", "tip_moment"],
            {"cse": True},
        )

    def _build_graph(self) -> ca.Function:
        n = self.n_tubes
        step = self._rk4_step_function()
        layout = self._layout_function()
        z, q, w, p = self._mx_inputs()
        seg_par, seg_len, ei, gj, tip_moment = layout(q, w, p)
        alpha, beta = q[0:n], q[n : 2 * n]
        tau0 = z[2 : 2 + n]
        ei_total = ca.sum1(ei)
        m0 = ca.vertcat(z[0] * ei_total, z[1] * ei_total, ca.dot(gj, tau0))
        y = initial_state(self.state_layout, alpha, beta, tau0, m0)
        arguments = [(seg_par[:, j], seg_len[j] / self.steps_per_segment) for j in range(seg_par.shape[1])]
        states, y, _ = self._chain_segments(step, self.steps_per_segment, y, seg_len, arguments, "cosserat_segment")
        R_tip = self.state_layout.rotation(y)
        moment_error = distal_moment_error(R_tip, y[self.state_layout.moment], tip_moment)
        tau_target = distal_torsion_target(R_tip, tip_moment, gj, n)
        residual = ca.vertcat(moment_error[0:2] / ei[0], y[self.state_layout.torsion] - tau_target)
        return self._graph_function(z, q, w, p, residual, states)


class CosseratContinuationModel(CosseratModel):
    """A Cosserat model's coarse twin (``CosseratModel.continuation_model``): the model's robot,
    point-force slots and ``skip_empty_segments`` at ``CONTINUATION_STEPS_PER_SEGMENT``, under its
    own name, so that its Functions and generated C never share a name with the model's. (The
    solves use the model's settings: ``policy.fallback``.) A subclass that
    changes the physics must override ``continuation_model``."""

    name = "cosserat_continuation"

    def __init__(self, model: CosseratModel):
        self.skip_empty_segments = model.skip_empty_segments  # read while the graph is built
        super().__init__(model.robot, steps_per_segment=CONTINUATION_STEPS_PER_SEGMENT,
                         point_force_slots=model.point_force_slots,
                         settings=dataclasses.replace(model.settings, coarse_continuation=False))
