"""The per-row CasADi Functions of a calibration, built from the model's ONE graph.

For one measurement row, with z the model's unknowns, q the commanded actuation, s its motion
signs (2n, ``data.motion_signs``: the joint lags enter as q + offsets(theta) - lags(theta) s), w the load
vector, p0 the nominal design vector, R0 the nominal registration (9, column-major) and theta the
full parameter vector (``parameters.ParameterSpace``):

* ``step(z, q, s, w, p0, R0, theta) -> (z_next, residual_max, tip, direction)``: one Newton step
  z - (dr/dz)^-1 r on the residual r(z, q + offsets(theta) - lags(theta) s, w, p(theta)), the max-abs residual at
  z, and the tip position and tangent at z in the measurement frame (R p_tip + t, R e_z);
* ``jacobian(z, q, s, w, p0, R0, theta) -> (tip, direction, d_tip, d_direction)``: at a root z, the
  total derivatives d tip / d theta and d direction / d theta (3 x N each), EXACT by the implicit
  function theorem on the graph: dz/dtheta = -(dr/dz)^-1 dr/dtheta, d tip = dtip/dtheta +
  dtip/dz dz/dtheta (as ``analysis.jacobians`` does for the actuation). No finite differences.

Both are compiled once per model structure by ``codegen.compile_functions`` (cached by hash: the
robot's numbers are inputs, not constants) and mapped over the rows in threads.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from ..codegen.functions import CompiledFunctions, FunctionBuildSettings, compile_functions
from ..models.base import ShapeModel
from .parameters import ParameterSpace


def _symbols(model: ShapeModel, space: ParameterSpace):
    graph = model.graph
    return (ca.MX.sym("z", graph.sparsity_in(0)), ca.MX.sym("q", graph.sparsity_in(1)),
            ca.MX.sym("s", graph.sparsity_in(1)), ca.MX.sym("w", graph.sparsity_in(2)), ca.MX.sym("p0", graph.sparsity_in(3)),
            ca.MX.sym("R0", 9), ca.MX.sym("theta", space.size))


def _row_outputs(model: ShapeModel, space: ParameterSpace, derivative_directions: int, z, q, s, w, p0, R0, theta):
    graph = model.graph_with_directions(derivative_directions)
    out = graph.call({"z": z, "q": q + space.actuation_offset(theta, s), "w": w, "p": space.design(theta, p0)})
    R, t = space.registration(theta, ca.reshape(R0, 3, 3))
    tip = R @ out["tip_position"] + t
    direction = R @ out["tip_rotation"][:, 2]
    return out["residual"], tip, direction


def step_function(model: ShapeModel, space: ParameterSpace, derivative_directions: int = 8) -> ca.Function:
    """The Newton step of one row (module docstring)."""
    z, q, s, w, p0, R0, theta = args = _symbols(model, space)
    residual, tip, direction = _row_outputs(model, space, derivative_directions, *args)
    z_next = z - ca.solve(ca.jacobian(residual, z), residual)
    worst = ca.mmax(ca.fabs(residual))
    return ca.Function("calibration_step", list(args), [z_next, worst, tip, direction],
                       ["z", "q", "s", "w", "p0", "R0", "theta"], ["z_next", "residual_max", "tip", "direction"])


def jacobian_function(model: ShapeModel, space: ParameterSpace, derivative_directions: int = 8) -> ca.Function:
    """The exact tip derivatives of one row at a root (module docstring)."""
    z, q, s, w, p0, R0, theta = args = _symbols(model, space)
    residual, tip, direction = _row_outputs(model, space, derivative_directions, *args)
    n_r, n_z = residual.numel(), z.numel()
    full = ca.jacobian(ca.vertcat(residual, tip, direction), ca.vertcat(z, theta))
    d_pose = full[n_r:, n_z:]
    if n_r:
        d_pose = d_pose + full[n_r:, :n_z] @ -ca.solve(full[:n_r, :n_z], full[:n_r, n_z:])
    return ca.Function("calibration_jacobian", list(args), [tip, direction, d_pose[0:3, :], d_pose[3:6, :]],
                       ["z", "q", "s", "w", "p0", "R0", "theta"], ["tip", "direction", "d_tip", "d_direction"])


@dataclass
class RowKernels:
    """The compiled (or VM) row Functions of one model and parameter space, mapped on demand."""

    step: ca.Function
    jacobian: ca.Function
    compiled: CompiledFunctions
    threads: int = 2

    def __post_init__(self):
        self._maps = {}

    def mapped(self, role: str, rows: int) -> ca.Function:
        """``role`` ("step" or "jacobian") mapped over ``rows`` columns, in threads."""
        key = (role, rows)
        if key not in self._maps:
            function = getattr(self, role)
            self._maps[key] = function.map(rows, "thread", self.threads) if self.threads > 1 else function.map(rows)
        return self._maps[key]


def build_kernels(model: ShapeModel, space: ParameterSpace, build: FunctionBuildSettings | None = None,
                  threads: int = 2, derivative_directions: int = 8) -> RowKernels:
    """The row kernels of ``model`` compiled into one cached library (``compile_functions``)."""
    functions = {"step": step_function(model, space, derivative_directions),
                 "jacobian": jacobian_function(model, space, derivative_directions)}
    name = f"calibration_{model.name}_{space.n_tubes}tubes_{model.n_unknowns}z_{model.load_size}w"
    compiled = compile_functions(name, functions, build)
    return RowKernels(compiled.functions["step"], compiled.functions["jacobian"], compiled, threads)
