"""The piecewise-constant-strain (piecewise helix) CTR model of Pourafzal, Talebi & Rabenorosoa
(the seed paper, §2), in the Bishop frame of docs/conventions.md. Physics only; solves are
``policy.solve`` (fast_newton with the load ramp, the default) and ``numerics.lyapunov`` (the paper's internal loop,
Theorem 2).

The exposed robot is cut at its transition points (``layout.segments``: tube tips, starts of
curvature and point-force locations, so point loads sit on corners); every section (segment) is
cut into ``pieces_per_section`` equal pieces. On a piece the bending strain u = [ux, uy, 0] is
constant, so the piece is an exact circular arc of the Bishop frame (rotation about an in-plane
axis, eq. 25-26); the tubes' angles and torsions step from corner to corner (eqs. 19-20, tau* = 0):

    theta_{j+1} = theta_j + h tau_j
    tau_{j+1}   = tau_j + h (EI_i / GJ_i) k_i (ux cos theta_i + uy sin theta_i)
    [ux, uy]    = (sum_i EI_i u*_i + (R^T m)_xy) / sum_i EI_i            (moment balance, eq. 23)

The internal moment at a corner is the moment of the loads beyond it (eq. 6); distributed force
and self-weight are lumped onto the corners (eq. 38), so the internal force n_j is constant on a
piece and the moment changes corner to corner by  m_{j+1} = m_j - (p_{j+1} - p_j) x n_j.

order=1 (the paper's scheme): the strain of a piece is evaluated at its proximal corner (eqs.
13-14, 19-20, 23-26) and the distributed load of a piece is lumped onto its distal corner
(eq. 38, i.e. n_j = n(s_j) at the proximal corner). Error O(h).

order=2 (default): the strain of a piece is the one at its midpoint, predicted from the proximal
corner (half a piece along the proximal arc, half a step of theta and tau); theta and tau step
with the midpoint values, and the distributed load of a piece is split half and half onto its two
corners (n_j = n at the piece midpoint). Still a chain of exact arcs; error O(h^2).

order=4: the strain at the two Gauss-Legendre points of each piece (from a Taylor predictor of
the exact ODE), the piece the fourth-order Magnus step on SE(3) (still one exact exponential per
piece), the moment corrected for the distributed load along the piece, torsion and angles by the
two-point Gauss rule; n_j = n at the piece midpoint and the segment column also carries the force
per length (``pcs_pieces``). Error O(h^4). In the paper formulation the corner forces are lumped
(eq. 38) and the fed-back moment a is built from them, so the piece sees a constant load: still
O(h^4) with point and tip loads, but O(h^2) in distributed loads and self-weight (making those
fourth order would need the tangents at the corners in a, which the paper's unknowns P lack).

Every exponential of a piece uses polynomial coefficients valid up to a bending angle of
``physics.PHI_MAX`` (2 rad) per piece; the graph reports the largest (``piece_angle_squared``,
``Solution.extras["max_piece_angle"]``, ``piece_angle_function``) and never clamps it. Zero-length
segments (unused point-force slots) are skipped in the graph (``empty_segments.skipping_empty_segments``).

Two formulations of the same discrete equations (``formulation=``):

* ``"shooting"`` (default): unknowns z = [m_xy(0) / sum EI, tau(0), m_z(0) / sum EI] (n + 3, all
  in 1/m): the first n + 2 as in ``cosserat.py``, plus the base moment about the insertion axis; the
  moment is carried corner to corner; residuals are the distal conditions
  [(R^T (m - M_tip))_xy / EI_1, tau_i(l_i) - (tip moment about the axis) / GJ_i,
  (R^T (m - M_tip))_z / EI_1] at the tip.
  Why m_z(0) is an unknown here and not sum GJ tau(0) as in cosserat.py: in the exact ODE the
  axial part of the carried moment stays equal to sum GJ tau, but the discrete torsion steps keep
  it only to O(h^p); fixing m_z(0) = sum GJ tau(0) would leave the carried moment off the
  statics (eq. 6) by a constant c t_tip, so the chain would differ from the paper's formulation
  at O(h^p). With m_z(0) free and the tip moment matched in full, the carried moment IS eq. 6.
* ``"paper"``: unknowns z = [tau(0), P] with P (3 x N, column-major) the positions of ALL N
  corners beyond the base (with distributed load or gravity every corner carries a lumped load;
  a corner without load simply gets P_k = its computed position). The moment at each corner is
  eq. 6 evaluated with the fed-back P: m_j = M_tip + sum_{k >= j} (P_k - r_j) x f_k, f_k the
  lumped corner forces. Residuals: [tau_L - tau_w (n, as above), P - P_computed (3 N)]
  (eq. 27: P = xi(q, w, P, tau_0)). At convergence both formulations give the same chain.

The graph has extra outputs ``corner_positions`` (3 x N, the computed corners), ``distal_torsion``
(tau_L) and ``distal_torsion_target`` (tau_w), used by the Lyapunov loop and by studies, and
``piece_angle_squared`` (the largest phi^2 of any piece).
"""

from __future__ import annotations

import dataclasses
import threading
import time

import casadi as ca
import numpy as np

from ..layout.segments import arc_layout
from ..numerics.lyapunov import LyapunovSettings, LyapunovSolver
from .base import PIECE_ANGLE_OUTPUT, ShapeModel, check_nodes_per_segment
from .pcc import PCCModel
from .pcs_pieces import ORDERS, piece_function, segment_parameters
from .physics import distal_moment_error, distal_torsion_target, initial_state

FORMULATIONS = ("shooting", "paper")
SOLVERS = ("newton", "lyapunov")

#: Order and pieces per section of a PCS model's coarse twin (``continuation_model``), on which
#: the load continuation of a cold solve runs before the root is polished on the model
#: (docs/solving.md). Order 2 at 2 pieces: over the 20 Table 4 configurations and the two
#: COLD_HEAVY_ACTUATIONS of the tests under the Table 3 forces, its roots are stable in all 22 and
#: within 1.7 % (of 1 + max|z|) of order 2 / 5 pieces', 4.6 % of order 1 / 10 pieces'. Order 4 at
#: one piece (the same Jacobian cost) was tried first: 11 of its 22 roots had the other det sign
#: (one piece per section is too coarse for the twisted, loaded sections) and 3-4 polishes moved
#: more than ``max_polish_distance``.
CONTINUATION_ORDER, CONTINUATION_PIECES_PER_SECTION = 2, 2
#: Relative cost of one piece of each order in the generated shooting Jacobian (Table 2 robot,
#: 2 derivative directions: about 10-30 us per piece per section at order 1, 1.2-1.9x that at
#: order 2, 2.7-3.2x at order 4, on a shared 2-core machine). A model gets a twin only if its
#: pieces cost ``TWIN_MIN_SAVING`` times the twin's: the twin's ramp takes about as many
#: Jacobians as the model's own (about 26 against 37 for a cold solve under the Table 3 forces)
#: and the polish another 5-7 of the model's, so a twin of about the model's cost saves nothing.
PIECE_COST = {1: 1.0, 2: 1.5, 4: 3.0}
TWIN_MIN_SAVING = 2.0
_TWIN_LOCK = threading.Lock()


class PCSModel(ShapeModel):
    """Piecewise-constant-strain (piecewise helix) CTR model of the seed paper.

    Parameters
    ----------
    robot : Robot
    pieces_per_section : int >= 1
        Equal pieces in every section (stretch between consecutive transition points).
    order : 1, 2 or 4
        1 = the paper's proximal-corner strain (O(h)); 2 = midpoint strain (O(h^2), default);
        4 = Gauss-point strains and a Magnus-4 piece (O(h^4); O(h^2) in distributed loads with
        formulation="paper").
    formulation : "shooting" (default) or "paper"
        Unknowns [m_xy(0)/sum EI, tau(0)] with the moment carried, or the paper's [tau(0), P]
        with the corner positions fed back (module docstring).
    solver : "newton" (default) or "lyapunov"
        Default solver of ``solve``; "lyapunov" (the paper's Theorem-2 loop, ``numerics.lyapunov``) needs
        formulation="paper". ``solve(..., solver=...)`` overrides it per call.
    lyapunov_settings : LyapunovSettings or None
    point_force_slots, settings, samples_per_piece : as in every ShapeModel (``samples_per_piece``:
        backbone points on each exact arc of a Solution, default 4).
    """

    name = "pcs"
    default_samples_per_piece = 4

    def __init__(
        self,
        robot,
        pieces_per_section: int = 5,
        order: int = 2,
        formulation: str = "shooting",
        solver: str = "newton",
        lyapunov_settings=None,
        point_force_slots: int = 2,
        settings=None,
        samples_per_piece: int | None = None,
        coarse_twin: bool = False,
    ):
        check_nodes_per_segment("pieces_per_section", pieces_per_section)
        if not isinstance(coarse_twin, bool):
            raise ValueError(f"coarse_twin must be True or False, got {coarse_twin!r}")
        # Opt-in. Where the load path turns sharply the twin (order 2, 2 pieces) and the model can
        # take different sides (cold-start configuration 71, tests/studies/test_cold_starts.py).
        # SolverSettings.twin_max_extra_stages refuses such twins: on 10 000 cold-start
        # configurations of order 2 / 5 every outcome is then the model's own ramp's; of order
        # 1 / 10 all but one (Table 5 #2482: the model's ramp meets a fold, BRANCH_CHANGED; the
        # twin's ramp, one stage rejected, gets through and its polished root is CONVERGED).
        self.coarse_twin = coarse_twin
        if isinstance(order, bool) or order not in ORDERS:
            raise ValueError(f"order must be 1 (the paper's scheme), 2 (midpoint strain) or 4 (Gauss-point strains), "
                             f"got {order!r}")
        if formulation not in FORMULATIONS:
            raise ValueError(f"formulation must be one of {FORMULATIONS}, got {formulation!r}")
        self._check_solver_name(solver, formulation)
        if lyapunov_settings is not None and not isinstance(lyapunov_settings, LyapunovSettings):
            raise ValueError("lyapunov_settings must be a ctr_casadi.numerics.LyapunovSettings or None")
        self.pieces_per_section = int(pieces_per_section)
        self.order = int(order)
        self.formulation = formulation
        self.default_solver = solver
        self.lyapunov_settings = lyapunov_settings or LyapunovSettings()
        self._lyapunov = None
        self._guess_model = None
        super().__init__(robot, point_force_slots=point_force_slots, settings=settings,
                         samples_per_piece=samples_per_piece)

    @staticmethod
    def _check_solver_name(solver, formulation):
        if solver not in SOLVERS:
            raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
        if solver == "lyapunov" and formulation != "paper":
            raise ValueError(
                'solver="lyapunov" is the paper\'s internal loop on tau_0 with P fed back: it needs '
                'formulation="paper"'
            )

    @property
    def continuation_model(self) -> "PCSModel | None":
        """With ``coarse_twin=True`` (opt-in, see ``__init__``): the same robot and point-force slots at order ``CONTINUATION_ORDER`` with
        ``CONTINUATION_PIECES_PER_SECTION`` pieces per section (built once), for the shooting formulation (its
        unknowns do not depend on the order or the pieces; the paper formulation's corner
        positions do: no twin) and only if this model's pieces cost ``TWIN_MIN_SAVING`` times the
        twin's (``PIECE_COST``)."""
        own = self.pieces_per_section * PIECE_COST[self.order]
        twin = CONTINUATION_PIECES_PER_SECTION * PIECE_COST[CONTINUATION_ORDER]
        if not self.coarse_twin or self.formulation != "shooting" or own < TWIN_MIN_SAVING * twin:
            return None
        with _TWIN_LOCK:
            if "_continuation_model" not in self.__dict__:
                self.__dict__["_continuation_model"] = PCSContinuationModel(self)
        return self.__dict__["_continuation_model"]

    # --- sizes ---------------------------------------------------------------------------
    @property
    def state_size(self) -> int:
        return self.state_layout.size

    @property
    def n_segments(self) -> int:
        return 2 * self.n_tubes + self.point_force_slots

    @property
    def n_corners(self) -> int:
        """Corners beyond the base (one per piece): the columns of ``corner_positions``."""
        return self.n_segments * self.pieces_per_section

    # --- physics -------------------------------------------------------------------------
    def _piece_function(self, fed_back: bool) -> ca.Function:
        """One piece (corner j -> corner j+1) of this model's order as a small SX Function
        (y, c, h, n[, a]) -> (y_next, phi2) (``pcs_pieces``)."""
        return piece_function(self.state_layout, self.order, fed_back, self.name + "_piece")

    def _layout_function(self) -> ca.Function:
        """(q, w, p) -> segment parameters, lengths, stiffnesses, tip moment and the lumped
        internal force on every piece (SX)."""
        n, k, N = self.n_tubes, self.point_force_slots, self.pieces_per_section
        q, w, p = self._sx_inputs()
        lay = arc_layout(q, w, p, n, k)
        tubes = lay.tubes
        ei, gj = tubes.bending_stiffness, tubes.torsional_stiffness
        parameters = segment_parameters(n, self.order, self.formulation == "paper")
        columns, piece_forces = [], []
        # Where in a piece its distributed load is lumped (eq. 38): order 1 puts all of it on the
        # distal corner (n = n(proximal corner)), order 2 half on each corner (n = n(midpoint));
        # order 4 gets n(midpoint) and, carrying the moment, f to integrate it along the piece.
        offset = 0.0 if self.order == 1 else 0.5
        for seg in lay.segments:
            columns.append(parameters.column(seg, tubes))
            h = seg.length / N
            for piece in range(N):
                s_ref = seg.start + (piece + offset) * h
                piece_forces.append(seg.force_at_end + seg.force_per_length * (seg.end - s_ref))
        lengths = ca.vertcat(*[seg.length for seg in lay.segments])
        return ca.Function(
            self.name + "_layout",
            [q, w, p],
            [ca.horzcat(*columns), lengths, ca.vertcat(*ei), ca.vertcat(*gj), lay.tip_moment,
             ca.horzcat(*piece_forces)],
            ["q", "w", "p"],
            ["segment_parameters", "segment_lengths", "bending_stiffness", "torsional_stiffness",
             "tip_moment", "piece_forces"],
            {"cse": True},
        )

    def _n_graph_unknowns(self) -> int:
        if self.formulation == "shooting":
            return self.n_tubes + 3
        return self.n_tubes + 3 * self.n_corners

    def _moments_about_origin(self, corners, piece_forces, tip_moment):
        """Paper formulation: the moment about the base origin of every load beyond each piece's
        proximal corner, M_tip + sum_{k >= j} P_k x f_k, with the lumped corner forces
        f_k = n_k - n_{k+1} (n past the tip is zero): suffix sums, one column per piece."""
        about, running = [], tip_moment
        for j in reversed(range(self.n_corners)):
            n_next = piece_forces[:, j + 1] if j + 1 < self.n_corners else ca.MX.zeros(3)
            running = running + ca.cross(corners[:, j], piece_forces[:, j] - n_next)
            about.append(running)
        return ca.horzcat(*reversed(about))

    def _build_graph(self) -> ca.Function:
        n, N, states = self.n_tubes, self.pieces_per_section, self.state_layout
        fed_back = self.formulation == "paper"
        z, q, w, p = self._mx_inputs(self._n_graph_unknowns())
        seg_par, seg_len, ei, gj, tip_moment, piece_forces = self._layout_function()(q, w, p)
        alpha, beta = q[0:n], q[n : 2 * n]
        if fed_back:
            tau0 = z[0:n]
            about = self._moments_about_origin(ca.reshape(z[n:], 3, self.n_corners), piece_forces, tip_moment)
            m0 = about[:, 0]  # eq. 6 at s = 0 (r = 0)
        else:
            tau0 = z[2 : 2 + n]
            m0 = ca.vertcat(z[0], z[1], z[2 + n]) * ca.sum1(ei)
        y = initial_state(states, alpha, beta, tau0, m0)
        arguments = []
        for j in range(seg_par.shape[1]):
            cols = slice(j * N, (j + 1) * N)
            fed_back_moments = [about[:, cols]] if fed_back else []
            arguments.append([seg_par[:, j], seg_len[j] / N, piece_forces[:, cols], *fed_back_moments])
        states_out, y, (angles,) = self._chain_segments(self._piece_function(fed_back), N, y, seg_len, arguments,
                                                        self.name + "_section")
        corners_out = states_out[states.position, 1:]
        R_tip = states.rotation(y)
        tau_tip = y[states.torsion]
        tau_target = distal_torsion_target(R_tip, tip_moment, gj, n)
        if fed_back:
            residual = ca.vertcat(tau_tip - tau_target, z[n:] - ca.reshape(corners_out, 3 * self.n_corners, 1))
        else:
            moment_error = distal_moment_error(R_tip, y[states.moment], tip_moment)
            residual = ca.vertcat(moment_error[0:2] / ei[0], tau_tip - tau_target, moment_error[2] / ei[0])
        extras = {
            "corner_positions": corners_out,
            "distal_torsion": tau_tip,
            "distal_torsion_target": tau_target,
            PIECE_ANGLE_OUTPUT: ca.mmax(angles),
        }
        return self._graph_function(z, q, w, p, residual, states_out, extras)

    # --- guesses and solves --------------------------------------------------------------
    @property
    def guess_model(self):
        """The PCC model with the same corners: the paper's initial guess for P (§3.2)."""
        if self._guess_model is None:
            self._guess_model = PCCModel(
                self.robot, pieces_per_section=self.pieces_per_section, point_force_slots=self.point_force_slots
            )
        return self._guess_model

    def default_guess(self, q, w, p) -> np.ndarray:
        """Shooting: zero moment and torsion. Paper: tau_0 = 0 and P from the PCC model (§3.2)."""
        if self.formulation == "shooting":
            return np.zeros(self.n_unknowns)
        corners = np.asarray(self.guess_model.graph.call({"z": [], "q": q, "w": w, "p": p})["corner_positions"])
        return np.concatenate([np.zeros(self.n_tubes), corners.ravel(order="F")])

    @property
    def lyapunov_solver(self):
        """The paper's internal loop (``numerics.lyapunov``) on this model's graph."""
        if self.formulation != "paper":
            raise ValueError('the Lyapunov loop needs formulation="paper"')
        if self._lyapunov is None:
            self._lyapunov = LyapunovSolver(self.residual_function, self.shooting_jacobian_function, self.n_tubes,
                                            self.lyapunov_settings)
        return self._lyapunov

    def solve(self, actuation, loads=None, guess=None, robot=None, solver: str | None = None):
        """Solve the shape; ``solver`` ("newton" or "lyapunov") overrides the model's default."""
        solver = self.default_solver if solver is None else solver
        if solver == "newton":  # first: the hot path of a warm compiled solve
            return ShapeModel.solve(self, actuation, loads, guess, robot)
        self._check_solver_name(solver, self.formulation)
        q, w, p = self.encode(actuation, loads, robot)
        z0 = self.default_guess(q, w, p) if guess is None else self._check_guess(guess)
        start = time.perf_counter()
        result = self.lyapunov_solver.solve(q, w, p, z0)
        judged = self.judge(result.unknowns, q, w, p, result.converged)
        elapsed = time.perf_counter() - start
        return self.solution_from_unknowns(
            result.unknowns, q, w, p, converged=judged["status"].converged, residual_norm=result.residual_norm,
            iterations=result.iterations, strategy=result.strategy, solve_time_s=elapsed,
            actuation=actuation, loads=loads, **judged,
        )


class PCSContinuationModel(PCSModel):
    """A PCS model's coarse twin (``PCSModel.continuation_model``): the model's robot, point-force
    slots and ``skip_empty_segments``, shooting formulation, at ``CONTINUATION_ORDER`` with
    ``CONTINUATION_PIECES_PER_SECTION``, under its own name, so that its Functions and generated C
    never share a name with the model's. (The solves use the model's settings:
    ``policy.fallback``.) It has no twin itself."""

    name = "pcs_continuation"
    #: Where its load path turns sharply this twin and the model can take different sides
    #: (``SolverSettings.twin_max_extra_stages``; studies/cold_starts/README.md).
    twin_extra_stage_limit = 4

    def __init__(self, model: PCSModel):
        self.skip_empty_segments = model.skip_empty_segments  # read while the graph is built
        super().__init__(model.robot, pieces_per_section=CONTINUATION_PIECES_PER_SECTION, order=CONTINUATION_ORDER,
                         point_force_slots=model.point_force_slots,
                         settings=dataclasses.replace(model.settings, coarse_continuation=False))

    @property
    def continuation_model(self) -> None:
        return None
