"""What every shape model shares: its one CasADi graph, input encoding and validation, and the
path from solved unknowns to a ``Solution``.

A model's graph is ONE CasADi Function

    graph(z, q, w, p) -> (residual, tip_position, tip_rotation, states)

of the unknowns z, the actuation q = [alpha, beta], the load vector w (loads.py) and the tube
design vector p (robot.Robot.design_vector). The Python solve, the generated C, the batch map, the
Jacobians and the optimization studies all evaluate this same Function.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from .loads import Loads, load_vector_size
from .robot import TUBE_PARAMETERS, Actuation, Robot, integer
from .solution import Solution
from .solver import NewtonSolver, SolverSettings


#: Upper bound on RK4 steps / pieces per segment: the graph returns the state at every node, so
#: the output grows with it (10 000 nodes per segment is already far past any accuracy need).
MAX_NODES_PER_SEGMENT = 10_000


def check_nodes_per_segment(name: str, value) -> int:
    """Validate a steps/pieces-per-segment count: an integer in [1, MAX_NODES_PER_SEGMENT]."""
    return integer(name, value, 1, MAX_NODES_PER_SEGMENT)


def skew(v):
    """The cross-product matrix [v]x of a 3-vector (SX/MX/DM)."""
    return ca.vertcat(
        ca.horzcat(0, -v[2], v[1]),
        ca.horzcat(v[2], 0, -v[0]),
        ca.horzcat(-v[1], v[0], 0),
    )


class ShapeModel:
    """Base class of the models. Subclasses implement ``_build_graph`` and ``_unpack_states``."""

    name = "model"

    def __init__(self, robot: Robot, point_force_slots: int = 2, settings: SolverSettings | None = None):
        if not isinstance(robot, Robot):
            raise ValueError(f"robot must be a ctr_casadi.Robot, got {type(robot).__name__}")
        point_force_slots = integer("point_force_slots", point_force_slots, 0)
        if settings is not None and not isinstance(settings, SolverSettings):
            raise ValueError(f"settings must be a ctr_casadi.SolverSettings or None, got {type(settings).__name__}")
        self.robot = robot
        self.n_tubes = robot.n_tubes
        self.point_force_slots = int(point_force_slots)
        self.settings = settings or SolverSettings()
        self.graph: ca.Function = self._build_graph()
        self._solver: NewtonSolver | None = None

    # --- graph construction helpers -------------------------------------------------------
    @property
    def n_unknowns(self) -> int:
        return self.graph.size1_in(0)

    @property
    def load_size(self) -> int:
        return load_vector_size(self.n_tubes, self.point_force_slots)

    @property
    def design_size(self) -> int:
        return len(TUBE_PARAMETERS) * self.n_tubes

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
        unpacked = self._unpack_states(states)
        tip_position = unpacked["backbone"][:, -1]
        tip_rotation = ca.reshape(unpacked["frames"][:, -1], 3, 3)
        names = ["residual", "tip_position", "tip_rotation", "states"]
        outputs = [residual, tip_position, tip_rotation, states]
        for key, value in (extra_outputs or {}).items():
            names.append(key)
            outputs.append(value)
        return ca.Function(self.name, [z, q, w, p], outputs, ["z", "q", "w", "p"], names)

    def _build_graph(self) -> ca.Function:  # pragma: no cover - abstract
        raise NotImplementedError

    def _unpack_states(self, states) -> dict:
        """Rows of the state matrix. Every model so far uses the same state column
        [s, p (3), R_B (9, column-major), m (3), theta (n), tau (n)]; a model with another layout
        overrides this."""
        n = self.n_tubes
        return {
            "arc_length": states[0, :],
            "backbone": states[1:4, :],
            "frames": states[4:13, :],
            "internal_moment": states[13:16, :],
            "twist_angle": states[16 : 16 + n, :],
            "torsion": states[16 + n : 16 + 2 * n, :],
        }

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

    def stability(self, solution: Solution, robot: Robot | None = None) -> tuple[float, int]:
        """(smallest singular value, sign of the determinant) of the shooting Jacobian
        d residual / d z at a solution. The margin goes to 0 and the sign flips at a snap.
        A model without unknowns (PCC) has margin inf and sign +1."""
        if not isinstance(solution, Solution):
            raise ValueError(f"solution must be a ctr_casadi.Solution, got {type(solution).__name__}")
        q, w, p = self.encode(solution.actuation, solution.loads, robot)
        jac = np.asarray(self.shooting_jacobian_function(solution.unknowns, q, w, p), dtype=float)
        if jac.size == 0:
            return float("inf"), 1
        sign, _ = np.linalg.slogdet(jac)
        return float(np.linalg.svd(jac, compute_uv=False)[-1]), int(sign)

    def stability_margin(self, solution: Solution, robot: Robot | None = None) -> float:
        """Smallest singular value of the shooting Jacobian at a solution (-> 0 near a snap)."""
        return self.stability(solution, robot)[0]

    @property
    def solver(self) -> NewtonSolver:
        if self._solver is None:
            self._solver = NewtonSolver(self.residual_function, self.settings, self.shooting_jacobian_function)
        return self._solver

    # --- numeric inputs -------------------------------------------------------------------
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
        return actuation.q, loads.encode(self.n_tubes, self.point_force_slots), robot.design_vector()

    def unloaded_load_vector(self, loads: Loads | None) -> np.ndarray:
        """The load vector with every force and moment zeroed but the point-force locations kept
        (the start of load continuation: the segment layout stays the same)."""
        points = [] if loads is None else [(s, (0.0, 0.0, 0.0)) for s, _ in loads.point_forces]
        return Loads(point_forces=points).encode(self.n_tubes, self.point_force_slots)

    @property
    def load_number_function(self) -> ca.Function:
        """load_number(q, w, p): how hard the loads bend the robot — sum of |F| l_1^2, |M| l_1 and
        the distributed load (plus self-weight) times l_1^3, over the innermost tube's EI_1.
        One definition for the Python solve and the generated C (cold-start policy)."""
        if not hasattr(self, "_load_number_function"):
            from .layout import SymbolicTubes
            from .loads import LoadVectorLayout

            q, w, p = self._sx_inputs()
            tubes = SymbolicTubes.from_design_vector(p, self.n_tubes)
            tip_forces, tip_moment, point_s, point_f, distributed, gravity = LoadVectorLayout(
                self.n_tubes, self.point_force_slots).split(w)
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

    @staticmethod
    def untwisted_actuation(q) -> np.ndarray:
        """The same actuation with every alpha set to alpha_1 (no relative rotation)."""
        q = np.array(q, dtype=float)
        n = q.size // 2
        q[:n] = q[0]
        return q

    # --- solve ----------------------------------------------------------------------------
    def solve(self, actuation: Actuation, loads: Loads | None = None, guess=None, robot: Robot | None = None) -> Solution:
        """Solve the shape for one actuation and load (``robot`` overrides the design)."""
        q, w, p = self.encode(actuation, loads, robot)
        cold = self.default_guess(q, w, p)
        z0 = cold if guess is None else self._check_guess(guess)
        follow_load = (self.settings.continuation and guess is None
                       and float(self.load_number_function(q, w, p)) > self.settings.cold_start_load_number)
        start = time.perf_counter()
        result = self.solver.solve(
            q, w, p, z0, easy_q=self.untwisted_actuation(q), follow_load=follow_load,
            unloaded_w=self.unloaded_load_vector(loads), cold_guess=cold,
        )
        elapsed = time.perf_counter() - start
        return self.solution_from_unknowns(
            result.unknowns, q, w, p, converged=result.converged, residual_norm=result.residual_norm,
            iterations=result.iterations, strategy=result.strategy, solve_time_s=elapsed,
            actuation=actuation, loads=loads,
        )

    def solution_from_unknowns(self, z, q, w, p, **info) -> Solution:
        """Evaluate the graph at unknowns ``z`` and package the result."""
        out = self.graph.call({"z": z, "q": q, "w": w, "p": p})
        if "residual_norm" not in info:
            r = np.asarray(out["residual"]).ravel()
            info["residual_norm"] = float(np.max(np.abs(r))) if r.size else 0.0
        return self.solution_from_outputs(out, z, **info)

    def solution_from_outputs(self, outputs: dict, z, skip=(), **info) -> Solution:
        """Package named graph outputs (``tip_position``, ``tip_rotation``, ``states`` and any
        extras, from the graph itself or from generated code of it) as a ``Solution``; outputs
        named in ``skip`` are not kept as extras."""
        states = np.asarray(outputs["states"])
        unpacked = self._unpack_states(states)
        n_points = states.shape[1]
        extras = {
            key: np.asarray(value)
            for key, value in outputs.items()
            if key not in ("residual", "tip_position", "tip_rotation", "states") and key not in skip
        }
        return Solution(
            model=self.name,
            tip_position=np.asarray(outputs["tip_position"]).ravel(),
            tip_rotation=np.asarray(outputs["tip_rotation"]),
            backbone=np.asarray(unpacked["backbone"]).T,
            arc_length=np.asarray(unpacked["arc_length"]).ravel(),
            frames=np.asarray(unpacked["frames"]).T.reshape(n_points, 3, 3).transpose(0, 2, 1),
            twist_angle=np.asarray(unpacked["twist_angle"]).T,
            torsion=np.asarray(unpacked["torsion"]).T,
            unknowns=np.asarray(z, dtype=float).ravel(),
            extras=extras,
            **info,
        )
