"""What every shape model shares: its one CasADi graph, input encoding and validation, and the
path from solved unknowns to a ``Solution``.

A model's graph is ONE CasADi Function

    graph(z, q, w, p) -> (residual, tip_position, tip_rotation, states)

of the unknowns z, the actuation q = [alpha, beta], the load vector w and the tube design vector p
(their named layouts: ``ctr_casadi.layout.vectors``). The solve (compiled or in the VM), the batch map, the
Jacobians and the optimization studies all evaluate this same Function.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..description.loads import Loads
from ..description.robot import Actuation, Robot
from ..description.validation import integer
from ..layout.validity import check_encoded
from ..layout.vectors import DesignVector, LoadVector, StateMatrix
from ..numerics.convergence import residual_norm
from ..numerics.settings import SolverSettings
from ..numerics.stability import det_sign, judge, stability_margin
from . import backends
from .certificate import certificate, judge_functions
from .empty_segments import skipping_empty_segments
from .physics import PHI_MAX
from .sampling import sample_between_nodes
from .solution import Solution

#: Upper bound on RK4 steps / pieces per segment: the graph returns the state at every node, so
#: the output grows with it (10 000 nodes per segment is already far past any accuracy need).
MAX_NODES_PER_SEGMENT = 10_000


#: Graph output of the models made of exact exponentials (PCS, PCC): the largest phi^2 [rad^2]
#: of any exponential any piece evaluated; its coefficients are valid up to ``physics.PHI_MAX``.
PIECE_ANGLE_OUTPUT = "piece_angle_squared"


def add_derived_extras(extras: dict) -> dict:
    """``extras`` with what is derived from raw graph outputs: ``max_piece_angle`` [rad] from
    ``piece_angle_squared`` (compare with physics.PHI_MAX; the graph keeps phi^2 because sqrt has
    no derivative at 0). Shared by the VM and the compiled solves."""
    if PIECE_ANGLE_OUTPUT in extras:
        extras["max_piece_angle"] = float(np.sqrt(np.asarray(extras[PIECE_ANGLE_OUTPUT]).item()))
    return extras


def check_nodes_per_segment(name: str, value) -> int:
    """Validate a steps/pieces-per-segment count: an integer in [1, MAX_NODES_PER_SEGMENT]."""
    return integer(name, value, 1, MAX_NODES_PER_SEGMENT)


class ShapeModel:
    """Base class of the models. Subclasses implement ``_build_graph``; the named layouts
    ``load_layout``, ``state_layout`` and ``design_layout`` say where everything sits in w, the
    state matrix and p."""

    name = "model"
    #: Zero-length segments skip their pieces or RK4 steps (``skipping_empty_segments``), so that
    #: unused point-force slots cost nothing. False only to measure what they cost (the benchmark's
    #: before/after rows, ``ctr_casadi.bench.error_cost``); set it on a subclass, before the graph is built.
    skip_empty_segments = True
    #: As a coarse twin (``continuation_model``): the most extra stage attempts its load ramp may
    #: take for its root to count (``SolverSettings.twin_max_extra_stages`` None); None: no limit.
    twin_extra_stage_limit: int | None = None
    #: Backbone points per node interval in a Solution (``models.sampling``); the node spacing of
    #: a model decides how many a smooth drawing needs.
    default_samples_per_piece = 1
    #: sign det(d residual / d z) of the untwisted, unloaded robot (the stable reference branch);
    #: a root with the other sign is UNSTABLE (tests/models/test_status.py checks it).
    reference_det_sign = 1

    def __init__(self, robot: Robot, point_force_slots: int = 2, settings: SolverSettings | None = None,
                 samples_per_piece: int | None = None):
        if not isinstance(robot, Robot):
            raise ValueError(f"robot must be a ctr_casadi.Robot, got {type(robot).__name__}")
        point_force_slots = integer("point_force_slots", point_force_slots, 0)
        self.samples_per_piece = integer("samples_per_piece", self.default_samples_per_piece
                                         if samples_per_piece is None else samples_per_piece, 1, 1000)
        if settings is not None and not isinstance(settings, SolverSettings):
            raise ValueError(f"settings must be a ctr_casadi.SolverSettings or None, got {type(settings).__name__}")
        self.robot = robot
        self.n_tubes = robot.n_tubes
        self.point_force_slots = int(point_force_slots)
        self.load_layout = LoadVector(self.n_tubes, self.point_force_slots)
        self.state_layout = StateMatrix(self.n_tubes)
        self.design_layout = DesignVector(self.n_tubes)
        self.settings = settings or SolverSettings()
        self.graph: ca.Function = self._build_graph()

    # --- graph construction helpers -------------------------------------------------------
    @property
    def n_unknowns(self) -> int:
        return self.graph.size1_in(0)

    @property
    def load_size(self) -> int:
        return self.load_layout.size

    @property
    def design_size(self) -> int:
        return self.design_layout.size

    def _sx_inputs(self):
        return (
            ca.SX.sym("q", 2 * self.n_tubes),
            ca.SX.sym("w", self.load_size),
            ca.SX.sym("p", self.design_size),
        )

    def _mx_inputs(self, n_unknowns: int | None = None):
        n_unknowns = self.n_tubes + 2 if n_unknowns is None else n_unknowns
        return (
            ca.MX.sym("z", n_unknowns),
            ca.MX.sym("q", 2 * self.n_tubes),
            ca.MX.sym("w", self.load_size),
            ca.MX.sym("p", self.design_size),
        )

    def _graph_function(self, z, q, w, p, residual, states, extra_outputs=None) -> ca.Function:
        """Wrap the model's expressions as its graph; tip pose is read off the last state."""
        tip = states[:, -1]
        tip_position = tip[self.state_layout.position]
        tip_rotation = self.state_layout.rotation(tip)
        names = ["residual", "tip_position", "tip_rotation", "states"]
        outputs = [residual, tip_position, tip_rotation, states]
        for key, value in (extra_outputs or {}).items():
            names.append(key)
            outputs.append(value)
        return ca.Function(self.name, [z, q, w, p], outputs, ["z", "q", "w", "p"], names)

    def _chain_segments(self, step: ca.Function, nodes: int, y, lengths, segment_arguments, name: str):
        """Run ``step`` (one node: (y, *args) -> (y_next, *others)) over ``nodes`` nodes per segment
        (a mapaccum named ``name``), segment after segment from the base state ``y``, with
        ``segment_arguments[j]`` the other inputs of segment j and ``lengths[j]`` its length (a
        segment of length 0 is skipped, ``skipping_empty_segments``). Returns (the state matrix,
        base state first; the tip state; each other output concatenated over the segments)."""
        section = step.mapaccum(name, nodes)
        switch = skipping_empty_segments(section, step) if self.skip_empty_segments else None
        columns, others = [y], [[] for _ in range(section.n_out() - 1)]
        for j, args in enumerate(segment_arguments):
            out = switch(lengths[j] == 0, y, *args) if switch is not None else section(y, *args)
            out = out if isinstance(out, (list, tuple)) else [out]
            columns.append(out[0])
            for k, value in enumerate(out[1:]):
                others[k].append(value)
            y = out[0][:, -1]
        return ca.horzcat(*columns), y, [ca.horzcat(*values) for values in others]

    @property
    def piece_angle_function(self) -> ca.Function:
        """(z, q, w, p) -> (piece_angle_ratio, piece_angle_ok): the largest bending angle of any
        exponential of any piece over ``physics.PHI_MAX``, and 1 if it is <= 1 (the polynomial
        arc coefficients were valid on every piece), else 0. A status to report: nothing is
        clamped. Only models made of exact exponentials (PCS, PCC) have it."""
        if PIECE_ANGLE_OUTPUT not in self.graph.name_out():
            raise ValueError(f"the {self.name} model has no pieces with a bounded angle")
        if not hasattr(self, "_piece_angle_function"):
            z, q, w, p = (ca.MX.sym(self.graph.name_in(k), self.graph.sparsity_in(k)) for k in range(4))
            phi2 = self.graph.call({"z": z, "q": q, "w": w, "p": p})[PIECE_ANGLE_OUTPUT]
            self._piece_angle_function = ca.Function(
                self.name + "_piece_angle", [z, q, w, p], [ca.sqrt(phi2) / PHI_MAX, phi2 <= PHI_MAX**2],
                ["z", "q", "w", "p"], ["piece_angle_ratio", "piece_angle_ok"])
        return self._piece_angle_function

    def _build_graph(self) -> ca.Function:  # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def residual_function(self) -> ca.Function:
        """residual(z, q, w, p): the graph's first output alone."""
        if not hasattr(self, "_residual_function"):
            z, q, w, p = (ca.MX.sym(self.graph.name_in(k), self.graph.sparsity_in(k)) for k in range(4))
            self._residual_function = ca.Function(
                self.name + "_residual", [z, q, w, p], [self.graph(z, q, w, p)[0]],
                ["z", "q", "w", "p"], ["residual"],
            )
        return self._residual_function

    @property
    def shooting_jacobian_function(self) -> ca.Function:
        """d residual / d z (z, q, w, p), exact (algorithmic differentiation of the graph)."""
        if not hasattr(self, "_shooting_jacobian_function"):
            f = self.residual_function
            z, q, w, p = (ca.MX.sym(f.name_in(k), f.sparsity_in(k)) for k in range(4))
            self._shooting_jacobian_function = ca.Function(
                self.name + "_shooting_jacobian", [z, q, w, p], [ca.jacobian(f(z, q, w, p), z)],
                ["z", "q", "w", "p"], ["jacobian"],
            )
        return self._shooting_jacobian_function

    def graph_with_directions(self, derivative_directions: int, residual_only: bool = False) -> ca.Function:
        """``graph`` (or its residual alone) called from a Function whose derivatives are built
        ``derivative_directions`` directions at a time (CasADi option ``max_num_dir``): what the
        tip Jacobians and the generated solves differentiate."""
        cache = self.__dict__.setdefault("_graphs_with_directions", {})
        key = (int(derivative_directions), bool(residual_only))
        if key not in cache:
            graph = self.graph
            args = [ca.MX.sym(graph.name_in(k), graph.sparsity_in(k)) for k in range(graph.n_in())]
            outputs, names = graph.call(args), graph.name_out()
            if residual_only:
                outputs, names = outputs[:1], names[:1]
            cache[key] = ca.Function(self.name + ("_residual_nd" if residual_only else "_graph_nd"), args, outputs,
                                     graph.name_in(), names, {"max_num_dir": int(derivative_directions)})
        return cache[key]

    def stability(self, solution: Solution, robot: Robot | None = None) -> tuple[float, int]:
        """(smallest singular value, det sign) of d residual / d z at a solution: the margin goes to 0
        and the sign flips at a snap. A model without unknowns (PCC) has margin inf and sign +1."""
        if not isinstance(solution, Solution):
            raise ValueError(f"solution must be a ctr_casadi.Solution, got {type(solution).__name__}")
        jac = backends.shooting_jacobian(self, solution, robot)  # compiled, or the VM
        return stability_margin(jac), det_sign(jac)

    def certificate(self, solution: Solution, robot: Robot | None = None):
        """The stability certificate of a solution's unknowns (``models.certificate``, evaluated in
        the VM): a ``numerics.certificate.Certificate``, or None for a model without one."""
        if not isinstance(solution, Solution):
            raise ValueError(f"solution must be a ctr_casadi.Solution, got {type(solution).__name__}")
        q, w, p = self.encode(solution.actuation, solution.loads, robot)
        return certificate(self, solution.unknowns, q, w, p) if self.n_unknowns else None

    def stability_margin(self, solution: Solution, robot: Robot | None = None) -> float:
        """Smallest singular value of the shooting Jacobian at a solution (-> 0 near a snap)."""
        return self.stability(solution, robot)[0]

    @property
    def continuation_model(self) -> "ShapeModel | None":
        """The coarse twin on which load continuation runs before the root is polished on this
        model (``SolverSettings.coarse_continuation``, ``policy.solve``): the same physics, robot, point-force slots
        and z, q, w, p layouts on a coarser grid. None (here): the load is followed on the model
        itself."""
        return None

    def encode(self, actuation: Actuation, loads: Loads | None = None, robot: Robot | None = None):
        """Validate and encode (actuation, loads, design) as numeric (q, w, p)."""
        robot = self.robot if robot is None else robot
        if not isinstance(actuation, Actuation):
            raise ValueError(f"actuation must be a ctr_casadi.Actuation, got {type(actuation).__name__}")
        if not isinstance(robot, Robot) or robot.n_tubes != self.n_tubes:
            raise ValueError(f"robot must be a ctr_casadi.Robot with {self.n_tubes} tubes")
        loads = Loads() if loads is None else loads
        if not isinstance(loads, Loads):
            raise ValueError(f"loads must be a ctr_casadi.Loads or None, got {type(loads).__name__}")
        actuation.validate_for(robot)
        loads.validate_for(robot, actuation)
        q, w, p = actuation.q, self.load_layout.encode(loads), robot.design_vector()
        return check_encoded(q, w, p, self.n_tubes, self.point_force_slots) or (q, w, p)  # the C's rules too

    def unloaded_load_vector(self, loads: Loads | None) -> np.ndarray:
        """The load vector with every force and moment zeroed but the point-force locations kept
        (the start of load continuation: the segment layout stays the same)."""
        points = [] if loads is None else [(s, (0.0, 0.0, 0.0)) for s, _ in loads.point_forces]
        return self.load_layout.encode(Loads(point_forces=points))

    @property
    def load_number_function(self) -> ca.Function:
        """load_number(q, w, p): how hard the loads bend the robot — sum of |F| l_1^2, |M| l_1 and
        the distributed load (plus self-weight) times l_1^3, over the innermost tube's EI_1.
        One definition for the solve policy (its cold-start rule), compiled or in the VM."""
        if not hasattr(self, "_load_number_function"):
            q, w, p = self._sx_inputs()
            tubes = self.design_layout.split(p)
            tip_forces, tip_moment, point_s, point_f, distributed, gravity = self.load_layout.split(w)
            length = tubes.length[0] - q[self.n_tubes]
            forces = sum(ca.norm_2(tip_forces[:, i]) for i in range(self.n_tubes))
            # A point force at s = 0 acts on the base plate and does not bend the robot.
            forces += sum(ca.if_else(point_s[k] > 0, ca.norm_2(point_f[:, k]), 0)
                          for k in range(self.point_force_slots))
            per_length = ca.norm_2(distributed) + ca.norm_2(gravity) * sum(tubes.mass_per_length)
            total = forces * length**2 + ca.norm_2(tip_moment) * length + per_length * length**3
            self._load_number_function = ca.Function(
                self.name + "_load_number", [q, w, p], [total / tubes.bending_stiffness[0]],
                ["q", "w", "p"], ["load_number"])
        return self._load_number_function

    def load_number(self, actuation: Actuation, loads: Loads | None, robot: Robot | None = None) -> float:
        """``load_number_function`` for a validated actuation and load (0 for no load)."""
        q, w, p = self.encode(actuation, loads, robot)
        return float(self.load_number_function(q, w, p))

    def default_guess(self, q, w, p) -> np.ndarray:
        """Zero bending moment and zero torsion."""
        return np.zeros(self.n_unknowns)

    def _check_guess(self, guess) -> np.ndarray:
        try:
            guess = np.asarray(guess, dtype=float).ravel()
        except (TypeError, ValueError):
            raise ValueError(f"guess must be a vector of {self.n_unknowns} numbers, got {guess!r}") from None
        if guess.size != self.n_unknowns:
            raise ValueError(f"guess must have length {self.n_unknowns} (model unknowns), got {guess.size}")
        if not np.all(np.isfinite(guess)):
            raise ValueError("guess must be finite")
        return guess

    def solve(self, actuation: Actuation, loads: Loads | None = None, guess=None, robot: Robot | None = None) -> Solution:
        """Solve one actuation and load (``robot`` overrides the design) by the registered backend
        (``models.backends``: the generated solve, compiled or in the VM, one policy for both)."""
        solution = backends.compiled_solve(self, actuation, loads, guess, robot)
        if solution is None:
            raise RuntimeError(f"no backend serves the {self.name} model: import ctr_casadi (it registers one)")
        return solution

    def judge(self, z, q, w, p, residual_ok: bool, continuation_failed: bool = False) -> dict:  # numerics.stability
        jacobian, certified = judge_functions(self)  # models.certificate: one forward sweep for both
        return judge(jacobian, self.reference_det_sign, z, q, w, p, residual_ok, continuation_failed, certified)

    def solution_from_unknowns(self, z, q, w, p, **info) -> Solution:
        """Evaluate the graph at unknowns ``z`` and package the result."""
        out = self.graph.call({"z": z, "q": q, "w": w, "p": p})
        if "residual_norm" not in info:
            info["residual_norm"] = residual_norm(out["residual"])
        return self.solution_from_outputs(out, z, **info)

    def state_fields(self, states) -> dict:
        """The Solution's per-point arrays (``solution.STATE_FIELDS``) from a numeric state
        matrix: the nodes without zero-length repeats as ``corners``, and ``samples_per_piece``
        points on each arc between them (``models.sampling``) for the others."""
        states = np.asarray(states, dtype=float)
        unpacked = self.state_layout.unpack(states)
        n_points = states.shape[1]
        arrays = sample_between_nodes(
            np.asarray(unpacked["arc_length"]).ravel(),
            np.asarray(unpacked["position"]).T,
            np.asarray(unpacked["frame"]).T.reshape(n_points, 3, 3).transpose(0, 2, 1),
            np.asarray(unpacked["twist_angle"]).T,
            np.asarray(unpacked["torsion"]).T,
            self.samples_per_piece,
        )
        return {"backbone": arrays["position"], "arc_length": arrays["arc_length"], "frames": arrays["frames"],
                "twist_angle": arrays["twist_angle"], "torsion": arrays["torsion"],
                "corners": arrays["position"][arrays["nodes"]]}

    def solution_from_outputs(self, outputs: dict, z, skip=(), **info) -> Solution:
        """Package named graph outputs (``tip_position``, ``tip_rotation``, ``states`` and any
        extras, from the graph itself or from generated code of it) as a ``Solution``; outputs
        named in ``skip`` are not kept as extras."""
        extras = {
            key: np.asarray(value)
            for key, value in outputs.items()
            if key not in ("residual", "tip_position", "tip_rotation", "states") and key not in skip
        }
        add_derived_extras(extras)
        return Solution(
            model=self.name,
            tip_position=np.asarray(outputs["tip_position"]).ravel(),
            tip_rotation=np.asarray(outputs["tip_rotation"]),
            **self.state_fields(outputs["states"]),
            unknowns=np.asarray(z, dtype=float).ravel(),
            extras=extras,
            **info,
        )
