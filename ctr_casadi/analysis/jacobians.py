"""Exact tip-pose derivatives of a solved shape, by the implicit function theorem on the graph.

At a root z*(x) of residual(z, x) = 0 (x = actuation or tip wrench), dz*/dx = -(dr/dz)^-1 dr/dx.
The tip pose (position, rotation) is a graph output g(z, x), so its total derivative is
dg/dz dz*/dx + dg/dx: the same derivative CasADi gives for a rootfinder output, built here
directly from the model's ONE graph at a given converged z (no re-solve, code-generable).

The rotation part of each column is the rotation vector omega (base frame) of the incremental
rotation: R(x + dx) R(x)^-1 = exp([omega dx]x) + O(dx^2), i.e. omega_k = vee(dR/dx_k R^-1)
(R^-1 = R^T for an exactly orthonormal R).

* ``jacobian_actuation``: 6 x 2n, rows (tip position [m], tip rotation vector [rad]), columns
  q = (alpha_1..alpha_n [rad], beta_1..beta_n [m]).
* ``compliance``: 6 x 6, same rows, columns (force on the innermost tube's tip [N], moment at
  the robot tip [N m]), base frame. It is the derivative at the current load (not only at zero load).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..description.robot import Robot
from ..models import backends
from ..models.base import ShapeModel
from ..models.solution import Solution


def _vee_of_product(dR, R_inverse):
    """Axial vector of the skew part of dR R^-1 (exactly skew for a rotation's derivative).

    R^-1 rather than R^T: a fixed-step integrator's R drifts from orthonormal (RK4 with 8 steps
    per segment: det R - 1 ~ 3e-5), and with R^-1 the definition stays the exact derivative of
    the rotation vector of R(x + dx) R(x)^-1."""
    W = dR @ R_inverse
    return 0.5 * ca.vertcat(W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1])


def tip_jacobian_function(model: ShapeModel, derivative_directions: int = 2) -> ca.Function:
    """``<model>_jacobians(q, w, p, z) -> (jacobian_actuation 6x2n, compliance 6x6)`` at a root z.

    Built once per model (and ``derivative_directions``, see ``ShapeModel.graph_with_directions``) from
    ``model.graph``; cached on the model.
    """
    cache = model.__dict__.setdefault("_tip_jacobian_functions", {})
    if derivative_directions in cache:
        return cache[derivative_directions]
    graph = model.graph_with_directions(derivative_directions)
    z = ca.MX.sym("z", graph.sparsity_in(0))
    q = ca.MX.sym("q", graph.sparsity_in(1))
    w = ca.MX.sym("w", graph.sparsity_in(2))
    p = ca.MX.sym("p", graph.sparsity_in(3))
    wrench = ca.MX.sym("wrench", 6)
    # The wrench enters as an offset to w: derivatives w.r.t. it at zero offset are the
    # derivatives w.r.t. the tip-force and tip-moment entries of w.
    out = graph.call({"z": z, "q": q, "w": w + ca.DM(model.load_layout.wrench_selection()) @ wrench, "p": p})
    residual, position, rotation = out["residual"], out["tip_position"], out["tip_rotation"]
    x = ca.vertcat(q, wrench)
    n_x = x.numel()
    pose = ca.vertcat(position, ca.vec(rotation))
    n_z, n_r = z.numel(), residual.numel()
    # One Jacobian of all outputs w.r.t. all inputs: one set of derivative functions in the graph
    # (separate jacobian calls each add their own, which multiplies the generated C).
    full_jacobian = ca.jacobian(ca.vertcat(residual, pose), ca.vertcat(z, x))
    dpose_dx = full_jacobian[n_r:, n_z:]
    if n_r:
        dz_dx = -ca.solve(full_jacobian[0:n_r, 0:n_z], full_jacobian[0:n_r, n_z:])
        dpose_dx = dpose_dx + full_jacobian[n_r:, 0:n_z] @ dz_dx
    rotation_inverse = ca.solve(rotation, ca.DM.eye(3))
    columns = []
    for k in range(n_x):
        d_position = dpose_dx[0:3, k]
        d_rotation = ca.reshape(dpose_dx[3:12, k], 3, 3)
        columns.append(ca.vertcat(d_position, _vee_of_product(d_rotation, rotation_inverse)))
    full = ca.horzcat(*columns)
    n_q = q.numel()
    inner = ca.Function("inner", [q, w, p, z, wrench], [full[:, 0:n_q], full[:, n_q:]])
    # (names given explicitly: a zero-size symbol, PCC's z, is a constant without a name)
    q2, w2, p2, z2 = (ca.MX.sym(name, s.sparsity()) for name, s in zip("qwpz", (q, w, p, z)))
    jac, comp = inner(q2, w2, p2, z2, ca.DM.zeros(6))
    function = ca.Function(
        model.name + "_jacobians", [q2, w2, p2, z2], [jac, comp],
        ["q", "w", "p", "z"], ["jacobian_actuation", "compliance"],
    )
    cache[derivative_directions] = function
    return function


def tip_jacobians(model: ShapeModel, solution: Solution, robot: Robot | None = None):
    """Exact (jacobian_actuation 6x2n, compliance 6x6) at a converged ``solution`` of ``model``.

    Also stores them in ``solution.jacobian_actuation`` and ``solution.compliance``. Evaluated in
    the model's compiled library if a backend serves it (``models.backends``), else in the VM.
    """
    if not isinstance(solution, Solution):
        raise ValueError(f"solution must be a ctr_casadi.Solution, got {type(solution).__name__}")
    if not solution.converged:
        raise ValueError("solution must be converged: implicit-function derivatives need a root")
    if solution.actuation is None:
        raise ValueError("solution.actuation must be set (solutions from model.solve carry it)")
    compiled = backends.compiled_tip_jacobians(model, solution, robot)
    if compiled is not None:
        return compiled
    q, w, p = model.encode(solution.actuation, solution.loads, robot)
    z = model._check_guess(solution.unknowns)
    jac, comp = (np.asarray(v) for v in tip_jacobian_function(model)(q, w, p, z))
    solution.jacobian_actuation, solution.compliance = jac, comp
    return jac, comp


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle) of a rotation matrix (log map), numpy, for tests/tools."""
    R = np.asarray(R, dtype=float)
    cos_angle = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    angle = float(np.arccos(cos_angle))
    axial = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-8:
        return axial
    return axial * angle / np.sin(angle)
